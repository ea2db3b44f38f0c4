"""Guards of every polynomial degree in t along a ballistic flight (issue 12, item 1).

* Degree 1 (a vertical wall under gravity, two bodies colliding on a line) and the
  run-time degree 0 (a wall approached at zero speed): the quadratic's closed forms with
  c2 = 0 in the Python flight, the C flight and Poincaré map, CasADi and the Jacobians.
* Degree 4 (a circle and an ellipse under gravity): exact root isolation
  (derive/polyroots.py) in Python and in the generated C, against SciPy's ``solve_ivp``
  with event location, mpmath's polynomial roots, and grazing touches.

Every reference here is independent of the code under test: ``solve_ivp`` integrates
the Euler–Lagrange equations written out by hand (q_ddot = (0, -g)), mpmath finds the
roots of the polynomial formed from the raw state, and finite differences of the
compiled C check the Jacobians.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import derive
from derive.evaluate import DOMAIN, NO_IMPACT, OK
from derive.poincare import GRAZING, OTHER_GUARD, FlightEvaluator, PoincareMap
from derive.polyroots import critical_points, fujiwara_bound, poly_first_contact
from derive.tolerances import GUARD_TOL
from impactgen.runtime import codegen
from impactgen.runtime.cbuild import STRICT_FLAGS, CLibrary, build, compiler

G = 9.81

WALL = """
name = "wall_ball"
description = "a point mass in gravity between a vertical wall at x = d and the floor"
coordinates = ["x", "y"]
parameters = { m = 1.0, g = 9.81, r = 0.1, d = 1.0 }
lagrangian = "m/2*(x_dot**2 + y_dot**2) - m*g*y"

[[guards]]
name = "wall"
h = "x + r - d"

[[guards]]
name = "floor"
h = "r - y"
"""

TWO_MASSES = """
name = "two_masses"
description = "two masses on a line, colliding with each other and with a wall at 0 (no gravity)"
coordinates = ["x1", "x2"]
parameters = { m1 = 1.0, m2 = 3.0 }
lagrangian = "m1/2*x1_dot**2 + m2/2*x2_dot**2"

[[guards]]
name = "wall"
h = "-x1"

[[guards]]
name = "collide"
h = "x1 - x2"
"""

CIRCLE = """
name = "circle_billiard"
description = "a point mass in gravity inside a circle of radius R (degree 4 in t)"
coordinates = ["x", "y"]
parameters = { m = 1.0, g = 9.81, R = 1.0 }
lagrangian = "m/2*(x_dot**2 + y_dot**2) - m*g*y"

[[guards]]
name = "rim"
h = "x**2 + y**2 - R**2"
"""

ELLIPSE = """
name = "ellipse_billiard"
description = "a point mass in gravity inside an ellipse with semi-axes a, b (degree 4 in t)"
coordinates = ["x", "y"]
parameters = { m = 1.0, g = 9.81, a = 1.5, b = 1.0 }
lagrangian = "m/2*(x_dot**2 + y_dot**2) - m*g*y"

[[guards]]
name = "rim"
h = "x**2/a**2 + y**2/b**2 - 1"
"""

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine (CI always has one)")


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[derive.ImpactModel, CLibrary]]:
    if compiler() is None:
        pytest.skip("no C compiler on this machine (CI always has one)")
    out: dict[str, tuple[derive.ImpactModel, CLibrary]] = {}
    root = tmp_path_factory.mktemp("degrees")
    for text in (WALL, TWO_MASSES, CIRCLE, ELLIPSE):
        model = derive.loads(text)
        d = root / model.name
        codegen.write_atomic(codegen.render(model), d)
        out[model.name] = (model, CLibrary(d, build(d)))
    return out


def _ivp_hit(model: derive.ImpactModel, q: np.ndarray, qd: np.ndarray, acc: np.ndarray) -> tuple[float, np.ndarray]:
    """First upward crossing of any guard by SciPy's event location on q_ddot = acc."""
    fe = FlightEvaluator(model)
    p = np.array(model.parameter_values)
    events = []
    for g in model.guards:

        def ev(_t: float, z: np.ndarray, name: str = g.name) -> float:
            return fe.guard_value(name, z[: len(q)], np.zeros(0), p)

        ev.terminal, ev.direction = True, 1  # type: ignore[attr-defined]
        events.append(ev)
    n = len(q)
    sol = solve_ivp(
        lambda _t, z: np.concatenate([z[n:], acc]),
        (0.0, 20.0),
        np.concatenate([q, qd]),
        events=events,
        rtol=1e-12,
        atol=1e-12,
        max_step=0.01,  # a coarse step can jump over an exit and re-entry of a curved guard
    )
    hits = [(te[0], ze[0]) for te, ze in zip(sol.t_events, sol.y_events, strict=True) if len(te)]
    assert hits, "solve_ivp found no event"
    t, z = min(hits, key=lambda h: h[0])
    return float(t), np.asarray(z)


# ------------------------------------------------------------------ root isolation


def test_root_isolation_matches_mpmath_roots() -> None:
    """poly_first_contact against mpmath's polyroots on random polynomials of degree 3-8."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(600):
        d = int(rng.integers(3, 9))
        c = rng.normal(size=d + 1) * 10.0 ** rng.uniform(-2, 2, size=d + 1)
        c[0] = -abs(c[0])  # off the guard: p(0) < 0
        roots = mp.polyroots([mp.mpf(float(x)) for x in c[::-1]], maxsteps=400, extraprec=300)
        real = sorted(float(mp.re(r)) for r in roots if abs(mp.im(r)) < 1e-20 and mp.re(r) > 0)
        hit = poly_first_contact(c.tolist(), on_guard=False)
        if not real:
            # No positive real root: only a touch of a near-double complex pair may be reported.
            assert hit is None or hit[1] == 0.0
            continue
        assert hit is not None
        t, rate, tol = hit
        if rate > tol:  # a clean crossing: the first positive root, to a few ulps
            assert abs(t - real[0]) <= 1e-12 * max(1.0, real[0]), (c, real, hit)
            checked += 1
    assert checked > 300


def test_fujiwara_bound_and_critical_points() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        c = rng.normal(size=int(rng.integers(4, 10))).tolist()
        bound = fujiwara_bound(c)
        assert all(abs(r) < bound * (1 + 1e-12) for r in np.roots(c[::-1]))
        crit = critical_points(c, bound)
        dc = np.polynomial.polynomial.polyder(c)
        ref = sorted(r.real for r in np.roots(dc[::-1]) if abs(r.imag) < 1e-9 and 0 < r.real < bound)
        assert len(crit) == len(ref) and np.allclose(crit, ref, rtol=1e-7, atol=1e-9)


def test_touches_and_starts_on_the_guard() -> None:
    # A double root at t = 1 touched from below, p = -(t - 1)^2 (t + 2)(t + 3): rounding makes it a
    # touch (rate 0) or a crossing whose rate is below the tolerance; either way it is GRAZING.
    c = np.polynomial.polynomial.polyfromroots([1.0, 1.0, -2.0, -3.0]) * -1.0
    hit = poly_first_contact(c.tolist(), on_guard=False)
    assert hit is not None and hit[1] <= hit[2] and abs(hit[0] - 1.0) < 1e-6
    # A clear miss: the same quartic lowered by 1e-3 never reaches 0.
    c2 = c.copy()
    c2[0] -= 1e-3
    assert poly_first_contact(c2.tolist(), on_guard=False) is None
    # On the guard, leaving (p'(0) < 0), returning at t = 2: p = t (t - 2) (t + 1)(t + 5).
    c3 = np.polynomial.polynomial.polyfromroots([0.0, 2.0, -1.0, -5.0])
    assert np.allclose(poly_first_contact(c3.tolist(), on_guard=True)[:1], [2.0])  # type: ignore[index]
    # On the guard, tangent (p'(0) = 0): a contact at t = 0 with rate 0.
    c4 = np.polynomial.polynomial.polyfromroots([0.0, 0.0, 2.0, 3.0])
    assert poly_first_contact(c4.tolist(), on_guard=True) == (0.0, 0.0, pytest.approx(1.2e-7, rel=0.1))


# ------------------------------------------------------------------ degree 1 and 0


@needs_cc
def test_wall_flights_agree_with_event_location(built: dict) -> None:
    model, lib = built["wall_ball"]
    fe = FlightEvaluator(model)
    p = np.array(model.parameter_values)
    rng = np.random.default_rng(11)
    statuses = set()
    for k in range(400):
        q = np.array([rng.uniform(-1.0, 0.85), rng.uniform(0.15, 2.0)])
        qd = rng.normal(size=2) * 3.0
        c = lib.call("wall_ball_flight", q, qd, [], p)
        py = fe(q, qd, [], p)
        assert c.status == py.status == OK
        assert c.guard == ["wall", "floor"].index(py.guard)  # type: ignore[arg-type]
        assert abs(c.outputs["t_hit"][0] - py.t) <= 1e-14 * (1 + abs(py.t))  # type: ignore[arg-type]
        statuses.add(py.guard)
        if k < 60:
            t, z = _ivp_hit(model, q, qd, np.array([0.0, -G]))
            assert abs(c.outputs["t_hit"][0] - t) < 1e-9
            assert np.allclose(np.concatenate([c.outputs["q1"], c.outputs["qd1"]]), z, atol=1e-8)
    assert statuses == {"wall", "floor"}


@needs_cc
def test_wall_at_zero_speed_is_degree_zero(built: dict) -> None:
    """x_dot = 0: h_wall(q(t)) is constant (degree 0 at run time): never reached; started on it, tangent."""
    model, lib = built["wall_ball"]
    p = np.array(model.parameter_values)
    fe = FlightEvaluator(model)
    wall = lib.call("wall_ball_wall_flight", [0.3, 1.0], [0.0, 2.0], [], p)
    assert wall.status == NO_IMPACT
    on = lib.call("wall_ball_wall_flight", [0.9, 1.0], [0.0, 2.0], [], p)  # x + r - d = 0
    assert on.status == GRAZING  # (the C writes no outputs with a status other than OK)
    assert fe(np.array([0.9, 1.0]), np.array([0.0, 2.0]), [], p).status == GRAZING
    into = lib.call("wall_ball_wall_flight", [0.9, 1.0], [1.0, 2.0], [], p)
    assert into.status == DOMAIN  # on the wall and moving into it: the reset applies first


@needs_cc
def test_floor_poincare_with_a_wall_candidate(built: dict) -> None:
    """The floor's return map, whose flight also tests the (degree 1) wall: C vs Python statuses
    (OTHER_GUARD when the wall comes first) and values, and the Jacobian vs finite differences."""
    model, lib = built["wall_ball"]
    p = np.array(model.parameter_values)
    pm = PoincareMap(model, ["floor"])
    assert [s.name for s in pm.section.state] == ["x", "x_dot", "y_dot"]  # type: ignore[union-attr]
    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(200):
        x = np.array([rng.uniform(-1.0, 0.85), rng.uniform(-2, 2), rng.uniform(0.5, 5)])
        c = lib.call("wall_ball_floor_poincare", x, [], [], [], p)
        py = pm(x, [], [([], [])])
        assert c.status == py.status, (x, c.status, py.message)
        seen.add(c.status)
        if c.status != OK:
            continue
        assert np.allclose(c.outputs["x_next"], py.x, rtol=1e-12, atol=1e-12)  # type: ignore[arg-type]
        jac = lib.call("wall_ball_floor_poincare_jac_x", x, [], [], [], p).outputs["J"].reshape(3, 3)
        fd = np.zeros((3, 3))
        for j in range(3):
            dx = np.zeros(3)
            dx[j] = 1e-6
            plus = lib.call("wall_ball_floor_poincare", x + dx, [], [], [], p)
            minus = lib.call("wall_ball_floor_poincare", x - dx, [], [], [], p)
            if plus.status or minus.status:
                break
            fd[:, j] = (plus.outputs["x_next"] - minus.outputs["x_next"]) / 2e-6
        else:
            assert np.allclose(jac, fd, rtol=1e-6, atol=1e-6)
    assert {OK, OTHER_GUARD} <= seen


@needs_cc
def test_casadi_wall_flight_matches_c(built: dict) -> None:
    model, lib = built["wall_ball"]
    flight = ca.Function.load(str(lib.directory / "casadi" / "wall_ball_flight.casadi"))
    p = np.array(model.parameter_values)
    rng = np.random.default_rng(2)
    for _ in range(100):
        q = np.array([rng.uniform(-1.0, 0.85), rng.uniform(0.15, 2.0)])
        qd = rng.normal(size=2) * 3.0
        c = lib.call("wall_ball_flight", q, qd, [], p)
        t_ca = float(flight(q, qd, [], p)[0])
        assert abs(t_ca - c.outputs["t_hit"][0]) < 1e-13 * (1 + t_ca)


@needs_cc
def test_two_masses_collide_on_a_line(built: dict) -> None:
    """No gravity: both guards are linear in t; the flight picks the first, as the exact times say."""
    model, lib = built["two_masses"]
    p = np.array(model.parameter_values)
    c = lib.call("two_masses_flight", [0.5, 1.0], [0.2, -0.3], [], p)
    assert c.status == OK and c.guard == 1 and abs(c.outputs["t_hit"][0] - 1.0) < 1e-15  # gap 0.5 at 0.5/s
    c = lib.call("two_masses_flight", [0.5, 1.0], [-1.0, 0.1], [], p)
    assert c.status == OK and c.guard == 0 and abs(c.outputs["t_hit"][0] - 0.5) < 1e-15
    assert lib.call("two_masses_flight", [0.5, 1.0], [0.0, 0.0], [], p).status == NO_IMPACT


# ------------------------------------------------------------------ degree 4


@needs_cc
@pytest.mark.parametrize("name", ["circle_billiard", "ellipse_billiard"])
def test_curved_guard_flights(built: dict, name: str) -> None:
    model, lib = built[name]
    fe = FlightEvaluator(model)
    p = np.array(model.parameter_values)
    a_ax = 1.5 if name == "ellipse_billiard" else 1.0
    rng = np.random.default_rng(13)
    for k in range(300):
        r, phi = rng.uniform(0, 0.95), rng.uniform(0, 2 * np.pi)
        q = np.array([a_ax * r * np.cos(phi), r * np.sin(phi)])
        qd = rng.normal(size=2) * 3.0
        c = lib.call(f"{name}_flight", q, qd, [], p)
        py = fe(q, qd, [], p)
        assert c.status == py.status == OK, (q, qd, c.status, py.message)
        assert abs(c.outputs["t_hit"][0] - py.t) <= 1e-13 * (1 + abs(py.t))  # type: ignore[arg-type]
        if k < 40:
            t, z = _ivp_hit(model, q, qd, np.array([0.0, -G]))
            assert abs(c.outputs["t_hit"][0] - t) < 1e-9, (q, qd, t)
            assert np.allclose(np.concatenate([c.outputs["q1"], c.outputs["qd1"]]), z, atol=1e-8)


@needs_cc
def test_circle_grazing_and_on_guard_starts(built: dict) -> None:
    model, lib = built["circle_billiard"]
    p = np.array(model.parameter_values)
    fe = FlightEvaluator(model)
    y0 = -0.5
    vy = math.sqrt(2 * G * (1.0 - y0))  # straight up to the apex y = R: a touch (double root)
    for q, qd, want in (
        ([0.0, y0], [0.0, vy], GRAZING),
        ([0.0, y0], [0.0, math.sqrt(2 * G * (1.0 - 1e-3 - y0))], OK),  # misses the top, lands at the bottom
        ([0.6, -0.8], [-1.0, 0.5], OK),  # on the rim, leaving inwards: returns
        ([0.6, -0.8], [1.0, -0.5], DOMAIN),  # on the rim, moving out: the reset applies first
    ):
        c = lib.call("circle_billiard_flight", q, qd, [], p)
        py = fe(np.array(q), np.array(qd), [], p)
        assert c.status == py.status == want, (q, qd, c.status, py.message)
        if want == OK:
            assert abs(c.outputs["t_hit"][0] - py.t) < 1e-13
            assert abs(np.hypot(*c.outputs["q1"]) - 1.0) < GUARD_TOL
    bottom = lib.call("circle_billiard_flight", [0.0, y0], [0.0, math.sqrt(2 * G * (1.0 - 1e-3 - y0))], [], p)
    assert abs(bottom.outputs["q1"][1] + 1.0) < 1e-12  # the near miss at the top falls to the bottom


@needs_cc
def test_curved_guard_c_compiles_strictly(built: dict, tmp_path: Path) -> None:
    import subprocess

    cc = compiler()
    assert cc is not None
    _, lib = built["ellipse_billiard"]
    src = lib.directory / "ellipse_billiard.c"
    for opt in ("-O0", "-O2"):
        res = subprocess.run(
            [cc, *STRICT_FLAGS, "-Wconversion", "-Wshadow", opt, "-c", str(src), "-o", str(tmp_path / "x.o")],
            capture_output=True,
            text=True,
            check=False,
        )
        assert res.returncode == 0, res.stderr


def test_casadi_omits_root_isolation_flights_and_says_so() -> None:
    model = derive.loads(CIRCLE)
    files = codegen.render(model)
    c_text = files["circle_billiard.c"].decode()
    ca_text = files["circle_billiard_casadi.py"].decode()
    assert "impactgen_poly_crossing" in c_text and "def circle_billiard_flight" not in ca_text
    assert "def circle_billiard_rim_reset" in ca_text
    assert "degree >= 3" in ca_text

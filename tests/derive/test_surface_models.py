"""Models with contact by geometry (issue 32 §1, derive/surfaces.py (S1)-(S3)): the built-in
``disk_on_parabola`` and the corpus' disk on a sinusoidal floor and ball in an elliptical bowl.

Independent references: the distance of the centre from the curve by a dense sampling of the
curve (4,001 points over the interval that must hold the nearest point) refined by SciPy's bounded
scalar minimisation of the squared distance, written here from the curve alone (no derive code);
SciPy's ``solve_ivp`` with a terminal event on that distance for the flights; central differences
of the generated functions for their Jacobians.  The generated C's foot point is compared with
the Python one (the same scan, then Brent's method in SciPy against the C's regula falsi).
"""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

import derive
from impactgen.runtime import codegen, compiled
from impactgen.runtime.cbuild import compiler
from tests.paths import TESTS

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")
OK = codegen.STATUS["IMPACTGEN_OK"]
MODELS = TESTS / "models"

#: (model, guard, the curve r(s) in the default parameters, the interval of s holding the foot
#: point of any centre of the box, the box of centres (x range, distance range above the curve))
CASES = {
    "disk_on_parabola": ("surface", lambda s, m=np: (s, s * s), None, ((-1.5, 1.5), (-0.08, 0.9))),
    "disk_on_sine_floor": (
        "floor",
        lambda s, m=np: (s, 0.2 * m.sin(2.0 * s)),
        None,
        ((-1.5, 1.5), (-0.08, 0.9)),
    ),
    "ball_in_elliptic_bowl": (
        "wall",
        lambda s, m=np: (m.sin(s), -0.6 * m.cos(s)),
        (-math.pi, math.pi),
        ((-0.7, 0.7), (-0.45, 0.35)),
    ),
}


def _model(name: str) -> derive.ImpactModel:
    return derive.load(name if name == "disk_on_parabola" else MODELS / f"{name}.toml")


def reference_distance(curve, x: float, y: float, interval: tuple[float, float] | None) -> float:
    """The distance from (x, y) to the curve: the nearest of 4,001 samples, then bounded Brent on
    the squared distance between the neighbouring samples."""
    lo, hi = interval if interval is not None else (x - 3.0, x + 3.0)
    grid = np.linspace(lo, hi, 4001)
    cx, cy = curve(grid)
    i = int(np.argmin((cx - x) ** 2 + (cy - y) ** 2))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]

    def d2(s: float) -> float:
        px, py = curve(s)
        return float((px - x) ** 2 + (py - y) ** 2)

    r = minimize_scalar(d2, bounds=(a, b), method="bounded", options={"xatol": 1e-14})
    # The squared distance is flat at its minimum, so the float minimiser's location is good to about
    # 1e-8 only, and the distance to about 1e-12 / d.  Golden-section steps at 30 digits (mpmath) from
    # +-1e-6 around it bring the distance to rounding level.
    mp.mp.dps = 30
    xm, ym = mp.mpf(x), mp.mpf(y)

    def d2m(t: mp.mpf) -> mp.mpf:
        px, py = curve(t, mp)
        return (px - xm) ** 2 + (py - ym) ** 2

    lo_, hi_ = mp.mpf(float(r.x)) - mp.mpf("1e-6"), mp.mpf(float(r.x)) + mp.mpf("1e-6")
    if interval is not None:
        lo_, hi_ = max(lo_, mp.mpf(interval[0])), min(hi_, mp.mpf(interval[1]))
    ratio = (mp.sqrt(5) - 1) / 2
    c, d = hi_ - ratio * (hi_ - lo_), lo_ + ratio * (hi_ - lo_)
    fc, fd = d2m(c), d2m(d)
    for _ in range(70):
        if fc < fd:
            hi_, d, fd = d, c, fc
            c = hi_ - ratio * (hi_ - lo_)
            fc = d2m(c)
        else:
            lo_, c, fc = c, d, fd
            d = lo_ + ratio * (hi_ - lo_)
            fd = d2m(d)
    return float(mp.sqrt(min(fc, fd, mp.mpf(min(r.fun, d2(grid[i]))))))


def _centres(name: str, count: int, seed: int) -> list[tuple[float, float, float]]:
    """Random centres (x, y) with their signed offset above the curve, in the case's box."""
    _, curve, interval, ((x0, x1), (d0, d1)) = CASES[name]
    rng = np.random.default_rng(seed)
    out: list[tuple[float, float, float]] = []
    while len(out) < count:
        if interval is None:
            x = rng.uniform(x0, x1)
            off = rng.uniform(d0, d1)
            out.append((x, float(curve(x)[1]) + off, off))
        else:  # inside the bowl
            x, y = rng.uniform(x0, x1), rng.uniform(d0, d1)
            if x * x + (y / 0.6) ** 2 < 0.95:
                out.append((x, y, 1.0))
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_generated_foot_point_against_a_distance_minimisation(name: str) -> None:
    """On 1,000 random centres: the C guard's distance to 1e-12 of the minimised distance; the C
    foot parameter to 1e-12 of the Python one; the foot point, the normal (c - r = d n) and the
    tangent consistent to 1e-12."""
    guard, curve, interval, _ = CASES[name]
    model = _model(name)
    lib = compiled.library(model)
    p = np.array(model.parameter_values)
    radius = float(dict(zip([s.name for s in model.parameters], p, strict=True))["R"])
    foot = model.surfaces[next(iter(model.surfaces))].foot_class
    worst = {"distance": 0.0, "s": 0.0, "normal": 0.0, "tangent": 0.0}
    for x, y, _ in _centres(name, 1000, seed=11):
        q = np.array([x, y, 0.0][: len(model.coordinates)])
        h = lib.call(f"{model.name}_{guard}_h", q, [], p)
        f = lib.call(f"{model.name}_{guard}_foot", q, p)
        assert h.status == OK and f.status == OK, (x, y)
        d_c = radius - h.outputs["h"][0]
        d_ref = reference_distance(curve, x, y, interval)
        worst["distance"] = max(worst["distance"], abs(abs(d_c) - d_ref))
        s_py = float(foot._imp_(x, y, *[p[model.parameters.index(v)] for v in foot_args(model)]))
        s_c = f.outputs["s"][0]
        worst["s"] = max(worst["s"], abs(s_c - s_py) / (1.0 + abs(s_py)))
        px, py = f.outputs["point"]
        nx, ny = f.outputs["normal"]
        tx, ty = f.outputs["tangent"]
        assert np.allclose((px, py), curve(s_c), rtol=0, atol=1e-12)
        if abs(d_c) > 1e-3:
            worst["normal"] = max(worst["normal"], math.hypot(x - px - d_c * nx, y - py - d_c * ny))
        worst["tangent"] = max(worst["tangent"], abs(nx * tx + ny * ty), abs(tx * tx + ty * ty - 1.0))
    assert worst["distance"] <= 1e-12, worst
    assert worst["s"] <= 1e-12, worst
    assert worst["normal"] <= 1e-12 and worst["tangent"] <= 1e-12, worst


def foot_args(model: derive.ImpactModel) -> list:
    """The model parameters the (single) surface reads, in the foot function's order."""
    return list(next(iter(model.surfaces.values())).parameters)


def test_bad_states_give_a_status_not_a_number() -> None:
    """A non-finite centre, or a parameter that makes the curve overflow: the generated functions
    return a status (no NaN output reported as OK)."""
    model = _model("disk_on_parabola")
    lib = compiled.library(model)
    p = np.array(model.parameter_values)
    for q in ([math.nan, 1.0, 0.0], [0.0, math.inf, 0.0]):
        assert lib.call("disk_on_parabola_surface_h", np.array(q), [], p).status != OK
        assert lib.call("disk_on_parabola_surface_foot", np.array(q), p).status != OK
    huge = p.copy()
    huge[[s.name for s in model.parameters].index("kappa")] = 1e300
    assert lib.call("disk_on_parabola_surface_h", np.array([1e10, 0.0, 0.0]), [], huge).status != OK


def _flight_reference(name: str, q: np.ndarray, v: np.ndarray, t_max: float) -> tuple[float, np.ndarray] | None:
    """The ballistic flight (g = 9.81 downwards) to the first upward crossing of R - d = 0, with d
    the reference distance: SciPy's DOP853 with a terminal event."""
    _, curve, interval, _ = CASES[name]
    radius = 0.1

    def event(t: float, z: np.ndarray) -> float:
        d = reference_distance(curve, z[0], z[1], interval)
        inside = name == "ball_in_elliptic_bowl" and z[0] ** 2 + (z[1] / 0.6) ** 2 > 1.0
        below = name != "ball_in_elliptic_bowl" and z[1] < float(curve(z[0])[1])
        return radius - (-d if inside or below else d)

    event.terminal, event.direction = True, 1  # type: ignore[attr-defined]
    n = len(q)

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        acc = np.zeros(n)
        acc[1] = -9.81
        return np.concatenate([z[n:], acc])

    sol = solve_ivp(rhs, (0.0, t_max), np.concatenate([q, v]), method="DOP853", rtol=1e-13, atol=1e-13, events=[event])
    if not sol.t_events[0].size:
        return None
    return float(sol.t_events[0][0]), sol.y_events[0][0]


@pytest.mark.parametrize("name", list(CASES))
def test_generated_flight_against_scipy_events_on_the_reference_distance(name: str) -> None:
    """The C flight's impact time and state to 1e-9 of SciPy's with the independent distance."""
    model = _model(name)
    lib = compiled.library(model)
    p = np.array(model.parameter_values)
    rng = np.random.default_rng(4)
    compared = 0
    for x, y, _ in _centres(name, 40, seed=3):
        if compared == 6:
            break
        n = len(model.coordinates)
        q = np.array([x, y, 0.0][:n])
        if lib.call(f"{model.name}_{CASES[name][0]}_h", q, [], p).outputs["h"][0] > -0.02:
            continue  # start clear of the surface
        v = np.concatenate([rng.normal(scale=1.5, size=2), rng.normal(size=n - 2)])
        ref = _flight_reference(name, q, v, 3.0)
        c = lib.call(f"{model.name}_flight", q, v, [], p)
        if ref is None:
            continue
        t_ref, z_ref = ref
        assert c.status == OK, (q, v, c)
        assert abs(c.outputs["t_hit"][0] - t_ref) <= 1e-9 * (1 + t_ref)
        z = np.concatenate([c.outputs["q1"], c.outputs["qd1"]])
        assert np.max(np.abs(z - z_ref)) <= 1e-9 * (1 + np.max(np.abs(z_ref)))
        compared += 1
    assert compared == 6, f"only {compared} flights of {name} compared"


def test_disk_on_parabola_period_two_orbit_and_its_multipliers() -> None:
    """Paper 1 Fig. 5 with the true geometry: released from rest at (0.3, 1.0), the disk settles on
    a mirror-symmetric period-2 orbit; its multipliers on the energy level are 0 (the rolling
    constraint) and a complex pair inside the unit circle, and they agree with central differences
    of the compiled map."""
    from derive.orbits import orbit_from_trajectory, simulate
    from derive.return_maps import FullSection, release_full

    model = _model("disk_on_parabola")
    fs = FullSection(model, ["surface"])
    fs.use_compiled(compiled.impact_map(model))
    traj = simulate(fs.step, release_full(model, fs, [0.3, 1.0, 0.0]), 1500)
    orbit = orbit_from_trajectory(
        fs.step, traj, [fs.energy], constraints=[fs.constraint("surface")], roundoff=fs.roundoff
    )
    assert orbit.period == 2
    ix = fs.names.index("x")
    xs = sorted(float(pt[ix]) for pt in orbit.points)
    assert xs[0] == pytest.approx(-xs[1], abs=1e-9) and 0.4 < xs[1] < 0.7
    level = sorted(abs(m) for m in orbit.level_multipliers) if orbit.level_multipliers is not None else []
    assert len(level) >= 3 and level[0] < 1e-8 and 0.5 < level[-1] < 1.0
    # the monodromy against central differences of the compiled two-impact map
    z = orbit.points[0]
    jac = orbit.monodromy
    eps = 1e-6
    fd = np.empty_like(jac)
    for j in range(len(z)):
        e = np.zeros(len(z))
        e[j] = eps
        plus = fs.step(fs.step(z + e)[0])[0]
        minus = fs.step(fs.step(z - e)[0])[0]
        fd[:, j] = (plus - minus) / (2 * eps)
    assert np.max(np.abs(fd - jac)) <= 1e-5 * max(1.0, np.max(np.abs(jac)))


def test_guard_gradient_and_rolling_form_are_the_foot_point_geometry() -> None:
    """dh/dq is minus the unit normal at the foot point and the rolling form is (t, R) with the unit
    tangent there, against the foot point of the reference minimisation (finite differences of the
    parabola for the tangent), on 50 random centres."""
    import sympy as sp

    model = _model("disk_on_parabola")
    g = model.guard("surface")
    args = [*model.coordinates, *model.parameters]
    p = list(model.parameter_values)
    grad = sp.lambdify(args, g.dh)
    form = sp.lambdify(args, g.constraints)
    _, curve, _, _ = CASES["disk_on_parabola"]
    for x, y, _ in _centres("disk_on_parabola", 50, seed=21):
        grid = np.linspace(x - 3, x + 3, 600_001)
        cx, cy = curve(grid)
        s = float(grid[int(np.argmin((cx - x) ** 2 + (cy - y) ** 2))])
        tangent = np.array([1.0, 2.0 * s]) / math.hypot(1.0, 2.0 * s)
        normal = np.array([-tangent[1], tangent[0]])
        q = [x, y, 0.0]
        np.testing.assert_allclose(np.asarray(grad(*q, *p), dtype=float).reshape(-1), [*-normal, 0.0], atol=1e-4)
        np.testing.assert_allclose(np.asarray(form(*q, *p), dtype=float).reshape(-1), [*tangent, 0.1], atol=1e-4)

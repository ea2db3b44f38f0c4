"""Flight and Poincaré maps against independent simulators, finite differences and CasADi AD."""

from __future__ import annotations

import casadi as ca
import numpy as np
import numpy.typing as npt
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import derive
from derive import zoo
from derive.evaluate import DOMAIN, NO_IMPACT, OK
from derive.flight import ClosedFormFlow, is_ballistic
from derive.impact import derive_reset
from derive.poincare import GRAZING, OTHER_GUARD, FlightEvaluator, PoincareMap, first_crossing, make_section
from verify.casadi_bridge import casadi_callable, sx
from verify.paper2 import wedge_sim
from verify.reference import batched_rhs, rk4_event_batch

WEDGE = derive.load_builtin("wedge_billiard")
DISK = derive.load_builtin("bouncing_disk")
PARABOLA = derive.load_builtin("disk_on_parabola_vertical")


def _rel(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    if np.size(b) == 0:
        assert np.size(a) == 0
        return 0.0
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, float(np.max(np.abs(b)))))


# ------------------------------------------------------- closed-form flows


def test_ballistic_models_have_closed_form_flows() -> None:
    for name in ("bouncing_disk", "disk_on_parabola_vertical", "wedge_billiard"):  # (the walkers are pendulums)
        model = derive.load_builtin(name)
        assert is_ballistic(model)
        flow = ClosedFormFlow(model)
        for gt in flow.guard_times.values():
            assert gt.degree == 2  # quadratic in t for all built-in models
    assert not is_ballistic(zoo.n_link_pendulum(2))
    with pytest.raises(ValueError, match="not polynomial"):
        ClosedFormFlow(zoo.n_link_pendulum(2))


def test_first_crossing_cases() -> None:
    assert first_crossing(np.array([-1.0, 0.0, 1.0]), False) == (1.0, 2.0)
    assert first_crossing(np.array([-1.0, 2.0, -1.0]), False) == (1.0, 0.0)  # double root: rate 0
    assert first_crossing(np.array([-1.0, 1.0, -1.0]), False) is None  # never reached
    assert first_crossing(np.array([0.0, -2.0, 1.0]), True) == (2.0, 2.0)  # return to own guard
    assert first_crossing(np.array([0.0, -2.0, -1.0]), True) is None
    assert first_crossing(np.array([-2.0, 1.0]), False) == (2.0, 1.0)
    cubic = first_crossing(np.array([-6.0, 11.0, -6.0, 1.0]), False)  # (t-1)(t-2)(t-3)
    assert cubic is not None
    t, rate = cubic
    assert t == pytest.approx(1.0) and rate == pytest.approx(2.0)


def _wedge_states(theta: float, count: int, rng: np.random.Generator) -> list[tuple]:
    """Post-impact states on a random edge with random small edge deviations."""
    out: list[tuple] = []
    while len(out) < count:
        edge = "right" if rng.random() < 0.5 else "left"
        mu_r, mu_l = rng.uniform(-0.05, 0.05, 2)
        ang = theta + (mu_r if edge == "right" else mu_l)
        d = np.array([np.sin(ang), np.cos(ang)]) if edge == "right" else np.array([-np.sin(ang), np.cos(ang)])
        n_out = wedge_sim.normals(theta, mu_r, mu_l)[edge]
        p = rng.uniform(0.05, 2.5) * d
        v = rng.normal(size=2) * 2.0
        if v @ n_out >= -1e-3:
            v = v - 2 * (v @ n_out + 0.5) * n_out  # make it leave the edge
        out.append((edge, p, v, mu_r, mu_l))
    return out


@pytest.mark.parametrize("theta_deg", [30.0, 45.0, 60.0])
def test_wedge_flight_matches_exact_simulator(theta_deg: float) -> None:
    """>= 10,000 states over the three angles: first edge, time and pre-impact state to 1e-12."""
    theta = np.radians(theta_deg)
    rng = np.random.default_rng(int(theta_deg))
    fe = FlightEvaluator(WEDGE)
    p = np.array([1.0, theta])
    worst = 0.0
    for edge, q, v, mu_r, mu_l in _wedge_states(theta, 3400, rng):
        ref = wedge_sim.fly(q, v, g=1.0, theta=theta, mu_r=mu_r, mu_l=mu_l, start=edge)
        got = fe(q, v, np.array([mu_r, mu_l]), p, start_guard=edge)
        assert ref is not None and got.status == OK, got.message
        assert got.guard == ref[0]
        assert got.t is not None and got.q is not None and got.qd is not None
        worst = max(worst, _rel([got.t, *got.q, *got.qd], [ref[1], *ref[2], *ref[3]]))
    assert worst <= 1e-12, worst


@pytest.mark.parametrize("theta_deg", [30.0, 45.0, 60.0])
def test_wedge_poincare_matches_exact_simulator(theta_deg: float) -> None:
    """First-guard-hit Poincaré map with moving edges (mu, mu_dot) against the simulator."""
    theta = np.radians(theta_deg)
    rng = np.random.default_rng(100 + int(theta_deg))
    pmap = PoincareMap(WEDGE, None)
    p = np.array([1.0, theta])
    worst, checked = 0.0, 0
    for edge, q, v, mu_r, mu_l in _wedge_states(theta, 1200, rng):
        rates = rng.normal(size=2) * 0.2
        ref = wedge_sim.step(
            q, v, g=1.0, theta=theta, mu_r=mu_r, mu_l=mu_l, mu_r_dot=rates[0], mu_l_dot=rates[1], start=edge
        )
        got = pmap(np.concatenate([q, v]), [mu_r, mu_l], [([mu_r, mu_l], rates)], p)
        assert ref is not None
        if got.status != OK:
            # Only an edge receding faster than the ball arrives may refuse: no impact.
            n = wedge_sim.normals(theta, mu_r, mu_l)[ref.edge]
            omega = -rates[0] if ref.edge == "right" else rates[1]
            relative = float((ref.v_minus - omega * np.array([-ref.p[1], ref.p[0]])) @ n)
            assert got.status == NO_IMPACT and relative <= 0, got.message
            continue
        assert got.guards == [ref.edge] and got.x is not None
        worst = max(worst, _rel(got.x, np.concatenate([ref.p, ref.v_plus])))
        checked += 1
    assert checked >= 1100
    assert worst <= 1e-12, worst


@pytest.mark.parametrize("model", [DISK, PARABOLA], ids=lambda m: m.name)
def test_disk_flights_match_ode_with_event_location(model: derive.ImpactModel) -> None:
    """10,000 post-impact states: closed-form flight vs RK4 with bisection event location."""
    rng = np.random.default_rng(7)
    guard = model.guards[0]
    n = len(model.coordinates)
    pv = np.array(model.parameter_values)
    nu = len(model.controls)
    hfun = sp.lambdify([*model.coordinates, *model.controls, *model.parameters], guard.h)
    u = np.zeros(nu)
    # States on the guard (u = 0): pick x, theta and solve h = 0 for y; velocities leave the guard.
    count = 10_000
    x = rng.uniform(-0.8, 0.8, count)
    th = rng.uniform(-3, 3, count)
    y_of = sp.lambdify(
        [model.coordinates[0], *model.parameters],
        sp.solve(guard.h.xreplace({c: 0 for c in model.controls}), model.coordinates[1])[0],
    )
    y = np.asarray(y_of(x, *pv), dtype=float) * np.ones(count)
    vel = rng.normal(size=(count, 3)) * np.array([1.0, 2.0, 5.0])
    dh = sp.lambdify([*model.coordinates, *model.controls, *model.parameters], list(guard.dh))
    a = np.stack([np.broadcast_to(np.asarray(c, dtype=float), (count,)) for c in dh(x, y, th, *u, *pv)], axis=1)
    sig = np.sum(a * vel, axis=1)
    vel = vel - np.where(sig > -0.2, sig + 0.5, 0.0)[:, None] * a / np.sum(a * a, axis=1)[:, None]
    z0 = np.column_stack([x, y, th, vel])
    rhs = batched_rhs(model, pv)

    def g(z: np.ndarray, _rows: np.ndarray) -> np.ndarray:
        return np.asarray(hfun(z[:, 0], z[:, 1], z[:, 2], *u, *pv), dtype=float) * np.ones(z.shape[0])

    t_ref, z_ref = rk4_event_batch(rhs, g, z0, dt=2e-3, t_max=5.0)
    fe = FlightEvaluator(model)
    worst = 0.0
    for i in range(count):
        got = fe(z0[i, :n], z0[i, n:], u, pv, start_guard=guard.name)
        assert got.status == OK and np.isfinite(t_ref[i]), got.message
        assert got.q is not None and got.qd is not None
        worst = max(worst, _rel([got.t, *got.q, *got.qd], [t_ref[i], *z_ref[i]]))
    assert worst <= 1e-10, worst


def test_disk_flight_matches_scipy_solve_ivp_events() -> None:
    """A second, standard ODE reference (SciPy DOP853 with event location) on 200 states."""
    fe = FlightEvaluator(DISK)
    rng = np.random.default_rng(3)
    pv = np.array(DISK.parameter_values)
    _, r, _, g = pv
    for _ in range(200):
        u = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2)])
        xq = rng.uniform(-0.5, 0.5)
        yq = (xq * np.sin(u[0]) + r + u[1]) / np.cos(u[0])
        q = np.array([xq, yq, 0.3])
        v = np.array([rng.normal(), abs(rng.normal()) + 0.5, rng.normal()])

        def h(_t: float, z: np.ndarray, u: np.ndarray = u) -> float:
            return z[0] * np.sin(u[0]) - z[1] * np.cos(u[0]) + r + u[1]

        h.terminal, h.direction = True, 1  # type: ignore[attr-defined]
        sol = solve_ivp(
            lambda _t, z: [z[3], z[4], z[5], 0.0, -g, 0.0],
            (1e-9, 20.0),
            np.concatenate([q + v * 1e-9 + np.array([0, -0.5 * g * 1e-18, 0]), v - np.array([0, g * 1e-9, 0])]),
            method="DOP853",
            rtol=1e-13,
            atol=1e-13,
            events=h,
        )
        got = fe(q, v, u, pv, start_guard="table")
        assert got.status == OK and sol.t_events[0].size == 1
        assert got.q is not None and got.qd is not None
        assert _rel([got.t, *got.q, *got.qd], [sol.t_events[0][0], *sol.y_events[0][0]]) <= 1e-10


def test_numerical_flight_matches_solve_ivp() -> None:
    """The Dormand–Prince event flight of a pendulum against SciPy's event location (1e-8)."""
    model = zoo.n_link_pendulum(2)
    fe = FlightEvaluator(model)
    assert not fe.closed
    pv = np.array(model.parameter_values)
    args = [*model.coordinates, *model.velocities, *model.parameters]
    assert model.mechanics.accelerations is not None
    acc = sp.lambdify(args, list(model.mechanics.accelerations))
    hf = sp.lambdify([*model.coordinates, *model.parameters], model.guards[0].h)
    rng = np.random.default_rng(5)
    done = 0
    while done < 25:
        q = rng.uniform(-2.0, 2.0, 2)
        if hf(*q, *pv) > -0.01:  # start strictly above the floor
            continue
        done += 1
        v = rng.normal(size=2) * 2

        def ev(_t: float, z: np.ndarray) -> float:
            return float(hf(*z[:2], *pv))

        ev.terminal, ev.direction = True, 1  # type: ignore[attr-defined]
        sol = solve_ivp(
            lambda _t, z: [z[2], z[3], *acc(*z, *pv)],
            (0, 50),
            np.concatenate([q, v]),
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            events=ev,
        )
        got = fe(q, v, np.zeros(0), pv)
        if sol.t_events[0].size == 0:
            assert got.status == NO_IMPACT
            continue
        assert got.status == OK, got.message
        assert got.q is not None and got.qd is not None
        assert _rel([got.t, *got.q, *got.qd], [sol.t_events[0][0], *sol.y_events[0][0]]) <= 1e-8


# -------------------------------------------------------------- Jacobians


def _fd(
    pmap: PoincareMap, x: np.ndarray, up: np.ndarray, ctrl: list, step: float = 1e-6
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Central differences in x and in each impact's controls."""

    def f(xx: np.ndarray, cc: list) -> np.ndarray:
        r = pmap(xx, up, cc)
        assert r.status == OK, r.message
        assert r.x is not None
        return r.x

    jx = np.column_stack([(f(x + step * e, ctrl) - f(x - step * e, ctrl)) / (2 * step) for e in np.eye(x.size)])
    jw = []
    nu = len(up)
    for j in range(len(ctrl)):
        cols = []
        for k in range(2 * nu):
            e = np.zeros(2 * nu)
            e[k] = step
            plus = [c if i != j else (c[0] + e[:nu], c[1] + e[nu:]) for i, c in enumerate(ctrl)]
            minus = [c if i != j else (c[0] - e[:nu], c[1] - e[nu:]) for i, c in enumerate(ctrl)]
            cols.append((f(x, plus) - f(x, minus)) / (2 * step))
        jw.append(np.column_stack(cols) if cols else np.zeros((x.size, 0)))
    return jx, jw


def _casadi_map(pmap: PoincareMap) -> ca.Function:
    """The same Poincaré map rebuilt as a CasADi graph (closed-form t* formula, no IFT)."""
    model, sec = pmap.model, pmap.section
    assert sec is not None and pmap.sequence is not None
    n, nu = len(model.coordinates), len(model.controls)
    q, qd, u, p = model.coordinates, model.velocities, model.controls, model.parameters
    flow = ClosedFormFlow(model)
    steps = len(pmap.sequence)
    X = ca.SX.sym("x", pmap.dim)
    UP = ca.SX.sym("u_prev", nu)
    W = [ca.SX.sym(f"w{j}", 2 * nu) for j in range(steps)]
    P = ca.DM(model.parameter_values)
    full = [sec.solution if c == sec.eliminate else c for c in q] + list(model.velocities)
    lift = casadi_callable([*sec.state, *u, *p], full)
    z = lift(*[X[i] for i in range(pmap.dim)], *[UP[i] for i in range(nu)], *[P[i] for i in range(len(p))])
    acc = casadi_callable(list(p), list(flow.acceleration))(*[P[i] for i in range(len(p))])
    for j, gname in enumerate(pmap.sequence):
        uj = [W[j][i] for i in range(nu)]
        udj = [W[j][nu + i] for i in range(nu)]
        c0, c1, c2 = casadi_callable([*q, *qd, *u, *p], list(flow.guard_times[gname].coeffs))(
            *z, *uj, *[P[i] for i in range(len(p))]
        )
        disc = c1 * c1 - 4 * c0 * c2
        t = ca.if_else(c1 >= 0, -2 * c0 / (c1 + ca.sqrt(disc)), (-c1 + ca.sqrt(disc)) / (2 * c2))
        q1 = [z[i] + z[n + i] * t + 0.5 * acc[i] * t * t for i in range(n)]
        qd1 = [z[n + i] + acc[i] * t for i in range(n)]
        law = derive_reset(model, gname)
        qd_plus = casadi_callable(law.args, list(law.qd_plus))(*q1, *qd1, *uj, *udj, *[P[i] for i in range(len(p))])
        z = [*q1, *qd_plus]
    keep = [i for i, c in enumerate(q) if c != sec.eliminate] + list(range(n, 2 * n))
    out = sx([z[i] for i in keep])
    return ca.Function("P", [X, UP, *W], [out, ca.jacobian(out, X), *[ca.jacobian(out, w) for w in W]])


CASES = [
    # Between impacts each edge only opens further, so every flight starts strictly inside
    # the guards it has not just left (at equal controls the map is one-sided in u).
    (
        WEDGE,
        ["left", "right"],
        [0.0, 0.0],
        [1.0, -1.0, 1.5],
        [([0.01, 0.02], [0.1, -0.2]), ([0.03, 0.025], [0.3, 0.1])],
    ),
    (DISK, ["table"], [0.0, 0.0], [0.1, 0.2, 0.3, 2.0, 1.0], [([0.1, -0.05], [0.2, 0.3])]),
    (PARABOLA, ["surface"], [], [0.2, 0.1, 0.4, 3.0, 5.0], [([], [])]),
]


@pytest.mark.parametrize("model, seq, up, x, ctrl", CASES, ids=lambda c: getattr(c, "name", None))
def test_poincare_jacobians_match_fd_and_casadi(model, seq, up, x, ctrl) -> None:
    pmap = PoincareMap(model, seq)
    x = np.array(x, dtype=float)
    up = np.array(up, dtype=float)
    ctrl = [(np.array(a, dtype=float), np.array(b, dtype=float)) for a, b in ctrl]
    res = pmap(x, up, ctrl, jacobian=True)
    assert res.status == OK, res.message
    assert res.x is not None and res.jac_x is not None
    jx_fd, jw_fd = _fd(pmap, x, up, ctrl)
    assert _rel(res.jac_x, jx_fd) <= 1e-6
    for got, ref in zip(res.jac_controls, jw_fd, strict=True):
        assert _rel(got, ref) <= 1e-6
    f = _casadi_map(pmap)
    out = f(x, up, *[np.concatenate(c) for c in ctrl])
    assert _rel(res.x, np.array(out[0]).ravel()) <= 1e-13
    assert _rel(res.jac_x, np.array(out[1])) <= 1e-10
    for got, ref in zip(res.jac_controls, out[2:], strict=True):
        assert _rel(got, np.array(ref)) <= 1e-10


def test_numerical_flight_jacobian_matches_fd() -> None:
    """Variational equations + saltation form against central differences along the section."""
    model = zoo.n_link_pendulum(2)
    pmap = PoincareMap(model, None)
    pv = model.parameter_values
    l1, l2, d = pv[1], pv[3], pv[5]
    q1 = 0.5
    q2 = float(np.arccos((d - l1 * np.cos(q1)) / l2))
    x = np.array([q1, q2, 1.0, 1.0])
    res = pmap(x, [], [([], [])], jacobian=True)
    assert res.status == OK and res.jac_x is not None
    a = np.array([-l1 * np.sin(q1), -l2 * np.sin(q2)])
    tangent = np.array([a[1], -a[0]]) / np.linalg.norm(a)
    for e in [np.concatenate([tangent, [0, 0]]), np.array([0, 0, 1.0, 0]), np.array([0, 0, 0, 1.0])]:
        h = 1e-6
        d1 = (pmap(x + h * e, [], [([], [])]).x - pmap(x - h * e, [], [([], [])]).x) / (2 * h)  # type: ignore[operator]
        assert _rel(res.jac_x @ e, d1) <= 1e-6


# ------------------------------------------------------------- bad input


def test_flight_statuses() -> None:
    fe = FlightEvaluator(DISK)
    pv = np.array(DISK.parameter_values)
    on = np.array([0.0, 0.1, 0.0])
    assert fe(on, [0, 1, 0], [0, 0], pv, start_guard="table").status == OK
    r = fe(on, [0, np.nan, 0], [0, 0], pv)
    assert r.status == DOMAIN and "non-finite" in r.message
    r = fe([0.0, 0.0, 0.0], [0, 1, 0], [0, 0], pv)
    assert r.status == DOMAIN and "beyond guard 'table'" in r.message
    # Without gravity a ball moving up never comes back.
    no_g = pv.copy()
    no_g[3] = 0.0
    r = fe([0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0, 0], no_g)
    assert r.status == NO_IMPACT and r.message == "never reaches a guard"
    # Sliding along the table (dh(q_dot) = 0) is a tangential contact at the start
    # (derive/tolerances.py): GRAZING at t = 0.
    r = fe([0.0, 0.1, 0.0], [1.0, 0.0, 0.0], [0, 0], no_g, start_guard="table")
    assert r.status == GRAZING and r.t == 0.0 and "grazing" in r.message
    # On the table and moving into it: in the impact set, not the flow set: DOMAIN (reset first).
    r = fe([0.0, 0.1, 0.0], [0.3, -1.0, 0.0], [0, 0], pv)
    assert r.status == DOMAIN and "moves into it" in r.message
    # A control that makes the guard unreachable: the table turned past vertical
    # (u = 2 rad) overhangs; a ball moving away from its underside falls away for ever.
    u_over = 2.0
    away = -np.array([np.sin(u_over), -np.cos(u_over), 0.0])
    r = fe([-1.0, 0.0, 0.0], away, [u_over, 0.0], pv)
    assert r.status == NO_IMPACT and r.message == "never reaches a guard"
    pm = PoincareMap(DISK, None)
    on_table = [-pv[1] / np.sin(u_over), 0.0, 0.0]
    r2 = pm([*on_table, *away], [u_over, 0.0], [([u_over, 0.0], [0.0, 0.0])])
    assert r2.status == NO_IMPACT and "never reaches a guard" in r2.message
    # A double root: with gravity pointing up (g = -2) a ball falling at 1 onto the
    # parabola's vertex stops exactly on the surface (c0 = -1/4, c1 = 1, c2 = -1, D = 0).
    pf = FlightEvaluator(PARABOLA)
    pp = np.array([1.0, 0.125, 0.005, -2.0, 1.0])
    r = pf([0.0, 0.375, 0.0], [0.0, -1.0, 0.0], [], pp)
    assert r.status == GRAZING and "grazing" in r.message


def test_poincare_statuses() -> None:
    pmap = PoincareMap(WEDGE, ["left", "right"])
    ok = pmap([1.0, -1.0, 1.5], [0, 0], [([0, 0], [0, 0]), ([0, 0], [0, 0])])
    assert ok.status == OK
    # Leaving the right edge outward is not a post-impact state.
    r = pmap([1.0, 1.0, -1.5], [0, 0], [([0, 0], [0, 0]), ([0, 0], [0, 0])])
    assert r.status == DOMAIN and "off the section" in r.message
    # A steep drop along the right edge comes back to it first: the sequence is broken.
    r = pmap([1.0, -0.1, 0.1], [0, 0], [([0, 0], [0, 0]), ([0, 0], [0, 0])])
    assert r.status == OTHER_GUARD and "before 'left'" in r.message
    r = pmap([1.0, -1.0, np.inf], [0, 0], [([0, 0], [0, 0]), ([0, 0], [0, 0])])
    assert r.status == DOMAIN
    with pytest.raises(ValueError, match="x: expected 3 values"):
        pmap([1.0, -1.0], [0, 0], [([0, 0], [0, 0]), ([0, 0], [0, 0])])
    with pytest.raises(ValueError, match="controls: expected 2"):
        pmap([1.0, -1.0, 1.5], [0, 0], [([0, 0], [0, 0])])
    full = PoincareMap(WEDGE, None)
    r = full([0.5, 2.0, 0.0, 1.0], [0, 0], [([0, 0], [0, 0])])
    assert r.status == DOMAIN and "lies on no guard" in r.message


def test_sections() -> None:
    sec = make_section(DISK, "table")
    assert sec.eliminate.name == "y"
    assert [s.name for s in sec.state] == ["x", "theta", "x_dot", "y_dot", "theta_dot"]
    sec = make_section(DISK, "table", eliminate="x")
    assert sec.eliminate.name == "x"
    with pytest.raises(derive.ModelError, match="cannot eliminate 'theta'"):
        make_section(DISK, "table", eliminate="theta")
    with pytest.raises(derive.ModelError, match="not linear in any coordinate"):
        make_section(zoo.n_link_pendulum(2), "floor")
    assert make_section(PARABOLA, "surface").eliminate.name == "y"

"""Guards and forces that depend on the time t (issue 16 §2), on field models beyond the papers:
the ball on a vibrating table (the built-in vibrating_table), a forced, damped impact
oscillator against a stop, and a pendulum striking a wall that oscillates in time.

Independent checks: the right-hand sides, guards and impact laws below are written out by hand
from the physics; SciPy's DOP853 with events integrates the forced flights from their start
time t0; the vibrating table's return map is written by hand (the ballistic flight, the first
root of the table-height equation by brentq, Newton's law in the table's frame); its period-one
orbits and their multipliers from impactgen's numerical orbit analysis are compared with the
closed forms that verify/zoo/vibrating_table.py derives symbolically from the model, over a range of
Gamma = A omega^2 / g and of e, and the first period doubling is located by bisection on
impactgen's multipliers; Holmes' (1982) high-bounce map is iterated numerically for its own
closed forms.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import derive
from derive.impact import derive_reset
from derive.orbits import find_periodic_orbit, poincare_step
from derive.poincare import FlightEvaluator, PoincareMap
from impactgen.runtime import codegen, compiled
from impactgen.runtime.cbuild import compiler
from tests.cli_runner import run_cli
from tests.paths import ROOT
from verify.agreement_core import casadi_module
from verify.zoo.vibrating_table import PeriodOne, holmes_period_one, period_one

TABLE = ROOT / "derive" / "models" / "vibrating_table.toml"
OK = codegen.STATUS["IMPACTGEN_OK"]
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")

OSCILLATOR = """
name = "forced_stop"
description = "a damped oscillator driven by F cos(omega t), striking a stop x = a (Newton, e)"
coordinates = ["x"]
lagrangian = "m/2*x_dot**2 - k/2*x**2"
dissipation = "c/2*x_dot**2"
period = "2*pi/omega"
[parameters]
m = 1.0
k = 4.0
c = 0.1
F = 1.5
omega = 2.5
a = 0.4
e = 0.8
[forces]
x = "F*cos(omega*t)"
[[guards]]
name = "stop"
h = "x - a"
law = "newton"
restitution = "e"
"""

SHAKEN_WALL = """
name = "pendulum_shaken_wall"
description = "a pendulum striking a wall at x = d + B sin(omega t) (Newton, e)"
coordinates = ["th"]
lagrangian = "m*l**2/2*th_dot**2 + m*g*l*cos(th)"
[parameters]
m = 0.7
l = 1.2
g = 9.81
d = 0.5
B = 0.05
omega = 6.0
e = 0.6
[[guards]]
name = "wall"
h = "l*sin(th) - d - B*sin(omega*t)"
law = "newton"
restitution = "e"
"""


def _params(model: derive.ImpactModel) -> dict[str, float]:
    return {s.name: v for s, v in model.defaults.items()}


# ------------------------------------------------------------------ the file format and the laws


def test_time_in_the_file_format() -> None:
    """t is read in guards and forces; the period is an expression in the parameters; models
    without t keep their hash (the canonical form gains a period only when one is declared)."""
    table = derive.load(TABLE)
    assert table.time is not None and table.time.name == "t"
    assert table.period is not None
    assert float(table.period.subs(table.defaults)) == pytest.approx(0.2)
    assert "period" in table.canonical()
    osc = derive.loads(OSCILLATOR)
    assert osc.time is not None and osc.time in osc.mechanics.forcing[0].free_symbols
    wall = derive.loads(SHAKEN_WALL)
    assert wall.time is not None and wall.period is None
    assert derive.load_builtin("bouncing_disk").time is None
    assert "period" not in derive.load_builtin("bouncing_disk").canonical()


def test_the_guards_motion_enters_newtons_law() -> None:
    """The guard's dh/dt enters the Newton law as a control's rate does: on the vibrating table
    the ball leaves at v+ = V - e (v- - V), V = A omega cos(omega t) the table's velocity; on the
    shaken wall the normal rate sigma = l cos(th) th_dot - B omega cos(omega t) reverses to
    -e sigma, the impulse along M^-1 dh = cos(th) / (m l)."""
    rng = np.random.default_rng(3)
    table = derive.load(TABLE)
    p = _params(table)
    law = derive_reset(table, "table")
    assert law.kind == "moving" and law.time
    fn = sp.lambdify(law.args, law.qd_plus[0])
    for _ in range(10):
        t, vm = rng.uniform(0, 1), rng.uniform(-3, 0)
        big_v = p["A"] * p["omega"] * math.cos(p["omega"] * t)
        y = p["A"] * math.sin(p["omega"] * t)
        got = fn(y, vm, t, *table.parameter_values)
        assert got == pytest.approx(big_v - p["e"] * (vm - big_v), rel=1e-13, abs=1e-13)
    wall = derive.loads(SHAKEN_WALL)
    p = _params(wall)
    law = derive_reset(wall, "wall")
    fn = sp.lambdify(law.args, law.qd_plus[0])
    for _ in range(10):
        t, wd = rng.uniform(0, 2), rng.uniform(0.5, 3)
        th = math.asin((p["d"] + p["B"] * math.sin(p["omega"] * t)) / p["l"])
        sigma = p["l"] * math.cos(th) * wd - p["B"] * p["omega"] * math.cos(p["omega"] * t)
        want = wd - (1 + p["e"]) * sigma / (p["l"] * math.cos(th))
        assert fn(th, wd, t, *wall.parameter_values) == pytest.approx(want, rel=1e-12)


@needs_cc
def test_the_generated_functions_read_the_time() -> None:
    """The generated ABI of a model in t: the guard and the reset take t after u_dot, the flight
    takes t0, the impact map's full state is (q, q_dot, t) (NAME_NZ = 2 NQ + 1); the C reset
    against Newton's law written by hand."""
    model = derive.load(TABLE)
    lib = compiled.library(model)
    assert lib.manifest["abi"]["NZ"] == 3
    fns = lib.functions
    assert [a["name"] for a in fns["vibrating_table_table_reset"]["inputs"]] == ["q", "qd_minus", "u", "ud", "t", "p"]
    assert [a["name"] for a in fns["vibrating_table_table_h"]["inputs"]] == ["q", "u", "t", "p"]
    assert [a["name"] for a in fns["vibrating_table_flight"]["inputs"]] == ["q0", "qd0", "u", "t0", "p"]
    p = _params(model)
    t, vm = 0.37, -1.1
    y = p["A"] * math.sin(p["omega"] * t)
    big_v = p["A"] * p["omega"] * math.cos(p["omega"] * t)
    out = lib.call("vibrating_table_table_reset", [y], [vm], [], [], [t], model.parameter_values)
    assert out.status == OK
    assert out.outputs["qd_plus"][0] == pytest.approx(big_v - p["e"] * (vm - big_v), rel=1e-14)


# ------------------------------------------------------------------------------------- flights


def _oscillator_rhs(p: dict[str, float]):
    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        x, v = z
        return np.array([v, (-p["k"] * x - p["c"] * v + p["F"] * math.cos(p["omega"] * t)) / p["m"]])

    return rhs


def _scipy_hit(rhs, guard, z0: np.ndarray, t0: float) -> tuple[float, np.ndarray]:
    def ev(t: float, z: np.ndarray) -> float:
        return float(guard(t, z))

    ev.terminal, ev.direction = True, 1  # type: ignore[attr-defined]
    sol = solve_ivp(rhs, (t0, t0 + 30.0), z0, method="DOP853", rtol=1e-13, atol=1e-13, events=[ev])
    assert sol.t_events[0].size, "SciPy's flight does not reach the guard"
    return float(sol.t_events[0][0]), sol.y_events[0][0]


def test_a_forced_flight_from_t0_against_scipy() -> None:
    """The flight of the driven oscillator from (x0, v0) at t0: the impact time and state against
    SciPy on the hand-written equation, and d z1 / d t0, d t* / d t0 and d z1 / d z0 (the
    sensitivity S_t' = Df S_t + df/dt and the saltation with h_t) against central differences."""
    model = derive.loads(OSCILLATOR)
    p = _params(model)
    fe = FlightEvaluator(model)
    pv = np.array(model.parameter_values)
    rhs = _oscillator_rhs(p)

    def hand(z0: np.ndarray, t0: float) -> tuple[float, np.ndarray]:
        return _scipy_hit(rhs, lambda _t, z: z[0] - p["a"], z0, t0)

    h = 1e-6
    for z0, t0 in ((np.array([0.0, 0.3]), 0.4), (np.array([-0.3, 0.0]), 1.9), (np.array([0.1, -0.5]), -0.7)):
        res = fe(z0[:1], z0[1:], [], pv, jacobian=True, t0=t0)
        assert res.status == 0, res.message
        t_hit, z1 = hand(z0, t0)
        assert res.t is not None and res.q is not None and res.qd is not None
        assert t0 + res.t == pytest.approx(t_hit, abs=1e-9)
        np.testing.assert_allclose(np.concatenate([res.q, res.qd]), z1, atol=1e-9)
        (tp, zp), (tm, zm) = hand(z0, t0 + h), hand(z0, t0 - h)
        assert res.jac_t0 is not None and res.dt_dt0 is not None and res.jac_z is not None
        np.testing.assert_allclose(res.jac_t0, (zp - zm) / (2 * h), rtol=1e-6, atol=1e-6)
        # the flight time's gradient: t* = t_hit - t0
        assert res.dt_dt0 == pytest.approx(((tp - (t0 + h)) - (tm - (t0 - h))) / (2 * h), abs=1e-6)
        for k in range(2):
            dz = np.zeros(2)
            dz[k] = h
            fd = (hand(z0 + dz, t0)[1] - hand(z0 - dz, t0)[1]) / (2 * h)
            np.testing.assert_allclose(res.jac_z[:, k], fd, rtol=1e-6, atol=1e-6)
        if compiler() is None:
            continue
        # The compiled impact map on (x, x_dot, t): the flight, the stop's Newton law, and J_z's
        # last column d z_next / d t0 (the clock row: d t_hit / d t0 = 1 + d t* / d t0).
        c = compiled.impact_map(model)(np.concatenate([z0, [t0]]), [], [], pv, jacobian=True)
        assert c.status == OK and c.J_z is not None
        np.testing.assert_allclose(c.z, [z1[0], -p["e"] * z1[1], t_hit], atol=1e-9)
        want_t0 = np.array([(zp[0] - zm[0]) / (2 * h), -p["e"] * (zp[1] - zm[1]) / (2 * h), (tp - tm) / (2 * h)])
        np.testing.assert_allclose(c.J_z[:, 2], want_t0, rtol=1e-6, atol=1e-6)


def test_the_casadi_flow_from_t0(tmp_path: Path) -> None:
    """CasADi's NAME_flow(T, z0, u, t0, p) where the forces read t, against SciPy from t0."""
    model = derive.loads(OSCILLATOR)
    out = tmp_path / model.name
    codegen.write_atomic(codegen.render(model), out)
    flow = casadi_module(out, model.name).functions()[f"{model.name}_flow"]
    assert flow.name_in() == ["T", "z0", "u", "t0", "p"]
    rhs = _oscillator_rhs(_params(model))
    z0 = np.array([0.1, -0.4])
    for t0, dur in ((0.0, 0.8), (1.3, 0.5), (-2.0, 1.1)):
        got = np.array(flow(dur, z0, ca.DM.zeros(0, 1), t0, model.parameter_values)).ravel()
        sol = solve_ivp(rhs, (t0, t0 + dur), z0, method="DOP853", rtol=1e-13, atol=1e-13)
        assert np.max(np.abs(got - sol.y[:, -1])) <= 1e-8


def test_the_oscillators_phase_map_against_a_hand_written_one() -> None:
    """The Poincaré map on the stop with the phase as a state, (x_dot, t) -> (x_dot', t' mod T),
    and its Jacobian against the hand-written map (SciPy flight, Newton's law at a fixed stop)."""
    model = derive.loads(OSCILLATOR)
    p = _params(model)
    pm = PoincareMap(model, ["stop"])
    assert pm.state_names == ["x_dot", "t"]
    period = 2 * math.pi / p["omega"]
    assert pm.period() == pytest.approx(period)
    rhs = _oscillator_rhs(p)

    def hand(x: np.ndarray) -> np.ndarray:
        t1, z1 = _scipy_hit(rhs, lambda _t, z: z[0] - p["a"], np.array([p["a"], x[0]]), x[1])
        return np.array([-p["e"] * z1[1], t1 - period * math.floor(t1 / period + 0.5)])

    x = np.array([-0.9, 0.3])
    res = pm(x, [], [([], [])], jacobian=True)
    assert res.status == 0, res.message
    assert res.x is not None and res.jac_x is not None
    np.testing.assert_allclose(res.x, hand(x), atol=1e-9)
    assert -period / 2 <= res.x[1] < period / 2
    h = 1e-6
    for k in range(2):
        dx = np.zeros(2)
        dx[k] = h
        np.testing.assert_allclose(res.jac_x[:, k], (hand(x + dx) - hand(x - dx)) / (2 * h), rtol=1e-6, atol=1e-6)


# ------------------------------------------------------------------------- the vibrating table


def _table_map(p: dict[str, float]):
    """(v, phi) -> (v', phi'), written from the physics: the ball leaves the table at height
    A sin(omega phi) with velocity v, flies ballistically until it meets the table again from
    above (the first root of the height difference, bracketed on a fine grid, refined by
    brentq), and leaves with v' = V - e (v- - V), V the table's velocity there."""
    g, amp, om, e = p["g"], p["A"], p["omega"], p["e"]
    period = 2 * math.pi / om

    def step(x: np.ndarray) -> np.ndarray:
        v, ph = float(x[0]), float(x[1])
        y0 = amp * math.sin(om * ph)

        def gap(tau: float) -> float:
            return y0 + v * tau - g * tau * tau / 2 - amp * math.sin(om * (ph + tau))

        grid = np.linspace(1e-9, 2 * abs(v) / g + 4 * period, 40_001)
        vals = np.array([gap(s) for s in grid])
        k = int(np.argmax(vals < 0))
        assert vals[k] < 0 <= vals[k - 1], "the ball does not come back to the table"
        tau = brentq(gap, grid[k - 1], grid[k], xtol=1e-15, rtol=1e-15)
        t1 = ph + tau
        vt = amp * om * math.cos(om * t1)
        v1 = vt - e * ((v - g * tau) - vt)
        return np.array([v1, t1 - period * math.floor(t1 / period + 0.5)])

    return step


def _with(model: derive.ImpactModel, **values: float) -> list[float]:
    p = dict(_params(model), **values)
    return [p[s.name] for s in model.parameters]


def test_the_table_map_against_a_hand_written_one() -> None:
    """PoincareMap on the vibrating table, state (y_dot, phase), against the hand-written map at
    states that bounce within one period and over several, and its Jacobian against central
    differences of the hand-written map."""
    model = derive.load(TABLE)
    pm = PoincareMap(model, ["table"])
    assert pm.state_names == ["y_dot", "t"]
    hand = _table_map(_params(model))
    h = 1e-7
    for x in (np.array([0.9, 0.01]), np.array([1.4, -0.05]), np.array([2.3, 0.08]), np.array([0.5, 0.03])):
        res = pm(x, [], [([], [])], jacobian=True)
        assert res.status == 0, res.message
        assert res.x is not None and res.jac_x is not None
        np.testing.assert_allclose(res.x, hand(x), rtol=1e-10, atol=1e-11)
        for k in range(2):
            dx = np.zeros(2)
            dx[k] = h
            fd = (hand(x + dx) - hand(x - dx)) / (2 * h)
            np.testing.assert_allclose(res.jac_x[:, k], fd, rtol=2e-6, atol=2e-6)
    if compiler() is None:
        return
    rc = compiled.poincare_step(model, backend="c")  # the generated impact map on (y, y_dot, t)
    assert rc.backend == "c" and rc.names == ["y_dot", "t"]
    for x in (np.array([0.9, 0.01]), np.array([2.3, 0.08])):
        x1, jac = rc.step(x)
        res = pm(x, [], [([], [])], jacobian=True)
        assert res.x is not None and res.jac_x is not None
        np.testing.assert_allclose(x1, hand(x), rtol=1e-10, atol=1e-11)
        np.testing.assert_allclose(jac, res.jac_x, rtol=1e-8, atol=1e-9)


@pytest.fixture(scope="module")
def closed_forms() -> tuple[derive.ImpactModel, PeriodOne]:
    model = derive.load(TABLE)
    return model, period_one(model)


def _eval(expr: sp.Expr, model: derive.ImpactModel, gamma: float, e: float, po: PeriodOne) -> float:
    names = {s.name: s for s in model.parameters}
    return float(
        sp.N(
            expr.subs({po.gamma: gamma, names["e"]: e, **{names[k]: v for k, v in _params(model).items() if k != "e"}})
        )
    )


def test_the_closed_forms_as_printed(closed_forms: tuple[derive.ImpactModel, PeriodOne]) -> None:
    """The forms derived from the model are the ones verify/zoo/vibrating_table.py's docstring and
    the README print: v* = g n T / 2, cos(omega phi*) = Gamma_n / Gamma, Gamma_n = pi (1 - e)/(1 + e),
    det = e^2, trace = 1 + e^2 -+ (1 + e)^2 sqrt(Gamma^2 - Gamma_n^2), and the flip at
    sqrt(Gamma_n^2 + (2 (1 + e^2) / (1 + e)^2)^2) (sympy.simplify of each difference is 0)."""
    model, po = closed_forms
    s = {x.name: x for x in model.parameters}
    e, g, om = s["e"], s["g"], s["omega"]
    gam = po.gamma
    gn = sp.pi * (1 - e) / (1 + e)
    root = sp.sqrt(gam**2 - gn**2)
    printed = {
        "velocity": g * (2 * sp.pi / om) / 2,
        "cos_phase": gn / gam,
        "threshold": gn,
        "det": e**2,
        "trace": 1 + e**2 - (1 + e) ** 2 * root,
        "trace_other": 1 + e**2 + (1 + e) ** 2 * root,
        "flip": sp.sqrt(gn**2 + (2 * (1 + e**2) / (1 + e) ** 2) ** 2),
    }
    for name, want in printed.items():
        got = getattr(po, name)
        diff = sp.simplify(got - want)
        if diff != 0:  # square roots of squares: compare at sampled parameters instead
            for gv, ev in ((1.3, 0.5), (2.0, 0.3), (1.7, 0.8)):
                assert _eval(got - want, model, gv, ev, po) == pytest.approx(0.0, abs=1e-12), name


@pytest.mark.parametrize("e", [0.3, 0.5, 0.8])
def test_period_one_orbits_along_gamma(e: float, closed_forms: tuple[derive.ImpactModel, PeriodOne]) -> None:
    """For Gamma between the threshold and beyond the first period doubling, impactgen's orbit
    analysis (Newton on the Poincaré map from a perturbed start) finds both period-one orbits at
    the closed-form point, with the closed-form trace and determinant of their multipliers."""
    model, po = closed_forms
    gn = math.pi * (1 - e) / (1 + e)
    flip = math.sqrt(gn**2 + (2 * (1 + e * e) / (1 + e) ** 2) ** 2)
    p = _params(model)
    g, om = p["g"], p["omega"]
    v_star = g * math.pi / om
    for gamma in np.linspace(gn * 1.02, flip * 1.1, 4):
        rp = poincare_step(model, parameters=_with(model, A=gamma * g / om**2, e=e))
        for branch, sign in (("stable", 1.0), ("saddle", -1.0)):
            ph = sign * math.acos(gn / gamma) / om
            orbit = find_periodic_orbit(rp.step, np.array([v_star * 1.01, ph * 0.97]), 1, roundoff=rp.roundoff)
            np.testing.assert_allclose(orbit.points[0], [v_star, ph], rtol=1e-9, atol=1e-9)
            mono = orbit.monodromy
            trace = _eval(po.trace if branch == "stable" else po.trace_other, model, gamma, e, po)
            assert np.trace(mono) == pytest.approx(trace, abs=1e-7), (branch, gamma)
            assert np.linalg.det(mono) == pytest.approx(e * e, abs=1e-8)
            radius = max(abs(orbit.multipliers))
            if branch == "saddle":
                assert radius > 1
            else:
                assert (radius < 1) == (gamma < flip)


def test_the_first_period_doubling(closed_forms: tuple[derive.ImpactModel, PeriodOne]) -> None:
    """Bisection on Gamma for the multiplier -1 of impactgen's stable period-one orbit lands on the
    closed-form flip; just beyond it impactgen finds a stable period-two orbit (two distinct
    impact phases), and the closed form is not Holmes' high-bounce value, which iterating Holmes'
    map confirms."""
    model, po = closed_forms
    p = _params(model)
    g, om, e = p["g"], p["omega"], p["e"]
    gn = math.pi * (1 - e) / (1 + e)
    want = _eval(po.flip, model, 0.0, e, po)

    def smallest(gamma: float) -> float:
        rp = poincare_step(model, parameters=_with(model, A=gamma * g / om**2))
        start = np.array([g * math.pi / om, math.acos(gn / gamma) / om])
        orbit = find_periodic_orbit(rp.step, start, 1, roundoff=rp.roundoff)
        return float(min(m.real for m in orbit.multipliers)) if np.all(np.isreal(orbit.multipliers)) else 0.0

    lo, hi = 1.4, 1.7
    assert smallest(lo) > -1 > smallest(hi)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if smallest(mid) > -1 else (lo, mid)
    assert 0.5 * (lo + hi) == pytest.approx(want, abs=1e-7)
    assert want == pytest.approx(1.5268237, abs=1e-7)
    gamma = want * 1.01
    rp = poincare_step(model, parameters=_with(model, A=gamma * g / om**2))
    x1 = np.array([g * math.pi / om, math.acos(gn / gamma) / om])
    orbit1 = find_periodic_orbit(rp.step, x1, 1, roundoff=rp.roundoff)
    assert min(orbit1.multipliers.real) < -1  # the period-one orbit has flipped
    x = orbit1.points[0] + np.array([0.0, 1e-5])
    assert rp.value is not None
    for _ in range(400):  # the run leaves it for the attracting period-two orbit
        x = rp.value(x)
    orbit2 = find_periodic_orbit(rp.step, x, 2, roundoff=rp.roundoff)
    assert abs(orbit2.points[0][1] - orbit2.points[1][1]) > 1e-4  # a genuine period two
    assert max(abs(orbit2.multipliers)) < 1
    # Holmes' high-bounce map: same threshold, flip at sqrt(Gamma_n^2 + 1).
    threshold, det, holmes_flip = holmes_period_one()
    es = sp.Symbol("e", positive=True)
    assert float(threshold.subs(es, e)) == pytest.approx(gn, rel=1e-14)
    holmes = float(holmes_flip.subs(es, e))
    assert holmes == pytest.approx(math.sqrt(gn**2 + 1), rel=1e-14)
    assert want - holmes > 0.07

    def holmes_trace(gam: float) -> tuple[float, float]:
        gamma_h = 2 * (1 + e) * gam
        v = 2 * math.pi
        phi1 = math.pi + math.acos((1 - e) * v / gamma_h)  # gamma cos(phi1) = -(1 - e) v, sin(phi1) < 0
        jac = np.array([[1.0, 1.0], [gamma_h * math.sin(phi1), e + gamma_h * math.sin(phi1)]])
        phi0 = phi1 - v
        nxt = np.array([phi0 + v, e * v - gamma_h * math.cos(phi0 + v)])
        assert nxt[1] == pytest.approx(v, rel=1e-12)  # a fixed point of Holmes' map
        return float(np.trace(jac)), float(np.linalg.det(jac))

    tr, dt = holmes_trace(holmes)
    assert tr == pytest.approx(-(1 + dt), abs=1e-12) and dt == pytest.approx(float(det.subs(es, e)))


def test_below_the_threshold_there_is_no_period_one_orbit(closed_forms: tuple[derive.ImpactModel, PeriodOne]) -> None:
    """Gamma < Gamma_n: cos(omega phi*) > 1, and Newton on impactgen's map finds no fixed point."""
    from derive.orbits import MapFailure, NoFixedPointError

    model, po = closed_forms
    p = _params(model)
    g, om, e = p["g"], p["omega"], p["e"]
    gamma = 0.9 * math.pi * (1 - e) / (1 + e)
    assert _eval(po.cos_phase, model, gamma, e, po) > 1
    rp = poincare_step(model, parameters=_with(model, A=gamma * g / om**2))
    with pytest.raises((NoFixedPointError, MapFailure)):
        find_periodic_orbit(rp.step, np.array([g * math.pi / om, 0.0]), 1, roundoff=rp.roundoff)


def test_stability_cli_on_the_vibrating_table() -> None:
    """``impactgen stability`` on a time-dependent model: the compiled map with the phase, the
    period-one orbit, its multipliers (modulus e each) and the verdict."""
    out = run_cli("stability", str(TABLE), "--start", "0.9,0.015", "--bounces", "300")
    assert out.returncode == 0, out.stderr
    assert "state (y_dot, t)" in out.stdout
    assert "point 0: y_dot = 0.981000, t = 0.016579" in out.stdout
    assert "moduli 0.500000, 0.500000" in out.stdout
    assert "verdict: exponentially stable" in out.stdout
    assert "a guard moves in time" in out.stdout
    assert "evaluated by the generated C code" in out.stdout or compiler() is None


def test_the_printed_closed_forms(capsys: pytest.CaptureFixture[str]) -> None:
    """``python -m verify.zoo.vibrating_table``: the README's numbers (Gamma_1, the two flips at e = 0.5)."""
    from verify.zoo.vibrating_table import main

    main()
    out = capsys.readouterr().out
    assert "threshold Gamma_1    = pi*(1 - e)/(e + 1) = 1.04720 at e = 0.5" in out
    assert "= 1.52682 at e = 0.5" in out
    assert "= 1.44797 at e = 0.5" in out
    assert "det                  = e**2" in out


def test_the_tables_claims_in_the_verification_report() -> None:
    """The built-in's five claims (verify/zoo/table_claims.py): their verdicts and the numbers they quote,
    read from the committed report (tests/verify/test_verify.py checks that it equals the claims recomputed)."""
    import json

    report = json.loads((ROOT / "generated/verification/report.json").read_text())
    got = {c["id"]: c for c in report["claims"]}
    assert got["table.period_one.threshold"]["verdict"] == "confirmed-symbolic"
    assert "finds none" in got["table.period_one.threshold"]["evidence"]
    assert got["table.period_one.multipliers"]["verdict"] == "confirmed-numeric"
    flip = got["table.period_one.flip"]
    assert flip["verdict"] == "confirmed-numeric"
    assert abs(flip["located_e05"] - flip["flip_e05"]) <= 1e-7
    holmes = got["holmes1982.high_bounce_flip"]
    assert holmes["verdict"] == "confirmed-symbolic" and "1.44797" in holmes["evidence"]
    assert "order" in holmes["judged"] and "1/n^2" in holmes["judged"]["order"]
    sticking = got["table.sticking.superstable"]
    assert sticking["verdict"] == "confirmed-numeric"
    assert sticking["evidence"].count("max |mu| < 1e-6") == 3
    assert sticking["evidence"].count("|Gamma sin(omega t_lift) - 1| < 1e-9") == 3

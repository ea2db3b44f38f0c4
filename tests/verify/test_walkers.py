"""Position maps and walkers' impacts (issue 16 §3), on the built-in rimless wheel
(derive/models/rimless_wheel.toml): a hub mass on spokes 2 alpha apart rolling down a slope gamma, the
impact plastic at each new foot in the extended model (the stance foot's position pinned before it),
the spokes relabelled; and on the built-in compass gait (derive/models/compass_gait.toml).

Independent checks, against McGeer's and Coleman, Chatterjee and Ruina's closed forms: the impact
law theta_dot+ = cos(2 alpha) theta_dot- (angular momentum about the new foot); the step-to-step
map of the post-impact speed, omega'^2 = cos(2 alpha)^2 (omega^2 + 4 (g/l) sin(alpha) sin(gamma)),
and its derivative; the fixed point omega*^2 = cos(2 alpha)^2 K / (1 - cos(2 alpha)^2) with
K = 4 (g/l) sin(alpha) sin(gamma), and its multiplier cos(2 alpha)^2, found by impactgen's orbit
analysis over a range of slopes and spoke angles; a SciPy flight of the hand-written pendulum
equation for the map's value. The generated C (the guard condition in its event loop, the position
map and the extended law in its impact map) against the Python map (value and Jacobian) and SciPy.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import derive
from derive.impact import derive_reset
from derive.orbits import find_periodic_orbit, poincare_step
from derive.poincare import PoincareMap
from impactgen.runtime import compiled
from impactgen.runtime.codegen import STATUS
from tests.cli_runner import run_cli

WHEEL = Path(derive.__file__).parent / "models" / "rimless_wheel.toml"
GAIT = Path(derive.__file__).parent / "models" / "compass_gait.toml"
#: the compass gait's period-one gait on a 3 degree slope (the section state: th2 at impact, then the
#: relabelled post-impact velocities), as found by test_the_compass_gait_and_its_first_period_doubling
GAIT_3DEG = np.array([0.2186688, -1.0923836, -0.3773740])


def _params(model: derive.ImpactModel) -> dict[str, float]:
    return {s.name: v for s, v in model.defaults.items()}


def _with(model: derive.ImpactModel, **values: float) -> list[float]:
    p = dict(_params(model), **values)
    return [p[s.name] for s in model.parameters]


def test_the_impact_law_and_the_relabelling() -> None:
    """theta_dot+ = cos(2 alpha) theta_dot- (symbolically, from the extended model), theta+ = theta - 2 alpha."""
    model = derive.load(WHEEL)
    law = derive_reset(model, "heel")
    (th,), (thd,) = model.coordinates, model.velocities
    alpha = next(s for s in model.parameters if s.name == "alpha")
    assert law.kind == "extended" and law.q_plus is not None and law.qd_relabeled is not None
    assert sp.simplify(law.qd_plus[0] - sp.cos(2 * alpha) * thd) == 0
    assert sp.simplify(law.q_plus[0] - (th - 2 * alpha)) == 0
    assert sp.simplify(law.qd_relabeled[0] - sp.cos(2 * alpha) * thd) == 0


def test_the_step_map_against_the_closed_form_and_scipy() -> None:
    model = derive.load(WHEEL)
    p = _params(model)
    al, ga, g, length = p["alpha"], p["gamma"], p["g"], p["l"]
    c = math.cos(2 * al)
    big_k = 4 * g / length * math.sin(al) * math.sin(ga)
    pm = PoincareMap(model, ["heel"])
    assert pm.state_names == ["theta_dot"]

    def scipy_step(w: float) -> float:  # the hand-written pendulum from theta = -alpha to alpha, then the impact
        def ev(_t: float, z: np.ndarray) -> float:
            return float(z[0] - al)

        ev.terminal, ev.direction = True, 1  # type: ignore[attr-defined]
        sol = solve_ivp(
            lambda _t, z: [z[1], g / length * math.sin(z[0] + ga)],
            (0, 20),
            [-al, w],
            method="DOP853",
            rtol=1e-13,
            atol=1e-13,
            events=[ev],
        )
        return c * float(sol.y_events[0][0][1])

    for w in (0.9, 1.4, 2.2):
        res = pm(np.array([w]), [], [([], [])], jacobian=True)
        assert res.status == 0 and res.x is not None and res.jac_x is not None
        want = math.sqrt(c * c * (w * w + big_k))
        assert res.x[0] == pytest.approx(want, rel=1e-10)
        assert res.x[0] == pytest.approx(scipy_step(w), rel=1e-10)
        assert res.jac_x[0, 0] == pytest.approx(c * c * w / want, rel=1e-8)


@pytest.mark.parametrize(("alpha", "gamma"), [(0.3, 0.08), (0.2, 0.05), (0.4, 0.15)])
def test_the_rolling_fixed_point_and_its_multiplier(alpha: float, gamma: float) -> None:
    model = derive.load(WHEEL)
    p = _params(model)
    c = math.cos(2 * alpha)
    big_k = 4 * p["g"] / p["l"] * math.sin(alpha) * math.sin(gamma)
    w_star = math.sqrt(c * c * big_k / (1 - c * c))
    rp = poincare_step(model, parameters=_with(model, alpha=alpha, gamma=gamma))
    orbit = find_periodic_orbit(rp.step, np.array([1.3 * w_star]), 1, roundoff=rp.roundoff)
    assert orbit.points[0][0] == pytest.approx(w_star, rel=1e-9)
    assert orbit.multipliers[0].real == pytest.approx(c * c, rel=1e-8)


def test_compiled_walkers_agree_with_the_python_map() -> None:
    """The generated C impact map (flight with the guard condition, the extended law, the position
    map, and J_z through them) returned to the relabelled section, against the Python map."""
    for model, points in (
        (derive.load(WHEEL), [np.array([1.2]), np.array([0.7]), np.array([2.5])]),
        (derive.load(GAIT), [GAIT_3DEG, GAIT_3DEG + np.array([0.01, -0.02, 0.03])]),
    ):
        rp = poincare_step(model, ["heel"])
        cs = compiled.compiled_section(model, rp)
        assert cs.backend == "c"
        for x in points:
            xp, jp = rp.step(x)
            xc, jc = cs.step(x)
            np.testing.assert_allclose(xc, xp, rtol=1e-9, atol=1e-10)
            np.testing.assert_allclose(jc, jp, rtol=1e-7, atol=1e-8)


def test_stability_cli_on_the_rimless_wheel() -> None:
    """``impactgen stability rimless_wheel`` (the compiled map): the rolling fixed point and cos(0.6)^2."""
    out = run_cli("stability", "rimless_wheel", "--start", "1.2", "--bounces", "100")
    assert out.returncode == 0, out.stderr
    assert "point 0: theta_dot = 1.407111" in out.stdout
    assert "moduli 0.681179" in out.stdout  # cos(0.6)^2
    assert "exponentially stable" in out.stdout
    assert "evaluated by the generated C code" in out.stdout


def test_the_compiled_flight_passes_over_a_scuff() -> None:
    """From the gait's post-impact state the new swing foot (behind) dips below the slope at once: the
    C flight passes over that crossing (the guard's condition th2 - th1 fails there) and stops at the
    next heel strike, at the Python flight's time; without the condition it refuses the start."""
    model = derive.load(GAIT)
    p = np.asarray(_with(model, gamma=math.radians(3.0)), dtype=float)
    pm = PoincareMap(model, ["heel"])
    z_on = pm.lift(GAIT_3DEG, np.zeros(0), p)
    z0, _ = pm.relabel_start(z_on, p)
    lib = compiled.library(model)
    c = lib.call("compass_gait_flight", z0[:2], z0[2:], np.zeros(0), p)
    assert c.status == 0 and c.guard == 0
    fl = pm.flight(z0[:2], z0[2:], np.zeros(0), p)
    assert fl.status == 0 and fl.t is not None and fl.q is not None
    assert float(c.outputs["t_hit"][0]) == pytest.approx(fl.t, rel=1e-10)
    np.testing.assert_allclose(c.outputs["q1"], fl.q, atol=1e-10)
    text = GAIT.read_text().replace('when = "th2 - th1"\n', "")
    bare = derive.loads(text.replace('name = "compass_gait"', 'name = "compass_gait_bare"'))
    lib_bare = compiled.library(bare)
    assert (
        lib_bare.call("compass_gait_bare_flight", z0[:2], z0[2:], np.zeros(0), p).status == STATUS["IMPACTGEN_DOMAIN"]
    )


def test_the_compass_gait_and_its_first_period_doubling() -> None:
    """Goswami's compass gait (m_H = 2 m, a = b = l/2): the passive period-one gait on a 3 degree slope
    by impactgen's orbit analysis on the compiled map (impact configuration and post-impact
    velocities), stable with multipliers of modulus 0.580, 0.580, 0.132, and the Python map's step
    there; following the slope, a multiplier passes -1 between 4.2 and 4.4 degrees (the first period
    doubling)."""
    model = derive.load(GAIT)
    start = np.array([0.22, -1.1, -0.38])
    params = _with(model, gamma=math.radians(3.0))
    rp = compiled.compiled_section(model, poincare_step(model, parameters=params), params)
    assert rp.names == ["th2", "th1_dot", "th2_dot"]
    orbit = find_periodic_orbit(rp.step, start, 1, roundoff=rp.roundoff)
    np.testing.assert_allclose(orbit.points[0], GAIT_3DEG, atol=2e-7)
    np.testing.assert_allclose(sorted(abs(orbit.multipliers)), [0.13157, 0.57995, 0.57995], atol=2e-5)
    x1, _ = poincare_step(model, parameters=params).step(orbit.points[0])  # the Python map: a fixed point too
    np.testing.assert_allclose(x1, orbit.points[0], atol=1e-9)
    smallest = []
    for deg in (4.2, 4.4):
        params = _with(model, gamma=math.radians(deg))
        rp = compiled.compiled_section(model, poincare_step(model, parameters=params), params)
        orbit = find_periodic_orbit(rp.step, orbit.points[0], 1, roundoff=rp.roundoff)
        assert np.all(np.isreal(orbit.multipliers))
        smallest.append(float(min(orbit.multipliers.real)))
    assert smallest[0] > -1 > smallest[1]


def test_the_compiled_two_step_sequence() -> None:
    """NAME_impact_sequence over two heel strikes from the gait's start against two Python steps (full
    state, the relabelling in between), its J_z against the product of the Python steps' Jacobians."""
    model = derive.load(GAIT)
    p = np.asarray(_with(model, gamma=math.radians(3.0)), dtype=float)
    pm = PoincareMap(model, ["heel"])
    z0, _ = pm.relabel_start(pm.lift(GAIT_3DEG, np.zeros(0), p), p)
    im = compiled.impact_map(model)
    status, z2, jz, _ = im.sequence(z0, [0, 0], np.zeros((2, 0)), np.zeros((2, 0)), p)
    assert status == 0 and jz is not None
    full = PoincareMap(model)  # the full state (q, q_dot) after the next impact
    z, jac = z0, np.eye(4)
    for _ in range(2):
        res = full(z, np.zeros(0), [(np.zeros(0), np.zeros(0))], p, jacobian=True)
        assert res.status == 0 and res.x is not None and res.jac_x is not None and res.guards == ["heel"]
        z, jac = res.x, res.jac_x @ jac
    np.testing.assert_allclose(z2, z, atol=1e-9)
    np.testing.assert_allclose(jz, jac, rtol=1e-7, atol=1e-7)


def test_a_scuff_is_not_a_heel_strike() -> None:
    """Without the guard's condition the gait's own post-impact state is refused: the new swing foot
    (behind) starts into the slope's side of the guard, which the condition tells from a heel strike."""
    text = GAIT.read_text().replace('when = "th2 - th1"\n', "")
    model = derive.loads(text)
    pm = PoincareMap(model, ["heel"])
    res = pm(GAIT_3DEG, [], [([], [])])
    assert res.status != 0 and "moves into it" in res.message
    with_condition = PoincareMap(derive.load(GAIT), ["heel"])
    ok = with_condition(GAIT_3DEG, [], [([], [])])
    assert ok.status == 0


@pytest.mark.parametrize("name", ["rimless_wheel", "compass_gait"])
def test_the_extended_law_against_a_raw_kkt_solve(name: str) -> None:
    """The derived extended law (solved on the velocities that keep the new foot at rest) against the
    raw linear system M_e (v+ - v-) = J_c^T Lambda, J_c v+ = 0 solved by least squares
    (verify.reference.solve_extended), at 300 sampled heel strikes; the impact is plastic (the extended
    model's kinetic energy does not grow)."""
    from derive.evaluate import ResetEvaluator
    from verify.reference import RawModel, sample_impacts, solve_extended

    model = derive.load(name)
    p = np.asarray(model.parameter_values, dtype=float)
    law = derive_reset(model, "heel")
    ev = ResetEvaluator(law, p)
    raw = RawModel(model, "heel")
    worst = 0.0
    for q, v, u, ud in sample_impacts(model, "heel", 300, seed=5):
        res = ev(q, v, u, ud)
        assert res.status == 0 and res.qd_plus is not None
        ext = raw.extended_data(q, p)
        assert ext is not None
        vp, _ = solve_extended(ext[0], ext[1], v)
        worst = max(worst, float(np.abs(res.qd_plus - vp).max()) / max(1.0, float(np.abs(vp).max())))
        mass, jc = ext
        n = len(q)
        # the extended velocities: before, (v, 0); after, the new foot at rest, J_c v_e+ = 0
        vb = -np.linalg.solve(jc[:, n:], jc[:, :n] @ res.qd_plus)
        ve_minus, ve_plus = np.concatenate([v, np.zeros(len(vb))]), np.concatenate([res.qd_plus, vb])
        assert np.abs(jc @ ve_plus).max() <= 1e-12 * max(1.0, float(np.abs(ve_plus).max()))
        assert ve_plus @ mass @ ve_plus <= ve_minus @ mass @ ve_minus * (1 + 1e-12)  # plastic: E+ <= E-
    assert worst <= 1e-11, worst


def test_the_full_state_section_refuses_a_walker_in_one_line() -> None:
    out = run_cli("stability", "rimless_wheel", "--section", "full", "--start=-0.3,1.2")
    assert out.returncode == 2, out.stderr
    assert "full-state section of a model with a position map" in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1

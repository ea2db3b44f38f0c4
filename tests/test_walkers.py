"""Position maps and walkers' impacts (issue 16 §3), on the rimless wheel (tests/models/rimless_wheel.toml):
a hub mass on spokes 2 alpha apart rolling down a slope gamma, the impact plastic at each new foot
in the extended model (the stance foot's position pinned before it), the spokes relabelled.

Independent checks, against McGeer's and Coleman, Chatterjee and Ruina's closed forms: the impact
law theta_dot+ = cos(2 alpha) theta_dot- (angular momentum about the new foot); the step-to-step
map of the post-impact speed, omega'^2 = cos(2 alpha)^2 (omega^2 + 4 (g/l) sin(alpha) sin(gamma)),
and its derivative; the fixed point omega*^2 = cos(2 alpha)^2 K / (1 - cos(2 alpha)^2) with
K = 4 (g/l) sin(alpha) sin(gamma), and its multiplier cos(2 alpha)^2, found by impactgen's orbit
analysis over a range of slopes and spoke angles; a SciPy flight of the hand-written pendulum
equation for the map's value.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import derive
from derive.errors import UnsupportedModelError
from derive.impact import derive_reset
from derive.orbits import find_periodic_orbit, poincare_step
from derive.poincare import PoincareMap
from derive.specs import model_specs

WHEEL = Path(__file__).parent / "models" / "rimless_wheel.toml"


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


def test_the_generated_code_refuses_walkers_in_one_line() -> None:
    with pytest.raises(UnsupportedModelError, match="position maps, impact models and guard conditions"):
        model_specs(derive.load(WHEEL))


def test_stability_cli_on_the_rimless_wheel() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "impactgen", "stability", str(WHEEL), "--start", "1.2", "--bounces", "100"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "point 0: theta_dot = 1.407111" in out.stdout
    assert "moduli 0.681179" in out.stdout  # cos(0.6)^2
    assert "exponentially stable" in out.stdout


GAIT = Path(__file__).parent / "models" / "compass_gait.toml"


def test_the_compass_gait_and_its_first_period_doubling() -> None:
    """Goswami's compass gait (m_H = 2 m, a = b = l/2): the passive period-one gait on a 3 degree slope
    by impactgen's orbit analysis (impact configuration and post-impact velocities), stable with
    multipliers of modulus 0.580, 0.580, 0.132; following the slope, a multiplier passes -1 between
    4.2 and 4.4 degrees (the first period doubling)."""
    model = derive.load(GAIT)
    start = np.array([0.22, -1.1, -0.38])
    rp = poincare_step(model, parameters=_with(model, gamma=math.radians(3.0)))
    assert rp.names == ["th2", "th1_dot", "th2_dot"]
    orbit = find_periodic_orbit(rp.step, start, 1, roundoff=rp.roundoff)
    np.testing.assert_allclose(orbit.points[0], [0.2186688, -1.0923836, -0.3773740], atol=2e-7)
    np.testing.assert_allclose(sorted(abs(orbit.multipliers)), [0.13157, 0.57995, 0.57995], atol=2e-5)
    smallest = []
    for deg in (4.2, 4.4):
        rp = poincare_step(model, parameters=_with(model, gamma=math.radians(deg)))
        orbit = find_periodic_orbit(rp.step, orbit.points[0], 1, roundoff=rp.roundoff)
        assert np.all(np.isreal(orbit.multipliers))
        smallest.append(float(min(orbit.multipliers.real)))
    assert smallest[0] > -1 > smallest[1]


def test_a_scuff_is_not_a_heel_strike() -> None:
    """Without the guard's condition the gait's own post-impact state is refused: the new swing foot
    (behind) starts into the slope's side of the guard, which the condition tells from a heel strike."""
    text = GAIT.read_text().replace('when = "th2 - th1"\n', "")
    model = derive.loads(text)
    pm = PoincareMap(model, ["heel"])
    res = pm(np.array([0.2186688, -1.0923836, -0.3773740]), [], [([], [])])
    assert res.status != 0 and "moves into it" in res.message
    with_condition = PoincareMap(derive.load(GAIT), ["heel"])
    ok = with_condition(np.array([0.2186688, -1.0923836, -0.3773740]), [], [([], [])])
    assert ok.status == 0

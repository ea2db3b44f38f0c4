"""Paper 1's controllability problem on the generated C (verify.paper1.controllability), checked against the
independent NumPy/SciPy simulator (verify.paper1.disk_sim) and against numbers derived by hand.

* ``evaluate``'s residuals and feasibility against :func:`verify.paper1.disk_sim.simulate` (closed form,
  hand-written rolling law) for random starts, every reading, n = 0..3 bounces, two parameter sets;
* ``evaluate``'s chain-rule Jacobian against central differences of :func:`verify.paper1.disk_sim.residual`;
* the compiled bounce chain (``evaluate``) against the same chain composed in NumPy (``evaluate_numpy``);
* ``solve_points``: every solution confirmed by :func:`verify.paper1.disk_sim.simulate_ode`, the bounce count
  is the least one (re-solving with fewer bounces allowed fails), zero bounces exactly where the closed
  form says so; identical results in one call or split in two;
* ``features`` on a hand-built map; ``one_bounce_drift`` against the rolling law solved by hand;
* bad parameters and readings.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from verify.paper1 import controllability as ctl
from verify.paper1 import disk_sim
from verify.paper1.disk_sim import DiskParams

#: The model's defaults (m, R, I, g) = (1, 0.1, 0.005, 9.81) and a smaller disk with I = m R^2 / 2.
PARAM_SETS: list[dict[str, float]] = [{}, {"R": 0.05, "I": 0.5 * 1.0 * 0.05**2}]


def disk(params: dict[str, float]) -> DiskParams:
    """The independent simulator's parameters, built directly (not through ctl.disk_params)."""
    return DiskParams(**params)


def targets(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(0.0, 2 * math.pi, k), rng.uniform(0.1, 1.5, k)


def start_rows(seed: int, n: int, p: np.ndarray) -> np.ndarray:
    """Repaired starts (the solver's) and raw starts clipped to the box only (to hit infeasible chains)."""
    raw = disk_sim.starts(seed, n, 40)
    boxed = raw.copy()
    boxed[:, 0::2] = np.clip(boxed[:, 0::2], -ctl.U_BOUND, ctl.U_BOUND)
    boxed[:, 1::2] = np.clip(boxed[:, 1::2], *ctl.V_BOUNDS)
    return np.concatenate([ctl.repaired_starts(raw, p), boxed])


# ----------------------------------------------------------------------- compiled chain vs NumPy


@pytest.mark.parametrize("params", PARAM_SETS, ids=["defaults", "R0.05"])
@pytest.mark.parametrize("final_state", ["apex", "time_T"])
def test_compiled_chain_matches_numpy_composition(final_state: str, params: dict[str, float]) -> None:
    """The C chain (forward mode, templates/c/apex_chain.c.jinja) against the NumPy composition of
    the same generated step (reverse mode): residual, Jacobian, domain, last flight, final state, for
    0..5 bounces, on repaired and on raw starts (which break some chains)."""
    reading = ctl.Reading(final_state, "quadratic")  # type: ignore[arg-type]
    p = ctl.stages().values(params)
    rng = np.random.default_rng(5)
    for n in range(ctl.MAX_BOUNCES + 1):
        z = np.concatenate([start_rows(300 + 10 * n + j, n, p) for j in range(1 + 2 * n)])  # long chains break often
        theta, T = targets(rng, len(z))
        c, ref = ctl.evaluate(z, theta, T, reading, p), ctl.evaluate_numpy(z, theta, T, reading, p)
        np.testing.assert_array_equal(c.ok, ref.ok)
        ok = c.ok
        assert ok.sum() >= 10, (n, ok.sum())
        assert np.isnan(c.r[~ok]).all() and np.isnan(c.J[~ok]).all()
        np.testing.assert_allclose(c.r[ok], ref.r[ok], rtol=0, atol=1e-11)
        np.testing.assert_allclose(c.J[ok], ref.J[ok], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(c.last_flight[ok], ref.last_flight[ok], rtol=0, atol=1e-12)
        np.testing.assert_allclose(c.q_f[ok], ref.q_f[ok], rtol=0, atol=1e-11)


def test_compiled_chain_flags_non_finite_inputs() -> None:
    """NaN or infinite controls, targets or times give ok = False and NaN outputs, never a crash or a number."""
    p = ctl.stages().params
    cands = ctl.repaired_starts(disk_sim.starts(3, 2, 20), p)
    good = ctl.evaluate(cands, np.ones(20), np.ones(20), ctl.DEFAULT_READING).ok
    z = np.tile(cands[np.flatnonzero(good)[0]], (6, 1))  # a start whose chain is in the domain
    theta, T = np.full(6, 1.0), np.full(6, 0.8)
    z[0, 0], z[1, 3], z[2, 1] = np.nan, np.inf, -np.inf
    theta[3], T[4] = np.nan, np.inf
    ev = ctl.evaluate(z, theta, T, ctl.Reading("apex", "quadratic"))
    assert not ev.ok[:5].any() and np.isnan(ev.r[:5]).all() and np.isnan(ev.J[:5]).all()
    assert ev.ok[5] and np.isfinite(ev.r[5]).all()


def test_compiled_chain_refuses_too_many_bounces() -> None:
    z = np.zeros((2, 2 * (ctl.MAX_BOUNCES + 1)))
    with pytest.raises(ValueError, match="n <= 5"):
        ctl.evaluate(z, np.zeros(2), np.ones(2), ctl.DEFAULT_READING)


# ----------------------------------------------------------------------- evaluate vs disk_sim


@pytest.mark.parametrize("params", PARAM_SETS, ids=["defaults", "R0.05"])
@pytest.mark.parametrize("reading", list(ctl.READINGS.values()), ids=list(ctl.READINGS))
def test_evaluate_matches_independent_simulator(reading: ctl.Reading, params: dict[str, float]) -> None:
    p = ctl.stages().values(params)
    dp = disk(params)
    rng = np.random.default_rng(7)
    for n in range(4):
        z = start_rows(100 + n, n, p)
        theta, T = targets(rng, len(z))
        ev = ctl.evaluate(z, theta, T, reading, p)
        assert ev.r.shape == (len(z), 4) and ev.J.shape == (len(z), 4, 2 * n)
        both = 0
        for i in range(len(z)):
            sim = disk_sim.simulate(z[i], float(theta[i]), float(T[i]), reading.final_state, dp)
            assert bool(ev.ok[i]) == sim.feasible, (n, i, z[i], sim.reason)
            if sim.feasible:
                both += 1
                np.testing.assert_allclose(ev.r[i], sim.r, rtol=0, atol=1e-10, err_msg=f"n={n} z={z[i]}")
                e_ind = disk_sim.error(sim.r, reading.error_form)
                assert reading.error(ev.r[i : i + 1])[0] == pytest.approx(e_ind, rel=1e-9, abs=1e-12)
        assert both >= 10, (n, both)  # the comparison is not vacuous
        if n:
            assert not ev.ok.all(), "the raw starts should include some broken chains"


@pytest.mark.parametrize("params", PARAM_SETS, ids=["defaults", "R0.05"])
@pytest.mark.parametrize("final_state", ["apex", "time_T"])
def test_jacobian_matches_central_differences(final_state: str, params: dict[str, float]) -> None:
    reading = ctl.Reading(final_state, "quadratic")  # type: ignore[arg-type]
    p = ctl.stages().values(params)
    dp = disk(params)
    rng = np.random.default_rng(11)
    h = 1e-6
    checked = 0
    for n in range(1, 4):
        z = ctl.repaired_starts(disk_sim.starts(200 + n, n, 30), p)
        theta, T = targets(rng, len(z))
        ev = ctl.evaluate(z, theta, T, reading, p)
        for i in np.flatnonzero(ev.ok):
            fd = np.empty((4, 2 * n))
            good = True
            for j in range(2 * n):
                zp, zm = z[i].copy(), z[i].copy()
                zp[j] += h
                zm[j] -= h
                rp = disk_sim.residual(zp, float(theta[i]), float(T[i]), final_state, dp)  # type: ignore[arg-type]
                rm = disk_sim.residual(zm, float(theta[i]), float(T[i]), final_state, dp)  # type: ignore[arg-type]
                if rp is None or rm is None:
                    good = False
                    break
                fd[:, j] = (rp - rm) / (2 * h)
            if not good:
                continue
            scale = max(1.0, float(np.abs(fd).max()))
            err = float(np.abs(ev.J[i] - fd).max()) / scale
            assert err < 1e-6, (n, z[i], err, ev.J[i], fd)
            checked += 1
    assert checked >= 15


# ----------------------------------------------------------------------- solve_points

POINTS = [{"theta_f": th, "T": t} for t in (0.5, 1.2) for th in (0.5, 1.0, 3.0)] + [
    {"theta_f": 0.05, "T": 0.1},  # E0 = 50 * 0.05^4 + 5 * 0.1^4 = 8.1e-4: solved by the start itself
    {"theta_f": 0.1, "T": 0.3},  # E0 = 50e-4 + 5 * 0.3^4 = 0.0455: not
]
SEEDS = [1000 + 17 * i for i in range(len(POINTS))]


@pytest.fixture(scope="module")
def solved() -> list[ctl.PointResult]:
    return ctl.solve_points(POINTS, SEEDS)


def test_solutions_confirmed_by_ode_resimulation(solved: list[ctl.PointResult]) -> None:
    reading = ctl.DEFAULT_READING
    assert sum(r.bounces > 0 for r in solved) >= 4, [r.bounces for r in solved]
    for pt, r in zip(POINTS, solved, strict=True):
        assert (r.theta_f, r.T) == (pt["theta_f"], pt["T"])
        if r.bounces < 0:
            assert r.controls == [] and r.start is None
            continue
        assert len(r.controls) == 2 * r.bounces
        sim = disk_sim.simulate_ode(np.array(r.controls), r.theta_f, r.T, reading.final_state)
        assert sim.accepted_physics, (r, sim.reason)
        e = sim.E(reading.error_form)
        assert e < 1e-2, (r, e)
        assert r.E is not None and e == pytest.approx(r.E, rel=1e-6, abs=1e-9)
        u, v = np.array(r.controls[0::2]), np.array(r.controls[1::2])
        assert np.all(np.abs(u) <= ctl.U_BOUND) and np.all((v >= ctl.V_BOUNDS[0]) & (v <= ctl.V_BOUNDS[1]))


def test_bounce_count_is_the_least(solved: list[ctl.PointResult]) -> None:
    want = [r.bounces for r in solved]
    # With at most m bounces allowed (the same seeds, so the same starts for each n <= m), a point
    # whose least count is n > m has no solution, and one with n <= m keeps exactly its answer.
    for m in range(0, max(want)):
        got = ctl.solve_points(POINTS, SEEDS, max_bounces=m)
        for r, g in zip(solved, got, strict=True):
            if 0 <= r.bounces <= m:
                assert g == r
            else:
                assert g.bounces == -1 and g.controls == [], (m, r, g)
    # zero bounces exactly where the closed form without controls is within the tolerance
    for r in solved:
        e0 = disk_sim.simulate(np.zeros(0), r.theta_f, r.T, "apex").E("quartic")
        assert (r.bounces == 0) == (e0 < 1e-2), (r, e0)
    assert any(r.bounces == 0 for r in solved) and any(r.bounces != 0 for r in solved)


def test_deterministic_and_chunk_independent(solved: list[ctl.PointResult]) -> None:
    again = ctl.solve_points(POINTS, SEEDS)
    assert again == solved
    split = ctl.solve_points(POINTS[5:], SEEDS[5:]) + ctl.solve_points(POINTS[:5], SEEDS[:5])
    assert split[3:] + split[:3] == solved


def test_other_readings_and_params_confirmed() -> None:
    """A few points in the other final-state reading and at other parameters, re-simulated by the ODE."""
    pts = [{"theta_f": 1.0, "T": 1.2}, {"theta_f": 3.0, "T": 1.2}]
    for reading, params in ((ctl.READINGS["time_T-quadratic"], {}), (ctl.DEFAULT_READING, PARAM_SETS[1])):
        res = ctl.solve_points(pts, [5, 6], reading, params=params)
        assert any(r.bounces > 0 for r in res), res
        for r in res:
            if r.bounces > 0:
                sim = disk_sim.simulate_ode(np.array(r.controls), r.theta_f, r.T, reading.final_state, disk(params))
                assert sim.accepted_physics and sim.E(reading.error_form) < 1e-2, (reading, params, r, sim.reason)


# ----------------------------------------------------------------------- the features of §V.A


def test_features_counts_by_hand() -> None:
    thetas = np.linspace(0.0, 2 * math.pi, 6)  # 0, .4pi, .8pi | 1.2pi, 1.6pi, 2pi
    times = [0.1, 0.5]
    bounces = [
        [0, 1, 2, -1, 2, 1],  # T = 0.1
        [-1, 1, 2, 2, 1, -1],  # T = 0.5
    ]
    rows: list[dict[str, Any]] = [
        {"theta_f": float(th), "T": t, "bounces": b}
        for t, bs in zip(times, bounces, strict=True)
        for th, b in zip(thetas, bs, strict=True)
    ]
    f = ctl.features(rows, ctl.DEFAULT_READING)
    z = f["zero_bounce"]
    # E0 = 50 theta^4 + 5 T^4 < 1e-2 only at (0, 0.1) (5e-4); (0, 0.5) gives 0.3125
    assert z == {"points": 1, "predicted_by_disk_sim": 1, "max_theta_f": 0.0, "max_T": 0.1}
    a = f["asymmetry"]
    # mirror pairs (j, 5 - j), j = 0..2: T=0.1: (0,1) (1,2) (2,-1) all differ; T=0.5: (-1,-1) (1,1) (2,2) equal
    assert a["mirror_pairs_differing"] == 3 and a["mirror_pairs"] == 6
    assert a["failures_theta_below_pi"] == 1  # (0, 0.5)
    assert a["failures_theta_above_pi"] == 2  # (1.2pi, 0.1), (2pi, 0.5)
    assert a["zero_bounce_theta_above_pi"] == 0
    s = f["spiral"]
    assert s["one_bounce_points"] == 4 and s["two_bounce_points"] == 4
    assert s["one_bounce_max_theta_f"] == pytest.approx(2 * math.pi)
    assert s["two_bounce_beyond_one_bounce_reach"] == 0
    assert s["least_T_of_one_bounce_by_theta_f"] == [None, 0.1, None, None, 0.5, 0.1]
    assert s["x_bound"] == pytest.approx(0.1**0.5)  # (1e-2)^(1/4)
    assert s["one_bounce_theta_bound"] == pytest.approx(s["x_bound"] / s["drift_ratio_min"])


def drift_ratio(u: float, m: float, R: float, I: float) -> float:  # noqa: E741
    """|x_dot+ / theta_dot+| after a vertical fall (x_dot = theta_dot = 0, y_dot = -w) on a table of tilt u.

    From the rolling law in disk_sim.rolling_reset's docstring, with kappa = m R^2 / (I + m R^2):
    a = -w sin u, b = -w cos u, lambda = -m I a / (I + m R^2), so a+ = kappa a and
    theta_dot+ = -a+ / R (rolling); energy gives b+^2 = w^2 (1 - kappa sin^2 u).  Then
    x_dot+ = a+ cos u - b+ sin u = -w sin u (kappa cos u + sqrt(1 - kappa sin^2 u)) and
    theta_dot+ = kappa w sin u / R, so the ratio is R (kappa cos u + sqrt(cos^2 u + sin^2 u (1 - kappa))) / kappa.
    """
    k = m * R * R / (I + m * R * R)
    return R * (k * math.cos(u) + math.sqrt(math.cos(u) ** 2 + math.sin(u) ** 2 * (1 - k))) / k


def max_rising_tilt(m: float, R: float, I: float) -> float:  # noqa: E741
    """The tilt where y_dot+ = a+ sin u + b+ cos u = w (cos u sqrt(1 - kappa s^2) - kappa s^2) vanishes
    (s = sin u): with S = s^2, (1 - S)(1 - kappa S) = kappa^2 S^2, the smaller root of
    (kappa - kappa^2) S^2 - (1 + kappa) S + 1 = 0."""
    k = m * R * R / (I + m * R * R)
    A, B = k - k * k, -(1 + k)
    S = (-B - math.sqrt(B * B - 4 * A)) / (2 * A)
    return math.asin(math.sqrt(S))


@pytest.mark.parametrize("params", [{}, PARAM_SETS[1], {"I": 0.002}], ids=["defaults", "R0.05", "I0.002"])
def test_one_bounce_drift_against_hand_derivation(params: dict[str, float]) -> None:
    dp = disk(params)
    m, R, I = dp.m, dp.R, dp.I  # noqa: E741
    # the hand-derived ratio against the independent rolling law at a few tilts
    u_max = max_rising_tilt(m, R, I)
    for u in (0.05, 0.3, 0.7, 1.2):
        xd, yd, thd = disk_sim.rolling_reset(np.zeros(3), np.array([0.0, -3.0, 0.0]), u, dp)
        assert abs(xd / thd) == pytest.approx(drift_ratio(u, m, R, I), rel=1e-12)
        assert (yd > 0) == (u < u_max)
    d = ctl.one_bounce_drift(params or None)
    assert u_max < ctl.U_BOUND
    step = (ctl.U_BOUND - 1e-3) / 2999  # one_bounce_drift's tilt grid
    # the ratio decreases with the tilt: its least value is at the largest tilt whose rebound rises
    assert u_max - step <= d["max_rising_tilt"] <= u_max
    assert d["at_tilt"] == d["max_rising_tilt"]
    assert drift_ratio(u_max, m, R, I) <= d["min_ratio"] <= drift_ratio(u_max - step, m, R, I)
    assert d["min_ratio"] == pytest.approx(drift_ratio(d["at_tilt"], m, R, I), rel=1e-12)
    # between the level-table limit R (kappa + 1) / kappa and the vertical-table value R sqrt(1 - kappa) / kappa
    k = m * R * R / (I + m * R * R)
    assert R * math.sqrt(1 - k) / k < d["min_ratio"] < R * (1 + k) / k


# ----------------------------------------------------------------------- bad input


def test_unknown_parameter_named() -> None:
    with pytest.raises(ValueError, match=r"no parameter 'Q'"):
        ctl.stages().values({"Q": 1.0})
    with pytest.raises(ValueError, match=r"no parameter 'mass'"):
        ctl.solve_points(POINTS[:1], SEEDS[:1], params={"mass": 2.0})
    with pytest.raises(ValueError, match=r"no parameter 'Rr'"):
        ctl.disk_params({"Rr": 0.1})


def test_bad_reading_refused() -> None:
    with pytest.raises(ValueError, match=r"final_state must be 'apex' or 'time_T', not 'bad'"):
        ctl.Reading("bad")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"error_form must be .* not 'cubic'"):
        ctl.Reading("apex", "cubic")  # type: ignore[arg-type]
    assert set(ctl.READINGS) == {"apex-quartic", "apex-quadratic", "time_T-quartic", "time_T-quadratic"}

"""The independent disk simulator of paper 1 §V (verify.paper1.disk_sim) and the SciPy baseline.

Checks the hand-derived rolling law against the paper's §V equations (energy, the
constraint η̃, the u = 0 closed form, the rotational change of variables), the
closed-form flights against ``solve_ivp`` with event location, the §V.A problem's
n = 0 residuals and infeasibility reasons, the random starts, and that the
``least_squares`` baseline solves an easy point, re-confirmed by the ODE run.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from tests.paths import ROOT
from verify.paper1.disk_sim import (
    DEFAULT_PARAMS,
    DiskParams,
    InfeasibleImpact,
    bounds,
    error,
    first_contact_time,
    flight,
    guard,
    residual,
    rolling_reset,
    simulate,
    simulate_ode,
    starts,
)

sys.path.insert(0, str(ROOT / "benchmarks"))
from controllability_baseline import baseline_solve

P = DEFAULT_PARAMS


def _ke(qd: np.ndarray, p: DiskParams = P) -> float:
    return 0.5 * p.m * (qd[0] ** 2 + qd[1] ** 2) + 0.5 * p.I * qd[2] ** 2


def _approaching(rng: np.random.Generator, u: float) -> np.ndarray:
    """A random velocity with b = −ẋ sin u + ẏ cos u < 0 (towards the table)."""
    while True:
        qd = rng.normal(size=3) * np.array([2.0, 3.0, 30.0])
        if -qd[0] * math.sin(u) + qd[1] * math.cos(u) < 0:
            return qd


def test_reset_conserves_energy_and_rolls() -> None:
    rng = np.random.default_rng(1)
    for _ in range(300):
        u = rng.uniform(-1.5, 1.5)
        qd = _approaching(rng, u)
        p = DiskParams(m=rng.uniform(0.5, 2), R=rng.uniform(0.05, 0.3), I=rng.uniform(0.001, 0.02), g=9.81)
        qp = rolling_reset(np.zeros(3), qd, u, p)
        assert _ke(qp, p) == pytest.approx(_ke(qd, p), rel=1e-12, abs=1e-12)
        # η̃(q̇⁺) = R θ̇⁺ + cos u ẋ⁺ + sin u ẏ⁺ = 0
        assert p.R * qp[2] + math.cos(u) * qp[0] + math.sin(u) * qp[1] == pytest.approx(0.0, abs=1e-11)
        # leaves the table: b⁺ > 0 and |b⁺| ≥ |b|
        b = -qd[0] * math.sin(u) + qd[1] * math.cos(u)
        bp = -qp[0] * math.sin(u) + qp[1] * math.cos(u)
        assert bp > 0 and bp >= -b - 1e-12
        # §V impact law: m Δẋ = ε sin u + λ cos u, m Δẏ = −ε cos u + λ sin u, I Δθ̇ = λ R
        dp = p.m * (qp[:2] - qd[:2])
        eps, lam = np.linalg.solve(
            np.array([[math.sin(u), math.cos(u)], [-math.cos(u), math.sin(u)]]),
            dp,
        )
        assert p.I * (qp[2] - qd[2]) == pytest.approx(lam * p.R, rel=1e-10, abs=1e-10)
        assert eps < 0  # the normal impulse pushes along −dh, away from the table


def test_reset_u0_closed_form_of_paper() -> None:
    rng = np.random.default_rng(2)
    m, R, I = P.m, P.R, P.I  # noqa: E741 - the paper's symbols
    for _ in range(100):
        qd = np.array([rng.normal(), -abs(rng.normal()) * 3, rng.normal() * 30])
        px, py, pth = m * qd[0], m * qd[1], I * qd[2]
        px_p = R * m / (I + m * R * R) * (R * px - pth)
        pth_p = I / (I + m * R * R) * (pth - R * px)
        py_p = math.sqrt(px**2 + py**2 + m / I * pth**2 - m / (I + m * R * R) * (R * px - pth) ** 2)
        qp = rolling_reset(np.zeros(3), qd, 0.0)
        np.testing.assert_allclose([m * qp[0], m * qp[1], I * qp[2]], [px_p, py_p, pth_p], rtol=1e-12, atol=1e-13)


def test_tilted_law_is_rotated_u0_law() -> None:
    rng = np.random.default_rng(3)
    for _ in range(100):
        u = rng.uniform(-1.5, 1.5)
        qd = _approaching(rng, u)
        c, s = math.cos(u), math.sin(u)
        rot = np.array([[c, -s], [s, c]])  # table frame -> world
        local = rot.T @ qd[:2]
        out0 = rolling_reset(np.zeros(3), np.array([local[0], local[1], qd[2]]), 0.0)
        expect = np.concatenate([rot @ out0[:2], out0[2:]])
        np.testing.assert_allclose(rolling_reset(np.zeros(3), qd, u), expect, rtol=1e-12, atol=1e-12)


def test_reset_infeasible_branch_raises() -> None:
    # With a stationary table b⁺² ≥ b² always; a hand-made negative b⁺² needs I < 0.
    with pytest.raises(InfeasibleImpact):
        rolling_reset(np.zeros(3), np.array([0.0, -1e-3, 100.0]), 0.0, DiskParams(I=-0.001))


def test_first_contact_time_is_the_rising_root() -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        u = rng.uniform(-1.5, 1.5)
        q = np.array([rng.normal(), 1.0 + rng.uniform(0, 1), 0.0])
        qd = rng.normal(size=3)
        v = -(q[0] * math.sin(u) - q[1] * math.cos(u) + P.R) - rng.uniform(0.01, 1.0)  # h0 < 0
        t = first_contact_time(q, qd, u, v)
        assert t is not None and t > 0
        q1, qd1 = flight(q, qd, t)
        assert guard(q1, u, v) == pytest.approx(0.0, abs=1e-12)
        assert qd1[0] * math.sin(u) - qd1[1] * math.cos(u) > 0  # dh/dt > 0
        ts = np.linspace(0, t, 50)[:-1]
        assert all(guard(flight(q, qd, tt)[0], u, v) < 0 for tt in ts)
    # a table tilted past vertical (cos u < 0) moving away: h falls for ever
    assert first_contact_time(np.zeros(3), np.array([-1.0, 0, 0]), 1.7, -1.0) is None


def _feasible_controls(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random control sequence whose tables sit 0.05-0.6 below each apex."""
    while True:
        z: list[float] = []
        ok = True
        for _ in range(n):
            res = simulate(z, 0.0, 0.0, "apex")
            if not res.feasible:
                ok = False
                break
            q = res.q_f if z else np.array([0.0, 1.0, 0.0])
            u = rng.uniform(-0.4, 0.4)
            v = -(q[0] * math.sin(u) - q[1] * math.cos(u) + P.R) - rng.uniform(0.05, 0.6)
            z += [u, v]
        if ok and simulate(z, 0.0, 0.0, "apex").feasible:
            return np.array(z)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_closed_form_matches_ode(n: int) -> None:
    rng = np.random.default_rng(10 + n)
    for _ in range(3):
        z = _feasible_controls(rng, n)
        theta = rng.uniform(0, 6)
        cf = simulate(z, theta, 1.0, "apex")
        T = float(cf.bounces[-1].t_impact + rng.uniform(0.0, 0.5))
        for fs in ("apex", "time_T"):
            a = simulate(z, theta, T, fs)
            b = simulate_ode(z, theta, T, fs)
            assert a.feasible and b.feasible
            np.testing.assert_allclose(b.r, a.r, atol=1e-9)
            np.testing.assert_allclose(b.impact_times, a.impact_times, atol=1e-9)
            for ba, bb in zip(a.bounces, b.bounces, strict=True):
                np.testing.assert_allclose(bb.qd_plus, ba.qd_plus, atol=1e-9, rtol=1e-10)
                np.testing.assert_allclose(bb.q_impact, ba.q_impact, atol=1e-9)
            assert a.E_quartic == pytest.approx(b.E_quartic, rel=1e-8, abs=1e-12)
            # the fast residual is the same function
            rf = residual(z, theta, T, fs)
            assert rf is not None
            np.testing.assert_allclose(rf, a.r, atol=1e-12)
            if fs == "time_T":
                assert a.tau_final is not None and a.tau_final >= 0 and a.accepted_physics


@pytest.mark.parametrize("sim", [simulate, simulate_ode])
def test_zero_bounces(sim) -> None:
    th, T = 0.7, 0.8
    np.testing.assert_allclose(sim([], th, T, "apex").r, [0, 0, -th, -T], atol=1e-12)
    np.testing.assert_allclose(sim([], th, T, "time_T").r, [0, -P.g * T**2 / 2, -th, 0], atol=1e-10)


def test_error_forms() -> None:
    r = np.array([0.1, -0.2, 0.3, 0.4])
    assert error(r, "quartic") == pytest.approx(1e-4 + 16e-4 + 50 * 81e-4 + 5 * 256e-4)
    assert error(r, "quadratic") == pytest.approx(0.01 + 0.04 + 50 * 0.09 + 5 * 0.16)
    res = simulate([], 0.1, 0.1, "apex")
    assert res.E_quartic == pytest.approx(50 * 1e-4 + 5 * 1e-4)
    assert res.solved("quartic") and not res.solved("quadratic")


def test_infeasible_reasons() -> None:
    # table above the start: h = −1 + R + v ≥ 0
    res = simulate([0.0, 0.95], 0.0, 1.0)
    assert not res.feasible and res.reason == "table_above_apex" and math.isinf(res.E_quartic)
    assert residual([0.0, 0.95], 0.0, 1.0) is None
    # table above the second apex (lower than the start: energy went into spin and drift)
    res = simulate([0.3, 0.0, 0.0, 0.85], 0.0, 1.0)  # apex 2 at y ≈ 0.78
    assert res.reason == "table_above_apex" and len(res.bounces) == 1
    # steep tilt: ẏ⁺ ≤ 0, no apex
    res = simulate([1.2, -1.0], 0.0, 1.0, "apex")
    assert res.bounces[0].qd_plus[1] <= 0 and res.reason == "no_apex"
    assert simulate_ode([1.2, -1.0], 0.0, 1.0, "apex").reason == "no_apex"
    # ... not needed after the last impact in the "time_T" reading, but is for an intermediate apex
    assert simulate([1.2, -1.0], 0.0, 1.0, "time_T").feasible
    assert simulate([1.2, -1.0, 0.0, -3.0], 0.0, 1.0, "time_T").reason == "no_apex"
    # a table tilted past vertical (out of the solver's box) that the disk never reaches
    assert simulate([2.0, -1.0], 0.0, 1.0).reason == "no_contact"
    # τ < 0: the residual is extrapolated, but the run is not accepted
    late = simulate([0.0, 0.0], 0.0, 0.1, "time_T")
    assert late.feasible and late.tau_final is not None and late.tau_final < 0
    assert np.all(np.isfinite(late.r)) and not late.accepted_physics and not late.solved("quartic", tol=1e9)


def test_starts() -> None:
    a = starts(7, 3)
    assert a.shape == (10, 6)
    np.testing.assert_array_equal(a, starts(7, 3))
    assert not np.array_equal(a, starts(8, 3))
    assert np.all(np.abs(a[:, 0::2]) < math.pi / 2) and np.all((a[:, 1::2] >= 0) & (a[:, 1::2] < 1))
    rng = np.random.default_rng(7)  # draw order: start, bounce, then u before v
    manual = [
        [f(rng) for _ in range(3) for f in (lambda g: g.uniform(-math.pi / 2, math.pi / 2), lambda g: g.uniform(0, 1))]
        for _ in range(10)
    ]
    np.testing.assert_array_equal(a, np.array(manual))
    assert starts(0, 0).shape == (10, 0)
    lb, ub = bounds(2)
    np.testing.assert_array_equal(lb, [-1.5, -5, -1.5, -5])
    np.testing.assert_array_equal(ub, [1.5, 1, 1.5, 1])


def test_baseline_solves_easy_point_confirmed_by_ode() -> None:
    (res,) = baseline_solve([(0.5, 0.9)], 1, seed=0, final_state="apex", error_form="quartic")
    assert res.solved and res.E < 1e-2 and res.residual_evals > 0
    lb, ub = bounds(1)
    assert np.all(res.controls >= lb) and np.all(res.controls <= ub)
    ode = simulate_ode(res.controls, 0.5, 0.9, "apex")
    assert ode.solved("quartic")
    assert ode.E_quartic == pytest.approx(res.E, rel=1e-6, abs=1e-12)
    (res_t,) = baseline_solve([(0.5, 0.9)], 1, seed=0, final_state="time_T", error_form="quartic")
    assert res_t.solved and simulate_ode(res_t.controls, 0.5, 0.9, "time_T").solved("quartic")

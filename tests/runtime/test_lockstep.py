"""impactgen.runtime.lockstep: the batched bounded Levenberg–Marquardt, checked against SciPy's least_squares."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from scipy.optimize import least_squares

from impactgen.runtime.lockstep import (
    ACCEPTED,
    CONVERGED,
    GROUP_DONE,
    INFEASIBLE_START,
    MAX_ITER,
    LMOptions,
    LMResult,
    lockstep_lm,
)

Fun = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


class Recorder:
    """Wraps a batched ``fun``: records every call's x and idx and asserts the bounds there."""

    def __init__(self, fun: Fun, lower: np.ndarray, upper: np.ndarray) -> None:
        self.fun = fun
        self.lower = lower
        self.upper = upper
        self.calls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def __call__(self, x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        assert x.ndim == 2 and idx.shape == (x.shape[0],) and x.shape[0] > 0
        lo = self.lower[idx] if self.lower.ndim == 2 else self.lower
        hi = self.upper[idx] if self.upper.ndim == 2 else self.upper
        assert np.all(x >= lo) and np.all(x <= hi), "evaluated outside the bounds"
        assert np.unique(idx).size == idx.size, "a problem evaluated twice in one call"
        r, J, ok = self.fun(x, idx)
        self.calls.append((x.copy(), idx.copy(), np.asarray(ok).copy()))
        return r, J, ok

    def evaluations(self, P: int) -> np.ndarray:
        counts = np.zeros(P, dtype=np.int64)
        for _, idx, _ in self.calls:
            counts[idx] += 1
        return counts


# --- batched test problems (each also available one problem at a time, for SciPy) -------------------


def monotone_affine(A: np.ndarray, b: np.ndarray, c: float = 0.1) -> tuple[Fun, Callable[[int], tuple]]:
    """r_p(x) = A_p u(x) - b_p with u_i = x_i + c sin x_i (monotone): a unique minimum cost over any box."""

    def fun(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        u = x + c * np.sin(x)
        du = 1.0 + c * np.cos(x)
        r = np.einsum("kmn,kn->km", A[idx], u) - b[idx]
        J = A[idx] * du[:, None, :]
        return r, J, np.ones(x.shape[0], dtype=bool)

    def single(p: int) -> tuple:
        return (
            lambda x: A[p] @ (x + c * np.sin(x)) - b[p],
            lambda x: A[p] * (1.0 + c * np.cos(x))[None, :],
        )

    return fun, single


def exp_fit(t: np.ndarray, y: np.ndarray) -> tuple[Fun, Callable[[int], tuple]]:
    """r_i = a exp(-b t_i) - y_i, x = (a, b): m = len(t) > n = 2."""

    def fun(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e = np.exp(-x[:, 1:2] * t[None, :])
        r = x[:, 0:1] * e - y[idx]
        J = np.stack([e, -x[:, 0:1] * t[None, :] * e], axis=2)
        return r, J, np.ones(x.shape[0], dtype=bool)

    def single(p: int) -> tuple:
        def f(x: np.ndarray) -> np.ndarray:
            return x[0] * np.exp(-x[1] * t) - y[p]

        def jac(x: np.ndarray) -> np.ndarray:
            e = np.exp(-x[1] * t)
            return np.stack([e, -x[0] * t * e], axis=1)

        return f, jac

    return fun, single


def rosenbrock(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = np.stack([10.0 * (x[:, 1] - x[:, 0] ** 2), 1.0 - x[:, 0]], axis=1)
    J = np.zeros((x.shape[0], 2, 2))
    J[:, 0, 0] = -20.0 * x[:, 0]
    J[:, 0, 1] = 10.0
    J[:, 1, 0] = -1.0
    return r, J, np.ones(x.shape[0], dtype=bool)


def rosenbrock_single(p: int) -> tuple:
    def f(x: np.ndarray) -> np.ndarray:
        return np.array([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])

    def jac(x: np.ndarray) -> np.ndarray:
        return np.array([[-20.0 * x[0], 10.0], [-1.0, 0.0]])

    return f, jac


def random_box(rng: np.random.Generator, P: int, n: int, width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random boxes (some sides infinite) and starts strictly inside them."""
    centre = rng.uniform(-width, width, (P, n))
    half = rng.uniform(0.2, width, (P, n))
    lower = centre - half
    upper = centre + half
    lower[rng.random((P, n)) < 0.2] = -np.inf
    upper[rng.random((P, n)) < 0.2] = np.inf
    lo_f = np.where(np.isfinite(lower), lower, centre - half)
    hi_f = np.where(np.isfinite(upper), upper, centre + half)
    x0 = lo_f + rng.uniform(0.05, 0.95, (P, n)) * (hi_f - lo_f)
    return x0, lower, upper


def scipy_solve(
    single: Callable[[int], tuple], x0: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """SciPy's least_squares (trf, analytic Jacobian) one problem at a time: (cost, converged) per problem."""
    costs = np.empty(x0.shape[0])
    converged = np.zeros(x0.shape[0], dtype=bool)
    for p in range(x0.shape[0]):
        f, jac = single(p)
        sol = least_squares(
            f,
            x0[p],
            jac=jac,
            bounds=(lower[p], upper[p]),
            method="trf",
            ftol=1e-12,
            xtol=1e-12,
            gtol=1e-12,
            max_nfev=100,
        )
        assert np.all(sol.x >= lower[p]) and np.all(sol.x <= upper[p])
        costs[p] = sol.cost
        converged[p] = sol.status > 0
    return costs, converged


def check_result(res: LMResult, lower: np.ndarray, upper: np.ndarray) -> None:
    P = res.x.shape[0]
    assert res.status.shape == res.cost.shape == res.iterations.shape == (P,)
    assert np.all(res.x >= lower) and np.all(res.x <= upper)
    finite = np.isfinite(res.cost)
    np.testing.assert_allclose(res.cost[finite], 0.5 * np.sum(res.residual[finite] ** 2, axis=1), rtol=1e-12)
    assert res.rows_evaluated == P + int(res.iterations.sum())


# --- agreement with SciPy ---------------------------------------------------------------------------


def kkt_violation(J: np.ndarray, r: np.ndarray, x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Inf-norm of the projected gradient J^T r (zero at a bound-constrained stationary point)."""
    g = np.einsum("kmn,km->kn", J, r)
    g = np.where((x <= lower) & (g > 0), 0.0, g)
    g = np.where((x >= upper) & (g < 0), 0.0, g)
    return np.abs(g).max(axis=1)


@pytest.mark.parametrize(("n", "P"), [(2, 60), (4, 60), (7, 25), (10, 25)])
def test_unique_minimum_costs_match_scipy(n: int, P: int) -> None:
    """m = 4 residuals, n = 2..10 unknowns (over- and underdetermined), random boxes: a unique minimum cost."""
    rng = np.random.default_rng(100 + n)
    m = 4
    A = rng.normal(size=(P, m, n))
    b = rng.normal(scale=3.0, size=(P, m))
    x0, lower, upper = random_box(rng, P, n, 3.0)
    fun, single = monotone_affine(A, b)
    rec = Recorder(fun, lower, upper)
    res = lockstep_lm(rec, x0, lower, upper, options=LMOptions(max_iter=500))
    check_result(res, lower, upper)
    np.testing.assert_array_equal(rec.evaluations(P), 1 + res.iterations)
    assert np.all(res.status == CONVERGED)
    # Optimality certificate (the cost is convex in u(x), so a KKT point is the global minimum).
    r, J, _ = fun(res.x, np.arange(P))
    scale = 1.0 + np.linalg.norm(r, axis=1) * np.linalg.norm(J, axis=(1, 2))
    assert np.all(kkt_violation(J, r, res.x, lower, upper) <= 1e-6 * scale)
    # SciPy (trf, analytic Jacobian): never better than lockstep, and equal wherever it converged.
    ref, converged = scipy_solve(single, x0, lower, upper)
    assert np.all(res.cost <= ref + 1e-9 * (1.0 + ref))
    assert converged.mean() >= 0.3
    np.testing.assert_allclose(res.cost[converged], ref[converged], rtol=1e-7, atol=1e-10)


def test_exponential_fit_matches_scipy() -> None:
    rng = np.random.default_rng(7)
    P = 150
    t = np.array([0.0, 0.5, 1.0, 2.0])
    a_true = rng.uniform(0.5, 5.0, P)
    b_true = rng.uniform(0.1, 2.0, P)
    y = a_true[:, None] * np.exp(-b_true[:, None] * t) + rng.normal(scale=0.05, size=(P, t.size))
    lower = np.tile([0.0, 0.0], (P, 1))
    upper = np.tile([10.0, rng.uniform(0.5, 3.0)], (P, 1))
    upper[:, 1] = rng.uniform(0.3, 3.0, P)  # some boxes cut the unconstrained minimum off
    x0 = lower + rng.uniform(0.05, 0.95, (P, 2)) * (upper - lower)
    fun, single = exp_fit(t, y)
    rec = Recorder(fun, lower, upper)
    res = lockstep_lm(rec, x0, lower, upper)
    check_result(res, lower, upper)
    ref, converged = scipy_solve(single, x0, lower, upper)
    good = res.cost <= ref + 1e-9 * (1.0 + ref)
    assert good.mean() >= 0.95, (res.cost[~good], ref[~good])
    close = np.isclose(res.cost, ref, rtol=1e-6, atol=1e-10)
    assert close[converged].mean() >= 0.95


def test_bounded_rosenbrock_matches_scipy() -> None:
    rng = np.random.default_rng(11)
    P = 200
    x0, lower, upper = random_box(rng, P, 2, 2.5)
    rec = Recorder(rosenbrock, lower, upper)
    res = lockstep_lm(rec, x0, lower, upper, options=LMOptions(max_iter=300))
    check_result(res, lower, upper)
    ref, _ = scipy_solve(rosenbrock_single, x0, lower, upper)
    good = res.cost <= ref + 1e-9 * (1.0 + ref)
    assert good.mean() >= 0.95, (res.cost[~good], ref[~good])
    # Where the box contains the minimum (1, 1), it is found, unless the box cuts the valley
    # (then a bound-constrained local minimum is a legitimate answer, as it is for SciPy).
    inside = np.all((lower < 1.0) & (upper > 1.0), axis=1)
    found = res.cost < 1e-16
    assert inside.sum() > 10 and found[inside].mean() >= 0.9
    np.testing.assert_allclose(res.x[inside & found], 1.0, atol=1e-7)


def test_batch_equals_problems_solved_alone() -> None:
    """No cross-talk between problems: each problem solved alone gives the same result as in the batch."""
    rng = np.random.default_rng(3)
    P, n = 40, 3
    x0, lower, upper = random_box(rng, P, n, 2.0)
    A = rng.normal(size=(P, 4, n))
    b = rng.normal(size=(P, 4))
    fun, _ = monotone_affine(A, b)
    batch = lockstep_lm(fun, x0, lower, upper)
    for p in (0, 17, 39):

        def only_p(x: np.ndarray, idx: np.ndarray, p: int = p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return fun(x, np.full_like(idx, p))

        alone = lockstep_lm(only_p, x0[p : p + 1], lower[p], upper[p])
        np.testing.assert_allclose(alone.x[0], batch.x[p], rtol=1e-12, atol=1e-14)
        assert alone.iterations[0] == batch.iterations[p]


def test_deterministic() -> None:
    rng = np.random.default_rng(5)
    x0, lower, upper = random_box(rng, 50, 2, 2.0)
    a = lockstep_lm(rosenbrock, x0, lower, upper)
    b = lockstep_lm(rosenbrock, x0, lower, upper)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.status, b.status)
    assert (a.n_evals, a.rows_evaluated) == (b.n_evals, b.rows_evaluated)


# --- accept and groups ------------------------------------------------------------------------------


def double_well(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """r = (x^2 - 1, 0.3 (x - 1)): zero residual at x = 1, a local minimum with positive cost near x = -1."""
    r = np.stack([x[:, 0] ** 2 - 1.0, 0.3 * (x[:, 0] - 1.0)], axis=1)
    J = np.stack([2.0 * x[:, 0], np.full(x.shape[0], 0.3)], axis=1)[:, :, None]
    return r, J, np.ones(x.shape[0], dtype=bool)


def small_residual(r: np.ndarray, idx: np.ndarray) -> np.ndarray:
    return np.linalg.norm(r, axis=1) < 1e-6


def test_accept_and_group_done() -> None:
    rng = np.random.default_rng(9)
    G, S = 30, 10
    groups = np.repeat(np.arange(G) * 7 + 3, S)  # arbitrary labels
    x0 = rng.uniform(-3.0, 3.0, (G * S, 1))
    x0[:S] = -rng.uniform(0.5, 1.5, (S, 1))  # group 0: every start in the bad basin
    x0[S] = 1.0  # group 1: one start already at the solution
    lower, upper = np.array([-3.0]), np.array([3.0])
    rec = Recorder(double_well, lower, upper)
    res = lockstep_lm(rec, x0, lower, upper, accept=small_residual, groups=groups)
    P = G * S
    check_result(res, np.broadcast_to(lower, (P, 1)), np.broadcast_to(upper, (P, 1)))
    evals = rec.evaluations(P)
    np.testing.assert_array_equal(evals, 1 + res.iterations)

    acc = res.status == ACCEPTED
    assert np.all(small_residual(res.residual[acc], np.flatnonzero(acc)))
    np.testing.assert_allclose(res.x[acc, 0], 1.0, atol=1e-6)
    assert np.all(res.status[:S] == CONVERGED)  # nobody accepted in group 0
    assert res.status[S] == ACCEPTED and res.iterations[S] == 0  # accepted at x0
    assert np.all(res.status[S + 1 : 2 * S] == GROUP_DONE) and np.all(evals[S + 1 : 2 * S] == 1)

    for g in np.unique(groups):
        members = np.flatnonzero(groups == g)
        if not np.any(res.status[members] == ACCEPTED):
            assert not np.any(res.status[members] == GROUP_DONE)
            continue
        t = res.iterations[members][res.status[members] == ACCEPTED].min()
        # Every problem accepted at the first acceptance's iteration; the group-mates stopped then, too.
        assert np.all(res.iterations[members][res.status[members] == ACCEPTED] == t)
        done = members[res.status[members] == GROUP_DONE]
        assert np.all(res.iterations[done] == t)
        for _, idx, _ in rec.calls[t + 1 :]:
            assert not np.isin(idx, members).any(), "a finished group was evaluated again"
        # Those that finished earlier on their own did so before t.
        own = members[np.isin(res.status[members], [CONVERGED, MAX_ITER])]
        assert np.all(res.iterations[own] <= t)
    assert np.count_nonzero(res.status == GROUP_DONE) > 50


def test_accept_without_groups_stops_only_that_problem() -> None:
    x0 = np.array([[0.5], [2.5], [-1.2]])
    res = lockstep_lm(double_well, x0, np.array([-3.0]), np.array([3.0]), accept=small_residual)
    assert res.status.tolist() == [ACCEPTED, ACCEPTED, CONVERGED]


# --- domain (ok) handling ---------------------------------------------------------------------------


def cubic_with_domain(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """r = x^3 - 1 (root at 1), defined only for x <= 1.5 (NaN beyond)."""
    ok = x[:, 0] <= 1.5
    r = np.where(ok, x[:, 0] ** 3 - 1.0, np.nan)[:, None]
    J = np.where(ok, 3.0 * x[:, 0] ** 2, np.nan)[:, None, None]
    return r, J, ok


def test_infeasible_start_and_infeasible_trials() -> None:
    x0 = np.array([[0.1], [2.0], [0.3], [1.6], [-0.5]])
    lower, upper = np.array([-np.inf]), np.array([np.inf])
    rec = Recorder(cubic_with_domain, lower, upper)
    res = lockstep_lm(rec, x0, lower, upper)
    assert res.status.tolist() == [CONVERGED, INFEASIBLE_START, CONVERGED, INFEASIBLE_START, CONVERGED]
    evals = rec.evaluations(5)
    assert evals[1] == evals[3] == 1 and res.iterations[1] == res.iterations[3] == 0
    assert np.all(np.isinf(res.cost[[1, 3]])) and np.all(np.isnan(res.residual[[1, 3]]))
    np.testing.assert_array_equal(res.x[[1, 3]], x0[[1, 3]])
    np.testing.assert_allclose(res.x[[0, 2, 4], 0], 1.0, atol=1e-9)
    # The first Gauss-Newton-like steps from 0.1 overshoot into x > 1.5 and were rejected there.
    rejected = [x[~ok] for x, idx, ok in rec.calls[1:] if (~ok).any()]
    assert rejected and np.all(np.concatenate(rejected) > 1.5)
    assert res.rows_evaluated == sum(idx.size for _, idx, _ in rec.calls) == 5 + res.iterations.sum()


def test_non_finite_residual_counts_as_infeasible() -> None:
    def fun(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with np.errstate(invalid="ignore"):
            r = np.log(x)  # NaN for x < 0, reported ok
        return r, (1.0 / x)[:, :, None], np.ones(x.shape[0], dtype=bool)

    res = lockstep_lm(fun, np.array([[-1.0], [3.0]]), np.array([-5.0]), np.array([5.0]))
    assert res.status.tolist() == [INFEASIBLE_START, CONVERGED]
    np.testing.assert_allclose(res.x[1], 1.0, atol=1e-8)


# --- active set, bounds, iteration limit ---------------------------------------------------------


def test_active_set_compression() -> None:
    rng = np.random.default_rng(13)
    P = 300
    x0, lower, upper = random_box(rng, P, 2, 2.5)
    rec = Recorder(rosenbrock, lower, upper)
    res = lockstep_lm(rec, x0, lower, upper, options=LMOptions(max_iter=300))
    evals = rec.evaluations(P)
    assert res.rows_evaluated == int(evals.sum()) == sum(idx.size for _, idx, _ in rec.calls)
    np.testing.assert_array_equal(evals, 1 + res.iterations)
    assert res.n_evals == len(rec.calls)
    for j, (_, idx, _) in enumerate(rec.calls[1:], start=1):
        assert np.all(res.iterations[idx] >= j), "a finished problem was evaluated"
    sizes = [idx.size for _, idx, _ in rec.calls]
    assert sizes[0] == P and sizes[-1] < P / 10
    assert res.iterations.max() == res.n_evals - 1


def test_bounds_active_at_solution() -> None:
    """min of 0.5((x-2)^2 + (y+3)^2) over [-1, 1]^2 is at (1, -1); per-problem (P, n) bounds."""

    def fun(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = x - np.array([2.0, -3.0])
        return r, np.broadcast_to(np.eye(2), (x.shape[0], 2, 2)).copy(), np.ones(x.shape[0], dtype=bool)

    x0 = np.array([[0.0, 0.0], [5.0, -5.0], [-1.0, 1.0]])  # the second start is clipped into the box
    lower = np.tile([-1.0, -1.0], (3, 1))
    upper = np.tile([1.0, 1.0], (3, 1))
    upper[2] = [3.0, 1.0]
    rec = Recorder(fun, lower, upper)
    res = lockstep_lm(rec, x0, lower, upper)
    np.testing.assert_allclose(res.x, [[1.0, -1.0], [1.0, -1.0], [2.0, -1.0]], atol=1e-12)
    assert np.all(res.status == CONVERGED)


def test_max_iter() -> None:
    x0 = np.array([[-1.2, 1.0], [-1.5, 2.0]])
    res = lockstep_lm(rosenbrock, x0, np.full(2, -np.inf), np.full(2, np.inf), options=LMOptions(max_iter=3))
    assert np.all(res.status == MAX_ITER) and np.all(res.iterations == 3)
    assert res.n_evals == 4 and res.rows_evaluated == 8
    assert np.all(res.cost < 0.5 * np.sum(rosenbrock(x0, np.arange(2))[0] ** 2, axis=1))  # the best point kept
    zero = lockstep_lm(rosenbrock, x0, np.full(2, -np.inf), np.full(2, np.inf), options=LMOptions(max_iter=0))
    assert np.all(zero.status == MAX_ITER) and zero.n_evals == 1


def test_underdetermined_zero_residual() -> None:
    """m = 1 < n = 5: a sphere constraint; LM with damping reaches zero residual."""

    def fun(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (np.sum(x**2, axis=1) - 1.0)[:, None], (2.0 * x)[:, None, :], np.ones(x.shape[0], dtype=bool)

    rng = np.random.default_rng(2)
    x0 = rng.normal(size=(100, 5))
    res = lockstep_lm(fun, x0, np.full(5, -np.inf), np.full(5, np.inf))
    assert np.all(res.status == CONVERGED)
    np.testing.assert_allclose(np.linalg.norm(res.x, axis=1), 1.0, atol=1e-8)


# --- edge cases and input validation -------------------------------------------------------------


def test_empty_batch() -> None:
    def never(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise AssertionError("fun called for P = 0")

    res = lockstep_lm(never, np.zeros((0, 3)), np.zeros(3), np.ones(3), groups=np.zeros(0, dtype=int))
    assert res.x.shape == (0, 3) and res.cost.shape == (0,) and res.status.shape == (0,)
    assert res.n_evals == 0 and res.rows_evaluated == 0


def test_one_unknown() -> None:
    def fun(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.cos(x) - 0.5, -np.sin(x)[:, :, None], np.ones(x.shape[0], dtype=bool)

    x0 = np.linspace(0.2, 2.0, 10)[:, None]
    res = lockstep_lm(fun, x0, np.array([0.0]), np.array([np.pi]))
    np.testing.assert_allclose(res.x[:, 0], np.pi / 3, atol=1e-9)


@pytest.mark.parametrize(
    ("x0", "lower", "upper", "match"),
    [
        (np.array([[0.0, np.nan]]), np.zeros(2), np.ones(2), "NaN"),
        (np.array([[0.0, np.inf]]), np.zeros(2), np.ones(2), "NaN or inf"),
        (np.zeros(2), np.zeros(2), np.ones(2), r"x0 must have shape \(P, n\), got \(2,\)"),
        (np.zeros((3, 2)), np.zeros(3), np.ones(2), r"lower must have shape .*got \(3,\)"),
        (np.zeros((3, 2)), np.zeros(2), np.ones((2, 2)), r"upper must have shape .*\(3, 2\).*got \(2, 2\)"),
        (np.zeros((3, 2)), np.ones(2), np.zeros(2), "lower > upper"),
        (np.zeros((3, 2)), np.array([0.0, np.nan]), np.ones(2), "lower contains NaN"),
    ],
)
def test_bad_inputs(x0: np.ndarray, lower: np.ndarray, upper: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        lockstep_lm(rosenbrock, x0, lower, upper)


def test_bad_groups_and_fun_shapes() -> None:
    x0 = np.zeros((3, 2))
    lo, hi = np.full(2, -1.0), np.full(2, 1.0)
    with pytest.raises(ValueError, match=r"groups must have shape \(P,\) = \(3,\), got \(2,\)"):
        lockstep_lm(rosenbrock, x0, lo, hi, groups=np.zeros(2, dtype=int))

    def bad_J(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, J, ok = rosenbrock(x, idx)
        return r, J[:, :, :1], ok

    with pytest.raises(ValueError, match=r"J of shape \(3, 2, 1\); expected \(k, m, n\) = \(3, 2, 2\)"):
        lockstep_lm(bad_J, x0, lo, hi)

    def bad_ok(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r, J, _ = rosenbrock(x, idx)
        return r, J, np.ones((x.shape[0], 1), dtype=bool)

    with pytest.raises(ValueError, match=r"ok of shape \(3, 1\)"):
        lockstep_lm(bad_ok, x0, lo, hi)

    def scalar_accept(r: np.ndarray, idx: np.ndarray) -> Any:
        return np.bool_(True)

    with pytest.raises(ValueError, match=r"accept returned shape \(\)"):
        lockstep_lm(rosenbrock, x0, lo, hi, accept=scalar_accept)


def test_bad_options() -> None:
    with pytest.raises(ValueError, match="lambda0"):
        LMOptions(lambda0=0.0)
    with pytest.raises(ValueError, match="xtol"):
        LMOptions(xtol=-1.0)

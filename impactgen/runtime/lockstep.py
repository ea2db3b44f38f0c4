"""Bounded Levenberg–Marquardt for many small independent least-squares problems, run in lockstep.

:func:`lockstep_lm` minimises ``0.5 * ||r_p(x_p)||^2`` subject to ``lower_p <= x_p <= upper_p`` for
``P`` independent problems ``p`` at once (each with ``n`` unknowns and ``m`` residuals, both small).
Every iteration makes **one** batched call of the caller's ``fun`` for the trial points of all
still-active problems, and does the per-problem linear algebra as NumPy operations on ``(k, n, n)``
stacks (``np.linalg.solve``): there is no Python loop over problems.  It exists because a
per-problem loop around :func:`scipy.optimize.least_squares` spends tens of microseconds of Python
overhead per residual call, which dominates when the residual is compiled C code evaluated in bulk.

Algorithm (per problem, all problems advanced together)
-------------------------------------------------------
The method is Levenberg–Marquardt with the damping strategy of Nielsen (H. B. Nielsen, "Damping
parameter in Marquardt's method", IMM-REP-1999-05, DTU, 1999) as presented in K. Madsen,
H. B. Nielsen and O. Tingleff, "Methods for non-linear least squares problems", 2nd ed., IMM, DTU,
2004, Algorithm 3.16, extended to simple bounds by projection:

1. At the current point ``x`` (with residual ``r``, Jacobian ``J``): gradient ``g = J^T r``,
   Gauss–Newton matrix ``A = J^T J``.  Initially ``λ = lambda0 * max(diag A)``, ``ν = 2``.
2. Active bounds: a variable sitting on its lower bound with ``g_i > 0`` (or on its upper bound with
   ``g_i < 0``), i.e. one the descent direction would push outside the box, is *fixed* for this
   step.  Its row and column of ``A + λI`` are replaced by those of the identity and its gradient
   component by zero, so that the reduced system is solved in the same batched call as the others.
   The remaining gradient is the projected gradient; if its inf-norm is ``<= gtol`` the problem is
   CONVERGED.
3. Step: solve ``(A + λI) δ = -g`` on the free variables, project the trial point
   ``x_t = clip(x + δ, lower, upper)`` and use the projected step ``h = x_t - x``.  If
   ``||h|| <= xtol * (||x|| + xtol)`` the problem is CONVERGED (Madsen et al., eq. 3.2b).
4. Evaluate ``fun`` at all trial points (one batched call).  Gain ratio
   ``ρ = (F(x) - F(x_t)) / (L(0) - L(h))`` with the linear model's predicted decrease
   ``L(0) - L(h) = -g·h - ½||J h||²`` (exact for the projected step, too).  The step is accepted iff
   the point is in the model's domain (``ok``), the cost decreased and the predicted decrease is
   positive (so ``ρ > 0``).  Accepted: ``x ← x_t``, ``λ ← λ * max(1/3, 1 - (2ρ - 1)^3)``,
   ``ν ← 2``.  Rejected (including ``ok`` False at the trial point): ``λ ← λ ν``, ``ν ← 2ν``.
   ``λ`` is kept ``>= 1e-14 * max(diag A)`` so that ``A + λI`` stays numerically non-singular for
   rank-deficient ``J`` (``m < n``), where the damping alone regularises the step.
5. On an accepted step whose relative cost decrease is ``<= ftol`` the problem is CONVERGED.
   The caller's ``accept(r, idx)`` is evaluated on the residuals of every accepted point (and at
   ``x0``); a problem for which it is true stops as ACCEPTED at that point.  With ``groups``, the
   first acceptance within a group stops every other still-active problem of the group as
   GROUP_DONE in the same iteration (if several problems of a group are accepted in the same
   iteration, all of them are ACCEPTED).

Because only cost-decreasing steps are accepted, the final ``x`` of each problem is the best point
it visited.  Problems that finish are removed from the working set (the arrays are compressed), so
later iterations evaluate only the still-active ones.  The algorithm is deterministic.

Bookkeeping: ``iterations[p]`` counts the step attempts of problem ``p``; every attempt with a
finite step costs one evaluation, so normally ``rows_evaluated == P + iterations.sum()`` (the
``P`` evaluations at ``x0``).  A step that is not finite (overflow in the solve) is rejected
without evaluating ``fun``.  If ``λ`` overflows (no representable step decreases the cost, e.g. at
the edge of the model's domain with ``xtol = 0``), the problem is reported CONVERGED.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ACCEPTED",
    "CONVERGED",
    "GROUP_DONE",
    "INFEASIBLE_START",
    "MAX_ITER",
    "STATUS_NAMES",
    "LMOptions",
    "LMResult",
    "lockstep_lm",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

ResidualFunction = Callable[[FloatArray, IntArray], tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]]
"""``fun(x, idx) -> (r, J, ok)``: ``x`` (k, n), ``idx`` (k,) problem indices; ``r`` (k, m), ``J`` (k, m, n), ``ok`` (k,)."""

AcceptFunction = Callable[[FloatArray, IntArray], NDArray[np.bool_]]
"""``accept(r, idx) -> (k,) bool``: ``r`` (k, m) residuals at accepted points, ``idx`` their problem indices."""

ACCEPTED = 0
"""The caller's ``accept`` was true at the final point."""
CONVERGED = 1
"""A tolerance (gtol, xtol, ftol) was met, or no representable step decreases the cost."""
MAX_ITER = 2
"""``max_iter`` iterations were done without meeting a stopping rule."""
INFEASIBLE_START = 3
"""``fun`` reported ``ok`` False (or a non-finite residual/Jacobian) at ``x0``; never evaluated again."""
GROUP_DONE = 4
"""Another problem of the same group was ACCEPTED first; this one was stopped."""

STATUS_NAMES: dict[int, str] = {
    ACCEPTED: "ACCEPTED",
    CONVERGED: "CONVERGED",
    MAX_ITER: "MAX_ITER",
    INFEASIBLE_START: "INFEASIBLE_START",
    GROUP_DONE: "GROUP_DONE",
}

_LAMBDA_FLOOR = 1e-14
"""Lower bound of λ relative to max(diag(J^T J)): keeps the damped system non-singular for m < n."""


@dataclass(frozen=True)
class LMOptions:
    """Stopping rules and damping of :func:`lockstep_lm` (the same for every problem)."""

    max_iter: int = 100
    """Iterations; each one is one batched evaluation of the trial points of the active problems."""
    lambda0: float = 1e-3
    """Initial damping, relative to ``max(diag(J^T J))`` at ``x0`` (Madsen et al.'s τ)."""
    xtol: float = 1e-10
    """Stop a problem when ``||h|| <= xtol * (||x|| + xtol)`` for its (projected) step ``h``."""
    gtol: float = 1e-12
    """Stop when the inf-norm of the projected gradient ``J^T r`` is ``<= gtol``."""
    ftol: float = 1e-14
    """Stop when an accepted step decreases the cost by ``<= ftol * cost`` (relative)."""

    def __post_init__(self) -> None:
        if self.max_iter < 0:
            raise ValueError(f"max_iter must be >= 0, got {self.max_iter}")
        if not (np.isfinite(self.lambda0) and self.lambda0 > 0):
            raise ValueError(f"lambda0 must be finite and > 0, got {self.lambda0}")
        for name in ("xtol", "gtol", "ftol"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")


@dataclass
class LMResult:
    """Outcome of :func:`lockstep_lm`, one row per problem."""

    x: FloatArray
    """(P, n) final point of each problem (its best point: only cost-decreasing steps are taken)."""
    cost: FloatArray
    """(P,) ``0.5 * ||r||^2`` at ``x``; ``inf`` for INFEASIBLE_START."""
    residual: FloatArray
    """(P, m) residual at ``x``; NaN rows for INFEASIBLE_START (``m = 0`` if ``P = 0``)."""
    status: IntArray
    """(P,) one of ACCEPTED, CONVERGED, MAX_ITER, INFEASIBLE_START, GROUP_DONE."""
    iterations: IntArray
    """(P,) step attempts of each problem (each normally one evaluation, besides the one at ``x0``)."""
    n_evals: int = 0
    """Batched calls of ``fun`` made."""
    rows_evaluated: int = 0
    """Total problem-evaluations (sum of the batch sizes of all calls)."""

    def counts(self) -> dict[str, int]:
        """Number of problems per status name."""
        return {name: int(np.count_nonzero(self.status == code)) for code, name in STATUS_NAMES.items()}


def _as_bounds(value: object, name: str, P: int, n: int) -> FloatArray:
    """Bounds as a (1, n) (shared) or (P, n) (per-problem) array."""
    b = np.asarray(value, dtype=np.float64)
    if b.shape == (n,):
        b = b.reshape(1, n)
    elif b.shape != (P, n):
        raise ValueError(f"{name} must have shape (n,) = ({n},) or (P, n) = ({P}, {n}), got {b.shape}")
    if np.isnan(b).any():
        raise ValueError(f"{name} contains NaN")
    return np.array(b, dtype=np.float64, order="C")


class _Evaluator:
    """Calls ``fun`` on a batch, validates the shapes of what it returns and counts the calls."""

    def __init__(self, fun: ResidualFunction, n: int) -> None:
        self.fun = fun
        self.n = n
        self.m: int | None = None
        self.n_evals = 0
        self.rows = 0

    def __call__(self, x: FloatArray, idx: IntArray) -> tuple[FloatArray, FloatArray, BoolArray]:
        k = x.shape[0]
        r_raw, J_raw, ok_raw = self.fun(x.copy(), idx.copy())
        self.n_evals += 1
        self.rows += k
        r = np.asarray(r_raw, dtype=np.float64)
        J = np.asarray(J_raw, dtype=np.float64)
        ok = np.asarray(ok_raw)
        if r.ndim != 2 or r.shape[0] != k:
            raise ValueError(f"fun returned r of shape {r.shape}; expected (k, m) with k = {k}")
        if self.m is None:
            self.m = r.shape[1]
        m = self.m
        if r.shape != (k, m):
            raise ValueError(f"fun returned r of shape {r.shape}; expected (k, m) = ({k}, {m})")
        if J.shape != (k, m, self.n):
            raise ValueError(f"fun returned J of shape {J.shape}; expected (k, m, n) = ({k}, {m}, {self.n})")
        if ok.shape != (k,):
            raise ValueError(f"fun returned ok of shape {ok.shape}; expected (k,) = ({k},)")
        good: BoolArray = np.asarray(ok, dtype=bool) & np.isfinite(r).all(axis=1) & np.isfinite(J).all(axis=(1, 2))
        return r, J, good


def _call_accept(accept: AcceptFunction, r: FloatArray, idx: IntArray) -> BoolArray:
    k = r.shape[0]
    if k == 0:
        return np.zeros(0, dtype=bool)
    a = np.asarray(accept(r.copy(), idx.copy()))
    if a.shape != (k,):
        raise ValueError(f"accept returned shape {a.shape}; expected (k,) = ({k},)")
    return a.astype(bool)


def lockstep_lm(
    fun: ResidualFunction,
    x0: NDArray[np.floating] | FloatArray,
    lower: NDArray[np.floating] | FloatArray,
    upper: NDArray[np.floating] | FloatArray,
    *,
    accept: AcceptFunction | None = None,
    groups: NDArray[np.integer] | None = None,
    options: LMOptions = LMOptions(),
) -> LMResult:
    """Solve ``P`` bounded nonlinear least-squares problems in lockstep (see the module docstring).

    Parameters
    ----------
    fun
        ``fun(x, idx) -> (r, J, ok)``.  ``x`` is ``(k, n)``, ``idx`` the ``(k,)`` indices (into the
        full batch) of those problems; returns residuals ``r`` ``(k, m)``, Jacobians ``J``
        ``(k, m, n)`` and ``ok`` ``(k,)`` bool, False where the point is outside the model's domain
        (``r``/``J`` of those rows are ignored and may be NaN; non-finite rows count as not ok).
        It receives copies and is never called with ``k = 0``.
    x0
        ``(P, n)`` starting points; must be finite.  They are clipped into the bounds.
    lower, upper
        ``(n,)`` or ``(P, n)`` bounds, possibly infinite, ``lower <= upper``.
    accept
        ``accept(r, idx) -> (k,) bool`` on the residuals of accepted points (and of ``x0``): true
        stops the problem as ACCEPTED.
    groups
        ``(P,)`` integer labels: once a problem of a group is ACCEPTED, the other active problems of
        that group stop as GROUP_DONE.
    options
        Tolerances and damping (:class:`LMOptions`).

    Raises
    ------
    ValueError
        On NaN/inf in ``x0``, NaN in the bounds, ``lower > upper``, mismatched shapes (of the inputs,
        or of what ``fun``/``accept`` return; the message names the shapes).
    """
    x0a = np.asarray(x0, dtype=np.float64)
    if x0a.ndim != 2:
        raise ValueError(f"x0 must have shape (P, n), got {x0a.shape}")
    P, n = x0a.shape
    if n == 0:
        raise ValueError(f"x0 must have at least one unknown (n >= 1), got shape {x0a.shape}")
    if not np.isfinite(x0a).all():
        bad = np.flatnonzero(~np.isfinite(x0a).all(axis=1))
        raise ValueError(f"x0 contains NaN or inf (problems {bad[:10].tolist()}{' ...' if bad.size > 10 else ''})")
    lo_all = _as_bounds(lower, "lower", P, n)
    hi_all = _as_bounds(upper, "upper", P, n)
    if (lo_all > hi_all).any():
        raise ValueError("lower > upper for some bounds")
    gcode: IntArray | None = None
    n_groups = 0
    if groups is not None:
        g_arr = np.asarray(groups)
        if g_arr.shape != (P,):
            raise ValueError(f"groups must have shape (P,) = ({P},), got {g_arr.shape}")
        if P > 0 and not np.issubdtype(g_arr.dtype, np.integer):
            raise ValueError(f"groups must be integers, got dtype {g_arr.dtype}")
        uniq, inverse = np.unique(g_arr, return_inverse=True)
        gcode = inverse.astype(np.int64).reshape(P)
        n_groups = uniq.size

    x_out = np.clip(x0a, lo_all, hi_all)
    cost_out = np.full(P, np.inf)
    status_out = np.full(P, -1, dtype=np.int64)
    iter_out = np.zeros(P, dtype=np.int64)
    evaluate = _Evaluator(fun, n)
    if P == 0:
        return LMResult(x_out, cost_out, np.zeros((0, 0)), status_out, iter_out)

    # Evaluation at x0 (all problems).
    idx = np.arange(P, dtype=np.int64)
    r, J, ok = evaluate(x_out, idx)
    m = r.shape[1]
    res_out = np.full((P, m), np.nan)
    status_out[~ok] = INFEASIBLE_START

    # Working set: the still-active problems, compressed.
    rows0 = np.flatnonzero(ok)
    x = x_out.take(rows0, axis=0)
    per_problem_bounds = lo_all.shape[0] > 1 or hi_all.shape[0] > 1
    lo = np.broadcast_to(lo_all, (P, n)).take(rows0, axis=0) if per_problem_bounds else lo_all
    hi = np.broadcast_to(hi_all, (P, n)).take(rows0, axis=0) if per_problem_bounds else hi_all
    r = r.take(rows0, axis=0)
    J = J.take(rows0, axis=0)
    idx = idx[rows0]
    cost = 0.5 * np.einsum("km,km->k", r, r)
    diag0 = np.einsum("kmi,kmi->ki", J, J).max(axis=1, initial=0.0)
    lam = options.lambda0 * np.where(diag0 > 0, diag0, 1.0)
    nu = np.full(idx.size, 2.0)
    wg = gcode[idx] if gcode is not None else None
    group_done = np.zeros(n_groups, dtype=bool)
    it = 0

    def retire(mask: BoolArray, code: int) -> None:
        """Write the rows in ``mask`` of the working set to the output with ``code``."""
        sel = np.flatnonzero(mask)
        rows = idx[sel]
        x_out[rows] = x.take(sel, axis=0)
        cost_out[rows] = cost[sel]
        res_out[rows] = r.take(sel, axis=0)
        status_out[rows] = code
        iter_out[rows] = it

    def accept_and_groups(cand: BoolArray, active: BoolArray) -> BoolArray:
        """Apply ``accept`` to the ``cand`` rows; retire ACCEPTED ones and their ``active`` group-mates
        (GROUP_DONE); return the rows to drop."""
        drop = np.zeros(idx.size, dtype=bool)
        if accept is None or not cand.any():
            return drop
        acc_rows = np.flatnonzero(cand)[_call_accept(accept, r[cand], idx[cand])]
        if acc_rows.size == 0:
            return drop
        drop[acc_rows] = True
        retire(drop, ACCEPTED)
        if wg is not None:
            group_done[wg[acc_rows]] = True
            gd = group_done[wg] & active & ~drop
            retire(gd, GROUP_DONE)
            drop |= gd
        return drop

    everyone = np.ones(idx.size, dtype=bool)
    drop = accept_and_groups(everyone, everyone)
    keep = ~drop

    while True:
        if not keep.all():
            kept = np.flatnonzero(keep)  # integer take: much faster than boolean masks on 2-D/3-D arrays
            x, r, J = x.take(kept, axis=0), r.take(kept, axis=0), J.take(kept, axis=0)
            if per_problem_bounds:
                lo, hi = lo.take(kept, axis=0), hi.take(kept, axis=0)
            idx, cost, lam, nu = idx[kept], cost[kept], lam[kept], nu[kept]
            if wg is not None:
                wg = wg[kept]
        if idx.size == 0:
            break
        if it >= options.max_iter:
            retire(np.ones(idx.size, dtype=bool), MAX_ITER)
            break

        # Gradient, Gauss-Newton matrix and the variables held at a bound for this step.
        g = np.einsum("kmn,km->kn", J, r)
        A = np.matmul(J.transpose(0, 2, 1), J)
        fixed = ((x <= lo) & (g > 0)) | ((x >= hi) & (g < 0))
        free = ~fixed
        gp = np.where(free, g, 0.0)
        done = np.abs(gp).max(axis=1) <= options.gtol
        lam_bad = ~np.isfinite(lam)
        done |= lam_bad
        if done.any():
            retire(done, CONVERGED)

        # Damped, reduced system: fixed rows/cols -> identity; solved for all problems at once.
        maxdiag = np.einsum("kii->ki", A).max(axis=1)
        lam = np.maximum(lam, _LAMBDA_FLOOR * maxdiag)
        M = A * (free[:, :, None] & free[:, None, :])
        diag_view = np.einsum("kii->ki", M)  # a writable view of the diagonals
        diag_view += np.where(free, lam[:, None], 1.0)
        with np.errstate(all="ignore"):
            try:
                delta = np.linalg.solve(M, -gp[:, :, None])[:, :, 0]
            except np.linalg.LinAlgError:
                delta = np.matmul(np.linalg.pinv(M), -gp[:, :, None])[:, :, 0]
            xt = np.clip(x + delta, lo, hi)
            h = xt - x
        finite = np.asarray(np.isfinite(h).all(axis=1), dtype=bool)
        small = finite & (np.linalg.norm(h, axis=1) <= options.xtol * (np.linalg.norm(x, axis=1) + options.xtol))
        small &= ~done
        if small.any():
            retire(small, CONVERGED)
        live = ~(done | small)
        it += 1

        # One batched evaluation of the trial points of the live problems with a finite step.
        ev_rows = np.flatnonzero(live & finite)
        cost_t = np.full(idx.size, np.inf)
        if ev_rows.size:
            r_ev, J_ev, ok_ev = evaluate(xt.take(ev_rows, axis=0), idx[ev_rows])
            cost_t[ev_rows[ok_ev]] = 0.5 * np.einsum("km,km->k", r_ev[ok_ev], r_ev[ok_ev])

        with np.errstate(all="ignore"):
            actual = cost - cost_t  # -inf where not evaluated or not ok
            hf = np.where(finite[:, None], h, 0.0)
            Jh = np.einsum("kmn,kn->km", J, hf)
            pred = -np.einsum("kn,kn->k", g, hf) - 0.5 * np.einsum("km,km->k", Jh, Jh)
            accepted = live & (actual > 0) & (pred > 0)
            rho = np.where(accepted, actual / np.where(pred > 0, pred, 1.0), 0.0)
            rejected = live & ~accepted
            lam = np.where(accepted, lam * np.maximum(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), lam)
            lam = np.where(rejected, lam * nu, lam)
            nu = np.where(accepted, 2.0, np.where(rejected, 2.0 * nu, nu))
            rel_small = accepted & (actual <= options.ftol * cost)
        if ev_rows.size:
            acc_ev = accepted[ev_rows]
            rows = ev_rows[acc_ev]
            x[rows] = xt[rows]
            r[rows] = r_ev[acc_ev]
            J[rows] = J_ev[acc_ev]
            cost[rows] = cost_t[rows]

        drop = accept_and_groups(accepted, live)
        conv_f = rel_small & ~drop
        if conv_f.any():
            retire(conv_f, CONVERGED)
        keep = live & ~drop & ~conv_f

    return LMResult(
        x=x_out,
        cost=cost_out,
        residual=res_out,
        status=status_out,
        iterations=iter_out,
        n_evals=evaluate.n_evals,
        rows_evaluated=evaluate.rows,
    )

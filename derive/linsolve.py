"""Linear solves with the mass matrix done at run time, not symbolically (issue 15, section 1).

Every reset law of paper 1 (eqs. (4), (5)/(10), (9)-(10)) and the stacked law of a simultaneous
impact reads M^{-1} only through X = M(q)^{-1} B(q), B = [dh^T | C^T] (the guard's differential and
its constraint forms as columns).  For a dense, configuration-dependent M with more than
:data:`RUNTIME_SOLVE_MIN_N` - 1 coordinates a symbolic LU or adjugate of M grows as n^3 (the
reset of a 10-link chain printed 1,320 operations after CSE), so :func:`derive.impact.derive_reset`
leaves X as placeholder symbols and records the solve as a :class:`RuntimeSolve`: the symbolic
work stays in forming M(q) and B(q), and every backend solves M X = B numerically (the generated C
by the Cholesky factorisation it already uses for the equations of motion, CasADi by
``casadi.solve``, NumPy by ``numpy.linalg.solve``).

Jacobians through a solve: with M X = B, dX/dw = M^{-1} (dB/dw - (dM/dw) X) (the same factor,
one more right-hand side per input w), so d f(w, X(w)) / dw = df/dw + (df/dX) dX/dw.
:func:`solved_jacobian_program` writes this as straight-line code with one more solve (reusing the
factor); :func:`lambdify_solved` and :func:`lambdify_solved_jacobian` evaluate values and
Jacobians in NumPy for the Python backend.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from derive.forward import forward_jacobian
from derive.mechanics import SYMBOLIC_SOLVE_MAX_N
from derive.size import lambdify_cse

#: Dense configuration-dependent mass matrices of at least this size are solved at run time in
#: the reset laws (as in the equations of motion, :data:`derive.mechanics.SYMBOLIC_SOLVE_MAX_N`).
RUNTIME_SOLVE_MIN_N = SYMBOLIC_SOLVE_MAX_N + 1


@dataclass(frozen=True)
class RuntimeSolve:
    """X = M^{-1} B, solved numerically where the expressions are evaluated.

    Attributes:
        out: the n*k placeholder symbols of X, column-major (X[i, c] is ``out[c * n + i]``).
        matrix: the n*n entries of M (row-major; symmetric positive definite where the model is valid).
        rhs: the n*k entries of B, column-major.  M and B are free of every solve's placeholders.
        n, k: the sizes.
        reuse: the index (in the same sequence of solves) of an earlier solve with the same matrix,
            whose factorisation this one reuses (then ``matrix`` repeats it), or None.
    """

    out: tuple[sp.Symbol, ...]
    matrix: tuple[sp.Expr, ...]
    rhs: tuple[sp.Expr, ...]
    n: int
    k: int
    reuse: int | None = None

    def column(self, c: int) -> sp.Matrix:
        """Column c of X as an (n x 1) matrix of placeholders."""
        return sp.Matrix(self.out[c * self.n : (c + 1) * self.n])

    @property
    def symbols(self) -> set[sp.Symbol]:
        return set(self.out)


def runtime_solve(mass: sp.MatrixBase, rhs: sp.MatrixBase, name: str) -> RuntimeSolve:
    """The :class:`RuntimeSolve` of M X = rhs with placeholders ``{name}_{c}_{i}`` (real)."""
    n, k = rhs.rows, rhs.cols
    out = tuple(sp.Symbol(f"{name}_{c}_{i}", real=True) for c in range(k) for i in range(n))
    return RuntimeSolve(
        out=out,
        matrix=tuple(mass[i, j] for i in range(n) for j in range(n)),
        rhs=tuple(rhs[i, c] for c in range(k) for i in range(n)),
        n=n,
        k=k,
    )


def needs_runtime_solve(mass: sp.MatrixBase, q: Sequence[sp.Symbol]) -> bool:
    """Whether a reset law solves with ``mass`` at run time: dense, depending on q, n >= RUNTIME_SOLVE_MIN_N."""
    n = mass.rows
    if n < RUNTIME_SOLVE_MIN_N:
        return False
    if all(mass[i, j] == 0 for i in range(n) for j in range(n) if i != j):
        return False
    return any(e.has(*q) for e in mass)


def _check_plain(solves: Sequence[RuntimeSolve]) -> None:
    placeholders = set().union(*(s.symbols for s in solves)) if solves else set()
    for s in solves:
        if any(e.free_symbols & placeholders for e in (*s.matrix, *s.rhs)):
            raise ValueError("a runtime solve's matrix or right-hand side reads another solve's result")


def _lambdify(args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr]) -> Callable[..., np.ndarray]:
    # dummify: the placeholders' names (X.wall_0_1) are not Python identifiers
    f = sp.lambdify(list(args), sp.Matrix(list(exprs)), modules="numpy", cse=lambdify_cse, dummify=True)

    def call(*vals: float) -> np.ndarray:
        return np.asarray(f(*vals), dtype=float).reshape(-1)

    return call


def _numeric_solve(m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """X with m X = b, NaN where m is singular or not finite (the callers report DOMAIN)."""
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(b))):
        return np.full(b.shape, np.nan)
    try:
        return np.linalg.solve(m, b)
    except np.linalg.LinAlgError:
        return np.full(b.shape, np.nan)


class _Solver:
    """Numeric values of the placeholders of ``solves`` at given argument values."""

    def __init__(self, args: Sequence[sp.Symbol], solves: Sequence[RuntimeSolve]) -> None:
        _check_plain(solves)
        self.solves = tuple(solves)
        self.parts = [_lambdify(args, [*s.matrix, *s.rhs]) for s in self.solves]

    def __call__(self, vals: Sequence[float]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per solve: (M (n x n), X (n x k))."""
        out = []
        for s, f in zip(self.solves, self.parts, strict=True):
            v = f(*vals)
            m = v[: s.n * s.n].reshape(s.n, s.n)
            b = v[s.n * s.n :].reshape(s.k, s.n).T
            out.append((m, _numeric_solve(m, b)))
        return out


def lambdify_solved(
    args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr], solves: Sequence[RuntimeSolve]
) -> Callable[..., np.ndarray]:
    """A NumPy function of ``args`` returning ``exprs`` (flat), their placeholders solved numerically."""
    if not solves:
        f0 = _lambdify(args, exprs)

        def plain(*vals: float) -> np.ndarray:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore", RuntimeWarning)
                return f0(*vals)

        return plain
    solver = _Solver(args, solves)
    xs = [x for s in solves for x in s.out]
    f = _lambdify([*args, *xs], exprs)

    def call(*vals: float) -> np.ndarray:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            xv = [x.T.reshape(-1) for _, x in solver(vals)]
            return f(*vals, *np.concatenate(xv))

    return call


def lambdify_solved_jacobian(
    args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol], solves: Sequence[RuntimeSolve]
) -> Callable[..., np.ndarray]:
    """A NumPy function of ``args`` returning the (len(exprs) x len(wrt)) Jacobian of ``exprs``
    through the solves: df/dw + (df/dX) M^{-1} (dB/dw - (dM/dw) X), the partial derivatives by
    :func:`derive.forward.forward_jacobian`."""
    from derive.forward import lambdify_jacobian

    wrt = list(wrt)
    if not solves:
        return lambdify_jacobian(args, list(exprs), wrt)
    solver = _Solver(args, solves)
    xs = [x for s in solves for x in s.out]
    df = lambdify_jacobian([*args, *xs], list(exprs), [*wrt, *xs], "lj")
    dparts = [lambdify_jacobian(args, [*s.matrix, *s.rhs], wrt, "lm") for s in solves]
    nw = len(wrt)

    def call(*vals: float) -> np.ndarray:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            solved = solver(vals)
            xv = np.concatenate([x.T.reshape(-1) for _, x in solved])
            full = df(*vals, *xv)
            jac = full[:, :nw].copy()
            pos = nw
            for s, (m, x), dp in zip(solves, solved, dparts, strict=True):
                d = dp(*vals)  # (n*n + n*k) x nw
                dm = d[: s.n * s.n].reshape(s.n, s.n, nw)
                db = d[s.n * s.n :].reshape(s.k, s.n, nw).transpose(1, 0, 2)  # n x k x nw
                # dX/dw_j = M^{-1} (dB/dw_j - dM/dw_j X), for all j and columns at once
                r = db - np.einsum("ilj,lc->icj", dm, x)
                dx = _numeric_solve(m, r.reshape(s.n, s.k * nw)).reshape(s.n, s.k, nw)
                dx_flat = dx.transpose(1, 0, 2).reshape(s.k * s.n, nw)  # column-major like s.out
                jac += full[:, pos : pos + s.n * s.k] @ dx_flat
                pos += s.n * s.k
            return jac

    return call


@dataclass(frozen=True)
class SolvedProgram:
    """Straight-line code with runtime solves: ``steps`` in order, each ``("assign", symbol,
    expression)`` or ``("solve", RuntimeSolve)``; ``results`` in terms of their symbols."""

    steps: tuple[tuple, ...]
    results: tuple[sp.Expr, ...]


def solved_jacobian_program(
    exprs: Sequence[sp.Expr],
    wrt: Sequence[sp.Symbol],
    solves: Sequence[RuntimeSolve],
    prefix: str,
    first_index: int,
) -> SolvedProgram:
    """The row-major (len(exprs) x len(wrt)) Jacobian of ``exprs`` through ``solves`` as straight-line
    code, given that the caller has already computed the solves' placeholders (and factorised
    their matrices): the forward derivatives of each solve's (M, B), the right-hand sides
    dB/dw_j - (dM/dw_j) X, one solve per original solve reusing its factor (``reuse`` =
    ``first_index`` + the original's position in ``solves``: where the caller numbers ``solves``
    from), and the forward Jacobian of ``exprs`` in (w, X) contracted with dX/dw."""
    wrt = list(wrt)
    nw = len(wrt)
    if not solves:
        plain = forward_jacobian(list(exprs), wrt, prefix)
        return SolvedProgram(tuple(("assign", sym, e) for sym, e in plain.assignments), plain.jacobian)
    _check_plain(solves)
    steps: list[tuple] = []
    dx_of: dict[tuple[sp.Symbol, int], sp.Symbol] = {}  # (X entry, j) -> placeholder of dX/dw_j
    for pos, s in enumerate(solves):
        fj = forward_jacobian([*s.matrix, *s.rhs], wrt, f"{prefix}m{pos}_")
        steps.extend(("assign", sym, e) for sym, e in fj.assignments)
        jm = fj.jacobian
        n, k = s.n, s.k
        rhs = []
        for j in range(nw):
            for c in range(k):
                for i in range(n):
                    db = jm[(n * n + c * n + i) * nw + j]
                    acc = db - sum((jm[(i * n + col) * nw + j] * s.out[c * n + col] for col in range(n)), sp.Integer(0))
                    rhs.append(acc)
        # Columns ordered (j, c): the placeholder of dX[i, c]/dw_j is d_out[(j * k + c) * n + i].
        d_out = tuple(
            sp.Symbol(f"{prefix}x{pos}_{j}_{c}_{i}", real=True) for j in range(nw) for c in range(k) for i in range(n)
        )
        steps.append(("solve", RuntimeSolve(d_out, s.matrix, tuple(rhs), n, k * nw, reuse=first_index + pos)))
        for j in range(nw):
            for c in range(k):
                for i in range(n):
                    dx_of[(s.out[c * n + i], j)] = d_out[(j * k + c) * n + i]
    xs = [x for s in solves for x in s.out]
    fj = forward_jacobian(list(exprs), [*wrt, *xs], f"{prefix}f")
    steps.extend(("assign", sym, e) for sym, e in fj.assignments)
    nx = len(xs)
    cols = nw + nx
    results = []
    for r in range(len(exprs)):
        row = fj.jacobian[r * cols : (r + 1) * cols]
        for j in range(nw):
            acc = row[j]
            for xi, x in enumerate(xs):
                part = row[nw + xi]
                if part != 0:
                    acc = acc + part * dx_of[(x, j)]
            results.append(acc)
    return SolvedProgram(tuple(steps), tuple(results))

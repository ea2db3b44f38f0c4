"""Jacobians of large DAG-shaped expressions by forward differentiation of their CSE form.

``sympy.Matrix.jacobian`` differentiates an expression as a tree: on the reset of a 4-link
chain in closed form (a symbolic LU solve with M, paper 1 eqs. (9)-(10); impactgen now solves M at
run time from 4 coordinates on, derive/linsolve.py, and the bench forces the closed form) it takes 14 s against
0.3 s here (``benchmarks/forward_bench.py``; 1.3 s at 3 links).  Here the expressions are first reduced to straight-line code by
SymPy's ``cse`` (each distinct subexpression once), then differentiated assignment by
assignment, in order: for ``x_k = f(a_1, ..., a_m)`` the tangent of x_k along input w_j is
sum_i (df/da_i) (da_i/dw_j), each local partial df/da_i a small expression, each nonzero
tangent a new symbol.  This is forward-mode automatic differentiation written out as
symbolic assignments (Griewank & Walther, *Evaluating Derivatives*, ch. 3), so the cost and
the size are proportional to (number of assignments) x (number of inputs each depends on),
and the emitted code is ordinary C.

Used for the Jacobian of a numerical flight's reset (the C impact map of issue 15, section 3),
where the reset composes with the variational equations of the flight.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from derive.size import dag_free_symbols


@dataclass(frozen=True)
class ForwardJacobian:
    """Straight-line code for a Jacobian.

    Attributes:
        assignments: (symbol, expression) in evaluation order: the CSE temps of the values,
            the local partial derivatives and the tangents, only those the Jacobian reads.
        jacobian: row-major (len(exprs) x len(wrt)) entries in terms of those symbols (or 0).
    """

    assignments: tuple[tuple[sp.Symbol, sp.Expr], ...]
    jacobian: tuple[sp.Expr, ...]


def forward_jacobian(exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol], prefix: str = "f") -> ForwardJacobian:
    """The Jacobian of ``exprs`` with respect to ``wrt`` as straight-line code (symbols named
    ``{prefix}{k}``, ``{prefix}p{k}``, ``{prefix}d{k}``: temps, partials, tangents), without the
    assignments it does not read."""
    exprs = [sp.sympify(e) for e in exprs]
    wrt = list(wrt)
    # The new symbols never coincide with the expressions' own (a parameter named like a temp).
    taken = set(wrt) | dag_free_symbols(exprs)
    temps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols(f"{prefix}", real=True, exclude=taken), order="none")
    tangent: dict[sp.Symbol, dict[int, sp.Expr]] = {w: {j: sp.Integer(1)} for j, w in enumerate(wrt)}
    out: list[tuple[sp.Symbol, sp.Expr]] = []
    partials = sp.numbered_symbols(f"{prefix}p", real=True, exclude=taken)
    tangents = sp.numbered_symbols(f"{prefix}d", real=True, exclude=taken)

    def differentiate(e: sp.Expr) -> dict[int, sp.Expr]:
        acc: dict[int, sp.Expr] = {}
        for a in sorted((s for s in e.free_symbols if s in tangent), key=lambda s: s.name):
            da = sp.diff(e, a)
            if da == 0:
                continue
            if not (da.is_Symbol or da.is_Number):
                sym = next(partials)
                out.append((sym, da))
                da = sym
            for j, t in tangent[a].items():
                acc[j] = acc.get(j, sp.Integer(0)) + da * t
        return acc

    for sym, e in temps:
        out.append((sym, e))
        grad = differentiate(e)
        named: dict[int, sp.Expr] = {}
        for j, t in grad.items():
            if t == 0:
                continue
            if t.is_Symbol or t.is_Number:
                named[j] = t
                continue
            d = next(tangents)
            out.append((d, t))
            named[j] = d
        if named:
            tangent[sym] = named
    jac: list[sp.Expr] = []
    for e in reduced:
        grad = differentiate(e)
        jac.extend(grad.get(j, sp.Integer(0)) for j in range(len(wrt)))
    # Dead-code elimination, backwards from the Jacobian's entries.
    needed = {s for e in jac for s in e.free_symbols}
    kept: list[tuple[sp.Symbol, sp.Expr]] = []
    for sym, e in reversed(out):
        if sym in needed:
            kept.append((sym, e))
            needed |= e.free_symbols
    return ForwardJacobian(tuple(reversed(kept)), tuple(jac))


def lambdify_jacobian(
    args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol], prefix: str = "f"
) -> Callable[..., np.ndarray]:
    """A NumPy function of ``args`` returning the (len(exprs) x len(wrt)) Jacobian, evaluated from
    :func:`forward_jacobian`'s straight-line code (the arguments replaced by dummies, so any
    symbol name is safe)."""
    fj = forward_jacobian(exprs, wrt, prefix)
    dummies = [sp.Dummy(f"a{i}") for i in range(len(args))]
    sub = dict(zip(args, dummies, strict=True))
    assignments = [(s, e.xreplace(sub)) for s, e in fj.assignments]
    jac = [sp.sympify(e).xreplace(sub) for e in fj.jacobian]
    shape = (len(exprs), len(wrt))
    f = sp.lambdify(dummies, jac, modules="numpy", cse=lambda _e: (assignments, jac))

    def call(*vals: float) -> np.ndarray:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.asarray(f(*vals), dtype=float).reshape(shape)

    return call

"""Numerical sampling used by model validation.

Validation facts that SymPy cannot decide cheaply are checked numerically at
seeded sample points with the default parameter values:

* M(q) positive definite at sampled configurations (Cholesky);
* zero is a regular value of h: points of the zero set are found by the
  Newton projection q <- q - h(q) grad h / |grad h|^2 from random starts, and
  |dh| there is compared with its typical size;
* independence of dh and the constraint forms at those zero-set points
  (singular values of the stacked rows);
* invariance of L and h under a declared symmetry (warnings only).

Sampling is deterministic: every generator is seeded from :data:`SEED`.

Numerical evaluation (:func:`numeric`) walks the SymPy expression DAG once into
a tape of NumPy operations.  Unlike ``lambdify`` it never rebuilds SymPy
objects (rebuilding re-runs every function's ``eval`` and with it SymPy's
assumption queries, which for nine nested ``tanh`` took minutes), and shared
subexpressions are evaluated once.  :func:`constant_violation` evaluates the
parameter-only subexpressions of an expression at the default parameters in
complex arithmetic, to reject constants such as ``acos(2)`` that are not finite
reals.

The positive-definiteness test (:func:`spd_report`) is scale invariant: it
factors D^-1/2 M D^-1/2 with D = diag(M) by Cholesky, so a micro-scale model in
SI units (an inertia of 5e-13 beside a mass of 1) is judged by the conditioning
of the scaled matrix, and ill-conditioning is reported as such.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

SEED = 20261213
#: Sampled configurations per check.
N_SAMPLES = 24
#: Relative tolerance for rank and "vanishes" decisions.
RANK_TOL = 1e-9
#: |dh| on the zero set below this fraction of its typical size means "not regular".
REGULAR_TOL = 1e-6


#: Condition number of the diagonally scaled mass matrix above which it is rejected.
COND_LIMIT = 1e14


def _number(x: sp.Basic) -> complex:
    """A SymPy number atom as a Python complex (overflow -> inf, never an exception)."""
    if x.is_Rational:
        p, q = int(x.p), int(x.q)
        try:
            return complex(p / q)
        except OverflowError:
            return complex(math.copysign(math.inf, p))
    if x is sp.pi:
        return complex(math.pi)
    if x is sp.E:
        return complex(math.e)
    if x is sp.I:
        return 1j
    if x is sp.nan:
        return complex(math.nan)
    if x in (sp.oo, sp.zoo):
        return complex(math.inf)
    if x is sp.S.NegativeInfinity:
        return complex(-math.inf)
    try:
        re_, im_ = x.evalf(17).as_real_imag()
        return complex(float(re_), float(im_))
    except (TypeError, ValueError, ArithmeticError, AttributeError):
        return complex(math.nan)


def _real_only(f: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
    """Apply a real-only NumPy function; complex inputs with an imaginary part give NaN."""

    def g(*xs: np.ndarray) -> np.ndarray:
        if any(np.iscomplexobj(x) for x in xs):
            bad = np.zeros(np.broadcast(*xs).shape, dtype=bool)
            for x in xs:
                bad = bad | (np.imag(x) != 0)
            out = np.asarray(f(*[np.real(x) for x in xs]), dtype=complex)
            return np.where(bad, complex(math.nan, math.nan), out)
        return np.asarray(f(*xs))

    return g


def _heaviside(x: np.ndarray, h0: np.ndarray | float = 0.5) -> np.ndarray:
    return np.asarray(np.heaviside(x, h0))


_FUNCS: dict[str, Callable[..., np.ndarray]] = {
    "sin": np.sin,
    "cos": np.cos,
    "tan": np.tan,
    "asin": np.arcsin,
    "acos": np.arccos,
    "atan": np.arctan,
    "atan2": _real_only(np.arctan2),
    "sinh": np.sinh,
    "cosh": np.cosh,
    "tanh": np.tanh,
    "exp": np.exp,
    "log": np.log,
    "Abs": np.abs,
    "re": np.real,
    "im": np.imag,
    "sign": np.sign,
    "Heaviside": _real_only(_heaviside),
    "Max": _real_only(lambda *xs: np.maximum.reduce(np.broadcast_arrays(*xs))),
    "Min": _real_only(lambda *xs: np.minimum.reduce(np.broadcast_arrays(*xs))),
    "DiracDelta": lambda *xs: np.zeros_like(np.real(xs[0])),
    "sec": lambda x: 1 / np.cos(x),
    "csc": lambda x: 1 / np.sin(x),
    "cot": lambda x: 1 / np.tan(x),
}


@dataclass(frozen=True)
class _Op:
    kind: str  # "arg" | "const" | "add" | "mul" | "pow" | "sqrt" | "fn"
    args: tuple[int, ...]
    value: complex = 0j
    fn: Callable[..., np.ndarray] | None = None
    power: int | None = None


class Tape:
    """A SymPy expression DAG compiled to straight-line NumPy operations.

    Args:
        args: the input symbols, in call order.
        exprs: the expressions to evaluate (scalars).

    Nodes are identified by structural equality, so shared subexpressions are
    evaluated once.  Unknown node types fall back to ``lambdify`` of that node
    alone over its already-evaluated arguments.
    """

    def __init__(self, args: Sequence[sp.Symbol], exprs: Sequence[sp.Basic]) -> None:
        self.n_args = len(args)
        self.ops: list[_Op] = []
        self.nodes: list[sp.Basic] = []
        index: dict[sp.Basic, int] = {}
        for k, a in enumerate(args):
            index[a] = len(self.ops)
            self.ops.append(_Op("arg", (k,)))
            self.nodes.append(a)
        self.outputs: list[int] = []
        for root in exprs:
            stack: list[tuple[sp.Basic, bool]] = [(sp.sympify(root), False)]
            while stack:
                node, ready = stack.pop()
                if node in index:
                    continue
                if not ready and not node.is_Atom:
                    stack.append((node, True))
                    stack.extend((c, False) for c in reversed(node.args) if c not in index)
                    continue
                index[node] = len(self.ops)
                self.ops.append(self._op(node, index))
                self.nodes.append(node)
            self.outputs.append(index[sp.sympify(root)])

    @staticmethod
    def _op(node: sp.Basic, index: dict[sp.Basic, int]) -> _Op:
        if node.is_Number or node.is_NumberSymbol or node is sp.I or node in (sp.nan, sp.zoo, sp.oo, -sp.oo):
            return _Op("const", (), value=_number(node))
        if node.is_Symbol:
            return _Op("const", (), value=complex(math.nan))  # an undeclared symbol: not evaluable
        kids = tuple(index[c] for c in node.args)
        if node.is_Add:
            return _Op("add", kids)
        if node.is_Mul:
            return _Op("mul", kids)
        if node.is_Pow:
            e = node.args[1]
            if e == sp.S.Half:
                return _Op("sqrt", kids[:1])
            if e.is_Integer and abs(int(e)) <= 64:
                return _Op("pow", kids, power=int(e))
            return _Op("pow", kids)
        name = type(node).__name__
        if name in _FUNCS:
            return _Op("fn", kids, fn=_FUNCS[name])
        dummies = [sp.Dummy() for _ in node.args]
        f = sp.lambdify(dummies, node.func(*dummies), modules="numpy")
        return _Op("fn", kids, fn=f)

    def values(self, vals: Sequence[object], dtype: type = float) -> list[np.ndarray]:
        """Every node's value (``dtype`` float: real arithmetic, NaN outside the domain)."""
        out: list[np.ndarray] = []
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            for op in self.ops:
                k = op.kind
                v: np.ndarray
                if k == "arg":
                    v = np.asarray(vals[op.args[0]], dtype=dtype)
                elif k == "const":
                    c = op.value
                    if dtype is float:
                        v = np.asarray(c.real if c.imag == 0 else math.nan)
                    else:
                        v = np.asarray(c, dtype=complex)
                elif k == "add":
                    v = out[op.args[0]]
                    for j in op.args[1:]:
                        v = v + out[j]
                elif k == "mul":
                    v = out[op.args[0]]
                    for j in op.args[1:]:
                        v = v * out[j]
                elif k == "sqrt":
                    v = np.sqrt(out[op.args[0]])
                elif k == "pow":
                    b = out[op.args[0]]
                    if op.power is not None:
                        v = np.power(b, float(op.power)) if op.power < 0 else np.power(b, op.power)
                    else:
                        v = np.power(b, out[op.args[1]])
                else:
                    assert op.fn is not None
                    v = np.asarray(op.fn(*[out[j] for j in op.args]))
                out.append(np.asarray(v))
        return out

    def __call__(self, *vals: object) -> list[np.ndarray]:
        allv = self.values(vals)
        return [allv[i] for i in self.outputs]


def numeric(args: Sequence[sp.Symbol], expr: sp.Expr | sp.MatrixBase) -> Callable[..., np.ndarray]:
    """Compile ``expr`` to a NumPy function of ``args`` (floats in, array out).

    Matrices give arrays of their shape, scalars 0-d arrays.  Evaluation is
    real: values outside a function's real domain are NaN.  The expression
    comes from the whitelist parser or the Python API, never from a string.
    """
    if isinstance(expr, sp.MatrixBase):
        shape: tuple[int, ...] = (expr.rows, expr.cols)
        items = list(expr)
    else:
        shape = ()
        items = [expr]
    tape = Tape(args, items)

    def call(*vals: float) -> np.ndarray:
        res = tape(*vals)
        arr = np.array([np.real_if_close(r) if np.iscomplexobj(r) else r for r in res], dtype=float)
        return arr.reshape(shape) if shape else arr.reshape(())

    return call


def constant_violation(
    expr: sp.Basic, params: Sequence[sp.Symbol], values: Sequence[float], rel: float = 1e-9
) -> sp.Basic | None:
    """The first subexpression depending on parameters only (or on nothing) that is not
    a finite real at the given parameter values, or None.

    Evaluated in complex double precision over the expression's DAG, bottom up,
    so the innermost offending subexpression is reported (``acos(2)``, not the
    Lagrangian containing it).
    """
    pset = set(params)
    tape = Tape(list(params), [expr])
    allv = tape.values(list(values), dtype=complex)
    dep: list[bool] = []  # node depends on a non-parameter symbol
    for op, node in zip(tape.ops, tape.nodes, strict=True):
        if op.kind == "arg":
            dep.append(False)
        elif op.kind == "const":
            dep.append(bool(node.is_Symbol and node not in pset))
        else:
            dep.append(any(dep[j] for j in op.args))
    for op, node, d, v in zip(tape.ops, tape.nodes, dep, allv, strict=True):
        if d or op.kind == "arg":
            continue
        z = complex(v)
        if not (math.isfinite(z.real) and math.isfinite(z.imag)) or abs(z.imag) > rel * max(1.0, abs(z.real)):
            return node
    return None


def rng(tag: str) -> np.random.Generator:
    """A generator seeded from :data:`SEED` and a tag, so each check is reproducible."""
    return np.random.default_rng([SEED, *tag.encode()])


def sample_configurations(
    n: int, count: int, gen: np.random.Generator, bounds: np.ndarray | None = None, scale: float = 1.5
) -> np.ndarray:
    """``count`` configurations: the box centre, then uniform in the box.

    Args:
        bounds: (n x 2) lower and upper bounds per coordinate (default [-scale, scale]).
    """
    box = np.array([[-scale, scale]] * n) if bounds is None else np.asarray(bounds, dtype=float)
    pts = gen.uniform(box[:, 0], box[:, 1], size=(count, n))
    pts[0] = box.mean(axis=1)
    return pts


@dataclass(frozen=True)
class SPDReport:
    """The verdict of :func:`spd_report` on one symmetric matrix.

    Attributes:
        verdict: ``"ok"``, ``"not finite"``, ``"not positive definite"`` or ``"ill-conditioned"``.
        min_eigenvalue: smallest eigenvalue of the matrix itself (NaN if not finite).
        condition: condition number of the diagonally scaled matrix (inf if singular).
    """

    verdict: str
    min_eigenvalue: float
    condition: float


def spd_report(mat: np.ndarray, cond_limit: float = COND_LIMIT) -> SPDReport:
    """Positive definiteness and conditioning of a symmetric matrix, scale invariantly.

    With D = diag(M) > 0, S = D^-1/2 M D^-1/2 has unit diagonal; M is positive
    definite iff S is, and S's condition number measures what double precision
    can resolve (diagonal scaling is free in the generated Cholesky solves).
    """
    if not np.all(np.isfinite(mat)):
        return SPDReport("not finite", math.nan, math.inf)
    m = 0.5 * (mat + mat.T)
    with np.errstate(all="ignore"):
        lam_m = float(np.linalg.eigvalsh(m)[0]) if np.all(np.isfinite(m)) else math.nan
        d = np.diag(m).astype(float)
        if np.any(d <= 0) or not np.all(np.isfinite(d)):
            return SPDReport("not positive definite", lam_m, math.inf)
        r = 1.0 / np.sqrt(d)
        s = m * r[:, None] * r[None, :]
        if not np.all(np.isfinite(s)):
            return SPDReport("not finite", lam_m, math.inf)
        try:
            np.linalg.cholesky(s)
        except np.linalg.LinAlgError:
            return SPDReport("not positive definite", lam_m, math.inf)
        ev = np.linalg.eigvalsh(s)
    cond = float(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
    if not cond <= cond_limit:
        return SPDReport("ill-conditioned", lam_m, cond)
    return SPDReport("ok", lam_m, cond)


def min_eigenvalue(mat: np.ndarray) -> float:
    """Smallest eigenvalue of a symmetric matrix (NaN if it is not finite)."""
    if not np.all(np.isfinite(mat)):
        return float("nan")
    return float(np.linalg.eigvalsh(0.5 * (mat + mat.T))[0])


def project_to_zero_set(
    h: Callable[[np.ndarray], float],
    grad: Callable[[np.ndarray], np.ndarray],
    start: np.ndarray,
    *,
    max_iter: int = 200,
) -> np.ndarray | None:
    """Newton projection of ``start`` onto {h = 0}; None if it does not converge."""
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        return _project(h, grad, start, max_iter)


def _project(
    h: Callable[[np.ndarray], float], grad: Callable[[np.ndarray], np.ndarray], start: np.ndarray, max_iter: int
) -> np.ndarray | None:
    q = start.astype(float).copy()
    for _ in range(max_iter):
        val = h(q)
        if not np.isfinite(val):
            return None
        g = grad(q)
        g2 = float(g @ g)
        if abs(val) <= 1e-15 * (1.0 + float(np.abs(q).max(initial=0.0))):
            return q
        if not np.isfinite(g2) or g2 == 0.0:
            return None
        step = val / g2 * g
        if not np.all(np.isfinite(step)) or float(np.abs(step).max()) > 1e6:
            return None
        q = q - step
    return q if abs(h(q)) <= 1e-12 else None


def rank_deficient(rows: np.ndarray) -> bool:
    """True when the rows are linearly dependent to relative tolerance :data:`RANK_TOL`."""
    if rows.shape[0] > rows.shape[1]:
        return True
    if not np.all(np.isfinite(rows)):
        return False
    s = np.linalg.svd(rows, compute_uv=False)
    return bool(s[0] == 0.0 or s[-1] <= RANK_TOL * s[0])

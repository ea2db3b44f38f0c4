"""Benchmark: SymEngine against SymPy for the chain's differentiation and CSE (issue 15, section 1).

Issue 15 asks to "measure whether SymEngine pays for differentiation and CSE; use it where it
does, and keep SymPy the one front end".  So every SymEngine column here starts from the SymPy
expressions impactgen has and ends with SymPy expressions again (what impactgen's printers
take): its time *includes* both conversions, and the conversion's share is reported beside it.

For the n-link planar chain against a wall (:func:`derive.zoo.chain_wall_toml`), side by side from
one process (each timed run a fork of it, see Timing):

1. ``mass``: M(q) as the Hessian of L in q_dot (the potential drops out), formed as
   :func:`derive.mechanics.natural_split` does (the gradient, then the upper triangle of its
   Jacobian), with ``sympy.diff`` and with SymEngine's ``diff``;
2. ``forcing``: F = -(dp/dq q_dot - dT/dq) - grad V with p = M q_dot and T = p . q_dot / 2,
   from impactgen's M and V: SymPy through :class:`derive.mechanics.Mechanics` (the code path of
   every model), SymEngine with its ``DenseMatrix.jacobian`` and ``diff``;
3. ``cse``: common-subexpression elimination of [M entries, F entries, q_dot^+ of the wall reset
   (:func:`derive.impact.derive_reset`)], what the C printer CSEs (``impactgen.runtime.codegen.cse_block``:
   ``sympy.cse(..., order="none")``) against ``symengine.cse``;
4. ``jacobian``: d q_dot^+ / d(q_dot^-, q) as expressions: ``sympy.Matrix.jacobian`` (tree-walking;
   only for small n) against SymEngine's ``diff``, which memoizes on the expression DAG;
5. ``jacobian code``: the same Jacobian as straight-line code: :func:`derive.forward.forward_jacobian`
   (SymPy's ``cse``, then forward differentiation; what the generated impact map uses) against
   SymEngine's ``diff`` followed by ``symengine.cse``;
   5b. the same SymEngine runs against ``forward_jacobian`` with ``sympy.Basic.free_symbols``
   patched (in the fork only) to a walk of the DAG: ``forward_jacobian``'s ``taken`` set is
   ``free_symbols`` of the reset, a tree walk that grows about tenfold per link and is most of its
   time from n = 5 on (measured separately in the second table).

Conversion.  ``symengine.sympify`` and ``._sympy_()`` walk an expression as a tree, so a DAG-shaped
reset (an LU solve; each shared subexpression visited once per occurrence) costs them exponentially
many visits (measured in the second table).  The converters here (:class:`ToSymEngine`,
:class:`FromSymEngine`) memoize on nodes instead and restore the model's symbols by name, since
SymEngine's symbols carry no assumptions (every impactgen symbol is ``real=True``: a symbol that
comes back bare is a different SymPy symbol).

Agreement.  Every result is evaluated at three random points (q, q_dot, parameters) in 30-digit
mpmath arithmetic on the DAG (each node once; straight-line code assignment by assignment) and
must equal a reference and the other library's result to 1e-12 relative to the largest entry.
References: impactgen's own M and F, the list before CSE, and for the Jacobians central
differences of q_dot^+ (independent of both libraries).

Timing.  ``time.perf_counter``, best of ``--repeats`` (3) runs, fewer where a cell's runs
together would exceed ``--budget`` seconds (the table says how many ran).  Each run is a fork of
this process: it starts from the same state, can be abandoned at ``--limit`` seconds even inside
SymEngine's C++ (``symengine.cse`` is one uninterruptible call), and its results, however large,
do not slow the runs after it.  SymPy's cache is cleared (``sympy.core.cache.clear_cache``) at the
start of every timed run of either library, so cached subexpressions do not flatter a run.
Determinism: ``symengine.cse``'s output and the C printed from it are compared between two runs
in this process and between processes with different ``PYTHONHASHSEED`` (generated code must be
byte-identical across runs).

Writes the "SymEngine against SymPy" section of docs/benchmarks.md; needs ``symengine``
(``pip install symengine``, or ``make bench``, which installs the ``bench`` extra).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mpmath
import numpy as np
import sympy as sp
from sympy.core.cache import clear_cache

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))
from reset_size import write_section  # noqa: E402

import derive  # noqa: E402
from derive.forward import forward_jacobian  # noqa: E402
from derive.impact import derive_reset  # noqa: E402
from derive.mechanics import Mechanics  # noqa: E402
from derive.size import dag_ops  # noqa: E402
from derive.zoo import chain_wall_toml  # noqa: E402
from impactgen.runtime.machine import machine  # noqa: E402

try:
    import symengine as se
except ImportError:
    se = None

HEADING = "## SymEngine against SymPy (issue 15)"
MISSING = "symengine_bench.py needs SymEngine: pip install symengine (or make bench, which installs the bench extra)"
#: SymEngine (conversions included) "pays" for a stage where it is at least this many times faster.
PAYS = 1.25
#: A verdict mentions the results' sizes where they differ by at least this fraction.
SIZE_NOTE = 0.05
#: Relative tolerance of the numerical agreement (to the largest entry of the compared list).
TOL = 1e-12
DIGITS = 30
#: Central-difference step of the Jacobians' reference (truncation ~1e-24, rounding ~1e-18 at 30 digits).
FD_STEP = "1e-12"
#: Seconds a forked run may spend on its agreement values after the timed part.
CHECK_LIMIT = 900.0

Code = tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr]]

# ------------------------------------------------------------------ conversion


def _se_function(name: str) -> Callable[..., Any] | None:
    return getattr(se, name, None) if name not in ("Add", "Mul", "Pow") else None


class ToSymEngine:
    """SymPy -> SymEngine, memoized on the (DAG's) nodes; the memo may be shared between calls.

    ``symbols`` collects the SymPy symbols met, by name, for :class:`FromSymEngine` to restore
    (SymEngine's symbols have no assumptions; two SymPy symbols of one name are refused).  It is
    filled on the way: ``free_symbols`` of a DAG-shaped expression is a tree walk (49 s on the
    7-link chain's reset)."""

    def __init__(self) -> None:
        self.memo: dict[int, tuple[sp.Basic, Any]] = {}
        self.symbols: dict[str, sp.Symbol] = {}

    def _symbol(self, s: sp.Symbol) -> Any:
        if self.symbols.setdefault(s.name, s) != s:
            raise ValueError(f"two symbols named {s.name!r} (different assumptions): SymEngine cannot tell them apart")
        return se.Symbol(s.name)

    def __call__(self, exprs: Sequence[sp.Basic]) -> list[Any]:
        memo = self.memo
        stack: list[tuple[sp.Basic, bool]] = [(e, False) for e in exprs]
        while stack:
            node, ready = stack.pop()
            if id(node) in memo:
                continue
            if not node.args:
                memo[id(node)] = (node, self._symbol(node) if node.is_Symbol else se.sympify(node))
                continue
            if not ready:
                stack.append((node, True))
                stack.extend((a, False) for a in node.args if id(a) not in memo)
                continue
            args = [memo[id(a)][1] for a in node.args]
            if node.is_Add:
                value = se.Add(*args)
            elif node.is_Mul:
                value = se.Mul(*args)
            elif node.is_Pow:
                value = se.Pow(*args)
            elif isinstance(node, sp.Function) and (f := _se_function(type(node).__name__)) is not None:
                value = f(*args)
            else:  # anything else (Piecewise, relations, ...): SymEngine's own converter, unmemoized
                for s in node.free_symbols:
                    self._symbol(s)
                value = se.sympify(node)
            memo[id(node)] = (node, value)
        return [memo[id(e)][1] for e in exprs]


class FromSymEngine:
    """SymEngine -> SymPy, memoized on the nodes, symbols restored by name (with their assumptions)."""

    def __init__(self, symbols: dict[str, sp.Symbol]) -> None:
        self.symbols = symbols  # by name (shared with a ToSymEngine, which fills it)
        self.memo: dict[Any, sp.Basic] = {}

    def __call__(self, exprs: Sequence[Any]) -> list[sp.Expr]:
        memo = self.memo
        stack: list[tuple[Any, bool]] = [(e, False) for e in exprs]
        while stack:
            node, ready = stack.pop()
            if node in memo:
                continue
            args_se = node.args
            if not args_se:
                if isinstance(node, se.Symbol):
                    memo[node] = self.symbols.get(node.name) or sp.Symbol(node.name)
                else:
                    memo[node] = node._sympy_()
                continue
            if not ready:
                stack.append((node, True))
                stack.extend((a, False) for a in args_se if a not in memo)
                continue
            args = [memo[a] for a in args_se]
            name = type(node).__name__
            if name == "Add":
                memo[node] = sp.Add(*args)
            elif name == "Mul":
                memo[node] = sp.Mul(*args)
            elif name == "Pow":
                memo[node] = sp.Pow(*args)
            elif isinstance(node, se.Function) and isinstance(f := getattr(sp, name, None), sp.FunctionClass):
                memo[node] = f(*args)
            else:  # SymEngine's own converter, then the model's symbols back
                memo[node] = node._sympy_().xreplace({sp.Symbol(k): v for k, v in self.symbols.items()})
        return [memo[e] for e in exprs]


class Converters:
    """Both directions and the seconds they took (to report the conversions' share)."""

    def __init__(self) -> None:
        self._to = ToSymEngine()
        self._from = FromSymEngine(self._to.symbols)
        self.seconds = 0.0

    def to_se(self, exprs: Sequence[sp.Basic]) -> list[Any]:
        t0 = time.perf_counter()
        out = self._to(exprs)
        self.seconds += time.perf_counter() - t0
        return out

    def from_se(self, exprs: Sequence[Any]) -> list[sp.Expr]:
        t0 = time.perf_counter()
        out = self._from(exprs)
        self.seconds += time.perf_counter() - t0
        return out


# ------------------------------------------------------------------ stages


def sympy_mass(lagrangian: sp.Expr, velocities: Sequence[sp.Symbol]) -> list[sp.Expr]:
    """Row-major M = d^2 L / d q_dot^2 as derive.mechanics.natural_split forms it (SymPy)."""
    n = len(velocities)
    grad = [sp.diff(lagrangian, v) for v in velocities]
    upper = {(i, j): sp.diff(grad[i], velocities[j]) for i in range(n) for j in range(i, n)}
    return [upper[min(i, j), max(i, j)] for i in range(n) for j in range(n)]


def symengine_mass(lagrangian: sp.Expr, velocities: Sequence[sp.Symbol]) -> tuple[list[sp.Expr], float]:
    """The same Hessian with SymEngine's diff; (row-major M, seconds spent converting)."""
    conv = Converters()
    lag, *vs = conv.to_se([lagrangian, *velocities])
    n = len(vs)
    grad = [lag.diff(v) for v in vs]
    upper = {(i, j): grad[i].diff(vs[j]) for i in range(n) for j in range(i, n)}
    mass = conv.from_se([upper[min(i, j), max(i, j)] for i in range(n) for j in range(n)])
    return mass, conv.seconds


def sympy_forcing(
    coordinates: Sequence[sp.Symbol], velocities: Sequence[sp.Symbol], mass: Sequence[sp.Expr], potential: sp.Expr
) -> list[sp.Expr]:
    """F = -c - grad V through derive.mechanics.Mechanics (c from Jacobians of p = M q_dot and dT/dq)."""
    n = len(coordinates)
    return list(Mechanics(coordinates, velocities, sp.ImmutableMatrix(n, n, list(mass)), potential).forcing)


def sympy_forcing_of(model: derive.ImpactModel) -> list[sp.Expr]:
    """:func:`sympy_forcing` of a model's own M and V."""
    mech = model.mechanics
    return sympy_forcing(model.coordinates, model.velocities, list(mech.mass_matrix), mech.potential)


def symengine_forcing(
    coordinates: Sequence[sp.Symbol], velocities: Sequence[sp.Symbol], mass: Sequence[sp.Expr], potential: sp.Expr
) -> tuple[list[sp.Expr], float]:
    """The same F with SymEngine (DenseMatrix products and jacobian, diff); (F, conversion seconds)."""
    n = len(coordinates)
    conv = Converters()
    conv_in = conv.to_se([*coordinates, *velocities, potential, *mass])
    q = se.DenseMatrix(n, 1, conv_in[:n])
    qd = se.DenseMatrix(n, 1, conv_in[n : 2 * n])
    v = conv_in[2 * n]
    m = se.DenseMatrix(n, n, conv_in[2 * n + 1 :])
    p = m * qd
    kinetic = (qd.T * p)[0, 0] / 2
    dt_dq = se.DenseMatrix(n, 1, [kinetic.diff(qi) for qi in conv_in[:n]])
    coriolis = p.jacobian(q) * qd - dt_dq
    grad_v = se.DenseMatrix(n, 1, [v.diff(qi) for qi in conv_in[:n]])
    forcing = -coriolis - grad_v
    return conv.from_se([forcing[i, 0] for i in range(n)]), conv.seconds


def sympy_cse(exprs: Sequence[sp.Expr]) -> Code:
    """SymPy's CSE as impactgen.runtime.codegen.cse_block calls it."""
    reps, reduced = sp.cse(list(exprs), symbols=sp.numbered_symbols("x"), order="none")
    return list(reps), list(reduced)


def symengine_cse(exprs: Sequence[sp.Expr]) -> tuple[Code, float]:
    """symengine.cse of the same list, converted back; ((temps, reduced), conversion seconds)."""
    conv = Converters()
    reps, reduced = se.cse(conv.to_se(exprs))
    back = conv.from_se([*(s for s, _ in reps), *(e for _, e in reps), *reduced])
    k = len(reps)
    return (list(zip(back[:k], back[k : 2 * k], strict=True)), back[2 * k :]), conv.seconds


def sympy_jacobian(exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol]) -> list[sp.Expr]:
    """Row-major ``sympy.Matrix.jacobian``."""
    return list(sp.Matrix(list(exprs)).jacobian(list(wrt)))


def symengine_jacobian(exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol]) -> tuple[list[sp.Expr], float]:
    """Row-major Jacobian by SymEngine's diff (memoized on the DAG), converted back (the DAG kept)."""
    conv = Converters()
    es, ws = conv.to_se(exprs), conv.to_se(wrt)
    jac = [e.diff(w) for e in es for w in ws]
    return conv.from_se(jac), conv.seconds


def forward_code(exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol]) -> Code:
    """derive.forward.forward_jacobian (SymPy cse, then forward differentiation) as (assignments, entries)."""
    fj = forward_jacobian(exprs, wrt, "rj")
    return list(fj.assignments), list(fj.jacobian)


def _own_free_symbols(cls: type) -> object:
    """The ``free_symbols`` a class's instances get (from the MRO's dicts: ``cls.free_symbols`` of a
    function class is its metaclass's property, not its instances')."""
    return next(c.__dict__["free_symbols"] for c in cls.__mro__ if "free_symbols" in c.__dict__)


def _dag_free_symbols(self: sp.Basic) -> set[sp.Basic]:
    """``free_symbols`` by a walk of the DAG (each node once) instead of the tree; nodes whose class
    defines its own ``free_symbols`` (Symbol, Derivative, ...) answer for themselves."""
    out: set[sp.Basic] = set()
    seen: set[int] = set()
    stack = [self]
    while stack:
        node = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if _own_free_symbols(type(node)) is _DAG_FREE_SYMBOLS:
            stack.extend(node.args)
        else:
            out |= node.free_symbols
    return out


_DAG_FREE_SYMBOLS = property(_dag_free_symbols)


def forward_code_dag_walk(exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol]) -> Code:
    """:func:`forward_code` with ``sympy.Basic.free_symbols`` patched to a DAG walk while it runs (the
    benchmark calls it in a fork only): what forward_jacobian costs without the tree walk of its
    ``taken`` set."""
    original = sp.Basic.__dict__["free_symbols"]
    sp.Basic.free_symbols = _DAG_FREE_SYMBOLS
    try:
        return forward_code(exprs, wrt)
    finally:
        sp.Basic.free_symbols = original


def symengine_jacobian_code(exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol]) -> tuple[Code, float]:
    """SymEngine's diff, then symengine.cse, converted back; ((temps, row-major entries), conversion seconds)."""
    conv = Converters()
    es, ws = conv.to_se(exprs), conv.to_se(wrt)
    reps, reduced = se.cse([e.diff(w) for e in es for w in ws])
    back = conv.from_se([*(s for s, _ in reps), *(e for _, e in reps), *reduced])
    k = len(reps)
    return (list(zip(back[:k], back[k : 2 * k], strict=True)), back[2 * k :]), conv.seconds


# ------------------------------------------------------------------ agreement

_UNARY: dict[type, Callable[[Any], Any]] = {
    sp.sin: mpmath.sin,
    sp.cos: mpmath.cos,
    sp.tan: mpmath.tan,
    sp.exp: mpmath.exp,
    sp.log: mpmath.log,
    sp.Abs: abs,
}


def evaluate(exprs: Sequence[sp.Expr], env: dict[sp.Symbol, Any]) -> list[Any]:
    """Values of SymPy expressions in mpmath arithmetic, each distinct node once (DAG-sized work)."""
    memo: dict[int, Any] = {}
    keep: list[sp.Basic] = []  # ids stay valid while their nodes live
    stack: list[tuple[sp.Basic, bool]] = [(e, False) for e in exprs]
    while stack:
        node, ready = stack.pop()
        if id(node) in memo:
            continue
        if node.is_Symbol:
            memo[id(node)] = env[node]
        elif node.is_Number:
            memo[id(node)] = mpmath.mpf(node.p) / node.q if node.is_Rational else mpmath.mpf(str(node))
        elif not ready:
            stack.append((node, True))
            stack.extend((a, False) for a in node.args if id(a) not in memo)
            continue
        else:
            args = [memo[id(a)] for a in node.args]
            if node.is_Add:
                memo[id(node)] = mpmath.fsum(args)
            elif node.is_Mul:
                memo[id(node)] = mpmath.fprod(args)
            elif node.is_Pow:
                memo[id(node)] = args[0] ** args[1]
            elif type(node) in _UNARY:
                memo[id(node)] = _UNARY[type(node)](args[0])
            else:
                raise NotImplementedError(f"evaluate: {type(node).__name__}")
        keep.append(node)
    return [memo[id(e)] for e in exprs]


def evaluate_code(code: Code, env: dict[sp.Symbol, Any]) -> list[Any]:
    """Values of straight-line code: each assignment in order, then the outputs."""
    env = dict(env)
    assignments, outputs = code
    for s, e in assignments:
        env[s] = evaluate([e], env)[0]
    return evaluate(outputs, env)


def values_of(result: Any, env: dict[sp.Symbol, Any]) -> list[Any]:
    """Values of a stage's result: a list of expressions, or straight-line code (temps, outputs)."""
    return evaluate_code(result, env) if isinstance(result, tuple) else evaluate(result, env)


def fd_jacobian(exprs: Sequence[sp.Expr], wrt: Sequence[sp.Symbol], env: dict[sp.Symbol, Any]) -> list[Any]:
    """Row-major Jacobian of exprs at env by central differences (step :data:`FD_STEP`, in the
    working precision): the reference of the Jacobian stages, independent of both libraries."""
    h = mpmath.mpf(FD_STEP)
    cols = []
    for w in wrt:
        up = evaluate(exprs, {**env, w: env[w] + h})
        down = evaluate(exprs, {**env, w: env[w] - h})
        cols.append([(u - d) / (2 * h) for u, d in zip(up, down, strict=True)])
    return [cols[j][i] for i in range(len(exprs)) for j in range(len(wrt))]


def close(a: Sequence[Any], b: Sequence[Any], tol: float = TOL) -> bool:
    """Every entry within tol of the other, relative to the largest magnitude in either list."""
    if len(a) != len(b):
        return False
    scale = max([1.0, *(float(abs(x)) for x in (*a, *b))])
    return all(float(abs(x - y)) <= tol * scale for x, y in zip(a, b, strict=True))


def random_points(symbols: Sequence[sp.Symbol], count: int = 3, seed: int = 1) -> list[dict[sp.Symbol, Any]]:
    """Points with every symbol in [0.2, 1.2] (parameters positive; a generic configuration)."""
    rng = np.random.default_rng(seed)
    with mpmath.workdps(DIGITS):
        return [{s: mpmath.mpf(float(rng.uniform(0.2, 1.2))) for s in symbols} for _ in range(count)]


def agree(
    left: Callable[[dict[sp.Symbol, Any]], list[Any]],
    right: Callable[[dict[sp.Symbol, Any]], list[Any]],
    points: Sequence[dict[sp.Symbol, Any]],
) -> bool:
    """Whether two evaluators agree (:func:`close`) at every point, in 30-digit arithmetic."""
    with mpmath.workdps(DIGITS):
        return all(close(left(p), right(p)) for p in points)


# ------------------------------------------------------------------ timing (forked runs)


@dataclass
class Cell:
    """One library on one stage: the best seconds, the runs behind them (0: not run), the
    conversion's share of the best run, and the first run's result size and values at the points."""

    seconds: float | None  # None: the first run was abandoned at the time limit
    runs: int
    conversion: float = 0.0
    ops: int = 0
    values: list[list[Any]] | None = None
    temps: int = 0  # straight-line results: number of temps
    count_ops: int = 0  # straight-line results: count_ops of temps and outputs


_LEN = struct.Struct("<Q")


def _send(fd: int, obj: object) -> None:
    data = pickle.dumps(obj)
    view = memoryview(_LEN.pack(len(data)) + data)
    while view:
        view = view[os.write(fd, view) :]


class _Reader:
    """Length-prefixed pickled messages from a pipe, each within a time limit."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.buf = b""

    def _fill(self, size: int, deadline: float) -> None:
        while len(self.buf) < size:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.fd], [], [], left)[0]:
                raise TimeoutError
            chunk = os.read(self.fd, 1 << 20)
            if not chunk:
                raise EOFError("the measuring fork exited without reporting")
            self.buf += chunk

    def receive(self, timeout: float) -> Any:
        """The next message, or TimeoutError after ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        self._fill(_LEN.size, deadline)
        size = _LEN.size + _LEN.unpack(self.buf[: _LEN.size])[0]
        self._fill(size, deadline)
        data, self.buf = self.buf[_LEN.size : size], self.buf[size:]
        return pickle.loads(data)


def _child(
    fd: int, fn: Callable[[], Any], converts: bool, points: Sequence[dict[sp.Symbol, Any]] | None
) -> None:  # pragma: no cover (runs in the fork)
    try:
        clear_cache()
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        result, conv = out if converts else (out, 0.0)
        _send(fd, {"seconds": dt, "conversion": conv})
        if points is not None:
            with mpmath.workdps(DIGITS):
                report = {"ops": result_ops(result), "values": [values_of(result, p) for p in points]}
                if isinstance(result, tuple):  # straight-line code: its temps and their count_ops too
                    report["temps"], report["count_ops"] = len(result[0]), count_code_ops(result)
                _send(fd, report)
    except BaseException:
        _send(fd, {"error": traceback.format_exc()})


def run_once(
    fn: Callable[[], Any],
    converts: bool,
    points: Sequence[dict[sp.Symbol, Any]] | None,
    limit: float,
) -> dict[str, Any] | None:
    """One timed run of fn in a fork of this process (SymPy's cache cleared first), abandoned
    (the fork killed) after ``limit`` seconds, also inside C++; None then.  With ``points``, the
    result's size and values there too (outside the timing).  A fork keeps the parent's state
    and lets no run's results slow the next run."""
    sys.stdout.flush()
    sys.stderr.flush()
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover
        os.close(r)
        _child(w, fn, converts, points)
        os._exit(0)
    os.close(w)
    reader = _Reader(r)
    try:
        first = reader.receive(limit)
        if "error" in first:
            raise RuntimeError(f"measurement failed:\n{first['error']}")
        if points is not None:
            second = reader.receive(CHECK_LIMIT)
            if "error" in second:
                raise RuntimeError(f"agreement check failed:\n{second['error']}")
            first.update(second)
        return dict(first)
    except TimeoutError:
        os.kill(pid, signal.SIGKILL)
        return None
    finally:
        os.close(r)
        os.waitpid(pid, 0)


def best(
    fn: Callable[[], Any],
    points: Sequence[dict[sp.Symbol, Any]] | None,
    args: argparse.Namespace,
    converts: bool = False,
    repeats: int | None = None,
) -> Cell:
    """Best of ``args.repeats`` forked runs, fewer where another would take the cell past
    ``args.budget`` seconds; each run abandoned after ``args.limit`` seconds.  The first run also
    reports the result's size and values at ``points``."""
    repeats = args.repeats if repeats is None else repeats
    times: list[tuple[float, float]] = []
    cell = Cell(None, 0)
    while len(times) < repeats and (not times or sum(t for t, _ in times) + min(times)[0] <= args.budget):
        out = run_once(fn, converts, points if not times else None, args.limit)
        cell.runs += 1
        if out is None:
            break
        times.append((out["seconds"], out["conversion"]))
        if "values" in out:
            cell.ops, cell.values = out["ops"], out["values"]
            cell.temps, cell.count_ops = out.get("temps", 0), out.get("count_ops", 0)
    if times:
        cell.seconds, cell.conversion = min(times)
    return cell


def fork_overhead(fn: Callable[[], Any], converts: bool, runs: int = 5) -> tuple[float, float]:
    """Best seconds of fn in this process and in a fork (cache cleared before each): what running
    in a fork adds (its copy-on-write page faults), on one small stage."""
    here, forked = [], []
    for _ in range(runs):
        clear_cache()
        t0 = time.perf_counter()
        fn()
        here.append(time.perf_counter() - t0)
        out = run_once(fn, converts, None, 60.0)
        assert out is not None
        forked.append(out["seconds"])
    return min(here), min(forked)


# ------------------------------------------------------------------ determinism


def cse_fingerprints(n: int) -> dict[str, str]:
    """sha256 of symengine.cse's raw output and of the C printed from it (and from sympy.cse) on the
    chain's [M, F, q_dot^+], as the determinism probe reports them."""
    model = derive.loads(chain_wall_toml(n))
    mech = model.mechanics
    exprs = [*mech.mass_matrix, *mech.forcing, *derive_reset(model, "wall").qd_plus]
    raw = se.cse(ToSymEngine()(exprs))
    (reps, reduced), _ = symengine_cse(exprs)
    sym_reps, sym_reduced = sympy_cse(exprs)

    def c_text(reps: list[tuple[sp.Symbol, sp.Expr]], reduced: list[sp.Expr]) -> str:
        return "\n".join([*(f"{s} = {sp.ccode(e)};" for s, e in reps), *(sp.ccode(e) for e in reduced)])

    def sha(text: str) -> str:
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    return {
        "symengine_raw": sha(repr(raw)),
        "symengine_c": sha(c_text(reps, reduced)),
        "sympy_c": sha(c_text(sym_reps, sym_reduced)),
    }


def determinism(n: int, seeds: Sequence[int]) -> dict[str, bool]:
    """Whether the fingerprints agree between two runs in this process and across processes."""
    here = [cse_fingerprints(n), cse_fingerprints(n)]
    env = dict(os.environ)
    runs = []
    for seed in seeds:
        env["PYTHONHASHSEED"] = str(seed)
        out = subprocess.run(
            [sys.executable, __file__, "--probe-cse", str(n)], env=env, capture_output=True, text=True, check=True
        )
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    keys = here[0].keys()
    return {
        **{f"{k} in process": here[0][k] == here[1][k] for k in keys},
        **{f"{k} across processes": len({r[k] for r in runs}) == 1 for k in keys},
    }


# ------------------------------------------------------------------ report


STAGE_TITLES = {
    "mass": "1. M(q): Hessian of L in q_dot",
    "forcing": "2. F = -(dp/dq q_dot - dT/dq) - grad V",
    "cse": "3. CSE of [M, F, q_dot^+]",
    "jacobian": "4. d q_dot^+ / d(q_dot^-, q), expressions",
    "jacobian_code": "5. d q_dot^+ / d(q_dot^-, q), straight-line code",
    "jacobian_code_dag": "5b. the same, `free_symbols` a DAG walk",
}
SYMPY_NAMES = {
    "mass": "`sympy.diff`",
    "forcing": "`Mechanics.forcing`",
    "cse": "`sympy.cse`",
    "jacobian": "`Matrix.jacobian`",
    "jacobian_code": "`forward_jacobian`",
    "jacobian_code_dag": "`forward_jacobian`, `Basic.free_symbols` patched",
}
SYMENGINE_NAMES = {
    "mass": "`diff`",
    "forcing": "`DenseMatrix.jacobian`, `diff`",
    "cse": "`symengine.cse`",
    "jacobian": "`diff`",
    "jacobian_code": "`diff`, then `symengine.cse`",
    "jacobian_code_dag": "(stage 5's runs)",
}


@dataclass
class Row:
    n: int
    stage: str
    sympy: Cell
    symengine: Cell
    agree: bool | None  # None: neither library finished
    limit: float


def judge(reference: Sequence[Sequence[Any]], a: Cell, b: Cell) -> bool | None:
    """Every finished result equals the reference at every point, and the two results each other."""
    done = [c.values for c in (a, b) if c.values is not None]
    if not done:
        return None
    ok = all(close(v, r) for vals in done for v, r in zip(vals, reference, strict=True))
    if len(done) == 2:
        ok = ok and all(close(x, y) for x, y in zip(done[0], done[1], strict=True))
    return ok


def _secs(cell: Cell, limit: float) -> str:
    if cell.runs == 0:
        return "not run"
    return f"> {limit:.0f} s" if cell.seconds is None else f"{cell.seconds:.3f} s"


def ratio(row: Row) -> tuple[float, str] | None:
    """SymPy's seconds over SymEngine's (conversions included), with "" (measured), ">" (a lower
    bound: SymPy abandoned at the limit) or "<" (an upper bound: SymEngine abandoned); None where
    SymPy did not run or neither finished."""
    a, b = row.sympy, row.symengine
    if a.runs == 0 or b.runs == 0 or (a.seconds is None and b.seconds is None):
        return None
    if a.seconds is None:
        return row.limit / max(b.seconds or 0.0, 1e-9), ">"
    if b.seconds is None:
        return a.seconds / row.limit, "<"
    return a.seconds / max(b.seconds, 1e-9), ""


def _shown(x: tuple[float, str]) -> str:
    return f"{x[1]}{x[0]:.1f}×" if x[0] >= 0.95 else f"{x[1]}{x[0]:.2g}×"


def _span(rows: Sequence[Row]) -> str:
    rat = sorted((r for r in (ratio(x) for x in rows) if r is not None), key=lambda x: x[0])
    lo, hi = rat[0], rat[-1]
    return _shown(lo) if _shown(lo) == _shown(hi) else f"{_shown(lo)} to {_shown(hi)}"


def verdict(rows: Sequence[Row]) -> str:
    """The stage's verdict from its rows' measured ratios (threshold :data:`PAYS`)."""
    if any(r.agree is False for r in rows):
        bad = ", ".join(str(r.n) for r in rows if r.agree is False)
        return f"results disagree (n = {bad}): SymEngine not usable here as measured"
    measured = [r for r in rows if ratio(r) is not None]
    unmeasured = [r for r in rows if ratio(r) is None]
    note = f"; not compared at n = {', '.join(str(r.n) for r in unmeasured)}" if unmeasured else ""
    sized = [r for r in rows if r.sympy.values is not None and r.symengine.values is not None and r.sympy.ops]
    if sized:
        last = max(sized, key=lambda r: r.n)
        change = last.symengine.ops / last.sympy.ops - 1
        if abs(change) >= SIZE_NOTE:
            note += (
                f"; SymEngine's result has {abs(change):.0%} {'more' if change > 0 else 'fewer'} operations "
                f"at n = {last.n} ({last.symengine.ops:,} against {last.sympy.ops:,})"
            )
    if not measured:
        return f"not measured{note}"

    def pays(r: Row) -> bool:
        x = ratio(r)
        return x is not None and x[1] != "<" and x[0] >= PAYS

    paying = [r for r in measured if pays(r)]
    ns = ", ".join(str(r.n) for r in measured)
    if len(paying) == len(measured):
        return f"SymEngine pays: {_span(measured)} faster including conversion (n = {ns}){note}"
    if not paying:
        return f"does not pay: SymPy's time / SymEngine's = {_span(measured)} (n = {ns}){note}"
    rest = [r for r in measured if r not in paying]
    return (
        f"pays only at n = {', '.join(str(r.n) for r in paying)} ({_span(paying)} faster including conversion); "
        f"at n = {', '.join(str(r.n) for r in rest)} SymPy's time / SymEngine's = {_span(rest)}{note}"
    )


Quality = tuple[Cell, Cell, Cell, Cell, Cell]


def render(
    rows: Sequence[Row],
    quality: dict[int, Quality],
    det: dict[str, bool] | None,
    det_n: int,
    seeds: Sequence[int],
    overhead: tuple[int, float, float],
    args: argparse.Namespace,
) -> str:
    """The docs section: command, machine, method, the table, the CSE sizes, verdicts, determinism."""
    lines = [
        HEADING,
        "",
        f"Command: `make bench  (python benchmarks/symengine_bench.py)`. Machine: {machine()}; "
        f"SymEngine {se.__version__}.",
        "",
        "Issue 15 asks whether SymEngine pays for differentiation and CSE, SymPy staying the one front end. "
        "For the n-link chain against a wall (`derive.zoo.chain_wall_toml`), each stage in both libraries from "
        "one process: SymEngine starts from impactgen's SymPy expressions and ends with SymPy expressions, so its "
        "time *includes* both conversions (memoized on the expression DAG; their share in its own column). "
        "Each timed run is a fork of the benchmark process (the same state; abandoned and killed at the "
        f"{args.limit:.0f} s limit, also inside SymEngine's C++, and no run's results slow the next), and "
        "SymPy's cache was cleared (`sympy.core.cache.clear_cache()`) at the start of every timed run of either "
        f"library (a fork adds its copy-on-write page faults: `Mechanics.forcing` at n = {overhead[0]} took "
        f"{overhead[1]:.3f} s in the process and {overhead[2]:.3f} s forked, best of 5). "
        f"Seconds: `time.perf_counter`, best of up to {args.repeats} runs, fewer where the runs of one "
        f"cell would exceed {args.budget:.0f} s (the runs column, SymPy/SymEngine, says how many ran: 1 is a "
        f"single shot); `> {args.limit:.0f} s` marks a run abandoned at the limit (the ratio is then a bound). "
        f"`Matrix.jacobian` only up to n = {args.sympy_jacobian_max_n}. "
        "Agreement: every finished result evaluated at 3 random points in 30-digit arithmetic (each distinct "
        "subexpression once) equals the reference and the other library's result to 1e-12 relative to the "
        "largest entry; references: impactgen's M and F (`model.mechanics`), the list before CSE, and for the "
        "Jacobians central differences of q_dot^+ (step 1e-12, 30 digits). Result ops: operations of each "
        "result with every distinct subexpression once (`derive.size.dag_ops`; for straight-line code, of its "
        "assignments and outputs), about what the printers emit after CSE.",
        "",
        "| n | stage | SymPy | SymPy s | SymEngine | SymEngine s (incl. conversion) | of which conversion | runs | "
        "SymPy / SymEngine | agree | result ops, SymPy / SymEngine |",
        "|---:|---|---|---:|---|---:|---:|---:|---:|---|---:|",
    ]
    for r in rows:
        x = ratio(r)
        conv = f"{r.symengine.conversion:.3f} s" if r.symengine.seconds is not None else "—"
        ops = [f"{c.ops:,}" if c.values is not None else "—" for c in (r.sympy, r.symengine)]
        ok = {True: "yes", False: "**NO**", None: "—"}[r.agree]
        lines.append(
            f"| {r.n} | {STAGE_TITLES[r.stage]} | {SYMPY_NAMES[r.stage]} | {_secs(r.sympy, r.limit)} | "
            f"{SYMENGINE_NAMES[r.stage]} | {_secs(r.symengine, r.limit)} | {conv} | "
            f"{r.sympy.runs}/{r.symengine.runs} | {'—' if x is None else _shown(x)} | {ok} | {ops[0]} / {ops[1]} |"
        )
    lines += [
        "",
        "Stage 3's CSE output (temps; operations of temps and outputs, `count_ops`), and SymEngine's own "
        "converters, which walk the DAG as a tree, instead of the memoized ones: `symengine.sympify` of the "
        "list and `._sympy_()` of the (memoized) converted list, single forked runs "
        f"up to n = {args.naive_max_n} (memoized: both directions together in the conversion column above). "
        "Last column: SymPy's `free_symbols` of the reset q_dot^+, a tree walk of the DAG, which "
        "`derive.forward.forward_jacobian` computes (its `taken` set) inside stage 5's SymPy time (single runs); "
        "row 5b times `forward_jacobian` with `sympy.Basic.free_symbols` patched to a DAG walk (in the fork only) "
        "against the same SymEngine runs:",
        "",
        "| n | `sympy.cse` temps | ops | `symengine.cse` temps | ops | `symengine.sympify` | `._sympy_()` | "
        "`free_symbols` of q_dot^+ |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n, (sym, eng, *timed) in quality.items():
        sizes = [(f"{c.temps:,}", f"{c.count_ops:,}") if c.values is not None else ("—", "—") for c in (sym, eng)]
        shown = [_secs(c, args.limit) if c.runs else "—" for c in timed]
        lines.append(f"| {n} | {' | '.join(x for pair in sizes for x in pair)} | {' | '.join(shown)} |")
    lines += [
        "",
        f"Verdicts, computed from the table (SymEngine pays where it is at least {PAYS}× faster including "
        "conversion at every n compared):",
        "",
    ]
    for stage, title in STAGE_TITLES.items():
        stage_rows = [r for r in rows if r.stage == stage]
        if stage_rows:
            lines.append(f"* {title}: {verdict(stage_rows)}.")
    if det is not None:
        ok2 = {k: ("yes" if v else "**no**") for k, v in det.items()}
        lines += [
            "",
            f"Determinism (the chain at n = {det_n}, stage 3's list): `symengine.cse`'s raw output identical in "
            f"two runs in one process: {ok2['symengine_raw in process']}; across processes with PYTHONHASHSEED = "
            f"{', '.join(map(str, seeds))}: {ok2['symengine_raw across processes']}. The C printed (`sympy.ccode`) "
            f"from it after conversion, in process / across processes: {ok2['symengine_c in process']} / "
            f"{ok2['symengine_c across processes']}; from `sympy.cse`: {ok2['sympy_c in process']} / "
            f"{ok2['sympy_c across processes']}. SymEngine's temps and their order differ from SymPy's, so "
            "switching the CSE would change every generated file once (`make regen`).",
        ]
    return "\n".join(lines) + "\n"


def count_code_ops(code: Code) -> int:
    reps, reduced = code
    return int(sum(sp.count_ops(e) for _, e in reps) + sum(sp.count_ops(e) for e in reduced))


def result_ops(result: Any) -> int:
    """Operations of a stage's result, each distinct subexpression once (straight-line code: its
    assignments' right-hand sides and outputs together)."""
    if isinstance(result, tuple):
        reps, reduced = result
        return dag_ops([*(e for _, e in reps), *reduced])
    return dag_ops(result)


def _record(rows: list[Row], row: Row) -> None:
    rows.append(row)
    a, b = row.sympy, row.symengine
    print(
        f"n={row.n} {row.stage}: sympy {_secs(a, row.limit)} ({a.runs} runs), symengine {_secs(b, row.limit)} "
        f"(conversion {b.conversion:.3f} s, {b.runs} runs), agree {row.agree}",
        flush=True,
    )


def measure_size(n: int, args: argparse.Namespace, rows: list[Row]) -> Quality:
    """Every stage for the n-link chain (rows appended); returns stage 3's sizes and naive conversions."""
    model = derive.loads(chain_wall_toml(n))
    mech = model.mechanics
    reset = list(derive_reset(model, "wall").qd_plus)
    q, qd = list(model.coordinates), list(model.velocities)
    mass, potential, forcing = list(mech.mass_matrix), mech.potential, list(mech.forcing)
    lagrangian = model.lagrangian
    exprs = [*mass, *forcing, *reset]
    wrt = [*qd, *q]
    points = random_points([*q, *qd, *model.parameters])
    with mpmath.workdps(DIGITS):
        ref_mass = [evaluate(mass, p) for p in points]
        ref_forcing = [evaluate(forcing, p) for p in points]
        ref_exprs = [evaluate(exprs, p) for p in points]
        ref_jac = [fd_jacobian(reset, wrt, p) for p in points]

    def stage(name: str, ref: list[list[Any]], a: Cell, b: Cell) -> Row:
        row = Row(n, name, a, b, judge(ref, a, b), args.limit)
        _record(rows, row)
        return row

    stage(
        "mass",
        ref_mass,
        best(lambda: sympy_mass(lagrangian, qd), points, args),
        best(lambda: symengine_mass(lagrangian, qd), points, args, converts=True),
    )
    stage(
        "forcing",
        ref_forcing,
        best(lambda: sympy_forcing(q, qd, mass, potential), points, args),
        best(lambda: symengine_forcing(q, qd, mass, potential), points, args, converts=True),
    )
    cse_row = stage(
        "cse",
        ref_exprs,
        best(lambda: sympy_cse(exprs), points, args),
        best(lambda: symengine_cse(exprs), points, args, converts=True),
    )
    if n <= args.naive_max_n:
        converted = ToSymEngine()(exprs)
        naive = (
            best(lambda: [se.sympify(e) for e in exprs], None, args, repeats=1),
            best(lambda: [e._sympy_() for e in converted], None, args, repeats=1),
        )
    else:
        naive = (Cell(None, 0), Cell(None, 0))
    # What forward_jacobian spends on `free_symbols` of the reset (a tree walk of the DAG).
    free = best(lambda: set().union(*(e.free_symbols for e in reset)), None, args, repeats=1)
    stage(
        "jacobian",
        ref_jac,
        best(lambda: sympy_jacobian(reset, wrt), points, args) if n <= args.sympy_jacobian_max_n else Cell(None, 0),
        best(lambda: symengine_jacobian(reset, wrt), points, args, converts=True),
    )
    code_row = stage(
        "jacobian_code",
        ref_jac,
        best(lambda: forward_code(reset, wrt), points, args),
        best(lambda: symengine_jacobian_code(reset, wrt), points, args, converts=True),
    )
    stage(
        "jacobian_code_dag", ref_jac, best(lambda: forward_code_dag_walk(reset, wrt), points, args), code_row.symengine
    )
    clear_cache()
    return cse_row.sympy, cse_row.symengine, *naive, free


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3,5,7,10", help="chain sizes (default 3,5,7,10)")
    ap.add_argument("--repeats", type=int, default=3, help="best of this many runs (default 3)")
    ap.add_argument("--budget", type=float, default=30.0, help="seconds one cell's repeats may take (default 30)")
    ap.add_argument("--limit", type=float, default=60.0, help="a run is abandoned after this many seconds (60)")
    ap.add_argument("--sympy-jacobian-max-n", type=int, default=5, help="largest n for Matrix.jacobian (default 5)")
    ap.add_argument("--naive-max-n", type=int, default=7, help="largest n for the unmemoized converters (default 7)")
    ap.add_argument("--determinism-n", type=int, default=5, help="chain size of the determinism check (0: none)")
    ap.add_argument("--no-write", action="store_true", help="print only; do not update docs/benchmarks.md")
    ap.add_argument("--probe-cse", type=int, metavar="N", help=argparse.SUPPRESS)  # the determinism probe's child
    args = ap.parse_args(argv)
    if se is None:
        print(MISSING, file=sys.stderr)
        return 1
    if args.probe_cse:
        print(json.dumps(cse_fingerprints(args.probe_cse)))
        return 0
    sizes = [int(s) for s in args.sizes.split(",")]
    print("SymPy's cache is cleared at the start of every timed run of either library (each run a fork).", flush=True)
    small = derive.loads(chain_wall_toml(min(sizes)))
    overhead = (min(sizes), *fork_overhead(lambda: sympy_forcing_of(small), False))
    print(f"fork overhead (n = {overhead[0]}, Mechanics.forcing): {overhead[1]:.4f} s here, {overhead[2]:.4f} s forked")
    rows: list[Row] = []
    quality: dict[int, Quality] = {}
    for n in sizes:
        quality[n] = measure_size(n, args, rows)
    seeds = (0, 1, 2)
    det = determinism(args.determinism_n, seeds) if args.determinism_n else None
    print(json.dumps(det), flush=True)
    text = render(rows, quality, det, args.determinism_n, seeds, overhead, args)
    print(text)
    if not args.no_write:
        write_section(ROOT / "docs" / "benchmarks.md", HEADING, text)
        print("updated docs/benchmarks.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

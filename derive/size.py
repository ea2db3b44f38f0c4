"""Sizes of SymPy expressions in time linear in their DAG (issue 15, "derivation that scales").

Derived expressions are DAG-shaped: the LU reset of an n-link chain shares its pivots among all
entries, so its tree (a shared subexpression counted once per occurrence) has 2.0 M nodes at
n = 5 and 21.8 M at n = 6, while the straight-line C that CSE makes of it has a few hundred
operations.  ``sympy.count_ops`` walks the tree, and it was 89 % of ``impactgen derive`` on the
5-link chain.  Here:

* :func:`dag_ops` counts the operations of the distinct subexpressions once each: what a
  CSE'd straight-line evaluation computes (the size impactgen reports: manifests, ``show``,
  benchmarks).
* :func:`tree_nodes` is the tree's node count, memoised on the DAG (exact, in DAG time).
* :func:`count_ops_at_most` is ``sympy.count_ops`` where that is cheap and decides
  "more than ``cap``" without it where the tree is large (the size gate of ``tidy``).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import sympy as sp

#: A tree with more than ``NODES_PER_OP * (cap + 1)`` nodes is taken to have more than ``cap``
#: operations in ``count_ops``'s sense.  Differences and quotients are where SymPy's tree has the
#: most nodes per counted operation (x - y: 1 operation, 5 nodes; x - 1/y: 2 operations, 7
#: nodes); on every subexpression the built-in and corpus models derive, nodes / (count_ops + 1)
#: is at most 2.5 (tests/derive/test_size.py checks the bound with this factor, 8).
NODES_PER_OP = 8


def _node_ops(node: sp.Basic) -> int:
    """Operations one application of ``node``'s head costs once its arguments are known."""
    if node.is_Atom:
        return 0
    if isinstance(node, (sp.Add, sp.Mul)):
        return len(node.args) - 1
    return 1  # a power, a function application, a piecewise, ...


def dag_ops(exprs: Iterable[sp.Basic]) -> int:
    """Operations of the distinct subexpressions of ``exprs`` (together), each counted once: an
    Add or Mul of k terms is k - 1, every other application 1, atoms 0.  Subexpressions are told
    apart by their type and SymPy's structural hash (cached per object), never by ``==``, which
    compares equal copies by walking their trees; two different subexpressions of one type with the
    same 64-bit hash would be counted once, which only makes the count an estimate to that degree."""
    seen: set[tuple[type, int]] = set()
    stack = [sp.sympify(e) for e in exprs]
    total = 0
    while stack:
        node = stack.pop()
        key = (type(node), hash(node))  # the type too: a Float and a Rational of one value hash alike
        if key in seen:
            continue
        seen.add(key)
        total += _node_ops(node)
        stack.extend(a for a in node.args if (type(a), hash(a)) not in seen)
    return total


def dag_free_symbols(exprs: Iterable[sp.Basic]) -> set[sp.Symbol]:
    """The symbols of ``exprs``, each distinct subexpression visited once (``free_symbols`` walks a
    DAG-shaped expression as a tree: 49 s on the 7-link chain's reset, against well under a second
    here).  Like :func:`dag_ops`, subexpressions are told apart by type and structural hash.
    Bound variables (none in impactgen's expressions) are not excluded."""
    seen: set[tuple[type, int]] = set()
    stack = [sp.sympify(e) for e in exprs]
    out: set[sp.Symbol] = set()
    while stack:
        node = stack.pop()
        key = (type(node), hash(node))
        if key in seen:
            continue
        seen.add(key)
        if isinstance(node, sp.Symbol):
            out.add(node)
        stack.extend(a for a in node.args if (type(a), hash(a)) not in seen)
    return out


def tree_nodes(expr: sp.Basic, memo: dict[int, tuple[sp.Basic, int]] | None = None) -> int:
    """Nodes of ``expr`` counted as a tree (a shared subexpression once per occurrence), computed
    on the DAG (each distinct object visited once; ``memo`` may be shared between calls)."""
    memo = {} if memo is None else memo
    stack: list[tuple[sp.Basic, bool]] = [(expr, False)]
    while stack:
        node, ready = stack.pop()
        if id(node) in memo:
            continue
        if ready:
            memo[id(node)] = (node, 1 + sum(memo[id(a)][1] for a in node.args))
            continue
        stack.append((node, True))
        stack.extend((a, False) for a in node.args if id(a) not in memo)
    return memo[id(expr)][1]


def count_ops_at_most(expr: sp.Basic, cap: int) -> int | None:
    """``sympy.count_ops(expr)`` if the tree has at most ``NODES_PER_OP * (cap + 1)`` nodes, else
    None (the count exceeds ``cap``: see :data:`NODES_PER_OP`).  Time: linear in the DAG, plus
    a ``count_ops`` of a tree bounded by the cap."""
    if tree_nodes(expr) > NODES_PER_OP * (cap + 1):
        return None
    return int(sp.count_ops(expr))


#: Above this many tree nodes, :func:`lambdify_cse` eliminates subexpressions in SymPy's traversal
#: order instead of its canonical order (whose sorting walks trees: it does not finish on the reset
#: of a 10-link chain); below it, SymPy's default, so small models evaluate exactly as before.
CANONICAL_CSE_MAX_NODES = 50_000


def lambdify_cse(expr: Any) -> tuple[list[tuple[sp.Symbol, sp.Expr]], Any]:
    """The ``cse`` argument of ``sympy.lambdify``: :func:`sympy.cse` of ``expr`` (keeping its
    structure), in canonical order up to :data:`CANONICAL_CSE_MAX_NODES` tree nodes, in traversal
    order beyond."""
    leaves = list(expr) if isinstance(expr, (list, tuple, sp.MatrixBase)) else [expr]
    memo: dict[int, tuple[sp.Basic, int]] = {}
    size = 0
    for e in leaves:
        if isinstance(e, sp.Basic):
            size += tree_nodes(e, memo)
        if size > CANONICAL_CSE_MAX_NODES:
            break
    order = "canonical" if size <= CANONICAL_CSE_MAX_NODES else "none"
    return sp.cse(expr, list=False, order=order)

"""Expression sizes in DAG time (derive.size; issue 15, "derivation that scales").

* ``dag_ops``, ``tree_nodes`` and ``count_ops_at_most`` against counts by hand and against SymPy's
  own tree walks (``preorder_traversal``, ``count_ops``) on random expressions;
* the bound that lets ``count_ops_at_most`` decide "more than cap" without ``count_ops``
  (``NODES_PER_OP * (count_ops + 1) >= tree nodes``) on every expression the built-in and corpus
  models derive (mass matrices, potentials, guards, resets);
* ``tidy`` and the size functions on a DAG whose tree has about 2^60 nodes answer at once (inside a
  budget: a tree walk would never finish).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import derive
from derive.budget import budget
from derive.errors import BudgetExceededError
from derive.impact import resets, tidy
from derive.size import NODES_PER_OP, count_ops_at_most, dag_ops, tree_nodes
from tests.paths import ROOT

x, y, z = sp.symbols("x y z", real=True)


def test_dag_ops_by_hand() -> None:
    assert dag_ops([x]) == 0 and dag_ops([sp.Integer(3)]) == 0
    assert dag_ops([x + y + z]) == 2  # one Add of three terms
    assert dag_ops([sp.sin(x) * sp.cos(x)]) == 3  # Mul, sin, cos
    e = (x + y) ** 2
    # e appears twice: Add (1) + Pow (1) once, then sin (1) and the outer Mul (1)
    assert dag_ops([e * sp.sin(e)]) == 4
    # two expressions share their subexpressions
    assert dag_ops([e, sp.sin(e)]) == 3


def _random_expr(draw: st.DrawFn, depth: int) -> sp.Expr:
    if depth == 0:
        return draw(st.sampled_from([x, y, z, sp.Integer(2), sp.Rational(-1, 3)]))
    op = draw(st.sampled_from(["add", "mul", "pow", "sin", "sub", "div"]))
    a, b = _random_expr(draw, depth - 1), _random_expr(draw, depth - 1)
    return {
        "add": lambda: a + b,
        "mul": lambda: a * b,
        "pow": lambda: a**2,
        "sin": lambda: sp.sin(a),
        "sub": lambda: a - b,
        "div": lambda: a / (b + 3),
    }[op]()


@st.composite
def exprs(draw: st.DrawFn) -> sp.Expr:
    return _random_expr(draw, draw(st.integers(0, 5)))


@settings(max_examples=150, deadline=None)
@given(exprs())
def test_sizes_against_sympy_tree_walks(e: sp.Expr) -> None:
    assert tree_nodes(e) == sum(1 for _ in sp.preorder_traversal(e))
    ops = int(sp.count_ops(e))
    assert count_ops_at_most(e, ops) == ops
    assert NODES_PER_OP * (ops + 1) >= tree_nodes(e)
    assert dag_ops([e]) <= max(ops, 0) + tree_nodes(e)  # distinct subexpressions: never more than the tree


def _derived_expressions(model: derive.ImpactModel) -> list[sp.Expr]:
    mech = model.mechanics
    out: list[sp.Expr] = [*mech.mass_matrix, mech.potential]
    for g in model.guards:
        out += [g.h, *g.dh]
    for law in resets(model).values():
        out += list(law.qd_plus)
    return out


CORPUS = [
    "bouncing_disk",
    "disk_on_parabola_vertical",
    "wedge_billiard",
    *sorted(str(p) for p in (ROOT / "tests" / "models").glob("*.toml")),
]


@pytest.mark.parametrize("name", CORPUS, ids=[Path(n).stem for n in CORPUS])
def test_node_bound_on_derived_expressions(name: str) -> None:
    """The bound count_ops_at_most relies on, on what the models derive (each subexpression of
    at most 20,000 tree nodes, so that count_ops itself stays cheap)."""
    model = derive.load(name)
    memo: dict[int, tuple[sp.Basic, int]] = {}
    checked = 0
    for e in _derived_expressions(model):
        for sub in sp.preorder_traversal(e) if tree_nodes(e, memo) <= 20_000 else [e]:
            n = tree_nodes(sub, memo)
            if n > 20_000 or sub.is_Atom:
                continue
            assert NODES_PER_OP * (int(sp.count_ops(sub)) + 1) >= n, (name, sub)
            checked += 1
    assert checked > 0


def _deep_dag(levels: int) -> sp.Expr:
    e: sp.Expr = x + y
    for _ in range(levels):
        e = e * sp.sin(e) + x  # each level uses the previous one twice: the tree doubles
    return e


def test_huge_trees_are_sized_in_dag_time() -> None:
    e = _deep_dag(60)
    with budget(30.0, lambda s: BudgetExceededError(f"sizing took more than {s} s")):
        assert tree_nodes(e) > 2**60
        assert dag_ops([e]) == 1 + 3 * 60  # x + y, then per level: the Mul, the sin and the Add
        assert count_ops_at_most(e, 300) is None
        assert tidy(e) is e  # too large to simplify: returned unchanged, never walked as a tree

"""SymPy expressions as CasADi SX expressions, for automatic-differentiation cross-checks.

CasADi's AD is an independent way to differentiate the composed maps: the
closed forms are rebuilt as CasADi expression graphs (``lambdify`` onto CasADi's
functions) and ``casadi.jacobian`` differentiates them, without any of the
chain-rule or implicit-function Jacobians of :mod:`derive.poincare`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import sympy as sp

_NAMESPACE: dict[str, Any] = {
    "sin": ca.sin,
    "cos": ca.cos,
    "tan": ca.tan,
    "asin": ca.asin,
    "acos": ca.acos,
    "atan": ca.atan,
    "atan2": ca.atan2,
    "sinh": ca.sinh,
    "cosh": ca.cosh,
    "tanh": ca.tanh,
    "exp": ca.exp,
    "log": ca.log,
    "sqrt": ca.sqrt,
    "Abs": ca.fabs,
    "sign": ca.sign,
    "Max": ca.fmax,
    "Min": ca.fmin,
    "pi": ca.pi,
}


def casadi_callable(args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr]) -> Callable[..., list[Any]]:
    """A Python function that evaluates ``exprs`` on CasADi symbols (or numbers)."""
    f = sp.lambdify(list(args), list(exprs), modules=[_NAMESPACE], dummify=True)

    def call(*vals: Any) -> list[Any]:
        return list(f(*vals))

    return call


def sx(values: Sequence[Any]) -> Any:
    """Stack scalars into a CasADi column."""
    return ca.vertcat(*values)

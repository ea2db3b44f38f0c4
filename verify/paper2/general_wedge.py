"""The general wedge (theta != 45 deg): the symmetric period-one orbit and its multipliers.

The orbit strikes both edges perpendicularly: leaving the right edge at r e_r with
velocity s n_in (n_in = (-cos th, sin th)), it reaches x = 0 at its apex, so
r = s^2 cos(th) / g (a one-parameter family in the energy).  Its multipliers are those
of the Poincaré map over the sequence (left, right) on the right edge's section
(derive.poincare, symbolic IFT Jacobian): one multiplier is 1 (energy), the other two
are a reciprocal pair lambda, 1/lambda (the reset and flow preserve area on the
energy level), so the orbit is elliptic when |lambda + 1/lambda| < 2, parabolic at 2
and hyperbolic above.
"""

from __future__ import annotations

from functools import cache

import numpy as np

import derive
from derive.poincare import PoincareMap


@cache
def _map() -> PoincareMap:
    """The (left, right) Poincaré map of the wedge; theta is a parameter, so one map serves every angle."""
    return PoincareMap(derive.load_builtin("wedge_billiard"), ["left", "right"])


def multipliers(theta: float, s: float = 1.0) -> tuple[np.ndarray, float]:
    """Multipliers of the symmetric period-one orbit at wedge angle theta, and the pair's trace."""
    pm = _map()
    g = pm.model.parameter_values[0]
    r = s * s * np.cos(theta) / g
    y = r * np.cos(theta)
    v = s * np.array([-np.cos(theta), np.sin(theta)])
    p = np.array([g, theta])
    x0 = np.array([y, *v])
    res = pm(x0, [0.0, 0.0], [([0.0, 0.0], [0.0, 0.0]), ([0.0, 0.0], [0.0, 0.0])], p, jacobian=True)
    if res.x is None or res.jac_x is None:
        raise RuntimeError(f"theta = {theta}: {res.message}")
    if np.max(np.abs(res.x - x0)) > 1e-10:
        raise RuntimeError(f"theta = {theta}: not a fixed point (residual {np.max(np.abs(res.x - x0)):.3g})")
    mult = np.linalg.eigvals(res.jac_x)
    return mult, float(np.trace(res.jac_x).real - 1.0)


def classify(trace: float, tol: float = 1e-9) -> str:
    if abs(abs(trace) - 2.0) <= tol:
        return "parabolic"
    return "elliptic" if abs(trace) < 2.0 else "hyperbolic"

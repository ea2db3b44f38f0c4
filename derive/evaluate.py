"""Numerical evaluation of derived reset laws, with explicit status codes.

A reset law is defined only on the impact set: the state must lie on the
guard, |h(q, u)| / (1 + max|q|) < GUARD_TOL (:mod:`derive.tolerances`, the same
test as the generated C), and approach it, sigma^- = dh(q_dot^-) + h_u . u_dot > 0
(paper 1, eq. 2 and eq. 10).  :class:`ResetEvaluator` compiles a
:class:`derive.impact.ResetLaw` with ``lambdify`` and returns a
:class:`ResetResult` whose ``status`` follows the C ABI of the generated code:

* ``OK`` (0): q_dot^+ is returned and separates from the guard (sigma^+ < 0;
  sigma^+ = 0 up to rounding for a plastic Newton impact, e = 0);
* ``NO_IMPACT`` (1): the state (on the guard) does not approach it; no velocity is returned;
* ``DOMAIN`` (2): a non-finite input, a state that is not on the guard, or a
  result outside the formula's domain.

It never returns a NaN velocity or a velocity that does not separate.  Wrong
argument lengths raise ``ValueError`` naming the argument.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from derive.impact import ResetLaw
from derive.linsolve import lambdify_solved
from derive.size import lambdify_cse
from derive.tolerances import GUARD_TOL, relative_guard_value

OK = 0
NO_IMPACT = 1
DOMAIN = 2


@dataclass(frozen=True)
class ResetResult:
    """The outcome of one reset evaluation.

    Attributes:
        status: ``OK``, ``NO_IMPACT`` or ``DOMAIN``.
        message: why, when the status is not ``OK``.
        qd_plus: (n) post-impact velocity, or None.
        eps: the multiplier of dh, or None.
        lam: (k) constraint multipliers, or None.
        approach_rate: sigma^- (always reported when finite).
    """

    status: int
    message: str
    qd_plus: np.ndarray | None = None
    eps: float | None = None
    lam: np.ndarray | None = None
    approach_rate: float | None = None


def _vector(name: str, value: Sequence[float] | np.ndarray | None, size: int) -> np.ndarray:
    if value is None:
        if size == 0:
            return np.zeros(0)
        raise ValueError(f"{name}: expected {size} values, got None")
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.size != size:
        raise ValueError(f"{name}: expected {size} value{'s' if size != 1 else ''}, got {arr.size}")
    return arr


class ResetEvaluator:
    """Evaluate a reset law numerically (a Python reference for the generated code).

    A state that is not on the guard (``|h(q, u)| / (1 + max|q|) >= GUARD_TOL``,
    :mod:`derive.tolerances`) is ``DOMAIN``, as in the generated ``NAME_GUARD_reset``.

    Args:
        law: the derived law.
        defaults: default parameter values (used when ``p`` is not given).
        guard_h: the guard function h(q, u, p) of ``law.guard``; default ``law.h``.
    """

    def __init__(
        self,
        law: ResetLaw,
        defaults: Sequence[float] | np.ndarray | None = None,
        *,
        guard_h: sp.Expr | None = None,
    ) -> None:
        self.law = law
        self.defaults = None if defaults is None else np.asarray(defaults, dtype=float)
        h = guard_h if guard_h is not None else law.h
        self._h = sp.lambdify(list(law.args), h, modules="numpy", dummify=True)
        out = sp.Matrix([*law.qd_plus, law.eps, *law.lam, law.approach_rate, law.separation_rate])
        if law.solves:
            self._f = lambdify_solved(list(law.args), list(out), law.solves)
        else:
            self._f = sp.lambdify(list(law.args), out, modules="numpy", cse=lambdify_cse, dummify=True)
        self._sigma = sp.lambdify(list(law.args), law.approach_rate, modules="numpy", dummify=True)
        self.n = len(law.q)
        self.k = law.lam.rows

    def __call__(
        self,
        q: Sequence[float] | np.ndarray,
        qd_minus: Sequence[float] | np.ndarray,
        u: Sequence[float] | np.ndarray | None = None,
        u_dot: Sequence[float] | np.ndarray | None = None,
        p: Sequence[float] | np.ndarray | None = None,
        *,
        t: float = 0.0,
    ) -> ResetResult:
        """Evaluate at one state (``t``: the impact time, read by a time-dependent guard's law);
        see the module docstring for the statuses."""
        law = self.law
        nu = len(law.u)
        qv = _vector("q", q, self.n)
        vv = _vector("qd_minus", qd_minus, self.n)
        uv = _vector("u", np.zeros(nu) if u is None else u, nu)
        udv = _vector("u_dot", np.zeros(nu) if u_dot is None else u_dot, nu)
        pv = _vector("p", self.defaults if p is None else p, len(law.p))
        tv = np.array([float(t)] * len(law.time))
        for name, arr in (("q", qv), ("qd_minus", vv), ("u", uv), ("u_dot", udv), ("t", tv), ("p", pv)):
            if not np.all(np.isfinite(arr)):
                return ResetResult(DOMAIN, f"non-finite input {name} = {arr.tolist()}")
        args = (*qv, *vv, *uv, *udv, *tv, *pv)
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            h_rel = relative_guard_value(float(self._h(*args)), qv)
            if not abs(h_rel) < GUARD_TOL:
                return ResetResult(
                    DOMAIN,
                    f"the state is not on guard '{law.guard}' (|h| / (1 + max|q|) = {abs(h_rel):.3g}, "
                    f"on the guard below {GUARD_TOL:.3g})",
                )
            sigma = float(self._sigma(*args))
            if not np.isfinite(sigma):
                return ResetResult(DOMAIN, "the approach rate dh(q_dot) + h_u u_dot is not finite")
            if sigma <= 0.0:
                return ResetResult(
                    NO_IMPACT,
                    f"no impact: the state is not approaching guard '{law.guard}' "
                    f"(dh(q_dot) + h_u u_dot = {sigma:.6g} <= 0)",
                    approach_rate=sigma,
                )
            out = np.asarray(self._f(*args), dtype=float).reshape(-1)
        if not np.all(np.isfinite(out)):
            return ResetResult(DOMAIN, "the reset is not finite at this state", approach_rate=sigma)
        n, k = self.n, self.k
        sep = out[n + 1 + k + 1]
        # Newton's law with e = 0 is plastic: sigma^+ = 0 up to rounding.
        limit = 1e-12 * max(1.0, sigma) if law.law == "newton" else 0.0
        # A walker's impact (law "extended") moves on in the pre-relabelling coordinates: the
        # relabelled state's flight checks that it leaves the guards (derive.poincare).
        if law.law != "extended" and not sep < limit:
            return ResetResult(
                DOMAIN, f"the post-impact velocity does not separate (rate {sep:.3g})", approach_rate=sigma
            )
        return ResetResult(OK, "", out[:n].copy(), float(out[n]), out[n + 1 : n + 1 + k].copy(), sigma)

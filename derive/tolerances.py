"""The one definition of "on the guard" and "grazing", shared by every backend.

The Python evaluators (:mod:`derive.evaluate`, :mod:`derive.poincare`) call the
helpers below; the generated C receives the same two constants through the spec
``NAME_tolerances`` (:func:`derive.specs.tolerances_spec`), whose outputs are
these values, and through check expressions built by :func:`on_guard_margin`
(:mod:`derive.specs`).  Nothing else in impactgen may hold its own copy.

**Scales.**  For a configuration q, s_q = 1 + max_i |q_i|; the *relative guard
value* is h_rel = h(q, u) / s_q.  For a flight whose guard polynomial is
h(q(t), u) = c0 + c1 t + c2 t^2, the rate scale is S = 1 + |c1| + 2 sqrt(|c0 c2|)
(an upper bound of |dh/dt| over the terms that form the discriminant
D = c1^2 - 4 c0 c2; units of h per time, like the rate).

**On, beyond, off.**  A state is *on* a guard iff |h_rel| < GUARD_TOL, *beyond* it
(DOMAIN for flights, resets and Poincaré maps) iff h_rel >= GUARD_TOL, and *off*
it (in flight) iff h_rel <= -GUARD_TOL.  A flight treats a start on a guard as
exactly on it (c0 := 0); a reset is defined only on its guard.

**A start on a guard** with normal rate c1 = dh(q_dot) and threshold
tau = GRAZING_TOL * S leaves it (c1 < -tau: the flight goes on, returning at
-c1 / c2 if c2 > 0), touches it tangentially (|c1| <= tau: GRAZING at t = 0), or
moves into it (c1 > tau: DOMAIN).  Why DOMAIN and not "an impact at t = 0": such
a state is in the impact set and not in the flow set (any flow from it enters
the forbidden region at once), so in hybrid-system semantics the next event is the
reset, not a flight; the flight map is defined on the free region and the
guards' exit sets, and every t* it returns is the time of a genuine flow.
Answering t = 0 would hide a caller's missing reset (a loop of zero-length
flights), and it cannot be honoured by the CasADi graphs, which carry no status
and only return times t* > 0; DOMAIN is the answer every backend gives alike.
The reset, called next, accepts the state (it is on the guard and approaching).

**Grazing.**  A contact is GRAZING when its normal rate is at most GRAZING_TOL * S:
for a start on the guard |c1| <= GRAZING_TOL * S (tangential start, t = 0); for a
start off the guard, a double root up to the tolerance, |D| <= (GRAZING_TOL * S)^2,
at t = -c1 / (2 c2) > 0 (this includes near misses with D < 0, which rounding
cannot tell from a touch).  GRAZING_TOL is a few times sqrt(eps): the computed
sqrt(D) near a double root carries an error of about sqrt(3 eps) S, so a smaller
threshold would let rounding decide between GRAZING, OK and NO_IMPACT.

**Persistent contact.**  A tangential start (|c1| <= GRAZING_TOL * S) that the flow
accelerates into the guard (c2 > GRAZING_TOL * S, i.e. d2h/dt2 > 0; for numerical flights
the rate after one step, or d2h/dt2 from the Hessian of h in Python) is CONTACT in every
backend: the state stays on the guard (a ball at rest on the floor, the end of a plastic
sticking impact), which is not a flight.  A tangential start the flow pulls away is GRAZING.

**Zeno.**  A Newton ball (restitution e < 1) leaves the floor with rates
v_k = e^k v_0; its run ends at the first flight that starts on the guard with
v_k <= GRAZING_TOL (1 + v_k): gravity then holds it there, so that flight is CONTACT,
in every backend at the same bounce, since the test reads the same double c1 = dh(q_dot).

**Simultaneous impacts.**  A hit whose configuration is also on another guard
(|h_rel| < GUARD_TOL there) that the state approaches (rate above the hit's grazing
tolerance) is SIMULTANEOUS: two guards reached within about GUARD_TOL s_q / rate of
each other.  No backend orders them; the Python maps apply the stacked law
(:func:`derive.impact.derive_simultaneous_reset`) where its impulses are all
non-negative, and report SIMULTANEOUS otherwise.

Both constants are powers of two (exact in every printed form):
GUARD_TOL = 2^-30 ~ 9.3e-10 (2^22 ulps of the scale: far above the rounding of a
flight, a section lift or a trigonometric guard, far below any physical gap),
GRAZING_TOL = 2^-23 ~ 1.2e-7 (8 sqrt(eps)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import sympy as sp

#: |h(q, u)| / (1 + max|q|) below this: the state is on the guard.
GUARD_TOL = 2.0**-30
#: Normal rate at a contact below this times the rate scale: grazing.
GRAZING_TOL = 2.0**-23


def config_scale(q: npt.ArrayLike) -> float:
    """s_q = 1 + max_i |q_i|."""
    return 1.0 + float(np.max(np.abs(np.asarray(q, dtype=float)), initial=0.0))


def relative_guard_value(h: float, q: npt.ArrayLike) -> float:
    """h_rel = h / s_q (the value the on/beyond tests read, as the generated C computes it)."""
    return h / config_scale(q)


def on_guard(h: float, q: npt.ArrayLike) -> bool:
    """|h_rel| < GUARD_TOL."""
    return abs(relative_guard_value(h, q)) < GUARD_TOL


def beyond_guard(h: float, q: npt.ArrayLike) -> bool:
    """h_rel >= GUARD_TOL (a DOMAIN error for flights, resets and Poincaré maps)."""
    return relative_guard_value(h, q) >= GUARD_TOL


def rate_scale(c0: float, c1: float, c2: float) -> float:
    """S = 1 + |c1| + 2 sqrt(|c0 c2|) (with c0 = 0 for a start on the guard)."""
    return 1.0 + abs(c1) + 2.0 * math.sqrt(abs(c0 * c2))


def grazing_threshold(c0: float, c1: float, c2: float) -> float:
    """GRAZING_TOL * S: a contact with a normal rate at most this is GRAZING."""
    return GRAZING_TOL * rate_scale(c0, c1, c2)


def symbolic_relative_guard_value(h: sp.Expr, q: Sequence[sp.Expr]) -> sp.Expr:
    """h / (1 + max_i |q_i|) as an expression (printed as ``h / (1 + fmax(fabs(q0), ...))`` in C)."""
    size = sp.Max(*[sp.Abs(c) for c in q], evaluate=False) if len(q) > 1 else sp.Abs(q[0])
    return h / (1 + size)


def on_guard_margin(h: sp.Expr, q: Sequence[sp.Expr]) -> sp.Expr:
    """GUARD_TOL (1 + max_i |q_i|) - |h|: positive iff |h_rel| < GUARD_TOL, on the guard (a spec
    check: DOMAIN when <= 0).  Multiplied out rather than divided: a division costs more than
    the rest of the check in the generated C (issue 15 section 4)."""
    size = sp.Max(*[sp.Abs(c) for c in q], evaluate=False) if len(q) > 1 else sp.Abs(q[0])
    return sp.Float(GUARD_TOL) * (1 + size) - sp.Abs(h)

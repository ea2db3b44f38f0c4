"""First contact of a guard polynomial of any degree: exact root isolation.

Along a closed-form flight (:mod:`derive.flight`) the guard value is a polynomial
p(t) = c0 + c1 t + ... + c_d t^d in the flight time.  Degrees 0, 1 and 2 have the
closed forms of :func:`derive.poincare.first_crossing` (paper 2, Appendix: the
quadratic of a ballistic flight), implemented by :func:`quadratic_first_contact`
and mirrored by ``impactgen_first_crossing`` in the generated C.  A curved guard under gravity has a higher
degree (a circle or an ellipse: d = 4), and its first contact is found here by
*exact root isolation*, mirrored line by line by ``impactgen_poly_crossing`` in
the generated C (templates/c/model.c.jinja):

1. **Bound.**  Every root satisfies |t| < B, Fujiwara's bound
   B = 2 max(|c_{d-1}/c_d|, |c_{d-2}/c_d|^(1/2), ..., |c_0/(2 c_d)|^(1/d)).
2. **Derivative cascade.**  The roots of p^(d-1) (linear) split (0, B) into
   intervals on which p^(d-2) is monotone; its roots are found on those intervals,
   and split (0, B) for p^(d-3); and so on down to p' (at most d - 1 roots).  On
   each interval where a monotone function changes sign there is exactly one root,
   so none is missed and none is counted twice.
3. **First contact.**  Between consecutive critical points of p (the roots of p')
   p is monotone; walking them in increasing t, the first interval on which p
   rises through 0 holds the hit, and a local maximum of p just below 0 (within
   the grazing tolerance, below) is a *touch*: a double root up to rounding,
   reported with rate 0 (GRAZING), as the quadratic reports D < 0 near 0.
4. **Refinement.**  Each sign change on a monotone interval is refined by a
   safeguarded Newton iteration (a Newton step is taken only when it stays in the
   bracket and shrinks it fast enough, else bisection), until the bracket is a few
   ulps wide or p vanishes: at most :data:`MAX_ITERATIONS` steps, so the cost is
   bounded by O(d^2 MAX_ITERATIONS) polynomial evaluations.

**Tolerances** (:mod:`derive.tolerances`).  The rate scale at time t is
S(t) = 1 + sum_{k>=1} k |c_k| t^(k-1), the sum of the magnitudes of the terms of
p'(t) (for d = 2 at a root it is the quadratic's 1 + |c1| + 2 sqrt|c0 c2|, up to
where c1 is evaluated); a contact with rate p'(t*) <= GRAZING_TOL S(t*) is GRAZING.
A touch at a local maximum x is p(x) >= -(GRAZING_TOL S(x))^2 / (2 |p''(x)|): for
d = 2 this is exactly the quadratic's |D| <= (GRAZING_TOL S)^2.

**A start on the guard** (c0 := 0): with c1 = dh(q_dot), a state that does not
clearly leave (c1 > -GRAZING_TOL (1 + |c1|)) is a contact at t = 0 (the caller has
returned DOMAIN for c1 above the tolerance, a state moving into the guard); a
leaving one returns at the first upward root of the deflated p(t)/t.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

from derive.tolerances import GRAZING_TOL, grazing_threshold

#: Newton/bisection steps per root (bisection alone from B to an ulp needs about 60-1100).
MAX_ITERATIONS = 400
#: Highest degree in t handled by root isolation (the generated C's fixed array size).
MAX_POLY_DEGREE = 16
_EPS = 2.0**-52


def horner(c: Sequence[float], t: float) -> float:
    """p(t) = sum_k c[k] t^k."""
    v = 0.0
    for ck in reversed(c):
        v = v * t + ck
    return v


def derivative(c: Sequence[float]) -> list[float]:
    """Coefficients of p'."""
    return [k * c[k] for k in range(1, len(c))]


def fujiwara_bound(c: Sequence[float]) -> float:
    """B with |t| < B for every root of p (c[-1] != 0)."""
    d = len(c) - 1
    lead = abs(c[d])
    best = 0.0
    for k in range(1, d + 1):
        ratio = abs(c[d - k]) / lead
        if k == d:
            ratio /= 2.0
        if ratio > 0.0:
            best = max(best, ratio ** (1.0 / k))
    return 2.0 * best


def refine(c: Sequence[float], dc: Sequence[float], lo: float, hi: float) -> float:
    """The root of p in [lo, hi] where p(lo) and p(hi) differ in sign (p monotone there)."""
    flo = horner(c, lo)
    if flo == 0.0:
        return lo
    x = 0.5 * (lo + hi)
    width = hi - lo
    for _ in range(MAX_ITERATIONS):
        fx = horner(c, x)
        if fx == 0.0:
            return x
        if (fx < 0.0) == (flo < 0.0):
            lo, flo = x, fx
        else:
            hi = x
        if hi - lo <= 4.0 * _EPS * max(abs(lo), abs(hi)) or hi - lo <= 1e-300:
            break
        dfx = horner(dc, x)
        step_ok = False
        if dfx != 0.0:
            xn = x - fx / dfx
            # Newton only inside the bracket and only while it halves the bracket's width
            # every step (otherwise bisect): convergence is never slower than bisection.
            if lo < xn < hi and hi - lo <= 0.5 * width:
                x, step_ok = xn, True
        if not step_ok:
            x = 0.5 * (lo + hi)
        width = hi - lo
    return x


def roots_on(c: Sequence[float], dc: Sequence[float], breaks: Sequence[float], bound: float) -> list[float]:
    """The roots of p in (0, bound), given the sorted critical points ``breaks`` of p in (0, bound)."""
    pts = [0.0, *breaks, bound]
    out: list[float] = []
    for lo, hi in itertools.pairwise(pts):
        flo, fhi = horner(c, lo), horner(c, hi)
        if fhi == 0.0:
            if hi < bound:
                out.append(hi)
            continue
        if flo != 0.0 and (flo < 0.0) != (fhi < 0.0):
            out.append(refine(c, dc, lo, hi))
    return out


def critical_points(c: Sequence[float], bound: float) -> list[float]:
    """The roots of p' in (0, bound), by the derivative cascade (step 2 of the module docstring)."""
    d = len(c) - 1
    ders = [list(c)]
    for _ in range(d - 1):
        ders.append(derivative(ders[-1]))
    # ders[j] = p^(j), j = 0 .. d-1; p^(d-1) is linear with no critical points.
    breaks: list[float] = []
    for j in range(d - 1, 0, -1):
        breaks = roots_on(ders[j], derivative(ders[j]), breaks, bound)
    return breaks


def rate_tolerance(c: Sequence[float], t: float) -> float:
    """GRAZING_TOL S(t), S(t) = 1 + sum_{k>=1} k |c_k| t^(k-1)."""
    s = 0.0
    for k in range(len(c) - 1, 0, -1):
        s = s * t + k * abs(c[k])
    return GRAZING_TOL * (1.0 + s)


def poly_first_contact(coeffs: Sequence[float], on_guard: bool) -> tuple[float, float, float] | None:
    """First contact t >= 0 of p(t) = sum c_k t^k with 0 from below: (t, rate, tolerance) or None.

    ``rate`` is p'(t) at the contact (0 for a touch) and ``tolerance`` is GRAZING_TOL S(t);
    the caller reports GRAZING when rate <= tolerance.  Degrees <= 2 (after dropping zero
    leading coefficients) take the closed forms of :func:`quadratic_first_contact`.
    """
    c = [float(x) for x in coeffs]
    if on_guard:
        c[0] = 0.0
    d = len(c) - 1
    while d > 0 and c[d] == 0.0:
        d -= 1
    c = c[: d + 1]
    if d <= 2:
        c0, c1, c2 = ([*c, 0.0, 0.0, 0.0])[:3]
        hit = quadratic_first_contact(c0, c1, c2, on_guard)
        return None if hit is None else (hit[0], hit[1], grazing_threshold(c0, c1, c2))
    if on_guard:
        c1 = c[1] if d >= 1 else 0.0
        tol0 = GRAZING_TOL * (1.0 + abs(c1))
        if c1 > -tol0:
            return (0.0, abs(c1), tol0)
        s = c[1:]  # p(t) / t: same sign as p for t > 0, s(0) = c1 < 0
    else:
        s = c
    if len(s) < 2:
        return None
    bound = fujiwara_bound(s)
    if not math.isfinite(bound) or bound <= 0.0:
        return None
    dp, ddp = derivative(c), derivative(derivative(c))
    prev = 0.0
    for x in [*critical_points(s, bound), bound]:
        if horner(s, x) >= 0.0:
            t = refine(s, derivative(s), prev, x) if horner(s, prev) < 0.0 else prev
            return (t, horner(dp, t), rate_tolerance(c, t))
        # A local maximum of p just below 0: a touch (a double root up to rounding).
        if x < bound:
            curv = horner(ddp, x) if ddp else 0.0
            tol = rate_tolerance(c, x)
            if curv < 0.0 and horner(c, x) >= -(tol * tol) / (2.0 * abs(curv)):
                return (x, 0.0, tol)
        prev = x
    return None


def quadratic_first_contact(c0: float, c1: float, c2: float, on_guard: bool) -> tuple[float, float] | None:
    """First contact t >= 0 of c0 + c1 t + c2 t^2 = 0 from below; (t, rate) or None.

    The rules of :mod:`derive.tolerances`, mirrored by ``impactgen_first_crossing`` in the
    generated C (the tolerance is tau = GRAZING_TOL * S, S = 1 + |c1| + 2 sqrt|c0 c2|):

    * ``on_guard`` (the caller passes c0 = 0): unless the state clearly leaves (c1 <= -tau),
      the contact is at t = 0 with rate |c1| (a state moving into the guard, c1 > tau, is a
      DOMAIN error that the caller reports before asking); a leaving state returns at
      t = -c1 / c2 (c2 > 0).
    * off the guard (c0 < 0): the first upward root; a double root up to the tolerance,
      |D| <= tau^2 with D < 0, is a touch at t = -c1 / (2 c2) with rate 0.  The root is taken
      in whichever of its two algebraically equal forms is stable (paper 2, Appendix).
    """
    tol_r = grazing_threshold(c0, c1, c2)
    if on_guard:
        if c1 > -tol_r:
            return (0.0, abs(c1))
        return (-c1 / c2, -c1) if c2 > 0.0 else None
    if c2 == 0.0:
        return (-c0 / c1, c1) if c1 > 0.0 and c0 <= 0.0 else None
    disc = c1 * c1 - 4.0 * c0 * c2
    if disc < 0.0:
        # A near miss within rounding of a touch (the parabola's maximum, in the future).
        if disc >= -tol_r * tol_r and c1 > 0.0 and c2 < 0.0:
            return (-c1 / (2.0 * c2), 0.0)
        return None
    sq = math.sqrt(disc)
    if c1 >= 0.0:
        den = c1 + sq
        if den <= 0.0:
            return None
        t = -2.0 * c0 / den
    else:
        if c2 <= 0.0:
            return None
        t = (-c1 + sq) / (2.0 * c2)
    return (t, sq) if t >= 0.0 else None

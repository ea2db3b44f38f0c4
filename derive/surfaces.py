"""Contact of a disk with a curved surface, from the geometry (issue 32 §1).

Paper 1 §VI (Figs. 5 and 6) bounces a disk of radius R on the parabola y = κx².  A disk touches a
curve where its centre lies at distance R along the curve's normal from a *foot point*, which is
in general not below the centre.  This module derives that contact for a plane curve given as a
graph y = f(s) (x = s) or parametrically as (X(s), Y(s)), in the curve's parameter s and the
model's parameters p:

* the foot condition (the centre c = (x, y) minus the foot point r(s) is normal to the curve)

      F(s; c) = (c − r(s)) · r′(s) = 0,                                                  (S1)

  solved for the foot parameter s(c, p), which has no closed form in general (for the parabola
  it is a root of the cubic 2κ²s³ + (1 − 2κy)s − x = 0);
* the signed distance of the centre along the unit normal n(s) = (−Y′, X′)/|r′| (for a graph,
  upwards),

      d(c) = (c − r(s)) · n(s),                                                          (S2)

  and the guard of a disk of radius R on the side of n, h = R − d (h > 0: the disk overlaps the
  surface; the impact is the upward crossing of h = 0, as for every impactgen guard);
* the derivatives of s by the implicit function theorem,

      ∂s/∂c = −F_c / F_s = r′ / (|r′|² − (c − r)·r″),
      ∂s/∂p = −F_p / F_s,   F_p = (c − r)·∂r′/∂p − ∂r/∂p · r′,                          (S3)

  so that SymPy differentiates d, h and everything derived from them exactly.  On the contact
  (c − r = d n) the denominator is |r′|² (1 − d κ(s)), with the signed curvature
  κ = (X′Y″ − Y′X″)/|r′|³ (positive where the curve bends towards n): the foot point is a
  regular function of the centre as long as d κ < 1.  By (S3) the gradient of d is the unit
  normal at the foot point, ∂d/∂c = n(s) (the envelope theorem), which is the contact normal.
* The curvature limit: a disk on the concave side of the curve (κ > 0) with R κ(s) ≥ 1 somewhere
  on the domain would touch at two points (or along an arc); :func:`check_curvature` refuses it
  and names the point.

The foot parameter is the SymPy function :func:`foot_function` of the centre and the curve's
parameters.  Its derivatives are (S3) in terms of itself, and its numerical value (the ``_imp_``
that :func:`sympy.lambdify` calls) is :func:`nearest_parameter`: the global nearest point of the
curve, by a scan of the interval that must contain it, then SciPy's Brent method
(:func:`scipy.optimize.brentq`) on (S1) in a sign-change bracket, to rounding level.  A failure (a
non-finite input or curve) is NaN, which the callers' finiteness checks turn into a status.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp
from scipy.optimize import brentq
from sympy.core.function import ArgumentIndexError

from derive.errors import ModelError

#: Intervals of the scan that brackets the nearest point (the interval searched is cut into this many).
SCAN_POINTS = 64
EPS = float(np.finfo(float).eps)
#: Iterations of Brent's method on (S1) at most.
MAX_ITERATIONS = 100
#: Samples of the domain in the curvature check.
CURVATURE_SAMPLES = 2001


@dataclass(frozen=True)
class Surface:
    """A plane curve r(s) = (X(s), Y(s)) in its parameter s and the model's parameters.

    Attributes:
        name: the surface's name (the foot function is ``foot_<name>``).
        s: the curve's parameter.
        X, Y: the curve.
        parameters: the model's parameters the curve reads, in the order the foot function takes them.
        domain: the parameter interval searched for the nearest point, or None for a graph (whose
            nearest point to c = (x, y) lies within |y − f(x)| of s = x).
        graph: True for y = f(s) with X = s.
    """

    name: str
    s: sp.Symbol
    X: sp.Expr
    Y: sp.Expr
    parameters: tuple[sp.Symbol, ...] = ()
    domain: tuple[float, float] | None = None
    graph: bool = False
    _numeric: dict[str, Callable[..., float]] = field(default_factory=dict, compare=False, repr=False)
    _foot: dict[str, type] = field(default_factory=dict, compare=False, repr=False)

    @property
    def r1(self) -> tuple[sp.Expr, sp.Expr]:
        """r′(s)."""
        return sp.diff(self.X, self.s), sp.diff(self.Y, self.s)

    @property
    def r2(self) -> tuple[sp.Expr, sp.Expr]:
        """r″(s)."""
        return sp.diff(self.X, self.s, 2), sp.diff(self.Y, self.s, 2)

    def curvature(self) -> sp.Expr:
        """The signed curvature κ(s) = (X′Y″ − Y′X″)/|r′|³, positive where the curve bends towards
        its normal n = (−Y′, X′)/|r′|."""
        (x1, y1), (x2, y2) = self.r1, self.r2
        return (x1 * y2 - y1 * x2) / (x1**2 + y1**2) ** sp.Rational(3, 2)

    def numeric(self, what: str) -> Callable[..., float]:
        """X, Y, their first derivatives and the curvature as float functions of
        ``(s, *parameters)``, lambdified once."""
        if not self._numeric:
            x1, y1 = self.r1
            args = [self.s, *self.parameters]
            for key, e in {
                "X": self.X,
                "Y": self.Y,
                "X1": x1,
                "Y1": y1,
                "k": self.curvature(),
            }.items():
                self._numeric[key] = sp.lambdify(args, e, modules="math")
        return self._numeric[what]


def graph(name: str, f: sp.Expr, s: sp.Symbol, parameters: Sequence[sp.Symbol] = ()) -> Surface:
    """The graph y = f(s), x = s."""
    return Surface(name, s, s, sp.sympify(f), tuple(parameters), None, True)


def parametric(
    name: str, X: sp.Expr, Y: sp.Expr, s: sp.Symbol, domain: tuple[float, float], parameters: Sequence[sp.Symbol] = ()
) -> Surface:
    """The curve (X(s), Y(s)) for s in ``domain`` (its normal (−Y′, X′)/|r′| is the side a disk
    touches from)."""
    lo, hi = float(domain[0]), float(domain[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ModelError(f"surface {name!r}: the parameter domain must be a finite interval lo < hi, got {domain}")
    return Surface(name, s, sp.sympify(X), sp.sympify(Y), tuple(parameters), (lo, hi), False)


# ---------------------------------------------------------------- the nearest point, numerically


def _foot_residual(surface: Surface, s: float, x: float, y: float, p: Sequence[float]) -> float:
    """F(s) of (S1)."""
    n = surface.numeric
    return (x - n("X")(s, *p)) * n("X1")(s, *p) + (y - n("Y")(s, *p)) * n("Y1")(s, *p)


def _squared_distance(surface: Surface, s: float, x: float, y: float, p: Sequence[float]) -> float:
    n = surface.numeric
    return (x - n("X")(s, *p)) ** 2 + (y - n("Y")(s, *p)) ** 2


def nearest_parameter(surface: Surface, x: float, y: float, p: Sequence[float] = ()) -> float:
    """The parameter s of the point of the curve nearest to (x, y); NaN when it cannot be found
    (a non-finite input, or a curve that is not finite on the searched interval).

    The interval searched: for a graph, [x − D, x + D] with D = |y − f(x)| (the vertical distance
    bounds the distance, and so the foot's abscissa); for a parametric curve, its domain.  The
    interval is scanned in :data:`SCAN_POINTS` equal steps; around the nearest sample, (S1) changes sign
    (the squared distance has a minimum there), and Brent's method finds the root in that bracket."""
    try:
        x, y = float(x), float(y)
        p = [float(v) for v in p]
    except (TypeError, ValueError):
        return math.nan
    if not (math.isfinite(x) and math.isfinite(y) and all(math.isfinite(v) for v in p)):
        return math.nan
    try:
        if surface.domain is None:
            half = abs(y - surface.numeric("Y")(x, *p))
            lo, hi = x - half, x + half
        else:
            lo, hi = surface.domain
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return math.nan  # the curve overflows below the centre
        if not hi > lo:  # on the curve: the centre is its own foot point
            return x
        grid = np.linspace(lo, hi, SCAN_POINTS + 1)
        dist = [_squared_distance(surface, float(s), x, y, p) for s in grid]
    except (ValueError, OverflowError, ZeroDivisionError):
        return math.nan
    if not all(math.isfinite(d) for d in dist):
        return math.nan
    i = int(np.argmin(dist))
    a, b = float(grid[max(i - 1, 0)]), float(grid[min(i + 1, len(grid) - 1)])
    return _refine(surface, x, y, p, a, b, float(grid[i]))


def _refine(surface: Surface, x: float, y: float, p: Sequence[float], a: float, b: float, s: float) -> float:
    """The root of F = (S1) in [a, b] by SciPy's Brent method; F(a) >= 0 >= F(b) where the squared
    distance falls then rises (F = −(1/2) d(dist²)/ds).  An endpoint minimum of a parametric
    domain (F does not change sign) is returned as it is."""
    fa = _foot_residual(surface, a, x, y, p)
    fb = _foot_residual(surface, b, x, y, p)
    if fa < 0.0 or fb > 0.0:
        # no sign change: the minimum is at an end of the bracket (an end of the domain, or the
        # scan's nearest sample is a root already)
        ends = [(abs(fa), a), (abs(fb), b)]
        ends.append((abs(_foot_residual(surface, s, x, y, p)), s))
        if surface.domain is not None:
            return min((_squared_distance(surface, t, x, y, p), t) for _, t in ends)[1]
        return min(ends)[1]
    if _foot_residual(surface, s, x, y, p) == 0.0:
        return s  # the scan sampled the foot point exactly
    return float(
        brentq(
            lambda t: _foot_residual(surface, t, x, y, p),
            a,
            b,
            xtol=4.0 * EPS * max(1.0, abs(s)),
            rtol=4.0 * EPS,
            maxiter=MAX_ITERATIONS,
        )
    )


# ---------------------------------------------------------------- the foot point as a SymPy function


def foot_function(surface: Surface, x: sp.Symbol, y: sp.Symbol) -> sp.Expr:
    """``s(x, y, *p)``, the foot parameter of the centre (x, y) on ``surface``, as an application of a
    SymPy function whose derivatives are (S3) and whose numerical value is :func:`nearest_parameter`
    (one function per surface, so that two contacts with it share it)."""
    if "cls" not in surface._foot:
        surface._foot["cls"] = _foot_class(surface)
    return surface._foot["cls"](x, y, *surface.parameters)


def _foot_class(surface: Surface) -> type:
    s_sym = surface.s
    params = surface.parameters
    cx, cy = sp.Dummy("cx", real=True), sp.Dummy("cy", real=True)
    pd = [sp.Dummy(f"p{k}", real=True) for k in range(len(params))]
    sd = sp.Dummy("s", real=True)
    sub = {s_sym: sd, **dict(zip(params, pd, strict=True))}
    X, Y = surface.X.subs(sub), surface.Y.subs(sub)
    X1, Y1 = sp.diff(X, sd), sp.diff(Y, sd)
    F = (cx - X) * X1 + (cy - Y) * Y1
    Fs = sp.diff(F, sd)
    # (S3): the derivative in each argument (x, y, then each parameter), in the dummies
    partials = [sp.diff(F, v) for v in (cx, cy, *pd)]
    derivs = tuple(-Fv / Fs for Fv in partials)

    def fdiff(self: sp.Function, argindex: int = 1) -> sp.Expr:
        if not 1 <= argindex <= len(self.args):
            raise ArgumentIndexError(self, argindex)
        vals = dict(zip((cx, cy, *pd), self.args, strict=True))
        vals[sd] = self
        return derivs[argindex - 1].xreplace(vals)

    def nearest(xv: float, yv: float, *pv: float) -> float:
        return nearest_parameter(surface, xv, yv, pv)

    elementwise = np.vectorize(nearest, otypes=[float])

    def numeric(xv: float, yv: float, *pv: float) -> float | np.ndarray:
        if all(np.ndim(v) == 0 for v in (xv, yv, *pv)):
            return nearest(xv, yv, *pv)
        return elementwise(xv, yv, *pv)

    return sp.Function(f"foot_{surface.name}", real=True, fdiff=fdiff, _imp_=staticmethod(numeric))


@dataclass(frozen=True)
class Contact:
    """A disk of radius R (a point: R = 0) whose centre is (x, y), against ``surface``.

    Attributes:
        foot: the foot parameter s(x, y, p) (:func:`foot_function`).
        point: the foot point r(s).
        normal: the unit normal n(s) at the foot point (the contact normal, = ∂d/∂(x, y)).
        tangent: the unit tangent r′/|r′| at the foot point.
        distance: the signed distance d (S2) of the centre along n.
        h: the guard R − d.
    """

    surface: Surface
    radius: sp.Expr
    foot: sp.Expr
    point: tuple[sp.Expr, sp.Expr]
    normal: tuple[sp.Expr, sp.Expr]
    tangent: tuple[sp.Expr, sp.Expr]
    distance: sp.Expr
    h: sp.Expr


def contact(surface: Surface, x: sp.Symbol, y: sp.Symbol, radius: sp.Expr) -> Contact:
    """The contact of a disk of radius ``radius`` centred at (x, y) with ``surface`` (module docstring)."""
    s = foot_function(surface, x, y)
    at = {surface.s: s}
    X, Y = surface.X.xreplace(at), surface.Y.xreplace(at)
    x1, y1 = (e.xreplace(at) for e in surface.r1)
    speed = sp.sqrt(x1**2 + y1**2)
    normal = (-y1 / speed, x1 / speed)
    tangent = (x1 / speed, y1 / speed)
    distance = (x - X) * normal[0] + (y - Y) * normal[1]
    return Contact(surface, sp.sympify(radius), s, (X, Y), normal, tangent, distance, sp.sympify(radius) - distance)


def check_curvature(surface: Surface, radius: float, p: Sequence[float], domain: tuple[float, float]) -> None:
    """Refuse a disk that the curve's concave side would touch at two points: R κ(s) >= 1 for some
    s of ``domain`` (sampled at :data:`CURVATURE_SAMPLES` points, then the worst sample refined).

    Raises:
        ModelError: naming the surface, the point s and its radius of curvature.
    """
    k = surface.numeric("k")
    grid = np.linspace(float(domain[0]), float(domain[1]), CURVATURE_SAMPLES)
    try:
        values = np.array([k(float(s), *p) for s in grid], dtype=float)
    except (ValueError, OverflowError, ZeroDivisionError) as exc:
        raise ModelError(f"surface {surface.name!r}: its curvature cannot be evaluated on {domain}: {exc}") from None
    if not np.all(np.isfinite(values)):
        bad = float(grid[int(np.argmin(np.isfinite(values)))])
        raise ModelError(f"surface {surface.name!r}: its curvature is not finite at s = {bad:.6g} (a cusp or a corner)")
    i = int(np.argmax(values))
    if radius * values[i] >= 1.0:
        s = float(grid[i])
        x, y = surface.numeric("X")(s, *p), surface.numeric("Y")(s, *p)
        raise ModelError(
            f"surface {surface.name!r}: a disk of radius {radius:.6g} touches its concave side at two points: "
            f"the radius of curvature at s = {s:.6g} (x = {x:.6g}, y = {y:.6g}) is {1.0 / values[i]:.6g}"
        )

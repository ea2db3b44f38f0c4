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
from functools import lru_cache
from typing import Any

import numpy as np
import sympy as sp
from scipy.optimize import brentq
from sympy.core.function import AppliedUndef, ArgumentIndexError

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
    def foot_class(self) -> type:
        """The SymPy function ``foot_<name>`` of ``(x, y, *parameters)`` (:func:`foot_function`)."""
        if "foot" not in self._foot:
            self._foot["foot"] = _foot_class(self)
        return self._foot["foot"]

    @property
    def distance_class(self) -> type:
        """The SymPy function ``distance_<name>`` of ``(x, y, *parameters)`` (:func:`distance_function`)."""
        if "distance" not in self._foot:
            self._foot["distance"] = _distance_class(self)
        return self._foot["distance"]

    def canonical(self) -> dict[str, object]:
        """The surface as JSON-serialisable data (SymPy ``srepr``), for the model's hash."""
        return {
            "name": self.name,
            "s": self.s.name,
            "X": sp.srepr(self.X),
            "Y": sp.srepr(self.Y),
            "parameters": [p.name for p in self.parameters],
            "domain": None if self.domain is None else list(self.domain),
            "graph": self.graph,
        }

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
    interval is scanned in :data:`SCAN_POINTS` equal steps; around every local minimum of the sampled
    squared distance, (S1) changes sign, Brent's method finds the root in that bracket, and the
    nearest of the refined points is the foot point (ties: the smallest s)."""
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
    # Every local minimum of the samples is refined, and the nearest refined point wins: the scan's
    # nearest sample may lie in the basin of a local minimum that is not the global one when two
    # minima are within a sample spacing's error of each other (inside a bowl, near its axis).
    last = len(grid) - 1
    best = (math.inf, math.nan)
    for i in range(len(grid)):
        if (i > 0 and dist[i] > dist[i - 1]) or (i < last and dist[i] > dist[i + 1]):
            continue
        a, b = float(grid[max(i - 1, 0)]), float(grid[min(i + 1, last)])
        t = _refine(surface, x, y, p, a, b, float(grid[i]))
        if not math.isfinite(t):
            return math.nan
        d2 = _squared_distance(surface, t, x, y, p)
        if not math.isfinite(d2):
            return math.nan
        if d2 < best[0] or (d2 == best[0] and t < best[1]):
            best = (d2, t)
    return best[1]


def _refine(surface: Surface, x: float, y: float, p: Sequence[float], a: float, b: float, s: float) -> float:
    """The root of F = (S1) in [a, b] by SciPy's Brent method; F(a) >= 0 >= F(b) where the squared
    distance falls then rises (F = −(1/2) d(dist²)/ds).  An endpoint minimum of a parametric
    domain (F does not change sign) is returned as it is."""
    fa = _foot_residual(surface, a, x, y, p)
    fb = _foot_residual(surface, b, x, y, p)
    if not (math.isfinite(fa) and math.isfinite(fb)):
        return math.nan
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
    try:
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
    except (RuntimeError, ValueError, OverflowError, ZeroDivisionError):
        return math.nan  # not converged, or the curve not finite inside the bracket


# ---------------------------------------------------------------- the foot point as a SymPy function


def foot_function(surface: Surface, x: sp.Expr, y: sp.Expr) -> sp.Expr:
    """``s(x, y, *p)``, the foot parameter of the centre (x, y) on ``surface``, as an application of a
    SymPy function whose derivatives are (S3) and whose numerical value is :func:`nearest_parameter`
    (one function per surface, so that two contacts with it share it)."""
    return surface.foot_class(x, y, *surface.parameters)


def distance_function(surface: Surface, x: sp.Expr, y: sp.Expr) -> sp.Expr:
    """``d(x, y, *p)``, the signed distance (S2) of the centre (x, y) from ``surface``, as an
    application of a SymPy function whose first derivatives are the envelope theorem's
    (∂d/∂c = n(s), ∂d/∂p = −∂r/∂p · n(s) at the foot s) and whose second derivatives go through
    the foot function's (S3)."""
    return surface.distance_class(x, y, *surface.parameters)


def _dummies(surface: Surface) -> tuple[sp.Dummy, sp.Dummy, list[sp.Dummy], dict[sp.Symbol, sp.Dummy], sp.Dummy]:
    cx, cy = sp.Dummy("cx", real=True), sp.Dummy("cy", real=True)
    pd = [sp.Dummy(f"p{k}", real=True) for k in range(len(surface.parameters))]
    sd = sp.Dummy("s", real=True)
    return cx, cy, pd, {surface.s: sd, **dict(zip(surface.parameters, pd, strict=True))}, sd


def _numeric_foot(surface: Surface) -> Callable[..., float | np.ndarray]:
    """:func:`nearest_parameter` for scalars, elementwise for arrays; the last few scalar calls are
    kept (the distance, the normal and the foot of one state ask for the same foot point)."""

    @lru_cache(maxsize=64)
    def nearest(xv: float, yv: float, *pv: float) -> float:
        return nearest_parameter(surface, xv, yv, pv)

    def scalar(xv: float, yv: float, *pv: float) -> float:
        try:
            return nearest(float(xv), float(yv), *(float(v) for v in pv))
        except (TypeError, ValueError):
            return math.nan

    elementwise = np.vectorize(scalar, otypes=[float])

    def numeric(xv: float, yv: float, *pv: float) -> float | np.ndarray:
        if all(np.ndim(v) == 0 for v in (xv, yv, *pv)):
            return scalar(xv, yv, *pv)
        return elementwise(xv, yv, *pv)

    return numeric


def _foot_class(surface: Surface) -> type:
    cx, cy, pd, sub, sd = _dummies(surface)
    X, Y = surface.X.xreplace(sub), surface.Y.xreplace(sub)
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

    numeric = _numeric_foot(surface)
    residual: list[Callable[..., Any]] = []

    def precise(xv: Any, yv: Any, *pv: Any) -> Any:
        """The foot parameter to the working precision of mpmath (for the verification's 30-digit
        references): the float nearest point, then Newton's method on (S1) in mpmath."""
        import mpmath

        if not residual:
            residual.extend(sp.lambdify([sd, cx, cy, *pd], e, modules="mpmath") for e in (F, Fs))
        start = numeric(float(xv), float(yv), *(float(v) for v in pv))
        if not math.isfinite(start):
            return mpmath.nan
        f, fs = residual
        t = mpmath.mpf(start)
        for _ in range(8):
            t = t - f(t, xv, yv, *pv) / fs(t, xv, yv, *pv)
        return t

    return sp.Function(
        f"foot_{surface.name}",
        real=True,
        fdiff=fdiff,
        _imp_=staticmethod(numeric),
        impactgen_foot=surface.name,
        impactgen_mpmath=staticmethod(precise),
    )


def _distance_formula(surface: Surface, x: sp.Expr, y: sp.Expr, pv: Sequence[sp.Expr]) -> sp.Expr:
    """(S2) with the foot function: (c − r(s))·n(s), s = foot(x, y, p)."""
    _, X, Y, nx, ny, _, _ = contact_geometry(surface, x, y, pv)
    return (x - X) * nx + (y - Y) * ny


def _distance_class(surface: Surface) -> type:
    cx, cy, pd, sub, sd = _dummies(surface)
    s = surface.foot_class(cx, cy, *pd)
    at = {sd: s}
    X, Y = surface.X.xreplace(sub), surface.Y.xreplace(sub)
    X1, Y1 = sp.diff(X, sd), sp.diff(Y, sd)
    speed = sp.sqrt(X1**2 + Y1**2)
    n = (-Y1 / speed, X1 / speed)
    # the envelope theorem: d(c, p) = min over s of the signed distance, so its derivatives are
    # those at the fixed foot s: n in the centre, -dr/dp . n in each parameter
    derivs = tuple(e.xreplace(at) for e in (n[0], n[1], *(-(sp.diff(X, v) * n[0] + sp.diff(Y, v) * n[1]) for v in pd)))

    def fdiff(self: sp.Function, argindex: int = 1) -> sp.Expr:
        if not 1 <= argindex <= len(self.args):
            raise ArgumentIndexError(self, argindex)
        return derivs[argindex - 1].xreplace(dict(zip((cx, cy, *pd), self.args, strict=True)))

    foot = _numeric_foot(surface)
    fx, fy = surface.numeric("X"), surface.numeric("Y")
    f1x, f1y = surface.numeric("X1"), surface.numeric("Y1")

    def scalar(xv: float, yv: float, *pv: float) -> float:
        sv = foot(xv, yv, *pv)
        if not math.isfinite(sv):
            return math.nan
        try:
            a, b = f1x(sv, *pv), f1y(sv, *pv)
            return ((xv - fx(sv, *pv)) * (-b) + (yv - fy(sv, *pv)) * a) / math.hypot(a, b)
        except (ValueError, OverflowError, ZeroDivisionError, TypeError):
            return math.nan

    elementwise = np.vectorize(scalar, otypes=[float])

    def numeric(xv: float, yv: float, *pv: float) -> float | np.ndarray:
        if all(np.ndim(v) == 0 for v in (xv, yv, *pv)):
            try:
                return scalar(float(xv), float(yv), *(float(v) for v in pv))
            except (TypeError, ValueError):
                return math.nan
        return elementwise(xv, yv, *pv)

    def formula(*args: sp.Expr) -> sp.Expr:
        return _distance_formula(surface, args[0], args[1], args[2:])

    def geometry(*args: sp.Expr) -> tuple[sp.Expr, ...]:
        return contact_geometry(surface, args[0], args[1], args[2:])

    return sp.Function(
        f"distance_{surface.name}",
        real=True,
        fdiff=fdiff,
        _imp_=staticmethod(numeric),
        impactgen_distance=surface.name,
        impactgen_formula=staticmethod(formula),
        impactgen_geometry=staticmethod(geometry),
    )


def contact_geometry(surface: Surface, x: sp.Expr, y: sp.Expr, pv: Sequence[sp.Expr]) -> tuple[sp.Expr, ...]:
    """(s, X(s), Y(s), n_x, n_y, t_x, t_y) at the foot point s of the centre (x, y)."""
    s = surface.foot_class(x, y, *pv)
    sub = {surface.s: s, **dict(zip(surface.parameters, pv, strict=True))}
    X, Y = surface.X.xreplace(sub), surface.Y.xreplace(sub)
    x1, y1 = (e.xreplace(sub) for e in surface.r1)
    speed = sp.sqrt(x1**2 + y1**2)
    return (s, X, Y, -y1 / speed, x1 / speed, x1 / speed, y1 / speed)


def contacts_in(expr: sp.Basic) -> list[tuple[str, tuple[sp.Expr, ...]]]:
    """The distance functions that ``expr`` reads, as (surface name, the contact geometry of
    :func:`contact_geometry` at their centre), in a stable order."""
    found = [f for f in expr.atoms(AppliedUndef) if getattr(type(f), "impactgen_distance", None) is not None]
    found.sort(key=sp.default_sort_key)
    return [(type(f).impactgen_distance, type(f).impactgen_geometry(*f.args)) for f in found]


def explicit(expr: sp.Basic) -> sp.Basic:
    """``expr`` with every distance function written out as (S2) in the foot function, for the
    code generators: there the foot point is the only implicit quantity, solved once per state
    and shared (by common subexpressions) by the distance, the normal and the tangent."""
    if not isinstance(expr, sp.Basic) or not expr.has(AppliedUndef):
        return expr
    if not any(getattr(type(f), "impactgen_distance", None) for f in expr.atoms(AppliedUndef)):
        return expr
    return expr.replace(
        lambda e: isinstance(e, AppliedUndef) and getattr(type(e), "impactgen_distance", None) is not None,
        lambda e: type(e).impactgen_formula(*e.args),
    )


def foot_name(expr: sp.Basic) -> str | None:
    """The surface name of a foot-function application (None for any other expression)."""
    return getattr(type(expr), "impactgen_foot", None) if isinstance(expr, AppliedUndef) else None


@dataclass(frozen=True)
class Contact:
    """A disk of radius R (a point: R = 0) whose centre is (x, y), against ``surface``.

    Attributes:
        foot: the foot parameter s(x, y, p) (:func:`foot_function`).
        point: the foot point r(s).
        normal: the unit normal n(s) at the foot point (the contact normal, = ∂d/∂(x, y)).
        tangent: the unit tangent r′/|r′| at the foot point.
        distance: the signed distance d (S2) of the centre along n (:func:`distance_function`).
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

    def rolling_form(
        self, centre: Sequence[sp.Expr], coordinates: Sequence[sp.Symbol], angle: sp.Symbol
    ) -> dict[sp.Symbol, sp.Expr]:
        """The rolling (no-slip) constraint form of a disk whose counter-clockwise angle is ``angle``:
        the contact point's velocity along the tangent, t · ċ + R θ̇ (the contact point is c − R n,
        and ẑ × (−R n) = R t), as coefficients of the coordinates' differentials."""
        tx, ty = self.tangent
        form = {q: sp.diff(centre[0], q) * tx + sp.diff(centre[1], q) * ty for q in coordinates}
        form[angle] = form.get(angle, sp.Integer(0)) + self.radius
        return form


def contact(surface: Surface, x: sp.Expr, y: sp.Expr, radius: sp.Expr) -> Contact:
    """The contact of a disk of radius ``radius`` centred at (x, y) with ``surface`` (module docstring)."""
    s, X, Y, nx, ny, tx, ty = contact_geometry(surface, x, y, surface.parameters)
    distance = distance_function(surface, x, y)
    r = sp.sympify(radius)
    return Contact(surface, r, s, (X, Y), (nx, ny), (tx, ty), distance, r - distance)


def check_curvature(surface: Surface, radius: float, p: Sequence[float], domain: tuple[float, float]) -> None:
    """Refuse a disk that the curve's concave side would touch at two points: R κ(s) >= 1 for some
    s of ``domain`` (sampled at :data:`CURVATURE_SAMPLES` points, then the worst sample refined).

    Raises:
        ModelError: naming the surface, the point s and its radius of curvature.
    """
    k = surface.numeric("k")
    grid = np.linspace(float(domain[0]), float(domain[1]), CURVATURE_SAMPLES)

    def at(s: float) -> float:
        try:
            return float(k(s, *p))
        except (ValueError, OverflowError, ZeroDivisionError, TypeError):
            return math.nan  # a cusp (r' = 0) or a point outside the curve's real domain

    values = np.array([at(float(s)) for s in grid], dtype=float)
    if not np.all(np.isfinite(values)):
        bad = float(grid[int(np.argmin(np.isfinite(values)))])
        raise ModelError(
            f"surface {surface.name!r}: its curvature is not finite at s = {bad:.6g}: a cusp or a corner (r′ = 0) there, or the curve is undefined or overflows"
        )
    i = int(np.argmax(values))
    if radius * values[i] >= 1.0:
        s = float(grid[i])
        x, y = surface.numeric("X")(s, *p), surface.numeric("Y")(s, *p)
        raise ModelError(
            f"surface {surface.name!r}: a disk of radius {radius:.6g} touches its concave side at two points: "
            f"the radius of curvature at s = {s:.6g} (x = {x:.6g}, y = {y:.6g}) is {1.0 / values[i]:.6g}"
        )

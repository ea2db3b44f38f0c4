"""Contact with curved surfaces from the geometry (derive/surfaces.py, issue 32 §1).

Independent references: the foot point against a generic numerical minimisation of the distance
(a dense scan of the curve, then SciPy's bounded Brent minimiser), on 1,000 random centres per
surface; the implicit-function derivatives (S3) against central differences of the numerical
foot point; the straight line's closed form for the overlap of the vertical-offset model.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import minimize_scalar
from sympy.core.function import ArgumentIndexError

from derive.errors import ModelError
from derive.surfaces import Surface, check_curvature, contact, graph, nearest_parameter, parametric

s, x, y = sp.symbols("s x y", real=True)
kappa, a, b, A, w = sp.symbols("kappa a b A w", real=True, positive=True)

#: surface, its parameter values, the disk radius, the parameter interval of the random foot points
SURFACES: dict[str, tuple[Surface, list[float], float, tuple[float, float]]] = {
    "parabola": (graph("parabola", kappa * s**2, s, [kappa]), [1.0], 0.1, (-1.2, 1.2)),
    "circular_bowl": (
        parametric("bowl", a * sp.sin(s), -a * sp.cos(s), s, (-math.pi / 2, math.pi / 2), [a]),
        [1.0],
        0.2,
        (-1.2, 1.2),
    ),
    "elliptical_bowl": (
        parametric("ellipse", a * sp.sin(s), -b * sp.cos(s), s, (-math.pi / 2, math.pi / 2), [a, b]),
        [1.5, 1.0],
        0.2,
        (-1.2, 1.2),
    ),
    "sinusoidal_floor": (graph("waves", A * sp.sin(w * s), s, [A, w]), [0.1, 3.0], 0.2, (-2.0, 2.0)),
}
STATES = 1000


def _curve(surf: Surface) -> tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]]:
    """X and Y as NumPy functions of (s, *parameters), for the reference."""
    X, Y = (sp.lambdify([surf.s, *surf.parameters], e, modules="numpy") for e in (surf.X, surf.Y))
    return X, Y


def _reference_distance(
    curve: tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]],
    cx: float,
    cy: float,
    p: list[float],
    lo: float,
    hi: float,
) -> float:
    """The distance from (cx, cy) to the curve on [lo, hi]: a scan of 4,001 points, then Brent's
    bounded minimiser of the squared distance around the nearest sample."""
    X, Y = curve
    grid = np.linspace(lo, hi, 4001)
    d2 = (cx - X(grid, *p)) ** 2 + (cy - Y(grid, *p)) ** 2
    i = int(np.argmin(d2))
    left, right = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(
        lambda t: (cx - X(t, *p)) ** 2 + (cy - Y(t, *p)) ** 2,
        bounds=(left, right),
        method="bounded",
        options={"xatol": 1e-14, "maxiter": 500},
    )
    return math.sqrt(min(float(res.fun), float(d2[i])))


def _centres(surf: Surface, p: list[float], radius: float, span: tuple[float, float], rng: np.random.Generator):
    """Centres near the surface: a random foot parameter, then a distance in (0, 2R) along its
    normal, and a tangential jitter."""
    X, Y, X1, Y1 = (surf.numeric(k) for k in ("X", "Y", "X1", "Y1"))
    for _ in range(STATES):
        t = rng.uniform(*span)
        sp_ = math.hypot(X1(t, *p), Y1(t, *p))
        n = (-Y1(t, *p) / sp_, X1(t, *p) / sp_)
        d = rng.uniform(0.0, 2.0 * radius)
        j = rng.normal(scale=0.01)
        yield X(t, *p) + d * n[0] + j * n[1], Y(t, *p) + d * n[1] - j * n[0]


@pytest.mark.parametrize("name", list(SURFACES))
def test_foot_point_against_a_numerical_minimisation_of_the_distance(name: str) -> None:
    surf, p, radius, span = SURFACES[name]
    check_curvature(surf, radius, p, span if surf.domain is None else surf.domain)
    c = contact(surf, x, y, sp.Symbol("R"))
    dist = sp.lambdify([x, y, *surf.parameters], c.distance, modules="numpy")
    curve = _curve(surf)
    rng = np.random.default_rng(32)
    worst = 0.0
    count = 0
    for cx, cy in _centres(surf, p, radius, span, rng):
        if surf.domain is None:
            half = abs(cy - surf.numeric("Y")(cx, *p))
            lo, hi = cx - half - 1e-9, cx + half + 1e-9
        else:
            lo, hi = surf.domain
        ref = _reference_distance(curve, cx, cy, p, lo, hi)
        ours = float(dist(cx, cy, *p))
        worst = max(worst, abs(ours - ref))  # signed: every centre is on the side of the normal
        count += 1
    assert count == STATES
    assert worst <= 1e-12, f"{name}: largest distance error {worst:.3g}"


@pytest.mark.parametrize("name", list(SURFACES))
def test_implicit_derivatives_against_central_differences(name: str) -> None:
    surf, p, radius, span = SURFACES[name]
    c = contact(surf, x, y, sp.Symbol("R"))
    args = [x, y, *surf.parameters]
    grads = sp.lambdify(args, [sp.diff(c.foot, v) for v in args], modules="numpy")
    dgrad = sp.lambdify(args, [sp.diff(c.distance, v) for v in (x, y)], modules="numpy")
    normal = sp.lambdify(args, list(c.normal), modules="numpy")
    rng = np.random.default_rng(7)
    for cx, cy in list(_centres(surf, p, radius, span, rng))[:40]:
        z = np.array([cx, cy, *p])
        exact = np.array(grads(*z), dtype=float)
        fd = np.empty_like(exact)
        for k in range(z.size):
            e = np.zeros_like(z)
            e[k] = 1e-6
            up, down = z + e, z - e
            fd[k] = (
                nearest_parameter(surf, up[0], up[1], up[2:]) - nearest_parameter(surf, down[0], down[1], down[2:])
            ) / 2e-6
        np.testing.assert_allclose(exact, fd, rtol=1e-6, atol=1e-7)
        # the envelope theorem: the gradient of the distance is the unit normal at the foot point
        np.testing.assert_allclose(np.array(dgrad(*z), dtype=float), np.array(normal(*z), dtype=float), atol=1e-12)


@pytest.mark.parametrize("slope", [0.1, 0.5, 1.14, 3.0])
def test_vertical_offset_overlap_on_a_straight_line(slope: float) -> None:
    """A disk whose centre is R vertically above a line of slope m overlaps it by
    R (1 - 1/sqrt(1 + m^2)) (the line's distance from the centre is R cos(atan m))."""
    m = sp.Symbol("m", real=True)
    line = graph("line", m * s, s, [m])
    R = 0.1
    c = contact(line, x, y, sp.Rational(1, 10))
    h = sp.lambdify([x, y, m], c.h, modules="numpy")
    for x0 in (-0.7, 0.0, 0.4):
        assert float(h(x0, slope * x0 + R, slope)) == pytest.approx(
            R * (1.0 - 1.0 / math.sqrt(1.0 + slope**2)), abs=1e-14
        )


def test_overlap_of_the_vertical_offset_model_at_the_fig5_orbit() -> None:
    """At |x| = 0.57 on y = x^2 (slope 1.14) the vertical-offset disk of radius 0.1 overlaps the
    parabola by about a third of its radius (issue 32)."""
    surf, _p, radius, _ = SURFACES["parabola"]
    c = contact(surf, x, y, radius)
    h = sp.lambdify([x, y, kappa], c.h, modules="numpy")
    overlap = float(h(0.57, 0.57**2 + radius, 1.0)) / radius
    assert 0.3 < overlap < 0.4


def test_the_curvature_limit_is_refused_with_the_point_named() -> None:
    surf, p, _, span = SURFACES["parabola"]
    check_curvature(surf, 0.49, p, span)  # radius of curvature 1/(2 kappa) = 0.5 at the vertex
    with pytest.raises(ModelError, match=r"two points: the radius of curvature at s = 0 \(x = 0, y = 0\) is 0\.5"):
        check_curvature(surf, 0.6, p, span)
    bowl, q, _, _ = SURFACES["circular_bowl"]
    with pytest.raises(ModelError, match="radius of curvature .* is 1$"):
        check_curvature(bowl, 1.2, q, bowl.domain)  # type: ignore[arg-type]
    waves, r, _, wspan = SURFACES["sinusoidal_floor"]
    check_curvature(waves, 1.0, r, wspan)  # smallest radius of curvature 1/(A w^2) = 1.11
    with pytest.raises(ModelError, match="touches its concave side"):
        check_curvature(waves, 1.2, r, wspan)


def test_a_foot_point_of_bad_input_is_nan() -> None:
    surf, p, _, _ = SURFACES["parabola"]
    assert math.isnan(nearest_parameter(surf, math.nan, 0.0, p))
    assert math.isnan(nearest_parameter(surf, 0.0, math.inf, p))
    assert nearest_parameter(surf, 0.3, 0.09, p) == 0.3  # on the curve: its own foot point


def test_the_nearest_point_of_a_parametric_curve_can_be_an_end_of_its_domain() -> None:
    bowl, q, _, _ = SURFACES["circular_bowl"]
    assert nearest_parameter(bowl, 5.0, 0.2, q) == pytest.approx(math.pi / 2)  # beyond the bowl's rim
    assert nearest_parameter(bowl, -5.0, 0.2, q) == pytest.approx(-math.pi / 2)


def test_an_exact_foot_point_is_returned_as_it_is() -> None:
    """Above the vertex, below the evolute's cusp (y < 1/(2 kappa)): the foot point is the vertex,
    which the scan samples exactly."""
    surf, p, _, _ = SURFACES["parabola"]
    assert nearest_parameter(surf, 0.0, 0.3, p) == 0.0
    # above the cusp the vertex is the farthest point nearby: two foot points, s = ±sqrt((2 kappa y - 1) / (2 kappa^2))
    assert abs(nearest_parameter(surf, 0.0, 1.0, p)) == pytest.approx(math.sqrt(0.5), rel=1e-12)


def test_the_foot_function_evaluates_arrays_and_refuses_a_wrong_argument() -> None:
    surf, _p, radius, _ = SURFACES["parabola"]
    c = contact(surf, x, y, radius)
    h = sp.lambdify([x, y, kappa], c.h, modules="numpy")
    xs, ys = np.array([0.1, 0.3, -0.5]), np.array([0.2, 0.3, 0.4])
    np.testing.assert_allclose(
        h(xs, ys, 1.0), [h(float(a), float(b), 1.0) for a, b in zip(xs, ys, strict=True)], rtol=0, atol=0
    )
    with pytest.raises(ArgumentIndexError):
        c.foot.fdiff(4)


def test_bad_surfaces_and_bad_centres() -> None:
    with pytest.raises(ModelError, match="must be a finite interval lo < hi"):
        parametric("bowl", sp.sin(s), -sp.cos(s), s, (1.0, -1.0))
    root = graph("root", sp.sqrt(s), s)
    assert math.isnan(nearest_parameter(root, -2.0, 0.5))  # sqrt of a negative abscissa in the scan
    assert math.isnan(nearest_parameter(root, "x", 0.5))  # type: ignore[arg-type]
    with pytest.raises(ModelError, match="curvature is not finite at s = -1"):
        check_curvature(root, 0.1, [], (-1.0, 1.0))
    steep = graph("steep", A * s**2, s, [A])
    assert math.isnan(nearest_parameter(steep, 1e10, 0.0, [1e300]))  # the squared distance overflows to inf
    with pytest.raises(ModelError, match="curvature is not finite at s = -1: a cusp"):
        check_curvature(steep, 0.1, [1e308], (-1.0, 1.0))  # A**2 overflows
    with pytest.raises(ModelError, match="not finite at s = -1"):
        check_curvature(steep, 0.1, [math.inf], (-1.0, 1.0))  # inf * 0 = nan in the curvature


def test_the_foot_function_takes_an_array_of_parameters_with_a_scalar_centre() -> None:
    surf, _p, radius, _ = SURFACES["parabola"]
    foot = sp.lambdify([x, y, kappa], contact(surf, x, y, radius).foot, modules="numpy")
    np.testing.assert_array_equal(foot(0.3, 0.5, np.array([1.0, 2.0])), [foot(0.3, 0.5, 1.0), foot(0.3, 0.5, 2.0)])

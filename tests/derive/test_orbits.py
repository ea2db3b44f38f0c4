"""derive.stability's orbit analysis: symbolic fixed points, damped Newton, families, conserved quantities.

Every result is compared with something computed another way: closed-form fixed
points of the Hénon map, multipliers that a coordinate change must leave
unchanged, and the paper-1 limit cycle against SciPy event integration of the raw
ODE with the generic impulse solve of verify.reference.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import derive
from derive.stability import (
    AnalysisError,
    ConservedQuantity,
    MapFailure,
    NoFixedPointError,
    cyclic_coordinates,
    find_periodic_orbit,
    fixed_points,
    linearise,
    orbit_from_trajectory,
    perturbation_test,
    poincare_step,
    release,
    simulate,
)

A_H, B_H = 1.4, 0.3  # the Hénon map's classical parameters


def henon(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.array([1 - A_H * x[0] ** 2 + x[1], B_H * x[0]]), np.array([[-2 * A_H * x[0], 1.0], [B_H, 0.0]])


def test_henon_fixed_point_matches_closed_form() -> None:
    xs = (-(1 - B_H) + np.sqrt((1 - B_H) ** 2 + 4 * A_H)) / (2 * A_H)
    orbit = find_periodic_orbit(henon, [0.5, 0.2], 1)
    assert np.allclose(orbit.points[0], [xs, B_H * xs], atol=1e-12)
    assert orbit.family_dimension == 0 and orbit.verdict == "unstable"
    assert np.isclose(np.prod(orbit.multipliers).real, -B_H)  # det DP = -b everywhere


def test_henon_period_two_matches_symbolic_solve() -> None:
    x, y = sp.symbols("x y", real=True)
    a, b = sp.Rational(7, 5), sp.Rational(3, 10)
    step = sp.Matrix([1 - a * x**2 + y, b * x])
    fam = fixed_points(step, [x, y], 2)
    assert fam.dimension == 0
    points = sorted(float(sp.N(sol[x])) for sol in fam.solutions if all(v.is_real for v in sol.values()))
    # Period-two points are the fixed points of P^2 that are not fixed points of P.
    fixed = sorted(float(sp.N(sol[x])) for sol in fixed_points(step, [x, y], 1).solutions)
    two = [p for p in points if min(abs(p - f) for f in fixed) > 1e-9]
    orbit = find_periodic_orbit(henon, [two[0] + 0.01, B_H * two[1] - 0.01], 2)
    assert sorted(orbit.points[:, 0]) == pytest.approx(two, abs=1e-10)
    a_sym, cp = linearise(sp.Matrix([1 - a * x**2 + y, b * x]), [x, y], {x: 0, y: 0})
    assert a_sym == sp.Matrix([[0, 1], [b, 0]]) and sp.expand(cp - (sp.Symbol("z") ** 2 - b)) == 0


def _conjugated() -> tuple:
    """P(u, v, e) = (e + (u - e)/2 + v^2/10, 3v/10, e) in coordinates y = phi(x), with H = e o phi^-1.

    Fixed points (e, 0, e): a one-parameter family across the levels of H, multipliers
    1/2, 3/10 on the level and 1 along it; a coordinate change must leave them unchanged.
    """

    def phi(x: np.ndarray) -> np.ndarray:
        return np.array([x[0] + 0.3 * x[2] ** 2, x[1] + 0.2 * x[0], x[2] + 0.1 * x[1] ** 3])

    def phi_inv(y: np.ndarray) -> np.ndarray:
        # Solve phi(x) = y by Newton (phi is a near-identity diffeomorphism here).
        x = y.copy()
        for _ in range(60):
            x = x - np.linalg.solve(dphi(x), phi(x) - y)
        return x

    def dphi(x: np.ndarray) -> np.ndarray:
        return np.array([[1.0, 0.0, 0.6 * x[2]], [0.2, 1.0, 0.0], [0.0, 0.3 * x[1] ** 2, 1.0]])

    def base(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u, v, e = x
        return np.array([e + 0.5 * (u - e) + 0.1 * v**2, 0.3 * v, e]), np.array(
            [[0.5, 0.2 * v, 0.5], [0.0, 0.3, 0.0], [0.0, 0.0, 1.0]]
        )

    def step(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = phi_inv(y)
        fx, jx = base(x)
        return phi(fx), dphi(fx) @ jx @ np.linalg.inv(dphi(x))

    energy = ConservedQuantity("energy", lambda y: float(phi_inv(y)[2]), lambda y: np.linalg.inv(dphi(phi_inv(y)))[2])
    return step, energy, phi


def test_conserved_quantity_is_split_off_and_invariant_under_coordinates() -> None:
    step, energy, phi = _conjugated()
    guess = phi(np.array([0.9, 0.1, 0.7]))
    orbit = find_periodic_orbit(step, guess, 1, [energy])
    assert energy.value(orbit.points[0]) == pytest.approx(0.7, abs=1e-10)  # the guess's level is kept
    assert sorted(abs(orbit.level_multipliers)) == pytest.approx([0.3, 0.5], abs=1e-9)
    name, quotient, drift = orbit.conserved[0]
    assert name == "energy" and quotient == pytest.approx(1.0, abs=1e-9) and drift < 1e-9
    assert orbit.family_dimension == 1 and orbit.level_family_dimension == 0
    assert orbit.verdict == "exponentially stable on its level set"
    assert perturbation_test(step, orbit, conserved=[energy]) == "converges"


def test_circle_of_fixed_points_is_reported_as_a_family() -> None:
    # x -> R(2 pi |x|) x: the unit circle is a circle of fixed points; |x| is conserved.
    def step(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = float(np.hypot(*x))
        w = 2 * np.pi * r
        c, s = np.cos(w), np.sin(w)
        rot = np.array([[c, -s], [s, c]])
        drot = 2 * np.pi * np.array([[-s, -c], [c, -s]])
        return rot @ x, rot + np.outer(drot @ x, x / r)

    radius = ConservedQuantity("radius", lambda x: float(np.hypot(*x)), lambda x: x / float(np.hypot(*x)))
    orbit = find_periodic_orbit(step, [np.cos(0.3), np.sin(0.3)], 1, [radius])
    assert orbit.family_dimension == 1 and orbit.level_family_dimension == 1  # the family is the level set
    assert "not exponentially stable" in orbit.verdict
    # Off the unit circle the guess's level holds no fixed point at all: said so, with the residual.
    with pytest.raises(NoFixedPointError, match="stalled at residual"):
        find_periodic_orbit(step, [1.0 + 1e-3, 2e-3], 1, [radius])


def test_no_fixed_point_names_the_residual() -> None:
    with pytest.raises(NoFixedPointError, match=r"residual 1 "):
        find_periodic_orbit(lambda x: (x + 1.0, np.eye(x.size)), [0.0, 0.0])
    with pytest.raises(AnalysisError, match="non-finite"):
        find_periodic_orbit(henon, [np.nan, 0.0])
    with pytest.raises(AnalysisError, match="positive number"):
        find_periodic_orbit(henon, [0.0, 0.0], 0)


def test_divergence_is_reported_not_nan() -> None:
    tr = simulate(lambda x: (2.0 * x, 2.0 * np.eye(x.size)), [1.0], 200)
    assert tr.status.startswith("diverges") and "left every bound" in tr.status and np.all(np.isfinite(tr.states))

    def failing(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if x[0] > 3:
            raise MapFailure("never reaches a guard")
        return x + 1.0, np.eye(1)

    tr = simulate(failing, [0.0], 10)
    assert tr.status == "diverges: step 5: never reaches a guard"
    with pytest.raises(NoFixedPointError, match="did not settle"):
        orbit_from_trajectory(failing, tr)


def test_cyclic_coordinates_and_release_errors() -> None:
    disk = derive.load_builtin("disk_on_parabola_vertical")
    assert cyclic_coordinates(disk) == ["theta"]
    assert cyclic_coordinates(derive.load_builtin("wedge_billiard")) == []
    rp = poincare_step(disk)
    assert rp.names == ["x", "x_dot", "y_dot", "theta_dot"] and rp.dropped == ["theta"]
    with pytest.raises(AnalysisError, match="needs 3 coordinates"):
        release(disk, rp, [0.3, 1.0])
    with pytest.raises(AnalysisError, match=r"beyond guard 'surface' \(h = 5.19 > 0\)"):
        release(disk, rp, [0.3, -5.0, 0.0])  # below the parabola


@functools.cache
def _raw_bounce(disk: derive.ImpactModel) -> Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    from verify.reference import raw_bounce

    return raw_bounce(disk, "surface")


def _raw_two_bounces(disk: derive.ImpactModel, s: np.ndarray) -> np.ndarray:
    """Two bounces of the disk on the parabola by SciPy event integration and the generic impulse solve."""
    p = dict(zip([q.name for q in disk.parameters], disk.parameter_values, strict=True))
    bounce = _raw_bounce(disk)
    q, qd = np.array([s[0], p["kappa"] * s[0] ** 2 + p["R"], 0.0]), s[1:]  # on y = kappa x^2 + R
    for _ in range(2):
        q, qd = bounce(q, qd)
    return np.array([q[0], *qd])


def test_limit_cycle_against_raw_integration() -> None:
    from verify.paper1.limit_cycle import analyse

    lc = analyse(bounces=3000, geometry="vertical")
    disk = derive.load_builtin("disk_on_parabola_vertical")
    s = lc.state
    assert np.max(np.abs(_raw_two_bounces(disk, s) - s)) < 1e-8  # a period-two orbit of the raw system
    # Monodromy by central differences of the raw map: its spectrum matches the generated Jacobian's.
    h = 1e-6
    jac = np.column_stack(
        [(_raw_two_bounces(disk, s + h * e) - _raw_two_bounces(disk, s - h * e)) / (2 * h) for e in np.eye(4)]
    )
    assert np.max(np.abs(jac - lc.orbit.monodromy)) < 1e-5
    assert lc.orbit.spectral_radius_on_level == pytest.approx(0.988658, abs=1e-6)
    assert lc.energy_multiplier == pytest.approx(1.0, abs=1e-9)
    assert lc.perturbed == "converges"


def test_general_wedge_orbit_found_by_newton_is_the_perpendicular_one() -> None:
    """At theta = 30 deg Newton from a perturbed guess lands on the symmetric orbit: velocity along the
    edge normal and r = s^2 cos(theta)/g on the guess's energy level, elliptic (multipliers on |z| = 1)."""
    th = np.radians(30.0)
    disk = derive.load_builtin("wedge_billiard")
    rp = poincare_step(disk, ["left", "right"], parameters=[1.0, th])
    r = np.cos(th)  # s = 1
    guess = np.array([r * np.cos(th) + 0.02, -np.cos(th) + 0.03, np.sin(th) - 0.02])
    orbit = find_periodic_orbit(rp.step, guess, 1, [rp.energy])
    y, vx, vy = orbit.points[0]
    s = float(np.hypot(vx, vy))
    assert np.allclose([vx, vy], s * np.array([-np.cos(th), np.sin(th)]), atol=1e-9)
    assert y == pytest.approx(s * s * np.cos(th) ** 2, abs=1e-9)  # y = r cos(theta), r = s^2 cos(theta)/g
    assert orbit.family_dimension == 1 and orbit.level_family_dimension == 0
    assert np.allclose(np.abs(orbit.level_multipliers), 1.0, atol=1e-9)
    assert "unit circle" in orbit.verdict


@pytest.mark.skipif(__import__("impactgen.runtime.cbuild").runtime.cbuild.compiler() is None, reason="no C compiler")
def test_orbit_on_generated_c_matches_the_symbolic_map(tmp_path: Path) -> None:
    """The same analysis on the compiled generated code (another backend) finds the same orbit and multipliers."""
    from impactgen.runtime import codegen
    from impactgen.runtime.cbuild import CLibrary, build
    from impactgen.runtime.cbuild import poincare_step as c_step

    disk = derive.load_builtin("disk_on_parabola_vertical")
    rp = poincare_step(disk)
    codegen.write_atomic(codegen.render(disk), tmp_path / "g")
    build(tmp_path / "g")
    step = c_step(CLibrary(tmp_path / "g"), rp, disk.parameter_values)
    x0 = release(disk, rp, [0.3, 1.0, 0.0])
    for x in (x0, x0 + 0.01):
        (xa, ja), (xb, jb) = rp.step(x), step(x)
        assert np.max(np.abs(xa - xb)) < 1e-12 and np.max(np.abs(ja - jb)) < 1e-9
    orbit_c = orbit_from_trajectory(step, simulate(step, x0, 3000), [rp.energy])
    orbit_py = orbit_from_trajectory(rp.step, simulate(rp.step, x0, 3000), [rp.energy])
    assert orbit_c.period == orbit_py.period == 2
    assert np.max(np.abs(orbit_c.points - orbit_py.points)) < 1e-9
    assert sorted(abs(orbit_c.level_multipliers)) == pytest.approx(sorted(abs(orbit_py.level_multipliers)), abs=1e-9)
    with pytest.raises(MapFailure, match="IMPACTGEN_NO_IMPACT|IMPACTGEN_DOMAIN"):
        step(np.array([0.3, 0.0, -1.0, 0.0]))  # moving into the parabola: no flight to the next impact

"""derive.stability: Jury conditions, regions, controllability; the PI law (13) on the exact billiard."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from derive.stability import check_region, controllability, jury_conditions, stability_region
from tests.examples import examples
from tests.paths import ROOT
from verify.paper2.pi_control import Orbit, simulate
from verify.paper2.wedge_control import PIControl

Z = sp.Symbol("z")


@settings(max_examples=examples(200), deadline=None)
@given(st.lists(st.floats(-2.5, 2.5, allow_nan=False), min_size=1, max_size=4))
def test_jury_matches_numerical_roots(coeffs: list[float]) -> None:
    poly = sp.Poly(Z ** len(coeffs) + sum(sp.Float(c) * Z**i for i, c in enumerate(coeffs)), Z)
    rho = float(np.max(np.abs(np.roots([1.0, *reversed(coeffs)]))))
    if abs(rho - 1.0) < 1e-6:
        return
    conds = jury_conditions(poly)
    assert all(bool(c) for c in conds) == (rho < 1.0)


def test_pi_linearisation_and_exact_region() -> None:
    pi = PIControl()
    g = pi.g
    assert pi.A == sp.Matrix([[1, 2 / g, 2 / g], [-2 * g * pi.k_I, 1 - 2 * pi.k_P, 0], [0, 0, 1 - 2 * pi.k_P]])
    region = pi.region
    assert sp.sympify(region.text) is not None  # parses back
    f_full = sp.lambdify([pi.k_P, pi.k_I], region.condition)
    f_simple = sp.lambdify([pi.k_P, pi.k_I], pi.simple_region)
    for kp in np.linspace(-0.5, 1.5, 81):
        for ki in np.linspace(-0.5, 1.0, 61):
            assert bool(f_full(kp, ki)) == bool(f_simple(kp, ki))
    checked, bad = check_region(
        pi.A, region.condition, [pi.k_P, pi.k_I], [np.linspace(-0.5, 1.5, 21), np.linspace(-0.5, 1.0, 16)], {g: 1.0}
    )
    assert checked > 300 and bad == 0


@pytest.mark.parametrize(
    "k_p, k_i, expected",
    [
        (0.5, 0.1, "converges"),
        (0.8, 0.3, "converges"),
        (0.2, 0.3, "diverges"),
        (0.5, 0.3, "diverges"),
        (1.2, 0.1, "diverges"),
        (0.5, -0.05, "diverges"),
    ],
)
def test_exact_billiard_follows_the_derived_region(k_p: float, k_i: float, expected: str) -> None:
    """Inside the derived region the exact moving-edge billiard converges; outside it says 'diverges' (never NaN)."""
    assert simulate(k_p, k_i, Orbit()) == expected


def test_controllability_rank_drop() -> None:
    a_sym = sp.Symbol("a", real=True)
    a = sp.Matrix([[1, a_sym], [0, 1]])
    b = sp.Matrix([0, 1])
    rank, drop = controllability(a, b)
    assert rank == 2 and sp.simplify(drop[0].xreplace({a_sym: 0})) == 0
    rank0, _ = controllability(a.xreplace({a_sym: 0}), b)
    assert rank0 == 1


def test_square_billiard_family_is_unstable() -> None:
    """Paper 2 §III: B~ has the double eigenvalue -1 with one eigenvector (a Jordan block)."""
    b = sp.Matrix([[-1, 1, -1], [0, 0, 1], [0, 1, 0]])
    region = stability_region(b)
    assert region.condition == sp.false
    assert len((b + sp.eye(3)).nullspace()) == 1


def test_general_wedge_symmetric_orbit() -> None:
    """(d): elliptic below 45 deg, parabolic at 45 deg, hyperbolic above; multiplier 1 is the energy."""
    from verify.paper2.general_wedge import classify, multipliers

    for deg, kind in [(20, "elliptic"), (40, "elliptic"), (45, "parabolic"), (50, "hyperbolic"), (70, "hyperbolic")]:
        mult, trace = multipliers(np.radians(deg))
        assert classify(trace) == kind
        assert np.min(np.abs(mult - 1.0)) < 1e-9  # the energy direction
        others = sorted(mult, key=lambda m: abs(m - 1.0))[1:]
        assert abs(abs(others[0] * others[1]) - 1.0) < 1e-9  # a reciprocal pair


def test_pi_basin_estimate() -> None:
    """The basin estimate: small perturbations always recover inside the region, never outside it."""
    from verify.paper2.pi_control import basin

    inside = basin(0.5, 0.1, Orbit(), sizes=(0.05,), seeds=10)
    outside = basin(0.2, 0.3, Orbit(), sizes=(0.05, 0.4), seeds=10)
    assert inside == {0.05: 1.0} and outside == {0.05: 0.0, 0.4: 0.0}


@settings(max_examples=examples(60), deadline=None)
@given(
    st.lists(st.tuples(st.integers(-3, 3), st.integers(-3, 3), st.integers(-4, 4)), min_size=1, max_size=5),
    st.lists(st.tuples(st.integers(-2, 2), st.integers(-2, 2), st.integers(-3, 3)), min_size=0, max_size=2),
)
def test_simplify_region_is_equivalent(
    linear: list[tuple[int, int, int]], products: list[tuple[int, int, int]]
) -> None:
    """simplify_region returns the same open set as its input (random linear and product-of-linear conditions)."""
    from derive.stability import simplify_region

    x, y = sp.symbols("x y", real=True)
    conds = [a * x + b * y + c > 0 for a, b, c in linear if (a, b) != (0, 0)]
    conds += [(a * x + b * y + c) * (a * x + b * y + c + 1) < 0 for a, b, c in products if (a, b) != (0, 0)]
    if not conds:
        return
    original = sp.And(*conds)
    simple = simplify_region(original, [x, y])
    f_o, f_s = sp.lambdify([x, y], original), sp.lambdify([x, y], simple)
    margin = sp.lambdify([x, y], [c.lhs - c.rhs for c in conds])
    rng = np.random.default_rng(len(linear) * 7 + len(products))
    for px, py in rng.uniform(-6, 6, size=(300, 2)):
        if min(abs(float(m)) for m in margin(px, py)) < 1e-6:
            continue  # on a boundary
        assert bool(f_o(px, py)) == bool(f_s(px, py)), (original, simple, px, py)


def test_pi_region_simplifies_to_the_minimal_description() -> None:
    pi = PIControl()
    assert pi.simple_region == sp.And(pi.k_I > 0, pi.k_P < 1, pi.k_I < pi.k_P / 2)


def test_committed_region_figure_is_current() -> None:
    """The matplotlib figure of the PI region, byte for byte (make check-generated checks it too)."""

    from verify.paper2.figures import GID_DERIVED, GID_PAPER, pi_region_figures

    committed = ROOT / "generated" / "figures"
    fresh = pi_region_figures()
    for name, data in fresh.items():
        assert (committed / name).read_bytes() == data, "stale figure: run 'make regen'"
    svg = fresh["pi_region.svg"].decode()
    assert f'id="{GID_DERIVED}"' in svg and f'id="{GID_PAPER}"' in svg


def test_gain_intervals_match_known_roots() -> None:
    from derive.stability import gain_intervals

    e = sp.Symbol("e", positive=True)
    # (e - 1)(e - 3) > 0 and e < 5: (0, 1) and (3, 5); a float coefficient keeps it numerical.
    cond = sp.And(sp.Float(1.0) * (e - 1) * (e - 3) > 0, e < 5)
    got = gain_intervals(cond, e)
    assert len(got) == 2 and got[0] == pytest.approx((0.0, 1.0)) and got[1] == pytest.approx((3.0, 5.0))


def test_exact_billiard_linearisation_matches_finite_differences() -> None:
    """Law (15) on the exact billiard: derive's Poincaré Jacobians against central differences of the
    independent simulator, and the memory closed loop's interval against eigenvalues and exact runs."""
    from derive.stability import closed_loop_with_memory, gain_intervals
    from verify.paper2.energy_control import exact, exact_linearisation, fd_linearisation
    from verify.paper2.wedge_control import EnergyPreserving

    vn, vr, energy = np.sqrt(11.0), -1.7, 5.5
    a, b_prev, b_next = exact_linearisation(energy, vn, vr)
    assert np.max(np.abs(np.hstack([a, b_prev, b_next]) - fd_linearisation(energy, vn, vr))) < 1e-7
    ep = EnergyPreserving()
    acl = closed_loop_with_memory(a, b_prev, b_next, ep.gain(-1))
    ((lo, hi),) = gain_intervals(stability_region(acl).condition, ep.epsilon)
    assert lo == 0.0 and 0.2 < hi < 0.25
    f = sp.lambdify([ep.epsilon], acl)
    for eps in (0.5 * hi, 0.95 * hi, 1.05 * hi):
        rho = np.max(np.abs(np.linalg.eigvals(np.asarray(f(eps), dtype=float))))
        assert (rho < 1) == (eps < hi)
    assert exact(vn + 0.05, vr + 0.05, energy, 0.19, vr) == "converges"
    assert exact(vn + 0.05, vr + 0.05, energy, 0.25, vr) == "diverges"


def test_region_helpers_leave_what_they_cannot_handle() -> None:
    from derive.stability import AnalysisError, gain_intervals, simplify_region

    x, y, c = sp.symbols("x y c", real=True)
    cond = sp.And(x > 0, x < 1, x**2 + y**2 < 4, c * x + y > 0, y >= 0)
    out = simplify_region(cond, [x, y])
    assert {x**2 + y**2 < 4, c * x + y > 0, y >= 0} <= set(out.args)  # kept as they are
    with pytest.raises(AnalysisError, match="polynomial inequalities in x alone"):
        gain_intervals(sp.And(x > 0, sp.sqrt(x) < 2), x)
    with pytest.raises(AnalysisError, match="alone"):
        gain_intervals(sp.And(x > 0, c * x < 2), x)

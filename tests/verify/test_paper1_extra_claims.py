"""The extra paper-1 claims (verify.paper1.paper1_extra_claims): verdicts and key evidence."""

from __future__ import annotations

import json
import math

import pytest

from verify.claims import VERDICTS, Claim
from verify.paper1.paper1_extra_claims import claims

EXPECTED = {
    "paper1.sec5.py_rate_terms": "confirmed-symbolic",
    "paper1.fig3.controllability_map": "confirmed-numeric",
    "paper1.fig3.features": "confirmed-numeric",
    "paper1.sec6.slippery_no_stable_orbits": "confirmed-numeric",
}


@pytest.fixture(scope="module")
def by_id() -> dict[str, Claim]:
    return {c.id: c for c in claims()}


def test_ids_and_verdicts(by_id: dict[str, Claim]) -> None:
    assert {k: c.verdict for k, c in by_id.items()} == EXPECTED
    for c in by_id.values():
        assert c.verdict in VERDICTS
        assert c.paper == "paper1"
        assert c.judged["reading"]
        assert set(c.judged) <= {"reading", "order", "range", "direction"}


def test_py_rate_terms(by_id: dict[str, Claim]) -> None:
    c = by_id["paper1.sec5.py_rate_terms"]
    assert c.derived == (
        "p_y+ = m*(u_dot*x + v_dot + sqrt((I*(R*theta_dot + x_dot)**2 + (I + R**2*m)*(u_dot*x + v_dot - y_dot)**2)"
        "/(I + R**2*m)))"
    )
    assert "(no)" not in c.evidence
    assert "it is 2*m" in c.evidence
    assert c.extra["coef_u_dot"].endswith("+ m*x")


def test_controllability_map_reads_the_committed_reproduction(by_id: dict[str, Claim]) -> None:
    c = by_id["paper1.fig3.controllability_map"]
    rng = json.loads(c.judged["range"])
    assert rng["theta_f"] == [0.0, 2 * math.pi, 100]
    assert rng["T"] == [0.1, 1.5, 40]
    assert rng["table_angle_guess"] == [-math.pi / 2, math.pi / 2]
    counts = c.extra["counts"]
    assert sum(counts.values()) == 4000
    # the evidence's numbers are the committed table's (tests/verify/test_reproduce.py re-simulates it)
    solved = 4000 - counts.get("-1", 0)
    assert f"{solved} points solved" in c.evidence
    assert f"{solved}/{solved} confirmed" in c.evidence


def test_features_spiral_depends_on_the_radius(by_id: dict[str, Claim]) -> None:
    c = by_id["paper1.fig3.features"]
    scan = c.extra["spiral_scan"]  # keyed "k,R": I = k m R^2, the product of the radii and the inertias
    assert {"0.5,0.1", "0.5,0.05", "0.5,0.03", "1.0,0.01", "0.4,0.02"} <= set(scan) and len(scan) == 33
    # one bounce reaches at most x_bound / min |x_f / theta_f|, proportional to 1/R
    assert scan["0.5,0.1"]["theta_bound"] == pytest.approx(1.85, abs=0.01)
    assert scan["0.5,0.03"]["theta_bound"] == pytest.approx(scan["0.5,0.1"]["theta_bound"] / 0.3, rel=1e-3)
    assert not scan["0.5,0.1"]["one_bounce_beyond_pi"]  # beyond the bound
    assert scan["0.5,0.03"]["one_bounce_beyond_pi"] and scan["0.5,0.03"]["columns_two_below_one"] > 0
    # the verdict says the range searched and where the spiral was found (verify/rules.py rule 12)
    assert "of R in [0.01, 0.1] (11 radii)" in c.evidence and "for R in [0.02, 0.04] at I = 0.5 m R^2" in c.evidence
    assert "only at" not in c.evidence


def test_features_zero_bounce(by_id: dict[str, Claim]) -> None:
    c = by_id["paper1.fig3.features"]
    z = c.extra["zero_bounce"]
    assert z["quartic_theta_max"] == pytest.approx((1e-2 / 50) ** 0.25, abs=1e-6)
    assert z["quartic_T_max"] == pytest.approx(math.sqrt(2 * (1e-2) ** 0.25 / 9.81), abs=1e-6)
    assert z["quadratic_theta_max"] == pytest.approx(math.sqrt(1e-2 / 50), abs=1e-6)
    assert (z["quartic_grid_points"], z["quartic_grid_T_rows"], z["quartic_grid_theta_cols"]) == (10, 5, 2)
    assert z["quadratic_grid_points"] == 2
    assert z["quartic_grid_points_near_2pi"] == z["quadratic_grid_points_near_2pi"] == 0
    assert z["quartic_grid_points_identified"] == 20 and z["quadratic_grid_points_identified"] == 4


def test_slippery_no_stable_orbits(by_id: dict[str, Claim]) -> None:
    c = by_id["paper1.sec6.slippery_no_stable_orbits"]
    a = c.extra["slippery"]
    assert a["parabola_states"] == 200
    assert a["parabola_det_worst"] < 1e-12
    assert a["table_raw_det_median"] > 1e-2  # the raw determinant is not 1 for a moving guard ...
    assert a["table_weighted_worst"] < 1e-6  # ... but the flux-weighted one is
    for name in ("parabola_orbit_product", "table_top_product", "table_bottom_product"):
        assert a[name] == pytest.approx(1.0, abs=1e-6)
    for name in ("table_top_moduli", "table_bottom_moduli"):
        assert max(a[name]) > 1.0
    assert a["parabola_orbit_defect"] < 1e-12 and a["table_top_defect"] < 1e-9
    assert a["table_law"] == "2*v_dot - y_dot"


def test_the_determinant_proof_is_exact_and_discriminates() -> None:
    """paper1.sec6.not_volume_preserving proves det = 0 by reduction modulo sqrt(rho)**2 - rho and
    sin**2 + cos**2 - 1 (verify.paper1.paper1_claims._det_vanishes); it must also say no where the
    determinant is not zero, and agree with SymPy's simplify where that is cheap."""
    import sympy as sp

    from verify.paper1.paper1_claims import _det_vanishes

    u, x, y = sp.symbols("u x y", real=True)
    root = sp.sqrt(x**2 + y**2 + 1)
    singular = sp.Matrix([[sp.sin(u) ** 2, root], [1 - sp.cos(u) ** 2, (x**2 + y**2 + 1) / root]])
    regular = sp.Matrix([[sp.sin(u), root], [sp.cos(u), 1]])
    assert sp.simplify(singular.det()) == 0 and _det_vanishes(singular, u)
    assert sp.simplify(regular.det()) != 0 and not _det_vanishes(regular, u)
    assert not _det_vanishes(sp.Matrix([[sp.sin(u) ** 2 + sp.cos(u) ** 2]]), u)
    assert not _det_vanishes(sp.Matrix([[sp.sqrt(x), 0], [0, sp.sqrt(y)]]), u)  # two roots: not decided

"""Paper 2's wedge billiard: the derived maps and the verdicts on the printed equations."""

from __future__ import annotations

import json

import pytest
import sympy as sp

from derive.wedge import WedgeDerivation
from verify import wedge_claims
from verify.claims import VERDICTS

# The verdicts this project has established; a regression that flips one fails here.
EXPECTED = {
    "paper2.eq4.flight_F1": "confirmed-symbolic",
    "paper2.appendix.flight_time_F1": "corrected",
    "paper2.eq4.flight_F2": "confirmed-symbolic",
    "paper2.eq4.F1_condition": "confirmed-numeric",
    "paper2.eq5.impact_rule": "confirmed-symbolic",
    "paper2.eq6.momentum_control": "confirmed-symbolic",
    "paper2.eq7.small_angle_impact": "confirmed-symbolic",
    "paper2.eq8.controlled_map_same_edge": "confirmed-symbolic",
    "paper2.eq9.controlled_map_other_edge": "confirmed-symbolic",
    "paper2.eq9.J_matrix": "confirmed-symbolic",
    "paper2.energy_update": "confirmed-symbolic",
    "paper2.sec3.B_tilde": "confirmed-symbolic",
    "paper2.sec3.B_tilde_eigenvalues": "confirmed-symbolic",
    "paper2.sec3.period_one_family": "confirmed-symbolic",
    "paper2.sec3.period_two_family": "confirmed-symbolic",
    "paper2.eq10.phase": "corrected",
    "paper2.eq11.phase_update": "confirmed-symbolic",
    "paper2.eq12.pi_model": "confirmed-numeric",
    "paper2.eq14.energy_preserving_map": "confirmed-symbolic",
    "paper2.sec2.small_angle_model": "refuted",
}


@pytest.fixture(scope="module")
def claims() -> dict[str, wedge_claims.Claim]:
    return {c.id: c for c in wedge_claims.claims()}


def test_every_verdict(claims: dict[str, wedge_claims.Claim]) -> None:
    assert set(claims) == set(EXPECTED)
    for cid, verdict in EXPECTED.items():
        assert claims[cid].verdict == verdict, f"{cid}: {claims[cid].verdict}: {claims[cid].evidence}"
        assert claims[cid].verdict in VERDICTS
        assert claims[cid].evidence and claims[cid].statement and claims[cid].where


def test_records_are_machine_readable(claims: dict[str, wedge_claims.Claim]) -> None:
    blob = json.dumps([c.as_dict() for c in claims.values()])
    back = json.loads(blob)
    base = ("derived", "evidence", "id", "paper", "statement", "verdict", "where")
    assert {tuple(sorted(set(d) - {"judged"})) for d in back} == {base}  # judged: how the rules were applied


def test_refutations_state_the_correction(claims: dict[str, wedge_claims.Claim]) -> None:
    eq7 = claims["paper2.eq7.small_angle_impact"].evidence
    assert "R cos(mu) mu_dot" in eq7 and "verified symbolically" in eq7 and "and on the left edge" in eq7
    assert "derived V^+ = (" in eq7 and "printed (" in eq7
    for cid in ("paper2.eq8.controlled_map_same_edge", "paper2.eq9.controlled_map_other_edge"):
        ev = claims[cid].evidence
        assert "With mu_dot = 0 it equals the printed map (yes)" in ev and "(verified symbolically)" in ev
    assert "typo for g" in claims["paper2.appendix.flight_time_F1"].evidence
    assert "median" in claims["paper2.sec2.small_angle_model"].evidence


def test_derived_maps_in_paper_variables() -> None:
    w = WedgeDerivation()
    assert w.F1["t_c"] == 2 * w.V_n / w.g
    assert sp.simplify(w.F1["V_r"] - (w.V_r - 2 * w.V_n)) == 0
    a = w.alpha
    assert (
        sp.simplify(
            w.F2["V_n_squared"] - (4 * w.E + 2 * (1 - a**2) / (1 + a**2) ** 2 * (w.V_n - w.V_r) ** 2 - w.V_n**2)
        )
        == 0
    )
    assert w.B_tilde == sp.Matrix([[-1, 1, -1], [0, 0, 1], [0, 1, 0]])
    assert w.B_tilde.eigenvals() == {-1: 2, 1: 1}
    assert sp.simplify(w.momentum_rule[1] - (w.V_n + 2 * w.R * w.mu_dot / a)) == 0

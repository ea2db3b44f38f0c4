"""The verdict rules (verify/rules.py, issue 13): every refuted and corrected verdict records how it was
judged (reading, order, range, direction), and claims that share a formula are judged consistently."""

from __future__ import annotations

import json
import re

import pytest

from verify import report as vr
from verify.claims import JUDGED_KEYS, Claim
from verify.rules import RULES

#: Claims about a printed formula: a refutation or correction states the reading it was judged under.
FORMULA = {
    "paper1.ex1.momentum_map",
    "paper1.sec3.rolling_condition",
    "paper1.remark1.symmetry_breaking",
    "paper2.appendix.flight_time_F1",
    "paper2.eq7.small_angle_impact",
    "paper2.eq8.controlled_map_same_edge",
    "paper2.eq9.controlled_map_other_edge",
    "paper2.eq10.phase",
    "paper2.eq13.stability_region",
    "paper2.sec2.small_angle_model",
}
#: Claims about an approximate model (paper 2's small-angle model, linearisations): the order is stated.
APPROXIMATE = {
    "paper2.eq7.small_angle_impact",
    "paper2.eq8.controlled_map_same_edge",
    "paper2.eq9.controlled_map_other_edge",
    "paper2.sec2.small_angle_model",
    "paper2.eq13.stability_region",
}
#: Claims about a figure or simulation whose parameters the paper leaves open: the scanned range is stated.
UNSTATED_PARAMETERS = {
    "paper1.fig5.stable_limit_cycle",
    "paper1.fig6.spin_direction",
    "paper2.eq15.low_gain_basin",
    "paper2.fig4.simulation",
    "paper2.sec2.small_angle_model",
}
#: Stated conditions "if A then B": checked as stated, the converse separately.
CONDITIONS = {"paper1.remark1.symmetry_breaking"}


@pytest.fixture(scope="module")
def claims() -> dict[str, Claim]:
    return {c.id: c for c in vr.all_claims()}


def _judged(c: Claim) -> dict[str, str]:
    """The claim's judged record (the field, or ``extra["judged"]``), values as text."""
    return {k: str(v) for k, v in c.judged_record.items()}


def _text(c: Claim) -> str:
    return c.evidence + " " + " ".join(_judged(c).values())


def test_rules_text_names_every_rule_and_key() -> None:
    assert RULES.startswith("## ")
    for title in (
        "Strongest reading first",
        "Order of approximation",
        "Parameters the paper does not give",
        "Both directions",
        "Consistency",
        "typical values",
    ):
        assert title in RULES
    for key in ("reading", "order", "range", "direction", "consistency", "typical"):
        assert f"judged.{key}" in RULES and key in JUDGED_KEYS


def test_judged_is_machine_readable(claims: dict[str, Claim]) -> None:
    for c in claims.values():
        assert set(c.judged) <= set(JUDGED_KEYS), c.id
        assert all(isinstance(v, str) and v for v in c.judged.values()), c.id
        d = json.loads(json.dumps(c.as_dict()))
        assert d.get("judged", {}) == json.loads(json.dumps(c.judged_record))
        assert set(c.judged) <= set(d.get("judged", {}))
    with pytest.raises(ValueError):
        Claim("x", "paper1", "w", "s", "refuted", "e", judged={"guess": "no"})


def test_the_classified_claims_exist(claims: dict[str, Claim]) -> None:
    assert FORMULA | APPROXIMATE | UNSTATED_PARAMETERS | CONDITIONS <= set(claims)


@pytest.mark.parametrize("kind", ["refuted", "corrected"])
def test_refuted_and_corrected_follow_the_rules(claims: dict[str, Claim], kind: str) -> None:
    chosen = [c for c in claims.values() if c.verdict == kind]
    assert chosen, f"no {kind} claim left: the table below is stale"
    for c in chosen:
        j = _judged(c)
        assert j, f"{c.id}: a {kind} verdict records how it was judged"
        assert {"reading", "order", "range", "direction"} & set(j), (
            f"{c.id}: names a reading, order, range or direction"
        )
        if c.id in FORMULA:
            assert "reading" in j, f"{c.id}: names the reading"
        if c.id in APPROXIMATE:
            assert "order" in j and "order" in j["order"], f"{c.id}: states the order"
        if c.id in UNSTATED_PARAMETERS:
            assert "range" in j, f"{c.id}: states the scanned range"
        if c.id not in FORMULA | APPROXIMATE | UNSTATED_PARAMETERS | CONDITIONS:
            continue  # a claim added elsewhere: the keys above are what can be checked generically
        text = _text(c)
        if kind == "refuted":
            # the smallest counterexample, and (a refutation) the readings tried or the range scanned
            assert "counterexample" in text.lower() or "fails" in text, c.id
            assert "tried" in j.get("reading", "") or "range" in j, c.id
        else:
            assert "corrected term" in j.get("reading", "") or "typo for" in c.evidence, c.id


def test_sampled_refutations_quote_medians(claims: dict[str, Claim]) -> None:
    sampled = {"paper2.sec2.small_angle_model", "paper2.eq13.stability_region", "paper1.fig6.spin_direction"}
    for cid in sampled:
        c = claims[cid]
        if c.verdict in ("refuted", "corrected"):
            assert "median" in _text(c) and ("worst" in _text(c) or "max" in _text(c)), cid


def test_approximate_model_claims_state_their_order(claims: dict[str, Claim]) -> None:
    """Eqs. (7)-(9) are judged at the small-angle model's first order: the cos(mu) factor is second order."""
    for cid in (
        "paper2.eq7.small_angle_impact",
        "paper2.eq8.controlled_map_same_edge",
        "paper2.eq9.controlled_map_other_edge",
    ):
        c = claims[cid]
        assert c.verdict != "refuted", f"{cid}: a second-order difference does not refute a first-order model"
        assert "second order" in c.judged["order"] or "order 2" in c.judged["order"]
        assert "cos(mu)" in c.judged["reading"]


def test_unstated_parameters_are_scanned(claims: dict[str, Claim]) -> None:
    for cid in UNSTATED_PARAMETERS:
        c = claims[cid]
        assert "range" in c.judged, cid
    fig6 = claims["paper1.fig6.spin_direction"]
    assert "kappa" in fig6.judged["range"] and "R in" in fig6.judged["range"]
    basin = claims["paper2.eq15.low_gain_basin"].as_dict()
    assert "V_r_bar" in basin["judged"]["range"]
    if basin["verdict"] == "refuted":
        assert not basin["holds_for_V_r_bar"], "a refutation needs the claim to fail across the range"
    if basin["holds_for_V_r_bar"] and basin["fails_for_V_r_bar"]:
        assert "only" in basin["evidence"]


def test_conditions_are_checked_as_stated(claims: dict[str, Claim]) -> None:
    for cid in CONDITIONS:
        c = claims[cid]
        d = c.judged["direction"]
        assert "as stated" in d and "converse" in d
        if c.verdict == "refuted":
            assert "counterexample" in d.split("converse")[0], f"{cid}: refuted by its converse only"


def test_claims_sharing_a_formula_agree(claims: dict[str, Claim]) -> None:
    # Rule (7) and the maps built from it: a map called exact for the model needs the rule not refuted.
    eq7 = claims["paper2.eq7.small_angle_impact"]
    for cid in ("paper2.eq8.controlled_map_same_edge", "paper2.eq9.controlled_map_other_edge"):
        assert claims[cid].verdict == eq7.verdict, cid
    if claims["paper2.eq14.energy_preserving_map"].verdict.startswith("confirmed"):
        assert eq7.verdict != "refuted"
        assert "defect" not in claims["paper2.eq14.energy_preserving_map"].evidence
    # The q-for-g reading: the Appendix and eq. (10) judged alike, and eq. (11) built on the corrected (10).
    assert claims["paper2.appendix.flight_time_F1"].verdict == claims["paper2.eq10.phase"].verdict
    assert "g" in claims["paper2.appendix.flight_time_F1"].judged["reading"]
    # The rolling rule and the §V closed forms that use it.
    if claims["paper1.sec5.reset_u0"].verdict.startswith("confirmed"):
        assert claims["paper1.sec3.rolling_condition"].verdict != "refuted"
    # The settled spin: Fig. 5's orbit has theta_dot = 0, so Fig. 6's steady rotation cannot be confirmed there.
    if "theta_dot = 0" in claims["paper1.fig5.stable_limit_cycle"].evidence:
        assert not claims["paper1.fig6.spin_direction"].verdict.startswith("confirmed")
    # Remark 1 and Fig. 1: the disk's jump of J is the converse counterexample, not one to the remark.
    if claims["paper1.fig1.spin_changes"].verdict.startswith("confirmed"):
        assert "converse" in claims["paper1.remark1.symmetry_breaking"].judged["direction"]
    # Every consistency note names claims that exist.
    for c in claims.values():
        for word in re.findall(r"paper[12]\.[A-Za-z0-9_]+\.[A-Za-z0-9_]+", c.judged.get("consistency", "")):
            assert word in claims, f"{c.id}: unknown claim {word}"

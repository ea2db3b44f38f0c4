"""The verification report: every listed claim present with its established verdict, the
committed generated/verification/ report current (its agreement section over the built-in models
and verify.report.EXTRA_MODELS), and the verdict rules (verify/rules.py, issue 13): every refuted
and corrected verdict records how it was judged (reading, order, range, direction), and claims that
share a formula are judged consistently.

One module, so that the claims (verify.report.all_claims, minutes of computation) are computed
once per test run: pytest-xdist's ``--dist loadfile`` keeps a module on one worker."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from impactgen.cli import main
from tests.paths import ROOT
from tests.verify.test_wedge import EXPECTED as PAPER2_DERIVED
from verify import report as vr
from verify.claims import JUDGED_KEYS, KINDS, VERDICTS, Claim
from verify.rules import RULES, violations

#: slow (make test only): the papers' claims, about 90-140 s
pytestmark = pytest.mark.slow

COMMITTED = ROOT / "generated" / "verification"

PAPER1 = {
    "paper1.eq4.elastic_reset": "confirmed-symbolic",
    "paper1.eq5.moving_guard": "confirmed-numeric",
    "paper1.ex1.momentum_map": "corrected",
    "paper1.eq7.momentum_preserved": "confirmed-symbolic",
    "paper1.sec3.rolling_condition": "confirmed-symbolic",
    "paper1.eq9.constrained_reset": "confirmed-symbolic",
    "paper1.remark1.symmetry_breaking": "corrected",
    "paper1.sec5.reset_u0": "confirmed-symbolic",
    "paper1.sec5.rotation_change_of_variables": "confirmed-numeric",
    "paper1.fig1.spin_changes": "confirmed-symbolic",
    "paper1.sec6.not_volume_preserving": "confirmed-symbolic",
    "paper1.fig5.stable_limit_cycle": "confirmed-numeric",
    "paper1.fig6.spin_direction": "refuted",
}
PAPER2_OTHER = {
    "paper2.sec6.mirror_law": "confirmed-symbolic",
    "paper2.eq13.stability_region": "refuted",
    "paper2.eq15.stabilizable_except_Vr0": "confirmed-symbolic",
    "paper2.eq15.low_gain_basin": "refuted",
    "paper2.eq15.stabilizing_epsilon": "confirmed-symbolic",
    "paper2.fig4.simulation": "confirmed-numeric",
    "paper2.sec1.wedge_regimes": "confirmed-numeric",
}
#: Issue 13's added claims (their evidence is asserted in tests/test_paper*_extra_claims*.py).
ISSUE13 = {
    "paper1.sec5.py_rate_terms": "confirmed-symbolic",
    "paper1.fig3.controllability_map": "confirmed-numeric",
    "paper1.fig3.features": "confirmed-numeric",
    "paper1.sec6.slippery_no_stable_orbits": "confirmed-numeric",
    "paper2.appendix.F2_steps": "corrected",
    "paper2.sec3.decoupling": "corrected",
    "paper2.sec3.period_ratio": "corrected",
    "paper2.sec4.equilibrium_range": "confirmed-symbolic",
    "paper2.eq2.flight_depends_on_both_mu": "confirmed-numeric",
    "paper2.sim.vertical_drop": "confirmed-symbolic",
    "paper2.sec4.pi_low_gain": "refuted",
    "paper2.sec4.impact_times_only": "confirmed-symbolic",
    "paper2.sec5.vr_bound": "confirmed-symbolic",
    "paper2.sec5.saturation": "confirmed-symbolic",
    "paper2.sec6.mirror_rate": "corrected",
}
#: Issue 16's built-in vibrating table (its evidence is asserted in tests/derive/test_time.py).
ISSUE16 = {
    "table.period_one.threshold": "confirmed-symbolic",
    "table.period_one.multipliers": "confirmed-numeric",
    "table.period_one.flip": "confirmed-numeric",
    "holmes1982.high_bounce_flip": "confirmed-symbolic",
    # sticking through the contact mode (verify/zoo/table_claims.py; tests/derive/test_contact_orbit.py)
    "table.sticking.superstable": "confirmed-numeric",
    # the walkers (verify/walkers/walker_claims.py; their numbers asserted in tests/verify/test_walkers.py)
    "rimless.impact_law": "confirmed-symbolic",
    "rimless.fixed_point": "confirmed-numeric",
    "goswami1996.first_flip": "not-checkable",
    "garcia1998.gait": "confirmed-numeric",
    "garcia1998.eigenvalues": "refuted",
}
EXPECTED = {**PAPER1, **PAPER2_DERIVED, **PAPER2_OTHER, **ISSUE13, **ISSUE16}


@pytest.fixture(scope="module")
def claims() -> dict[str, Claim]:
    return {c.id: c for c in vr.all_claims()}


def test_every_listed_claim_is_present(claims: dict[str, Claim]) -> None:
    assert set(vr.REQUIRED_IDS) <= set(claims)
    assert set(claims) == set(EXPECTED), "a claim appeared or disappeared; update EXPECTED deliberately"
    assert len(claims) == len(vr.all_claims()), "a claim id appears twice"


def test_every_verdict(claims: dict[str, Claim]) -> None:
    for cid, verdict in EXPECTED.items():
        c = claims[cid]
        assert c.verdict == verdict, f"{cid}: {c.verdict}: {c.evidence}"
        assert c.verdict in VERDICTS and c.statement and c.where and c.evidence
        if verdict in ("corrected", "refuted"):
            assert len(c.evidence) > 80  # the entry states the fix or the counterexample


def test_limit_cycle_record(claims: dict[str, Claim]) -> None:
    c = claims["paper1.fig5.stable_limit_cycle"].as_dict()
    assert c["period"] == 2 and len(c["impact_x"]) == 2
    assert abs(c["impact_x"][0] + c["impact_x"][1]) < 1e-6  # symmetric about the vertex
    for geometry in ("true", "vertical"):  # issue 32: both contact geometries, each named in the evidence
        g = c["geometries"][geometry]
        assert g["period"] == 2 and abs(g["impact_x"][0] + g["impact_x"][1]) < 1e-6
        level = g["level_moduli"]  # on the energy level: the rolling constraint's 0 and a pair inside
        assert len(level) == 3 and level[0] < 1e-9 and max(level) < 1.0
        assert 0 < g["basin"][0] <= g["basin"][1] == 19
    assert 0.0 < c["vertical_overlap_R"] < 1.0
    assert "true contact geometry" in c["evidence"] and "vertical-offset approximation" in c["evidence"]
    assert "quotient multiplier 1.000000000000" in c["evidence"]


# Paper 2's wedge-billiard claims (verify.paper2.wedge_claims; expected verdicts in tests/verify/test_wedge.py).


def test_wedge_records_are_machine_readable(claims: dict[str, Claim]) -> None:
    blob = json.dumps([claims[cid].as_dict() for cid in PAPER2_DERIVED])
    back = json.loads(blob)
    base = ("derived", "evidence", "id", "paper", "statement", "verdict", "where")
    # judged and rules: how the rules were applied (verify/rules.py); every claim declares its kind
    assert {tuple(sorted(set(d) - {"judged", "rules"})) for d in back} == {base}
    assert all(d["rules"]["kind"] for d in back)


def test_wedge_refutations_state_the_correction(claims: dict[str, Claim]) -> None:
    eq7 = claims["paper2.eq7.small_angle_impact"].evidence
    assert "R cos(mu) mu_dot" in eq7 and "verified symbolically" in eq7 and "and on the left edge" in eq7
    assert "derived V^+ = (" in eq7 and "printed (" in eq7
    for cid in ("paper2.eq8.controlled_map_same_edge", "paper2.eq9.controlled_map_other_edge"):
        ev = claims[cid].evidence
        assert "With mu_dot = 0 it equals the printed map (yes)" in ev and "(verified symbolically)" in ev
    assert "typo for g" in claims["paper2.appendix.flight_time_F1"].evidence
    assert "median" in claims["paper2.sec2.small_angle_model"].evidence


def test_paper1_findings_are_stated(claims: dict[str, Claim]) -> None:
    assert "x_dot = -R theta_dot" in claims["paper1.sec3.rolling_condition"].evidence
    assert "eta(xi_Q) = R" in claims["paper1.remark1.symmetry_breaking"].evidence
    assert "iff the constraint forms vanish on the generator" in claims["paper1.remark1.symmetry_breaking"].evidence
    assert (
        "det" not in claims["paper1.sec6.not_volume_preserving"].evidence
        or "-1" in claims["paper1.sec6.not_volume_preserving"].evidence
    )


def test_committed_report_is_current(claims: dict[str, Claim]) -> None:
    """generated/verification/'s claims equal a fresh run exactly (its agreement section:
    tests/verify/test_verify_agreement.py, a module of its own so that the two long runs go to different
    workers)."""
    committed = json.loads((COMMITTED / "report.json").read_text())
    assert committed["claims"] == [c.as_dict() for c in claims.values()], "stale report: run 'impactgen verify'"
    text = (COMMITTED / "REPORT.md").read_text()
    for cid in vr.REQUIRED_IDS:
        assert f"### {cid}" in text


def test_cli_verify_writes_the_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["verify", "wedge_billiard", "--states", "5", "--out", str(tmp_path / "v")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "refuted   paper2.eq13.stability_region" in out and "functions agree" in out
    data = json.loads((tmp_path / "v" / "report.json").read_text())
    assert {"claims", "agreement"} <= set(data)
    assert all(set(a) >= {"model", "function", "backends", "states", "max_rel_error"} for a in data["agreement"])
    assert all(
        set(c) >= {"id", "paper", "where", "statement", "verdict", "evidence", "derived"} for c in data["claims"]
    )
    eps = next(c for c in data["claims"] if c["id"] == "paper2.eq15.stabilizing_epsilon")
    assert eps["epsilon_interval"][0] == 0.0 and 0.16 < eps["epsilon_interval"][1] < 0.17


def test_region_claims_parse_back_in_the_papers_symbols(claims: dict[str, Claim]) -> None:
    import sympy as sp

    region = sp.sympify(claims["paper2.eq13.stability_region"].derived)
    assert {s.name for s in region.free_symbols} == {"k_P", "k_I"}
    k_p, k_i = sp.symbols("k_P k_I")
    assert bool(region.subs({k_p: 0.5, k_i: 0.2})) and not bool(region.subs({k_p: 0.2, k_i: 0.3}))
    eps_region = sp.sympify(claims["paper2.eq15.stabilizing_epsilon"].derived)
    assert {s.name for s in eps_region.free_symbols} == {"epsilon"}
    eps = sp.Symbol("epsilon")
    assert bool(eps_region.subs(eps, 0.1)) and not bool(eps_region.subs(eps, 0.2))


# ------------------------------------------------------------------ the verdict rules (issue 13)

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
    "holmes1982.high_bounce_flip",
    "garcia1998.gait",
    "garcia1998.eigenvalues",
}
#: Claims about a figure or simulation whose parameters the paper leaves open: the scanned range is stated.
UNSTATED_PARAMETERS = {
    "paper1.fig5.stable_limit_cycle",
    "paper1.fig6.spin_direction",
    "paper2.eq15.low_gain_basin",
    "paper2.fig4.simulation",
    "paper2.sec2.small_angle_model",
    "table.period_one.multipliers",
}
#: Stated criteria ("if X then Y", "X is what makes Y"): tested in both directions (verify/rules.py rule 9).
CONDITIONS = {
    "paper1.remark1.symmetry_breaking",
    "paper2.sec3.period_ratio",
    "paper2.sec3.B_tilde_eigenvalues",
    "paper2.sec4.equilibrium_range",
    "paper2.eq4.F1_condition",
}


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
        elif c.criterion is not None and c.criterion.deciding:
            assert c.criterion.deciding in c.evidence, c.id  # corrected with the criterion that decides (rule 9)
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
    basin = claims["paper2.eq15.low_gain_basin"]
    assert "V_r_bar" in basin.judged["range"]
    assert basin.general is not None and basin.general.included  # the paper's own orbit and start (rule 8)
    if basin.verdict == "refuted":
        assert basin.general.holds_at_paper_case is False, "refuted by a counterexample at the paper's own case"
        assert basin.general.holds in basin.evidence  # where it holds, stated


def test_conditions_are_checked_as_stated(claims: dict[str, Claim]) -> None:
    """Rule 9: each criterion is tested both ways, each with a model; a counterexample either way is a
    correction (with the deciding criterion) or a refutation, never a confirmation."""
    for cid in CONDITIONS:
        c = claims[cid]
        k = c.criterion
        assert c.kind == "criterion" and k is not None, cid
        assert k.x_without_y.model and k.y_without_x.model, cid
        if k.x_without_y.counterexample or k.y_without_x.counterexample:
            assert c.verdict in ("corrected", "refuted"), cid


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
    # Remark 1 and Fig. 1: the disk's jump of J (an invariant D) is Remark 1's "Y without X" counterexample.
    if claims["paper1.fig1.spin_changes"].verdict.startswith("confirmed"):
        remark = claims["paper1.remark1.symmetry_breaking"].criterion
        assert remark is not None and remark.y_without_x.counterexample
    # Every consistency note names claims that exist.
    for c in claims.values():
        for word in re.findall(r"paper[12]\.[A-Za-z0-9_]+\.[A-Za-z0-9_]+", c.judged.get("consistency", "")):
            assert word in claims, f"{c.id}: unknown claim {word}"


# ------------------------------------------------------------------ the verdict rules (issue 32 §2)
# Here, beside the module's one computation of the claims: every claim checked against verify/rules.py,
# one case per claim (the rule checks on hand-made records: tests/verify/test_rules.py).

ALL_IDS = sorted(EXPECTED)


@pytest.mark.slow
def test_every_claim_of_the_report_is_judged(claims: dict[str, Claim]) -> None:
    """The rules run on the report's full set of claims, never on none."""
    assert len(claims) == len(EXPECTED) == len(vr.all_claims()) > 0
    assert set(claims) == set(EXPECTED) and set(vr.REQUIRED_IDS) <= set(claims)


@pytest.mark.slow
def test_every_claim_follows_the_rules(claims: dict[str, Claim]) -> None:
    """Every claim of the report against verify/rules.py; the failure lists every claim that breaks a
    rule, by name (one test, not one per claim: the suite's count of slow tests stays low, issue 31)."""
    broken: list[str] = []
    for cid in ALL_IDS:
        c = claims[cid]
        broken += violations(c)
        if c.kind not in KINDS:
            broken.append(f"{cid}: kind {c.kind!r}")
        # the kind's own record (what the rules read: a missing one is a violation above, asserted here too)
        missing = (
            (c.kind == "general" and c.general is None)
            or (c.kind == "criterion" and c.criterion is None)
            or (c.kind == "behaviour" and c.verdict == "refuted" and c.search is None)
        )
        if missing:
            broken.append(f"{cid}: no {c.kind} record")
        d = c.as_dict()
        if "rules" not in d or d["rules"]["kind"] != c.kind:
            broken.append(f"{cid}: report.json has no rules record of its kind")
        if json.loads(json.dumps(d)) != d:
            broken.append(f"{cid}: report.json does not read the record back unchanged")
    assert len(ALL_IDS) == len(claims) > 0
    assert broken == [], "\n".join(broken)


@pytest.mark.slow
def test_the_kinds_are_all_used(claims: dict[str, Claim]) -> None:
    """Each kind has claims, and each record kind is exercised by the report (a rule that reads no record
    checks nothing)."""
    judged = list(claims.values())
    assert {c.kind for c in judged} == set(KINDS)
    assert any(c.search is not None for c in judged)
    assert sum(c.general is not None for c in judged) >= 5
    assert sum(c.criterion is not None for c in judged) >= 4
    assert any(o.family_dimension > 0 for c in judged for o in c.orbits)
    assert sum(len(c.checks) for c in judged) >= 5 and all(k.cases > 0 for c in judged for k in c.checks)

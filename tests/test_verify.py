"""The verification report: every listed claim present with its established verdict, and the
committed generated/verification/ report current (its agreement section over the built-in models
and verify.report.EXTRA_MODELS)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from impactgen.cli import main
from tests.test_wedge import EXPECTED as PAPER2_DERIVED
from verify import report as vr
from verify.agreement_numerical import capped
from verify.claims import VERDICTS

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "generated" / "verification"

PAPER1 = {
    "paper1.eq4.elastic_reset": "confirmed-symbolic",
    "paper1.eq5.moving_guard": "confirmed-numeric",
    "paper1.ex1.momentum_map": "corrected",
    "paper1.eq7.momentum_preserved": "confirmed-symbolic",
    "paper1.sec3.rolling_condition": "confirmed-symbolic",
    "paper1.eq9.constrained_reset": "confirmed-symbolic",
    "paper1.remark1.symmetry_breaking": "confirmed-symbolic",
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
    "paper2.eq15.low_gain_basin": "confirmed-numeric",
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
    "paper2.sec3.period_ratio": "refuted",
    "paper2.sec4.equilibrium_range": "confirmed-symbolic",
    "paper2.eq2.flight_depends_on_both_mu": "confirmed-numeric",
    "paper2.sim.vertical_drop": "confirmed-symbolic",
    "paper2.sec4.pi_low_gain": "refuted",
    "paper2.sec4.impact_times_only": "confirmed-symbolic",
    "paper2.sec5.vr_bound": "confirmed-symbolic",
    "paper2.sec5.saturation": "confirmed-symbolic",
    "paper2.sec6.mirror_rate": "corrected",
}
EXPECTED = {**PAPER1, **PAPER2_DERIVED, **PAPER2_OTHER, **ISSUE13}


@pytest.fixture(scope="module")
def claims() -> dict[str, vr.Claim]:
    return {c.id: c for c in vr.all_claims()}


def test_every_listed_claim_is_present(claims: dict[str, vr.Claim]) -> None:
    assert set(vr.REQUIRED_IDS) <= set(claims)
    assert set(claims) == set(EXPECTED), "a claim appeared or disappeared; update EXPECTED deliberately"
    assert len(claims) == len(vr.all_claims()), "a claim id appears twice"


def test_every_verdict(claims: dict[str, vr.Claim]) -> None:
    for cid, verdict in EXPECTED.items():
        c = claims[cid]
        assert c.verdict == verdict, f"{cid}: {c.verdict}: {c.evidence}"
        assert c.verdict in VERDICTS and c.statement and c.where and c.evidence
        if verdict in ("corrected", "refuted"):
            assert len(c.evidence) > 80  # the entry states the fix or the counterexample


def test_limit_cycle_record(claims: dict[str, vr.Claim]) -> None:
    c = claims["paper1.fig5.stable_limit_cycle"].as_dict()
    assert c["period"] == 2 and len(c["impact_x"]) == 2
    assert abs(c["impact_x"][0] + c["impact_x"][1]) < 1e-6  # symmetric about the vertex
    moduli = c["multiplier_moduli"]
    assert len(moduli) == 4 and abs(moduli[-1] - 1.0) < 1e-9 and max(moduli[:-1]) < 1.0
    assert "energy direction" in c["evidence"]


def test_paper1_findings_are_stated(claims: dict[str, vr.Claim]) -> None:
    assert "x_dot = -R theta_dot" in claims["paper1.sec3.rolling_condition"].evidence
    assert "eta_g(xi_Q) = R" in claims["paper1.remark1.symmetry_breaking"].evidence
    assert (
        "det" not in claims["paper1.sec6.not_volume_preserving"].evidence
        or "-1" in claims["paper1.sec6.not_volume_preserving"].evidence
    )


def test_committed_report_is_current(claims: dict[str, vr.Claim]) -> None:
    """generated/verification/ equals a fresh run: claims exactly, agreement up to the error
    digits (which may differ between machines; every check must still pass)."""
    committed = json.loads((COMMITTED / "report.json").read_text())
    assert committed["claims"] == [c.as_dict() for c in claims.values()], "stale report: run 'impactgen verify'"
    # The committed report was made at 1000 states per function (impactgen verify); the fresh run
    # here uses 300 (the suite's time budget): the same functions, backends and verdicts.  The rows
    # that compare numerical flights with SciPy run at most verify.agreement_numerical's
    # NUMERICAL_STATES (JACOBIAN_STATES) states in both.
    fresh = vr.agreement(vr.report_models(), n_states=300)
    assert all(a.ok for a in fresh), [a.as_dict() for a in fresh if not a.ok]
    key = [(a["model"], a["function"], tuple(a["backends"]), a["passed"]) for a in committed["agreement"]]
    assert key == [(a.model, a.function, tuple(a.backends), a.ok) for a in fresh]
    assert any(capped(a["backends"]) for a in committed["agreement"])  # a numerically integrated model
    assert all(a["states"] >= 1000 for a in committed["agreement"] if a["states"] and not capped(a["backends"]))
    assert all(a.states >= 300 for a in fresh if a.states and not capped(a.backends))
    text = (COMMITTED / "REPORT.md").read_text()
    for cid in vr.REQUIRED_IDS:
        assert f"### {cid}" in text


def test_cli_verify_writes_the_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["verify", "wedge_billiard", "--states", "30", "--out", str(tmp_path / "v")])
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


def test_region_claims_parse_back_in_the_papers_symbols(claims: dict[str, vr.Claim]) -> None:
    import sympy as sp

    region = sp.sympify(claims["paper2.eq13.stability_region"].derived)
    assert {s.name for s in region.free_symbols} == {"k_P", "k_I"}
    k_p, k_i = sp.symbols("k_P k_I")
    assert bool(region.subs({k_p: 0.5, k_i: 0.2})) and not bool(region.subs({k_p: 0.2, k_i: 0.3}))
    eps_region = sp.sympify(claims["paper2.eq15.stabilizing_epsilon"].derived)
    assert {s.name for s in eps_region.free_symbols} == {"epsilon"}
    eps = sp.Symbol("epsilon")
    assert bool(eps_region.subs(eps, 0.1)) and not bool(eps_region.subs(eps, 0.2))

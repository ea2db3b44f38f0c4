"""The verdict rules of verify/rules.py (issue 32 §2), checked mechanically on every claim the report
produces, and the rule checks themselves on hand-made records that break each rule once.

The report's claims are checked against the rules in tests/verify/test_verify.py (the module that
computes them, minutes of computation, once: ``test_claim_follows_the_rules``, one case per claim);
the rule checks themselves are checked here, on hand-made records, fast.
"""

from __future__ import annotations

import json

import pytest

from verify import report as vr
from verify.agreement_core import Agreement
from verify.claims import Check, Claim, Criterion, Direction, General, Orbit, Parameter, Search
from verify.rules import CHECKS, MIN_PRODUCT, MIN_RELEASES, RULES, violations

# ------------------------------------------------------------------ the rule checks on hand-made records

BASE = {"paper": "paper1", "where": "test", "statement": "s", "evidence": "e"}


def _claim(verdict: str, **kw: object) -> Claim:
    fields = {**BASE, **kw}
    return Claim(id="t.case", verdict=verdict, **fields)  # type: ignore[arg-type]


def _search(**kw: object) -> Search:
    base: dict[str, object] = {
        "behaviour": "b",
        "unstated": ("R", "k"),
        "parameters": (Parameter("R", 0.01, 0.1, 6), Parameter("k", 0.4, 1.0, 5)),
        "releases": MIN_RELEASES,
        "steps": 1000,
        "found": "",
    }
    return Search(**{**base, **kw})  # type: ignore[arg-type]


def test_rules_text_has_the_new_rules() -> None:
    for title in (
        "searches every unstated parameter",
        "includes the paper's own case",
        "tested in both directions",
        "Nothing passes on zero cases",
        "Neutral orbits are neutral",
        "Ranges, not sampled values",
    ):
        assert title in RULES
    assert len(CHECKS) >= 7


def test_a_claim_must_declare_its_kind() -> None:
    assert violations(_claim("confirmed-symbolic")) == ["t.case: no kind declared (one of verify.claims.KINDS)"]
    assert violations(_claim("confirmed-symbolic", kind="formula")) == []
    with pytest.raises(ValueError):
        _claim("confirmed-symbolic", kind="guess")


def test_a_refuted_behaviour_needs_a_search_over_every_unstated_parameter() -> None:
    ok = _claim("refuted", kind="behaviour", evidence="no set shows it: counterexample", search=_search())
    assert violations(ok) == [] and ok.search is not None and ok.search.product == 30 >= MIN_PRODUCT
    assert "carries no search record" in " ".join(violations(_claim("refuted", kind="behaviour", evidence="e")))
    missing = _claim("refuted", kind="behaviour", search=_search(unstated=("R", "k", "x0")))
    assert "'x0' is not searched" in " ".join(violations(missing))
    one_value = _claim(
        "refuted",
        kind="behaviour",
        search=_search(parameters=(Parameter("R", 0.1, 0.1, 1), Parameter("k", 0.4, 1.0, 5))),
    )
    assert "one value, not a range" in " ".join(violations(one_value))
    handful = _claim(
        "refuted",
        kind="behaviour",
        search=_search(parameters=(Parameter("R", 0.05, 0.2, 2), Parameter("k", 0.5, 1.0, 2))),
    )
    assert "4 parameter sets" in " ".join(violations(handful))
    short = _claim("refuted", kind="behaviour", search=_search(releases=3, steps=20))
    assert {"3 releases per set", "runs of 20 steps"} <= {v.split(" (")[0].split(": ", 1)[1] for v in violations(short)}
    found = _claim("refuted", kind="behaviour", search=_search(found="R in [0.02, 0.04]"))
    assert "refuted although the behaviour was found" in " ".join(violations(found))
    assert "does not say where" in " ".join(violations(found))
    geometry = _claim(
        "confirmed-numeric",
        kind="behaviour",
        search=_search(found="R = 0.05", geometry="a parabola"),
        evidence="at R = 0.05",
    )
    assert "modelling choice" in " ".join(violations(geometry))


def test_a_confirmed_general_statement_includes_the_paper_case() -> None:
    def general(**kw: object) -> General:
        base: dict[str, object] = {
            "range": "r",
            "paper_case": "the paper's orbit",
            "included": True,
            "holds_at_paper_case": True,
            "holds": "everywhere",
            "fails": "",
        }
        return General(**{**base, **kw})  # type: ignore[arg-type]

    assert violations(_claim("confirmed-numeric", kind="general", general=general())) == []
    assert "no general record" in " ".join(violations(_claim("confirmed-numeric", kind="general")))
    left_out = _claim("confirmed-numeric", kind="general", general=general(included=False, holds_at_paper_case=None))
    assert "was not checked" in " ".join(violations(left_out))
    fails_there = _claim(
        "confirmed-numeric", kind="general", general=general(holds_at_paper_case=False, fails="at the orbit")
    )
    text = " ".join(violations(fails_there))
    assert "confirmed although it fails" in text and "not refuted or corrected" in text
    restricted = _claim(
        "corrected", kind="general", general=general(holds_at_paper_case=False, holds="for eps >= 0.05", fails="below")
    )
    assert "does not state the restriction" in " ".join(violations(restricted))
    assert (
        violations(
            _claim(
                "corrected",
                kind="general",
                evidence="holds for eps >= 0.05",
                general=general(holds_at_paper_case=False, holds="for eps >= 0.05", fails="below"),
            )
        )
        == []
    )
    no_case = general(paper_case="none: the section gives no gains", included=False, holds_at_paper_case=None)
    assert violations(_claim("confirmed-numeric", kind="general", general=no_case)) == []


def test_a_criterion_is_tested_both_ways() -> None:
    def crit(x: bool, y: bool, **kw: str) -> Criterion:
        return Criterion("X", "Y", Direction("model A", x, "r"), Direction("model B", y, "r"), **kw)

    assert violations(_claim("confirmed-symbolic", kind="criterion", criterion=crit(False, False))) == []
    assert "no criterion record" in " ".join(violations(_claim("confirmed-symbolic", kind="criterion")))
    for x, y in ((True, False), (False, True)):
        broken = _claim("confirmed-symbolic", kind="criterion", criterion=crit(x, y))
        assert "a counterexample to the criterion" in " ".join(violations(broken))
    bare = _claim("corrected", kind="criterion", criterion=crit(False, True))
    assert "without the criterion that decides" in " ".join(violations(bare))
    decided = crit(False, True, deciding="Z decides", proof="p")
    assert violations(_claim("corrected", kind="criterion", evidence="Z decides", criterion=decided)) == []
    no_model = Criterion("X", "Y", Direction("", False, "r"), Direction("model B", False, "r"))
    assert "names no model" in " ".join(violations(_claim("confirmed-symbolic", kind="criterion", criterion=no_model)))


def test_a_check_on_zero_cases_fails() -> None:
    ran = _claim("confirmed-numeric", kind="formula", checks=(Check("grid", 250, 250),))
    assert violations(ran) == []
    idle = _claim("confirmed-numeric", kind="formula", checks=(Check("grid", 0, 0, "no state in the domain"),))
    assert violations(idle) == ["t.case: check 'grid' not run (no state in the domain)"]
    partial = _claim("confirmed-numeric", kind="formula", checks=(Check("grid", 250, 249),))
    assert violations(partial) == ["t.case: confirmed although check 'grid' agrees at 249/250"]
    assert (
        violations(_claim("refuted", kind="formula", evidence="counterexample", checks=(Check("grid", 250, 249),)))
        == []
    )


def test_an_agreement_row_on_zero_states_is_not_run_and_fails_the_report() -> None:
    idle = Agreement("m", "m_f", ["c", "mpmath"], 0, {"c vs mpmath": 0.0}, {"c vs mpmath": 1e-10}, reason="none valid")
    ran = Agreement("m", "m_g", ["c", "mpmath"], 5, {"c vs mpmath": 1e-14}, {"c vs mpmath": 1e-10})
    assert not idle.ok and not idle.run and idle.as_dict()["not_run"] == "none valid" and not idle.as_dict()["passed"]
    assert ran.ok and "not_run" not in ran.as_dict()
    assert Agreement("m", "m_h", ["c"], 0).not_run_reason  # a reason even where the check gave none
    assert vr.Report([], [ran]).passed and not vr.Report([], [ran, idle]).passed and not vr.Report([], []).passed
    md = vr.markdown(vr.Report([], [ran, idle]))
    assert "**not run**: none valid" in md
    assert "FAILED, not run (1): m_f (none valid)" in vr.summary(vr.Report([], [ran, idle]))


def test_a_neutral_orbit_is_not_attracting() -> None:
    neutral = Orbit("o", 2, (1.0, 1.0, 0.99999999), "neutral")
    ok = _claim(
        "confirmed-numeric", kind="formula", evidence="a neutral orbit on a 2-dimensional family", orbits=(neutral,)
    )
    assert violations(ok) == []
    attracting = Orbit("o", 1, (1.0, 0.5), "attracting")
    text = " ".join(
        violations(_claim("confirmed-numeric", kind="formula", evidence="1-dimensional", orbits=(attracting,)))
    )
    assert "reported as attracting" in text
    unnamed = _claim("confirmed-numeric", kind="formula", evidence="an orbit", orbits=(neutral,))
    text = " ".join(violations(unnamed))
    assert "does not call orbit 'o' neutral" in text and "dimension" in text
    isolated = Orbit("p", 0, (0.5, 0.2), "attracting")
    assert violations(_claim("confirmed-numeric", kind="formula", orbits=(isolated,))) == []
    jordan = Orbit("q", 1, (1.0, 1.0), "unstable", defective=True)
    assert violations(_claim("confirmed-numeric", kind="formula", evidence="1-dimensional", orbits=(jordan,))) == []
    assert "no multiplier outside" in " ".join(
        violations(
            _claim(
                "confirmed-numeric",
                kind="formula",
                evidence="1-dimensional",
                orbits=(Orbit("q", 1, (1.0, 1.0), "unstable"),),
            )
        )
    )


def test_a_verdict_states_ranges_and_counterexamples() -> None:
    sampled = _claim("confirmed-numeric", kind="behaviour", evidence="the spiral appears only at R = 0.03")
    assert "say the range searched" in " ".join(violations(sampled))
    ranged = _claim("confirmed-numeric", kind="behaviour", evidence="the spiral appears for R in [0.02, 0.04]")
    assert violations(ranged) == []
    assert "names no counterexample" in " ".join(violations(_claim("refuted", kind="value", evidence="wrong")))
    assert violations(_claim("refuted", kind="value", evidence="counterexample: 0.589 against 0.588")) == []


def test_the_records_read_back_from_report_json() -> None:
    """report.json holds the records as JSON reads them back (tuples as lists), so that the committed
    report compares equal to a fresh run (tests/verify/test_verify.py)."""
    c = _claim(
        "corrected",
        kind="criterion",
        evidence="Z decides; a neutral orbit on a 1-dimensional family",
        criterion=Criterion("X", "Y", Direction("A", False, "r"), Direction("B", True, "r"), "Z decides", "p"),
        search=_search(),
        orbits=(Orbit("o", 1, (1.0, 0.5), "neutral"),),
        checks=(Check("grid", 3, 3),),
    )
    d = c.as_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["rules"]["search"]["product"] == 30 and d["rules"]["search"]["unstated"] == ["R", "k"]
    assert d["rules"]["orbits"][0]["moduli"] == [1.0, 0.5]

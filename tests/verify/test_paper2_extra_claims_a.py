"""Paper 2 extra claims (verify.paper2.paper2_extra_claims_a): verdicts and key evidence."""

from __future__ import annotations

import pytest
import sympy as sp

from verify.claims import VERDICTS, Claim
from verify.paper2 import paper2_extra_claims_a as extra

IDS = [
    "paper2.appendix.F2_steps",
    "paper2.sec3.decoupling",
    "paper2.sec3.period_ratio",
    "paper2.sec4.equilibrium_range",
    "paper2.eq2.flight_depends_on_both_mu",
    "paper2.sim.vertical_drop",
]


@pytest.fixture(scope="module")
def claims() -> dict[str, Claim]:
    return {c.id: c for c in extra.claims()}


def test_ids_and_records(claims: dict[str, Claim]) -> None:
    assert list(claims) == IDS
    for c in claims.values():
        assert c.verdict in VERDICTS
        assert c.paper == "paper2"
        rec = c.as_dict()
        assert set(rec["judged"]) <= {"reading", "order", "range", "direction", "consistency", "typical"}


def test_F2_steps(claims: dict[str, Claim]) -> None:
    c = claims["paper2.appendix.F2_steps"]
    assert c.verdict == "corrected"
    assert all(c.extra["steps"].values())
    assert c.extra["duplicated"] == ["(19)", "(20)"]
    assert "2qN(0)" in c.extra["mistyped"]
    assert "out of the wedge" in c.as_dict()["judged"]["reading"]
    s = extra._f2_steps()
    w = extra.derivation()
    assert s["accel_n"] == w.g and s["accel_r"] == -w.g
    assert sp.simplify(s["sum_identity"] - (w.V_n - w.V_r)) == 0
    assert s["reading_start_frame"] == 0


def test_decoupling(claims: dict[str, Claim]) -> None:
    c = claims["paper2.sec3.decoupling"]
    assert c.verdict == "corrected"
    assert "xdot_i^+ = -xdot_i^-" in c.evidence
    th = sp.Symbol("theta", real=True)
    assert sp.simplify(sp.sympify(c.extra["cross_term"]).xreplace({sp.Symbol("theta"): th}).subs(th, sp.pi / 4)) == 0
    assert c.extra["worst_period_error"] < 1e-9
    assert c.extra["worst_speed_error"] < 1e-9
    d = extra._decoupling()
    assert d["decoupled"] and d["reset"] and d["T"] and d["scaled"]


def test_period_ratio(claims: dict[str, Claim]) -> None:
    c = claims["paper2.sec3.period_ratio"]
    assert c.verdict == "corrected"  # a criterion with a counterexample, corrected with the one that decides
    assert c.criterion is not None and c.criterion.y_without_x.counterexample
    assert not c.criterion.x_without_y.counterexample and "rational" in c.criterion.deciding
    assert c.extra["sufficient_worst"] < 1e-9
    cx = c.extra["counterexample_2_3"]
    assert cx["return_error"] < 1e-9 and cx["earliest_other_return"] > 0.1
    assert sorted(cx["sequence"]) == sorted("LLRRR") or sorted(cx["sequence"]) == sorted("LLLRR")
    assert c.extra["irrational_closest"] > 1e-4
    assert "necessary): false" in c.as_dict()["judged"]["direction"]
    assert "sufficient): true" in c.as_dict()["judged"]["direction"]


def test_equilibrium_range(claims: dict[str, Claim]) -> None:
    c = claims["paper2.sec4.equilibrium_range"]
    assert c.verdict == "confirmed-symbolic"
    assert c.criterion is not None  # both directions, neither a counterexample
    assert not c.criterion.x_without_y.counterexample and not c.criterion.y_without_x.counterexample
    g, phi, vb = sp.symbols("g phi V_bar")
    r = sp.sympify(c.extra["R_of_phi"])
    assert sp.simplify(r - g * phi * (2 * vb / g - phi) / 2) == 0
    for f, big_r, t0, t1, err, seq in extra._equilibrium_range()["rows"]:
        assert big_r > 0 and err < 1e-9 and seq == "LRLR"
        assert abs(t0 + t1 - 1) < 1e-9 and abs(t1 - f) < 1e-9


def test_both_mu(claims: dict[str, Claim]) -> None:
    c = claims["paper2.eq2.flight_depends_on_both_mu"]
    assert c.verdict == "confirmed-numeric"
    for t in ("right", "left"):
        d = c.extra["derivatives"][t]
        assert d["prev_min"] > 1e-3 and d["cur_min"] > 1e-3
        assert d["prev_median"] > 0.5 and d["cur_median"] > 0.5
        assert d["E_max"] < 1e-6
    pc = c.extra["poincare"]
    assert pc["n"] == 10 and pc["u_prev_min"] > 0.1 and pc["u_min"] > 0.1
    assert pc["flight_fd_err"] < 1e-6
    assert "order" in c.as_dict()["judged"]


def test_vertical_drop(claims: dict[str, Claim]) -> None:
    c = claims["paper2.sim.vertical_drop"]
    assert c.verdict == "confirmed-symbolic"
    assert c.extra["R0_g981"] == pytest.approx(0.4375 / 9.81)
    assert c.extra["drop_height_g981"] == pytest.approx(3.25**2 / (2 * 9.81))
    dev = c.extra["deviation_deg"]
    assert dev["0.0"] < 1e-9
    assert dev["0.05"] == pytest.approx(5.729577951, rel=1e-6)
    assert {"reading", "range"} <= set(c.as_dict()["judged"])

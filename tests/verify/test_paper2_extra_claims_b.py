"""Paper 2's further §IV-§VI claims (verify.paper2.paper2_extra_claims_b): verdicts and key evidence."""

from __future__ import annotations

import json

import pytest

from verify.claims import JUDGED_KEYS, VERDICTS, Claim
from verify.paper2 import paper2_extra_claims_b as pb


@pytest.fixture(scope="module")
def claims() -> dict[str, Claim]:
    return {c.id: c for c in pb.claims()}


EXPECTED = {
    "paper2.sec4.pi_low_gain": "refuted",
    "paper2.sec4.impact_times_only": "confirmed-symbolic",
    "paper2.sec5.vr_bound": "confirmed-symbolic",
    "paper2.sec5.saturation": "confirmed-symbolic",
    "paper2.sec6.mirror_rate": "corrected",
}


def test_ids_and_verdicts(claims: dict[str, Claim]) -> None:
    assert {k: c.verdict for k, c in claims.items()} == EXPECTED
    for c in claims.values():
        assert c.verdict in VERDICTS
        assert c.paper == "paper2"
        assert c.judged and "reading" in c.judged and "judged" not in c.extra
        assert set(c.judged) <= set(JUDGED_KEYS)
        assert all(isinstance(v, str) and v for v in c.judged.values())
        d = json.loads(json.dumps(c.as_dict()))
        assert d["judged"] == c.judged


def test_pi_low_gain(claims: dict[str, Claim]) -> None:
    c = claims["paper2.sec4.pi_low_gain"]
    x = c.extra
    # Gain margin part confirmed: exact ray interval (0, 1/a) inside the cone, empty outside it.
    assert x["gain_margin_confirmed"] and x["mu_dot_bound_confirmed"]
    assert x["s_max"] == {
        "0.8,0.2": 1.25,
        "0.5,0.1": 2.0,
        "0.9,0.4": pytest.approx(10 / 9),
        "0.2,0.3": 0.0,
        "0.4,0.2": 0.0,
    }
    # Basin part refuted: shrinks as the gains are lowered, on every ray and size.
    assert x["basin_shrinks"]
    b = x["basin_low_gain"]["0.5,0.1"]["0.4"]
    assert b["1.0"] > b["0.25"] > b["0.05"]
    assert x["basin_ratio_worst"] < x["basin_ratio_median"] < 0.8
    assert x["peak_mu_dot_ratio"] < 0.1 and x["peak_phi_ratio"] > 10
    assert "Counterexample" in c.evidence
    assert "median" in c.judged["typical"] and "readings tried" in c.judged["reading"]


def test_pi_ray_intervals() -> None:
    an = pb.pi_low_gain_analysis()
    rays = an["rays"]
    assert str(rays[(0.8, 0.2)]["exact"]) == "Interval.open(0, 5/4)"
    assert str(rays[(0.2, 0.3)]["paper"]) == "Interval.open(0, 5/4)"  # the printed region admits it
    for v in rays.values():
        assert v["grid"][0] == v["grid"][1]


def test_impact_times_only(claims: dict[str, Claim]) -> None:
    x = claims["paper2.sec4.impact_times_only"].extra
    assert x["time_equation_residual"] < 1e-10
    assert x["law_from_times_error"] < 1e-10
    assert x["causal_reconstruction_error"] < 1e-10
    a = pb.impact_times_analysis()
    assert a["symbolic_ok"] and a["r_err"] < 1e-10


def test_vr_bound(claims: dict[str, Claim]) -> None:
    c = claims["paper2.sec5.vr_bound"]
    assert "Interval(-sqrt(2)*sqrt(E), sqrt(2)*sqrt(E))" in c.derived
    st = c.extra["stabilising_eps"]
    assert st["0.0"] is None
    assert all(v is not None for k, v in st.items() if k != "0.0")
    assert st["-1.0"][1] == pytest.approx(0.2, abs=2e-3) and st["1.0"][1] == pytest.approx(1 / 3, abs=2e-3)
    a = pb.vr_bound_analysis()
    assert str(a["ends"][next(iter(a["ends"]))]) == "Interval.open(0, 1/5)"
    assert set(c.extra["exact_near_ends"].values()) == {"converges"}


def test_saturation(claims: dict[str, Claim]) -> None:
    x = claims["paper2.sec5.saturation"].extra
    assert x["local_tiny_perturbation_all_converge"]
    basin = x["saturated_basin"]
    # Saturation at a moderate mu_bar leaves the basin alone; a tiny mu_bar shrinks it.
    assert basin["0.05,0.1"] == basin["0.05,inf"]
    assert basin["0.05,0.001"] < basin["0.05,0.005"] < basin["0.05,inf"]
    assert set(x["exact_saturated"].values()) == {"converges"}


def test_mirror_rate(claims: dict[str, Claim]) -> None:
    c = claims["paper2.sec6.mirror_rate"]
    a = pb.mirror_rate_analysis()
    assert not a["consistent"]
    assert a["beta_dot_sim"] == pytest.approx(a["beta_dot_formula"], rel=1e-10)
    assert c.extra["beta_dot_bar_si"] == pytest.approx(8.024, abs=1e-3)
    assert "beta_dot" in c.derived

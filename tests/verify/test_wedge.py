"""Paper 2's wedge billiard: the derived maps, and the verdicts this project has established on the
printed equations (asserted in tests/verify/test_verify.py)."""

from __future__ import annotations

import sympy as sp

from verify.paper2.wedge_maps import WedgeDerivation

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
    "paper2.sec3.B_tilde_eigenvalues": "corrected",  # the reason (multiplicity 2) does not decide: rule 9
    "paper2.sec3.period_one_family": "confirmed-symbolic",
    "paper2.sec3.period_two_family": "confirmed-symbolic",
    "paper2.eq10.phase": "corrected",
    "paper2.eq11.phase_update": "confirmed-symbolic",
    "paper2.eq12.pi_model": "confirmed-numeric",
    "paper2.eq14.energy_preserving_map": "confirmed-symbolic",
    "paper2.sec2.small_angle_model": "refuted",
}


# The claims' verdicts, records and stated corrections are asserted in tests/verify/test_verify.py, on the
# suite's one run of every claim (verify.report.all_claims).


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

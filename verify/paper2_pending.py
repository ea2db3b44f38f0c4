"""Paper 2 claims that belong to the stability issue (#7), plus the mirror law (§VI)."""

from __future__ import annotations

import sympy as sp

from verify.claims import Claim


def mirror_law() -> Claim:
    """§VI: mu(t) = F_mudot beta(t) + F_mu; the impact happens when mu = beta."""
    f_mu, f_md, beta = sp.symbols("F_mu F_mudot beta", real=True)
    mu = f_md * beta + f_mu
    (beta_hit,) = sp.solve(sp.Eq(mu, beta), beta)  # mu = beta at the impact
    mu_hit = sp.simplify(mu.xreplace({beta: beta_hit}))
    mu_dot = sp.diff(f_md * sp.Function("b")(sp.Symbol("t")) + f_mu, sp.Symbol("t"))
    ok_mu = sp.simplify(mu_hit - f_mu / (1 - f_md)) == 0
    ok_md = mu_dot == f_md * sp.Derivative(sp.Function("b")(sp.Symbol("t")), sp.Symbol("t"))
    return Claim(
        "paper2.sec6.mirror_law",
        "paper2",
        "§VI, eq. (16)",
        "with mu(t) = F_mudot beta(t) + F_mu the impact (mu = beta) gives mu[n+2] = F_mu/(1 - F_mudot) and "
        "mu_dot[n+2] = F_mudot beta_dot^-",
        "confirmed-symbolic" if ok_mu and ok_md else "refuted",
        "solving mu(t) = beta(t) for the impact value and differentiating (16) in time (F's frozen between "
        "impacts) gives both printed relations; the claim that this approximates the nominal design rests on "
        "F_mudot being small, which is a modelling statement, not checked here",
        f"mu[n+2] = {mu_hit}",
    )


def pending() -> list[Claim]:
    """The stability claims, to be filled in by issue #7."""
    items = [
        (
            "paper2.eq13.stability_region",
            "eq. (13)",
            "the PI law is exponentially stabilising for 0 < k_P < 1, 0 < k_I < (1 - k_P)/2",
        ),
        (
            "paper2.eq15.stabilizable_except_Vr0",
            "eq. (15)",
            "the linearised energy-preserving model is stabilisable except at V_r = 0",
        ),
        ("paper2.eq15.low_gain_basin", "§V", "lowering the gain epsilon enlarges the basin of attraction"),
        (
            "paper2.eq15.stabilizing_epsilon",
            "eq. (15)",
            "the low-gain law (15) stabilises the period-two orbit for small epsilon > 0",
        ),
        (
            "paper2.fig4.simulation",
            "Fig. 4",
            "the orbit |V_n| = sqrt(11), V_r = -1.7 is stabilised from V_r[0] = -|V_n[0]| = -3.25",
        ),
    ]
    return [
        Claim(i, "paper2", w, st, "pending", "filled in by the stability-analysis issue (#7)") for i, w, st in items
    ]

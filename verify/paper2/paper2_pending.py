"""Paper 2 §VI: the mirror-law implementation of the discrete control laws."""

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
        kind="formula",
    )

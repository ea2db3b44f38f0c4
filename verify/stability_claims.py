"""Paper 2's stability claims, checked by the symbolic analysis (derive.stability) and the exact billiard."""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import sympy as sp

from derive.stability import check_region
from derive.wedge_control import PIControl
from verify.claims import Claim
from verify.pi_control import Orbit, simulate


@cache
def pi_analysis() -> dict[str, Any]:
    """The PI law's region, its grid cross-check and exact simulations (cached: used twice)."""
    pi = PIControl()
    reg = pi.region
    grid = [np.linspace(-0.5, 1.5, 41), np.linspace(-0.5, 1.0, 31)]
    checked, bad = check_region(pi.A, reg.condition, [pi.k_P, pi.k_I], grid, {pi.g: 1.0})
    f_full = sp.lambdify([pi.k_P, pi.k_I], reg.condition)
    f_simple = sp.lambdify([pi.k_P, pi.k_I], pi.simple_region)
    pts = [(kp, ki) for kp in np.linspace(-0.5, 1.5, 81) for ki in np.linspace(-0.5, 1.0, 61)]
    same = sum(bool(f_full(kp, ki)) == bool(f_simple(kp, ki)) for kp, ki in pts)
    orbit = Orbit()
    sims = {}
    for kp, ki in [(0.5, 0.1), (0.3, 0.05), (0.8, 0.3), (0.9, 0.4), (0.2, 0.3), (0.1, 0.4), (0.5, 0.3), (1.2, 0.1)]:
        sims[(kp, ki)] = (
            bool(f_simple(kp, ki)),
            bool(sp.lambdify([pi.k_P, pi.k_I], pi.paper_region)(kp, ki)),
            simulate(kp, ki, orbit),
        )
    return {"pi": pi, "checked": checked, "bad": bad, "same": same, "points": len(pts), "sims": sims, "orbit": orbit}


def stability_region() -> Claim:
    a = pi_analysis()
    pi: PIControl = a["pi"]
    sims: dict = a["sims"]
    agree = all((res == "converges") == inside for inside, _, res in sims.values())
    counter = [(k, v) for k, v in sims.items() if v[0] != v[1]]
    lines = "; ".join(
        f"(k_P, k_I) = {k}: derived {'in' if v[0] else 'out'}, paper {'in' if v[1] else 'out'}, exact billiard {v[2]}"
        for k, v in sims.items()
    )
    refuted = bool(counter) and agree
    orbit = a["orbit"]
    return Claim(
        "paper2.eq13.stability_region",
        "paper2",
        "eqs. (12)-(13), §IV",
        "the PI law (13) makes the equilibrium of (12) exponentially stable for 0 < k_P < 1 and 0 < k_I < (1 - k_P)/2",
        "refuted" if refuted else ("confirmed-numeric" if agree else "not-checkable"),
        "reading (13) exactly as printed (P on both edges about +-V_bar, I on the edge of impact k+2), the Jacobian of "
        f"(12)-(13) is {pi.A.tolist()}; its Jury conditions give the exact region {pi.region.text}, which equals "
        f"0 < k_P < 1, 0 < k_I < k_P/2 ({a['same']}/{a['points']} grid points agree); eigenvalue moduli on a 41 x 31 grid "
        f"agree with the region at {a['checked'] - a['bad']}/{a['checked']} points. The paper's bound (1 - k_P)/2 is "
        f"wrong: the decoupled mode has eigenvalue 1 - 2 k_P and the (phi, V_n) block has characteristic polynomial "
        "z^2 - (2 - 2k_P) z + 1 - 2k_P + 4 k_I, whose |z| < 1 needs k_I < k_P/2. The exact moving-edge billiard "
        f"(orbit V_bar = {orbit.V_bar}, phi_bar = {orbit.phi_bar}, g = {orbit.g}, perturbation 1e-3) confirms it: {lines}",
        "(k_P > 0) & (k_P < 1) & (k_I > 0) & (k_I < k_P/2)",
    )


def claims() -> list[Claim]:
    return [stability_region()]

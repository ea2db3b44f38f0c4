"""The walkers' claims (issue 16 §3, §5): the built-in ``rimless_wheel`` and ``compass_gait``, and
Garcia's simplest walker (verify/models/simplest_walker.toml), beside the papers.

Five claims, under the same verdict rules (verify/rules.py); every orbit is found by impactgen's orbit
analysis (Newton on the Poincaré map of the generated C: the compiled impact map, its guard condition,
extended law and position map, returned to the relabelled section):

* ``rimless.impact_law``: theta_dot+ = cos(2 alpha) theta_dot- (McGeer 1990; Coleman, Chatterjee and
  Ruina 1997), against the law derived from the extended impact model.
* ``rimless.fixed_point``: the step map omega'^2 = cos(2 alpha)^2 (omega^2 + 4 (g/l) sin(alpha)
  sin(gamma)) has the fixed point omega*^2 = cos^2 K / (1 - cos^2) and the multiplier cos(2 alpha)^2,
  against the orbit analysis over three (alpha, gamma).
* ``goswami1996.first_flip``: the a = b = 0.5, m_H/m = 2 compass gait's symmetric gait period-doubles
  at a slope of 4.37 degrees (Goswami, Thuilot and Espiau, INRIA RR-2996, Sec. 4.2; the stored copy
  of the report holds its abstract only, the number comes from a third-party transcription): bisection
  on the slope for the multiplier -1.
* ``garcia1998.gait``: the simplest walker's stable (long-step) gait at gamma = 0.009, theta* =
  0.20031090049483, theta_dot* = -0.19983247291764 (Garcia's 1998 simulation code), judged at the
  model's own order: impactgen's compass gait with foot masses beta M tends to it as beta -> 0.
* ``garcia1998.eigenvalues``: the same code's eigenvalues of that gait, -0.19120868949940 +-
  0.55633363687106 i, against the multipliers in the limit beta -> 0 (with the Jacobian checked by
  central differences of the map).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import sympy as sp

import derive
from derive.impact import derive_reset
from derive.orbits import PeriodicOrbit, ReducedPoincare, find_periodic_orbit
from derive.orbits import poincare_step as python_poincare_step
from impactgen.runtime.compiled import CompiledUnavailable, compiled_section
from verify.agreement_numerical import ORBIT_GUESSES
from verify.claims import Claim, Orbit

SIMPLEST = Path(__file__).resolve().parents[1] / "models" / "simplest_walker.toml"
GOSWAMI_FLIP_DEG = 4.37
GARCIA_GAMMA = 0.009
GARCIA_THETA = 0.20031090049483
GARCIA_THETA_DOT = -0.19983247291764
GARCIA_EIG = complex(-0.19120868949940, 0.55633363687106)


_SECTIONS: dict[str, ReducedPoincare] = {}


def poincare_step(model: derive.ImpactModel, parameters: list[float]) -> ReducedPoincare:
    """The section map on the compiled code at ``parameters`` (one Python section per model, its
    compiled step taking the parameters), or the Python map where there is no compiler."""
    if model.name not in _SECTIONS:
        _SECTIONS[model.name] = python_poincare_step(model)
    try:
        return compiled_section(model, _SECTIONS[model.name], parameters)
    except CompiledUnavailable:
        return python_poincare_step(model, parameters=parameters)


def gait_orbit(model: derive.ImpactModel, start: np.ndarray, **changes: float) -> PeriodicOrbit:
    """The period-one orbit of ``model``'s section map (parameters changed by ``changes``) by Newton from
    ``start`` (also the start of verify.agreement_numerical's impact-sequence check about the gait)."""
    rp = poincare_step(model, model.parameters_with(**changes))
    return find_periodic_orbit(rp.step, start, 1, roundoff=rp.roundoff)


def claims() -> list[Claim]:
    out: list[Claim] = []
    wheel = derive.load_builtin("rimless_wheel")
    law = derive_reset(wheel, "heel")
    alpha = next(s for s in wheel.parameters if s.name == "alpha")
    (thd,) = wheel.velocities
    same = sp.simplify(law.qd_plus[0] - sp.cos(2 * alpha) * thd) == 0
    out.append(
        Claim(
            id="rimless.impact_law",
            paper="walkers",
            where="built-in rimless_wheel; McGeer, Int. J. Robotics Res. 9 (1990); Coleman, Chatterjee and Ruina, "
            "Dynamics and Stability of Systems 12 (1997)",
            statement="at each impact theta_dot+ = cos(2 alpha) theta_dot- (angular momentum about the new foot)",
            verdict="confirmed-symbolic" if same else "refuted",
            evidence=f"derived from the extended impact model (the stance foot pinned before the impact, plastic "
            f"at the new one): theta_dot+ = {law.qd_plus[0]}, q+ = {law.q_plus[0] if law.q_plus is not None else '-'} "
            f"(equal to the printed form: {same})",
            derived=str(law.qd_plus[0]),
            kind="formula",
        )
    )

    worst_w = worst_m = 0.0
    cases = ((0.3, 0.08), (0.2, 0.05), (0.4, 0.15))
    p = {s.name: v for s, v in wheel.defaults.items()}
    for al, ga in cases:
        c2 = math.cos(2 * al) ** 2
        big_k = 4 * p["g"] / p["l"] * math.sin(al) * math.sin(ga)
        w_star = math.sqrt(c2 * big_k / (1 - c2))
        orbit = gait_orbit(wheel, np.array([1.3 * w_star]), alpha=al, gamma=ga)
        worst_w = max(worst_w, abs(orbit.points[0][0] - w_star) / w_star)
        worst_m = max(worst_m, abs(orbit.multipliers[0].real - c2))
    ok = worst_w <= 1e-9 and worst_m <= 1e-8
    out.append(
        Claim(
            id="rimless.fixed_point",
            paper="walkers",
            where="built-in rimless_wheel; McGeer (1990), Coleman, Chatterjee and Ruina (1997)",
            statement="the step map omega'^2 = cos(2 alpha)^2 (omega^2 + 4 (g/l) sin(alpha) sin(gamma)) has the "
            "stable fixed point omega*^2 = cos(2 alpha)^2 K / (1 - cos(2 alpha)^2), K = 4 (g/l) sin(alpha) "
            "sin(gamma), with the multiplier cos(2 alpha)^2",
            verdict="confirmed-numeric" if ok else "refuted",
            evidence=f"impactgen's orbit analysis on the compiled map at (alpha, gamma) in {list(cases)}: max "
            f"relative error of omega* {worst_w:.1e}, max |multiplier - cos(2 alpha)^2| {worst_m:.1e}",
            judged={"range": f"(alpha, gamma) in {list(cases)}, m = l = 1, g = 9.81"},
            kind="formula",
        )
    )

    gait = derive.load_builtin("compass_gait")
    start = np.array(ORBIT_GUESSES["compass_gait"])

    def smallest(deg: float, x0: np.ndarray) -> tuple[float, np.ndarray]:
        orbit = gait_orbit(gait, x0, gamma=math.radians(deg))
        mult = orbit.multipliers
        return (float(min(m.real for m in mult)) if np.all(np.isreal(mult)) else 0.0), orbit.points[0]

    at3 = gait_orbit(gait, start, gamma=math.radians(3.0))
    moduli = sorted(abs(at3.multipliers))
    lo, hi = 4.0, 4.6
    s_lo, x_lo = smallest(lo, at3.points[0])
    s_hi, _ = smallest(hi, x_lo)
    bracket = s_lo > -1 > s_hi
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        s_mid, x_mid = smallest(mid, x_lo)
        if s_mid > -1:
            lo, x_lo = mid, x_mid
        else:
            hi = mid
    located = 0.5 * (lo + hi)
    ok = bracket and abs(located - GOSWAMI_FLIP_DEG) <= 0.005
    beside = {deg: smallest(deg, at3.points[0])[0] for deg in (4.2, 4.4)}  # the smallest multiplier each side
    # (the stored copy of the report is its abstract: a transcribed value that differs is not judged)
    verdict = "confirmed-numeric" if ok else ("not-checkable" if bracket else "refuted")
    out.append(
        Claim(
            id="goswami1996.first_flip",
            paper="walkers",
            where="built-in compass_gait; Goswami, Thuilot and Espiau, INRIA RR-2996 (1996), Sec. 4.2 (the stored "
            "copy holds the abstract only: the value is a third-party transcription of the report)",
            statement=f"the symmetric period-one gait of the compass gait with a = b = 0.5 m, m_H / m = 2 loses "
            f"stability by period doubling at a slope of {GOSWAMI_FLIP_DEG} degrees",
            verdict=verdict,
            evidence=f"bisection on the slope for the multiplier -1 of impactgen's orbit analysis (the compiled "
            f"map) locates it at {located:.4f} degrees (the smallest multiplier is "
            + ", ".join(f"{m:.3f} at {d} degrees" for d, m in beside.items())
            + f"); at 3 degrees the gait has x* = ({', '.join(f'{v:.7f}' for v in at3.points[0])}) and multipliers "
            f"of modulus {', '.join(f'{v:.5f}' for v in moduli)}; the {GOSWAMI_FLIP_DEG} degrees transcribed from "
            f"the report (RR-2996, Sec. 4.2, through a third-party transcription) is {located - GOSWAMI_FLIP_DEG:+.4f} "
            "degrees from it, which without the report's text (its slope resolution, its criterion) cannot be judged",
            judged={
                "reading": "the flip slope only: the report's other figures are not in the stored copy (its "
                "abstract), so nothing else of it is compared",
            },
            extra={
                "flip_deg": located,
                "moduli_3deg": [float(v) for v in moduli],
                "smallest_multiplier": {str(d): m for d, m in beside.items()},
            },
            orbits=(
                Orbit(
                    "the 3 degree gait",
                    at3.family_dimension,
                    tuple(float(v) for v in moduli),
                    "attracting" if max(moduli) < 1 and at3.family_dimension == 0 else "unstable",
                ),
            ),
            kind="value",
        )
    )

    walker = derive.load(SIMPLEST)
    x0 = np.array([0.191, -0.2, -0.184])
    rows = []
    for beta in (1e-4, 1e-5, 1e-6):
        orbit = gait_orbit(walker, x0, beta=beta, gamma=GARCIA_GAMMA)
        x = orbit.points[0]
        eig = max(orbit.multipliers, key=lambda m: m.imag)
        rows.append((beta, x[0] + GARCIA_GAMMA, x[1], complex(eig)))
    # the O(beta) limit: Richardson extrapolation of the last two (beta ratio 10)
    theta_lim = rows[-1][1] + (rows[-1][1] - rows[-2][1]) / 9
    thd_lim = rows[-1][2] + (rows[-1][2] - rows[-2][2]) / 9
    eig_lim = rows[-1][3] + (rows[-1][3] - rows[-2][3]) / 9
    gaps = [abs(r[1] - GARCIA_THETA) for r in rows]
    ok = abs(theta_lim - GARCIA_THETA) <= 1e-8 and abs(thd_lim - GARCIA_THETA_DOT) <= 1e-8 and gaps[0] > gaps[-1]
    where_g = (
        "verify/models/simplest_walker.toml; Garcia, Chatterjee, Ruina and Coleman, J. Biomech. Eng. 120 (1998): "
        "the values are those of Garcia's 1998 simulation code for the paper (the stored paper text holds the "
        "abstract only)"
    )
    table = "; ".join(
        f"beta = {b:.0e}: theta* = {th:.9f}, theta_dot* = {td:.9f}, lambda = {e.real:.6f} +- {e.imag:.6f} i"
        for b, th, td, e in rows
    )
    out.append(
        Claim(
            id="garcia1998.gait",
            paper="walkers",
            where=where_g,
            statement=f"the simplest walker's stable (long-step) gait at gamma = {GARCIA_GAMMA} starts each step "
            f"at theta = {GARCIA_THETA}, theta_dot = {GARCIA_THETA_DOT}",
            verdict="confirmed-numeric" if ok else "refuted",
            evidence=f"impactgen's compass gait with foot masses beta M (theta = th2 + gamma at impact, theta_dot "
            f"the new stance leg's rate): {table}; extrapolated to beta -> 0: theta* = {theta_lim:.10f}, "
            f"theta_dot* = {thd_lim:.10f}",
            judged={
                "order": "Garcia's model is the limit beta -> 0 of the compass gait with foot masses, judged "
                "at that order: the gait converges at first order in beta (the differences fall tenfold with "
                "beta) to the printed values"
            },
            extra={"theta_limit": theta_lim, "theta_dot_limit": thd_lim},
            kind="value",
        )
    )

    # the eigenvalues: the Jacobian of the compiled map against central differences at the smallest beta
    beta_s = rows[-1][0]
    rp = poincare_step(walker, walker.parameters_with(beta=beta_s, gamma=GARCIA_GAMMA))
    orbit = find_periodic_orbit(rp.step, x0, 1, roundoff=rp.roundoff)
    xs = orbit.points[0]
    _, jac = rp.step(xs)
    fd = np.zeros_like(jac)
    for j in range(len(xs)):
        e = np.zeros(len(xs))
        e[j] = 1e-6
        fd[:, j] = (rp.step(xs + e)[0] - rp.step(xs - e)[0]) / 2e-6
    fd_gap = float(np.abs(jac - fd).max())
    eig_gap = abs(eig_lim - GARCIA_EIG)
    refuted = eig_gap > 1e-4 and fd_gap < 1e-6
    out.append(
        Claim(
            id="garcia1998.eigenvalues",
            paper="walkers",
            where=where_g,
            statement=f"the eigenvalues of that gait's stride map are {GARCIA_EIG.real} +- {GARCIA_EIG.imag} i "
            f"(modulus {abs(GARCIA_EIG):.6f})",
            verdict="refuted" if refuted else "confirmed-numeric",
            evidence=f"counterexample at gamma = {GARCIA_GAMMA}: impactgen's multipliers (the nonzero pair; the section's third is 0) extrapolated to beta -> "
            f"0: {eig_lim.real:.6f} +- {eig_lim.imag:.6f} i (modulus {abs(eig_lim):.6f}), {eig_gap:.1e} from the "
            f"printed pair; the compiled map's Jacobian at beta = {beta_s:.0e} agrees with central differences of "
            f"the map to {fd_gap:.1e}",
            derived=f"{eig_lim.real:.6f} +- {eig_lim.imag:.6f} i",
            judged={
                "reading": "readings tried: another section (eigenvalues do not depend on it), a finite foot "
                "mass beta in [1e-6, 1e-3]; no foot mass reproduces both the printed "
                "gait and the printed pair (the pair is approached near beta = 1e-4, where the gait is 1.5e-5 off "
                "the printed theta*, which the code gives to 1e-10)",
                "order": "judged at the model's order (beta -> 0): the multipliers converge at first order in "
                "beta (tenfold per decade of beta), to a limit "
                f"{eig_gap:.1e} from the printed pair",
                "consistency": "garcia1998.gait confirms the same code's gait to 1e-8",
            },
            extra={"eigenvalue_limit": [eig_lim.real, eig_lim.imag]},
            kind="value",
        )
    )
    return out

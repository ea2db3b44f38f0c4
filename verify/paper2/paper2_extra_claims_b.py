"""Paper 2, further claims of §IV-§VI: the PI law's low-gain property and rhythmic nature, the range of V_r_bar
for law (15), its saturation, and the mirror law's approximation of mu_dot.

Verdicts follow issue 13: strongest reading first, approximate models judged at their own order, unstated
parameters judged over stated ranges (``extra["judged"]``).  Exact billiard runs use :mod:`verify.paper2.wedge_sim`
(through :func:`verify.paper2.pi_control.simulate` and :func:`verify.paper2.energy_control.exact` with its saturation) at a
handful of points only; everything else is closed form or the vectorised small-angle map (14).
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import sympy as sp

from verify.claims import Check, Claim, General
from verify.paper2 import pi_control, wedge_sim
from verify.paper2.energy_control import approximate, exact
from verify.paper2.pi_control import E_N, E_R, TH, Orbit, simulate
from verify.paper2.wedge_control import EnergyPreserving, PIControl


def _claim(
    id_: str,
    paper: str,
    where: str,
    statement: str,
    verdict: str,
    evidence: str,
    derived: str,
    extra: dict[str, Any],
    **records: Any,
) -> Claim:
    """A :class:`Claim` whose ``extra["judged"]`` goes to the ``judged`` field (issue 13's record);
    ``records``: the kind and the rules' records (issue 32)."""
    extra = dict(extra)
    judged = {k: str(v) for k, v in extra.pop("judged", {}).items()}
    return Claim(id_, paper, where, statement, verdict, evidence, derived, extra, judged=judged, **records)


# --------------------------------------------------------------------------------------------------------------
# §IV: the PI law (13) along rays (k_P, k_I) = s (a, b)

RAYS = ((0.8, 0.2), (0.5, 0.1), (0.9, 0.4))  # inside the exact cone 0 < b < a/2, s = 1 inside k_P < 1
RAYS_OUTSIDE = ((0.2, 0.3), (0.4, 0.2))  # b > a/2 and b = a/2: never stable along the ray
SCALES = (1.0, 0.25, 0.05)
BASIN_SIZES = (0.1, 0.4)
BASIN_SEEDS = 20
LIN_SCALES = (1.0, 0.25, 0.05, 0.01)


def _ray_interval(pi: PIControl, cond: Any, a: float, b: float) -> sp.Set:
    """The set of s > 0 with (k_P, k_I) = s (a, b) inside the region ``cond`` (solved exactly in s)."""
    s = sp.Symbol("s", positive=True)
    c = cond.xreplace({pi.k_P: s * sp.nsimplify(a), pi.k_I: s * sp.nsimplify(b)})
    if c == sp.true:
        return sp.Interval.open(0, sp.oo)
    if c == sp.false:
        return sp.EmptySet
    out: sp.Set = sp.Interval.open(0, sp.oo)
    for part in c.args if isinstance(c, sp.And) else (c,):
        if part != sp.true:
            out = out.intersect(sp.solve_univariate_inequality(part, s, relational=False))
    return out


def _rho(a_num: Any, kp: float, ki: float) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(a_num(kp, ki), dtype=float)))))


def _linear_transient(a_num: Any, kp: float, ki: float, steps: int = 40000) -> dict[str, float]:
    """Peaks of |delta phi| and of R_bar |mu_dot| (both edges) along the linearisation (g = 1) from a unit error
    of V_n on either edge (the worse of the two), per unit initial error."""
    a = np.asarray(a_num(kp, ki), dtype=float)
    peak_phi = peak_u = 0.0
    for x0 in (np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])):
        x = x0.copy()
        for _ in range(steps):
            u = max(abs(kp * x[1] + ki * x[0]), abs(kp * x[2]))  # R_bar |mu_dot| of (13) at g = 1
            peak_u = max(peak_u, u)
            x = a @ x
            peak_phi = max(peak_phi, abs(x[0]))
            if np.max(np.abs(x)) < 1e-6:
                break
    return {"phi": peak_phi, "mu_dot": peak_u}


@cache
def pi_low_gain_analysis() -> dict[str, Any]:
    pi = PIControl()
    a_num = sp.lambdify([pi.k_P, pi.k_I], pi.A.xreplace({pi.g: 1}), "numpy")
    rays: dict[tuple[float, float], dict[str, Any]] = {}
    for a, b in RAYS + RAYS_OUTSIDE:
        exact_iv = _ray_interval(pi, pi.simple_region, a, b)
        paper_iv = _ray_interval(pi, pi.paper_region, a, b)
        s_max = float(exact_iv.sup) if exact_iv != sp.EmptySet else 0.0
        # Cross-check the interval with eigenvalue moduli on a grid of s.
        grid = np.linspace(0.01, 1.5, 150) / max(a, b)
        rhos = [(s, _rho(a_num, s * a, s * b)) for s in grid]
        decided = [(s, r) for s, r in rhos if abs(r - 1) > 1e-9]  # on b = a/2 the moduli are exactly 1
        agree = sum((r < 1) == bool(exact_iv.contains(sp.Float(s))) for s, r in decided)
        rays[(a, b)] = {
            "exact": exact_iv,
            "paper": paper_iv,
            "s_max": s_max,
            "margins": {s: (s_max / s if s_max else 0.0) for s in SCALES},
            "rho": {s: _rho(a_num, s * a, s * b) for s in SCALES},
            "grid": (agree, len(decided)),
        }
    orbit = Orbit()
    basins = {
        (a, b): {
            size: {
                s: sum(
                    simulate(s * a, s * b, orbit, size, impacts=8000, seed=i) == "converges" for i in range(BASIN_SEEDS)
                )
                / BASIN_SEEDS
                for s in SCALES
            }
            for size in BASIN_SIZES
        }
        for a, b in RAYS[:2]
    }
    a0, b0 = RAYS[1]
    transient = {s: _linear_transient(a_num, s * a0, s * b0) for s in LIN_SCALES}
    # |mu_dot| from the law's formula: homogeneous of degree 1 in s.
    s, dv, dphi, dvb = sp.symbols("s dV dphi dV_b", real=True)
    a_s, b_s = sp.symbols("a b", positive=True)
    mud2 = -(pi.k_P / pi.R_bar) * dv - (pi.g * pi.k_I / pi.R_bar) * dphi
    mud1 = -(pi.k_P / pi.R_bar) * dvb
    on_ray = {pi.k_P: s * a_s, pi.k_I: s * b_s}
    homogeneous = all(
        sp.simplify(m.xreplace(on_ray) - s * m.xreplace({pi.k_P: a_s, pi.k_I: b_s})) == 0 for m in (mud2, mud1)
    )
    return {
        "pi": pi,
        "rays": rays,
        "basins": basins,
        "transient": transient,
        "homogeneous": homogeneous,
        "orbit": orbit,
    }


def pi_low_gain() -> Claim:
    an = pi_low_gain_analysis()
    rays = an["rays"]
    inside_ok = all(
        rays[r]["s_max"] == 1 / r[0]
        and all(rays[r]["margins"][s] > rays[r]["margins"][t] for s, t in zip(SCALES[1:], SCALES[:-1], strict=True))
        for r in RAYS
    )
    outside_empty = all(rays[r]["exact"] == sp.EmptySet for r in RAYS_OUTSIDE)
    grid_ok = all(v["grid"][0] == v["grid"][1] for v in rays.values())
    gain_margin_ok = inside_ok and outside_empty and grid_ok
    basins = an["basins"]
    ratios = [row[SCALES[-1]] / row[SCALES[0]] for by_size in basins.values() for row in by_size.values()]
    shrinks = all(row[SCALES[-1]] < row[SCALES[0]] for by_size in basins.values() for row in by_size.values())
    tr = an["transient"]
    phi_growth = tr[LIN_SCALES[-1]]["phi"] / tr[LIN_SCALES[0]]["phi"]
    mud_shrink = tr[LIN_SCALES[-1]]["mu_dot"] / tr[LIN_SCALES[0]]["mu_dot"]
    span = np.log(LIN_SCALES[0] / LIN_SCALES[-1])
    mud_exp, phi_exp = -np.log(mud_shrink) / span, np.log(phi_growth) / span  # fitted powers of s
    rho_gap = max(abs(rays[r]["rho"][SCALES[-1]] - (1 - SCALES[-1] * (r[0] - 2 * r[1]))) for r in RAYS)
    mud_ok = an["homogeneous"] and all(
        tr[s]["mu_dot"] < tr[t]["mu_dot"] for s, t in zip(LIN_SCALES[1:], LIN_SCALES[:-1], strict=True)
    )
    verdict = "refuted" if (gain_margin_ok and mud_ok and shrinks) else "not-checkable"
    ray_text = "; ".join(
        f"ray {r}: stable for s in {v['exact']} (paper's region: {v['paper']}), gain margin s_max/s = "
        + ", ".join(f"{m:.3g} at s = {s}" for s, m in v["margins"].items())
        + f", spectral radius {', '.join(f'{x:.4f}' for x in v['rho'].values())}"
        for r, v in rays.items()
        if r in RAYS
    )
    grid_text = ", ".join(f"{r}: {v['grid'][0]}/{v['grid'][1]}" for r, v in rays.items())
    out_text = "; ".join(f"ray {r}: exact {rays[r]['exact']}, paper's region {rays[r]['paper']}" for r in RAYS_OUTSIDE)
    basin_text = "; ".join(
        f"ray {r}, perturbation {size}: " + ", ".join(f"s = {s}: {100 * f:.0f}%" for s, f in row.items())
        for r, by_size in basins.items()
        for size, row in by_size.items()
    )
    tr_text = ", ".join(f"s = {s}: {v['phi']:.3g} / {v['mu_dot']:.3g}" for s, v in tr.items())
    o = an["orbit"]
    return _claim(
        "paper2.sec4.pi_low_gain",
        "paper2",
        "§IV, after eq. (13)",
        "low-gain property of (13): the size of the basin of attraction and the gain margin increase as k_P and k_I "
        "are lowered; so the basin can be made large and an arbitrarily low bound imposed on |mu_dot|",
        verdict,
        "Reading: the gains are lowered together along a ray (k_P, k_I) = s (a, b), s -> 0 (lowering one gain alone "
        "leaves the cone 0 < k_I < k_P/2, e.g. k_P -> 0 at fixed k_I); gain margin = the factor kappa by which the "
        "control mu_dot may be multiplied, which for (13) is the same ray scaling. (1) Gain margin, CONFIRMED: on the "
        "exact Jury region 0 < k_I < k_P/2, k_P < 1 (verify.paper2.stability_claims) the ray is stable exactly for "
        "0 < s < 1/a when b < a/2, so the margin is 1/k_P -> infinity as s -> 0 (the lower margin is 0: any kappa in "
        f"(0, 1) keeps stability); {ray_text} (eigenvalue moduli on 150 s-values per ray, those with modulus "
        f"not within 1e-9 of 1, agree with the intervals: {grid_text}); "
        f"rays with b >= a/2 are never stable, for any s: {out_text}, so the statement holds only for rays inside "
        "the cone (the paper's printed region would wrongly admit them for small s). The price: the spectral radius "
        f"tends to 1 as 1 - s (a - 2b) (at s = {SCALES[-1]} within {rho_gap:.1e} of it on every ray), so convergence "
        "slows as 1/s. (2) |mu_dot| bound, CONFIRMED: the law is "
        "homogeneous of degree 1 in s at every state (|mu_dot| <= s (a |dV| + g b |dphi|)/R_bar, checked "
        "symbolically), and along the linearised closed loop from a unit V_n error (ray (0.5, 0.1), g = 1) the peak "
        f"|dphi| / peak R_bar |mu_dot| are {tr_text}: the peak control falls as s^{mud_exp:.2f} (ratio "
        f"{mud_shrink:.3g} from s = {LIN_SCALES[0]} to {LIN_SCALES[-1]}). (3) Basin, REFUTED: at mu = 0 the model (12) is exact (flights of "
        "the square wedge and the moving-edge impact rule (6) are exact), so its basin is the exact billiard's; "
        f"fraction of {BASIN_SEEDS} random normal perturbations of (V_r, V_n, phi) (same seeds for each s) from which "
        f"the exact billiard (verify.paper2.pi_control.simulate, orbit V_bar = {o.V_bar}, phi_bar = {o.phi_bar}, g = {o.g}, "
        f"8000 impacts) converges: {basin_text}. The basin shrinks as s decreases on every ray and size tried "
        f"(fraction at s = {SCALES[-1]} over that at s = 1: median {float(np.median(ratios)):.2f}, worst "
        f"{min(ratios):.2f}). Cause: the uncontrolled square billiard has a double eigenvalue 1 (phase drift "
        "phi' = phi + (2/g)(|V_n[k]| - |V_n[k-1]|)); the low-gain loop corrects the energies slowly, the phase "
        f"excursion per unit error grows as s^-{phi_exp:.2f} (x{phi_growth:.3g} from s = {LIN_SCALES[0]} to "
        f"{LIN_SCALES[-1]} above), so the phase leaves 0 < phi < 2 V_bar/g (impacts stop alternating, R < 0) from "
        "ever smaller perturbations. Counterexample: ray (0.5, 0.1), perturbation 0.4: "
        f"{100 * basins[(0.5, 0.1)][0.4][1.0]:.0f}% at s = 1, {100 * basins[(0.5, 0.1)][0.4][SCALES[-1]]:.0f}% at "
        f"s = {SCALES[-1]}. The larger gain margin does tolerate the state-dependent gain R[k+2]/R_bar, but the "
        "basin is bounded by the phase domain, not by that gain.",
        f"gain margin 1/k_P on rays with b < a/2; basin at s = {SCALES[-1]} over s = 1: median "
        f"{float(np.median(ratios)):.2f}",
        {
            "judged": {
                "reading": "gains lowered along rays (k_P, k_I) = s (a, b); gain margin = multiplicative factor on "
                "mu_dot; basin readings tried: (i) the exact billiard's (model (12) is exact at mu = 0) in the "
                "alternating-impact regime: shrinks; (ii) the linearised (12)-(13) (R[k+2] frozen at R_bar) kept in "
                f"the domain 0 < phi < 2 V_bar/g: its peak phase excursion per unit error grows as s^-{phi_exp:.2f} "
                "(fitted above), so that set shrinks too; no reading found in which the basin grows",
                "order": "gain margin: exact Jury region of the linearisation; basin: exact billiard",
                "range": f"rays {list(RAYS)} (and {list(RAYS_OUTSIDE)} outside the cone), s in {list(SCALES)}, "
                f"perturbation sizes {list(BASIN_SIZES)}",
                "direction": "gain margin increases as s decreases and decreases as s increases (strictly); "
                "basin decreases as s decreases",
                "consistency": "uses the exact region of paper2.eq13.stability_region (0 < k_I < k_P/2, k_P < 1), "
                "which refutes the printed (1 - k_P)/2 bound; basin on the same exact simulator",
                "typical": f"basin fraction at s = {SCALES[-1]} over s = 1: median {float(np.median(ratios)):.2f}, "
                f"worst {min(ratios):.2f}",
            },
            "gain_margin_confirmed": gain_margin_ok,
            "mu_dot_bound_confirmed": mud_ok,
            "basin_shrinks": shrinks,
            "basin_low_gain": {
                f"{r[0]},{r[1]}": {str(size): {str(s): f for s, f in row.items()} for size, row in by.items()}
                for r, by in basins.items()
            },
            "basin_ratio_median": float(np.median(ratios)),
            "basin_ratio_worst": float(min(ratios)),
            "s_max": {f"{r[0]},{r[1]}": v["s_max"] for r, v in rays.items()},
            "peak_mu_dot_ratio": mud_shrink,
            "peak_phi_ratio": phi_growth,
        },
        kind="general",
        general=General(
            range=f"gains lowered along rays (k_P, k_I) = s (a, b), s -> 0, inside the exact cone; checked rays "
            f"{list(RAYS)}, s in {list(SCALES)}",
            paper_case="none: §IV gives no gains, orbit or simulation of law (13)",
            included=False,
            holds_at_paper_case=None,
            holds="the gain margin grows and |mu_dot| falls as s decreases, on every ray inside the cone",
            fails=f"the basin shrinks as s decreases on every ray and perturbation size tried (median ratio "
            f"{float(np.median(ratios)):.2f} from s = 1 to {SCALES[-1]})"
            if shrinks
            else "",
        ),
        checks=tuple(Check(f"eigenvalue moduli along ray {r}", v["grid"][1], v["grid"][0]) for r, v in rays.items()),
    )


# --------------------------------------------------------------------------------------------------------------
# §IV: the law (13) needs only the impact times


def _recorded_pi_run(
    k_p: float, k_i: float, orbit: Orbit, perturbation: float = 0.05, impacts: int = 60, seed: int = 1
) -> dict[str, np.ndarray]:
    """The exact billiard under law (13), as in :func:`verify.paper2.pi_control.simulate`, recording every impact:
    absolute time, edge (+1 right = PI edge, -1 left), signed post-impact V_n, R = |p|/cos(theta) and mu_dot."""
    p, v, hist, _ = pi_control.start(orbit, perturbation, seed)
    edge = "right"
    t = 0.0
    rec: dict[str, list[float]] = {"t": [], "edge": [], "V": [], "R": [], "mud": [], "law_V": [], "law_phi": []}
    for _ in range(impacts):
        vn_old, phi_old = hist["left" if edge == "right" else "right"]
        hit, target, mud = pi_control.controlled_impact(p, v, edge, hist, k_p, k_i, orbit)
        if hit is None or hit.edge != target:
            raise RuntimeError("impacts stopped alternating in the recorded run")
        t += hit.t
        vn_new = float(hit.v_plus @ E_N[target]) / np.sin(TH)
        rec["t"].append(t)
        rec["edge"].append(1.0 if target == "right" else -1.0)
        rec["V"].append(vn_new)
        rec["R"].append(float(np.linalg.norm(hit.p)) / np.cos(TH))
        rec["mud"].append(mud)
        rec["law_V"].append(vn_old)
        rec["law_phi"].append(phi_old)
        hist[target] = (vn_new, hit.t)
        p, v, edge = hit.p, hit.v_plus, target
    return {k: np.array(x) for k, x in rec.items()}


@cache
def impact_times_analysis() -> dict[str, Any]:
    pi = PIControl()
    g, kp, ki, rb, vb, phib = pi.g, pi.k_P, pi.k_I, pi.R_bar, pi.V_bar, pi.phi_bar
    tm1, t0, t1, t2 = sp.symbols("t_km1 t_k t_kp1 t_kp2", real=True)
    # (13) with V_n[k] = (g/2)(t[k+2] - t[k]) > 0, V_n[k-1] = -(g/2)(t[k+1] - t[k-1]) < 0, phi[k] = t[k] - t[k-1].
    mud2 = -(kp / rb) * (g * (t2 - t0) / 2 - vb) - (g * ki / rb) * ((t0 - tm1) - phib)
    mud1 = -(kp / rb) * (-g * (t1 - tm1) / 2 + vb)
    allowed = {tm1, t0, t1, t2, g, kp, ki, rb, vb, phib}
    symbolic_ok = (mud2.free_symbols | mud1.free_symbols) <= allowed
    orbit = Orbit()
    run = _recorded_pi_run(0.5, 0.1, orbit)
    tt, ed, vv, rr, md = run["t"], run["edge"], run["V"], run["R"], run["mud"]
    gf = orbit.g
    # Time equation t[j+2] - t[j] = (2/g)|V_n[j]| on the exact billiard.
    time_eq = float(np.max(np.abs((tt[2:] - tt[:-2]) - 2 * np.abs(vv[:-2]) / gf)))
    # The law evaluated from impact times (the instantaneous reading: t[j] is known at impact j).
    j = np.arange(3, len(tt))
    vn_from_t = gf * (tt[j] - tt[j - 2]) / 2  # |V_n[j-2]|
    phi_from_t = tt[j - 2] - tt[j - 3]  # phi[j-2], the time from the other edge's impact to impact j-2
    law_t = np.where(
        ed[j] > 0,
        -(0.5 / orbit.R_bar) * (vn_from_t - orbit.V_bar) - (gf * 0.1 / orbit.R_bar) * (phi_from_t - orbit.phi_bar),
        -(0.5 / orbit.R_bar) * (-vn_from_t + orbit.V_bar),
    )
    law_err = float(np.max(np.abs(law_t - md[j])))
    # Strictly causal reading: before impact j only t[..j-1] and the controller's own past mu_dot are known.
    # R[i] = |V_n[i-1]| phi[i] - g phi[i]^2/2 (the other oscillator's height), |V_n[i-1]| = (g/2)(t[i+1] - t[i-1]).
    i = np.arange(1, len(tt) - 1)
    r_from_t = gf * (tt[i + 1] - tt[i - 1]) / 2 * (tt[i] - tt[i - 1]) - gf * (tt[i] - tt[i - 1]) ** 2 / 2
    r_err = float(np.max(np.abs(r_from_t - rr[i])))
    k = np.arange(2, len(tt))
    causal_v = np.abs(vv[k - 2]) + 2 * rr[k] * md[k] * ed[k]  # |V_n[k]| = |V_n[k-2]| + 2 R[k] mu_dot[k] sign
    causal_err = float(np.max(np.abs(causal_v - np.abs(vv[k]))))
    return {
        "symbolic_ok": symbolic_ok,
        "mud2": mud2,
        "mud1": mud1,
        "time_eq": time_eq,
        "law_err": law_err,
        "r_err": r_err,
        "causal_err": causal_err,
        "impacts": len(tt),
    }


def impact_times_only() -> Claim:
    a = impact_times_analysis()
    ok = a["symbolic_ok"] and a["time_eq"] < 1e-9 and a["law_err"] < 1e-9 and a["r_err"] < 1e-9
    ok = ok and a["causal_err"] < 1e-9
    return _claim(
        "paper2.sec4.impact_times_only",
        "paper2",
        "§IV, after eq. (13)",
        "by the time equation t[k+2] - t[k] = (2/g)|V_n[k]| the law (13) can be rewritten as a function of the "
        "sequence of impact times t[k] as sole feedback information",
        "confirmed-symbolic" if ok else "refuted",
        "The printed time equation has '2/q'; read as 2/g (§III's bouncing-ball map t[k_i+1] = t[k_i] + (2/g)V_i; "
        "the 'q' is the same OCR/typesetting confusion as in eq. (10)). Reading 1 (discrete-time law, the value "
        "mu_dot[j] at impact j may use t[j] itself): substituting V_n[k] = (g/2)(t[k+2] - t[k]), "
        "V_n[k-1] = -(g/2)(t[k+1] - t[k-1]) and phi[k] = t[k] - t[k-1] into (13) gives "
        f"mu_dot[k+2] = {sp.sstr(a['mud2'])}, mu_dot[k+1] = {sp.sstr(a['mud1'])}: only impact times and the "
        "constants g, k_P, k_I, R_bar, V_bar, phi_bar (checked symbolically). Reading 2 (strictly causal: before "
        "impact j only t[..j-1] and the controller's own past outputs): |V_n[k]| = |V_n[k-2]| +- 2 R[k] mu_dot[k] "
        "with |V_n[k-2]| = (g/2)(t[k] - t[k-2]) and R[k] = |V_n[k-1]| phi[k] - g phi[k]^2/2, "
        "|V_n[k-1]| = (g/2)(t[k+1] - t[k-1]) (the other oscillator's height at t[k]), all known before t[k+2]; so "
        "this reading also holds, with the controller's memory of its own mu_dot. Exact billiard "
        f"(verify.paper2.wedge_sim, law (13) at (k_P, k_I) = (0.5, 0.1), {a['impacts']} impacts from a 0.05 "
        f"perturbation): time equation residual {a['time_eq']:.1e}; the law evaluated from impact times equals the "
        f"applied mu_dot to {a['law_err']:.1e}; R[k] from impact times equals |p|/cos(theta) to {a['r_err']:.1e}; "
        f"the causal reconstruction of |V_n[k]| is exact to {a['causal_err']:.1e}. Holds for mu = 0 (momentum "
        "control only), where the two impact oscillators fly exactly as bouncing balls.",
        str(a["mud2"]),
        {
            "judged": {
                "reading": "'q' in the time equation read as g; reading 1: mu_dot[j] may depend on t[j]; reading 2: "
                "strictly causal with the controller's own past outputs; both hold",
                "order": "exact at mu = 0 (model (12) is the exact square billiard with momentum control)",
                "consistency": "eq. (10)'s phase phi[k] = t[k] - t[k-1] as in paper2.eq10.phase; the law as read "
                "in paper2.eq13.stability_region (P on both edges, I on the edge of impact k+2)",
            },
            "time_equation_residual": a["time_eq"],
            "law_from_times_error": a["law_err"],
            "causal_reconstruction_error": a["causal_err"],
        },
        kind="formula",
    )


# --------------------------------------------------------------------------------------------------------------
# §V: the range of V_r_bar

VR_FRACTIONS = (-1.0, -0.95, -0.5, -0.1, 0.0, 0.1, 0.5, 0.95, 1.0)
E_SIM = 5.5  # the paper's simulation: |V_n_bar| = sqrt(11)


def _rho_cl(acl_num: Any, eps: float, vn_bar: float, vr_bar: float) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(acl_num(eps, vn_bar, vr_bar), dtype=float)))))


@cache
def vr_bound_analysis() -> dict[str, Any]:
    ep = EnergyPreserving()
    # Energy (1) on the impacted edge: position r e_r, height r cos(theta); V_r = v_r/cos, V_n = v_n/sin, R = r/cos.
    th, g, big_r, vr, vn, e = sp.symbols("theta g R V_r V_n E", positive=True)
    energy = sp.Rational(1, 2) * ((vr * sp.cos(th)) ** 2 + (vn * sp.sin(th)) ** 2) + g * big_r * sp.cos(th) ** 2
    (r_sol,) = sp.solve(sp.Eq(energy.subs(th, sp.pi / 4), e), big_r)
    r_bar = sp.simplify(r_sol.subs(vn, sp.sqrt(2 * e)))
    vr_real = sp.Symbol("V_r_bar", real=True)
    range_set = sp.solve_univariate_inequality(r_bar.subs(vr, vr_real) >= 0, vr_real, relational=False)
    phi_bar = (sp.sqrt(2 * e) - vr_real) / g  # eq. (10)
    phi_ends = [sp.simplify(phi_bar.subs(vr_real, x)) for x in (-sp.sqrt(2 * e), sp.sqrt(2 * e))]
    # Law (15) on map (14) over the range, eigenvalue moduli on a grid of eps.
    acl = {s: sp.lambdify([ep.epsilon, ep.V_n_bar, ep.V_r_bar], ep.closed_loop(s), "numpy") for s in (-1, 1)}
    vnb = float(np.sqrt(2 * E_SIM))
    eps_grid = np.linspace(0.001, 0.6, 600)
    stab: dict[float, tuple[float, float] | None] = {}
    for f in VR_FRACTIONS:
        vrb = f * vnb
        sgn = 1 if vrb > 0 else -1
        ok = [e_ for e_ in eps_grid if _rho_cl(acl[sgn], e_, vnb, vrb) < 1 - 1e-12]
        stab[f] = (float(min(ok)), float(max(ok))) if ok else None

    exact_runs = {f: exact(vnb + 0.02, f * vnb + 0.02, E_SIM, 0.1, f * vnb) for f in (-0.95, 0.95)}
    ends = {
        x: ep.epsilon_interval(sp.sqrt(2 * ep.E).subs(ep.E, sp.Rational(11, 2)), x) for x in (-sp.sqrt(11), sp.sqrt(11))
    }
    return {
        "R_bar": r_bar,
        "range": range_set,
        "phi_ends": phi_ends,
        "stab": stab,
        "ends": ends,
        "vn_bar": vnb,
        "exact": exact_runs,
    }


def vr_bound() -> Claim:
    a = vr_bound_analysis()
    e = sp.Symbol("E", positive=True)
    range_ok = a["range"] == sp.Interval(-sp.sqrt(2 * e), sp.sqrt(2 * e))
    stab = a["stab"]
    interior_ok = all(stab[f] is not None for f in VR_FRACTIONS if f != 0.0) and stab[0.0] is None
    ok = range_ok and interior_ok
    stab_text = ", ".join(f"{f:+.2f}: " + (f"({iv[0]:.3f}, {iv[1]:.3f})" if iv else "none") for f, iv in stab.items())
    return _claim(
        "paper2.sec5.vr_bound",
        "paper2",
        "§V, before eq. (15)",
        "the equilibria stabilised by (15) are V_n_bar = sqrt(2E), -sqrt(2E) <= V_r_bar <= sqrt(2E)",
        "confirmed-symbolic" if ok else "refuted",
        "Energy (1) at an impact on the edge (position r e_r, height r cos(theta), V_r = v_r/cos, V_n = v_n/sin, "
        f"R = r/cos) at theta = pi/4 gives, with V_n = sqrt(2E), R_bar = {sp.sstr(a['R_bar'])}; R_bar >= 0 (impact "
        f"on the edge, above the vertex) holds exactly for V_r_bar in {a['range']}: the printed bound is the range "
        "of period-two orbits on the energy level. Equivalently, by eq. (10), phi_bar = (V_n_bar - V_r_bar)/g, and "
        "0 <= phi_bar <= 2 V_n_bar/g (§IV's condition) is the same interval. Both ends: at V_r_bar = -sqrt(2E) "
        f"and +sqrt(2E), R_bar = 0 and phi_bar = {sp.sstr(a['phi_ends'][0])} resp. {sp.sstr(a['phi_ends'][1])}: "
        "the ball strikes the vertex and the two impacts coincide, a degenerate (corner) orbit of the real "
        "billiard; beyond them R_bar < 0 (no orbit). The map (14) has no R in it and stays defined at the ends; "
        f"there law (15) stabilises for eps in {a['ends'][-sp.sqrt(11)]} (V_r_bar = -sqrt(11)) and "
        f"{a['ends'][sp.sqrt(11)]} (V_r_bar = +sqrt(11)), E = 11/2. Across the range (V_r_bar/sqrt(2E): "
        f"stabilising eps on a 600-point grid in (0, 0.6]): {stab_text}; none at V_r_bar = 0 (the excluded, "
        "non-stabilisable point). Exact billiard near the ends (eps = 0.1, perturbation 0.02): "
        + ", ".join(f"V_r_bar = {f:+.2f} sqrt(2E): {r}" for f, r in a["exact"].items())
        + ". So the bound holds as stated on the model (14), with the closed ends meaningful "
        "only as the limit of corner orbits for the billiard (strict inequalities there).",
        sp.sstr(a["range"]),
        {
            "judged": {
                "reading": "the range of V_r_bar for which the period-two orbit exists on the energy level "
                "(R_bar >= 0), and law (15) stabilises the map (14) there",
                "order": "small-angle map (14) for the stabilisation; exact geometry for R_bar >= 0",
                "range": f"E = 11/2, V_r_bar/sqrt(2E) in {list(VR_FRACTIONS)}, eps in (0, 0.6]",
                "direction": "inside the bound R_bar >= 0 and an eps exists (except V_r_bar = 0); outside it "
                "R_bar < 0 (no orbit)",
                "consistency": "the same range as paper2.sec4.equilibrium_range's 0 < phi_bar < 2 V_bar/g (open there; "
                "the closed ends here are its R = 0 vertex orbits); the V_r_bar = 0 exclusion agrees with "
                "paper2.eq15.stabilizable_except_Vr0; the "
                "eps interval at V_r_bar = -1.7 is paper2.eq15.stabilizing_epsilon's",
            },
            "stabilising_eps": {str(f): (list(iv) if iv else None) for f, iv in stab.items()},
            "exact_near_ends": {str(f): r for f, r in a["exact"].items()},
        },
        kind="general",
        general=General(
            range="V_r_bar in [-sqrt(2E), sqrt(2E)] at every energy E > 0 (symbolic); stabilising eps checked at "
            f"V_r_bar/sqrt(2E) in {list(VR_FRACTIONS)}, E = 11/2",
            paper_case="V_r_bar = -1.7 at E = 5.5 (the simulation's orbit; its eps interval is "
            "paper2.eq15.stabilizing_epsilon's)",
            included=bool(range_ok),
            holds_at_paper_case=bool(range_ok and -sp.sqrt(11) <= sp.Rational(-17, 10) <= sp.sqrt(11)),
            holds="the whole closed range on the model (14), V_r_bar = 0 excluded",
            fails="" if ok else "the range or the stabilising eps differ",
        ),
    )


# --------------------------------------------------------------------------------------------------------------
# §V: saturation of law (15)

MU_BARS = (0.001, 0.005, 0.02, 0.1)
SAT_EPS = (0.05, 0.1)
VR_SIM = -1.7


def approximate_sat(
    vn0: np.ndarray, vr0: np.ndarray, energy: float, eps: float, vr_bar: float, mu_bar: float, steps: int = 20000
) -> np.ndarray:
    """Map (14) with the saturated law (15): :func:`verify.paper2.energy_control.approximate`."""
    return approximate(vn0, vr0, energy, eps, vr_bar, steps, mu_bar=mu_bar)


def exact_sat(
    vn0: float, vr0: float, energy: float, eps: float, vr_bar: float, mu_bar: float, pairs: int = 4000
) -> str:
    """:func:`verify.paper2.energy_control.exact` with the saturated law (the right edge really rotated by -mu)."""
    return exact(vn0, vr0, energy, eps, vr_bar, pairs, mu_bar=mu_bar)


@cache
def saturation_analysis() -> dict[str, Any]:
    # Symbolic: sat(u) = u for |u| < mu_bar, so d sat(K dx)/d dx at dx = 0 is K for every mu_bar > 0.
    u = sp.Symbol("u", real=True)
    mb = sp.Symbol("mu_bar", positive=True)
    sat = sp.Piecewise((-mb, u < -mb), (mb, u > mb), (u, True))
    slope0 = sp.diff(sat, u).subs(u, 0)
    lin_same = sp.simplify(slope0) == 1 and sp.simplify(sat.subs(u, 0)) == 0
    e_f = E_SIM
    vnb = float(np.sqrt(2 * e_f))
    vn, vr = np.meshgrid(np.linspace(0.05, np.sqrt(4 * e_f), 30), np.linspace(-np.sqrt(4 * e_f), np.sqrt(4 * e_f), 30))
    mask = vn**2 + vr**2 <= 4 * e_f
    local: dict[tuple[float, float], bool] = {}
    tiny: dict[tuple[float, float], bool] = {}
    basin: dict[tuple[float, float], float] = {}
    fig4: dict[tuple[float, float], bool] = {}
    for eps in SAT_EPS:
        for mub in (*MU_BARS, np.inf):
            local[(eps, mub)] = bool(
                approximate_sat(np.array([vnb + 0.05]), np.array([VR_SIM + 0.05]), e_f, eps, VR_SIM, mub)[0]
            )
            tiny[(eps, mub)] = bool(
                approximate_sat(np.array([vnb + 1e-3]), np.array([VR_SIM + 1e-3]), e_f, eps, VR_SIM, mub)[0]
            )
            basin[(eps, mub)] = float(approximate_sat(vn[mask], vr[mask], e_f, eps, VR_SIM, mub).mean())
            fig4[(eps, mub)] = bool(approximate_sat(np.array([3.25]), np.array([-3.25]), e_f, eps, VR_SIM, mub)[0])
    exact_runs = {
        (0.1, 0.02, "perturbation 0.05"): exact_sat(vnb + 0.05, VR_SIM + 0.05, e_f, 0.1, VR_SIM, 0.02),
        (0.1, 0.005, "perturbation 0.05"): exact_sat(vnb + 0.05, VR_SIM + 0.05, e_f, 0.1, VR_SIM, 0.005),
        (0.05, 0.02, "Fig. 4 start"): exact_sat(3.25, -3.25, e_f, 0.05, VR_SIM, 0.02),
        (0.1, 0.001, "perturbation 0.001"): exact_sat(vnb + 1e-3, VR_SIM + 1e-3, e_f, 0.1, VR_SIM, 0.001),
    }
    return {
        "lin_same": lin_same,
        "local": local,
        "tiny": tiny,
        "basin": basin,
        "fig4": fig4,
        "exact": exact_runs,
        "n_basin": int(mask.sum()),
    }


def saturation() -> Claim:
    a = saturation_analysis()
    tiny_ok = all(a["tiny"].values())
    local_fail = [k for k, v in a["local"].items() if not v]
    exact_ok = all(r == "converges" for r in a["exact"].values())
    ok = a["lin_same"] and tiny_ok

    def mb_text(m: float) -> str:
        return "none" if m == np.inf else f"{m}"

    local_text = ", ".join(
        f"(eps {e}, mu_bar {mb_text(m)}): {'yes' if v else 'no'}" for (e, m), v in a["local"].items()
    )
    basin_text = ", ".join(f"(eps {e}, mu_bar {mb_text(m)}): {100 * v:.1f}%" for (e, m), v in a["basin"].items())
    fig_text = ", ".join(f"(eps {e}, mu_bar {mb_text(m)}): {'yes' if v else 'no'}" for (e, m), v in a["fig4"].items())
    ex_text = "; ".join(f"eps {e}, mu_bar {m}, {w}: {r}" for (e, m, w), r in a["exact"].items())
    return _claim(
        "paper2.sec5.saturation",
        "paper2",
        "§V, after eq. (15)",
        "law (15) can be saturated at an arbitrarily small constant magnitude mu_bar > 0 (validating the small-angle "
        "assumption) and still stabilises",
        "confirmed-symbolic" if ok else "refuted",
        "Reading: local asymptotic stability of the orbit under mu = sat_mu_bar(law (15)). The equilibrium control "
        "is mu = 0, strictly inside the saturation for every mu_bar > 0, so near the orbit the saturated and "
        "unsaturated laws coincide and the closed-loop linearisation (hence the eps interval of "
        "paper2.eq15.stabilizing_epsilon) is unchanged (sat'(0) = 1, checked symbolically): confirmed at the model's "
        "order for every mu_bar > 0. Map (14), orbit V_n_bar = sqrt(11), V_r_bar = -1.7: from a 1e-3 perturbation "
        f"every (eps, mu_bar) tried converges ({sum(a['tiny'].values())}/{len(a['tiny'])}); from a 0.05 "
        f"perturbation: {local_text}"
        + (
            f" (the failures {[(e, m) for e, m in local_fail]} are outside the shrunken basin of a tiny mu_bar, not "
            "a loss of local stability)"
            if local_fail
            else ""
        )
        + ". What saturation changes is the basin (fraction of a 30 x 30 grid of the energy "
        f"level, {a['n_basin']} points, that converges within 20000 steps): {basin_text}; from the Fig. 4 start "
        f"(3.25, -3.25): {fig_text}. Exact billiard (edge really rotated, saturated law): {ex_text}"
        + (
            "."
            if exact_ok
            else " (not every exact run converges; the claim is judged on the model (14), where it holds)."
        ),
        "d sat(K dx)/d dx |_0 = K for all mu_bar > 0",
        {
            "judged": {
                "reading": "'still stabilises' = local asymptotic stability; saturation is inactive near the "
                "equilibrium (mu = 0 there)",
                "order": "small-angle map (14) (the model the law was designed on); exact billiard reported too",
                "range": f"mu_bar in {list(MU_BARS)} and unsaturated, eps in {list(SAT_EPS)}, orbit "
                "V_n_bar = sqrt(11), V_r_bar = -1.7",
                "consistency": "the unchanged linearisation is paper2.eq15.stabilizing_epsilon's; the basin "
                "without saturation is paper2.eq15.low_gain_basin's map (14) basin",
            },
            "saturated_basin": {f"{e},{m}": v for (e, m), v in a["basin"].items()},
            "exact_saturated": {f"{e},{m},{w}": r for (e, m, w), r in a["exact"].items()},
            "local_tiny_perturbation_all_converge": tiny_ok,
        },
        kind="general",
        general=General(
            range=f"every mu_bar > 0 (symbolic: sat'(0) = 1); simulated mu_bar in {list(MU_BARS)}, eps in {list(SAT_EPS)}",
            paper_case="the simulation's orbit |V_n_bar| = sqrt(11), V_r_bar = -1.7",
            included=True,
            holds_at_paper_case=bool(ok),
            holds="local asymptotic stability of the orbit for every mu_bar > 0 (the basin shrinks with mu_bar)",
            fails="" if ok else "a saturated law loses local stability",
        ),
        checks=(Check("1e-3 perturbations of the orbit, saturated", len(a["tiny"]), sum(a["tiny"].values())),),
    )


# --------------------------------------------------------------------------------------------------------------
# §VI: the mirror law and mu_dot = F_mudot


@cache
def mirror_rate_analysis() -> dict[str, Any]:
    # Dimensions by a change of time unit t = lam tau: angles (mu, beta, F_mu, F_mudot) do not scale.
    lam, tau = sp.symbols("lambda tau", positive=True)
    f_md, f_mu = sp.symbols("F_mudot F_mu", real=True)
    b = sp.Function("b")
    mu_tau = f_md * b(tau) + f_mu  # (16) written in the new time unit
    mudot_t = sp.diff(mu_tau, tau) / lam  # d/dt = (1/lam) d/dtau
    scaling_mudot = sp.simplify(mudot_t / sp.diff(mu_tau, tau))  # 1/lam: mu_dot has dimension 1/time
    scaling_f = sp.Integer(1)  # F_mudot = mu/beta-coefficient is dimensionless
    consistent = sp.simplify(scaling_mudot - scaling_f) == 0
    # beta_dot at impact: ball's polar-angle rate relative to the edge = v_n / r = alpha V_n / R (alpha = tan theta).
    orbit = Orbit()
    vr, vn = orbit.V_r, orbit.V_bar
    p = orbit.R_bar * np.cos(TH) * E_R["right"]
    v = vr * np.cos(TH) * E_R["right"] + vn * np.sin(TH) * E_N["right"]
    hit = wedge_sim.step(p, v, g=orbit.g, theta=TH, mu_r=0.0, mu_l=0.0, start="right")
    if hit is None:
        raise RuntimeError("no impact on the orbit")
    beta_dot_sim = abs(float(hit.p[0] * hit.v_minus[1] - hit.p[1] * hit.v_minus[0]) / float(hit.p @ hit.p))
    beta_dot_formula = orbit.V_bar / orbit.R_bar
    # The paper's simulation orbit in SI units: |V_n| = sqrt(11) m/s, V_r = -1.7 m/s, g = 9.81 m/s^2.
    g_si = 9.81
    r_si = (11 - 1.7**2) / (2 * g_si)
    beta_dot_si = np.sqrt(11) / r_si
    return {
        "scaling_mudot": scaling_mudot,
        "consistent": consistent,
        "beta_dot_sim": beta_dot_sim,
        "beta_dot_formula": beta_dot_formula,
        "beta_dot_si": float(beta_dot_si),
        "r_si": float(r_si),
        "orbit": orbit,
    }


def mirror_rate() -> Claim:
    a = mirror_rate_analysis()
    beta_ok = abs(a["beta_dot_sim"] - a["beta_dot_formula"]) < 1e-9
    ok = (not a["consistent"]) and beta_ok
    o = a["orbit"]
    return _claim(
        "paper2.sec6.mirror_rate",
        "paper2",
        "§VI, after eq. (16)",
        "the mirror law approximates the discrete nominal design mu[n+2] = F_mu(x[n]) and mu_dot[n+2] = F_mudot(x[n])",
        "corrected" if ok else "not-checkable",
        "In (16), mu(t) = F_mudot(x[n]) beta(t) + F_mu(x[n]) with mu and beta angles, so F_mudot is dimensionless, "
        "while mu_dot has dimension 1/time (under a change of time unit t = lambda tau, mu_dot scales by "
        f"{sp.sstr(a['scaling_mudot'])} and F_mudot by 1): 'mu_dot[n+2] = F_mudot(x[n])' is dimensionally "
        "inconsistent as printed. What (16) gives is mu_dot[n+2] = F_mudot(x[n]) beta_dot^-(t[n+2]) (the "
        "paper's own preceding line; paper2.sec6.mirror_law), and at an impact beta_dot = v_n/r = alpha V_n/R "
        f"(exact billiard check on the orbit V_bar = {o.V_bar}, phi_bar = {o.phi_bar}, g = {o.g}: "
        f"|beta_dot^-| = {a['beta_dot_sim']:.12g} against V_bar/R_bar = {a['beta_dot_formula']:.12g}). Readings "
        "tried: (a) literal, F_mudot the rate itself: fails on dimensions; (b) beta_dot ~ 1 in some normalisation: "
        "holds only in the time unit R_bar/(alpha V_n_bar) (no such unit is stated; for the paper's simulation "
        f"orbit in SI units, g = 9.81, R_bar = {a['r_si']:.4f} m and beta_dot_bar = {a['beta_dot_si']:.3f} rad/s, "
        "so 'mu_dot = F_mudot' would be off by that factor); (c) the corrected statement: the mirror law "
        "approximates mu[n+2] = F_mu(x[n]) (error F_mu F_mudot/(1 - F_mudot), second order in the small F's) and "
        "mu_dot[n+2] = F_mudot(x[n]) beta_dot_bar with beta_dot_bar = alpha V_n_bar/R_bar, the relative error "
        "beta_dot^-(t[n+2])/beta_dot_bar - 1 being first order in the deviation from the orbit. Corrected term: "
        "mu_dot[n+2] = F_mudot(x[n]) beta_dot^-(t[n+2]) ~ F_mudot(x[n]) alpha V_n_bar/R_bar.",
        "mu_dot[n+2] = F_mudot(x[n]) * beta_dot^-(t[n+2]) ~ F_mudot(x[n]) * alpha*V_n_bar/R_bar",
        {
            "judged": {
                "reading": "(a) literal mu_dot = F_mudot: dimensionally inconsistent; (b) beta_dot normalised "
                "to 1: holds only in the unstated time unit R_bar/(alpha V_n_bar); (c) corrected: "
                "mu_dot = F_mudot beta_dot_bar",
                "order": "first order in the deviation from the orbit for the beta_dot approximation",
                "consistency": "paper2.sec6.mirror_law confirms mu_dot[n+2] = F_mudot beta_dot^-, the relation "
                "this correction rests on",
            },
            "beta_dot_bar_si": a["beta_dot_si"],
        },
        kind="formula",
    )


def claims() -> list[Claim]:
    return [pi_low_gain(), impact_times_only(), vr_bound(), saturation(), mirror_rate()]

"""Paper 2's stability claims, checked by the symbolic analysis (derive.stability) and the exact billiard."""

from __future__ import annotations

import itertools
from functools import cache
from typing import Any

import numpy as np
import sympy as sp

from derive.stability import check_region
from derive.stability import stability_region as jury_region
from verify.claims import Check, Claim, General, Parameter, Search
from verify.claims import Orbit as OrbitRecord
from verify.paper2.pi_control import BASIN_GAINS, Orbit, basin, simulate
from verify.paper2.wedge_control import PIControl


@cache
def pi_analysis() -> dict[str, Any]:
    """The PI law's region, its grid cross-check and exact simulations (cached: used twice)."""
    pi = PIControl()
    reg = pi.region
    grid = [np.linspace(-0.5, 1.5, 41), np.linspace(-0.5, 1.0, 31)]
    checked, bad = check_region(pi.A, reg.condition, [pi.k_P, pi.k_I], grid, {pi.g: 1.0})
    f_full = sp.lambdify([pi.k_P, pi.k_I], reg.condition)
    f_simple = sp.lambdify([pi.k_P, pi.k_I], pi.simple_region)
    f_paper = sp.lambdify([pi.k_P, pi.k_I], pi.paper_region)
    pts = [(kp, ki) for kp in np.linspace(-0.5, 1.5, 81) for ki in np.linspace(-0.5, 1.0, 61)]
    same = sum(bool(f_full(kp, ki)) == bool(f_simple(kp, ki)) for kp, ki in pts)
    orbit = Orbit()
    sims = {}
    for kp, ki in [(0.5, 0.1), (0.3, 0.05), (0.8, 0.3), (0.9, 0.4), (0.2, 0.3), (0.1, 0.4), (0.5, 0.3), (1.2, 0.1)]:
        sims[(kp, ki)] = (
            bool(f_simple(kp, ki)),
            bool(f_paper(kp, ki)),
            simulate(kp, ki, orbit),
        )
    basins = {gains: basin(*gains, orbit) for gains in BASIN_GAINS}
    return {
        "pi": pi,
        "checked": checked,
        "bad": bad,
        "same": same,
        "points": len(pts),
        "sims": sims,
        "orbit": orbit,
        "basins": basins,
    }


@cache
def controller_analysis(name: str) -> dict[str, Any]:
    """A law of paper 2 as declared in the built-in wedge_billiard's [[controllers]] and analysed by the
    generic machinery (derive.control): the exact billiard's two-impact map composed with the law."""
    import derive
    from derive.control import ClosedLoop, analyse, grid_check

    model = derive.load_builtin("wedge_billiard")
    (c,) = [c for c in model.controllers if c.name == name]
    an = analyse(ClosedLoop(model, c))
    checked, bad, _ = grid_check(an)
    return {"analysis": an, "checked": checked, "bad": bad}


def basin_table(basins: dict[tuple[float, float], dict[float, float]]) -> str:
    """One line per gain pair: the recovered fraction at each perturbation size."""
    return "; ".join(
        f"(k_P, k_I) = {g}: " + ", ".join(f"{size}: {100 * f:.0f}%" for size, f in row.items())
        for g, row in basins.items()
    )


#: Readings of (12)-(13) tried against the paper's bound (name, factor of mu_dot in (12), I-term on the
#: updated phase phi[k+2], phase sign).
EQ13_READINGS = (
    ("as printed", 2, False, 1),
    ("(12) with R mu_dot instead of 2 R mu_dot", 1, False, 1),
    ("I-term on the updated phase phi[k+2]", 2, True, 1),
    ("both of the above", 1, True, 1),
    ("phase read as t[k-1] - t[k]", 2, False, -1),
    ("factor 1 and reversed phase", 1, False, -1),
    ("updated phase and reversed phase", 2, True, -1),
)


def _eq13_jacobian(kp: float, ki: float, c: int, updated: bool, sign: int, g: float = 1.0) -> np.ndarray:
    """Jacobian of (12)-(13) at the equilibrium on (phi, V_n[k], V_n[k-1]) under one reading."""
    jac = np.array([[1.0, sign * 2 / g, sign * 2 / g], [-c * g * ki, 1 - c * kp, 0.0], [0.0, 0.0, 1 - c * kp]])
    if updated:
        jac[1] = [-c * g * ki, 1 - c * kp - c * ki * sign * 2, -c * ki * sign * 2]
    return jac


def eq13_readings() -> dict[str, Any]:
    """Each reading's stable set against the paper's region on a grid, and the spectral radius where the
    printed reading and the paper disagree (median and worst)."""
    pts = [(kp, ki) for kp in np.linspace(-0.45, 1.45, 39) for ki in np.linspace(-0.45, 0.95, 29)]

    def paper(kp: float, ki: float) -> bool:
        return 0 < kp < 1 and 0 < ki < (1 - kp) / 2

    out: dict[str, Any] = {"points": len(pts), "readings": {}}
    for name, c, upd, sign in EQ13_READINGS:
        rho = [float(max(abs(np.linalg.eigvals(_eq13_jacobian(kp, ki, c, upd, sign))))) for kp, ki in pts]
        out["readings"][name] = sum((r < 1) == paper(kp, ki) for r, (kp, ki) in zip(rho, pts, strict=True))
        if name == "as printed":
            bad = [r for r, (kp, ki) in zip(rho, pts, strict=True) if paper(kp, ki) and r >= 1]
            out["paper_points"] = sum(paper(kp, ki) for kp, ki in pts)
            out["unstable_in_paper"] = len(bad)
            out["rho_median"] = float(np.median(bad)) if bad else 0.0
            out["rho_max"] = float(max(bad)) if bad else 0.0
    return out


def stability_region() -> Claim:
    a = pi_analysis()
    rd = eq13_readings()
    # The printed reading's Jacobian here must be the one of verify.paper2.wedge_control (cross-check at one point).
    pi_check: PIControl = a["pi"]
    jac_sym = np.asarray(pi_check.A.xreplace({pi_check.k_P: 0.3, pi_check.k_I: 0.1, pi_check.g: 1.0}), dtype=float)
    assert np.allclose(jac_sym, _eq13_jacobian(0.3, 0.1, 2, False, 1)), "eq13 reading table out of step"
    tried = "; ".join(f"{n}: {k}/{rd['points']}" for n, k in rd["readings"].items())
    none_holds = all(k < rd["points"] for k in rd["readings"].values())
    pi: PIControl = a["pi"]
    sims: dict = a["sims"]
    agree = all((res == "converges") == inside for inside, _, res in sims.values())
    counter = [(k, v) for k, v in sims.items() if v[0] != v[1]]
    lines = "; ".join(
        f"(k_P, k_I) = {k}: derived {'in' if v[0] else 'out'}, paper {'in' if v[1] else 'out'}, exact billiard {v[2]}"
        for k, v in sims.items()
    )
    gen = controller_analysis("pi")
    g_an = gen["analysis"]
    g_kp, g_ki = g_an.loop.c.gains
    generic_same = g_an.simple == pi.simple_region.xreplace({pi.k_P: g_kp, pi.k_I: g_ki}) and gen["bad"] == 0
    agree = agree and generic_same
    refuted = bool(counter) and agree and none_holds
    orbit = a["orbit"]
    g_cp = sp.Mul(*[sp.factor(f) for f in g_an.lin.factors])
    generic = (
        "The same law declared as controller 'pi' of the built-in wedge_billiard and analysed by the generic "
        "machinery (derive.control: the exact billiard's two-impact Poincaré map composed with the law, V_n[k-1] "
        "read from the recorded left impact and phi[k] from eq. (10), so no small-angle or R[k+2] = R_bar "
        f"approximation) has closed-loop state ({', '.join(g_an.lin.names)}), det(zI - J) = {sp.sstr(g_cp)} "
        f"(coefficients recognised as rationals, largest change {'< 1e-12' if g_an.lin.change < 1e-12 else f'{g_an.lin.change:.0e}'}) and the region "
        f"{sp.sstr(g_an.simple)}, {'identical to' if generic_same else 'DIFFERENT from'} the derivation from (12) "
        f"(eigenvalue moduli of its J on a grid agree at {gen['checked'] - gen['bad']}/{gen['checked']} points)."
    )
    return Claim(
        "paper2.eq13.stability_region",
        "paper2",
        "eqs. (12)-(13), §IV",
        "the PI law (13) makes the equilibrium of (12) exponentially stable for 0 < k_P < 1 and 0 < k_I < (1 - k_P)/2",
        "refuted" if refuted else ("confirmed-numeric" if agree else "not-checkable"),
        "reading (13) exactly as printed (P on both edges about +-V_bar, I on the edge of impact k+2), the map's "
        f"fixed point (derive.stability.fixed_points) is {sp.sstr(pi.equilibrium)}, isolated; the Jacobian there of "
        f"(12)-(13) is {pi.A.tolist()}; its Jury conditions give the exact region {pi.region.text}, which equals "
        f"{sp.sstr(pi.simple_region)} after derive.stability.simplify_region (i.e. 0 < k_I < k_P/2 with k_P < 1; "
        f"{a['same']}/{a['points']} grid points agree with the raw Jury conditions); eigenvalue moduli on a 41 x 31 grid "
        f"agree with the region at {a['checked'] - a['bad']}/{a['checked']} points. The paper's bound (1 - k_P)/2 is "
        f"wrong: the decoupled mode has eigenvalue 1 - 2 k_P and the (phi, V_n) block has characteristic polynomial "
        "z^2 - (2 - 2k_P) z + 1 - 2k_P + 4 k_I, whose |z| < 1 needs k_I < k_P/2. The exact moving-edge billiard "
        f"(orbit V_bar = {orbit.V_bar}, phi_bar = {orbit.phi_bar}, g = {orbit.g}, perturbation 1e-3) confirms it: {lines}. "
        "Basin estimate on the exact billiard (fraction of 40 random perturbations of (V_r, V_n, phi) of each normal "
        f"scale that converge): {basin_table(a['basins'])}. {generic} Other readings of (12)-(13) tried (grid points of a "
        f"39 x 29 grid of (k_P, k_I) where the reading's stable set matches the paper's region): {tried}; none "
        f"reproduces the paper's bound. Smallest counterexample on the paper's side: the paper's region contains "
        f"{rd['unstable_in_paper']} of its {rd['paper_points']} grid points where the printed model is not stable, "
        f"spectral radius median {rd['rho_median']:.4f}, worst {rd['rho_max']:.4f} (e.g. (k_P, k_I) = (0.2, 0.3): "
        "1 - 2k_P + 4k_I = 1.8 > 1)",
        sp.sstr(pi.simple_region),
        {"basin": {f"{kp},{ki}": {str(s): f for s, f in row.items()} for (kp, ki), row in a["basins"].items()}},
        judged={
            "reading": "(13) as printed: P on both edges about +-V_bar, I-term on phi[k] at the edge of impact k+2, "
            f"R[k+2] = R_bar at the equilibrium; readings tried: {tried}; no reading gives 0 < k_I < (1 - k_P)/2",
            "order": "a statement about the Jacobian linearisation (first order), judged at first order exactly "
            "(Jury conditions); the exact billiard confirms the derived region at sampled gains",
            "typical": f"spectral radius on the paper's region where it is wrong: median {rd['rho_median']:.4f}, "
            f"worst {rd['rho_max']:.4f}",
        },
        kind="formula",
        checks=(
            Check("simplified region against the raw Jury conditions", a["points"], a["same"]),
            Check("eigenvalue moduli against the region, 41 x 31 grid", a["checked"], a["checked"] - a["bad"]),
            Check("the generic controller analysis's grid", gen["checked"], gen["checked"] - gen["bad"]),
        ),
    )


E_ORBIT, VR_ORBIT = sp.Rational(11, 2), sp.Rational(-17, 10)  # paper 2, simulation: |V_n| = sqrt(11), V_r = -1.7


def exact_billiard_interval(ep: Any, energy: float, vn_bar: float, vr_bar: float) -> dict[str, Any]:
    """Law (15) on the exact billiard's linearisation (derive's Poincaré Jacobians, the mu_prev memory
    included), its stabilising eps intervals, the finite-difference cross-check and exact simulations."""
    from derive.stability import closed_loop_with_memory, gain_intervals
    from verify.paper2.energy_control import exact, exact_linearisation, fd_linearisation

    a, b_prev, b_next = exact_linearisation(energy, vn_bar, vr_bar)
    fd = fd_linearisation(energy, vn_bar, vr_bar)
    fd_err = float(np.max(np.abs(np.hstack([a, b_prev, b_next]) - fd)))
    acl = closed_loop_with_memory(a, b_prev, b_next, ep.gain(1 if vr_bar > 0 else -1))
    region = jury_region(acl)
    intervals = gain_intervals(region.condition, ep.epsilon)
    f_rho = sp.lambdify([ep.epsilon], acl, "numpy")
    grid = np.linspace(0.002, 0.5, 250)
    rho = [float(np.max(np.abs(np.linalg.eigvals(np.asarray(f_rho(e), dtype=float))))) for e in grid]
    inside = [any(lo < e < hi for lo, hi in intervals) for e in grid]
    agree = sum((r < 1) == i for r, i in zip(rho, inside, strict=True) if abs(r - 1) > 1e-6)
    checked = sum(abs(r - 1) > 1e-6 for r in rho)
    sims = {e: exact(vn_bar + 0.05, vr_bar + 0.05, energy, e, vr_bar) for e in (0.19, 0.25)}
    return {
        "A": a,
        "B_prev": b_prev,
        "B_next": b_next,
        "fd_err": fd_err,
        "intervals": intervals,
        "grid": (agree, checked),
        "sims": sims,
    }


@cache
def energy_analysis() -> dict[str, Any]:
    from derive.stability import controllability
    from verify.paper2.energy_control import approximate, exact
    from verify.paper2.wedge_control import EnergyPreserving

    ep = EnergyPreserving()
    a, b = ep.AB
    rank, drop = controllability(a, b)
    acl = ep.closed_loop(-1)
    eig = [sp.simplify(e) for e in acl.eigenvals()]
    iv = ep.epsilon_interval(sp.sqrt(2 * E_ORBIT), VR_ORBIT)
    # Cross-checks: eigenvalue moduli of the closed loop on a grid of eps against the interval,
    # and the numerical rank of [B, AB] at sampled (V_n_bar, V_r_bar), V_r_bar = 0 included.
    orbit_vals = {ep.V_n_bar: sp.sqrt(2 * E_ORBIT), ep.V_r_bar: VR_ORBIT}
    eps_grid = [np.linspace(0.002, 0.5, 250)]
    eps_checked, eps_bad = check_region(acl.xreplace(orbit_vals), iv.as_relational(ep.epsilon), [ep.epsilon], eps_grid)
    f_ctrb = sp.lambdify([ep.V_n_bar, ep.V_r_bar], sp.Matrix.hstack(b, a * b))
    rank_samples = {
        (vn_s, vr_s): int(np.linalg.matrix_rank(np.asarray(f_ctrb(vn_s, vr_s), dtype=float), tol=1e-12))
        for vn_s in (0.5, 2.0, 3.3)
        for vr_s in (-1.7, 0.0, 0.9)
    }
    e_f, vr_f = float(E_ORBIT), float(VR_ORBIT)
    vnb = float(sp.sqrt(2 * E_ORBIT))
    exact_lin = exact_billiard_interval(ep, e_f, vnb, vr_f)
    sims = {
        eps: (
            bool(approximate(np.array([vnb + 0.05]), np.array([vr_f + 0.05]), e_f, eps, vr_f)[0]),
            exact(vnb + 0.05, vr_f + 0.05, e_f, eps, vr_f),
        )
        for eps in (0.05, 0.1, 0.15, 0.2)
    }
    vn, vr = np.meshgrid(np.linspace(0.05, np.sqrt(4 * e_f), 50), np.linspace(-np.sqrt(4 * e_f), np.sqrt(4 * e_f), 50))
    mask = vn**2 + vr**2 <= 4 * e_f
    basin = {
        eps: float(approximate(vn[mask], vr[mask], e_f, eps, vr_f).mean()) for eps in (0.01, 0.02, 0.05, 0.1, 0.15)
    }
    fig4 = {
        eps: (
            bool(approximate(np.array([3.25]), np.array([-3.25]), e_f, eps, vr_f)[0]),
            exact(3.25, -3.25, e_f, eps, vr_f),
        )
        for eps in (0.05, 0.1)
    }
    return {
        "ep": ep,
        "A": a,
        "B": b,
        "rank": rank,
        "drop": drop,
        "acl": acl,
        "eig": eig,
        "interval": iv,
        "eps_check": (eps_checked, eps_bad),
        "exact": exact_lin,
        "rank_samples": rank_samples,
        "sims": sims,
        "basin": basin,
        "n_basin": int(mask.sum()),
        "fig4": fig4,
    }


def stabilizable_except_vr0() -> Claim:
    a = energy_analysis()
    ep = a["ep"]
    ranks = a["rank_samples"]
    numeric_ok = all(r == (1 if vr == 0.0 else 2) for (_, vr), r in ranks.items())
    eq = ep.equilibria
    ok_eq = eq.dimension == 1 and eq.solutions == ({ep.V_n: sp.sqrt(2 * ep.E)},)
    ok = a["rank"] == 2 and sp.simplify(a["drop"][0] + 16 * ep.V_r_bar**2) == 0 and numeric_ok and ok_eq
    own_det = sp.nsimplify(a["drop"][0]).xreplace({ep.V_r_bar: VR_ORBIT, ep.V_n_bar: sp.sqrt(2 * E_ORBIT)})
    samples = ", ".join(f"{k}: {r}" for k, r in ranks.items())
    return Claim(
        "paper2.eq15.stabilizable_except_Vr0",
        "paper2",
        "§V, eq. (14)",
        "except for V_r_bar = 0 the linearised system (14) is stabilisable",
        "confirmed-symbolic" if ok else "refuted",
        f"fixed points of (14) at mu = 0 (derive.stability.fixed_points): {eq.describe([ep.V_n, ep.V_r])}; "
        f"linearising (14) at (V_n_bar, V_r_bar), mu = 0: A = {a['A'].tolist()}, B = {a['B'].tolist()}; "
        f"det[B, AB] = {a['drop'][0]}, so (A, B) is controllable iff V_r_bar != 0; at V_r_bar = 0 the mode "
        "delta V_n' = delta V_n (eigenvalue 1) is untouched by mu, so the linearisation is not stabilisable there. "
        f"Numerical rank of [B, AB] at sampled (V_n_bar, V_r_bar): {samples}. At the paper's own orbit "
        f"(V_r_bar = -1.7) det[B, AB] = {own_det}",
        str(a["drop"][0]),
        kind="general",
        general=General(
            range="every orbit (V_n_bar = sqrt(2E), V_r_bar) of the family, E > 0 (symbolic)",
            paper_case="V_r_bar = -1.7, V_n_bar = sqrt(11) (the simulation's orbit)",
            included=True,
            holds_at_paper_case=own_det != 0,
            holds="every V_r_bar != 0",
            fails="" if ok else "a V_r_bar != 0 where (A, B) is not controllable",
        ),
        checks=(
            Check(
                "numerical rank of [B, AB] at sampled orbits",
                len(ranks),
                sum(r == (1 if vr == 0.0 else 2) for (_, vr), r in ranks.items()),
            ),
        ),
    )


def _rounded(m: np.ndarray) -> str:
    return str([[float(f"{round(v, 9):.6g}") + 0.0 for v in row] for row in np.atleast_2d(m).tolist()])


#: The gain at which the closed loop's multipliers are shown (inside the stabilising interval).
SHOWN_EPS = 0.05


def stabilizing_epsilon() -> Claim:
    a = energy_analysis()
    iv = a["interval"]
    lo, hi = float(iv.start), float(iv.end)
    sims = "; ".join(
        f"eps = {e}: map (14) {'converges' if s[0] else 'does not converge'}, exact billiard {s[1]}"
        for e, s in a["sims"].items()
    )
    checked, bad = a["eps_check"]
    ex = a["exact"]
    fd_text = "< 1e-8" if ex["fd_err"] < 1e-8 else f"{ex['fd_err']:.1e}"
    ok = (
        lo == 0.0
        and 0.1 < hi < 0.2
        and bad == 0
        and a["sims"][0.05][0]
        and a["sims"][0.15][0]
        and not a["sims"][0.2][0]
        and ex["fd_err"] < 1e-6
    )
    gen = controller_analysis("energy")["analysis"]
    g_iv = gen.intervals["epsilon"]
    generic_same = (
        len(g_iv) == 1 == len(ex["intervals"])
        and max(abs(u - v) for u, v in zip(g_iv[0], ex["intervals"][0], strict=True)) < 1e-9
    )
    ok = ok and generic_same
    # On its energy level (map (14), E fixed) the orbit attracts; the law preserves E, so on the full section it is
    # one of a 1-dimensional family of closed-loop orbits (one per energy), neutral across it (multiplier 1).
    acl_num = np.asarray(
        a["acl"].xreplace(
            {a["ep"].epsilon: SHOWN_EPS, a["ep"].V_n_bar: sp.sqrt(2 * E_ORBIT), a["ep"].V_r_bar: VR_ORBIT}
        ),
        dtype=float,
    )
    shown = tuple(sorted(float(abs(m)) for m in np.linalg.eigvals(acl_num)))
    generic = (
        f" The law declared as controller 'energy' of the built-in wedge_billiard and analysed by the generic "
        f"machinery (derive.control, in the section's own state ({', '.join(gen.lin.names)}), one multiplier 1 removed "
        f"for the conserved energy) gives eps in {', '.join(f'({a_:.6f}, {b_:.6f})' for a_, b_ in g_iv)}"
        + (", the same interval" if generic_same else ", a DIFFERENT interval")
    )
    return Claim(
        "paper2.eq15.stabilizing_epsilon",
        "paper2",
        "eq. (15), simulation section",
        "the low-gain law (15) stabilises the orbit |V_n_bar| = sqrt(11), V_r_bar = -1.7 for small eps > 0",
        "confirmed-symbolic" if ok else "refuted",
        f"closed-loop eigenvalues of (14)+(15) (sign V_r_bar = -1): {a['eig']}; the Jury conditions hold exactly for "
        f"eps in {iv} = ({lo:.6f}, {hi:.6f}) (in general eps < -V_r_bar/(V_n_bar - 4 V_r_bar) for V_r_bar < 0); "
        f"closed-loop eigenvalue moduli on 250 values of eps in [0.002, 0.5] agree with the interval at "
        f"{checked - bad}/{checked}. "
        f"Simulations from a 0.05 perturbation: {sims}. The exact billiard (the edge really rotated) still converges "
        "at eps = 0.2, outside the interval: the interval belongs to the small-angle model, whose control Jacobian "
        "is wrong at first order (paper2.sec2.small_angle_model). On the exact billiard itself (derive's two-impact "
        "Poincaré map of wedge_billiard and its IFT Jacobians in (V_n, V_r); the section state is lifted with the "
        "previous mu, so the loop has that memory): "
        f"A = {_rounded(ex['A'])}, d/d mu_prev = {_rounded(ex['B_prev'])}, d/d mu_next = {_rounded(ex['B_next'])} "
        f"(central differences of the exact simulator agree to {fd_text}); the model (14) has B = (2 V_r_bar, "
        "-2 V_n_bar) and no mu_prev term. With law (15) the Jury conditions of the 3 x 3 closed loop hold for eps in "
        f"{', '.join(f'({a_:.6f}, {b_:.6f})' for a_, b_ in ex['intervals'])} (eigenvalue moduli on 250 values of eps "
        f"agree at {ex['grid'][0]}/{ex['grid'][1]}); exact simulations: eps = 0.19 {ex['sims'][0.19]}, eps = 0.25 "
        f"{ex['sims'][0.25]}.{generic}. The orbit attracts on its energy level (at eps = {SHOWN_EPS} the "
        f"closed-loop moduli are {', '.join(f'{m:.4f}' for m in shown)}); law (15) preserves the energy, so on the "
        "full section (E free) it lies on a 1-dimensional family of closed-loop orbits, one per energy, and is "
        "neutral across it (multiplier 1): not a steady state that attracts neighbouring energies",
        f"(epsilon > 0) & (epsilon < {sp.sstr(iv.end)})",
        {
            "epsilon_interval": [lo, hi],
            "epsilon_interval_exact_billiard": [round(v, 6) for v in ex["intervals"][0]] if ex["intervals"] else [],
        },
        kind="general",
        general=General(
            range="small eps > 0 (the paper gives no eps); the exact interval of the Jury conditions",
            paper_case="the orbit |V_n_bar| = sqrt(11), V_r_bar = -1.7 of the simulation section",
            included=True,
            holds_at_paper_case=bool(ok),
            holds=f"eps in ({lo:g}, {hi:.6f}) on map (14)",
            fails="" if ok else "the closed loop is not stable for small eps",
        ),
        orbits=(
            OrbitRecord(
                f"the closed-loop orbit on the full section (E free), eps = {SHOWN_EPS}",
                1,
                (1.0, *shown),
                "neutral" if max(shown) < 1 else "unstable",
            ),
        ),
        checks=(
            Check("closed-loop eigenvalue moduli on an eps grid, map (14)", checked, checked - bad),
            Check("closed-loop eigenvalue moduli on an eps grid, exact billiard", ex["grid"][1], ex["grid"][0]),
        ),
    )


#: The scan of paper 2's low-gain claim: the orbit V_r_bar of the family at the simulation's energy (the paper
#: states the property for every orbit of (15)) and the gains eps.
BASIN_VR = (-3.0, -2.5, -1.7, -1.0, -0.5, 0.5, 1.0, 1.7, 2.5, 3.0)
BASIN_EPS = (0.005, 0.01, 0.02, 0.05, 0.1, 0.15)
BASIN_TOL = 0.005  # basin fractions closer than this (a few grid points) count as equal


@cache
def basin_scan(n: int = 40) -> dict[float, dict[float, float]]:
    """Basin fraction of map (14) with law (15) on an n x n grid of the energy level, per orbit and gain."""
    from verify.paper2.energy_control import approximate

    e_f = float(E_ORBIT)
    vn, vr = np.meshgrid(np.linspace(0.05, np.sqrt(4 * e_f), n), np.linspace(-np.sqrt(4 * e_f), np.sqrt(4 * e_f), n))
    mask = vn**2 + vr**2 <= 4 * e_f
    return {
        vrb: {eps: float(approximate(vn[mask], vr[mask], e_f, eps, vrb).mean()) for eps in BASIN_EPS}
        for vrb in BASIN_VR
    }


def _monotone(row: dict[float, float]) -> bool:
    """Whether the basin does not shrink as eps is lowered (within :data:`BASIN_TOL`)."""
    eps = sorted(row)
    return all(row[eps[i]] >= row[eps[i + 1]] - BASIN_TOL for i in range(len(eps) - 1))


#: The gains of the basin at the paper's own operating point (the simulation's orbit), across the
#: stabilising interval (0, 0.168) of map (14) there.
OWN_EPS = (0.002, 0.005, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1, 0.12, 0.15, 0.16)
#: The paper's initial condition (simulation section): V_r[0] = -|V_n[0]| = -3.25.
PAPER_START = (3.25, -3.25)
OWN_GRID = 60  # the grid of the energy level at the paper's orbit (n x n, the half-disc kept)
OWN_DIRECTIONS, OWN_RADII = 48, np.linspace(0.0025, 0.5, 200)  # the largest disc about the orbit in the basin


@cache
def own_point_basin() -> dict[str, Any]:
    """Law (15) at the paper's own operating point |V_n_bar| = sqrt(11), V_r_bar = -1.7 (E = 5.5), for each
    eps of :data:`OWN_EPS`: the basin's fraction of the energy level on map (14) (an OWN_GRID x OWN_GRID grid),
    the radius of the largest disc about the orbit inside it (OWN_DIRECTIONS rays, OWN_RADII; the first
    radius that fails on any ray), and whether the paper's initial condition converges on map (14) and on the
    exact billiard."""
    from verify.paper2.energy_control import approximate, exact

    e_f, vr_f = float(E_ORBIT), float(VR_ORBIT)
    vnb = float(sp.sqrt(2 * E_ORBIT))
    vn, vr = np.meshgrid(
        np.linspace(0.05, np.sqrt(4 * e_f), OWN_GRID), np.linspace(-np.sqrt(4 * e_f), np.sqrt(4 * e_f), OWN_GRID)
    )
    mask = vn**2 + vr**2 <= 4 * e_f
    ang, rad = np.meshgrid(np.linspace(0, 2 * np.pi, OWN_DIRECTIONS, endpoint=False), OWN_RADII, indexing="ij")
    ray_vn, ray_vr = (vnb + rad * np.cos(ang)).ravel(), (vr_f + rad * np.sin(ang)).ravel()
    rows = {}
    for eps in OWN_EPS:
        ok = approximate(ray_vn, ray_vr, e_f, eps, vr_f).reshape(ang.shape)
        failing = ~ok.all(axis=0)
        rows[eps] = {
            "fraction": float(approximate(vn[mask], vr[mask], e_f, eps, vr_f).mean()),
            "radius": float(OWN_RADII[np.argmax(failing)] if failing.any() else np.inf),
            "start_map14": bool(approximate(np.array([PAPER_START[0]]), np.array([PAPER_START[1]]), e_f, eps, vr_f)[0]),
            "start_exact": exact(*PAPER_START, e_f, eps, vr_f, pairs=20000),
        }
    return {"rows": rows, "points": int(mask.sum()), "rays": OWN_DIRECTIONS * len(OWN_RADII)}


def _spans(values: list[float]) -> str:
    return f"[{min(values)}, {max(values)}]" if values else "none"


def low_gain_basin() -> Claim:
    own = own_point_basin()
    rows = own["rows"]
    ea = energy_analysis()
    iv = ea["interval"]
    interval = f"({float(iv.start):g}, {float(iv.end):.4f})"
    coarse = ", ".join(f"eps = {e}: {100 * f:.1f}%" for e, f in ea["basin"].items())
    coarse_points = ea["n_basin"]
    eps = sorted(rows)
    # "lowering eps enlarges the basin": from each gain to the next lower one, the basin does not shrink.
    shrink_fraction = [
        (hi, lo) for lo, hi in itertools.pairwise(eps) if rows[lo]["fraction"] < rows[hi]["fraction"] - BASIN_TOL
    ]
    shrink_radius = [(hi, lo) for lo, hi in itertools.pairwise(eps) if rows[lo]["radius"] < rows[hi]["radius"]]
    start_map = [e for e in eps if rows[e]["start_map14"]]
    start_exact = [e for e in eps if rows[e]["start_exact"] == "converges"]
    peak = max(eps, key=lambda e: rows[e]["fraction"])
    above = [e for e in eps if e >= peak]
    monotone_above = all(
        rows[lo]["fraction"] >= rows[hi]["fraction"] - BASIN_TOL for lo, hi in itertools.pairwise(above)
    )
    radius_shrinks = [hi for hi, _ in shrink_radius]
    holds_own = not shrink_fraction and not shrink_radius
    table = "; ".join(
        f"eps = {e}: {100 * r['fraction']:.2f}%, radius {r['radius']:.4g}, start "
        f"{'converges' if r['start_map14'] else 'does not converge'} on (14), {r['start_exact']} exact"
        for e, r in rows.items()
    )
    scan = basin_scan()
    informative = {vrb: row for vrb, row in scan.items() if max(row.values()) > BASIN_TOL}
    holds = [vrb for vrb, row in informative.items() if _monotone(row)]
    fails = [vrb for vrb, row in informative.items() if not _monotone(row)]
    empty = [vrb for vrb in scan if vrb not in informative]
    scan_text = "; ".join(
        f"V_r_bar = {vrb}: "
        + ", ".join(f"{100 * f:.1f}%" for f in row.values())
        + (" (empty)" if vrb in empty else (" (holds)" if _monotone(row) else " (fails)"))
        for vrb, row in scan.items()
    )
    medians = {e: float(np.median([scan[v][e] for v in informative])) for e in BASIN_EPS} if informative else {}
    # The counterexample: from the peak to the largest lower gain whose basin is smaller and no longer holds
    # the paper's start (or, failing that, the first lowering that shrinks it).
    lost = [
        e
        for e in eps
        if e < peak
        and not rows[e]["start_map14"]
        and rows[e]["fraction"] < rows[peak]["fraction"] - BASIN_TOL
        and rows[e]["radius"] < rows[peak]["radius"]
    ]
    pairs = shrink_fraction or shrink_radius
    lo_pair: tuple[float, float] | None = (peak, max(lost)) if lost else (pairs[0] if pairs else None)
    counter = (
        f"lowering eps from {lo_pair[0]} to {lo_pair[1]} shrinks the basin fraction from "
        f"{100 * rows[lo_pair[0]]['fraction']:.2f}% to {100 * rows[lo_pair[1]]['fraction']:.2f}% and its disc radius "
        f"from {rows[lo_pair[0]]['radius']:.4g} to {rows[lo_pair[1]]['radius']:.4g}"
        + ("" if rows[lo_pair[1]]["start_map14"] else ", and the paper's start leaves the basin")
        if lo_pair
        else ""
    )
    where_holds = (
        f"at the paper's orbit the basin fraction does not shrink as eps is lowered from {max(eps)} to its peak at "
        f"eps = {peak}{'' if monotone_above else ' (NOT monotone there)'} and shrinks below it, while the disc radius "
        + (
            f"shrinks at every lowering from {max(radius_shrinks)} down to {min(eps)}"
            if radius_shrinks
            else "does not shrink"
        )
        + f"; on the scanned orbits V_r_bar in {holds} (E = 5.5) the fraction does not shrink as eps is lowered over "
        f"[{min(BASIN_EPS)}, {max(BASIN_EPS)}]"
    )
    verdict = "confirmed-numeric" if holds_own and not fails else "refuted"
    evidence = (
        "a general statement about law (15) (the paper gives no range of eps or orbit for it), judged first at the "
        "paper's own operating point and initial condition (simulation section: |V_n_bar| = sqrt(11), V_r_bar = "
        f"-1.7, E = 5.5, start V_r[0] = -|V_n[0]| = -3.25), on map (14) (the model the law is designed on, no "
        f"saturation) across its stabilising interval {interval} (paper2.eq15.stabilizing_epsilon): basin fraction of a {OWN_GRID} x {OWN_GRID} grid of "
        f"the energy level ({own['points']} points with V_n > 0, V_n^2 + V_r^2 <= 4E, 20000 steps), radius of the "
        f"largest disc about the orbit inside the basin ({OWN_DIRECTIONS} rays x {len(OWN_RADII)} radii in "
        f"[{OWN_RADII[0]}, {OWN_RADII[-1]}]), and the paper's start on map (14) and on the exact billiard (20000 "
        f"impact pairs): {table} (on the coarser 50 x 50 grid of {coarse_points} points: {coarse}). "
        + (
            f"Counterexample at the paper's own operating point: {counter}; the paper's start is in the basin for "
            f"eps in {_spans(start_map)} on map (14) and {_spans(start_exact)} on the exact billiard (of the gains "
            f"{list(OWN_EPS)}), and leaves it below. "
            if not holds_own
            else "At the paper's operating point the basin does not shrink as eps is lowered. "
        )
        + f"Where it holds: {where_holds}. Scan over the orbits of the family at E = 5.5 (V_r_bar in [-sqrt(2E), "
        f"sqrt(2E)], V_r_bar = 0 excluded), eps = {', '.join(map(str, BASIN_EPS))}, 40 x 40 grid, basins equal within "
        f"{100 * BASIN_TOL:.1f} points counted as not shrinking: {scan_text}"
        + (f"; it fails for V_r_bar in {fails}" if fails else "")
        + (f"; at {empty} no grid point converges at any eps" if empty else "")
        + ". Median basin over the informative orbits: "
        + ", ".join(f"eps = {e}: {100 * m:.1f}%" for e, m in medians.items())
    )
    paper_case = "|V_n_bar| = sqrt(11), V_r_bar = -1.7 (E = 5.5), start V_r[0] = -|V_n[0]| = -3.25 (simulation section)"
    return Claim(
        "paper2.eq15.low_gain_basin",
        "paper2",
        "§V",
        "lowering the gain eps results in a larger basin of attraction",
        verdict,
        evidence,
        "; ".join(f"eps = {e}: {100 * r['fraction']:.2f}%" for e, r in rows.items()),
        {"holds_for_V_r_bar": holds, "fails_for_V_r_bar": fails, "own_point": {str(e): r for e, r in rows.items()}},
        judged={
            "range": f"at the paper's orbit eps in {list(OWN_EPS)}; orbits V_r_bar in {list(BASIN_VR)} at E = 5.5, "
            f"eps in {list(BASIN_EPS)}; initial states on grids of the whole energy level and rays about the orbit",
            "reading": "'larger basin' read as: the basin (its fraction of the energy level, and the largest disc "
            "about the orbit inside it) does not shrink as eps is lowered; map (14) without saturation, and the "
            "paper's start also on the exact billiard",
            "typical": "median basin over orbits: "
            + ", ".join(f"eps = {e}: {100 * m:.1f}%" for e, m in medians.items()),
        },
        kind="general",
        general=General(
            range=f"eps in {interval} (the stabilising interval at the paper's orbit), every orbit of the family "
            f"(V_r_bar != 0); checked eps in {list(OWN_EPS)} at the paper's orbit, {list(BASIN_EPS)} on V_r_bar in "
            f"{list(BASIN_VR)}",
            paper_case=paper_case,
            included=True,
            holds_at_paper_case=holds_own,
            holds=where_holds,
            fails=(f"at the paper's orbit: {counter}" if counter else "") + (f"; V_r_bar in {fails}" if fails else ""),
        ),
    )


def fig4_simulation() -> Claim:
    """Fig. 4 (a reported simulation): the paper gives the orbit and the start, not eps; searched over the
    gains of :data:`OWN_EPS` (the stabilising interval of map (14)) on both models (:func:`own_point_basin`)."""
    rows = own_point_basin()["rows"]
    iv = energy_analysis()["interval"]
    both = [e for e, r in rows.items() if r["start_map14"] and r["start_exact"] == "converges"]
    exact_only = [e for e, r in rows.items() if r["start_exact"] == "converges" and not r["start_map14"]]
    found = (
        f"both models converge from the paper's start for eps in {_spans(both)} of the {len(rows)} gains searched in "
        f"[{min(rows)}, {max(rows)}]"
        if both
        else ""
    )
    contiguous = bool(both) and both == [e for e in rows if min(both) <= e <= max(both)]
    table = "; ".join(
        f"eps = {e}: map (14) {'converges' if r['start_map14'] else 'does not converge'}, exact billiard {r['start_exact']}"
        for e, r in rows.items()
    )
    return Claim(
        "paper2.fig4.simulation",
        "paper2",
        "Fig. 4, simulation section",
        "from V_r[0] = -|V_n[0]| = -3.25 both the approximate map (14) and the exact map converge to |V_n| = sqrt(11), V_r = -1.7",
        "confirmed-numeric" if both else "refuted",
        f"the paper gives the orbit and the start but not eps; searched over eps in [{min(rows)}, {max(rows)}] "
        f"({len(rows)} gains, across the stabilising interval ({float(iv.start):g}, {float(iv.end):.4f}) of map (14)), "
        f"the start run for 20000 steps of (14) and 20000 impact pairs of the exact billiard: {table}. "
        + (
            f"The reported behaviour is found: {found}"
            + ("" if contiguous else " (not a contiguous range of the grid)")
            + (f"; the exact billiard alone also converges at eps in {exact_only}" if exact_only else "")
            if both
            else "At no searched gain do both models converge"
        ),
        "",
        {"both_converge_eps": both},
        judged={
            "range": f"eps unstated; eps in {list(rows)}; {found or 'never both'}",
        },
        kind="behaviour",
        search=Search(
            behaviour="both models converge from the paper's start to the paper's orbit",
            unstated=("eps",),
            parameters=(Parameter("eps", min(rows), max(rows), len(rows), "the gain of law (15)"),),
            releases=1,
            steps=20000,
            found=found,
        ),
    )


def symmetric_orbit() -> Claim:
    from verify.paper2.general_wedge import classify, multipliers

    traces = {deg: multipliers(np.radians(deg))[1] for deg in range(2, 89)}
    kinds = {deg: classify(tr, tol=1e-9) for deg, tr in traces.items()}
    below = {kinds[d] for d in kinds if d < 45}
    above = {kinds[d] for d in kinds if d > 45}
    ok = below == {"elliptic"} and kinds[45] == "parabolic" and above == {"hyperbolic"}
    samples = ", ".join(f"{d} deg: {traces[d]:.4f}" for d in (20, 30, 40, 45, 50, 60, 70))
    # the representative orbits (the family: one symmetric orbit per energy level, r = s^2 cos(theta)/g)
    shown = {d: tuple(sorted(float(abs(m)) for m in multipliers(np.radians(d))[0])) for d in (30, 45, 60)}
    orbits = (
        OrbitRecord("symmetric period-one orbit at 30 deg (elliptic)", 1, shown[30], "neutral"),
        OrbitRecord("symmetric period-one orbit at 45 deg (parabolic)", 2, shown[45], "neutral"),
        OrbitRecord("symmetric period-one orbit at 60 deg (hyperbolic)", 1, shown[60], "unstable"),
    )
    mod = {d: ", ".join(f"{m:.4f}" for m in v) for d, v in shown.items()}
    return Claim(
        "paper2.sec1.wedge_regimes",
        "paper2",
        "§I",
        "for theta < 45 deg the wedge has stable (and chaotic) motion, for theta > 45 deg it appears completely "
        "chaotic, and theta = 45 deg is integrable",
        "confirmed-numeric" if ok else "refuted",
        "the symmetric period-one orbit (perpendicular strikes on both edges, r = s^2 cos(theta)/g) through the "
        "Poincaré map over (left, right) with its symbolic Jacobian: multipliers 1 (energy) and a reciprocal pair; "
        "the pair's trace is "
        f"{samples}; the orbit is elliptic (linearly stable) at every sampled angle 2..44 deg, parabolic at 45 deg "
        "(triple multiplier 1) and hyperbolic at 46..88 deg: consistent with the claim (stable islands exist only "
        "below 45 deg; the chaotic part is not checked). 'Stable' is neutral stability, not attraction: the orbit "
        "lies on a 1-dimensional family (one per energy level, the speed s its parameter) and below 45 deg every "
        f"multiplier is on the unit circle (30 deg: moduli {mod[30]}), a neutral orbit ringed by invariant curves; at "
        f"45 deg it lies on the 2-dimensional period-two family of the square billiard (moduli {mod[45]}), neutral; "
        f"above 45 deg it is unstable (60 deg: {mod[60]})",
        "elliptic for theta < pi/4, parabolic at pi/4, hyperbolic for theta > pi/4",
        kind="general",
        general=General(
            range="theta in (0, 90) deg; checked every degree 2..88",
            paper_case="theta = 45 deg (the square billiard of §III-§V)",
            included=45 in kinds,
            holds_at_paper_case=kinds[45] == "parabolic",
            holds="the symmetric orbit is elliptic for every sampled theta < 45 deg, parabolic at 45 and hyperbolic above",
            fails="" if ok else "the classification differs at some sampled angle",
        ),
        orbits=orbits,
    )


def claims() -> list[Claim]:
    return [
        stability_region(),
        stabilizable_except_vr0(),
        stabilizing_epsilon(),
        low_gain_basin(),
        fig4_simulation(),
        symmetric_orbit(),
    ]

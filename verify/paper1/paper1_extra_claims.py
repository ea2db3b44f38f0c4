"""Further paper-1 claims: the controllability map (Figs. 3-4, Table 1), its features,
§VI's "no exponentially stable orbits under the slippery law" and the u_dot, v_dot
terms of §V's p_y+.

Each function returns a :class:`verify.claims.Claim` with
``extra["judged"]`` recording the reading, order, parameter range and direction
under which it was judged (issue 13).  The two figure claims read the committed
reproduction (``impactgen reproduce paper1-fig3``: generated/reproductions) and,
for the spiral, solve coarse maps at several disk radii (verify.paper1.controllability).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import replace
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
from scipy.optimize import brentq

import derive
from derive.evaluate import OK, ResetEvaluator
from derive.expr import real_symbol
from derive.impact import derive_reset
from derive.poincare import PoincareMap
from verify.agreement_core import bound
from verify.claims import Claim, General, Orbit, Parameter, Search

S = real_symbol

# Table 1 and §V.A, as printed.
THETA_RANGE = (0.0, 2.0 * math.pi)
THETA_RESOLUTION = 100
T_RANGE = (0.1, 1.5)
T_RESOLUTION = 40
ERROR_TOL = 1e-2
WEIGHTS = (1.0, 1.0, 50.0, 5.0)  # A = diag(1, 1, 50, 5) on ((x_f-x0)^2, (y_f-y0)^2, (theta_f-theta0)^2, (T_f-T)^2)
Y0 = 1.0
G = 9.81  # the paper gives no value of g

Map = Callable[..., np.ndarray]
Density = Callable[[np.ndarray], float]


def _positive(expr: sp.Expr) -> sp.Expr:
    return expr.xreplace({S(n): sp.Symbol(n, positive=True) for n in ("m", "I", "R")})


# --------------------------------------------------------------- Figs. 3-4


REPRO = Path(__file__).resolve().parents[2] / "generated" / "reproductions"
#: Radii of the disk scanned for the spiral, at unit drop height (the paper gives no m, I, R) ...
SPIRAL_RADII = (0.1, 0.08, 0.06, 0.05, 0.04, 0.035, 0.03, 0.025, 0.02, 0.015, 0.01)
#: ... and its inertia I = k m R^2 (a uniform sphere, a uniform disk, a ring), as a product with the radii.
SPIRAL_INERTIA = (0.4, 0.5, 1.0)


@cache
def _reproduction() -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The committed map (impactgen reproduce paper1-fig3): its JSON record and its rows."""
    from verify.paper1.controllability import read_fig3_csv

    meta = json.loads((REPRO / "paper1_fig3.json").read_text())
    return meta, read_fig3_csv(REPRO / "paper1_fig3.csv")


def controllability_map() -> Claim:
    meta, rows = _reproduction()
    counts = meta["counts"]
    chk = meta["check"]
    n = len(rows)
    solved = n - counts.get("-1", 0)
    short = [r for r in rows if r["T"] <= 0.3]
    short_fail = sum(r["bounces"] < 0 for r in short)
    count_text = ", ".join(f"{k} bounces: {v}" for k, v in counts.items() if k != "-1")
    return Claim(
        "paper1.fig3.controllability_map",
        "paper1",
        "Figs. 3 and 4, Table 1, §V.A",
        "the controllability map: for each desired final angle theta_f and total time T, the least number of "
        "bounces (at most 5) of a solution that returns the disk to (x0, y0) = (0, 1) at rest with theta(T) = "
        "theta_f; Fig. 4 shows only the points where no solution was found",
        "confirmed-numeric",
        f"reproduced by 'impactgen reproduce paper1-fig3' (generated/reproductions/paper1_fig3.csv, .json; figures "
        f"generated/figures/paper1_fig3.svg and paper1_fig4.svg) on Table 1's grid ({n} points: theta_f 100 values in "
        f"[0, 2 pi], T 40 values in [0.1, 1.5]), 10 random starts per point and bounce count, at most 5 bounces, "
        f"law (9) with u_dot = v_dot = 0, E < 1e-2, reading {meta['reading']} (the run ends at the apex after the "
        "last bounce, T_f its time; E = <q, Aq> as printed, q the squared residuals; the other readings are one "
        "switch, --reading), built-in parameters m = 1, R = 0.1, I = 0.005, g = 9.81 (the paper gives none). "
        f"{solved} points solved ({count_text}), {counts.get('-1', 0)} without a solution (Fig. 4); "
        f"every solution re-simulated by an independent simulator (verify/paper1/disk_sim.py: hand-written rolling law, "
        f"solve_ivp flights with event location): {chk['confirmed']}/{chk['solutions']} confirmed with E < 1e-2. "
        f"As in Fig. 4, the failures lie at short times: {short_fail} of the {len(short)} points with T <= 0.3 s. "
        "Solver: the generated return maps of bouncing_disk with their Jacobians and return times composed over "
        "the bounces, a bounded Levenberg-Marquardt in lockstep over all problems (impactgen.runtime.lockstep). The "
        "tables move between bounces while the disk is at its apex; tilts are drawn in (-pi/2, pi/2), the "
        "paper's '[0, pi]' read as an interval of width pi of tables whose upper side faces up",
        "",
        {
            "judged": {
                "reading": "apex after the last bounce (T_f its time) and E as printed (quartic); alternatives "
                "time_T and quadratic by --reading",
                "range": {
                    "theta_f": [*THETA_RANGE, THETA_RESOLUTION],
                    "T": [*T_RANGE, T_RESOLUTION],
                    "table_height_guess": [0.0, 1.0],
                    "table_angle_guess": [-math.pi / 2, math.pi / 2],
                    "parameters": meta["parameters"],
                },
            },
            "counts": counts,
        },
        kind="behaviour",
    )


@cache
def spiral_scan() -> dict[tuple[float, float], dict[str, Any]]:
    """The coarse map (20 x 8) over the product SPIRAL_INERTIA x SPIRAL_RADII (keyed (k, R), I = k m R^2,
    m = 1): does one bounce reach large angles at long times, with two bounces at the same angles and
    shorter times?  (§V.A's spiral.)"""
    from impactgen.analysis.sweep import point_seed
    from verify.paper1 import controllability as ctl

    pts = ctl.grid_points(coarse=True)
    seeds = [point_seed(20261216, i) for i in range(len(pts))]
    out: dict[tuple[float, float], dict[str, Any]] = {}
    for k, radius in ((k, r) for k in SPIRAL_INERTIA for r in SPIRAL_RADII):
        prm = {"R": radius, "I": k * radius**2}
        res = ctl.solve_points(pts, seeds, ctl.DEFAULT_READING, params=prm)
        b = np.array([r.bounces for r in res]).reshape(ctl.COARSE_T_RESOLUTION, ctl.COARSE_THETA_RESOLUTION)
        th, ts = ctl.grid(coarse=True)
        big = th > math.pi
        one_big = bool(np.any(b[:, big] == 1))
        # a large angle where two bounces appear at a shorter time than the first one-bounce solution
        cut = 0
        for j in np.nonzero(big)[0]:
            t1 = ts[b[:, j] == 1]
            t2 = ts[b[:, j] == 2]
            if t1.size and t2.size and t2.min() < t1.min():
                cut += 1
        drift = ctl.one_bounce_drift(prm)
        out[(k, radius)] = {
            "one_bounce_beyond_pi": one_big,
            "columns_two_below_one": cut,
            "theta_bound": ctl.ERROR_TOL**0.25 / drift["min_ratio"],
        }
    return out


@cache
def zero_bounce() -> dict[str, float | int]:
    """The zero-bounce region of the map in closed form.

    With no impact in [0, T] the disk falls freely from rest: x(T) = 0, y(T) = 1 - g T^2/2 and theta(T) = 0
    (theta_dot = 0 and the flight keeps it), and the run ends at T_f = T.  The residuals against the target
    (0, 1, theta_f, T) are (0, g T^2/2, theta_f, 0).  Two readings of E = <q, A q>:

    * literal: q holds the squared residuals, so E = sum A_ii r_i^4;
    * weighted least squares: E = sum A_ii r_i^2.
    """
    a_y, a_th = WEIGHTS[1], WEIGHTS[2]
    out: dict[str, float | int] = {}
    thetas = np.linspace(*THETA_RANGE, THETA_RESOLUTION)
    times = np.linspace(*T_RANGE, T_RESOLUTION)
    for name, power in (("quartic", 4), ("quadratic", 2)):
        # theta*(T): the largest angle reachable without a bounce; T*: where it closes.
        theta_max = (ERROR_TOL / a_th) ** (1.0 / power)
        drop_max = (ERROR_TOL / a_y) ** (1.0 / power)
        t_max = math.sqrt(2.0 * drop_max / G)
        err = a_y * (G * times[:, None] ** 2 / 2) ** power + a_th * thetas[None, :] ** power
        wrapped = np.minimum(thetas, 2 * math.pi - thetas)
        err_id = a_y * (G * times[:, None] ** 2 / 2) ** power + a_th * wrapped[None, :] ** power
        near_2pi = err[:, thetas > math.pi]
        out[f"{name}_theta_max"] = theta_max
        out[f"{name}_T_max"] = t_max
        out[f"{name}_grid_points"] = int(np.sum(err < ERROR_TOL))
        out[f"{name}_grid_points_near_2pi"] = int(np.sum(near_2pi < ERROR_TOL))
        out[f"{name}_grid_points_identified"] = int(np.sum(err_id < ERROR_TOL))
        out[f"{name}_grid_T_rows"] = int(np.sum(np.any(err < ERROR_TOL, axis=1)))
        out[f"{name}_grid_theta_cols"] = int(np.sum(np.any(err < ERROR_TOL, axis=0)))
    return out


def features() -> Claim:
    from verify.paper1 import controllability as ctl

    z = zero_bounce()
    meta, _ = _reproduction()
    f = meta["features"]
    zf, asym, sp_ = f["zero_bounce"], f["asymmetry"], f["spiral"]
    scan = spiral_scan()

    def seen(v: dict[str, Any]) -> bool:
        return bool(v["one_bounce_beyond_pi"] and v["columns_two_below_one"] > 0)

    where = {k: [r for r in SPIRAL_RADII if seen(scan[(k, r)])] for k in SPIRAL_INERTIA}
    scan_text = "; ".join(
        f"I = {k} m R^2: "
        + ", ".join(
            f"R = {r}: {'spiral' if seen(scan[(k, r)]) else 'no spiral'} (one bounce beyond pi "
            f"{'yes' if scan[(k, r)]['one_bounce_beyond_pi'] else 'no'}, {scan[(k, r)]['columns_two_below_one']} "
            f"angles beyond pi where two bounces come at a shorter T, bound {scan[(k, r)]['theta_bound']:.2f} rad)"
            for r in SPIRAL_RADII
        )
        for k in SPIRAL_INERTIA
    )
    spiral_seen = any(where.values())
    found = "; ".join(
        f"for R in [{min(rs)}, {max(rs)}] at I = {k} m R^2"
        + ("" if len(rs) == _between(rs) else " (not every R between)")
        for k, rs in where.items()
        if rs
    )
    built_in = dict(
        zip(
            [x.name for x in derive.load_builtin("bouncing_disk").parameters],
            derive.load_builtin("bouncing_disk").parameter_values,
            strict=True,
        )
    )
    own_k, own_r = built_in["I"] / (built_in["m"] * built_in["R"] ** 2), built_in["R"]
    own_seen = (own_k, own_r) in scan and seen(scan[(own_k, own_r)])
    searched = f"R in [{min(SPIRAL_RADII)}, {max(SPIRAL_RADII)}] ({len(SPIRAL_RADII)} radii) x I/(m R^2) in {list(SPIRAL_INERTIA)}"
    spiral_text = (
        f"The paper's picture (one bounce reaching angles beyond pi at long times, two bounces cutting in at the "
        f"same angles and shorter times, for the reason the paper gives: one impact cannot give the spin in the "
        f"time) appears {found}, at unit drop height, of {searched} searched; "
        f"{'also' if own_seen else 'not'} at the built-in disk (R = {own_r}, I = {own_k:g} m R^2). The paper gives no R or I"
        if spiral_seen
        else f"Over {searched} no two-bounce band cuts into a one-bounce region beyond pi"
    )
    return Claim(
        "paper1.fig3.features",
        "paper1",
        "Figs. 3 and 4, §V.A",
        "the maps show 'a zero bounce wedge, a lack of symmetry, and a spiral pattern': (i) 'For very small time "
        "increments and angles, simply doing nothing gives a small enough error'; (ii) 'The abrupt edge and the "
        "lack of symmetry is a product of the way the angle is defined in the simulation; theta = 0 is not "
        "identified with theta = 2pi. If this were changed, the zero bounce wedge would likely increase'; (iii) "
        "'a two-bounce spiral cutting in the middle of the one-bounce spiral where there is a large angle, yet "
        "relatively short amount of time', because one bounce cannot give enough spin in that time",
        "confirmed-numeric" if spiral_seen else "refuted",
        f"judged on the reproduced map (paper1.fig3.controllability_map, reading {meta['reading']}) and, for the "
        f"spiral, on coarse maps at several radii. (i) Confirmed: the map's zero-bounce points are "
        f"{zf['points']} (theta_f <= {zf['max_theta_f']:.4f} rad, T <= {zf['max_T']:.4f} s), exactly the "
        f"{zf['predicted_by_disk_sim']} grid points where the independent simulator's zero-bounce error is below "
        "1e-2 (apex reading: E = 50 theta_f^4 + 5 T^4); a small wedge at small T and small angle set by the "
        "tolerance and the weights alone, as the paper says. In the time_T reading (T_f = T, y(T) = 1 - g T^2/2) "
        f"it is theta_f < {z['quartic_theta_max']:.4f} rad, T < {z['quartic_T_max']:.4f} s, "
        f"{z['quartic_grid_points']} grid points (k = 2: {z['quadratic_grid_points']}). (ii) Confirmed: the map is "
        f"not symmetric under theta_f -> 2 pi - theta_f ({asym['mirror_pairs_differing']} of the "
        f"{asym['mirror_pairs']} mirror pairs differ; failures {asym['failures_theta_below_pi']} below pi, "
        f"{asym['failures_theta_above_pi']} above), and no point with theta_f > pi is reached without a bounce "
        f"({asym['zero_bounce_theta_above_pi']} points); with theta identified mod 2 pi the zero-bounce set becomes "
        f"its mirror union ({z['quartic_grid_points_identified']} instead of {z['quartic_grid_points']} points in "
        "the time_T reading): it does increase. (iii) Confirmed for small disks, not for the built-in one: one "
        "impact from rest at x = 0 gives x_f / theta_f = x_dot+ / theta_dot+ (both grow linearly in the flight), "
        "which depends on the tilt alone and is proportional to R; with |x_f| < 1e-2^(1/4) = 0.316 one bounce "
        f"reaches at most theta_f = {sp_['one_bounce_theta_bound']:.2f} rad at R = 0.1 (steepest rising tilt "
        f"{sp_['max_rising_tilt']:.3f} rad), and the reproduced map's one-bounce points end at "
        f"{sp_['one_bounce_max_theta_f']:.2f} rad; there the large angles need two bounces at every T and the "
        "map's spiral is the edge of the no-solution region (the least solvable T grows with theta_f). On the "
        f"coarse map (20 x 8): {scan_text}. {spiral_text}",
        "E_0(T, theta_f) = (g*T**2/2)**k + 50*theta_f**k, k = 4 (literal) or 2",
        {
            "judged": {
                "reading": "zero bounces: free fall from rest, T_f = T, residuals (0, g T^2/2, theta_f, 0); "
                "E = <q, Aq> literal (k = 4) and as weighted squares (k = 2); Table 1 grid with endpoints",
                "range": {"g": G, "theta_f": [*THETA_RANGE, THETA_RESOLUTION], "T": [*T_RANGE, T_RESOLUTION]},
            },
            "zero_bounce": {k: (round(v, 6) if isinstance(v, float) else v) for k, v in z.items()},
            "spiral_scan": {f"{k},{r}": v for (k, r), v in scan.items()},
        },
        kind="behaviour",
        search=Search(
            behaviour="the two-bounce spiral cutting into the one-bounce spiral at large angles and short times",
            unstated=("R", "I"),
            parameters=(
                Parameter("R", min(SPIRAL_RADII), max(SPIRAL_RADII), len(SPIRAL_RADII), "disk radius, drop height 1"),
                Parameter("I", min(SPIRAL_INERTIA), max(SPIRAL_INERTIA), len(SPIRAL_INERTIA), "I / (m R^2)"),
            ),
            releases=ctl.STARTS,
            steps=ctl.MAX_BOUNCES,
            found=found,
        ),
    )


def _between(values: list[float]) -> int:
    """How many radii of SPIRAL_RADII lie between the least and the largest of ``values``."""
    return sum(min(values) <= r <= max(values) for r in SPIRAL_RADII)


# -------------------------------------------------------------------- §VI


def _bouncing_table(amplitude: float, omega: float) -> tuple[tuple[Map, Map, Density], float]:
    """The (t, y_dot+) map of the disk on the table v(t) = A sin(omega t), u = 0, slippery law (5).

    The reset is impactgen's moving-guard law of bouncing_disk (``kind="moving"``); flights are exact
    (parabolas), the impact time the first root of y(t) - R - v(t) after the last impact.
    """
    model = derive.load_builtin("bouncing_disk")
    ev = ResetEvaluator(derive_reset(model, "table", "moving"), model.parameter_values)
    p = dict(zip([s.name for s in model.parameters], model.parameter_values, strict=True))
    r, g = p["R"], p["g"]

    def v(t: float) -> float:
        return amplitude * math.sin(omega * t)

    def vd(t: float) -> float:
        return amplitude * omega * math.cos(omega * t)

    def step(s: np.ndarray) -> np.ndarray:
        t0, yd0 = float(s[0]), float(s[1])

        def gap(tau: float) -> float:
            return yd0 * tau - g * tau**2 / 2 - (v(t0 + tau) - v(t0))

        h = 1e-3 / (1.0 + omega)
        tau = h
        while gap(tau) > 0:
            tau += h
        t1 = t0 + brentq(gap, tau - h, tau, xtol=1e-15, rtol=1e-15)
        ydm = yd0 - g * (t1 - t0)
        res = ev([0.0, r + v(t1), 0.0], [0.0, ydm, 0.0], [0.0, v(t1)], [0.0, vd(t1)])
        assert res.status == OK and res.qd_plus is not None
        return np.array([t1, float(res.qd_plus[1])])

    def jac(s: np.ndarray, h: float = 1e-6) -> np.ndarray:
        cols = [(step(s + h * e) - step(s - h * e)) / (2 * h) for e in np.eye(2)]
        return np.array(cols).T

    def density(s: np.ndarray) -> float:
        # |h_dot| = |y_dot - v_dot(t)|: the flux density of Liouville measure through the moving guard.
        return abs(float(s[1]) - vd(float(s[0])))

    return (step, jac, density), g


@cache
def slippery_analysis() -> dict[str, Any]:
    out: dict[str, Any] = {}
    # (a) the disk on the fixed parabola, elastic (slippery) law: exact Poincaré Jacobian (the vertical-offset
    # geometry, whose guard is linear in y: the reduced section (x, x_dot, y_dot, theta_dot))
    model = derive.load_builtin("disk_on_parabola_vertical")
    pm = PoincareMap(model, ["surface"], kinds={"surface": "elastic"})
    p = np.array(model.parameter_values)
    kappa = dict(zip([s.name for s in model.parameters], model.parameter_values, strict=True))["kappa"]
    rng = np.random.default_rng(13)
    devs: list[float] = []
    dens: list[float] = []
    while len(devs) < 200:
        x, xd, thd = rng.uniform(-0.6, 0.6), rng.normal(), rng.normal() * 3
        yd = 2 * kappa * x * xd + rng.uniform(0.3, 4.0)  # post-impact: h_dot = 2 kappa x x_dot - y_dot < 0
        s = np.array([x, 0.0, xd, yd, thd])
        res = pm(s, [], [([], [])], p, jacobian=True)
        if res.status != 0 or res.jac_x is None or res.x is None:
            continue
        devs.append(abs(float(np.linalg.det(res.jac_x)) - 1.0))
        rho0, rho1 = abs(2 * kappa * s[0] * s[2] - s[3]), abs(2 * kappa * res.x[0] * res.x[2] - res.x[3])
        dens.append(float(abs(rho1 / rho0 - 1.0)))
    out["parabola_states"] = len(devs)
    out["parabola_det_worst"] = float(max(devs))
    out["parabola_det_median"] = float(np.median(devs))
    out["parabola_density_worst"] = float(max(dens))
    # its vertical period-1 orbit (x = x_dot = 0; theta cyclic): multipliers on (x, x_dot, y_dot, theta_dot)
    s = np.array([0.0, 0.0, 0.0, 2.0, 0.7])
    res = pm(s, [], [([], [])], p, jacobian=True)
    assert res.x is not None and res.jac_x is not None
    keep = [0, 2, 3, 4]
    lam = np.linalg.eigvals(res.jac_x[np.ix_(keep, keep)])
    out["parabola_orbit_defect"] = float(np.max(np.abs(res.x[keep] - s[keep])))
    out["parabola_orbit_moduli"] = sorted(float(abs(m)) for m in lam)
    out["parabola_orbit_product"] = float(abs(np.prod(lam)))
    # (b) the disk on the sinusoidally moving table (the guard depends on time): the same with a density.
    amplitude, omega = 0.01, 2 * math.pi * 5
    (step, jac, density), g = _bouncing_table(amplitude, omega)
    raw: list[float] = []
    weighted: list[float] = []
    rng = np.random.default_rng(17)
    for _ in range(60):
        t0 = rng.uniform(0, 2 * math.pi / omega)
        s0 = np.array([t0, amplitude * omega * math.cos(omega * t0) + rng.uniform(0.5, 2.0)])
        d = float(np.linalg.det(jac(s0)))
        raw.append(abs(d - 1.0))
        weighted.append(abs(d * density(step(s0)) / density(s0) - 1.0))
    out["table_states"] = len(raw)
    law = derive_reset(derive.load_builtin("bouncing_disk"), "table", "moving")
    out["table_law"] = str(sp.simplify(law.qd_plus[1].xreplace({S("u"): 0, S("u_dot"): 0})))
    out["table_raw_det_median"] = float(np.median(raw))
    out["table_raw_det_worst"] = float(max(raw))
    out["table_weighted_worst"] = float(max(weighted))
    out["table_weighted_median"] = float(np.median(weighted))
    period = 2 * math.pi / omega
    for name, phase in (("top", 0.25), ("bottom", 0.75)):
        s0 = np.array([phase * period, g * period / 2])
        s1 = step(s0)
        lam = np.linalg.eigvals(jac(s0))
        out[f"table_{name}_defect"] = float(abs(s1[0] - s0[0] - period) + abs(s1[1] - s0[1]))
        out[f"table_{name}_moduli"] = sorted(float(abs(m)) for m in lam)
        out[f"table_{name}_product"] = float(abs(np.prod(lam)))
    return out


def slippery_no_stable_orbits() -> Claim:
    a = slippery_analysis()
    pm_ = ", ".join(f"{m:.6f}" for m in a["parabola_orbit_moduli"])
    top = ", ".join(f"{m:.6f}" for m in a["table_top_moduli"])
    bot = ", ".join(f"{m:.6f}" for m in a["table_bottom_moduli"])
    products = [a["parabola_orbit_product"], a["table_top_product"], a["table_bottom_product"]]
    worst_product = max(abs(float(x) - 1.0) for x in products)
    ok = float(a["parabola_det_worst"]) <= 1e-9 and float(a["table_weighted_worst"]) <= 1e-6 and worst_product <= 1e-6
    return Claim(
        "paper1.sec6.slippery_no_stable_orbits",
        "paper1",
        "§VI",
        "'Another qualitative difference is that exponentially stable periodic orbits are impossible under "
        "systems with the slippery impact law. This is no longer the case for impacts of the form (9)'",
        "confirmed-numeric" if ok else "refuted",
        "the paper argues only by the preceding sentence (the slippery law (5) is volume-preserving, citing [18]); "
        "read as stated for impact systems (Q, L, h) with the slippery law (5) and a guard h(q) or h(q, t) given "
        "in advance (open loop). Mechanism: Liouville volume is preserved by the flights and by the variational "
        "reset, so the impact-to-impact map preserves the flux measure |h_dot| dq dp on the section; then "
        "det DP(s) = rho(s)/rho(P(s)) with rho = |h_dot|, the product of the multipliers of any periodic orbit has "
        "modulus 1 and they cannot all lie inside the unit circle (nor, with energy conserved, all those on an "
        "energy level: the level map preserves the induced measure). Checked: (a) disk_on_parabola_vertical with "
        "kinds={'surface': 'elastic'} (derive.poincare.PoincareMap, exact Jacobian) at "
        f"{a['parabola_states']} random post-impact states: |det DP - 1| median {bound(float(a['parabola_det_median']))}, "
        f"worst {bound(float(a['parabola_det_worst']))}; here rho itself returns unchanged (worst "
        f"{bound(float(a['parabola_density_worst']))}) because h is quadratic along a ballistic flight, so det = 1 "
        "exactly. Its vertical period-1 orbit (x = x_dot = 0, y_dot+ = 2, theta_dot = 0.7; defect "
        f"{bound(float(a['parabola_orbit_defect']))}) has multiplier moduli {pm_} on (x, x_dot, y_dot, theta_dot): "
        "energy and theta_dot give 1, the rest come in a pair of product 1: a neutral orbit on a 2-dimensional "
        "family (the rebound speed and the spin are free), not attracting. (b) A time-dependent guard: the disk on "
        "the table v(t) = 0.01 sin(2 pi 5 t), u = 0, impactgen's moving-guard law (kind 'moving'), exact flights, "
        f"map (t, y_dot+) with finite-difference Jacobian at {a['table_states']} random states: det DP itself is "
        f"not 1 (|det - 1| median {float(a['table_raw_det_median']):.2e}, worst {float(a['table_raw_det_worst']):.2e}) "
        f"but det DP * rho(P s)/rho(s) with rho = |y_dot - v_dot| is 1 (median "
        f"{bound(float(a['table_weighted_median']))}, worst {bound(float(a['table_weighted_worst']))}); the "
        f"period-1 orbits impacting at the top and bottom of the stroke have multiplier moduli {top} and {bot}. "
        f"Largest |prod|lambda| - 1| over the three orbits {worst_product:.1e}. No exponentially stable orbit "
        "in either case. Limit of the reading: if the guard is moved by state feedback (u chosen from the "
        "pre-impact state), the closed-loop map is no longer of this form and the statement does not apply: the "
        f"derived moving-table law at u = 0 is y_dot+ = {a['table_law']}, so the feedback v_dot = (1 - alpha)"
        "(y_dot- + y*)/2 at a fixed impact height gives y_dot+ - y* = alpha (y_dot+_prev - y*), multiplier alpha",
        "det DP(s) = |h_dot(s)| / |h_dot(P(s))|",
        {
            "judged": {
                "reading": "impact systems with the slippery law (5) and a guard fixed in advance, h(q) or h(q, t) "
                "(open loop); 'exponentially stable' = all multipliers inside the unit circle, or all those on the "
                "energy level",
                "range": {
                    "parabola": "default parameters (m=1, R=0.1, I=0.005, g=9.81, kappa=1), 200 states with "
                    "|x| <= 0.6, x_dot ~ N(0,1), theta_dot ~ N(0,9), separation rate in [0.3, 4]",
                    "moving table": "A = 0.01, omega = 2 pi 5, 60 states with phase uniform, relative rebound "
                    "speed in [0.5, 2]",
                },
            },
            "slippery": {k: ([round(x, 9) for x in val] if isinstance(val, list) else val) for k, val in a.items()},
        },
        kind="general",
        general=General(
            range="impact systems with the slippery law (5) and a guard fixed in advance, h(q) or h(q, t); checked "
            "on a fixed curved guard (the parabola) and a moving one (the table v(t))",
            paper_case="the disk on the parabola under the slippery law (5), §VI's comparison with Fig. 5",
            included=True,
            holds_at_paper_case=float(a["parabola_det_worst"]) <= 1e-9,
            holds="every orbit checked has |prod lambda| = 1 (no exponentially stable orbit)",
            fails="" if ok else "a multiplier product differs from 1",
        ),
        orbits=(
            Orbit("the vertical period-1 orbit on the parabola", 2, tuple(a["parabola_orbit_moduli"]), "neutral"),
            Orbit("the moving table's orbit at the top of the stroke", 0, tuple(a["table_top_moduli"]), "unstable"),
            Orbit(
                "the moving table's orbit at the bottom of the stroke", 0, tuple(a["table_bottom_moduli"]), "unstable"
            ),
        ),
    )


# --------------------------------------------------------------------- §V


@cache
def rate_terms() -> dict[str, Any]:
    model = derive.load_builtin("bouncing_disk")
    law = derive_reset(model, "table")
    m, inertia, r = S("m"), S("I"), S("R")
    x, xd, yd, thd = S("x"), S("x_dot"), S("y_dot"), S("theta_dot")
    ud, vd, u = S("u_dot"), S("v_dot"), S("u")
    w = ud * x + vd
    px, py, pth = m * xd, m * yd, inertia * thd
    printed = (
        sp.sqrt(px**2 + (py - m * w) ** 2 + m / inertia * pth**2 - m / (inertia + m * r**2) * (r * px - pth) ** 2)
        + m * w
    )
    ours = sp.simplify((m * law.qd_plus[1]).xreplace({u: 0}))
    still = {ud: 0, vd: 0}
    static = ours.xreplace(still)
    out: dict[str, Any] = {}
    out["printed_equal"] = sp.simplify(_positive(ours - printed)) == 0
    # the rates enter only through w = u_dot*x + v_dot, the vertical speed of the table under the contact point
    out["through_w"] = sp.simplify(sp.diff(ours, ud) - x * sp.diff(ours, vd)) == 0
    # at any u, only through dh/dt = (x cos u + y sin u) u_dot + v_dot
    full = sp.Matrix(law.qd_plus)
    s_u = S("x") * sp.cos(u) + S("y") * sp.sin(u)
    out["through_ht"] = all(sp.simplify(sp.diff(e, ud) - s_u * sp.diff(e, vd)) == 0 for e in full)
    # Galilean reading: the law in the frame moving with the table's contact point, shifted back
    galilean = m * w + static.xreplace({yd: yd - w})
    out["galilean"] = sp.simplify(_positive(ours - galilean)) == 0
    # p_x+ and p_theta+ carry no rate term at u = 0
    out["others_rate_free"] = all(
        sp.simplify(sp.diff(e.xreplace({u: 0}), sym)) == 0 for e in (full[0], full[2]) for sym in (ud, vd)
    )
    c_v = sp.simplify(_positive(sp.diff(ours, vd).xreplace(still)))
    out["coef_v_dot"] = c_v
    out["coef_u_dot"] = sp.simplify(_positive(sp.diff(ours, ud).xreplace(still)))
    out["coef_no_slip"] = sp.simplify(
        _positive(c_v.xreplace({xd: -r * thd}).xreplace({yd: -sp.Symbol("c", positive=True)}))
    )
    out["derived"] = ours
    return out


def py_rate_terms() -> Claim:
    rt = rate_terms()
    ok = all(bool(rt[k]) for k in ("printed_equal", "through_w", "through_ht", "galilean", "others_rate_free"))
    return Claim(
        "paper1.sec5.py_rate_terms",
        "paper1",
        "§V, p_y+ for u = 0",
        "p_y+ = sqrt(p_x^2 + [p_y - m(u_dot x + v_dot)]^2 + m/I p_theta^2 - m/(I + mR^2)(R p_x - p_theta)^2) "
        "+ m(u_dot x + v_dot): the table's tilt rate u_dot and height rate v_dot enter through m(u_dot x + v_dot)",
        "confirmed-symbolic" if ok else "refuted",
        "reading: the table surface is the line (-sin u, cos u).p = v (h = x sin u - y cos u + R + v); it tilts "
        "about its point nearest the origin (at u = 0 the point (0, v)), so at u = 0 the table point under the "
        "contact (x, v) moves vertically at u_dot x + v_dot and has no tangential velocity; the paper's x is the "
        "disk centre's, which at u = 0 is also the contact point's abscissa; theta counter-clockwise with the "
        "paper's form R dtheta + cos u dx + sin u dy. Under it, from derive_reset(bouncing_disk, 'table') (law "
        f"(10)): derived minus printed m*y_dot+ at u = 0 simplifies to 0 ({'yes' if rt['printed_equal'] else 'no'}); "
        f"d/du_dot - x d/dv_dot of it vanishes ({'yes' if rt['through_w'] else 'no'}), so the rates enter only "
        "through w = u_dot x + v_dot; at any u every component of the reset depends on them only through "
        f"dh/dt = (x cos u + y sin u) u_dot + v_dot ({'yes' if rt['through_ht'] else 'no'}), the normal speed of the "
        "table at the contact point (x + R sin u, y - R cos u), whose abscissa along the table is x cos u + y sin u; "
        f"p_y+ = m w + [stationary-table p_y+ at y_dot - w] identically ({'yes' if rt['galilean'] else 'no'}): the "
        "law is the fixed-table one in the frame moving with the table's contact point; p_x+ and p_theta+ carry no "
        f"rate term at u = 0 ({'yes' if rt['others_rate_free'] else 'no'}). Coefficients at u_dot = v_dot = 0: "
        f"d p_y+/d v_dot = {rt['coef_v_dot']}, d p_y+/d u_dot = x times it; with no slip at the contact "
        f"(x_dot = -R theta_dot) it is {rt['coef_no_slip']}, the 2m of a moving elastic wall. Readings tried: "
        "pivot at (0, v) (holds); pivot at the origin (same vertical speed u_dot x at (x, v) at u = 0, so the same "
        "p_y+; its tangential table speed -u_dot v would only matter for rolling relative to the table, which "
        "the paper's eta~ does not use)",
        f"p_y+ = {rt['derived']}",
        {
            "judged": {
                "reading": "table tilting about its point nearest the origin ((0, v) at u = 0); x = contact abscissa "
                "at u = 0; rolling form R dtheta + cos u dx + sin u dy relative to the fixed frame",
                "direction": "rates enter only through dh/dt = (x cos u + y sin u) u_dot + v_dot",
            },
            "coef_v_dot": str(rt["coef_v_dot"]),
            "coef_u_dot": str(rt["coef_u_dot"]),
        },
        kind="formula",
    )


def _judged(c: Claim) -> Claim:
    """Move ``extra["judged"]`` into :attr:`Claim.judged` (strings; structured values as JSON)."""
    j = c.extra.get("judged")
    if not j:
        return c
    rest = {k: v for k, v in c.extra.items() if k != "judged"}
    text = {k: v if isinstance(v, str) else json.dumps(v, sort_keys=True) for k, v in j.items()}
    return replace(c, extra=rest, judged=text)


@cache
def claims() -> list[Claim]:
    """The extra paper-1 claims, in paper order."""
    return [_judged(c) for c in (py_rate_terms(), controllability_map(), features(), slippery_no_stable_orbits())]

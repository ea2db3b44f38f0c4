"""Paper 1, Figs. 5 and 6 (§VI): the disk on the parabola, judged under both contact geometries.

The paper bounces a disk of radius R on the parabola y = κx² and gives neither the parameters nor
the contact model. Two geometries (issue 32 §1, :mod:`verify.paper1.limit_cycle`):

* ``true``: ``disk_on_parabola``, the disk touching the parabola where its centre is R along the
  normal from the foot point (derive/surfaces.py (S1)-(S3)), rolling at the foot point;
* ``vertical``: ``disk_on_parabola_vertical``, the centre R vertically above the parabola, its
  small-slope approximation (the disk then overlaps the surface, by
  :func:`verify.paper1.limit_cycle.vertical_overlap`).

``paper1.fig5.stable_limit_cycle`` recomputes the orbit, its multipliers and its basin in both;
``paper1.fig6.spin_direction`` reads the product search of :mod:`verify.paper1.spin_search`
(``impactgen reproduce paper1-fig6``, committed in generated/reproductions).
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from verify.claims import Claim, Orbit, Parameter, Search

REPRO = Path(__file__).resolve().parents[2] / "generated" / "reproductions"
GEOMETRY_TEXT = {
    "true": "true contact geometry (disk_on_parabola: centre R along the normal from the foot point)",
    "vertical": "vertical-offset approximation (disk_on_parabola_vertical: centre R above the parabola)",
}


@cache
def search() -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The committed Fig. 6 search (impactgen reproduce paper1-fig6): its record and its rows."""
    from verify.paper1.spin_search import STEM, read_table

    meta = json.loads((REPRO / f"{STEM}.json").read_text())
    rows = read_table((REPRO / f"{STEM}.csv").read_bytes())
    return meta, rows


def _moduli(values: Any) -> str:
    return ", ".join(f"{m:.6f}" for m in sorted(float(abs(v)) for v in values))


def _section_moduli(orbit: Any) -> tuple[float, ...]:
    """The moduli of the orbit's multipliers on its section: on a full section, without the one
    trivial multiplier (the direction off the guard, reported apart)."""
    moduli = sorted(float(abs(m)) for m in orbit.multipliers)
    if orbit.constraints:
        trivial = float(abs(orbit.constraints[0][1]))
        moduli.pop(min(range(len(moduli)), key=lambda i: abs(moduli[i] - trivial)))
    return tuple(round(m, 6) for m in moduli)


def stable_limit_cycle() -> Claim:
    from verify.paper1.limit_cycle import analyse, vertical_overlap

    meta, _ = search()
    basin = meta["basin"]["rows"]
    parts: list[str] = []
    orbit_records: list[Orbit] = []
    stable: dict[str, bool] = {}
    record: dict[str, dict[str, Any]] = {}
    for g in ("true", "vertical"):
        lc = analyse(geometry=g)
        orbit = lc.orbit
        level = orbit.level_multipliers
        _, quotient, grad_drift = orbit.conserved[0]
        rows = [r for r in basin if r["geometry"] == g]
        settled = sum(int(r["settled"]) for r in rows)
        stable[g] = orbit.spectral_radius_on_level < 1.0 and lc.perturbed == "converges"
        trivial = ""
        if orbit.constraints:
            trivial = (
                f" (on the full post-impact state; the trivial multiplier {abs(orbit.constraints[0][1]):.6f} is the "
                "direction off the guard, reported apart)"
            )
        parts.append(
            f"{GEOMETRY_TEXT[g]}: released from rest at (0.3, 1.0) it is within 1e-6 of a period-{lc.period} orbit "
            f"after {lc.settle_bounces} bounces (energy constant to {lc.energy_drift:.1e}), impacts at x = "
            f"{', '.join(f'{x:.6f}' for x in lc.impact_x)}, theta_dot = {abs(lc.state[lc.names.index('theta_dot')]):.0f} "
            f"(Newton residual {'< 1e-13' if lc.residual < 1e-13 else f'{lc.residual:.1e}'}); multipliers of "
            f"P^{lc.period} on ({', '.join(lc.names)}): moduli {_moduli(lc.multipliers)}{trivial}; the energy's "
            f"quotient multiplier {quotient.real:.12f} (grad E a left eigenvector to {grad_drift:.1e}); on the energy "
            f"level {_moduli(level)}, spectral radius {orbit.spectral_radius_on_level:.6f}: exponentially stable on "
            f"its level, and neutral across levels (on a {orbit.family_dimension}-dimensional family of such orbits, "
            f"one per energy, {orbit.level_family_dimension} within a level); a 1e-4 perturbation along the level "
            f"{lc.perturbed}; basin on the release's energy level: {settled} of {len(rows)} releases from rest at "
            f"y0 = 1.0, x0 in [-0.9, 0.9], settle on it within {meta['basin']['bounces']} bounces"
        )
        orbit_records.append(
            Orbit(
                f"{g} geometry: the period-{lc.period} orbit from (0.3, 1.0)",
                orbit.family_dimension,
                _section_moduli(orbit),
                "neutral" if orbit.family_dimension > 0 else ("attracting" if stable[g] else "unstable"),
            )
        )
        record[g] = {
            "period": lc.period,
            "impact_x": [round(x, 6) for x in lc.impact_x],
            "level_moduli": [round(float(abs(m)), 6) for m in sorted(level, key=abs)],
            "basin": [settled, len(rows)],
        }
    lc_v = analyse(geometry="vertical")
    overlap = vertical_overlap(lc_v.impact_x[0]) / 0.1
    slopes = (0.1, 0.25, 0.5, 1.0, 1.5)
    by_slope = ", ".join(f"{vertical_overlap(m / 2) / 0.1:.3f} R at slope {m:g}" for m in slopes)
    ok = all(stable.values()) and all(r["basin"][1] > 0 for r in record.values())
    return Claim(
        "paper1.fig5.stable_limit_cycle",
        "paper1",
        "Fig. 5, §VI",
        "the ball bouncing on the parabola appears to have an exponentially stable limit cycle",
        "confirmed-numeric" if ok else "refuted",
        "the paper gives no parabola model and no parameters; judged at the built-in parameters (m, R, I, g, kappa) "
        "= (1, 0.1, 0.005, 9.81, 1) in both contact geometries, theta cyclic and dropped, the uncontrolled map "
        "compiled. " + ". ".join(parts) + f". The vertical offset is an approximation: at its own orbit "
        f"(slope {2 * lc_v.impact_x[0]:.3f}) the approximate disk overlaps the parabola by {overlap:.3f} R (R minus "
        f"the centre's true distance; {by_slope}), and the true geometry moves the impacts inwards and contracts faster. Holds in both: an exponentially stable "
        "period-2 orbit on each energy level",
        f"period 2; true: impact_x = {record['true']['impact_x']}; vertical: impact_x = {record['vertical']['impact_x']}",
        judged={
            "range": "an existence claim ('appears to have'), confirmed at the built-in parameters in both geometries "
            "(true contact and vertical offset), with the basin over 19 releases on the Fig. 5 energy level; the "
            "parameters the paper omits are searched in paper1.fig6.spin_direction",
            "consistency": "paper1.fig6.spin_direction: the same runs (spin after the first impact, settled spin 0)",
        },
        kind="behaviour",
        orbits=tuple(orbit_records),
        extra={
            "geometries": record,
            "vertical_overlap_R": round(overlap, 4),
            "period": record["true"]["period"],
            "impact_x": record["true"]["impact_x"],
        },
    )


def spin_direction() -> Claim:
    from verify.paper1 import spin_search as ss
    from verify.paper1.limit_cycle import analyse, mirror_defect

    _, rows = search()
    summary = ss.summary(rows)
    found = {g: s for g, s in summary.items() if s["opposite"] > 0}
    fig5 = []
    for g in ("true", "vertical"):
        lc = analyse(geometry=g)
        w = lc.spins
        signs = np.sign(w[np.abs(w) > 1e-9])
        changes = int(np.sum(signs[1:] != signs[:-1]))
        settled = float(np.max(np.abs(lc.orbit.points[:, lc.names.index("theta_dot")])))
        commute, symmetric = mirror_defect(lc)
        fig5.append(
            f"{g}: the first impact gives theta_dot = {w[0]:+.4f} rad/s, then the spin changes sign {changes} times "
            f"in {len(w) - 1} bounces and the settled orbit has |theta_dot| "
            f"{'< 1e-8' if settled < 1e-8 else f'= {settled:.1e}'}; the mirror S (x, theta -> -x, -theta) commutes "
            f"with the map to {commute:.1e} and the settled orbit's second point is S of its first to {symmetric:.1e}, "
            "so its spins are w and -w"
        )

    def cells(triples: list[tuple[float, float, float]]) -> str:
        return "; ".join(f"(kappa, R, I/mR^2) = ({k:g}, {r:g}, {i:g})" for k, r, i in triples)

    def window(g: str) -> str:
        s = summary[g]
        if not s["window_opposite"]:
            return f"no run of {g} shows it even over impacts {ss.WINDOW[0]}-{ss.WINDOW[1]}"
        return (
            f"over impacts {ss.WINDOW[0]}-{ss.WINDOW[1]} (what a plot of impactgen simulate's default 100 impacts "
            f"shows) {s['window_opposite']} runs of {g} have a one-signed spin opposite to the first, at "
            f"{cells(s['window_where'])}; {s['window_then_steady']} of them keep a steady spin of that sign"
        )

    def where(g: str) -> str:
        s = summary[g]
        if not s["opposite"]:
            return (
                f"{g}: none of {s['completed']} completed runs ({s['steady']} end in a steady spin at all, each of "
                f"the first spin's sign); {window(g)}"
            )
        return (
            f"{g}: {s['opposite']} of {s['completed']} completed runs ({s['as_printed']} as printed, first clockwise; "
            f"{s['default_disk']} with the default disk), at {cells(s['where'])}; {window(g)}"
        )

    search_text = (
        f"kappa in {list(ss.KAPPAS)} x R in {list(ss.RADII)} (2 kappa R < 1) x I/(m R^2) in {list(ss.RATIOS)} "
        f"(ball, disk, ring) x {len(ss.RELEASES)} releases from rest (x0 in {{-0.6, -0.3, -0.1, 0.1, 0.3, 0.6}}, "
        f"h0 in {{0.3, 0.9}} above the resting height), in both geometries (true contact and vertical offset), "
        f"{ss.BOUNCES} bounces each, the last "
        f"{ss.TAIL} examined: {len(rows)} runs"
    )
    verdict = "confirmed-numeric" if found else "refuted"
    if found:
        conclusion = (
            "the reported behaviour (a first spin one way and a steady spin the other) occurs, so the claim holds "
            "for the parameters and geometry listed only; it depends on the modelling choice where only one "
            "geometry shows it: " + "; ".join(where(g) for g in ("true", "vertical"))
        )
    else:
        conclusion = (
            "no run of the search ends in a steady spin opposite to its first spin, in either geometry: "
            + "; ".join(where(g) for g in ("true", "vertical"))
            + ". The steady-state half fails across the searched range, in both geometries: a spin that is "
            "one-signed over a finite window of a plot dies out or turns later, which may be what the figure shows"
        )
    return Claim(
        "paper1.fig6.spin_direction",
        "paper1",
        "Fig. 6",
        "on the Fig. 5 trajectory the ball begins rotating clockwise while its steady-state behaviour is "
        "counter-clockwise rotation",
        verdict,
        "theta counter-clockwise, as in the paper's rolling form R dtheta + cos u dx + sin u dy (x_dot = -R theta_dot "
        "on a flat floor; read with §III's printed x_dot = R theta_dot the same motion has the opposite name, "
        "paper1.sec3.rolling_condition, so 'clockwise' and 'counter-clockwise' are judged as 'one sign, then the "
        "other'). At the Fig. 5 release (0.3, 1.0) and the built-in parameters: "
        + "; ".join(fig5)
        + ". A steady spin is a tail of one sign with |theta_dot| > 1e-6 throughout. The paper gives no "
        f"parameters, so they were searched as a product: {search_text} "
        f"(impactgen reproduce paper1-fig6, generated/reproductions/paper1_fig6_spin.csv). Result: {conclusion}",
        "theta_dot after the first impact and over the settled tail, per run: paper1_fig6_spin.csv",
        judged={
            "range": search_text + "; " + "; ".join(where(g) for g in ("true", "vertical")),
            "reading": "spin read in both orientations of theta (§V counter-clockwise and §III clockwise, "
            "paper1.sec3.rolling_condition); 'steady-state rotation' read as a one-signed spin that does not die out "
            "over the last 200 of 1000 bounces",
            "typical": "tail max |theta_dot| median over the completed runs: "
            + ", ".join(f"{g} {summary[g]['tail_max_median']:.1e}" for g in ("true", "vertical")),
            "consistency": "paper1.fig5.stable_limit_cycle: the same release, settled orbit with theta_dot = 0",
        },
        kind="behaviour",
        search=Search(
            "a first spin of one sign and a steady spin (the last 200 of 1000 bounces one-signed, above 1e-6) of "
            "the other",
            ("kappa", "R", "I_ratio", "x0", "h0"),
            (
                Parameter("kappa", min(ss.KAPPAS), max(ss.KAPPAS), len(ss.KAPPAS)),
                Parameter("R", min(ss.RADII), max(ss.RADII), len(ss.RADII), "each with 2 kappa R < 1"),
                Parameter("I_ratio", min(ss.RATIOS), max(ss.RATIOS), len(ss.RATIOS), "ball, disk, ring"),
                Parameter("x0", -0.6, 0.6, 6, "release abscissa"),
                Parameter("h0", 0.3, 0.9, 2, "release height above the resting height"),
            ),
            len(ss.RELEASES),
            ss.BOUNCES,
            "; ".join(where(g) for g in found) if found else "",
            "both geometries",
        ),
        extra={
            "search": {
                "parameters": {
                    "kappa": list(ss.KAPPAS),
                    "R": list(ss.RADII),
                    "I_ratio": list(ss.RATIOS),
                    "release": [list(r) for r in ss.RELEASES],
                    "geometry": list(ss.GEOMETRY_NAMES),
                },
                "runs": len(rows),
                "bounces": ss.BOUNCES,
                "tail": ss.TAIL,
                "source": "generated/reproductions/paper1_fig6_spin.csv",
            },
            "found": {g: summary[g]["opposite"] for g in ("true", "vertical")},
        },
    )

"""Paper 1, Fig. 6: the search for a first spin one way and a steady spin the other way (issue 32 §2).

Fig. 6 colours the Fig. 5 trajectory by the disk's angular velocity, and the text says that "the
ball begins rotating clockwise while its steady-state behaviour is counter-clockwise rotation".
The paper states none of the parameters, so the claim is judged over all of them, as a product
(:data:`KAPPAS` x :data:`RADII` x :data:`RATIOS` x :data:`RELEASES`, the default disk R = 0.1,
I/(m R^2) = 1/2 at every curvature), in both geometries of :mod:`verify.paper1.limit_cycle`
(the true contact, ``disk_on_parabola``, and the vertical offset, ``disk_on_parabola_vertical``).
m and g only set the units (m = 1, g = 9.81).  A disk whose radius reaches the parabola's smallest
radius of curvature 1/(2 kappa) (at the vertex) would touch it at two points and is left out.

Each run is released from rest at (x0, kappa x0^2 + R + h0) and followed for :data:`BOUNCES`
impacts by the compiled map (value only).  Its row: the first spin (theta_dot after the first
impact; theta counter-clockwise as in paper 1 §V), and over the last :data:`TAIL` impacts the
largest and smallest |theta_dot| and the fraction of positive spins.  A *steady spin* is a tail
whose spins all have one sign and stay above :data:`SPIN_FLOOR` in modulus; the reported
behaviour is a steady spin whose sign is opposite to the first spin's ("as printed": first
negative, i.e. clockwise, and steady positive; the mirror release x0 -> -x0 gives the other).

The search runs as a sweep (:mod:`impactgen.analysis.sweep`) under ``impactgen reproduce
paper1-fig6``, which writes ``generated/reproductions/paper1_fig6_spin.csv`` and ``.json``; the
claim ``paper1.fig6.spin_direction`` reads the committed table, and a test recomputes rows of it.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: The parabola's curvature kappa (y = kappa x^2).
KAPPAS = (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)
#: The disk's radius R (each with 2 kappa R < 1).
RADII = (0.025, 0.05, 0.1, 0.2)
#: The inertia ratio I/(m R^2): a solid ball 2/5, a uniform disk 1/2 (the built-in), a ring 1.
RATIOS = (0.4, 0.5, 1.0)
#: Releases from rest: (x0, the height h0 of the centre above its resting height kappa x0^2 + R).
RELEASES = tuple((x0, h0) for x0 in (-0.6, -0.3, -0.1, 0.1, 0.3, 0.6) for h0 in (0.3, 0.9))
#: Impacts per run, and the tail examined.
BOUNCES = 1000
TAIL = 200
#: A steady spin stays above this modulus (rad/s) over the tail.
SPIN_FLOOR = 1e-6
#: The impacts of a short run's window (a spin one-signed there, opposite to the first, is what a
#: plot of the first 100 impacts shows as "steady").
WINDOW = (51, 100)
GEOMETRY_NAMES = ("true", "vertical")
#: The committed table and record: generated/reproductions/STEM.csv and .json.
STEM = "paper1_fig6_spin"
FLAGS = ("completed", "steady", "opposite", "window_opposite")
HEADER = (
    "geometry",
    "kappa",
    "R",
    "I_ratio",
    "x0",
    "h0",
    "completed",
    "first",
    "tail_max",
    "tail_min",
    "tail_positive",
    "steady",
    "opposite",
    "window_opposite",
)


def points(coarse: bool = False) -> list[dict[str, Any]]:
    """The search's points, both geometries (``coarse``: the default disk at kappa = 1 only, for tests)."""
    out = []
    kappas = (1.0,) if coarse else KAPPAS
    radii = (0.1,) if coarse else RADII
    ratios = (0.5,) if coarse else RATIOS
    for geometry in GEOMETRY_NAMES:
        for kappa in kappas:
            for radius in radii:
                if 2.0 * kappa * radius >= 1.0:
                    continue
                for ratio in ratios:
                    for x0, h0 in RELEASES:
                        out.append(
                            {"geometry": geometry, "kappa": kappa, "R": radius, "I_ratio": ratio, "x0": x0, "h0": h0}
                        )
    return [{**p, "index": i} for i, p in enumerate(out)]


def run_point(p: Mapping[str, Any], bounces: int = BOUNCES, tail: int = TAIL) -> dict[str, Any]:
    """One run of the search (the module docstring)."""
    import derive
    from verify.paper1.limit_cycle import GEOMETRIES, disk_map, spins_of_run

    model = derive.load_builtin(GEOMETRIES[p["geometry"]])
    names = [s.name for s in model.parameters]
    vals = dict(zip(names, model.parameter_values, strict=True))
    vals.update(kappa=float(p["kappa"]), R=float(p["R"]), I=float(p["I_ratio"]) * vals["m"] * float(p["R"]) ** 2)
    dm = disk_map(p["geometry"], tuple(vals[n] for n in names))
    x0, h0, kappa, radius = float(p["x0"]), float(p["h0"]), float(p["kappa"]), float(p["R"])
    w = spins_of_run(dm, [x0, kappa * x0 * x0 + radius + h0, 0.0], bounces)
    row = {k: p[k] for k in ("geometry", "kappa", "R", "I_ratio", "x0", "h0")}
    if w is None:
        return {
            **row,
            "completed": 0,
            "first": None,
            "tail_max": None,
            "tail_min": None,
            "tail_positive": None,
            "steady": 0,
            "opposite": 0,
            "window_opposite": 0,
        }
    t = np.abs(w[-tail:])
    steady = bool(np.all(t > SPIN_FLOOR) and (np.all(w[-tail:] > 0) or np.all(w[-tail:] < 0)))
    first = float(w[0])
    opposite = steady and first * float(w[-1]) < 0
    # what a short run shows (impactgen simulate's default is 100 impacts): impacts 51-100 of one
    # sign, above the floor, opposite to the first
    win = w[WINDOW[0] : WINDOW[1] + 1]
    window = bool(np.all(np.abs(win) > SPIN_FLOOR) and (np.all(win > 0) or np.all(win < 0)) and first * win[0] < 0)
    return {
        **row,
        "completed": 1,
        "first": first,
        "tail_max": float(np.max(t)),
        "tail_min": float(np.min(t)),
        "tail_positive": float(np.mean(w[-tail:] > 0)),
        "steady": int(steady),
        "opposite": int(opposite),
        "window_opposite": int(window),
    }


def task(point: dict[str, Any], seed: int) -> dict[str, Any]:
    """The sweep's task: one run (the runs are deterministic; ``seed`` is unused)."""
    return run_point(point)


def summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per geometry: the runs, those completed, the steady spins, the reported behaviour (opposite
    signs), as printed (first clockwise, steady counter-clockwise), and where it was found."""
    out: dict[str, Any] = {}
    for g in GEOMETRY_NAMES:
        mine = [r for r in rows if r["geometry"] == g]
        done = [r for r in mine if int(r["completed"])]
        steady = [r for r in done if int(r["steady"])]
        opp = [r for r in done if int(r["opposite"])]
        printed = [r for r in opp if float(r["first"]) < 0]
        window = [r for r in done if int(r["window_opposite"])]
        default_disk = [r for r in opp if float(r["R"]) == 0.1 and float(r["I_ratio"]) == 0.5]
        tails = [float(r["tail_max"]) for r in done if r["tail_max"] is not None]
        out[g] = {
            "runs": len(mine),
            "completed": len(done),
            "steady": len(steady),
            "opposite": len(opp),
            "as_printed": len(printed),
            "default_disk": len(default_disk),
            "where": sorted({(float(r["kappa"]), float(r["R"]), float(r["I_ratio"])) for r in opp}),
            "window_opposite": len(window),
            "window_where": sorted({(float(r["kappa"]), float(r["R"]), float(r["I_ratio"])) for r in window}),
            "window_then_steady": len([r for r in window if int(r["steady"])]),
            "tail_max_median": float(np.median(tails)) if tails else None,
        }
    return out


#: Fig. 5's basin: releases from rest at the Fig. 5 height y0 = 1.0 (all on the Fig. 5 release's
#: energy level, E = m g y0), the default parameters, x0 over this grid.
BASIN_X0 = tuple(round(float(x), 4) for x in np.linspace(-0.9, 0.9, 19))
BASIN_Y0 = 1.0
BASIN_BOUNCES = 3000
#: A run has settled on the Fig. 5 orbit when its last state is this close to an orbit point (the
#: vertical geometry's orbit contracts by 0.9887 per two bounces: 3,000 bounces bring 1e-1 to ~1e-9).
BASIN_TOL = 1e-4


def basin_rows(geometry: str) -> list[dict[str, Any]]:
    """Per release of :data:`BASIN_X0`: the distance of the run's last state from the nearest point
    of the Fig. 5 orbit of ``geometry`` (verify.paper1.limit_cycle.analyse) and whether it settled."""
    return basin_rows_at(geometry, BASIN_X0)


def basin_rows_at(geometry: str, xs: Sequence[float]) -> list[dict[str, Any]]:
    """:func:`basin_rows` at the releases ``xs``."""
    from derive.orbits import AnalysisError, MapFailure
    from verify.paper1.limit_cycle import analyse, disk_map

    orbit = analyse(geometry=geometry).orbit
    dm = disk_map(geometry)
    out = []
    for x0 in xs:
        try:
            x = dm.release([x0, BASIN_Y0, 0.0])
            for _ in range(BASIN_BOUNCES):
                x = dm.value(x)
            dist = float(min(np.max(np.abs(x - pt)) for pt in orbit.points))
        except (AnalysisError, MapFailure):
            dist = math.inf
        out.append(
            {
                "geometry": geometry,
                "x0": x0,
                "distance": dist if math.isfinite(dist) else None,
                "settled": int(dist < BASIN_TOL),
            }
        )
    return out


def table_csv(rows: Sequence[Mapping[str, Any]]) -> bytes:
    """The search's table: one row per run, the columns :data:`HEADER`."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    for r in rows:
        w.writerow(
            [
                r[k] if k == "geometry" else (int(r[k]) if k in FLAGS else ("" if r[k] is None else repr(float(r[k]))))
                for k in HEADER
            ]
        )
    return buf.getvalue().encode()


def read_table(data: bytes) -> list[dict[str, Any]]:
    """The rows of :func:`table_csv` (numbers as floats, the flags as ints, an empty cell as None)."""
    reader = csv.reader(io.StringIO(data.decode()))
    head = next(reader)
    if tuple(head) != HEADER:
        raise ValueError(f"{STEM}.csv: unexpected header {head}")
    out = []
    for line in reader:
        row: dict[str, Any] = {}
        for k, v in zip(HEADER, line, strict=True):
            if k == "geometry":
                row[k] = v
            elif k in FLAGS:
                row[k] = int(v)
            else:
                row[k] = float(v) if v else None
        out.append(row)
    return out

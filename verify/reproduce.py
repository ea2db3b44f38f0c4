"""``impactgen reproduce``: the papers' numerical results recomputed from the generated code.

``paper1-fig3`` is paper 1's controllability map (Clark & Kassabova, §V.A, Table 1, Figs. 3 and 4;
the problem, the readings and the solver are in :mod:`verify.paper1.controllability`).  The grid runs as a
sweep (:mod:`impactgen.analysis.sweep`: chunks saved as they finish, ``--resume`` after an interruption,
local processes or Dask), then

* ``REPRO/paper1_fig3.csv``: one row per grid point, the columns
  ``theta_f, T, bounces, E, u_1, v_1, …, u_5, v_5`` (``bounces`` = −1 where no solution was
  found, controls empty where unused), then ``start`` (the start 0..9 that found the solution) and
  ``E_check`` (the error of the independent re-simulation, :func:`verify.paper1.controllability.check_solution`);
* ``REPRO/paper1_fig3.json``: the reading (``final_state``, ``error_form``), the grid and where
  Table 1 gives it, the seed, the solver and its options, the counts, the independent check,
  the three features of §V.A and the timing;
* ``FIGURES/paper1_fig3.{svg,png}`` and ``paper1_fig4.{svg,png}``: the polar plots
  (:mod:`verify.paper1.polar_figures`), beside ``pi_region.{svg,png}``.

REPRO and FIGURES default to ``generated/reproductions`` and ``generated/figures`` of a source
checkout; ``--out DIR`` writes ``DIR/reproductions`` and ``DIR/figures`` instead.  The sweep's
chunks go to ``--work DIR`` (default ``build/sweeps``).
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from impactgen.analysis.sweep import (
    Executor,
    ProcessExecutor,
    Sweep,
    fresh_work_dir,
    load_sweep,
    run_sweep,
)
from impactgen.runtime.machine import machine
from impactgen.runtime.output import with_manifest, write_atomic
from verify.paper1.spin_search import STEM, table_csv

ROOT = Path(__file__).resolve().parents[1]
REPRODUCTIONS = ("paper1-fig3", "paper1-fig6")
FIG3_STEM = "paper1_fig3"
SEED = 20261216
CHUNK_SIZE = 500
CONTENT_REPRO = "reproductions (impactgen reproduce)"
CONTENT_FIGURES = "figures (impactgen stability, impactgen reproduce)"


def default_out() -> Path:
    """``generated/`` of a source checkout, else ``./impactgen-reproductions``."""
    gen = ROOT / "generated"
    return gen if (gen / "README.md").is_file() else Path("impactgen-reproductions")


# ------------------------------------------------------------------ paper 1, Figs. 3 and 4


def fig3_sweep(
    coarse: bool, reading_name: str, check: str = "ode", seed: int = SEED, params: Mapping[str, float] | None = None
) -> Sweep:
    """The sweep of the controllability map: Table 1's grid (or the coarse one), one reading."""
    from verify.paper1 import controllability as ctl

    reading = ctl.READINGS[reading_name]
    grid = ctl.grid_points(coarse)
    n_theta = len(ctl.grid(coarse)[0])
    # The sweep visits the grid angle by angle (every T of one theta_f, then the next), so that each
    # chunk holds every T: the short times, where most points have no solution and every bounce
    # count runs its full iterations, are spread over the chunks instead of filling the first ones.
    # Each point keeps its T-major grid index and draws its starts from (seed, index) (fig3_chunk), so
    # the order changes nothing in the results; run_fig3 returns the rows in grid order.
    order = sorted(range(len(grid)), key=lambda i: (i % n_theta, i // n_theta))
    points = [
        {**grid[i], "index": i, "seed": seed, "final_state": reading.final_state, "error_form": reading.error_form}
        | {"check": check}
        | ({"params": dict(params)} if params else {})
        for i in order
    ]
    return Sweep(ctl.fig3_chunk, points, chunk_size=CHUNK_SIZE, seed=seed)


def fig3_executor(executor: Executor) -> Executor:
    """The executor the map runs on.  A local process pool on a system with ``fork`` forks its
    workers from this process after the disk's symbolic stages and compiled library are loaded
    here (:func:`verify.paper1.controllability.warm`), so no worker repeats the imports, the SymPy
    derivation and the library load (about 3 s per worker on the 2-core machines here; measured by
    ``make bench``).  Other executors are returned as they are."""
    import multiprocessing

    if type(executor) is ProcessExecutor and "fork" in multiprocessing.get_all_start_methods():
        from verify.paper1 import controllability as ctl

        ctl.warm()
        return ProcessExecutor(executor.workers, context="fork")
    return executor


def run_fig3(
    *,
    coarse: bool,
    reading_name: str,
    work: Path,
    executor: Executor,
    resume: bool = False,
    progress: bool | None = None,
    check: str = "ode",
    params: Mapping[str, float] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Run (or resume) the sweep; the rows in grid order and the run's metadata."""
    sweep = fig3_sweep(coarse, reading_name, check, params=params)
    tag = "".join(f"-{k}{v:g}" for k, v in sorted((params or {}).items()))
    name = f"{FIG3_STEM}-{reading_name}{tag}{'-coarse' if coarse else ''}"
    out = work / name
    fresh_work_dir(out, resume)
    t0 = time.perf_counter()
    executor = fig3_executor(executor)
    rows = run_sweep(sweep, out, executor=executor, resume=resume, progress=progress)
    wall = time.perf_counter() - t0
    rows = [r for _, r in sorted(zip((p["index"] for p in sweep.points), rows, strict=True), key=lambda t: t[0])]
    desc, _ = load_sweep(out)
    workers = getattr(executor, "workers", None) or getattr(executor, "local_workers", None)
    meta = {
        "sweep_dir": str(out),
        "wall_seconds": wall,
        "executor": type(executor).__name__,
        "workers": workers,
        "chunk_size": desc["chunk_size"],
        "resumed": resume,
        "machine": machine(),
        "params": dict(params or {}),
    }
    return rows, meta


def _num(v: Any) -> str:
    return "" if v is None else repr(float(v))


def fig3_csv(rows: Sequence[Mapping[str, Any]]) -> bytes:
    """paper1_fig3.csv (see the module docstring)."""
    from verify.paper1.controllability import MAX_BOUNCES

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    ctrl = [f"{a}_{k}" for k in range(1, MAX_BOUNCES + 1) for a in ("u", "v")]
    w.writerow(["theta_f", "T", "bounces", "E", *ctrl, "start", "E_check"])
    for r in rows:
        c = list(r.get("controls") or [])
        w.writerow(
            [
                _num(r["theta_f"]),
                _num(r["T"]),
                int(r["bounces"]),
                _num(r.get("E")),
                *[_num(x) for x in c],
                *[""] * (len(ctrl) - len(c)),
                "" if r.get("start") is None else int(r["start"]),
                _num(r.get("E_check")),
            ]
        )
    return buf.getvalue().encode()


def fig3_json(rows: Sequence[Mapping[str, Any]], meta: Mapping[str, Any], reading_name: str, coarse: bool) -> bytes:
    from verify.paper1 import controllability as ctl

    reading = ctl.READINGS[reading_name]
    thetas, times = ctl.grid(coarse)
    counts: dict[str, int] = {}
    for r in rows:
        counts[str(r["bounces"])] = counts.get(str(r["bounces"]), 0) + 1
    solved = [r for r in rows if r["bounces"] >= 0]
    checked = [r for r in solved if r.get("E_check") is not None]
    confirmed = [r for r in checked if r.get("confirmed")]
    n = len(rows)
    body = {
        "final_state": reading.final_state,
        "error_form": reading.error_form,
        "reading": reading.name,
        "grid": {
            "theta_f": [*ctl.THETA_RANGE, len(thetas)],
            "T": [*ctl.T_RANGE, len(times)],
            "coarse": coarse,
            "source": "Table 1: theta_f range [0, 2pi], resolution 100; T range [0.1, 1.5], resolution 40 "
            "(read as linspace with endpoints); --coarse: 20 x 8",
        },
        "seed": SEED,
        "starts": {
            "per_point_and_bounce_count": ctl.STARTS,
            "u": "U(-pi/2, pi/2) (the paper's [0, pi] read as an interval of width pi of tilts whose upper side faces "
            "up), clipped to |u| <= 1.5",
            "v": "U[0, 1], clipped to [-5, 1] and, bounce by bounce, to 1 cm below the apex the table must catch",
        },
        "solver": {
            "name": "impactgen.runtime.lockstep.lockstep_lm (bounded Levenberg-Marquardt, lockstep over all (point, start) "
            "problems of a chunk, batched generated C)",
            "objective": "sum A_i r_i^2 (accept at the first iterate with the reading's E < 1e-2)",
            "options": {
                "max_iter": ctl.LM_OPTIONS.max_iter,
                "ftol": ctl.LM_OPTIONS.ftol,
                "xtol": ctl.LM_OPTIONS.xtol,
                "gtol": ctl.LM_OPTIONS.gtol,
            },
            "functions": [
                f"bouncing_disk_table_poincare{s}_batch" for s in ("", "_jac_x", "_jac_u", "_time", "_time_grad")
            ],
            "max_bounces": ctl.MAX_BOUNCES,
            "error_tol": ctl.ERROR_TOL,
            "weights": [float(w) for w in ctl.WEIGHTS],
        },
        "counts": dict(sorted(counts.items(), key=lambda kv: int(kv[0]))),
        "check": {
            "simulator": "verify.paper1.disk_sim.simulate_ode (hand-written rolling law, solve_ivp DOP853 with event "
            "location; no generated code); zero-bounce points by verify.paper1.disk_sim.simulate",
            "solutions": len(solved),
            "checked": len(checked),
            "confirmed": len(confirmed),
            "max_E_check": max((float(r["E_check"]) for r in checked), default=None),
        },
        "parameters": dict(
            zip(ctl.stages().names, (float(v) for v in ctl.stages().values(meta.get("params"))), strict=True)
        ),
        "features": ctl.features(rows, reading, meta.get("params")),
        "timing": {
            **meta,
            "points": n,
            "points_per_second": n / meta["wall_seconds"] if meta["wall_seconds"] else None,
        },
    }
    return (json.dumps(body, indent=2, sort_keys=False) + "\n").encode()


def figure_files(repro: Path) -> dict[str, bytes]:
    """The figures directory: the (k_P, k_I) plot of ``impactgen stability``; when ``repro`` holds
    a paper1_fig3.csv, the polar plots of Figs. 3 and 4 drawn from it; when it holds paper 2's
    Fig. 4 and 5 tables (:mod:`verify.paper2.paper_figures`), those figures drawn from them."""
    from verify.paper2 import paper_figures
    from verify.paper2.figures import pi_region_figures

    files = dict(pi_region_figures())
    table = repro / f"{FIG3_STEM}.csv"
    if table.is_file():
        from verify.paper1.controllability import read_fig3_csv
        from verify.paper1.polar_figures import controllability_figures

        meta = json.loads((repro / f"{FIG3_STEM}.json").read_text())
        files.update(controllability_figures(read_fig3_csv(table), title_suffix=f" ({meta['reading']})"))
    p1 = repro / PAPER1_FIG5
    if p1.is_file():
        files.update(paper_figures.p1_figures(paper_figures.read_table(p1.read_bytes(), paper_figures.P1_HEADER)))
    fig3 = repro / PAPER2_FIG3
    if fig3.is_file():
        files.update(paper_figures.fig3_figures(paper_figures.read_table(fig3.read_bytes(), paper_figures.FIG3_HEADER)))
    fig4, fig5 = repro / PAPER2_FIG4, repro / PAPER2_FIG5
    if fig4.is_file() and fig5.is_file():
        files.update(
            paper_figures.figures(
                paper_figures.read_table(fig4.read_bytes(), paper_figures.FIG4_HEADER),
                paper_figures.read_table(fig5.read_bytes(), paper_figures.FIG5_HEADER),
            )
        )
    return with_manifest(files, content=CONTENT_FIGURES)


#: The papers' figure tables in the reproductions directory (verify.paper2.paper_figures): paper 1's
#: Figs. 5-6 (one table) and paper 2's Figs. 4 and 5.
PAPER1_FIG5 = "paper1_fig5.csv"
PAPER2_FIG3 = "paper2_fig3.csv"
PAPER2_FIG4 = "paper2_fig4.csv"
PAPER2_FIG5 = "paper2_fig5.csv"


def _table_spec(name: str) -> tuple[tuple[str, ...], float]:
    """A figure table's header and the tolerance its recomputation is compared to."""
    from verify.paper2 import paper_figures as pf

    return {
        PAPER1_FIG5: (pf.P1_HEADER, pf.P1_TABLE_TOL),
        PAPER2_FIG3: (pf.FIG3_HEADER, pf.TABLE_TOL),
        PAPER2_FIG4: (pf.FIG4_HEADER, pf.TABLE_TOL),
        PAPER2_FIG5: (pf.FIG5_HEADER, pf.TABLE_TOL),
    }[name]


def paper_tables() -> dict[str, bytes]:
    """The papers' figure tables, computed (about 4 s: paper 1's run has 2,700 impacts)."""
    from verify.paper2 import paper_figures as pf

    return {
        PAPER1_FIG5: pf.table_csv(pf.P1_HEADER, pf.p1_fig5_rows()),
        PAPER2_FIG3: pf.table_csv(pf.FIG3_HEADER, pf.fig3_rows()),
        PAPER2_FIG4: pf.table_csv(pf.FIG4_HEADER, pf.fig4_rows()),
        PAPER2_FIG5: pf.table_csv(pf.FIG5_HEADER, pf.fig5_rows()),
    }


def reproduction_files(repro: Path, tables: dict[str, bytes]) -> dict[str, bytes]:
    """The reproductions directory with ``tables`` replaced: its other files (paper 1's Fig. 3 table
    and metadata, written by ``impactgen reproduce``) kept as they are, and a new manifest."""
    files: dict[str, bytes] = {}
    if repro.is_dir():
        for path in sorted(repro.iterdir()):
            if path.is_file() and path.name != "manifest.json" and path.name not in tables:
                files[path.name] = path.read_bytes()
    files.update(tables)
    return with_manifest(files, content=CONTENT_REPRO)


def compare_tables(fresh: dict[str, bytes], repro: Path) -> list[str]:
    """Differences between recomputed figure tables and the committed ones beyond each table's
    tolerance (a machine's last bits may differ; the figures are drawn from the committed tables)."""
    from verify.paper2 import paper_figures as pf

    problems = []
    for name, data in fresh.items():
        header, tol = _table_spec(name)
        path = repro / name
        if not path.is_file():
            problems.append(f"missing: {path}")
            continue
        try:
            old, new = pf.read_table(path.read_bytes(), header), pf.read_table(data, header)
        except ValueError as exc:
            problems.append(f"{path}: {exc}")
            continue
        if old.shape != new.shape:
            problems.append(f"{path}: {old.shape[0]} rows, recomputed {new.shape[0]}")
        elif float(np.max(np.abs(old - new), initial=0.0)) > tol:
            problems.append(f"{path}: differs from the recomputed table by {float(np.max(np.abs(old - new))):.3g}")
    return problems


def write_fig3(
    out: Path, rows: Sequence[Mapping[str, Any]], meta: Mapping[str, Any], reading: str, coarse: bool
) -> list[Path]:
    """Write the table, its metadata and the figures; returns the paths written."""
    repro, figs = out / "reproductions", out / "figures"
    files = {f"{FIG3_STEM}.csv": fig3_csv(rows), f"{FIG3_STEM}.json": fig3_json(rows, meta, reading, coarse)}
    # (the directory's other tables, paper 2's Figs. 4-5 written by impactgen regen, are kept)
    write_atomic(reproduction_files(repro, files), repro)
    fig = figure_files(repro)
    write_atomic(fig, figs)
    return [repro / f for f in files] + [figs / f for f in fig if f != "manifest.json"]


def summary(rows: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> str:
    counts: dict[int, int] = {}
    for r in rows:
        counts[int(r["bounces"])] = counts.get(int(r["bounces"]), 0) + 1
    solved = [r for r in rows if r["bounces"] >= 0]
    confirmed = sum(1 for r in solved if r.get("confirmed"))
    checked = sum(1 for r in solved if r.get("E_check") is not None)
    parts = ", ".join(f"{k if k >= 0 else 'none'}: {v}" for k, v in sorted(counts.items()))
    return (
        f"paper1-fig3: {len(rows)} points in {meta['wall_seconds']:.1f} s ({meta['executor']}, "
        f"{meta['workers'] or 1} workers); least bounces {parts}; independent re-simulation confirms "
        f"{confirmed}/{checked} solutions"
    )


# ------------------------------------------------------------------ paper 1, Fig. 6


def run_fig6(
    *, coarse: bool, work: Path, executor: Executor, resume: bool = False, progress: bool | None = None
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The Fig. 6 spin search (:mod:`verify.paper1.spin_search`) as a sweep; rows in point order."""
    from verify.paper1 import spin_search

    pts = spin_search.points(coarse)
    sweep = Sweep(spin_search.task, pts, chunk_size=24, seed=SEED)
    out = work / f"{STEM}{'-coarse' if coarse else ''}"
    fresh_work_dir(out, resume)
    t0 = time.perf_counter()
    rows = run_sweep(sweep, out, executor=executor, resume=resume, progress=progress)
    basin = [] if coarse else [r for g in spin_search.GEOMETRY_NAMES for r in spin_search.basin_rows(g)]
    wall = time.perf_counter() - t0
    workers = getattr(executor, "workers", None) or getattr(executor, "local_workers", None)
    meta = {
        "wall_seconds": wall,
        "executor": type(executor).__name__,
        "workers": workers,
        "machine": machine(),
        "basin": basin,
    }
    return list(rows), meta


def fig6_json(rows: Sequence[Mapping[str, Any]], meta: Mapping[str, Any], coarse: bool) -> bytes:
    from verify.paper1 import spin_search as ss

    body = {
        "claim": "paper1.fig6.spin_direction",
        "search": {
            "kappa": list(ss.KAPPAS),
            "R": list(ss.RADII),
            "I_ratio": list(ss.RATIOS),
            "releases": [list(r) for r in ss.RELEASES],
            "geometries": {"true": "disk_on_parabola", "vertical": "disk_on_parabola_vertical"},
            "excluded": "2 kappa R >= 1 (the disk would touch the parabola at two points)",
            "bounces": ss.BOUNCES,
            "tail": ss.TAIL,
            "spin_floor": ss.SPIN_FLOOR,
            "window": list(ss.WINDOW),
            "coarse": coarse,
            "m": 1.0,
            "g": 9.81,
        },
        "summary": ss.summary(rows),
        "basin": {
            "releases": "from rest at (x0, y0 = 1.0), the default parameters, x0 in BASIN_X0 (all on the Fig. 5 "
            "release's energy level)",
            "bounces": ss.BASIN_BOUNCES,
            "tol": ss.BASIN_TOL,
            "rows": list(meta.get("basin", [])),
        },
        "timing": {k: v for k, v in meta.items() if k != "basin"} | {"runs": len(rows)},
    }
    return (json.dumps(body, indent=2, sort_keys=False) + "\n").encode()


def write_fig6(out: Path, rows: Sequence[Mapping[str, Any]], meta: Mapping[str, Any], coarse: bool) -> list[Path]:
    """Write the search's table and record (the directory's other files kept)."""
    repro = out / "reproductions"
    files = {f"{STEM}.csv": table_csv(rows), f"{STEM}.json": fig6_json(rows, meta, coarse)}
    write_atomic(reproduction_files(repro, files), repro)
    return [repro / f for f in files]


def fig6_summary_line(rows: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> str:
    from verify.paper1.spin_search import summary as ss_summary

    s = ss_summary(rows)
    parts = "; ".join(
        f"{g}: {v['completed']}/{v['runs']} runs, {v['steady']} steady spins, {v['opposite']} opposite to the first"
        for g, v in s.items()
    )
    return f"paper1-fig6: {len(rows)} runs in {meta['wall_seconds']:.1f} s; {parts}"


# ------------------------------------------------------------------ command line

"""Benchmark: paper 1's controllability map (§V.A, Table 1, Figs. 3-4) on the generated C.

Four measurements, side by side in one run (``make bench``; writes the "Controllability map"
section of docs/benchmarks.md):

1. The full grid at Table 1's resolution (4,000 points, 10 starts, up to 5 bounces) through the
   sweep engine on 2 local worker processes, wall time of the whole sweep (workers' start-up,
   imports and library loading included), no re-simulation check.
2. impactgen against the baseline a user would write (:mod:`controllability_baseline`: the NumPy
   simulation of :mod:`verify.paper1.disk_sim` with SciPy's ``least_squares``, 2-point finite-difference
   Jacobians, one problem at a time) on the same subset of grid points and the same starts, the
   least bounce count 0..5 of each point; both answers re-simulated by ``disk_sim.simulate_ode``.
3. The bounce chain composed in C against the same chain composed in NumPy (1,000 problems,
   1..5 bounces).
4. Points per second on 1 and 2 workers, in-process / local processes and through a Dask
   ``LocalCluster``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))
from controllability_baseline import baseline_solve  # noqa: E402
from reset_size import write_section  # noqa: E402

from impactgen.analysis.sweep import DaskExecutor, InProcessExecutor, ProcessExecutor, point_seed, run_sweep  # noqa: E402
from impactgen.runtime.machine import machine  # noqa: E402
from verify.paper1 import controllability as ctl  # noqa: E402
from verify.paper1 import disk_sim  # noqa: E402
from verify.reproduce import fig3_executor, fig3_sweep  # noqa: E402

HEADING = "## Controllability map (paper 1 Figs. 3-4)"


def timed_sweep(executor: object, coarse: bool, chunk_size: int | None = None) -> tuple[float, list[dict]]:
    sweep = fig3_sweep(coarse, "apex-quartic", check="none")
    if chunk_size is not None:
        sweep = dataclasses.replace(sweep, chunk_size=chunk_size)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ex = fig3_executor(executor)  # type: ignore[arg-type]  # as impactgen reproduce runs it
        rows = run_sweep(sweep, Path(tmp) / "s", executor=ex, progress=False)
        return time.perf_counter() - t0, rows


def subset(n: int) -> list[int]:
    """n grid indices spread evenly over the full grid (T-major)."""
    total = ctl.THETA_RESOLUTION * ctl.T_RESOLUTION
    return [int(i) for i in np.linspace(0, total - 1, n).round()]


def side_by_side(n_points: int) -> dict[str, float | int]:
    """impactgen (one process) and the SciPy baseline on the same points and starts."""
    sweep = fig3_sweep(False, "apex-quartic", check="none")
    by_index = {int(p["index"]): p for p in sweep.points}
    points = [by_index[i] for i in subset(n_points)]  # grid indices (T-major)
    seeds = [point_seed(sweep.seed, int(p["index"])) for p in points]  # as fig3_chunk draws them
    reading = ctl.DEFAULT_READING
    p = ctl.stages().params
    ctl.warm()  # the stages derived and the libraries loaded (compiled once per source), as fig3_executor does
    # impactgen's side takes well under a second: the median of 5 identical runs (the baseline's one
    # run takes tens of seconds, where a millisecond of machine noise does not matter).
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        ours = ctl.solve_points(points, seeds, reading)
        runs.append(time.perf_counter() - t0)
    t_ours = float(np.median(runs))
    # The baseline: per point, n = 0..5 in order, the same (repaired) starts, first solving start wins.
    t0 = time.perf_counter()
    theirs: list[int] = []
    evals = 0
    for pt, seed in zip(points, seeds, strict=True):
        found = -1
        for nb in range(ctl.MAX_BOUNCES + 1):
            z = ctl.repaired_starts(disk_sim.starts(ctl.start_seed(seed, nb), nb, ctl.STARTS), p) if nb else None
            res = baseline_solve(
                [(float(pt["theta_f"]), float(pt["T"]))],
                nb,
                0,
                point_starts=None if z is None else [z],
            )[0]
            evals += res.residual_evals
            if res.solved:
                found = nb
                break
        theirs.append(found)
    t_base = time.perf_counter() - t0
    confirmed = sum(1 for r in ours if r.bounces > 0 and ctl.check_solution(r, reading)[1]) + sum(
        1 for r in ours if r.bounces == 0
    )
    return {
        "points": len(points),
        "impactgen_s": t_ours,
        "baseline_s": t_base,
        "speedup": t_base / t_ours,
        "impactgen_solved": sum(r.bounces >= 0 for r in ours),
        "impactgen_confirmed": confirmed,
        "baseline_solved": sum(b >= 0 for b in theirs),
        "baseline_residual_calls": evals,
        "fewer_bounces_impactgen": sum(
            1 for a, b in zip(ours, theirs, strict=True) if a.bounces >= 0 and (b < 0 or a.bounces < b)
        ),
        "fewer_bounces_baseline": sum(
            1 for a, b in zip(ours, theirs, strict=True) if b >= 0 and (a.bounces < 0 or b < a.bounces)
        ),
    }


def scaling(coarse_chunk: int) -> list[tuple[str, int, float, int]]:
    """Points per second of the full grid on 1 and 2 workers: in-process, local processes, Dask."""
    out = []
    n = ctl.THETA_RESOLUTION * ctl.T_RESOLUTION
    t, _ = timed_sweep(InProcessExecutor(), False, coarse_chunk)
    out.append(("in-process", 1, t, n))
    for w in (1, 2):
        t, _ = timed_sweep(ProcessExecutor(w), False, coarse_chunk)
        out.append(("local processes", w, t, n))
    for w in (1, 2):
        t, _ = timed_sweep(DaskExecutor(local_workers=w), False, coarse_chunk)
        out.append(("Dask LocalCluster", w, t, n))
    return out


def composition(rows: int = 1000, repeats: int = 20) -> list[tuple[int, float, float]]:
    """Milliseconds per evaluation of r(z) and dr/dz for ``rows`` problems with n = 1..5 bounces:
    the compiled chain (:func:`verify.paper1.controllability.evaluate`) against the same chain composed in
    NumPy around the batch ``_poincare_step`` (:func:`verify.paper1.controllability.evaluate_numpy`)."""
    ctl.warm()
    rng = np.random.default_rng(0)
    out = []
    p = ctl.stages().params
    for nb in range(1, ctl.MAX_BOUNCES + 1):
        raw = np.concatenate([disk_sim.starts(int(s), nb, 1) for s in rng.integers(0, 2**32, rows)])
        z = ctl.repaired_starts(raw, p)
        th, T = rng.uniform(0, 2 * np.pi, rows), rng.uniform(0.1, 1.5, rows)
        times = []
        for f in (ctl.evaluate, ctl.evaluate_numpy):
            f(z, th, T, ctl.DEFAULT_READING)
            t0 = time.perf_counter()
            for _ in range(repeats):
                f(z, th, T, ctl.DEFAULT_READING)
            times.append((time.perf_counter() - t0) / repeats * 1e3)
        out.append((nb, times[0], times[1]))
    return out


def loop_reference() -> float:
    """Seconds for 10^7 iterations of a pure-Python loop: this machine's speed at the time of the run
    (the machines here have been seen to differ by 2x between hours), printed beside the results."""
    t0 = time.perf_counter()
    s = 0
    for i in range(10**7):
        s += i
    return time.perf_counter() - t0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=400, help="grid points in the side-by-side comparison")
    ap.add_argument("--no-write", action="store_true", help="print only; do not update docs/benchmarks.md")
    args = ap.parse_args(argv)
    ref_before = loop_reference()
    t_full, rows = timed_sweep(ProcessExecutor(2), False)
    counts: dict[int, int] = {}
    for r in rows:
        counts[r["bounces"]] = counts.get(r["bounces"], 0) + 1
    print(f"full grid, 2 processes: {t_full:.2f} s, counts {dict(sorted(counts.items()))}", flush=True)
    sbs = side_by_side(args.points)
    print(f"side by side: {sbs}", flush=True)
    comp = composition()
    for nb, t_c, t_np in comp:
        print(f"composition, {nb} bounces, 1000 rows: C {t_c:.2f} ms, NumPy {t_np:.2f} ms", flush=True)
    sc = scaling(ctl.THETA_RESOLUTION * ctl.T_RESOLUTION // 4)
    for name, w, t, n in sc:
        print(f"{name:18s} {w} workers: {t:.2f} s, {n / t:.0f} points/s", flush=True)
    ref_after = loop_reference()
    cmd = "make bench  (python benchmarks/controllability_bench.py)"
    count_text = ", ".join(f"{k if k >= 0 else 'none'}: {v}" for k, v in sorted(counts.items()))
    lines = [
        HEADING,
        "",
        f"Command: `{cmd}`. Machine: {machine()}. Its speed during the run: 10^7 iterations of a pure-Python "
        f"loop took {ref_before:.2f} s before and {ref_after:.2f} s after (the times below scale with it).",
        "",
        "Paper 1's controllability map at Table 1's resolution (θ_f: 100 values in [0, 2π], T: 40 values in "
        "[0.1, 1.5]; 10 starts per point and bounce count; 0-5 bounces; reading apex-quartic; "
        "`verify.paper1.controllability`). The solver is `impactgen.runtime.lockstep.lockstep_lm`, a bounded Levenberg-Marquardt "
        "run in lockstep over all (point, start) problems of a chunk. Its residuals and Jacobians come from the "
        "compiled bounce chain (`templates/c/apex_chain.c.jinja`, one C call per iteration for all problems): the "
        "generated fused return-map step `bouncing_disk_table_poincare_step` (map, `jac_x`, `jac_u`, return time "
        "and its gradient from one flight) composed over the bounces with the model's closed-form rise and final "
        "flight (derived and printed by SymPy). We kept the LM itself in NumPy rather than emitting it in C: its "
        "per-problem linear algebra is a 2n x 2n solve (n <= 5) that NumPy batches over all problems in a few "
        "calls per iteration, whereas the composition over the bounces took NumPy a dozen small-array operations "
        "per bounce, which is what made it slow (next table).",
        "",
        "Composing the chain, milliseconds per evaluation of r(z) and dr/dz for 1,000 problems (random starts, "
        "apex reading): compiled (`verify.paper1.controllability.evaluate`) against the same chain composed in NumPy "
        "around the batch step (`evaluate_numpy`, reverse-mode local Jacobians); both agree to 1e-12 "
        "(`tests/verify/test_controllability.py`).",
        "",
        "| bounces | compiled chain | NumPy composition | ratio |",
        "|---:|---:|---:|---:|",
        *[f"| {nb} | {t_c:.2f} ms | {t_np:.2f} ms | {t_np / t_c:.1f}x |" for nb, t_c, t_np in comp],
        "",
        "| measurement | wall time | result |",
        "|---|---:|---|",
        f"| full grid (4,000 points), sweep on 2 local processes, no re-simulation | {t_full:.2f} s | "
        f"least bounces {count_text} |",
        "",
        f"Issue 14's target, the full grid in at most 10 s on 2 cores: {'met' if t_full <= 10 else 'not met'} in "
        "this run. The local workers are forked after the parent has derived the disk's stages and loaded the "
        "libraries (`verify.reproduce.fig3_executor`); the wall time includes that.",
        "",
        f"Side by side on the same {sbs['points']} grid points (spread evenly over the grid) and the same starts, "
        "one process each (libraries loaded before the clock starts; impactgen's time is the median of 5 identical "
        "runs, the baseline's is one run): impactgen's lockstep LM on the compiled chain "
        "against the baseline a user would write "
        "(`benchmarks/controllability_baseline.py`: the NumPy simulation of `verify/paper1/disk_sim.py` with SciPy's "
        "`least_squares`, `method='trf'`, 2-point finite differences, one problem at a time, the first solving "
        "start ending a point).",
        "",
        "| solver | wall time | points solved | solutions re-confirmed by `disk_sim.simulate_ode` |",
        "|---|---:|---:|---:|",
        f"| impactgen (lockstep LM, compiled chain) | {sbs['impactgen_s']:.2f} s | {sbs['impactgen_solved']} | "
        f"{sbs['impactgen_confirmed']} |",
        f"| NumPy + SciPy least_squares (FD Jacobians) | {sbs['baseline_s']:.1f} s | {sbs['baseline_solved']} | "
        f"(its own acceptance is the same simulation) |",
        "",
        f"Speed-up {sbs['speedup']:.0f}x; the baseline made {sbs['baseline_residual_calls']:,} residual calls. "
        f"Points where one finds fewer bounces than the other: impactgen {sbs['fewer_bounces_impactgen']}, "
        f"baseline {sbs['fewer_bounces_baseline']}.",
        "",
        "Scaling, the full grid in chunks of 1,000 points (the points per second include each executor's start-up):",
        "",
        "| executor | workers | wall time | points/s |",
        "|---|---:|---:|---:|",
        *[f"| {name} | {w} | {t:.2f} s | {n / t:,.0f} |" for name, w, t, n in sc],
        "",
    ]
    text = "\n".join(lines)
    if not args.no_write:
        write_section(ROOT / "docs" / "benchmarks.md", HEADING, text)
        print("updated docs/benchmarks.md")
    if not math.isfinite(t_full):
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

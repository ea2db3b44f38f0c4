"""Benchmark: the paper-1 Fig. 5 orbit analysis on three evaluations of the same Poincaré map.

Measured side by side in one run, from the same release state (disk_on_parabola_vertical, (0.3, 1.0)):

* ``python``: derive.stability.poincare_step, the symbolic map and IFT Jacobian, lambdified;
* ``c``: the same map generated as C (impactgen.runtime.codegen), compiled at -O2, called through ctypes
  (impactgen.runtime.cbuild.poincare_step: signatures and buffers set up once);
* ``scipy-raw``: what one would write without impactgen: SciPy ``solve_ivp`` with event
  location (rtol = atol = 1e-12) and the generic impulse solve of verify.reference per bounce,
  no Jacobian (so it cannot run Newton; it is timed per map step only).

Per map step: mean of the simulation of 3,000 steps (python, c) or 100 steps (scipy-raw).
Full analysis (python, c): simulate 3,000 steps + period detection + Newton + family test +
the perturbation run.  Writes the "Orbit analysis" section of docs/benchmarks.md.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from reset_size import write_section  # noqa: E402

import derive  # noqa: E402
from derive.stability import (  # noqa: E402
    Step,
    orbit_from_trajectory,
    perturbation_test,
    poincare_step,
    release,
    simulate,
)
from impactgen.runtime import codegen  # noqa: E402
from impactgen.runtime.cbuild import CLibrary, build  # noqa: E402
from impactgen.runtime.cbuild import poincare_step as c_step  # noqa: E402
from impactgen.runtime.machine import machine  # noqa: E402
from verify.reference import raw_bounce  # noqa: E402

STEPS = 3000
RAW_STEPS = 100


def raw_step(disk: derive.ImpactModel) -> Step:
    """One bounce by SciPy event integration and the generic impulse solve (no Jacobian: zeros)."""
    p = dict(zip([q.name for q in disk.parameters], disk.parameter_values, strict=True))
    bounce = raw_bounce(disk, "surface", tol=1e-12)

    def step(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q, qd = bounce(np.array([s[0], p["kappa"] * s[0] ** 2 + p["R"], 0.0]), s[1:])
        return np.array([q[0], *qd]), np.zeros((4, 4))

    return step


def analysis(step: Step, x0: np.ndarray, energy: object) -> tuple[float, float, str]:
    t0 = time.perf_counter()
    traj = simulate(step, x0, STEPS)
    t_sim = time.perf_counter() - t0
    orbit = orbit_from_trajectory(step, traj, [energy])  # type: ignore[list-item]
    result = perturbation_test(step, orbit, conserved=[energy])  # type: ignore[list-item]
    total = time.perf_counter() - t0
    summary = (
        f"period {orbit.period}, x = {orbit.points[0][0]:.6f}, rho = {orbit.spectral_radius_on_level:.6f}, {result}"
    )
    return t_sim / STEPS, total, summary


def main() -> int:
    disk = derive.load_builtin("disk_on_parabola_vertical")
    rp = poincare_step(disk)
    x0 = release(disk, rp, [0.3, 1.0, 0.0])
    rows: list[tuple[str, float, float | None, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "g"
        codegen.write_atomic(codegen.render(disk), out)
        build(out)
        cst = c_step(CLibrary(out), rp, disk.parameter_values)
        per_py, tot_py, sum_py = analysis(rp.step, x0, rp.energy)
        per_c, tot_c, sum_c = analysis(cst, x0, rp.energy)
    rs = raw_step(disk)
    t0 = time.perf_counter()
    traj = simulate(rs, x0, RAW_STEPS)
    per_raw = (time.perf_counter() - t0) / RAW_STEPS
    agree = float(np.max(np.abs(traj.states[-1] - simulate(rp.step, x0, RAW_STEPS).states[-1])))
    rows.append(("python (symbolic map + IFT Jacobian, lambdified)", per_py, tot_py, sum_py))
    rows.append(("c (generated, -O2, via ctypes; value + Jacobian per step)", per_c, tot_c, sum_c))
    rows.append(("scipy-raw (solve_ivp events + generic impulse solve; value only)", per_raw, None, ""))
    lines = [
        "## Orbit analysis (derive.stability)",
        "",
        "Command: `make bench` (runs `python benchmarks/stability_bench.py`).",
        f"Machine: {machine()}.",
        "",
        "Paper 1 Fig. 5: disk_on_parabola_vertical released from rest at (0.3, 1.0); the same Poincaré map evaluated three ways "
        f"in one run. Per-step time: mean over {STEPS:,} steps ({RAW_STEPS} for scipy-raw). Full analysis: simulate "
        f"{STEPS:,} steps, period, Newton, family test, perturbation run (scipy-raw has no Jacobian, so no Newton).",
        "",
        "| evaluation | µs per map step | ratio to c | full analysis (s) | result |",
        "|---|---:|---:|---:|---|",
    ]
    for name, per, tot, summ in rows:
        lines.append(
            f"| {name} | {per * 1e6:.1f} | {per / per_c:.1f} | {'' if tot is None else f'{tot:.2f}'} | {summ} |"
        )
    lines += [
        "",
        f"After {RAW_STEPS} steps the scipy-raw and python states differ by {agree:.1e} (max abs). The c row is "
        "mostly the Python side of each step (two ctypes calls with preallocated buffers, the state reduction "
        "and simulate's bookkeeping), not the generated arithmetic, which takes tens of nanoseconds per call "
        "(see the per-function table above).",
        "",
    ]
    section = "\n".join(lines)
    write_section(ROOT / "docs" / "benchmarks.md", "## Orbit analysis (derive.stability)", section)
    print(section)
    return 0


if __name__ == "__main__":
    sys.exit(main())

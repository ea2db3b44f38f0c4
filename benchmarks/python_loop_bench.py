"""Benchmark: a run of the Poincaré map through the Python API, by each path, against a C loop.

Issue 15 section 4: a Python loop over map steps paid a ctypes round trip and a Jacobian per
step.  Measured side by side in one run, on paper 1's disk on the parabola released from rest
at (0.3, 1.0) (the Fig. 5 run), per map step:

* ``python, with Jacobian``: ``derive.orbits.simulate(rp.step, ...)``, the symbolic/NumPy map;
* ``python, value only``: ``simulate(rp, ...)`` on the Python map;
* ``compiled, per step with Jacobian``: ``simulate(rc.step, ...)`` (the fused
  ``_poincare_step`` through ctypes, one call per step: the old default of compiled analyses);
* ``compiled, per step, value only``: a Python loop over ``rc.value`` (``_poincare``);
* ``compiled, one call``: ``simulate(rc, ...)`` (``_poincare_n``, the whole run in one call);
* ``C loop``: a C program calling ``_poincare`` in a loop (the floor).

The compiled library comes from impactgen.runtime.compiled (cached by model hash).  Writes the
"Python API over map steps" section of docs/benchmarks.md.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from reset_size import write_section  # noqa: E402

import derive  # noqa: E402
from derive.orbits import simulate  # noqa: E402
from derive.stability import release  # noqa: E402
from impactgen.runtime import compiled  # noqa: E402
from impactgen.runtime.machine import machine  # noqa: E402

STEPS = 3000

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "disk_on_parabola_vertical.h"
static double now(void) { struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }
int main(void) {
    const double x0[5] = {%(x0)s};
    const double p[%(np)d] = {%(p)s};
    double x[5], y[5], best = 1e30, check = 0.0;
    int pass, k, i, s, ok = 0;
    for (pass = 0; pass < 7; ++pass) {
        double t0 = now();
        for (i = 0; i < 5; ++i) x[i] = x0[i];
        for (k = 0; k < %(steps)d; ++k) {
            s = disk_on_parabola_surface_poincare(x, NULL, NULL, NULL, p, y);
            if (s != 0) break;
            for (i = 0; i < 5; ++i) x[i] = y[i];
        }
        ok = k;
        t0 = now() - t0;
        if (t0 < best) best = t0;
        check += x[0];
    }
    printf("{\"seconds\": %%.9e, \"steps\": %%d, \"check\": %%.6e}\n", best, ok, check);
    return 0;
}
"""


def best_of(fn: Callable[[], int], repeats: int = 3) -> tuple[float, int]:
    best, steps = float("inf"), 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        steps = fn()
        best = min(best, time.perf_counter() - t0)
    return best, steps


def main() -> int:
    model = derive.load("disk_on_parabola_vertical")
    rp = compiled.poincare_step(model, backend="python")
    rc = compiled.poincare_step(model, backend="c")
    x0 = release(model, rp, [0.3, 1.0, 0.0])
    lib = compiled.library(model)
    n_py = 300  # the Python map is slow: fewer steps, per-step time reported

    def loop_values() -> int:
        assert rc.value is not None
        x = x0
        for _ in range(STEPS):
            x = rc.value(x)
        return STEPS

    rows: list[tuple[str, float, int]] = []
    for label, fn, n in (
        (
            "python map, with Jacobian (`simulate(rp.step, ...)`)",
            lambda: len(simulate(rp.step, x0, n_py).states) - 1,
            n_py,
        ),
        ("python map, value only (`simulate(rp, ...)`)", lambda: len(simulate(rp, x0, n_py).states) - 1, n_py),
        (
            "compiled, per step with Jacobian (`simulate(rc.step, ...)`, `_poincare_step`)",
            lambda: len(simulate(rc.step, x0, STEPS).states) - 1,
            STEPS,
        ),
        ("compiled, per step, value only (loop over `rc.value`, `_poincare`)", loop_values, STEPS),
        (
            "compiled, one call (`simulate(rc, ...)`, `_poincare_n`)",
            lambda: len(simulate(rc, x0, STEPS).states) - 1,
            STEPS,
        ),
    ):
        t, steps = best_of(fn)
        assert steps == n, (label, steps)
        rows.append((label, t / steps, steps))

    full = rc.full(x0)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "driver.c"
        p = model.parameter_values
        src.write_text(
            DRIVER
            % {
                "x0": ", ".join(repr(float(v)) for v in full),
                "np": len(p),
                "p": ", ".join(repr(float(v)) for v in p),
                "steps": STEPS,
            }
        )
        exe = Path(tmp) / "loop"
        cc = os.environ.get("CC", "cc")
        subprocess.run(
            [
                cc,
                "-O2",
                "-std=c99",
                "-I",
                str(lib.directory),
                str(src),
                str(lib.directory / "disk_on_parabola_vertical.c"),
                "-o",
                str(exe),
                "-lm",
            ],
            check=True,
        )
        out = json.loads(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)
    assert out["steps"] == STEPS, out
    c_loop = out["seconds"] / STEPS
    rows.append(("C loop over `_poincare` (-O2)", c_loop, STEPS))

    lines = [
        "## Python API over map steps (issue 15 section 4)",
        "",
        "Command: `make bench` (runs `python benchmarks/python_loop_bench.py`).",
        f"Machine: {machine()}.",
        "",
        f"Paper 1's disk on the parabola released from rest at (0.3, 1.0) (the Fig. 5 run), {STEPS:,} map steps "
        f"({n_py} for the Python map), best of 3 (7 for the C loop), all paths in one run:",
        "",
        "| path | µs per step | steps | ratio to the C loop |",
        "|---|---:|---:|---:|",
    ]
    for label, t, steps in rows:
        lines.append(f"| {label} | {t * 1e6:.3f} | {steps:,} | {t / c_loop:.1f} |")
    lines += [
        "",
        "`impactgen.runtime.compiled.poincare_step(model)` (compiled by default when a C compiler is present) "
        "gives `rc`; `derive.orbits.simulate(rc, x0, n)` takes the one-call path.",
        "",
    ]
    write_section(ROOT / "docs" / "benchmarks.md", lines[0], "\n".join(lines))
    print("\n".join(lines))
    check = np.max(np.abs(simulate(rc, x0, 200).states - simulate(rp, x0, 200).states))
    print(f"compiled vs Python over 200 steps: max |difference| {check:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

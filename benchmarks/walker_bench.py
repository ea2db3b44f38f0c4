"""Benchmark: one step of a walker's Poincaré map (issue 16 §3), the compiled map against the Python map.

On the built-in compass gait at its 3 degree gait and the rimless wheel, per map step with its
Jacobian, measured side by side in one run:

* ``python``: derive.orbits.poincare_step (the Python map: DOP853 in NumPy with the variational
  equations, the guard condition, the extended law and the position map);
* ``compiled``: impactgen.runtime.compiled.compiled_section (the generated C impact map NAME_impact_jac,
  returned to the relabelled section).

The compiled library comes from impactgen.runtime.compiled (cached by model hash).  Writes the "Walkers:
compiled against Python map steps" section of docs/benchmarks.md.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from reset_size import write_section  # noqa: E402

import derive  # noqa: E402
from derive.orbits import poincare_step  # noqa: E402
from impactgen.runtime import compiled  # noqa: E402
from impactgen.runtime.machine import machine  # noqa: E402

CASES = (("rimless_wheel", np.array([1.2])), ("compass_gait", np.array([0.2186688, -1.0923836, -0.3773740])))


def _best(fn: Callable[[np.ndarray], object], x: np.ndarray, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(x)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> int:
    rows = []
    for name, x in CASES:
        model = derive.load(name)
        rp = poincare_step(model)
        rc = compiled.compiled_section(model, rp)
        rp.step(x), rc.step(x)  # warm up (lambdified functions, the library)
        t_py = _best(rp.step, x, 5)
        t_c = _best(rc.step, x, 200)
        gap = float(np.abs(rp.step(x)[0] - rc.step(x)[0]).max())
        rows.append(f"| {name} | {t_py * 1e3:.1f} ms | {t_c * 1e3:.3f} ms | {t_py / t_c:.0f}x | {gap:.1e} |")
    lines = [
        "## Walkers: compiled against Python map steps",
        "",
        "`python benchmarks/walker_bench.py` (`make bench`): one step of the walker's Poincaré map with its "
        "Jacobian (the section on the heel-strike guard: the guard condition, the extended law and the position "
        "map), the Python map (derive.orbits.poincare_step) against the generated C impact map returned to the "
        "relabelled section (impactgen.runtime.compiled.compiled_section), best of 5 and of 200 calls, measured in the "
        "same run.",
        "",
        f"Machine: {machine()}.",
        "",
        "| model | Python step | compiled step | speed-up | max value difference |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]
    write_section(ROOT / "docs" / "benchmarks.md", lines[0], "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

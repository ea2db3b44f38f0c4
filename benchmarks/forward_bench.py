"""Benchmark: Jacobians of the chain's reset and equations of motion (issue 15, sections 1 and 3).

For the n-link chain against a wall (:func:`derive.zoo.chain_wall_toml`), side by side in one run:

* ``sympy.Matrix.jacobian`` of the reset q_dot^+ in closed form (a symbolic LU solve with M, as
  impactgen derives it up to 3 coordinates; from 4 on it solves M at run time, derive/linsolve.py,
  and the closed form is forced here as a large DAG-shaped test expression) with respect to
  (q, q_dot^-), the tree-walking route, for the small n where it finishes;
* :func:`derive.forward.forward_jacobian` of the same reset (straight-line forward
  differentiation of its CSE form), what the generated impact map and the Python reset Jacobian use;
* the forward Jacobian of (M, F) with respect to z = (q, q_dot): the variational equations of
  the numerical flight (what bounds ``derive.specs.IMPACT_MAP_MAX_N``).

Writes the "Jacobians of the chain" section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))
import sympy as sp  # noqa: E402
from reset_size import write_section  # noqa: E402
from sympy.core.cache import clear_cache  # noqa: E402

import derive  # noqa: E402
import derive.linsolve  # noqa: E402
from derive.forward import forward_jacobian  # noqa: E402
from derive.impact import derive_reset  # noqa: E402
from derive.zoo import chain_wall_toml  # noqa: E402
from impactgen.runtime.machine import machine  # noqa: E402

HEADING = "## Jacobians of the chain: SymPy against forward differentiation (issue 15)"


def seconds(fn: Callable[..., object], *args: object) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


def sympy_jacobian(exprs: list[sp.Expr], wrt: list[sp.Symbol]) -> object:
    return sp.Matrix(exprs).jacobian(wrt)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3,4,5,7,10", help="chain sizes (default 3,4,5,7,10)")
    ap.add_argument("--sympy-max-n", type=int, default=4, help="largest n for sympy's jacobian (default 4)")
    ap.add_argument("--no-write", action="store_true", help="print only; do not update docs/benchmarks.md")
    args = ap.parse_args(argv)
    derive.linsolve.RUNTIME_SOLVE_MIN_N = 10**6  # the closed-form reset at every n (module docstring)
    sizes = [int(s) for s in args.sizes.split(",")]
    problems = {}
    forward = {}
    # Each model derived, then differentiated at once, as in `impactgen derive` (SymPy's cache warm
    # with the reset's subexpressions); SymPy's tree-walking jacobian last, for the small n, since its
    # huge expressions slow every later SymPy construction in the process.
    for n in sizes:
        model = derive.loads(chain_wall_toml(n))
        mech = model.mechanics
        reset = list(derive_reset(model, "wall").qd_plus)
        wrt = [*model.coordinates, *model.velocities]
        entries = [*mech.mass_matrix, *mech.forcing]
        problems[n] = (reset, wrt)
        forward[n] = (seconds(forward_jacobian, reset, wrt, "rj"), seconds(forward_jacobian, entries, wrt, "va"))
        print(f"n={n}: forward {forward[n][0]:.2f} s, variational {forward[n][1]:.2f} s", flush=True)
    rows = []
    for n in sizes:
        reset, wrt = problems[n]
        clear_cache()
        t_sympy = seconds(sympy_jacobian, reset, wrt) if n <= args.sympy_max_n else None
        print(f"n={n}: sympy jacobian {t_sympy if t_sympy is not None else '-'}", flush=True)
        rows.append((n, t_sympy, *forward[n]))
    lines = [
        HEADING,
        "",
        f"Command: `make bench  (python benchmarks/forward_bench.py)`. Machine: {machine()}.",
        "",
        "Seconds to form, for the n-link chain against a wall: SymPy's `Matrix.jacobian` of the reset "
        "q_dot^+ in closed form (the symbolic LU solve with M, forced: impactgen solves M at run time from 4 "
        "coordinates on) with respect to (q, q_dot^-); `derive.forward.forward_jacobian` of the same reset "
        "(used by the generated impact map and the Python reset Jacobian); and the forward Jacobian of "
        "(M, F) with respect to (q, q_dot), the variational equations of the numerical flight "
        "(models above `derive.specs.IMPACT_MAP_MAX_N` = 6 coordinates skip it).",
        "",
        "| n | SymPy jacobian of the reset | forward Jacobian of the reset | forward Jacobian of (M, F) |",
        "|---:|---:|---:|---:|",
    ]
    for n, a, b, c in rows:
        lines.append(f"| {n} | {f'{a:.2f} s' if a is not None else '—'} | {b:.2f} s | {c:.2f} s |")
    if not args.no_write:
        write_section(ROOT / "docs" / "benchmarks.md", HEADING, "\n".join(lines) + "\n")
        print("updated docs/benchmarks.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

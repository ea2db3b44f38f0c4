"""Baseline for paper 1's controllability sweep (§V.A, Table 1, Figs. 3-4): NumPy + SciPy only.

What a user would write without impactgen: the disk simulation of
:mod:`verify.paper1.disk_sim` (closed-form flights, the hand-derived rolling law of §V) as a
plain Python residual, solved one (θ_target, T) problem at a time with
``scipy.optimize.least_squares(method="trf", jac="2-point")`` from the same 10
random starts (:func:`verify.paper1.disk_sim.starts`) the generated-code sweep uses,
stopping at the first start that solves the point.

Run ``python benchmarks/controllability_baseline.py`` for a small grid and points/s.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from verify.paper1.disk_sim import (  # noqa: E402
    A_WEIGHTS,
    DEFAULT_PARAMS,
    TOLERANCE,
    DiskParams,
    ErrorForm,
    FinalState,
    bounds,
    residual,
    simulate,
    starts,
)

#: The residual returned for an infeasible evaluation: large and finite, so SciPy keeps going.
INFEASIBLE_RESIDUAL = 1e3
SQRT_A = np.sqrt(A_WEIGHTS)


@dataclass
class BaselineResult:
    """One (θ_target, T) point: the first solving start, or the best one if none solved."""

    theta_target: float
    T: float
    n_bounces: int
    solved: bool
    E: float
    controls: np.ndarray
    start_index: int
    residual_evals: int
    wall_time: float
    starts_tried: int


def baseline_solve(
    points: Sequence[tuple[float, float]],
    n_bounces: int,
    seed: int,
    final_state: FinalState = "apex",
    error_form: ErrorForm = "quartic",
    max_nfev: int = 100,
    params: DiskParams = DEFAULT_PARAMS,
    tol: float = TOLERANCE,
    point_starts: Sequence[np.ndarray] | None = None,
) -> list[BaselineResult]:
    """Solve each (θ_target, T) point with n_bounces bounces, one point and one start at a time.

    For each of the 10 starts (``starts(seed, n_bounces)``, clipped into the box
    |u| ≤ 1.5, −5 ≤ v ≤ 1 since ``least_squares`` needs a feasible x0),
    ``least_squares`` minimises Σ (sqrt(A_i) r_i)², i.e. the *quadratic* form, with
    2-point finite-difference Jacobians.  Acceptance uses the chosen ``error_form``'s
    E (the paper's quartic E, or the quadratic one) on the returned controls:
    feasible, τ ≥ 0 for "time_T", and E < tol.  The first solving start ends the
    point; otherwise the best (lowest-E) start is reported.  ``residual_evals``
    counts every residual call, finite-difference ones included.  ``point_starts``: each
    point's own (10, 2n) starts instead of ``starts(seed, n_bounces)`` (the benchmark passes
    the generated-code sweep's starts, so that both solve the same problems).
    """
    lb, ub = bounds(n_bounces)
    z_starts = starts(seed, n_bounces)
    bad = np.full(4, INFEASIBLE_RESIDUAL)
    results: list[BaselineResult] = []
    for i, (theta_target, T) in enumerate(points):
        if point_starts is not None:
            z_starts = np.asarray(point_starts[i], dtype=float)
        calls = 0

        def fun(z: np.ndarray, theta_target: float = theta_target, T: float = T) -> np.ndarray:
            nonlocal calls
            calls += 1
            r = residual(z, theta_target, T, final_state, params)
            return bad if r is None else SQRT_A * r

        t0 = time.perf_counter()
        best: tuple[float, np.ndarray, int] = (math.inf, z_starts[0] if n_bounces else np.zeros(0), 0)
        solved = False
        tried = 0
        for j, z0 in enumerate(z_starts):
            tried = j + 1
            if n_bounces == 0:
                z = np.zeros(0)
                calls += 1
            else:
                z0c = np.clip(z0, lb, ub)
                sol = least_squares(fun, z0c, bounds=(lb, ub), method="trf", jac="2-point", max_nfev=max_nfev)
                z = np.asarray(sol.x)
            res = simulate(z, theta_target, T, final_state, params)
            E = res.E(error_form) if res.accepted_physics else math.inf
            if E < best[0]:
                best = (E, z, j)
            if res.solved(error_form, tol):
                solved = True
                break
            if n_bounces == 0:  # nothing to vary: every start is the same
                break
        results.append(
            BaselineResult(
                float(theta_target),
                float(T),
                n_bounces,
                solved,
                best[0],
                best[1],
                best[2],
                calls,
                time.perf_counter() - t0,
                tried,
            )
        )
    return results


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bounces", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--final-state", choices=["apex", "time_T"], default="apex")
    ap.add_argument("--error-form", choices=["quartic", "quadratic"], default="quartic")
    ap.add_argument("--max-nfev", type=int, default=100)
    ap.add_argument("--thetas", type=int, default=5, help="θ_target grid size on [0, 2π]")
    ap.add_argument("--times", type=int, default=4, help="T grid size on [0.1, 1.5]")
    args = ap.parse_args(argv)
    points = [(th, T) for th in np.linspace(0.0, 2 * np.pi, args.thetas) for T in np.linspace(0.1, 1.5, args.times)]
    for n in args.bounces:
        t0 = time.perf_counter()
        res = baseline_solve(points, n, args.seed, args.final_state, args.error_form, args.max_nfev)
        wall = time.perf_counter() - t0
        calls = sum(r.residual_evals for r in res)
        print(
            f"n={n}: {sum(r.solved for r in res)}/{len(res)} solved, {len(res) / wall:.2f} points/s, "
            f"{calls} residual calls, {1e6 * wall / max(calls, 1):.1f} us/call (incl. solver overhead)"
        )
        for r in res:
            print(
                f"  theta={r.theta_target:6.3f} T={r.T:5.3f} solved={r.solved!s:5} E={r.E:9.3e} "
                f"start={r.start_index} calls={r.residual_evals:5d} {1e3 * r.wall_time:8.1f} ms"
            )


if __name__ == "__main__":
    main()

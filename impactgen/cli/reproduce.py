"""``impactgen reproduce WHAT``: the command over :mod:`verify.reproduce` (its options and its output lines).

``paper1-fig3`` (or ``all``) recomputes paper 1's controllability map (§V.A, Table 1, Figs. 3 and 4)
as a sweep and writes the table and the figures; see :mod:`verify.reproduce` for the files.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from impactgen.analysis.sweep import SweepError, executor_from_args
from impactgen.cli.common import add_sweep_arguments
from impactgen.runtime.output import check_output_dir
from verify.reproduce import (
    REPRODUCTIONS,
    default_out,
    fig6_summary_line,
    run_fig3,
    run_fig6,
    summary,
    write_fig3,
    write_fig6,
)

__all__ = ["add_arguments", "run"]


def _params_arg(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in filter(None, text.split(",")):
        name, eq, value = item.partition("=")
        if not eq or name.strip() not in ("m", "R", "I", "g"):
            raise argparse.ArgumentTypeError(f"{item!r}: expected NAME=VALUE with NAME one of m, R, I, g")
        try:
            v = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{item!r}: {value!r} is not a number") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{item!r}: the value must be a positive finite number")
        out[name.strip()] = v
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "what",
        metavar="WHAT",
        choices=[*REPRODUCTIONS, "all"],
        help="paper1-fig3 (the controllability map), paper1-fig6 (the spin search), or all",
    )
    p.add_argument(
        "--coarse",
        action="store_true",
        help="paper1-fig3: the quick grid (20 x 8) instead of Table 1's (100 x 40); paper1-fig6: the default disk at "
        "kappa = 1 only",
    )
    p.add_argument(
        "--reading",
        default="apex-quartic",
        choices=["apex-quartic", "apex-quadratic", "time_T-quartic", "time_T-quadratic"],
        help="the final state (apex after the last bounce, or the state at time T) and the error form (E as printed, "
        "sum A_i r_i^4, or sum A_i r_i^2); default apex-quartic",
    )
    p.add_argument(
        "--params",
        type=_params_arg,
        default={},
        metavar="NAME=VALUE,...",
        help="bouncing_disk's parameters other than the defaults (m, R, I, g), e.g. R=0.05,I=0.00125",
    )
    p.add_argument("--out", metavar="DIR", help="write DIR/reproductions and DIR/figures (default: generated/)")
    p.add_argument(
        "--work", metavar="DIR", default="build/sweeps", help="where the sweep's chunks go (default build/sweeps)"
    )
    add_sweep_arguments(p)


def run(args: argparse.Namespace, error: Callable[[str], Any]) -> int:
    out = Path(args.out) if args.out else default_out()
    # Every output path is checked before the sweep runs (pseudo file systems, files in the way,
    # files impactgen did not write).
    for d in (out / "reproductions", out / "figures"):
        check_output_dir(d)
    work = check_output_dir(args.work) if not Path(args.work).exists() else Path(args.work)
    try:
        executor = executor_from_args(args)
    except SweepError as exc:
        return int(error(str(exc)) or 2)
    for what in REPRODUCTIONS if args.what == "all" else (args.what,):
        if what == "paper1-fig6":
            rows6, meta6 = run_fig6(
                coarse=args.coarse, work=work, executor=executor, resume=args.resume, progress=args.progress
            )
            written = write_fig6(out, rows6, meta6, args.coarse)
            print(fig6_summary_line(rows6, meta6))
            for path in written:
                print(f"wrote {path}")
            continue
        rows, meta = run_fig3(
            coarse=args.coarse,
            reading_name=args.reading,
            work=work,
            executor=executor,
            resume=args.resume,
            progress=args.progress,
            params=args.params or None,
        )
        written = write_fig3(out, rows, meta, args.reading, args.coarse)
        print(summary(rows, meta))
        for path in written:
            print(f"wrote {path}")
    return 0

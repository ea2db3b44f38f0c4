"""Argument helpers shared by the commands of the ``impactgen`` command line.

One of each: :func:`positive_int` (every count option), :func:`parse_numbers` (every
comma-separated list of numbers), :func:`add_sweep_arguments` (the options of every command that
runs a sweep, read back by :func:`impactgen.analysis.sweep.executor_from_args`), :func:`run_scan`
and :func:`write_csv` (a scan's sweep and its table).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from derive.stability import AnalysisError
from impactgen.analysis.sweep import EXECUTORS, scheduler_address_problem
from impactgen.runtime.output import write_atomic

__all__ = [
    "add_sweep_arguments",
    "csv_num",
    "int_between",
    "parse_numbers",
    "positive_float",
    "positive_int",
    "run_scan",
    "write_csv",
]


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (the one integer parser of the CLI; :func:`int_between` bounds it above too)."""
    return int_between(1, None)(text)


def int_between(lo: int, hi: int | None) -> Callable[[str], int]:
    """argparse type: an integer in [lo, hi] (no upper bound for ``hi`` None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if hi is None and value < lo:
            raise argparse.ArgumentTypeError(f"{value} must be at least {lo}")
        if hi is not None and not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} must be between {lo} and {hi}")
        return value

    return parse


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a positive finite number")
    return v


def _scheduler_arg(text: str) -> str:
    problem = scheduler_address_problem(text)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return text


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of a command that runs a sweep to ``parser`` (returned).

    ======================  ==============================================================
    ``--workers N``         worker processes (default: all cores, ``os.cpu_count()``)
    ``--executor NAME``     ``inprocess``, ``processes`` or ``dask`` (default: ``processes``,
                            or ``dask`` with ``--scheduler`` / ``--dask-local``)
    ``--scheduler ADDR``    run on the Dask cluster at ``tcp://HOST:PORT`` (or ``tls://``);
                            implies ``--executor dask``
    ``--dask-local N``      run on a Dask ``LocalCluster`` of N workers started for the run;
                            implies ``--executor dask``
    ``--resume``            continue the sweep already in the output directory
    ``--no-progress``       no progress bar (the default shows one when stderr is a terminal)
    ======================  ==============================================================

    Bad values (N < 1, an address not of the form ``tcp://HOST:PORT``, ``--scheduler``
    together with ``--dask-local``) are argparse errors: exit status 2 with one error line.
    The namespace gets ``workers``, ``executor`` (None when not given), ``scheduler``,
    ``dask_local``, ``resume`` and ``progress`` (None for automatic, False for
    ``--no-progress``): pass ``executor_from_args(args)``, ``resume=args.resume`` and
    ``progress=args.progress`` to :func:`run_sweep`.
    """
    group = parser.add_argument_group("sweep execution")
    group.add_argument(
        "--workers",
        type=positive_int,
        default=os.cpu_count() or 1,
        metavar="N",
        help="worker processes (default: all cores, %(default)s here)",
    )
    group.add_argument(
        "--executor",
        choices=EXECUTORS,
        default=None,
        help="where the sweep's chunks run (default: processes, or dask with --scheduler or --dask-local)",
    )
    where = group.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler",
        type=_scheduler_arg,
        metavar="tcp://HOST:PORT",
        help="run on the Dask cluster whose scheduler listens there (implies --executor dask); its workers "
        "must have impactgen installed",
    )
    where.add_argument(
        "--dask-local",
        type=positive_int,
        metavar="N",
        help="run on a Dask LocalCluster of N worker processes started for this run (implies --executor dask)",
    )
    group.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in the output directory: finished chunks are kept, the missing ones computed",
    )
    group.add_argument(
        "--no-progress",
        dest="progress",
        action="store_const",
        const=False,
        default=None,
        help="no progress bar (by default one is shown when stderr is a terminal)",
    )
    return parser


def parse_numbers(text: str, what: str, count: int | None = None) -> list[float]:
    """Comma-separated finite numbers, or an AnalysisError naming the option."""
    parts = [t.strip() for t in text.split(",")]
    out = []
    for t in parts:
        try:
            v = float(t)
        except ValueError:
            raise AnalysisError(f"{what}: {t!r} is not a number (expected comma-separated numbers)") from None
        if not math.isfinite(v):
            raise AnalysisError(f"{what}: {t!r} is not finite")
        out.append(v)
    if count is not None and len(out) != count:
        raise AnalysisError(f"{what}: expected {count} numbers, got {len(out)}")
    return out


def run_scan(sweep: Any, name: str, args: argparse.Namespace) -> tuple[list[dict[str, Any]], float, str]:
    """Run (or resume) ``sweep`` in WORK/name: the results in point order, the wall time and the executor's name."""
    import time

    from impactgen.analysis.sweep import executor_from_args, fresh_work_dir, run_sweep
    from impactgen.runtime.output import check_output_dir

    work = check_output_dir(args.work) if not Path(args.work).exists() else Path(args.work)
    if args.scan_out is not None:
        check_output_dir(args.scan_out)  # before the sweep, not after it
    executor = executor_from_args(args)
    out = work / name
    fresh_work_dir(out, args.resume)
    t0 = time.perf_counter()
    rows = run_sweep(sweep, out, executor=executor, resume=args.resume, progress=args.progress)
    workers = getattr(executor, "workers", None) or getattr(executor, "local_workers", None)
    return rows, time.perf_counter() - t0, f"{type(executor).__name__}, {workers or 1} workers, sweep in {out}"


def write_csv(out: str, filename: str, header: list[str], rows: list[list[Any]], content: str) -> Path:
    import csv
    import io

    from impactgen.runtime.output import with_manifest

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    write_atomic(with_manifest({filename: buf.getvalue().encode()}, content=content), out)
    return Path(out) / filename


def csv_num(v: Any) -> str:
    return "" if v is None else repr(float(v))

"""Benchmark: size and derivation time of the reset laws (derive.impact).

Measures, for every built-in model and the zoo's impact models, the operation
count of q_dot^+ (each distinct subexpression once, ``derive.size.dag_ops``, and
after common-subexpression elimination, which is what code generation prints) with impactgen's targeted
simplification, without it, and after a blind ``sympy.simplify`` of the final
expressions (the approach impactgen avoids), plus the time each takes.

Run with ``make bench``; writes the "Reset-law size" section of docs/benchmarks.md.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from types import FrameType
from typing import TypeVar

import sympy as sp

import derive
from derive import zoo
from derive.impact import derive_reset
from derive.model import ImpactModel
from impactgen.runtime.machine import machine
from impactgen.runtime.output import write_text_atomic

T = TypeVar("T")
BLIND_TIMEOUT_S = 60


def cse_ops(exprs: list[sp.Expr]) -> int:
    reps, reduced = sp.cse(exprs)
    return int(sum(sp.count_ops(e) for _, e in reps) + sum(sp.count_ops(e) for e in reduced))


def timed(f: Callable[[], T]) -> tuple[T, float]:
    t0 = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t0


class Timeout(Exception):
    pass


def _alarm(signum: int, frame: FrameType | None) -> None:
    raise Timeout


def blind_simplify(exprs: list[sp.Expr]) -> tuple[list[sp.Expr] | None, float]:
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(BLIND_TIMEOUT_S)
    t0 = time.perf_counter()
    try:
        return [sp.simplify(e) for e in exprs], time.perf_counter() - t0
    except Timeout:
        return None, time.perf_counter() - t0
    finally:
        signal.alarm(0)




def main() -> int:
    models: list[ImpactModel] = [derive.load_builtin(n) for n in derive.builtin_names()]
    models += [zoo.dumbbell(), zoo.double_pendulum_wall(), zoo.n_link_pendulum(3)]
    rows = []
    for model in models:
        for g in model.guards:
            law, t_tidy = timed(partial(derive_reset, model, g.name))
            raw, t_raw = timed(partial(derive_reset, model, g.name, simplify=False))
            exprs = list(law.qd_plus)
            blind, t_blind = blind_simplify(list(raw.qd_plus)) if law.op_count() < 1000 else (None, float("nan"))
            rows.append(
                (
                    f"{model.name}.{g.name}",
                    law.kind,
                    raw.op_count(),
                    cse_ops(list(raw.qd_plus)),
                    t_raw,
                    law.op_count(),
                    cse_ops(exprs),
                    t_tidy,
                    "timeout"
                    if blind is None and t_blind == t_blind
                    else ("—" if blind is None else str(cse_ops(blind))),
                    t_blind,
                )
            )
            print(rows[-1], flush=True)
    lines = [
        "## Reset-law size (derive.impact)",
        "",
        "Command: `make bench` (runs `python benchmarks/reset_size.py`).",
        f"Machine: {machine()}.",
        "",
        "Operation counts of q_dot^+ (each distinct subexpression once, `derive.size.dag_ops`; and `count_ops` after",
        "`sympy.cse`, as code generation prints it) and",
        "derivation time: without simplification, with impactgen's targeted `tidy` of small intermediate",
        "scalars (the default), and after a blind `sympy.simplify` of each component of the unsimplified law",
        f"(limit {BLIND_TIMEOUT_S} s per law, skipped above 1,000 operations).",
        "",
        "| guard | law | raw ops | raw ops (CSE) | raw time | tidy ops | tidy ops (CSE) | tidy time | blind simplify ops (CSE) | blind time |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, kind, r_ops, r_cse, r_t, t_ops, t_cse, t_t, b_cse, b_t in rows:
        bt = "—" if b_t != b_t else f"{b_t:.2f} s"
        lines.append(
            f"| {name} | {kind} | {r_ops} | {r_cse} | {r_t:.2f} s | {t_ops} | {t_cse} | {t_t:.2f} s | {b_cse} | {bt} |"
        )
    section = "\n".join(lines) + "\n"
    out = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
    write_section(out, "## Reset-law size (derive.impact)", section)
    print(f"wrote {out}")
    return 0


def write_section(path: Path, heading: str, section: str) -> None:
    """Replace (or append) one '## ' section of docs/benchmarks.md."""
    text = path.read_text() if path.exists() else "# Benchmarks\n\nEvery number here comes from `make bench`.\n\n"
    start = text.find(heading)
    if start < 0:
        text = text.rstrip("\n") + "\n\n" + section
    else:
        end = text.find("\n## ", start + len(heading))
        rest = "\n" + text[end + 1 :] if end >= 0 else ""
        text = text[:start] + section.rstrip("\n") + "\n" + rest
    write_text_atomic(path, text)


if __name__ == "__main__":
    sys.exit(main())

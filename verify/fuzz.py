"""A seeded mutation fuzzer over model files: every input gets a clean answer in bounded time.

The corpus is the built-in models (``derive/models/*.toml``) and the catalogue of
rejected models (``tests/bad_models/*.toml``).  Each case takes one corpus file
and applies one to three mutations, either to the TOML text (random characters,
deleted, duplicated or swapped lines, duplicated tables) or to the parsed data
(nested functions, extreme literals such as 5e-324, 1e308 and 2**70, deleted keys,
changed types, swapped and long names, newlines in names, zero or negative
defaults, guards divided by a control, extreme domains ...).

A case runs in a forked worker process with a hard time bound (killed on
timeout) through::

    derive.loads / derive.loader.from_dict -> derive.impact.resets
        -> derive.specs.model_specs -> impactgen.runtime.codegen.render (a fraction of cases)

and is classified as

* ``accepted``: every stage succeeded;
* ``rejected``: a :class:`derive.errors.ModelError` (counted by class);
* ``crash``: any other exception (type, stage and the innermost frames);
* ``hang``: the worker did not finish within the timeout.

Command line::

    python -m verify.fuzz --cases N --seed S --timeout SEC [--jobs J] [--render-every K] [--report FILE]

prints a summary and exits 1 on any crash or hang.  ``--report`` replaces the
section between ``<!-- fuzz:begin -->`` and ``<!-- fuzz:end -->`` of FILE (or
appends one) with the results, the command and the machine.
"""

from __future__ import annotations

import argparse
import copy
import math
import multiprocessing as mp
import os
import random
import sys
import time
import tomllib
import traceback
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from impactgen.runtime.machine import machine
from impactgen.runtime.output import write_text_atomic

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- fuzz:begin -->", "<!-- fuzz:end -->"

FUNCS = ["sin", "cos", "tan", "asin", "acos", "atan", "sinh", "cosh", "tanh", "exp", "log", "sqrt", "Abs"]
EXTREME = ["5e-324", "1e-320", "1e308", "-1e308", "1.7976931348623157e308", "2**70", "2**64", "1e30", "1e-30", "0"]
EXTREME_VALUES: list[Any] = [5e-324, 1e-320, 1e308, -1e308, 1e300, 2**70, 0, 0.0, -1.0, 1e-13, 1e30, 1e31, 1e12]


def corpus() -> list[tuple[str, str]]:
    """(name, TOML text) of every built-in and catalogue model."""
    files = sorted((ROOT / "derive" / "models").glob("*.toml")) + sorted((ROOT / "tests" / "bad_models").glob("*.toml"))
    files += sorted(p for p in (ROOT / "tests").glob("*.toml"))
    return [(str(p.relative_to(ROOT)), p.read_text(encoding="utf-8")) for p in files]


# ------------------------------------------------------------------ mutations


def _leaves(data: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Paths of every value in a nested dict/list structure (containers included)."""
    out: list[tuple[Any, ...]] = [path] if path else []
    if isinstance(data, dict):
        for k, v in data.items():
            out += _leaves(v, (*path, k))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out += _leaves(v, (*path, i))
    return out


def _get(data: Any, path: tuple[Any, ...]) -> Any:
    for k in path:
        data = data[k]
    return data


def _set(data: Any, path: tuple[Any, ...], value: Any) -> None:
    _get(data, path[:-1])[path[-1]] = value


def _delete(data: Any, path: tuple[Any, ...]) -> None:
    parent = _get(data, path[:-1])
    del parent[path[-1]]


def _declared(data: dict[str, Any], key: str) -> list[str]:
    v = data.get(key)
    if isinstance(v, list):
        return [x for x in v if isinstance(x, str)]
    if isinstance(v, dict):
        return [x for x in v if isinstance(x, str)]
    return []


def _nest(rng: random.Random, text: str) -> str:
    depth = rng.choice([1, 2, 3, 5, 9, 12, 20])
    f = rng.choice(FUNCS)
    if rng.random() < 0.5:
        return f"{f}(" * depth + text + ")" * depth
    inner = text
    for _ in range(depth):
        inner = f"{rng.choice(FUNCS)}({inner})"
    return inner


def mutate_data(rng: random.Random, data: dict[str, Any]) -> str:
    """Apply one value-level mutation in place; returns its description."""
    paths = _leaves(data)
    all_strings = [p for p in paths if isinstance(_get(data, p), str)]
    # Expression mutations target expressions (names have their own mutations), with a little spill-over.
    strings = [
        p
        for p in all_strings
        if p[0] not in ("name", "description", "coordinates", "controls") and p[-1] not in ("name", "law")
    ]
    if not strings or rng.random() < 0.05:
        strings = all_strings
    numbers = [p for p in paths if isinstance(_get(data, p), int | float) and not isinstance(_get(data, p), bool)]
    controls = _declared(data, "controls")
    coords = _declared(data, "coordinates")
    params = _declared(data, "parameters")
    kind = rng.choice(
        [
            "nest",
            "nest",
            "extreme_factor",
            "extreme_factor",
            "extreme_number",
            "extreme_number",
            "divide_by_control",
            "delete_key",
            "change_type",
            "swap_names",
            "long_name",
            "newline_name",
            "zero_default",
            "negative_default",
            "duplicate_guard",
            "extreme_domain",
            "add_unknown_key",
            "constant_subexpr",
            "name_edit",
        ]
    )
    if kind == "nest" and strings:
        p = rng.choice(strings)
        _set(data, p, _nest(rng, _get(data, p)))
    elif kind == "extreme_factor" and strings:
        p = rng.choice(strings)
        lit = rng.choice(EXTREME)
        op = rng.choice(["*", "+", "/", "-"])
        _set(data, p, f"{lit}{op}({_get(data, p)})" if rng.random() < 0.5 else f"({_get(data, p)}){op}{lit}")
    elif kind == "extreme_number" and numbers:
        _set(data, rng.choice(numbers), rng.choice(EXTREME_VALUES))
    elif kind == "divide_by_control" and strings:
        p = rng.choice(strings)
        by = rng.choice(controls or params or coords or ["x"])
        _set(data, p, f"({_get(data, p)})/{by}")
    elif kind == "delete_key" and paths:
        _delete(data, rng.choice(paths))
    elif kind == "change_type" and paths:
        p = rng.choice(paths)
        old = _get(data, p)
        new: Any = rng.choice([1, 2.5, "x", True, [], {}, ["a", 1], {"a": "b"}, -0.0])
        if isinstance(old, str):
            new = rng.choice([1, 0.5, [old], {"v": old}, True])
        elif isinstance(old, int | float):
            new = rng.choice([str(old), [old], {"v": old}, str(old) + "*x"])
        _set(data, p, new)
    elif kind == "swap_names":
        pools = [("coordinates", coords), ("controls", controls), ("parameters", params)]
        names = [n for _, ns in pools for n in ns]
        if len(names) >= 2 and strings:
            a, b = rng.sample(names, 2)
            p = rng.choice(strings)
            _set(data, p, _get(data, p).replace(a, "\0").replace(b, a).replace("\0", b))
    elif kind in ("long_name", "newline_name", "name_edit"):
        name_paths = [p for p in all_strings if p and p[-1] == "name"] + [
            p for p in all_strings if len(p) == 2 and p[0] in ("coordinates", "controls")
        ]
        if name_paths:
            p = rng.choice(name_paths)
            old = _get(data, p)
            if kind == "long_name":
                new_name = (old + "_") * (250 // max(1, len(old) + 1) + 1)
            elif kind == "newline_name":
                new_name = old + rng.choice(["\n", "\r\n", " ", "\t", "\x00"])
            else:
                new_name = rng.choice([old + "_dot", old.upper(), "pi", "sin", "if", "2" + old, old + "-x", "I", ""])
            _set(data, p, new_name)
    elif kind in ("zero_default", "negative_default"):
        ps = data.get("parameters")
        if isinstance(ps, dict) and ps:
            k = rng.choice(list(ps))
            ps[k] = 0.0 if kind == "zero_default" else -abs(ps[k]) if isinstance(ps[k], int | float) else -1.0
    elif kind == "duplicate_guard":
        gs = data.get("guards")
        if isinstance(gs, list) and gs:
            gs.append(copy.deepcopy(rng.choice(gs)))
    elif kind == "extreme_domain" and coords:
        lo = rng.choice([-1e308, -1e300, -1e30, 0.0, 1e-300, 5e-324])
        hi = rng.choice([1e308, 1e300, 1e30, 1e-300, lo, 1.0])
        data.setdefault("domain", {})
        if isinstance(data["domain"], dict):
            data["domain"][rng.choice(coords)] = [lo, hi]
    elif kind == "add_unknown_key":
        target = rng.choice([data, *[d for d in (data.get("guards") or []) if isinstance(d, dict)]])
        target[rng.choice(["typo", "hh", "constraint", "laws"])] = "x"
    elif kind == "constant_subexpr" and strings:
        p = rng.choice(strings)
        c = rng.choice(
            ["acos(2)", "log(-1)", "sqrt(-2)", "asin(3)", "sinh(1e200)", "log(1e300)", "exp(1e3)", "1/(1-1)"]
        )
        _set(data, p, f"({_get(data, p)}) + {c}")
    else:
        return f"{kind} (no-op)"
    return kind


def mutate_text(rng: random.Random, text: str) -> str:
    """One text-level mutation of TOML source."""
    lines = text.splitlines(keepends=True)
    kind = rng.choice(["char", "char", "delete_line", "duplicate_line", "swap_lines", "duplicate_table", "truncate"])
    if kind == "char" and text:
        i = rng.randrange(len(text))
        ch = rng.choice([*"()[]{}=\"'*+-/.,#\\\n 0123456789xyzeE_", "\x00", "é", "\t", "**", "\u2028"])
        op = rng.random()
        if op < 0.4:
            return text[:i] + ch + text[i:]
        if op < 0.7:
            return text[:i] + text[i + 1 :]
        return text[:i] + ch + text[i + 1 :]
    if kind == "delete_line" and lines:
        del lines[rng.randrange(len(lines))]
    elif kind == "duplicate_line" and lines:
        i = rng.randrange(len(lines))
        lines.insert(i, lines[i])
    elif kind == "swap_lines" and len(lines) > 1:
        i, j = rng.sample(range(len(lines)), 2)
        lines[i], lines[j] = lines[j], lines[i]
    elif kind == "duplicate_table":
        starts = [i for i, ln in enumerate(lines) if ln.startswith("[")]
        if starts:
            i = rng.choice(starts)
            end = next((j for j in starts if j > i), len(lines))
            lines += ["\n", *lines[i:end]]
    elif kind == "truncate" and text:
        return text[: rng.randrange(len(text))]
    return "".join(lines)


@dataclass(frozen=True)
class Case:
    """One fuzz case: the input and how it was made."""

    index: int
    base: str
    mutations: tuple[str, ...]
    text: str | None = None
    data: dict[str, Any] | None = None
    render: bool = False


def make_case(index: int, seed: int, files: Sequence[tuple[str, str]], render_every: int) -> Case:
    """The case ``index`` of the run with ``seed`` (deterministic)."""
    rng = random.Random(f"{seed}:{index}")
    valid = [f for f in files if f[0].startswith("derive/")]
    # Mostly valid models: a mutation of a rejected model is usually still rejected for the same reason.
    base, text = rng.choice(valid) if valid and rng.random() < 0.75 else rng.choice(files)
    render = render_every > 0 and index % render_every == 0
    n = rng.choice([1, 1, 1, 2, 2, 3])
    if rng.random() < 0.3:
        muts = []
        for _ in range(n):
            text = mutate_text(rng, text)
            muts.append("text")
        return Case(index, base, tuple(muts), text=text, render=render)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return Case(index, base, ("unparsable base",), text=text, render=render)
    muts = [mutate_data(rng, data) for _ in range(n)]
    return Case(index, base, tuple(muts), data=data, render=render)


# ------------------------------------------------------------------ running


@dataclass
class Outcome:
    """The classification of one case."""

    status: str  # accepted | rejected | crash | hang
    kind: str = ""  # error class, or exception type for crashes
    stage: str = ""
    message: str = ""
    where: str = ""
    seconds: float = 0.0


def _short(text: str, n: int = 240) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 3] + "..."


def run_case(case: Case, timeout: float) -> Outcome:
    """Run one case in this process (the worker body)."""
    import derive
    from derive import budget as budget_mod
    from derive.errors import ModelError

    # Budgets below the hard timeout, so an overrun is a clean error, not a kill.
    budget_mod.STEP_SECONDS = min(budget_mod.STEP_SECONDS, max(1.0, timeout / 4))
    budget_mod.DERIVE_SECONDS = min(budget_mod.DERIVE_SECONDS, max(1.0, timeout / 2))
    stage = "load"
    try:
        if case.text is not None:
            model = derive.loads(case.text, source=f"fuzz-{case.index}.toml")
        else:
            assert case.data is not None
            model = derive.loader.from_dict(case.data, source=f"fuzz-{case.index}.toml")
        stage = "resets"
        import derive.impact

        derive.impact.resets(model)
        stage = "specs"
        import derive.specs

        derive.specs.model_specs(model)
        if case.render:
            stage = "render"
            import impactgen.runtime.codegen

            impactgen.runtime.codegen.render(model)
    except ModelError as exc:
        return Outcome("rejected", type(exc).__name__, stage, _short(str(exc)))
    except BaseException as exc:
        tb = traceback.extract_tb(exc.__traceback__)
        frames = [f"{Path(f.filename).name}:{f.lineno}" for f in tb[-3:]]
        return Outcome("crash", type(exc).__name__, stage, _short(str(exc)), " < ".join(reversed(frames)))
    return Outcome("accepted", stage=stage)


def _worker(case: Case, timeout: float, conn: Connection) -> None:
    start = time.monotonic()
    out = run_case(case, timeout)
    out.seconds = time.monotonic() - start
    conn.send(out)
    conn.close()


def _preload() -> None:
    """Import everything in the parent, so forked workers start warm."""
    import casadi  # noqa: F401

    import derive.impact
    import derive.specs  # noqa: F401
    import impactgen.runtime.codegen  # noqa: F401


@dataclass
class Run:
    """The results of a fuzz run."""

    cases: list[Case] = field(default_factory=list)
    outcomes: list[Outcome] = field(default_factory=list)
    seconds: float = 0.0

    def count(self, status: str) -> int:
        return sum(o.status == status for o in self.outcomes)

    @property
    def failures(self) -> list[tuple[Case, Outcome]]:
        return [(c, o) for c, o in zip(self.cases, self.outcomes, strict=True) if o.status in ("crash", "hang")]


def fuzz(
    cases: int,
    seed: int,
    timeout: float,
    *,
    jobs: int = 2,
    render_every: int = 10,
    progress: Callable[[int, Outcome], None] | None = None,
) -> Run:
    """Run ``cases`` cases with ``jobs`` forked workers and a hard ``timeout`` per case."""
    _preload()
    ctx = mp.get_context("fork")
    files = corpus()
    todo = [make_case(i, seed, files, render_every) for i in range(cases)]
    run = Run(cases=todo, outcomes=[Outcome("pending")] * len(todo))
    running: dict[int, tuple[Any, Connection, float]] = {}
    nxt = 0
    done = 0
    start = time.monotonic()
    while done < len(todo):
        while nxt < len(todo) and len(running) < jobs:
            recv, send = ctx.Pipe(duplex=False)
            proc = ctx.Process(target=_worker, args=(todo[nxt], timeout, send), daemon=True)
            proc.start()
            send.close()
            running[nxt] = (proc, recv, time.monotonic())
            nxt += 1
        time.sleep(0.002)
        for idx in list(running):
            proc, recv, t0 = running[idx]
            out: Outcome | None = None
            if recv.poll():
                try:
                    out = recv.recv()
                except EOFError:
                    out = Outcome("crash", "WorkerDied", "?", f"exit code {proc.exitcode}")
                proc.join(5)
            elif not proc.is_alive():
                proc.join()
                if recv.poll(1.0):  # it answered between the two checks
                    try:
                        out = recv.recv()
                    except EOFError:
                        out = None
                if out is None:
                    out = Outcome(
                        "crash", "WorkerDied", "?", f"exit code {proc.exitcode} (killed by a signal or os._exit)"
                    )
            elif time.monotonic() - t0 > timeout:
                proc.kill()
                proc.join()
                out = Outcome("hang", seconds=time.monotonic() - t0, message=f"no answer within {timeout:g} s")
            if out is not None:
                recv.close()
                run.outcomes[idx] = out
                del running[idx]
                done += 1
                if progress:
                    progress(idx, out)
    run.seconds = time.monotonic() - start
    return run


# ------------------------------------------------------------------ reporting


def summary(run: Run) -> str:
    """A plain-text summary."""
    lines = [
        f"{len(run.cases)} cases in {run.seconds:.1f} s: {run.count('accepted')} accepted, "
        f"{run.count('rejected')} rejected, {run.count('crash')} crashes, {run.count('hang')} hangs"
    ]
    rej = Counter(o.kind for o in run.outcomes if o.status == "rejected")
    for k, v in rej.most_common():
        lines.append(f"  rejected {k}: {v}")
    answered = sorted(
        ((o.seconds, c, o) for c, o in zip(run.cases, run.outcomes, strict=True) if o.status != "hang"),
        key=lambda t: -t[0],
    )
    for sec, c, o in answered[:5]:
        lines.append(
            f"  slow: case {c.index} {sec:.1f} s ({c.base}; {', '.join(c.mutations)}) {o.status} {o.kind} at {o.stage}"
        )
    for c, o in run.failures:
        lines.append(
            f"  {o.status.upper()} case {c.index} ({c.base}; {', '.join(c.mutations)}) at {o.stage}: {o.kind}: {o.message} [{o.where}]"
        )
    return "\n".join(lines)


def markdown(run: Run, command: str) -> str:
    """The report section (between the fuzz markers)."""
    rej = Counter(o.kind for o in run.outcomes if o.status == "rejected")
    stages = Counter(o.stage for o in run.outcomes if o.status == "rejected")
    rendered = sum(1 for c, o in zip(run.cases, run.outcomes, strict=True) if c.render and o.status == "accepted")
    slow = max((o.seconds for o in run.outcomes if o.status != "hang"), default=0.0)
    out = [
        BEGIN,
        "",
        f"Command: `{command}`  ",
        f"Machine: {machine()}  ",
        f"Wall time: {run.seconds:.0f} s; slowest answered case {slow:.1f} s",
        "",
        "| outcome | cases |",
        "|---|---|",
        f"| accepted (load, resets, specs{', render' if rendered else ''}) | {run.count('accepted')} |",
        f"| rejected with a `derive.errors` class | {run.count('rejected')} |",
        f"| crash (any other exception) | {run.count('crash')} |",
        f"| hang (killed at the timeout) | {run.count('hang')} |",
        f"| **total** | {len(run.cases)} |",
        "",
        f"Accepted cases that also went through `impactgen.runtime.codegen.render`: {rendered}.",
        "",
        "Rejections by class:",
        "",
        "| class | cases |",
        "|---|---|",
        *[f"| `{k}` | {v} |" for k, v in rej.most_common()],
        "",
        "Rejections by stage: " + ", ".join(f"{k} {v}" for k, v in stages.most_common()) + ".",
        "",
    ]
    fails = run.failures
    if fails:
        out += ["Crashes and hangs:", ""]
        for c, o in fails:
            out.append(
                f"- case {c.index} ({c.base}; {', '.join(c.mutations)}), {o.status} at {o.stage}: "
                f"`{o.kind}`: {o.message.replace('|', '/')} ({o.where})"
            )
        out.append("")
    else:
        out += ["No crashes and no hangs.", ""]
    out.append(END)
    return "\n".join(out)


def write_report(path: Path, section: str) -> None:
    """Replace the fuzz section of ``path`` (or append one)."""
    text = path.read_text(encoding="utf-8") if path.exists() else "# Reliability\n\n"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        text = head + section + tail
    else:
        text = text.rstrip("\n") + "\n\n" + section + "\n"
    write_text_atomic(path, text)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m verify.fuzz", description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=500)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=60.0, help="hard bound per case, seconds")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--render-every", type=int, default=10, help="render every K-th case (0: never)")
    ap.add_argument("--report", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.cases < 1 or args.timeout <= 0 or args.jobs < 1 or not math.isfinite(args.timeout):
        ap.error("--cases, --timeout and --jobs must be positive")

    def progress(idx: int, out: Outcome) -> None:
        if out.status in ("crash", "hang"):
            print(f"case {idx}: {out.status} at {out.stage}: {out.kind}: {out.message}", file=sys.stderr, flush=True)

    run = fuzz(args.cases, args.seed, args.timeout, jobs=args.jobs, render_every=args.render_every, progress=progress)
    print(summary(run))
    if args.report is not None:
        cmd = "python -m verify.fuzz " + " ".join(argv if argv is not None else sys.argv[1:])
        write_report(args.report, markdown(run, cmd))
    return 1 if run.failures else 0


if __name__ == "__main__":
    sys.exit(main())

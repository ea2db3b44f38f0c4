"""The ``impactgen`` command line.

Commands:

* ``impactgen models`` — list the built-in models;
* ``impactgen show MODEL`` — pretty-print a model (built-in name or TOML path);
* ``impactgen run`` — the main job on the built-in models (``make run``);
* ``impactgen derive MODEL --out DIR`` — generate C and CasADi code;
* ``impactgen build DIR`` — compile generated C into ``DIR/libNAME.so``;
* ``impactgen regen [--check]`` — rewrite (or check) ``generated/``;
* ``impactgen verify [MODEL ...]`` — the verification report;
* ``impactgen stability MODEL [--law none|pi|energy] [--controller NAME]`` — orbits and stability
  (:mod:`impactgen.cli.stability`), declared feedback laws (:mod:`impactgen.cli.control`).

A model error prints one message naming the model and the offending part and
exits with status 2; usage errors also exit with 2 (argparse's convention).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from derive import ImpactModel, builtin_names, load
from derive.derivation import derivation
from derive.errors import ModelError
from derive.flight import polynomial_guard_times
from derive.impact import ResetLaw, resets
from derive.poincare import make_section
from impactgen.analysis.progress import progress
from impactgen.cli import show as show_cmd
from impactgen.cli.common import int_between, parse_numbers, positive_int
from impactgen.cli.show import SHOW_MAX_CHARS, SHOW_MAX_TREE, SHOW_PREFIX_CHARS
from impactgen.runtime.output import OutputError, check_output_dir, with_manifest, write_atomic

EXIT_MODEL_ERROR = 2
#: Exit status of an internal error (a bug in impactgen, not in the input).
EXIT_INTERNAL = 3
VERIFY_OUT = "generated/verification"
#: ``stability --basin N``: at most this many perturbations per size (issue 33 §1; the basin sweep also
#: runs under the controller analysis budget).
MAX_BASIN = 100_000
#: ``impactgen verify MODEL`` on a user's model file writes here by default (never into generated/).
USER_VERIFY_OUT = "verification"


def _os_message(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


def _cmd_models(args: argparse.Namespace) -> int:
    for name in builtin_names():
        model = load(name)
        print(show_cmd.summary_line(model))
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    model = load(args.model)
    sys.stdout.write(show_cmd.show(model, full=args.full))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    names = args.models or builtin_names()
    if args.verify:
        check_output_dir(VERIFY_OUT)
    # Load and derive everything before printing, so that a bad model yields
    # one error message and no partial summary.
    derived: list[tuple[ImpactModel, dict[str, ResetLaw], float]] = []
    for name in names:
        t0 = time.perf_counter()
        model = load(name)
        _ = model.mechanics.forcing, model.mechanics.accelerations, model.symmetries
        laws = resets(model)
        derived.append((model, laws, time.perf_counter() - t0))
    print(f"impactgen: main job on {len(derived)} model(s)")
    for model, laws, dt in derived:
        print()
        print(f"== {show_cmd.summary_line(model)}")
        print(f"   loaded, validated and derived in {dt:.2f} s; model hash {model.hash[:16]}")
        print("   equations of motion:")
        for line in show_cmd.equations_of_motion(model):
            print("   " + line)
        for s in model.symmetries:
            print(f"   symmetry {s.name}: J = {s.momentum_map}, connection A = {s.connection}")
        for gname, law in laws.items():
            print(
                f"   reset {gname}: {law.kind} ({law.law}), {law.lam.rows} multiplier(s) lam, q_dot^+ {law.op_count()} ops"
            )
        flight = (
            "closed form (polynomial guard times)"
            if polynomial_guard_times(model)
            else "numerical (Dormand–Prince, events)"
        )
        print(f"   flight: {flight}")
        for g in model.guards:
            try:
                sec = make_section(model, g.name)
                state = ", ".join(s.name for s in sec.state)
                print(f"   Poincaré section on {g.name}: eliminate {sec.eliminate.name}, state ({state})")
            except ModelError as exc:
                print(f"   Poincaré section on {g.name}: full state ({exc.message})")
        for c in model.controllers:
            from derive.control import ClosedLoop, analyse
            from impactgen.cli.control import region_text

            an = analyse(ClosedLoop(model, c))
            state = "stabilised" if an.stable_at_defaults else "not stabilised"
            (g0, *more) = c.gains
            where = (
                f"{g0.name} in " + " and ".join(f"({lo:.6g}, {hi:.6g})" for lo, hi in an.intervals[g0.name])
                if not more and an.intervals[g0.name]
                else region_text(an)
            )
            print(
                f"   controller {c.name}: stable for {where}; {state} at the default gains "
                f"(spectral radius {an.radius_at_defaults:.6f}); impactgen stability {model.name} --controller {c.name}"
            )
        for w in model.warnings:
            print(f"   warning: {w}")
    _run_codegen([m for m, _, _ in derived])
    if args.verify:
        print()
        print("== verification (impactgen verify)")
        return _cmd_verify(build_parser().parse_args(["verify"]))  # (the command's own defaults)
    return 0


def _run_codegen(models: list[ImpactModel]) -> None:
    """The code-generation part of the main job: render, compile, and compare with generated/."""
    import tempfile

    from impactgen.runtime import codegen
    from impactgen.runtime.cbuild import BuildError, build, compiler

    print()
    print("== generated code")
    with tempfile.TemporaryDirectory() as tmp:
        for model in models:
            files = codegen.render(model)
            out = Path(tmp) / model.name
            codegen.write_atomic(files, out)
            n_fn = len(json.loads(files["manifest.json"])["functions"])
            committed = Path("generated") / model.name
            state = ""
            if committed.is_dir():
                state = (
                    "; generated/ is current"
                    if not codegen.compare(files, committed)
                    else "; generated/ is STALE (make regen)"
                )
            if compiler() is None:
                print(f"   {model.name}: {n_fn} functions, {len(files)} files (no C compiler: not built){state}")
                continue
            try:
                t0 = time.perf_counter()
                build(out)
                print(
                    f"   {model.name}: {n_fn} functions, {len(files)} files, compiled warning-free in {time.perf_counter() - t0:.2f} s{state}"
                )
            except BuildError as exc:
                print(f"   {model.name}: build FAILED: {exc}")


def _cmd_derive(args: argparse.Namespace) -> int:
    from impactgen.runtime import codegen

    check_output_dir(args.out)  # before the derivation, which can take minutes
    d = derivation(load(args.model))  # the model loaded once; its derivation is built once
    files = codegen.render(d)
    notes = codegen.write_atomic(files, Path(args.out))
    for note in notes:
        print(f"impactgen: note: {note}", file=sys.stderr)
    print(f"wrote {len(files)} files for {d.model.name} to {args.out}")
    no_twin = [s.name for s in codegen.emitted_specs(d) if codegen.reads_surface(s)]
    if no_twin:
        print(
            f"impactgen: note: {len(no_twin)} functions read a foot point on a curved surface and have no CasADi "
            f"twin (a nearest-point search; docs/limitations.md): {', '.join(no_twin)}",
            file=sys.stderr,
        )
    return 0


def _cmd_build(args: argparse.Namespace) -> int:
    from impactgen.runtime.cbuild import BuildError, build

    try:
        lib = build(Path(args.directory))
    except BuildError as exc:
        print(f"impactgen: error: {exc}", file=sys.stderr)
        return EXIT_MODEL_ERROR
    print(f"built {lib}")
    return 0


def _cmd_regen(args: argparse.Namespace) -> int:
    from impactgen.runtime import codegen

    out = Path(args.out)
    problems: list[str] = []
    if not args.check:
        for name in builtin_names():
            check_output_dir(out / name)
    if not args.check:
        check_output_dir(out / "figures")
    for name in builtin_names():
        files = codegen.render(load(name))
        if args.check:
            problems += codegen.compare(files, out / name)
        else:
            codegen.write_atomic(files, out / name)
    # The papers' figure tables (paper 1 Figs. 5-6, paper 2 Figs. 4-5), recomputed: written, or
    # compared to the committed ones within a tolerance (their last bits are the machine's). Then the
    # figures: the PI region, paper 1 Figs. 3-6 and paper 2 Figs. 4-5, drawn from the committed tables (verify.reproduce
    # figure_files): deterministic bytes, so a stale one is a difference.
    from verify.reproduce import compare_tables, figure_files, paper_tables, reproduction_files

    tables = paper_tables()
    if args.check:
        problems += compare_tables(tables, out / "reproductions")
    else:
        check_output_dir(out / "reproductions")
        codegen.write_atomic(reproduction_files(out / "reproductions", tables), out / "reproductions")
    figures = figure_files(out / "reproductions")
    if args.check:
        problems += codegen.compare(figures, out / "figures")
    else:
        codegen.write_atomic(figures, out / "figures")
    if args.check:
        known = set(builtin_names()) | {"verification", "figures", "reproductions", "README.md"}
        for extra in sorted(p.name for p in out.iterdir()) if out.is_dir() else []:
            if extra not in known:
                problems.append(f"stale (not generated any more): {out / extra}")
        if problems:
            print("\n".join(problems), file=sys.stderr)
            print(f"impactgen: {out} is stale; run 'make regen' and commit the result", file=sys.stderr)
            return 1
        print(f"{out} is current ({len(builtin_names())} models and the figures)")
        return 0
    print(f"regenerated {out} for {len(builtin_names())} models and the figures")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from impactgen.runtime import codegen
    from verify import report as vr

    # No MODEL: the repository's report, over the built-in models and vr.EXTRA_MODELS.
    names = args.models or vr.report_models()
    builtins = not args.models or all(n in builtin_names() for n in names)
    # The repository's own report directory only for the built-in models; a user's model
    # writes to ./verification unless --out says otherwise.
    out = check_output_dir(args.out or (VERIFY_OUT if builtins else USER_VERIFY_OUT))
    for name in names:
        load(name)  # a bad model fails here, with one message, before any work
    claims = args.claims if args.claims is not None else (not args.models or any(n in builtin_names() for n in names))
    with progress(None, unit="step", enabled=False if getattr(args, "no_progress", False) else None) as bar:
        rep = vr.run(names, n_states=args.states, claims=claims, progress=bar.say if bar.shown else None)
    codegen.write_atomic(vr.files(rep), out)
    print(vr.summary(rep))
    print(f"wrote {out / 'REPORT.md'} and {out / 'report.json'}")
    return 0 if rep.passed else 1


def _cmd_stability(args: argparse.Namespace) -> int:
    from impactgen.cli import stability as stability_cmd

    return stability_cmd.run(load(args.model), args)


def _numbers(text: str | None, what: str) -> list[float] | None:
    """Comma-separated finite numbers (None stays None), or a ModelError naming the option."""
    if text is None:
        return None
    return parse_numbers(text, what)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from impactgen.analysis import simulate as sim

    model = load(args.model)
    params: dict[str, float] = {}
    for item in args.params:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise sim.SimulationError(f"--params: expected NAME=VALUE, got {item!r}")
        values = _numbers(value, f"--params {name.strip()}") or []
        if len(values) != 1:
            raise sim.SimulationError(f"--params {name.strip()}: expected one number, got {value!r}")
        params[name.strip()] = values[0]
    if args.out is not None and args.plot is not None and Path(args.plot).resolve().parent == Path(args.out).resolve():
        raise sim.SimulationError(
            "--plot: put the figure outside the --out directory (impactgen writes that directory whole)"
        )
    if args.plot is not None and not args.plot.endswith((".png", ".svg")):
        raise sim.SimulationError(f"--plot: the figure must be a .png or .svg file, got {args.plot!r}")
    if args.out is not None:
        check_output_dir(args.out)  # (before the run: a directory that is not impactgen's is refused at once)
    if args.plot is not None:
        sim.check_figure_path(args.plot)
    with progress(args.impacts, unit="impact", enabled=False if args.no_progress else None) as bar:
        traj = sim.simulate(
            model,
            release=_numbers(args.release, "--release"),
            start=_numbers(args.start, "--start"),
            t0=args.t0,
            controls=_numbers(args.controls, "--controls"),
            params=params,
            impacts=args.impacts,
            t_max=args.t_max,
            samples_per_flight=args.samples_per_flight,
            backend=args.backend,
            through_contact=args.through_contact,
            progress=bar.to if bar.shown else None,
            say=print,
        )
    if args.out is not None:
        files = traj.files(args.format)  # (before writing anything: a missing parquet engine is named first)
        for note in write_atomic(with_manifest(files, content="impactgen simulate trajectory"), args.out):
            print(note)
    by = "the generated C code, compiled" if traj.backend == "c" else "the Python maps"
    meta = traj.metadata()
    print(
        f"simulated '{model.name}' by {by}: {meta['impacts']} impacts, {meta['events']} events, {meta['samples']} "
        f"samples, t = {traj.t[0]:.6g} to {traj.ending.t:.6g}"
    )
    print(f"ending: {traj.ending.kind} ({traj.ending.message})")
    if args.out is not None:
        print(f"wrote {args.out}: {', '.join(sorted(files))}")
    if args.plot is not None:
        traj.plot(args.plot)
        print(f"wrote {args.plot}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and documentation)."""
    parser = argparse.ArgumentParser(
        prog="impactgen",
        description="Derive impact laws, flight and Poincaré maps and code from a Lagrangian, guards and constraints.",
    )
    import impactgen

    parser.add_argument("--version", action="version", version=f"impactgen {impactgen.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("models", help="list the built-in models", description="List the built-in models.")
    p.set_defaults(func=_cmd_models)

    p = sub.add_parser(
        "show",
        help="pretty-print a model's mechanics",
        description="Print coordinates, parameters, guards, M, V, the equations of motion, the reset laws and symmetry "
        f"data. An expression longer than {SHOW_MAX_CHARS} characters (SHOW_MAX_CHARS) is cut to its first "
        f"{SHOW_PREFIX_CHARS} characters, followed by '… [truncated: N characters, a DAG of K nodes; impactgen show "
        "--full]' (K counts each distinct subexpression once); one with more than "
        f"{SHOW_MAX_TREE:,} nodes as a tree (SHOW_MAX_TREE) is not printed at all, only a prefix in SymPy's argument "
        "order and its DAG and tree sizes.",
    )
    p.add_argument("model", metavar="MODEL", help="a built-in model name or a path to a TOML model file")
    p.add_argument(
        "--full", action="store_true", help="print every expression in full (large models: megabytes, and slow)"
    )
    p.set_defaults(func=_cmd_show)

    p = sub.add_parser(
        "run",
        help="run the main job on the built-in models",
        description="Load and validate every built-in model (or the given ones), derive its mechanics and reset laws, and print a summary.",
    )
    p.add_argument("models", metavar="MODEL", nargs="*", help="models to run (default: all built-in models)")
    p.add_argument(
        "--verify",
        action="store_true",
        help="also run 'impactgen verify' (the repository's report: the built-in models and verify/models/; make run does)",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "derive",
        help="generate C and CasADi code for a model",
        description="Write NAME.h, NAME.c, NAME_casadi.py, casadi/*.casadi and manifest.json into DIR (atomically).",
    )
    p.add_argument("model", metavar="MODEL", help="a built-in model name or a path to a TOML model file")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output directory (new, empty, or earlier impactgen output)"
    )
    p.set_defaults(func=_cmd_derive)

    p = sub.add_parser(
        "build",
        help="compile a generated directory into DIR/libNAME.so",
        description="Compile DIR/NAME.c with -std=c99 -Wall -Wextra -Werror -pedantic -O2 into DIR/libNAME.so.",
    )
    p.add_argument("directory", metavar="DIR", help="a directory written by 'impactgen derive'")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser(
        "verify",
        help="check every paper claim and the agreement of every generated function",
        description="Write generated/verification/REPORT.md and report.json; exit 1 if a cross-backend check fails.",
    )
    p.add_argument(
        "models",
        metavar="MODEL",
        nargs="*",
        help="models (default: all built-in models and the numerically integrated verify/models/chain2_wall.toml)",
    )
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help=f"report directory (default: {VERIFY_OUT} for the built-in models, ./{USER_VERIFY_OUT} for a model file)",
    )
    p.add_argument(
        "--states",
        type=positive_int,
        default=1000,
        metavar="N",
        help="random valid states per function (default 1000; the numerically integrated functions, compared with "
        "SciPy, use fewer: verify/agreement_numerical.py)",
    )
    p.add_argument(
        "--claims",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also re-check the papers' claims (about 90 s, independent of MODEL); default: only when no MODEL or a "
        "built-in model is named",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar (it shows on a terminal only)")
    p.set_defaults(func=_cmd_verify)

    p = sub.add_parser(
        "stability",
        help="periodic orbits and their stability; feedback-law stability regions",
        description="--law none: simulate the uncontrolled Poincaré map, locate the periodic orbit by Newton, print its "
        "multipliers (conserved directions split off), family dimension and verdict; a run that ends instead (Zeno "
        "accumulation of impacts, persistent contact, no further impact, grazing, divergence, a broken guard sequence) "
        "exits with status 2 and one line naming the ending. Guards linear in no coordinate (a pendulum's tip against a "
        "wall, a curved container) get the full-state section, models with several guards the next impact whatever "
        "guard. --law pi / energy (wedge_billiard): "
        "paper 2's laws (13) and (15): linearisation, exact stability region (Jury conditions), cross-checks, basins; "
        "the (k_P, k_I) plot goes to --figures. --controller NAME: a law declared in the model file's [[controllers]] "
        "(or --controllers FILE): the closed loop's region in the gains, intervals, controllability, grid and "
        "closed-loop cross-checks; --gains runs it at given gains.",
    )
    p.add_argument("model", metavar="MODEL", help="a built-in model name or a TOML path")
    p.add_argument(
        "--law",
        default="none",
        choices=["none", "pi", "energy"],
        help="none: uncontrolled orbits (default); pi: paper 2 eq. (13); energy: paper 2 eq. (15)",
    )
    p.add_argument(
        "--start",
        metavar="X,...",
        help="--law none: the section state to start from (full section: the post-impact state on a guard)",
    )
    p.add_argument(
        "--release",
        metavar="Q,...",
        help="--law none: positions to release from rest (--release -0.3,0.2 or --release=-0.3,0.2)",
    )
    p.add_argument(
        "--sequence",
        metavar="G,...|any",
        help="--law none: the guard sequence of one map step; 'any': the next impact, whatever guard (full-state "
        "section; the default for models with several guards)",
    )
    p.add_argument(
        "--section",
        default="auto",
        choices=["auto", "reduced", "full"],
        help="--law none: reduced: post-impact states with one coordinate solved from the guard; full: the whole "
        "post-impact state (q, q_dot), the guard's h(q) = 0 kept as a Newton equation and its trivial multiplier 0 "
        "reported apart; auto (default): reduced where the guard is linear in a coordinate, else full",
    )
    p.add_argument("--eliminate", metavar="COORD", help="--law none: the coordinate solved from the section guard")
    p.add_argument(
        "--tol",
        type=float,
        metavar="TOL",
        help="--law none: Newton's residual tolerance, relative to 1 + max|x| (default: max(1e-11, 64 u kappa), "
        "at most 1e-6, with u the accuracy of one map evaluation (machine epsilon for closed-form flights, 1e-12 for "
        "numerical ones) and kappa = sum_k ||D P^(n-k)|| along the guess, the amplification of one step's error)",
    )
    p.add_argument(
        "--period", type=positive_int, metavar="N", help="--law none: Newton on P^N from the run's last state"
    )
    p.add_argument(
        "--bounces",
        type=positive_int,
        default=3000,
        metavar="N",
        help="--law none: map steps to simulate (also caps the perturbation run's periods)",
    )
    p.add_argument(
        "--backend",
        default="auto",
        choices=["auto", "python", "c"],
        help="--law none: evaluate the map by the generated, compiled C (c), symbolically (python), or "
        "by the compiled C where a C compiler is present and the generated code has the map, else "
        "symbolically, with a note (auto, the default)",
    )
    p.add_argument(
        "--through-contact",
        action="store_true",
        help="--law none: run through Zeno accumulations and contact phases (the guard held to lift-off, "
        "derive.contact) from --release, find the motion whose lift-offs repeat, and print the multipliers of its "
        "return map (the section a fixed delay after a lift-off, central differences)",
    )
    p.add_argument(
        "--t-end",
        type=float,
        default=10.0,
        metavar="T",
        help="--through-contact: the run's time budget (default 10)",
    )
    p.add_argument(
        "--controller",
        metavar="NAME",
        help="a feedback law declared in [[controllers]] (derive.control): its closed loop's stability region in "
        "the gains, per-gain intervals, controllability and cross-checks",
    )
    p.add_argument(
        "--controllers", metavar="FILE", help="--controller: read the controllers from this TOML file (model = NAME)"
    )
    p.add_argument(
        "--basin",
        type=int_between(1, MAX_BASIN),
        metavar="N",
        help=f"--controller: estimate the basin at the default gains from N random perturbations of each size "
        f"(at most {MAX_BASIN:,})",
    )
    p.add_argument(
        "--gains",
        metavar="K,...",
        help="--law pi: run the exact billiard at (K_P, K_I); --controller: run the closed loop at these gains "
        "(values in declared order, or NAME=VALUE,...)",
    )
    p.add_argument("--epsilon", metavar="EPS", help="--law energy: run both maps at this gain")
    p.add_argument("--figures", default="generated/figures", metavar="DIR", help="where the (k_P, k_I) plot goes")
    from impactgen.cli import stability as stability_cmd

    stability_cmd.add_scan_arguments(p)
    p.set_defaults(func=_cmd_stability)

    p = sub.add_parser(
        "simulate",
        help="run the hybrid system through flights and impacts and write the trajectory",
        description="Fly and reset impact after impact with the generated, compiled code (the Python maps without a "
        "C compiler, or with --backend python) from --release (positions at rest) or --start (q, q_dot), and write the "
        "samples (t, q, q_dot, E along every flight) and the event table (time, guard, pre- and post-impact states, "
        "impulse) to --out. The run ends with a named reason: the impact budget, the time budget, a Zeno accumulation, "
        "persistent contact, no further impact, a grazing contact, a simultaneous impact, or a domain error.",
    )
    p.add_argument("model", metavar="MODEL", help="a built-in model name or a TOML path")
    start = p.add_mutually_exclusive_group(required=True)
    start.add_argument("--release", metavar="Q,...", help="positions to release from rest (--release -0.3,0.2 or --release=-0.3,0.2)")
    start.add_argument("--start", metavar="X,...", help="the state (q, q_dot) to start from")
    p.add_argument("--t0", type=float, default=0.0, metavar="T", help="the start time (default 0)")
    p.add_argument("--controls", metavar="U,...", help="the controls, held over the run (default 0)")
    p.add_argument("--params", metavar="NAME=VALUE", action="append", default=[], help="a parameter value (repeatable)")
    p.add_argument("--impacts", type=positive_int, default=100, metavar="N", help="the impact budget (default 100)")
    p.add_argument("--t-max", type=float, default=10.0, metavar="T", help="the time budget after t0 (default 10)")
    p.add_argument(
        "--samples-per-flight",
        type=int,
        default=20,
        metavar="K",
        help="samples along each flight (default 20; impacts x K samples may take at most "
        "impactgen.analysis.simulate.MAX_OUTPUT_BYTES, 256 MiB)",
    )
    p.add_argument("--out", metavar="DIR", help="write samples, events and run.json to this directory")
    p.add_argument(
        "--format", default="csv", choices=["csv", "npz", "parquet"], help="the tables' format (default csv)"
    )
    p.add_argument(
        "--backend",
        default="auto",
        choices=["auto", "c", "python"],
        help="the generated C (c), the Python maps (python), or C where a compiler is present (auto, the default)",
    )
    p.add_argument(
        "--through-contact",
        action="store_true",
        help="continue through Zeno accumulations and contact phases (the guard held to lift-off) instead of ending",
    )
    p.add_argument("--plot", metavar="FILE", help="also draw q(t) and E(t) to FILE (.png or .svg; matplotlib)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (it shows on a terminal only)")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser(
        "reproduce",
        help="recompute a paper's numerical result (paper 1 Figs. 3-4: the controllability map)",
        description="Recompute paper 1's controllability map (Figs. 3 and 4, Table 1) with the generated C of "
        "bouncing_disk: a sweep over Table 1's grid (--coarse: 20 x 8), saved chunk by chunk (--resume continues an "
        "interrupted run), on local processes or Dask. Writes reproductions/paper1_fig3.{csv,json} and "
        "figures/paper1_fig3.{svg,png}, paper1_fig4.{svg,png}.",
    )
    from impactgen.cli import reproduce

    reproduce.add_arguments(p)
    p.set_defaults(func=lambda a: reproduce.run(a, p.error))

    p = sub.add_parser(
        "regen",
        help="regenerate generated/ for the built-in models (make regen)",
        description="Rewrite generated/<model>/ for every built-in model, or with --check compare without writing.",
    )
    p.add_argument("--out", default="generated", metavar="DIR", help="the generated directory (default: generated)")
    p.add_argument("--check", action="store_true", help="only compare; exit 1 with a diff when anything differs")
    p.set_defaults(func=_cmd_regen)

    p = sub.add_parser(
        "new",
        help="write a commented model file to start from (NAME.toml)",
        description="Write NAME.toml (or --out PATH): a ball bouncing on a floor with every required key explained and "
        "the optional ones shown commented out. It loads as it is; an existing file is never overwritten.",
    )
    p.add_argument("name", metavar="NAME", help="the model's name (an identifier: it prefixes every C symbol)")
    p.add_argument("--out", metavar="PATH", help="the file to write (default: NAME.toml here)")
    p.set_defaults(func=_cmd_new)

    p = sub.add_parser(
        "plot",
        help="draw a trajectory written by impactgen simulate",
        description="Draw the configuration and the energy against time, and the post-impact states (the Poincare "
        "section: for a model in t with a period, the impact phase against the velocity) of a trajectory directory "
        "written by impactgen simulate (csv or npz).",
    )
    p.add_argument("trajectory", metavar="DIR", help="a directory written by impactgen simulate --out")
    p.add_argument("--out", required=True, metavar="FILE", help="the figure (.png or .svg)")
    p.set_defaults(func=_cmd_plot)
    return parser


def _cmd_new(args: argparse.Namespace) -> int:
    from impactgen.cli.new import write_template

    path = write_template(args.name, args.out)
    print(f"wrote {path}: try impactgen show {path} and impactgen simulate {path} --release 1")
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from impactgen.analysis.simulate import SimulationError, check_figure_path, read_trajectory

    if not args.out.endswith((".png", ".svg")):
        raise SimulationError(f"--out: the figure must be a .png or .svg file, got {args.out!r}")
    check_figure_path(args.out)
    traj = read_trajectory(args.trajectory)
    traj.plot(args.out)
    print(f"wrote {args.out}")
    return 0


#: A value that is a number or a comma-separated list of numbers with a leading minus sign
#: (``-0.5,1``): argparse takes it for an option unless it is one plain negative number.
_NEGATIVE_VALUE = re.compile(r"^-(?:\d|\.\d)[\d.eE+\-,]*$")


def _value_options(parser: argparse.ArgumentParser) -> set[str]:
    """The option strings, of the parser and its sub-commands, that take exactly one value."""
    out: set[str] = set()
    stack = [parser]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
            elif action.option_strings and action.nargs is None and action.const is None:
                out.update(s for s in action.option_strings if s.startswith("--"))
    return out


def _join_negative_values(argv: Sequence[str], options: set[str]) -> list[str]:
    """``--start -0.5,1`` as ``--start=-0.5,1`` (issue 33 §3): the natural form of a vector option
    whose first number is negative."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok in options and i + 1 < len(argv) and _NEGATIVE_VALUE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``impactgen`` console script."""
    parser = build_parser()
    args = parser.parse_args(
        _join_negative_values(list(sys.argv[1:] if argv is None else argv), _value_options(parser))
    )
    try:
        rc = int(args.func(args))
        sys.stdout.flush()  # inside the try: a closed pipe surfaces here, not at interpreter exit
        return rc
    except ModelError as exc:
        print(f"impactgen: error: {exc}", file=sys.stderr)
        return EXIT_MODEL_ERROR
    except OutputError as exc:
        print(f"impactgen: error: {exc}", file=sys.stderr)
        return EXIT_MODEL_ERROR
    except BrokenPipeError:
        # The reader went away (e.g. `impactgen stability ... | head`): stop quietly, as cat does.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except OSError as exc:
        print(f"impactgen: error: {_os_message(exc)}", file=sys.stderr)
        return EXIT_MODEL_ERROR
    except (UnicodeError, json.JSONDecodeError, KeyError) as exc:
        # Decoding errors of files the user named and missing keys in their data.
        if os.environ.get("IMPACTGEN_TRACEBACK"):
            raise
        print(f"impactgen: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_MODEL_ERROR
    except Exception as exc:
        if os.environ.get("IMPACTGEN_TRACEBACK"):
            raise
        print(
            f"impactgen: internal error ({type(exc).__name__}: {str(exc)[:300]}); "
            "rerun with IMPACTGEN_TRACEBACK=1 for the traceback and report it",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    except KeyboardInterrupt:
        print("impactgen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

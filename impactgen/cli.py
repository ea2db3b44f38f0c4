"""The ``impactgen`` command line.

Commands:

* ``impactgen models`` — list the built-in models;
* ``impactgen show MODEL`` — pretty-print a model (built-in name or TOML path);
* ``impactgen run`` — the main job on the built-in models (``make run``).

A model error prints one message naming the model and the offending part and
exits with status 2; usage errors also exit with 2 (argparse's convention).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from derive import ImpactModel, builtin_names, load
from derive.errors import ModelError
from derive.flight import is_ballistic
from derive.impact import ResetLaw, resets
from derive.poincare import make_section
from impactgen import report

EXIT_MODEL_ERROR = 2


def _cmd_models(args: argparse.Namespace) -> int:
    for name in builtin_names():
        model = load(name)
        print(report.summary_line(model))
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    model = load(args.model)
    sys.stdout.write(report.show(model))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    names = args.models or builtin_names()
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
        print(f"== {report.summary_line(model)}")
        print(f"   loaded, validated and derived in {dt:.2f} s; model hash {model.hash[:16]}")
        print("   equations of motion:")
        for line in report.equations_of_motion(model):
            print("   " + line)
        for s in model.symmetries:
            print(f"   symmetry {s.name}: J = {s.momentum_map}, connection A = {s.connection}")
        for gname, law in laws.items():
            print(
                f"   reset {gname}: {law.kind} ({law.law}), {law.lam.rows} multiplier(s) lam, q_dot^+ {law.op_count()} ops"
            )
        flight = "closed form (quadratic guard times)" if is_ballistic(model) else "numerical (Dormand–Prince, events)"
        print(f"   flight: {flight}")
        for g in model.guards:
            try:
                sec = make_section(model, g.name)
                state = ", ".join(s.name for s in sec.state)
                print(f"   Poincaré section on {g.name}: eliminate {sec.eliminate.name}, state ({state})")
            except ModelError as exc:
                print(f"   Poincaré section on {g.name}: full state ({exc.message})")
        for w in model.warnings:
            print(f"   warning: {w}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and documentation)."""
    parser = argparse.ArgumentParser(
        prog="impactgen",
        description="Derive impact laws, flight and Poincaré maps and code from a Lagrangian, guards and constraints.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("models", help="list the built-in models", description="List the built-in models.")
    p.set_defaults(func=_cmd_models)

    p = sub.add_parser(
        "show",
        help="pretty-print a model's mechanics",
        description="Print coordinates, parameters, guards, M, V, the equations of motion, the reset laws and symmetry data.",
    )
    p.add_argument("model", metavar="MODEL", help="a built-in model name or a path to a TOML model file")
    p.set_defaults(func=_cmd_show)

    p = sub.add_parser(
        "run",
        help="run the main job on the built-in models",
        description="Load and validate every built-in model (or the given ones), derive its mechanics and reset laws, and print a summary.",
    )
    p.add_argument("models", metavar="MODEL", nargs="*", help="models to run (default: all built-in models)")
    p.set_defaults(func=_cmd_run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``impactgen`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ModelError as exc:
        print(f"impactgen: error: {exc}", file=sys.stderr)
        return EXIT_MODEL_ERROR
    except KeyboardInterrupt:
        print("impactgen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""The ``impactgen`` command line.

Commands:

* ``impactgen models`` — list the built-in models;
* ``impactgen show MODEL`` — pretty-print a model (built-in name or TOML path);
* ``impactgen run`` — the main job on the built-in models (``make run``);
* ``impactgen derive MODEL --out DIR`` — generate C and CasADi code;
* ``impactgen build DIR`` — compile generated C into ``DIR/libNAME.so``;
* ``impactgen regen [--check]`` — rewrite (or check) ``generated/``;
* ``impactgen verify [MODEL ...]`` — the verification report;
* ``impactgen stability MODEL [--law none|pi|energy]`` — orbits and stability
  (:mod:`impactgen.stability_cli`).

A model error prints one message naming the model and the offending part and
exits with status 2; usage errors also exit with 2 (argparse's convention).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import sympy as sp
from sympy.printing.precedence import PRECEDENCE, precedence

from derive import ImpactModel, builtin_names, load, load_builtin
from derive.errors import ModelError
from derive.flight import ClosedFormFlow, polynomial_guard_times
from derive.impact import KINDS, ResetLaw, derive_reset, resets
from derive.poincare import make_section
from impactgen import report
from impactgen.output import OutputError, check_output_dir

EXIT_MODEL_ERROR = 2
#: Exit status of an internal error (a bug in impactgen, not in the input).
EXIT_INTERNAL = 3
VERIFY_OUT = "generated/verification"


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def _os_message(exc: OSError) -> str:
    where = f"{exc.filename}: " if exc.filename else ""
    return f"{where}{exc.strerror or exc}"


def _cmd_models(args: argparse.Namespace) -> int:
    for name in builtin_names():
        model = load(name)
        print(report.summary_line(model))
    return 0


#: ``impactgen show`` prints an expression in full when its text has at most this many characters; a longer
#: one is cut to its first :data:`SHOW_PREFIX_CHARS` characters and a "[truncated: ...]" marker (``--full``: never cut).
SHOW_MAX_CHARS = 400
#: Characters of a cut expression printed before the truncation marker.
SHOW_PREFIX_CHARS = 200
#: Above this many nodes counted as a tree (what a printer walks; shared subexpressions count once per use),
#: ``show`` does not form an expression's text at all: the prefix comes from a bounded printer that stops
#: after :data:`SHOW_PREFIX_CHARS` characters and follows SymPy's argument order, and SymPy's ``count_ops``
#: (whose cost is the tree size, exponential in the depth of sharing) is not called.
SHOW_MAX_TREE = 2_000
#: The bounded printer hands subexpressions of at most this many tree nodes to ``sympy.sstr``.
_PREFIX_LEAF_TREE = 64


class _Enough(Exception):
    """Raised by the bounded printer once it has its prefix."""


class ShowFormat:
    """The expression printer of ``impactgen show``: ``sympy.sstr``, bounded unless ``full``.

    Sizes are counted on the expression's DAG (each distinct subexpression once), memoised, in time linear in
    the DAG; the text of an expression is formed only when its tree has at most :data:`SHOW_MAX_TREE` nodes.
    """

    def __init__(self, *, full: bool = False) -> None:
        self.full = full
        self._tree: dict[sp.Basic, int] = {}

    def tree_size(self, expr: sp.Basic) -> int:
        """Nodes of ``expr`` counted as a tree (a shared subexpression once per occurrence), in DAG time."""
        memo = self._tree
        stack: list[tuple[sp.Basic, bool]] = [(expr, False)]
        while stack:
            node, ready = stack.pop()
            if node in memo:
                continue
            if ready:
                memo[node] = 1 + sum(memo[a] for a in node.args)
                continue
            stack.append((node, True))
            stack.extend((a, False) for a in node.args if a not in memo)
        return memo[expr]

    @staticmethod
    def dag_size(*exprs: sp.Basic) -> int:
        """Distinct subexpressions (DAG nodes) of ``exprs`` together."""
        seen: set[sp.Basic] = set()
        stack = list(exprs)
        while stack:
            node = stack.pop()
            if node not in seen:
                seen.add(node)
                stack.extend(a for a in node.args if a not in seen)
        return len(seen)

    def __call__(self, obj: object) -> str:
        if self.full:
            return str(sp.sstr(obj))
        if isinstance(obj, list):
            return "[" + ", ".join(self(x) for x in obj) + "]"
        if not isinstance(obj, sp.Basic):
            return str(sp.sstr(obj))
        tree = self.tree_size(obj)
        if tree <= SHOW_MAX_TREE:
            text = str(sp.sstr(obj))
            if len(text) <= SHOW_MAX_CHARS:
                return text
            return (
                f"{text[:SHOW_PREFIX_CHARS]} … [truncated: {len(text):,} characters, "
                f"a DAG of {self.dag_size(obj):,} nodes; impactgen show --full]"
            )
        return (
            f"{self.prefix(obj)} … [truncated: a DAG of {self.dag_size(obj):,} nodes, {tree:,} as a tree; "
            "impactgen show --full]"
        )

    def prefix(self, expr: sp.Basic, limit: int = SHOW_PREFIX_CHARS) -> str:
        """The first ``limit`` characters of ``expr`` in SymPy's argument order, in time bounded by ``limit``."""
        parts: list[str] = []
        length = 0

        def emit(text: str) -> None:
            nonlocal length
            parts.append(text)
            length += len(text)
            if length >= limit:
                raise _Enough

        def product(factors: tuple[sp.Basic, ...], *, negate: bool) -> None:
            coeff = factors[0] if factors[0].is_Number else None
            rest = factors[1:] if coeff is not None else factors
            if coeff is not None and negate:
                coeff = -coeff
            if coeff is not None and coeff.is_negative:
                emit("-")
                coeff = -coeff
            elif coeff is None and negate:
                emit("-")
            if coeff is not None and coeff != 1:
                emit(f"{sp.sstr(coeff)}*")
            for i, a in enumerate(rest):
                if i:
                    emit("*")
                walk(a, PRECEDENCE["Mul"])

        def walk(node: sp.Basic, outer: int) -> None:
            paren = precedence(node) < outer
            if paren:
                emit("(")
            if not node.args or self.tree_size(node) <= _PREFIX_LEAF_TREE:
                emit(str(sp.sstr(node)))
            elif isinstance(node, sp.Add):
                for i, a in enumerate(node.args):
                    negative = i > 0 and isinstance(a, sp.Mul) and a.args[0].is_Number and a.args[0].is_negative
                    if i:
                        emit(" - " if negative else " + ")
                    if not negative:
                        walk(a, PRECEDENCE["Add"])
                    elif self.tree_size(a) <= _PREFIX_LEAF_TREE:
                        emit(str(sp.sstr(-a)))
                    else:
                        product(a.args, negate=True)
            elif isinstance(node, sp.Mul):
                product(node.args, negate=False)
            elif isinstance(node, sp.Pow) and node.exp == sp.S.Half:
                emit("sqrt(")
                walk(node.base, 0)
                emit(")")
            elif isinstance(node, sp.Pow):
                walk(node.base, PRECEDENCE["Pow"] + 1)
                emit("**")
                walk(node.exp, PRECEDENCE["Pow"] + 1)
            else:
                emit(f"{type(node).__name__}(")
                for i, a in enumerate(node.args):
                    if i:
                        emit(", ")
                    walk(a, 0)
                emit(")")
            if paren:
                emit(")")

        try:
            walk(expr, 0)
        except _Enough:
            pass
        except RecursionError:  # a pathologically deep expression: print what was reached
            pass
        return "".join(parts)[:limit]


def _show_matrix(m: sp.MatrixBase, fmt: ShowFormat, indent: str = "    ") -> str:
    rows = [[fmt(e) for e in m.row(i)] for i in range(m.rows)]
    if not rows:
        return f"{indent}(none)"
    widths = [max(len(r[j]) for r in rows) for j in range(m.cols)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(f"{indent}[ {line} ]" for line in lines)


def _show_forms(rows: sp.MatrixBase, k: int, model: ImpactModel, fmt: ShowFormat) -> str:
    coords = [c.name for c in model.coordinates]
    return " + ".join(f"({fmt(a)}) d{c}" for a, c in zip(rows.row(k), coords, strict=True) if a != 0)


def _show_reset(law: ResetLaw, model: ImpactModel, fmt: ShowFormat) -> list[str]:
    """The lines of :func:`impactgen.report.reset_law`, through ``fmt``."""
    if law.law == "energy":
        out = [f"  reset ({law.kind}: {report._KIND_REF[law.kind]}; energy balance):"]
    else:
        # Newton's law replaces the energy balance: not the paper's (Weierstrass–Erdmann) law.
        what = {"elastic": "fixed guard", "moving": "moving guard", "constrained": "with constraint forms"}[law.kind]
        out = [
            f"  reset (Newton's restitution law, {what}: dh(q_dot^+) + b = -e (dh(q_dot^-) + b), "
            f"e = {fmt(law.restitution)}; impulse along dh{' and the lifted forms' if law.kind == 'constrained' else ''}):"
        ]
    out.append(f"    impact condition  sigma^- = dh(q_dot) + h_u u_dot = {fmt(law.approach_rate)} > 0")
    out.append(f"    guard rate        b = h_u u_dot = {fmt(law.guard_rate)}")
    out.append(f"    dh(grad h)        gamma = {fmt(law.gamma)}")
    if law.lam.rows:
        for i in range(law.lifted_constraints.rows):
            out.append(f"    lifted form       eta_g^{i + 1} = {_show_forms(law.lifted_constraints, i, model, fmt)}")
        out.append(f"    Gram matrix       G = {fmt(law.gram.tolist())}")
        for i, lam in enumerate(law.lam):
            out.append(f"    lam_{i + 1} = {fmt(lam)}")
    out.append(f"    eps = {fmt(law.eps)}")
    for v, e in zip(model.velocities, law.qd_plus, strict=True):
        out.append(f"    {v.name}^+ = {fmt(e)}")
    if fmt.full or sum(fmt.tree_size(e) for e in law.qd_plus) <= SHOW_MAX_TREE:
        out.append(f"    (q_dot^+ has {law.op_count()} operations before CSE)")
    else:
        out.append(
            f"    (q_dot^+ is a DAG of {fmt.dag_size(*law.qd_plus):,} nodes before CSE, "
            f"{sum(fmt.tree_size(e) for e in law.qd_plus):,} as a tree; count_ops only with --full)"
        )
    return out


def _show_flights(model: ImpactModel, fmt: ShowFormat) -> list[str]:
    """The lines of :func:`impactgen.report.flights`, through ``fmt``."""
    if not polynomial_guard_times(model):
        return report.flights(model)  # no expression in it
    flow = ClosedFormFlow(model)
    t = flow.t
    out = ["flight: closed form (constant M and grad V), controls held constant during the flight"]
    for qi, e in zip(model.coordinates, flow.q_t, strict=True):
        out.append(f"    {qi.name}(t) = {fmt(e)}")
    for name, gt in flow.guard_times.items():
        poly = " + ".join(
            f"({fmt(c)})*{t}**{i}" if i > 1 else (f"({fmt(c)})*{t}" if i == 1 else f"({fmt(c)})")
            for i, c in enumerate(gt.coeffs)
        )
        out.append(f"  time to guard {name}: first root t > 0 of {poly} = 0")
        if gt.t_return is not None:
            out.append(f"    return to {name} after leaving it: t = {fmt(gt.t_return)}")
    return out


def show_text(model: ImpactModel, *, full: bool = False) -> str:
    """What ``impactgen show`` prints: :func:`impactgen.report.show`, with long expressions cut unless ``full``.

    With ``full`` (or when no expression is longer than :data:`SHOW_MAX_CHARS`) the text is exactly
    ``report.show(model)``.
    """
    fmt = ShowFormat(full=full)
    mech = model.mechanics
    out = [f"model {model.name}" + (f"  ({model.source})" if model.source else "")]
    if model.description:
        out.append(f"  {model.description}")
    out.append("")
    out.append("coordinates q:  " + ", ".join(c.name for c in model.coordinates))
    out.append("velocities:     " + ", ".join(v.name for v in model.velocities))
    out.append("controls u:     " + (", ".join(c.name for c in model.controls) or "(none)"))
    out.append("parameters p:")
    for p in model.parameters:
        out.append(f"    {p.name} = {model.defaults[p]!r}")
    out.append("")
    out.append(f"Lagrangian  L = {fmt(model.lagrangian)}")
    out.append("mass matrix M(q) =")
    out.append(_show_matrix(mech.mass_matrix, fmt))
    out.append(f"potential   V(q) = {fmt(mech.potential)}")
    out.append(f"energy      E = {fmt(mech.energy)}")
    out.append("")
    out.append("equations of motion  M(q) q_ddot + c(q, q_dot) + grad V(q) = 0:")
    out.append("  c(q, q_dot) = " + ("0" if all(e == 0 for e in mech.coriolis) else ""))
    if any(e != 0 for e in mech.coriolis):
        out.append(_show_matrix(mech.coriolis, fmt))
    out.append("  grad V = [" + ", ".join(fmt(e) for e in mech.potential_gradient) + "]")
    acc = mech.accelerations
    if acc is not None:
        for qi, a in zip(model.coordinates, acc, strict=True):
            out.append(f"    {qi.name}_ddot = {fmt(a)}")
    else:
        out.append("    M(q) q_ddot = F(q, q_dot), solved numerically (M is not diagonal and n > 3):")
        for qi, f in zip(model.coordinates, mech.forcing, strict=True):
            out.append(f"    F[{qi.name}] = {fmt(f)}")
    out.append("")
    out.extend(_show_flights(model, fmt))
    out.append("")
    for g in model.guards:
        out.append(f"guard {g.name}:  h = {fmt(g.h)}   (impact when h reaches 0 from h < 0)")
        out.append("    dh/dq = [" + ", ".join(fmt(e) for e in g.dh) + "]")
        if g.dh_du.cols:
            out.append("    dh/du = [" + ", ".join(fmt(e) for e in g.dh_du) + "]")
        for k in range(g.constraints.rows):
            out.append(f"    constraint eta^{k + 1} = {_show_forms(g.constraints, k, model, fmt)}")
        law = derive_reset(model, g.name)
        out.extend(_show_reset(law, model, fmt))
        if law.kind != "elastic":
            out.append(
                f"  other laws for this guard: {', '.join(k for k in KINDS if k != law.kind)} (derive.impact.derive_reset)"
            )
        out.append("")
    for s in model.symmetries:
        comps = ", ".join(f"{c.name}: {fmt(x)}" for c, x in zip(model.coordinates, s.generator, strict=True) if x != 0)
        out.append(f"symmetry {s.name}:  xi_Q = {{{comps}}}")
        out.append(f"    momentum map      J = {fmt(s.momentum_map)}")
        out.append(f"    locked inertia    I_locked = {fmt(s.locked_inertia)}")
        out.append(f"    connection        A = {fmt(s.connection)}")
        flags = model.invariance[s.name]
        out.append(f"    L invariant: {'yes' if flags['lagrangian'] else 'no (see warnings)'}")
        for gname, _ in s.guard_variations:
            out.append(f"    guard {gname} invariant: {'yes' if flags[gname] else 'no (see warnings)'}")
        out.append("")
    if model.name == "wedge_billiard" and model.hash == load_builtin("wedge_billiard").hash:
        out.extend(report.wedge_maps())  # paper 2's maps: fixed and short
        out.append("")
    if model.warnings:
        out.append("warnings:")
        out.extend(f"    - {w}" for w in model.warnings)
    return "\n".join(out).rstrip() + "\n"


def _cmd_show(args: argparse.Namespace) -> int:
    model = load(args.model)
    sys.stdout.write(show_text(model, full=args.full))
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
        for w in model.warnings:
            print(f"   warning: {w}")
    _run_codegen([m for m, _, _ in derived])
    if args.verify:
        print()
        print("== verification (impactgen verify)")
        return _cmd_verify(argparse.Namespace(models=[], out=VERIFY_OUT, states=1000))
    return 0


def _run_codegen(models: list[ImpactModel]) -> None:
    """The code-generation part of the main job: render, compile, and compare with generated/."""
    import tempfile

    from impactgen import codegen
    from verify.cbuild import BuildError, build, compiler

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
    from impactgen import codegen

    check_output_dir(args.out)  # before the derivation, which can take minutes
    model = load(args.model)
    files = codegen.render(model)
    notes = codegen.write_atomic(files, Path(args.out))
    for note in notes:
        print(f"impactgen: note: {note}", file=sys.stderr)
    print(f"wrote {len(files)} files for {model.name} to {args.out}")
    return 0


def _cmd_build(args: argparse.Namespace) -> int:
    from verify.cbuild import BuildError, build

    try:
        lib = build(Path(args.directory))
    except BuildError as exc:
        print(f"impactgen: error: {exc}", file=sys.stderr)
        return EXIT_MODEL_ERROR
    print(f"built {lib}")
    return 0


def _cmd_regen(args: argparse.Namespace) -> int:
    from impactgen import codegen

    out = Path(args.out)
    problems: list[str] = []
    if not args.check:
        for name in builtin_names():
            check_output_dir(out / name)
    for name in builtin_names():
        files = codegen.render(load(name))
        if args.check:
            problems += codegen.compare(files, out / name)
        else:
            codegen.write_atomic(files, out / name)
    if args.check:
        known = set(builtin_names()) | {"verification", "figures", "README.md"}
        for extra in sorted(p.name for p in out.iterdir()) if out.is_dir() else []:
            if extra not in known:
                problems.append(f"stale (not generated any more): {out / extra}")
        if problems:
            print("\n".join(problems), file=sys.stderr)
            print(f"impactgen: {out} is stale; run 'make regen' and commit the result", file=sys.stderr)
            return 1
        print(f"{out} is current ({len(builtin_names())} models)")
        return 0
    print(f"regenerated {out} for {len(builtin_names())} models")
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    from impactgen import codegen
    from verify import report as vr

    names = args.models or builtin_names()
    out = check_output_dir(args.out)  # before the verification, which takes minutes
    for name in names:
        load(name)  # a bad model fails here, with one message, before any work
    claims = args.claims if args.claims is not None else (not args.models or any(n in builtin_names() for n in names))
    rep = vr.run(names, n_states=args.states, claims=claims)
    codegen.write_atomic(vr.files(rep), out)
    print(vr.summary(rep))
    print(f"wrote {out / 'REPORT.md'} and {out / 'report.json'}")
    return 0 if rep.passed else 1


def _cmd_stability(args: argparse.Namespace) -> int:
    from impactgen import stability_cli

    return stability_cli.run(load(args.model), args)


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
        "--verify", action="store_true", help="also run 'impactgen verify' on the built-in models (make run does)"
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
    p.add_argument("models", metavar="MODEL", nargs="*", help="models (default: all built-in models)")
    p.add_argument("--out", default="generated/verification", metavar="DIR", help="report directory")
    p.add_argument(
        "--states", type=positive_int, default=1000, metavar="N", help="random valid states per function (default 1000)"
    )
    p.add_argument(
        "--claims",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also re-check the papers' claims (about 90 s, independent of MODEL); default: only when no MODEL or a "
        "built-in model is named",
    )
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
        "the (k_P, k_I) plot goes to --figures.",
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
        help="--law none: positions to release from rest (negative first value: --release=-0.3,0.2)",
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
        default="python",
        choices=["python", "c"],
        help="--law none: evaluate the map symbolically (python) or by freshly generated, compiled C (c)",
    )
    p.add_argument("--gains", metavar="K_P,K_I", help="--law pi: run the exact billiard at these gains")
    p.add_argument("--epsilon", metavar="EPS", help="--law energy: run both maps at this gain")
    p.add_argument("--figures", default="generated/figures", metavar="DIR", help="where the (k_P, k_I) plot goes")
    p.set_defaults(func=_cmd_stability)

    p = sub.add_parser(
        "regen",
        help="regenerate generated/ for the built-in models (make regen)",
        description="Rewrite generated/<model>/ for every built-in model, or with --check compare without writing.",
    )
    p.add_argument("--out", default="generated", metavar="DIR", help="the generated directory (default: generated)")
    p.add_argument("--check", action="store_true", help="only compare; exit 1 with a diff when anything differs")
    p.set_defaults(func=_cmd_regen)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``impactgen`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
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

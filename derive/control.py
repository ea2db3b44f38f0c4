"""Feedback laws as data: ``[[controllers]]`` tables, their closed loop with the Poincaré map, and
the stability region in the gains (issue 18).

**The law.**  A controller acts on the Poincaré map of a guard sequence
(:mod:`derive.poincare`; paper 2 eq. (2): x[k+1] = P(x[k], u[k], w[k+1])).  Before each step it
sets the controls w_j = (u_j, u_dot_j) of every impact j of the sequence, as expressions in

* the section state x[k] (the names of :attr:`derive.poincare.PoincareMap.state_names`),
* the section state one step earlier, ``NAME_prev``,
* the post-impact state (q, q_dot) at impact j of the step that ended at x[k], ``NAME_j``
  (j = 1 ... m; paper 2's V_n[k-1] is the left edge's ``x_dot_1``, ``y_dot_1``), and the flight
  time to impact j, ``tau_j`` (paper 2's phase phi[k] = t[k] - t[k-1] is ``tau_2``),
* the controls of the previous step's last impact, ``CONTROL_prev`` (the map's u[k]),
* the controller's own states (integrators, memories) with their update laws,
* the target, ``NAME_bar``, for every name above and every definition (evaluated at the target),
* the gains, the model's parameters and ``pi``,

with the whitelist grammar of :mod:`derive.expr` plus ``min``, ``max`` and ``sign`` (saturations).
Controls not given are 0 at that impact.

**The closed loop** is P composed with the law on the state X = (x, [x_prev], [u_prev],
[z_j ...], [tau_j ...], [s]): the bracketed parts only where the law reads them (u_prev where the law sets a
control's position, which places the guard in the next flight).

**Linearisation.**  At the target X_bar (given, or the uncontrolled map's fixed point near a
guess), dX[k+1] = J(K) dX[k] with

    J(K) = D_X F + D_w F . D_X w(K),

where D_X F and D_w F are the Poincaré map's Jacobians at the target (derive's symbolic IFT
Jacobians through the impact times, evaluated there) and D_X w(K) is the law's Jacobian,
differentiated symbolically and kept symbolic in the gains K.  The characteristic polynomial
det(zI - J(K)) is formed in exact arithmetic on the binary values of the numeric blocks; its
numeric coefficients are then read as the nearest small rationals where they agree to 1e-11
(the largest change is reported), so that a law on a map with exact structure gets an exact
region.  The Jury conditions of each factor (:func:`derive.stability.jury_conditions`) give the
region, simplified by :func:`derive.stability.simplify_region`; a declared conserved quantity
(``conserved = ["energy"]``) removes one factor z - 1, which must divide the polynomial for
every gain; cyclic coordinates the law does not read are dropped when their columns are
trivial, as in the uncontrolled analysis.

Cross-checks (:mod:`impactgen.cli.control`, the tests): eigenvalue moduli of the numeric J on a
grid of gains against the region, central differences of the closed-loop map against J, and
closed-loop runs of the exact map at gains inside and outside the region.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np
import sympy as sp

from derive.budget import shorten
from derive.errors import ModelError, NameConflictError, SchemaError, UnknownNameError
from derive.expr import LAW_FUNCTIONS, check_identifier, parse_expression, real_symbol
from derive.model import TIME, FileContext, ImpactModel, velocity_name
from derive.schema import check_keys, read_toml_file

CONTROLLER_KEYS = {
    "name": True,
    "description": False,
    "sequence": False,
    "eliminate": False,
    "gains": True,
    "target": False,
    "guess": False,
    "definitions": False,
    "states": False,
    "impacts": True,
    "conserved": False,
}
#: Quantities a controller may declare conserved by its closed loop.
CONSERVED = ("energy",)
#: Numeric coefficients of the characteristic polynomial within this relative distance of a small
#: rational (denominator at most RATIONAL_DENOMINATOR) are read as that rational: a
#: coefficient that is not rational passes this test by chance with probability about 1e-5.
RATIONAL_TOL = 1e-11
RATIONAL_DENOMINATOR = 1000
#: The target must be a fixed point of the closed loop to this relative accuracy.
TARGET_TOL = 1e-8
#: A controller file (a separate TOML file naming the model): top-level keys.
FILE_KEYS = {"model": True, "controllers": True}


class ControllerError(ModelError):
    """A controller table that cannot be used (its keys, names, expressions or target)."""


@dataclass(frozen=True)
class Controller:
    """A parsed ``[[controllers]]`` table (see the module docstring).

    Attributes:
        name, description: as declared.
        sequence: the guards of one step; the section is post-impact on the last.
        eliminate: the coordinate solved from the section guard (None: the default).
        gains: the gain symbols, in declared order; defaults: their declared values.
        target: the target's section state (and controller states) by name, or None.
        guess: a guess for the uncontrolled map's fixed point (when no target is given).
        definitions: name -> expression (expanded in the names above), in order.
        states: controller state symbols and their update laws (the next value).
        impacts: per impact of the sequence, control (or rate) symbol -> expression.
        conserved: declared conserved quantities ("energy").
        symbols: every name an expression may use -> its symbol.
    """

    name: str
    description: str
    sequence: tuple[str, ...]
    eliminate: str | None
    gains: tuple[sp.Symbol, ...]
    defaults: tuple[float, ...]
    target: dict[str, float] | None
    guess: dict[str, float] | None
    definitions: dict[sp.Symbol, sp.Expr]
    states: dict[sp.Symbol, sp.Expr]
    impacts: tuple[dict[sp.Symbol, sp.Expr], ...]
    conserved: tuple[str, ...]
    state_names: tuple[str, ...]
    bars: dict[sp.Symbol, sp.Expr] = field(repr=False)
    symbols: dict[str, sp.Symbol] = field(repr=False)
    source: str | None = None


def _number(
    value: object, key: str, params: Mapping[str, sp.Symbol], defaults: Mapping[sp.Symbol, float], ctx: FileContext
) -> float:
    """A number, or an expression string in the parameters (evaluated at their defaults)."""
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise ctx.err(SchemaError, "expected a number or an expression string in the parameters", f"key '{key}'")
    text = value if isinstance(value, str) else repr(value)
    expr = parse_expression(
        text, params, key=key, source=ctx.source, model=ctx.model, hint="a value may use the parameters and pi"
    )
    v = complex(sp.N(expr.xreplace({s: sp.Float(x) for s, x in defaults.items()}), 17))
    if not (math.isfinite(v.real) and abs(v.imag) <= 1e-12 * (1 + abs(v.real))):
        raise ctx.err(SchemaError, f"{text!r} is not a finite real number", f"key '{key}'")
    return float(v.real)


def parse_controllers(model: ImpactModel, raw: object, source: str | None = None) -> tuple[Controller, ...]:
    """The ``[[controllers]]`` tables of a model file (or of a controller file), validated.

    Raises:
        ModelError: a subclass naming the controller, the key and the problem.
    """
    ctx = FileContext(model=model.name, source=source)
    if not isinstance(raw, list) or not all(isinstance(v, dict) for v in raw):
        raise ctx.err(SchemaError, "expected an array of tables ([[controllers]])", "key 'controllers'")
    out: list[Controller] = []
    for i, table in enumerate(raw):
        c = _parse_one(model, table, f"controllers[{i}]", ctx)
        if any(o.name == c.name for o in out):
            raise ctx.err(NameConflictError, f"two controllers are named {c.name!r}", f"key 'controllers[{i}].name'")
        out.append(c)
    return tuple(out)


def load_controller_file(path: str, model: ImpactModel) -> tuple[Controller, ...]:
    """A separate controller file: ``model = "NAME"`` and ``[[controllers]]`` tables for that model."""
    from pathlib import Path

    from derive.errors import ModelFileError

    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"no controller file named {path!r}")
    data = read_toml_file(p, path)
    ctx = FileContext(model=model.name, source=path)
    for key in data:
        if key not in FILE_KEYS:
            raise ctx.err(
                SchemaError, f"unknown key '{key}'; a controller file has model and [[controllers]]", "top level"
            )
    for key in FILE_KEYS:
        if key not in data:
            raise ctx.err(SchemaError, f"missing required key '{key}'", "top level")
    if data["model"] != model.name:
        raise ctx.err(
            SchemaError, f"the file's controllers are for model {data['model']!r}, not {model.name!r}", "key 'model'"
        )
    return parse_controllers(model, data["controllers"], source=path)


def _parse_one(model: ImpactModel, t: dict[str, Any], where: str, ctx: FileContext) -> Controller:
    from derive.poincare import make_section

    check_keys(t, CONTROLLER_KEYS, where, ctx)
    name = t["name"]
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_-]{0,63}", name):
        raise ctx.err(
            SchemaError, "expected a name (a letter, then letters, digits, _ or -; at most 64)", f"key '{where}.name'"
        )
    where = f"controllers '{name}'"
    description = t.get("description", "")
    if not isinstance(description, str):
        raise ctx.err(SchemaError, "expected a string", f"key '{where}.description'")
    guards = [g.name for g in model.guards]
    seq_raw = t.get("sequence", [guards[0]])
    if not isinstance(seq_raw, list) or not seq_raw or not all(isinstance(s, str) for s in seq_raw):
        raise ctx.err(SchemaError, "expected a non-empty list of guard names", f"key '{where}.sequence'")
    for g in seq_raw:
        if g not in guards:
            raise ctx.err(
                UnknownNameError, f"unknown guard {g!r}; guards are {', '.join(guards)}", f"key '{where}.sequence'"
            )
    eliminate = t.get("eliminate")
    if eliminate is not None and (
        not isinstance(eliminate, str) or eliminate not in [c.name for c in model.coordinates]
    ):
        raise ctx.err(SchemaError, "expected the name of a coordinate", f"key '{where}.eliminate'")
    try:
        section = make_section(model, seq_raw[-1], eliminate)
        state_names = [s.name for s in section.state] + (["t"] if model.time is not None else [])
    except ModelError as exc:
        raise ctx.err(
            ControllerError,
            f"no reduced section on guard {seq_raw[-1]!r}: {exc.args[0] if exc.args else exc}",
            f"key '{where}.sequence'",
        ) from None
    m = len(seq_raw)
    # the coordinate solved from the section guard: a law may read it, as its value on the guard (placed
    # by the previous step's controls)
    prev_u = {u: real_symbol(f"{u.name}_prev") for u in model.controls}
    on_guard = {section.eliminate: section.solution.xreplace(prev_u)}

    taken: dict[str, str] = {}  # name -> what it is (for clashes)
    for c in model.coordinates:
        taken[c.name] = "a coordinate"
        taken[velocity_name(c.name)] = "a velocity"
    for u in model.controls:
        taken[u.name] = "a control"
        taken[velocity_name(u.name)] = "a control rate"
    for p in model.parameters:
        taken[p.name] = "a parameter"
    taken["t"] = "the time"
    syms: dict[str, sp.Symbol] = {s.name: s for s in [*model.coordinates, *model.velocities, *model.parameters]}
    if model.time is not None:
        syms["t"] = TIME
    generated: dict[str, str] = {}
    for nm in state_names:
        generated[f"{nm}_prev"] = f"the previous step's {nm}"
    for j in range(1, m + 1):
        for s in [*model.coordinates, *model.velocities]:
            generated[f"{s.name}_{j}"] = f"{s.name} after impact {j}"
    for j in range(1, m + 1):
        generated[f"tau_{j}"] = f"the flight time to impact {j}"
    for u in model.controls:
        generated[f"{u.name}_prev"] = f"the previous step's {u.name}"
    for nm, what in generated.items():
        if nm in taken:
            raise ctx.err(
                NameConflictError,
                f"the model's {taken[nm]} {nm!r} has the name of a controller variable ({what}); rename it",
                f"key '{where}'",
            )
        syms[nm] = real_symbol(nm)

    def new_name(nm: object, key: str) -> str:
        if not isinstance(nm, str):
            raise ctx.err(SchemaError, "expected an identifier", f"key '{key}'")
        why = check_identifier(nm)
        if why:
            raise ctx.err(NameConflictError, f"name {nm!r} {why}", f"key '{key}'")
        if nm in syms or nm in taken or nm.endswith("_bar"):
            what = taken.get(nm) or generated.get(nm) or ("reserved for targets" if nm.endswith("_bar") else "declared")
            raise ctx.err(NameConflictError, f"name {nm!r} is {what}; choose another name", f"key '{key}'")
        return nm

    gains_raw = t["gains"]
    if not isinstance(gains_raw, dict) or not gains_raw:
        raise ctx.err(SchemaError, "expected a non-empty table of gain = default value", f"key '{where}.gains'")
    gains: list[sp.Symbol] = []
    gdefaults: list[float] = []
    pdefaults = dict(zip(model.parameters, model.parameter_values, strict=True))
    pnames = {p.name: p for p in model.parameters}
    for g, v in gains_raw.items():
        new_name(g, f"{where}.gains.{g}")
        gains.append(real_symbol(g))
        gdefaults.append(_number(v, f"{where}.gains.{g}", pnames, pdefaults, ctx))
    for g in gains:
        syms[g.name] = g
    states_raw = t.get("states", {})
    if not isinstance(states_raw, dict):
        raise ctx.err(SchemaError, "expected a table of state = update expression", f"key '{where}.states'")
    cstates = [real_symbol(new_name(s, f"{where}.states.{s}")) for s in states_raw]
    for s in cstates:
        syms[s.name] = s
    # target names: every state-like name (and, below, every definition) has NAME_bar
    bar_of: dict[sp.Symbol, sp.Symbol] = {}
    for nm in [*state_names, *[s.name for s in cstates], *generated]:
        bar_of[syms[nm]] = real_symbol(f"{nm}_bar")
    for b in bar_of.values():
        syms[b.name] = b
    defs_raw = t.get("definitions", {})
    if not isinstance(defs_raw, dict):
        raise ctx.err(SchemaError, "expected a table of name = expression", f"key '{where}.definitions'")
    hint = (
        "a law may use the section state, NAME_prev, the impact states NAME_1 ..., the flight times tau_1 ..., "
        "the controls' CONTROL_prev, "
        "the controller's states and definitions, NAME_bar targets, the gains and the parameters"
    )

    def parse(text: object, key: str) -> sp.Expr:
        if isinstance(text, bool) or not isinstance(text, str | int | float):
            raise ctx.err(SchemaError, "expected an expression string or a number", f"key '{key}'")
        return parse_expression(
            text if isinstance(text, str) else repr(text),
            syms,
            key=key,
            source=ctx.source,
            model=ctx.model,
            hint=hint,
            functions=LAW_FUNCTIONS,
        ).xreplace(on_guard)

    definitions: dict[sp.Symbol, sp.Expr] = {}
    for d, text in defs_raw.items():
        new_name(d, f"{where}.definitions.{d}")
        later = [
            n
            for n in defs_raw
            if re.search(rf"\b{re.escape(n)}(_bar)?\b", str(text)) and n not in {s.name for s in definitions}
        ]
        if later:
            raise ctx.err(
                SchemaError,
                f"definition {d!r} uses {later[0]!r}, " + ("itself" if later[0] == d else "which is defined below it"),
                f"key '{where}.definitions.{d}'",
            )
        e = parse(text, f"{where}.definitions.{d}").xreplace(definitions)
        sym = real_symbol(d)
        definitions[sym] = e
        syms[d] = sym
        syms[f"{d}_bar"] = real_symbol(f"{d}_bar")
        bar_of[sym] = syms[f"{d}_bar"]
    expand = dict(definitions)
    # a definition's _bar is the definition with every name replaced by its target
    states: dict[sp.Symbol, sp.Expr] = {}
    for s, text in states_raw.items():
        states[real_symbol(s)] = parse(text, f"{where}.states.{s}").xreplace(expand)
    imp_raw = t["impacts"]
    if not isinstance(imp_raw, list) or not all(isinstance(v, dict) for v in imp_raw):
        raise ctx.err(
            SchemaError,
            "expected an array of tables ([[controllers.impacts]]), one per impact",
            f"key '{where}.impacts'",
        )
    if len(imp_raw) != m:
        raise ctx.err(
            SchemaError,
            f"{len(imp_raw)} [[controllers.impacts]] tables for a sequence of {m} impact{'s' if m > 1 else ''} "
            f"({', '.join(seq_raw)}); give one per impact, in order",
            f"key '{where}.impacts'",
        )
    outputs = {u.name: u for u in model.controls} | {
        velocity_name(u.name): real_symbol(velocity_name(u.name)) for u in model.controls
    }
    impacts: list[dict[sp.Symbol, sp.Expr]] = []
    for j, tab in enumerate(imp_raw):
        law: dict[sp.Symbol, sp.Expr] = {}
        for k, text in tab.items():
            key = f"{where}.impacts[{j}].{k}"
            if k not in outputs:
                allowed = ", ".join(outputs) or "nothing (the model has no controls)"
                raise ctx.err(
                    UnknownNameError, f"{k!r} is not a control or a control rate; allowed: {allowed}", f"key '{key}'"
                )
            law[outputs[k]] = parse(text, key).xreplace(expand)
        impacts.append(law)
    if not any(impacts):
        raise ctx.err(SchemaError, "the law sets no control at any impact", f"key '{where}.impacts'")
    target = guess = None
    allowed_t = [*state_names, *[s.name for s in cstates]]
    for kind in ("target", "guess"):
        if kind not in t:
            continue
        tab = t[kind]
        if not isinstance(tab, dict):
            raise ctx.err(SchemaError, "expected a table of state name = value", f"key '{where}.{kind}'")
        vals = {}
        for k, v in tab.items():
            if k not in allowed_t:
                raise ctx.err(
                    UnknownNameError,
                    f"{k!r} is not a section state or a controller state; they are {', '.join(allowed_t)}",
                    f"key '{where}.{kind}.{k}'",
                )
            vals[k] = _number(v, f"{where}.{kind}.{k}", pnames, pdefaults, ctx)
        missing = [s for s in state_names if s not in vals]
        if missing:
            raise ctx.err(
                SchemaError,
                f"missing {', '.join(missing)} (the section state is {', '.join(state_names)})",
                f"key '{where}.{kind}'",
            )
        if kind == "target":
            target = vals
        else:
            guess = vals
    if target is None and guess is None:
        raise ctx.err(SchemaError, "give the target (a fixed point) or a guess to locate one", f"key '{where}'")
    if target is not None and guess is not None:
        raise ctx.err(SchemaError, "give either target or guess, not both", f"key '{where}'")
    conserved = t.get("conserved", [])
    if not isinstance(conserved, list) or not all(isinstance(c, str) and c in CONSERVED for c in conserved):
        raise ctx.err(SchemaError, f"expected a list of {', '.join(CONSERVED)}", f"key '{where}.conserved'")
    return Controller(
        name=name,
        description=description,
        sequence=tuple(seq_raw),
        eliminate=eliminate,
        gains=tuple(gains),
        defaults=tuple(gdefaults),
        target=target,
        guess=guess,
        definitions=definitions,
        states=states,
        impacts=tuple(impacts),
        conserved=tuple(conserved),
        state_names=tuple(state_names),
        bars={b: base for base, b in bar_of.items()} | {bar_of[d]: e for d, e in definitions.items()},
        symbols=syms,
        source=ctx.source,
    )


# ----------------------------------------------------------------- the closed loop


class ClosedLoopFailure(Exception):
    """One closed-loop step cannot be taken (the map's status message)."""


class GuardJump(ClosedLoopFailure):
    """The law moved the guard the state starts on into the state: controls are held over a flight, so the
    guard would have to jump through the state as the flight starts; the step is undefined."""


def _exact(v: float) -> sp.Rational:
    """A float's binary value, exactly."""
    return sp.Rational(float(v))


def _exact_matrix(m: np.ndarray) -> sp.Matrix:
    m2 = np.atleast_2d(np.asarray(m, dtype=float))
    return sp.Matrix(m2.shape[0], m2.shape[1], [_exact(v) for v in m2.ravel()])


def _floats_to_rationals(e: sp.Expr) -> sp.Expr:
    return e.xreplace({f: _exact(float(f)) for f in e.atoms(sp.Float)})


def recognise(c: sp.Expr) -> tuple[sp.Expr, float]:
    """A numeric coefficient as the nearest rational of denominator <= RATIONAL_DENOMINATOR when within
    RATIONAL_TOL (relative), else as a Float; and the change made (relative; 0 for a Float)."""
    v = float(c)
    if v == 0.0:
        return sp.Integer(0), 0.0
    fr = Fraction(v).limit_denominator(RATIONAL_DENOMINATOR)
    change = abs(float(fr) - v) / max(1.0, abs(v))
    if change <= RATIONAL_TOL:
        return sp.Rational(fr.numerator, fr.denominator), change
    return sp.Float(v, 15), 0.0


def _as_floats(f: sp.Expr, gens: Sequence[sp.Symbol]) -> sp.Expr:
    """A factor made monic in z (the first of ``gens``), its coefficients that are not small rationals
    as floats (they came from floats)."""
    lead = sp.Poly(f, gens[0]).LC()
    if lead.free_symbols:  # a leading coefficient in the gains: keep the factor as it is
        out, _, _ = tidy_polynomial(f, gens)
        return out
    out, _, _ = tidy_polynomial(sp.expand(f / lead), gens)
    return out


def tidy_polynomial(expr: sp.Expr, gens: Sequence[sp.Symbol]) -> tuple[sp.Expr, float, bool]:
    """``expr`` (a polynomial in ``gens`` with numeric coefficients) with each coefficient
    :func:`recognise`-d: (the polynomial, the largest relative change, whether every coefficient
    became rational)."""
    poly = sp.Poly(sp.expand(expr), *gens)
    out = sp.Integer(0)
    worst, exact = 0.0, True
    for monom, coeff in poly.terms():
        c, change = recognise(coeff)
        worst = max(worst, change)
        exact = exact and not isinstance(c, sp.Float)
        out += c * sp.prod([g**k for g, k in zip(gens, monom, strict=True)])
    return out, worst, exact


@dataclass
class Linearisation:
    """The closed loop's linearisation at the target.

    Attributes:
        names: the closed-loop state's components.
        jacobian: J(K), exact rationals (the numeric blocks' binary values) and the gain symbols.
        numeric: K -> J(K) as a float array (for grids and cross-checks).
        charpoly: det(zI - J(K)) with its coefficients recognised (:func:`tidy_polynomial`).
        factors: its irreducible factors in z over the rationals, monic (each a polynomial in z and the
            gains; a coefficient that was not recognised enters with its binary value).
        deflated: the factors z - 1 removed for the declared conserved quantities.
        dropped: cyclic coordinates dropped (trivial columns), with their multiplier 1.
        change: the largest relative change made in recognising coefficients.
        exact: every coefficient rational.
        a, b: the open-loop map's Jacobians at the target in the section state (the controls the law
            sets as inputs), for the controllability test.
    """

    names: list[str]
    jacobian: sp.Matrix
    numeric: Any
    charpoly: sp.Expr
    factors: list[sp.Expr]
    deflated: int
    dropped: list[str]
    change: float
    exact: bool
    a: np.ndarray
    b: np.ndarray
    input_names: list[str]


class ClosedLoop:
    """A controller's closed loop on its model's Poincaré map (see the module docstring).

    Args:
        model: the model the controller was declared for.
        controller: the parsed controller.
        parameters: the model's parameter values (default: its defaults).
    """

    def __init__(self, model: ImpactModel, controller: Controller, parameters: Sequence[float] | None = None) -> None:
        from derive.poincare import PoincareMap

        self.model, self.c = model, controller
        self.pm = PoincareMap(model, list(controller.sequence), eliminate=controller.eliminate)
        self.p = np.asarray(model.parameter_values if parameters is None else parameters, dtype=float)
        c, pm = controller, self.pm
        self.n, self.nu, self.m = len(model.coordinates), len(model.controls), len(controller.sequence)
        m = self.m
        sym = c.symbols
        self.x_syms = [sym[nm] for nm in pm.state_names]
        rates = [real_symbol(velocity_name(u.name)) for u in model.controls]
        # the law's outputs, impact by impact: (u, u_dot), zero where not given
        w: list[sp.Expr] = []
        for law in c.impacts:
            w.extend(law.get(u, sp.Integer(0)) for u in model.controls)
            w.extend(law.get(r, sp.Integer(0)) for r in rates)
        self.w_exprs = sp.Matrix(w) if w else sp.zeros(0, 1)
        self.s_syms = list(c.states)
        s_exprs = sp.Matrix(list(c.states.values())) if c.states else sp.zeros(0, 1)
        used: set[sp.Symbol] = set()
        for e in [*w, *c.states.values()]:
            used |= e.free_symbols
        # the targets the law reads, and what their values read (a definition's target is the definition at
        # the target, so the memory it reads is part of the loop's state)
        pending = [s for s in used if s in c.bars]
        bars_used: list[sp.Symbol] = []
        while pending:
            b = pending.pop()
            if b in bars_used:
                continue
            bars_used.append(b)
            more = c.bars[b].free_symbols
            used |= more
            pending.extend(s for s in more if s in c.bars)
        self.prev = [sym[f"{nm}_prev"] for nm in pm.state_names]
        self.use_prev = any(s in used for s in self.prev)
        # u_prev: the controls whose position the law sets (they place the guard in the next flight) or reads
        self.uprev_idx = [
            i
            for i, u in enumerate(model.controls)
            if any(law.get(u, sp.Integer(0)) != 0 for law in c.impacts) or sym[f"{u.name}_prev"] in used
        ]
        self.uprev = [sym[f"{model.controls[i].name}_prev"] for i in self.uprev_idx]
        self.use_uprev = bool(self.uprev_idx)
        zsyms = [*model.coordinates, *model.velocities]
        self.rec = {j: [sym[f"{s.name}_{j}"] for s in zsyms] for j in range(1, m + 1)}
        self.use_rec = [j for j in range(1, m + 1) if any(s in used for s in self.rec[j])]
        self.tau = {j: sym[f"tau_{j}"] for j in range(1, m + 1)}
        self.use_tau = [j for j in range(1, m + 1) if self.tau[j] in used]
        # the closed-loop state X
        self.names: list[str] = list(pm.state_names)
        inputs: list[sp.Symbol] = list(self.x_syms)
        if self.use_prev:
            self.names += [s.name for s in self.prev]
            inputs += self.prev
        if self.use_uprev:
            self.names += [s.name for s in self.uprev]
            inputs += self.uprev
        for j in self.use_rec:
            self.names += [s.name for s in self.rec[j]]
            inputs += self.rec[j]
        for j in self.use_tau:
            self.names.append(self.tau[j].name)
            inputs.append(self.tau[j])
        self.names += [s.name for s in self.s_syms]
        inputs += self.s_syms
        self.inputs = inputs
        self.bar_syms = [b for b in c.bars if b in bars_used]  # (declaration order)
        self.params = list(model.parameters)
        args = [*inputs, *self.bar_syms, *c.gains, *self.params]
        unknown = sorted(s.name for s in used - set(args))
        if unknown:
            raise ControllerError(
                f"the law reads {', '.join(unknown)}, which the closed loop does not provide",
                model=model.name,
                part=f"controllers '{c.name}'",
                source=c.source,
            )
        from derive.poincare import numeric_function

        self._f = numeric_function(args, sp.Matrix.vstack(self.w_exprs, s_exprs))
        self._bars = numeric_function(
            [*inputs, *self.bar_syms, *self.params],
            sp.Matrix([c.bars[b] for b in self.bar_syms]) if self.bar_syms else sp.zeros(0, 1),
        )
        self.law_jacobian = self.w_exprs.jacobian(inputs) if w else sp.zeros(0, len(inputs))
        self.state_jacobian = s_exprs.jacobian(inputs) if c.states else sp.zeros(0, len(inputs))
        self.dim = len(self.names)
        self.d = pm.dim
        self.target = self._target()

    # ------------------------------------------------------------- evaluation
    def bar_values(self, xbar: np.ndarray) -> np.ndarray:
        """The targets NAME_bar at the closed-loop target state ``xbar`` (a definition's target may read the
        targets of the definitions above it: evaluated until they no longer change)."""
        vals = np.zeros(len(self.bar_syms))
        for _ in range(len(self.bar_syms) + 1):
            new = np.asarray(self._bars(*xbar, *vals, *self.p), dtype=float).reshape(-1)
            if np.array_equal(new, vals):
                break
            vals = new
        return vals

    def law(
        self, X: np.ndarray, bars: np.ndarray, gains: Sequence[float]
    ) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
        """The controls of each impact and the controller states' next values at X."""
        v = np.asarray(self._f(*X, *bars, *gains, *self.p), dtype=float).reshape(-1)
        nu = self.nu
        w = [(v[2 * nu * j : 2 * nu * j + nu], v[2 * nu * j + nu : 2 * nu * (j + 1)]) for j in range(self.m)]
        return w, v[2 * nu * self.m :]

    def _split(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = X[: self.d]
        k = self.d + (self.d if self.use_prev else 0)
        up = np.zeros(self.nu)
        up[self.uprev_idx] = X[k : k + len(self.uprev_idx)]
        return x, up

    def step(
        self, X: np.ndarray, gains: Sequence[float], bars: np.ndarray | None = None, jacobian: bool = False
    ) -> tuple[np.ndarray, Any]:
        """One closed-loop step X[k] -> X[k+1] (and the map's result).

        Raises:
            ClosedLoopFailure: the map's status is not OK (its message).
        """
        X = np.asarray(X, dtype=float).reshape(-1)
        bars = self.bar_values(self.target) if bars is None else bars
        w, s_next = self.law(X, bars, gains)
        x, up = self._split(X)
        if not all(np.all(np.isfinite(np.concatenate(wj))) for wj in w) or not np.all(np.isfinite(s_next)):
            raise ClosedLoopFailure("the law's value is not finite")
        res = self.pm(x, up, w, self.p, jacobian=jacobian)
        if res.status != 0 or res.x is None:
            start = self.pm.section.guard if self.pm.section is not None else ""
            moved = (
                [
                    u.name
                    for i, u in enumerate(self.model.controls)
                    if w[0][0][i] != up[i] and self.model.guard(start).dh_du[i] != 0
                ]
                if start
                else []
            )
            if moved and not res.guards and "beyond guard" in res.message:
                raise GuardJump(
                    f"the law moves guard '{start}' ({', '.join(moved)}) into the state as the flight starts (controls "
                    "are held over a flight, so the guard would jump through the state): the step is undefined"
                )
            raise ClosedLoopFailure(res.message or f"status {res.status}")
        parts = [res.x]
        if self.use_prev:
            parts.append(x)
        if self.use_uprev:
            parts.append(w[-1][0][self.uprev_idx])
        for j in self.use_rec:
            parts.append(res.impact_states[j - 1])
        parts.append(np.array([res.times[j - 1] for j in self.use_tau]))
        parts.append(s_next)
        return np.concatenate(parts), res

    def _target(self) -> np.ndarray:
        """The closed-loop target X_bar: the section state given (or located from the guess on the
        uncontrolled map), its memory filled in by running the loop there, checked to be fixed."""
        c, d = self.c, self.pm.dim
        names = list(self.pm.state_names)
        if c.target is not None:
            x = np.array([c.target[nm] for nm in names])
        else:
            assert c.guess is not None
            x = self._locate(np.array([c.guess[nm] for nm in names]))
        given = c.target or c.guess or {}
        X = np.concatenate([x, x if self.use_prev else [], np.zeros(len(self.uprev_idx))])
        X = np.concatenate(
            [
                X,
                np.zeros(2 * self.n * len(self.use_rec) + len(self.use_tau)),
                [given.get(s.name, 0.0) for s in self.s_syms],
            ]
        )
        gains = list(c.defaults)
        for _ in range(4):  # fill the memory (impact states, u_prev) in: they follow from x and the law
            try:
                nxt, _ = self.step(X, gains, self.bar_values(X))
            except ClosedLoopFailure as exc:
                raise ControllerError(
                    f"the closed loop cannot step from its target: {exc}",
                    model=self.model.name,
                    part=f"controllers '{c.name}'",
                    source=c.source,
                ) from None
            X = np.concatenate([x, nxt[d:]]) if self.dim > d else x.copy()
            if self.use_prev:
                X[d : 2 * d] = x
            X[self.dim - len(self.s_syms) :] = [given.get(s.name, 0.0) for s in self.s_syms]
        bars = self.bar_values(X)
        nxt, _ = self.step(X, gains, bars)
        # the linearisation treats the target's controls as fixed: they must not depend on the gains
        w0, s0 = self.law(X, bars, gains)
        w1, s1 = self.law(X, bars, [1.37 * g + 0.11 for g in gains])
        moved = float(
            np.max(
                np.abs(
                    np.concatenate([*(np.concatenate(w) for w in w0), s0])
                    - np.concatenate([*(np.concatenate(w) for w in w1), s1])
                ),
                initial=0.0,
            )
        )
        if moved > 1e-9 * (
            1.0 + float(np.max(np.abs(np.concatenate([*(np.concatenate(w) for w in w0), s0])), initial=0.0))
        ):
            raise ControllerError(
                "the law's controls at the target depend on the gains; write it in deviations from the target "
                "(NAME - NAME_bar), so that the target is a fixed point for every gain",
                model=self.model.name,
                part=f"controllers '{c.name}'",
                source=c.source,
            )
        err = float(np.max(np.abs(nxt - X))) / (1.0 + float(np.max(np.abs(X))))
        if not err <= TARGET_TOL:
            worst = self.names[int(np.argmax(np.abs(nxt - X)))]
            raise ControllerError(
                f"the target is not a fixed point of the closed loop at the default gains: one step moves it by "
                f"{err:.2e} (relative; most in {worst}). Give the fixed point's state, or a guess to locate it",
                model=self.model.name,
                part=f"controllers '{c.name}'",
                source=c.source,
            )
        return X

    def _locate(self, guess: np.ndarray) -> np.ndarray:
        """The uncontrolled map's fixed point near ``guess`` (derive.orbits.find_periodic_orbit)."""
        from derive.orbits import MapFailure, NoFixedPointError, find_periodic_orbit

        zero = np.zeros(self.nu)
        ctrl = [(zero, zero)] * self.m

        def step(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            res = self.pm(x, zero, ctrl, self.p, jacobian=True)
            if res.status != 0 or res.x is None or res.jac_x is None:
                raise MapFailure(res.message or f"status {res.status}")
            return res.x, res.jac_x

        try:
            orbit = find_periodic_orbit(step, guess)
        except (NoFixedPointError, MapFailure) as exc:
            raise ControllerError(
                f"no fixed point of the uncontrolled map near the guess: {exc}",
                model=self.model.name,
                part=f"controllers '{self.c.name}'",
                source=self.c.source,
            ) from None
        return np.asarray(orbit.points[0], dtype=float)

    # ------------------------------------------------------------- linearisation
    def numeric_jacobian(self, gains: Sequence[float], h: float = 1e-6) -> tuple[np.ndarray, list[str]]:
        """Central differences of :meth:`step` at the target (values only): the cross-check of J, and the
        components differenced on one side only (where the other side is outside the map's domain, a guard
        moved into the state; their error is O(h), not O(h^2))."""
        bars = self.bar_values(self.target)
        f0, _ = self.step(self.target, gains, bars)
        cols = []
        one_sided = []
        for i in range(self.dim):
            e = np.zeros(self.dim)
            e[i] = h * (1.0 + abs(self.target[i]))
            sides: list[np.ndarray | None] = []
            for sgn in (1.0, -1.0):
                try:
                    sides.append(self.step(self.target + sgn * e, gains, bars)[0])
                except ClosedLoopFailure:
                    sides.append(None)
            a, b = sides
            if a is not None and b is not None:
                cols.append((a - b) / (2 * e[i]))
            elif a is not None:
                cols.append((a - f0) / e[i])
                one_sided.append(self.names[i])
            elif b is not None:
                cols.append((f0 - b) / e[i])
                one_sided.append(self.names[i])
            else:
                raise ClosedLoopFailure(
                    f"the closed loop is not defined on either side of the target in {self.names[i]}"
                )
        return np.column_stack(cols), one_sided

    def _check_differentiable(self, at: dict[sp.Symbol, sp.Expr]) -> None:
        """Refuse a law that has a kink at the target (issue 33 §2): sign, abs and Heaviside of an
        argument that is 0 there, min or max of arguments that tie there, a fractional power of a base
        that is 0 there.  The symbolic derivative would silently read 0 (d sign/dx) or overflow."""
        c = self.c
        for law in self.w_exprs:
            for node in sp.preorder_traversal(law):
                kink = None
                if isinstance(node, sp.sign | sp.Abs | sp.Heaviside):
                    arg = node.args[0]
                    kink = arg if _zero_at(arg, at, c.gains) else None
                elif isinstance(node, sp.Max | sp.Min):
                    vals = [v for v in (_value_at(a, at, c.gains) for a in node.args) if v is not None]
                    best = (max(vals) if isinstance(node, sp.Max) else min(vals)) if vals else 0.0
                    if sum(1 for v in vals if abs(v - best) <= 1e-12 * (1 + abs(best))) > 1:
                        kink = node
                elif isinstance(node, sp.Pow) and not node.exp.is_Integer and _zero_at(node.base, at, c.gains):
                    kink = node.base
                if kink is not None:
                    raise ControllerError(
                        f"the law is not differentiable at the target: {shorten(node)} has its kink there "
                        f"({shorten(kink)} = 0 at the target); a linearisation there would be wrong (use a smooth "
                        "law, or a target away from the kink)",
                        model=self.model.name,
                        part=f"controllers '{c.name}'",
                        source=c.source,
                    )

    def linearise(self) -> Linearisation:
        """J(K) at the target, symbolic in the gains, and its characteristic polynomial."""
        c, d, nu, m, n = self.c, self.d, self.nu, self.m, self.n
        X = self.target
        bars = self.bar_values(X)
        w, _ = self.law(X, bars, c.defaults)
        x, up = self._split(X)
        res = self.pm(x, up, w, self.p, jacobian=True)
        if res.status != 0 or res.jac_x is None or res.jac_u_prev is None:
            raise ControllerError(
                f"the map has no Jacobian at the target: {res.message}",
                model=self.model.name,
                part=f"controllers '{c.name}'",
            )
        dim = self.dim
        # numeric blocks: X_next = N0 dX + N1 dw
        n0 = np.zeros((dim, dim))
        n1 = np.zeros((dim, 2 * nu * m))
        rows = 0
        k_uprev = d + (d if self.use_prev else 0)

        def map_rows(jx: np.ndarray, jup: np.ndarray, jws: list[np.ndarray], r0: int) -> None:
            k = jx.shape[0]
            n0[r0 : r0 + k, :d] = jx
            if self.use_uprev:
                n0[r0 : r0 + k, k_uprev : k_uprev + len(self.uprev_idx)] = jup[:, self.uprev_idx]
            for j, jw in enumerate(jws):
                n1[r0 : r0 + k, 2 * nu * j : 2 * nu * (j + 1)] = jw

        map_rows(res.jac_x, res.jac_u_prev, res.jac_controls, 0)
        rows = d
        if self.use_prev:
            n0[rows : rows + d, :d] = np.eye(d)
            rows += d
        if self.use_uprev:
            for r, i in enumerate(self.uprev_idx):
                n1[rows + r, 2 * nu * (m - 1) + i] = 1.0
            rows += len(self.uprev_idx)
        for j in self.use_rec:
            zx, zup, zws = res.jac_impacts[j - 1]
            map_rows(zx, zup, zws, rows)
            rows += 2 * n
        for j in self.use_tau:
            if len(res.jac_times) < j:
                raise ControllerError(
                    f"the law reads tau_{j}, but the flight to impact {j} has no time gradient (a closed-form flight "
                    "whose forces read the controls)",
                    model=self.model.name,
                    part=f"controllers '{c.name}'",
                    source=c.source,
                )
            tx, tup, tws = res.jac_times[j - 1]
            map_rows(tx[None, :], tup[None, :], [tw[None, :] for tw in tws], rows)
            rows += 1
        at = dict(zip(self.inputs, map(sp.Float, X), strict=True))
        at |= dict(zip(self.bar_syms, map(sp.Float, bars), strict=True))
        at |= dict(zip(self.params, map(sp.Float, self.p), strict=True))

        def at_target(mat: sp.Matrix) -> sp.Matrix:
            out = mat.xreplace(at).applyfunc(lambda e: e.xreplace({a: 0 for a in e.atoms(sp.DiracDelta)}))
            return out.applyfunc(lambda e: _floats_to_rationals(sp.expand(sp.N(e, 17))))

        self._check_differentiable(at)
        lw = at_target(self.law_jacobian)
        ls = at_target(self.state_jacobian)
        for e in (*lw, *ls):
            if e.free_symbols - set(c.gains):
                continue
            v = complex(e.subs({g: 1 for g in c.gains}))
            if not (math.isfinite(v.real) and math.isfinite(v.imag) and v.imag == 0):
                raise ControllerError(
                    f"the law's derivative at the target is not a finite real number ({shorten(e)}): the law is "
                    "not differentiable there, so it has no linearisation",
                    model=self.model.name,
                    part=f"controllers '{c.name}'",
                    source=c.source,
                )
        jac = _exact_matrix(n0) + _exact_matrix(n1) * lw
        if self.s_syms:
            jac[dim - len(self.s_syms) :, :] = jac[dim - len(self.s_syms) :, :] + ls
        jac = jac.applyfunc(sp.expand)
        bad = [e for e in jac if e.free_symbols - set(c.gains)]
        if bad:
            raise ControllerError(
                f"the linearisation still reads {sorted(s.name for s in bad[0].free_symbols - set(c.gains))}",
                model=self.model.name,
            )
        names = list(self.names)
        # cyclic coordinates the law does not read: a trivial column (the unit vector) is split off
        from derive.orbits import cyclic_coordinates

        dropped = []
        for cy in cyclic_coordinates(self.model):
            if cy not in names[:d]:
                continue
            i = names.index(cy)
            col = jac[:, i]
            if all(e.free_symbols == set() for e in col) and np.allclose(
                np.array(col, dtype=float).ravel(), np.eye(len(names))[i], atol=1e-12
            ):
                jac.row_del(i)
                jac.col_del(i)
                names.pop(i)
                dropped.append(cy)
        z = sp.Symbol("z")
        gens = [z, *c.gains]
        cp_raw = jac.charpoly(z).as_expr() if jac.rows else sp.Integer(1)
        cp, change, exact = tidy_polynomial(cp_raw, gens)
        # factored over the rationals: coefficients that are not recognised enter with their binary values
        # (SymPy does not factor over floating-point coefficients) and leave as floats again
        factors: list[sp.Expr] = []
        for f, mult in sp.factor_list(_floats_to_rationals(cp), z)[1]:
            factors.extend([sp.expand(f / sp.Poly(f, z).LC()) if not sp.Poly(f, z).LC().free_symbols else f] * mult)
        deflated = 0
        for q in c.conserved:
            for i, f in enumerate(factors):
                if sp.Poly(f, z).degree() == 1 and sp.expand(f - (z - 1)) == 0:
                    factors.pop(i)
                    deflated += 1
                    break
            else:
                # no exact factor z - 1: divide it out where the remainder is at rounding level
                full = sp.prod(factors)
                quo, rem = sp.div(sp.Poly(full, z), sp.Poly(z - 1, z))
                rem_c = [abs(complex(v)) for v in sp.Poly(rem.as_expr(), *gens).coeffs()] if rem.as_expr() != 0 else []
                scale = max([abs(complex(v)) for v in sp.Poly(full, *gens).coeffs()] + [1.0])
                if any(r > 1e-9 * scale for r in rem_c):
                    raise ControllerError(
                        f"conserved = [{q!r}] is declared, but z = 1 is not a closed-loop multiplier for every gain "
                        "(the law changes it, or the quantity is not conserved)",
                        model=self.model.name,
                        part=f"controllers '{c.name}'",
                        source=c.source,
                    )
                factors = [_floats_to_rationals(_as_floats(quo.as_expr(), gens))]
                deflated += 1
        numeric = sp.lambdify(list(c.gains), jac, "numpy")
        # open loop: the section map's Jacobian and its inputs (the controls the law sets)
        inputs = []
        cols = []
        rates = [velocity_name(u.name) for u in self.model.controls]
        for j, law in enumerate(c.impacts):
            for k, u in enumerate([*[u.name for u in self.model.controls], *rates]):
                if any(s.name == u for s in law):
                    inputs.append(f"{u} at impact {j + 1}")
                    cols.append(res.jac_controls[j][:, k])
        b = np.column_stack(cols) if cols else np.zeros((d, 0))
        return Linearisation(names, jac, numeric, cp, factors, deflated, dropped, change, exact, res.jac_x, b, inputs)


# ----------------------------------------------------------------- analysis


@dataclass
class ControllerAnalysis:
    """What ``impactgen stability MODEL --controller NAME`` reports.

    Attributes:
        loop: the closed loop.
        lin: its linearisation at the target.
        conditions: the Jury conditions of every factor (strict inequalities in the gains).
        region: their conjunction; ``simple``: after :func:`derive.stability.simplify_region`.
        intervals: per gain, the intervals where the region holds with the other gains at their defaults.
        rank: the controllability rank of the open-loop (A, B) at the target, of ``loop.d``;
            ``singular``: the singular values of [B, AB, ...].
        stable_at_defaults: the region holds at the default gains.
        radius_at_defaults: the spectral radius of J there (the deflated multipliers left out).
    """

    loop: ClosedLoop
    lin: Linearisation
    conditions: list[sp.Basic]
    region: sp.Basic
    simple: sp.Basic
    intervals: dict[str, list[tuple[float, float]]]
    rank: int
    singular: np.ndarray
    stable_at_defaults: bool
    radius_at_defaults: float


#: Intervals of a gain are sought in [-GAIN_RANGE, GAIN_RANGE].
GAIN_RANGE = 1e6


#: Seconds allowed for the symbolic part of one controller's analysis (the characteristic polynomial in the
#: gains, its factors and the Jury conditions); an overrun is a BudgetExceededError naming the controller.
ANALYSIS_SECONDS = 120.0


def _value_at(e: sp.Expr, at: dict[sp.Symbol, sp.Expr], gains: Sequence[sp.Symbol]) -> float | None:
    """``e`` at the target with the gains at 1 (a kink's position does not depend on a gain's value in
    the laws of this kind), or None where it is not a finite real number."""
    try:
        v = complex(sp.N(e.xreplace(at).xreplace({g: 1 for g in gains})))
    except (TypeError, ValueError):
        return None
    return v.real if math.isfinite(v.real) and v.imag == 0 else None


def _zero_at(e: sp.Expr, at: dict[sp.Symbol, sp.Expr], gains: Sequence[sp.Symbol]) -> bool:
    v = _value_at(e, at, gains)
    return v is not None and abs(v) <= 1e-12


def analyse(loop: ClosedLoop) -> ControllerAnalysis:
    """The region in the gains, the per-gain intervals and the controllability of a closed loop.

    Raises:
        ModelError: a BudgetExceededError after :data:`ANALYSIS_SECONDS` (too many gains or too large a
            closed-loop state for SymPy), or a DerivationError naming an unexpected failure.
    """
    from derive.budget import boundary, derivation_error, step_error

    part = f"controllers '{loop.c.name}'"
    with boundary(
        lambda exc: derivation_error(
            "the controller analysis", exc, model=loop.model.name, part=part, source=loop.c.source
        ),
        seconds=ANALYSIS_SECONDS,
        overrun=lambda sec: step_error(
            sec,
            model=loop.model.name,
            part=part,
            what=f"the closed loop's region in {len(loop.c.gains)} gains ({loop.dim} states)",
            source=loop.c.source,
        ),
    ):
        return _analyse(loop)


def _analyse(loop: ClosedLoop) -> ControllerAnalysis:
    from derive.stability import gain_intervals, jury_conditions, simplify_region, spectral_radius

    lin = loop.linearise()
    z = sp.Symbol("z")
    gains = list(loop.c.gains)
    conds: list[sp.Basic] = []
    for f in lin.factors:
        poly = sp.Poly(f, z)
        if poly.degree() == 0:
            continue
        for rel in jury_conditions(poly):
            rel = _drop_residue(rel, gains)
            if rel is sp.true:
                continue
            conds.append(rel)
    region = sp.And(*conds) if conds else sp.true
    try:
        simple = simplify_region(region, gains) if region not in (sp.true, sp.false) else region
    except (ValueError, TypeError, sp.PolynomialError):  # the LPs or the factoring gave up: keep the conditions
        simple = region
    intervals: dict[str, list[tuple[float, float]]] = {}
    for g in gains:
        others = {o: _exact(v) for o, v in zip(gains, loop.c.defaults, strict=True) if o != g}
        cond = region.xreplace(others) if isinstance(region, sp.Basic) else region
        if cond is sp.true:
            intervals[g.name] = [(-GAIN_RANGE, GAIN_RANGE)]
            continue
        if cond is sp.false:
            intervals[g.name] = []
            continue
        rels = [r for r in (cond.args if isinstance(cond, sp.And) else [cond]) if r is not sp.true]
        intervals[g.name] = gain_intervals(sp.And(*rels), g, upper=GAIN_RANGE, lower=-GAIN_RANGE)
    # controllability of the open loop on the section state
    a, b = lin.a, lin.b
    blocks = [b]
    for _ in range(a.shape[0] - 1):
        blocks.append(a @ blocks[-1])
    ctrb = np.hstack(blocks) if b.size else np.zeros((a.shape[0], 0))
    sv = np.linalg.svd(ctrb, compute_uv=False) if ctrb.size else np.zeros(0)
    rank = int(np.sum(sv > 1e-9 * max(1.0, float(sv[0]) if sv.size else 1.0)))
    jd = np.asarray(lin.numeric(*loop.c.defaults), dtype=float)
    rho = spectral_radius(jd, lin.deflated)
    f_region = sp.lambdify(gains, region, "numpy")
    return ControllerAnalysis(
        loop, lin, conds, region, simple, intervals, rank, sv, bool(f_region(*loop.c.defaults)), rho
    )


#: Terms of a Jury condition below this fraction of its largest coefficient are the rounding of numerical
#: Jacobians (a cancellation that is exact in the model, such as p(1) of a law that cannot move z = 1) and
#: are dropped; the eigenvalue grid, which uses J itself, cross-checks the result.
RESIDUE = 1e-9


def _drop_residue(rel: sp.Basic, gains: Sequence[sp.Symbol]) -> sp.Basic:
    if not isinstance(rel, sp.StrictGreaterThan | sp.StrictLessThan) or not gains:
        return rel
    form = sp.expand(rel.lhs - rel.rhs)
    if not form.free_symbols <= set(gains) or not form.is_polynomial(*gains):
        return rel
    poly = sp.Poly(form, *gains)
    big = max((abs(float(c)) for c in poly.coeffs()), default=0.0)
    small = [m for m, c in poly.terms() if abs(float(c)) < RESIDUE * big]
    if not small:
        return rel
    kept = sum(
        (c * sp.prod([g**k for g, k in zip(gains, m, strict=True)]) for m, c in poly.terms() if m not in small),
        sp.Integer(0),
    )
    return sp.Gt(kept, 0) if isinstance(rel, sp.StrictGreaterThan) else sp.Lt(kept, 0)


def grid_check(an: ControllerAnalysis, points: int = 41) -> tuple[int, int, list[np.ndarray]]:
    """Eigenvalue moduli of the numeric J on a grid of the gains against the region:
    (points checked, disagreements, the grid).  Points within 1e-6 of radius 1 are skipped."""
    grids = []
    per = points if len(an.loop.c.gains) <= 2 else max(5, round(points ** (2 / len(an.loop.c.gains))))
    for g, dflt in zip(an.loop.c.gains, an.loop.c.defaults, strict=True):
        ends = [e for iv in an.intervals.get(g.name, []) for e in iv if abs(e) < GAIN_RANGE]
        lo, hi = min([0.0, dflt, *ends]), max([0.0, dflt, *ends])
        pad = 0.25 * (hi - lo) + 0.1 * max(1.0, abs(dflt))
        grids.append(np.linspace(lo - pad, hi + pad, per))
    from derive.stability import check_region

    checked, bad = check_region(an.lin.jacobian, an.region, list(an.loop.c.gains), grids, deflated=an.lin.deflated)
    return checked, bad, grids


def energy_of(loop: ClosedLoop) -> tuple[Any, Any]:
    """The model's energy as a function of the section state (and its gradient), at the target's u_prev."""
    from derive.orbits import section_energy

    _, up = loop._split(loop.target)
    return section_energy(loop.model, loop.pm, loop.p, up)


def run(loop: ClosedLoop, gains: Sequence[float], perturbation: float = 1e-3, steps: int = 600, seed: int = 0) -> str:
    """The exact closed loop from a perturbed target: "converges" (the deviation falls by 1e4),
    "diverges" (it grows by 1e3, or a step fails), "undefined" (the law moves the guard the state
    starts on through the state, :class:`GuardJump`), or "undecided" after ``steps`` steps.

    The perturbation is random in the section state, of relative size ``perturbation``; with a
    declared conserved energy it is projected back onto the target's energy level.
    """
    rng = np.random.default_rng(seed)
    X0 = loop.target.copy()
    d = loop.d
    x = X0[:d] + perturbation * (1.0 + np.abs(X0[:d])) * rng.normal(size=d)
    if loop.c.conserved:
        value, grad = energy_of(loop)
        e0 = value(X0[:d])
        for _ in range(5):  # Newton along the gradient onto the level
            g = grad(x)
            x = x - (value(x) - e0) * g / float(g @ g)
    X = X0.copy()
    X[:d] = x
    if loop.use_prev:
        X[d : 2 * d] = x
    bars = loop.bar_values(loop.target)
    dev0 = float(np.max(np.abs(X[:d] - X0[:d])))
    for _ in range(steps):
        try:
            X, _ = loop.step(X, gains, bars)
        except GuardJump:
            return "undefined"
        except ClosedLoopFailure:
            return "diverges"
        dev = float(np.max(np.abs(X[:d] - X0[:d])))
        if not np.isfinite(dev) or dev > 1e3 * dev0:
            return "diverges"
        if dev < 1e-4 * dev0:
            return "converges"
    return "undecided"

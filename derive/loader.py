"""TOML model files -> :class:`derive.ImpactModel`.

The file format (documented in README.md, "Model files")::

    name = "bouncing_disk"                 # required, identifier
    description = "..."                    # optional
    coordinates = ["x", "y", "theta"]      # required, non-empty
    controls = ["u", "v"]                  # optional guard controls u(t)
    lagrangian = "m/2*(x_dot**2 + y_dot**2) + I/2*theta_dot**2 - m*g*y"

    [parameters]                           # optional; name = default, in vector order
    m = 1.0

    [[guards]]                             # required, at least one
    name = "table"
    h = "x*sin(u) - y*cos(u) + R + v"      # impact when h reaches 0 from h < 0; guards,
                                           # constraint forms and forces may use the time t

    law = "energy"                         # optional: "energy" (default) or "newton"
    restitution = 0.8                      # with law = "newton": e in [0, 1]

    [[guards.constraints]]                 # optional constraint 1-forms on the guard
    x = "cos(u)"                           # coefficient of dx (string or number)

    [[symmetries]]                         # optional
    name = "rotation"
    generator = { theta = "1" }            # components of xi_Q (string or number)

    dissipation = "c/2*theta_dot**2"       # optional Rayleigh function R = 1/2 q_dot^T D(q) q_dot

    [forces]                               # optional generalised forces in flight (issue 16 §1):
    x = "-k*x_dot*abs(x_dot)"              # coordinate = Q_a(q, q_dot, controls, t, parameters)

    period = "2*pi/omega"                  # optional (issue 16 §2): the period of the time
                                           # dependence; the Poincaré maps then carry the phase

    [[controllers]]                        # optional feedback laws on a Poincaré map (issue 18,
    name = "pi"                            # derive.control): gains, a target, and the controls
    gains = { k = 0.5 }                    # of each impact of the sequence as expressions

    [domain]                               # optional: where validation samples q
    r = [0.5, 2.0]                         # (default [-1.5, 1.5] for every coordinate)

    [definitions]                          # optional named intermediate expressions, in order:
    x1 = "l*sin(q1)"                       # each may use q, q_dot, u, parameters and the
    vx1 = "l*cos(q1)*q1_dot"               # definitions above it; usable in the Lagrangian,
                                           # guards, constraint forms and generators, where
                                           # they are expanded (the expansion must use only
                                           # the names allowed there)

Strings are parsed only by :func:`derive.expr.parse_expression` (a
whitelist over Python's ``ast``); nothing in the file is executed.  Unknown
keys are rejected, so a typo never silently drops part of a model.

:func:`from_dict` (and so :func:`load` and :func:`loads`) is a boundary of
``derive``: every failure is a :class:`derive.errors.ModelError`; an unexpected
exception becomes a :class:`derive.errors.DerivationError` naming the key being
read.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import sympy as sp

from derive import surfaces as surfaces_mod
from derive.budget import boundary, derivation_error
from derive.errors import GuardError, ModelError, NameConflictError, SchemaError, UnknownNameError
from derive.expr import check_identifier, parse_expression, real_symbol
from derive.model import (
    DISSIPATION_HINT,
    FORCE_HINT,
    FORM_HINT,
    GUARD_HINT,
    IMPACT_HINT,
    LAGRANGIAN_HINT,
    POSITION_MAP_HINT,
    TIME,
    ExtendedImpact,
    FileContext,
    Guard,
    ImpactModel,
    Symmetry,
    check_names,
    velocity_name,
)
from derive.schema import (
    builtin_path,
    builtin_text,
    check_keys,
    parse_toml,
    read_model_data,
)

TOP_KEYS = {
    "name": True,
    "description": False,
    "coordinates": True,
    "controls": False,
    "lagrangian": True,
    "parameters": False,
    "guards": True,
    "symmetries": False,
    "domain": False,
    "definitions": False,
    "forces": False,
    "dissipation": False,
    "period": False,
    "controllers": False,
    "surfaces": False,
}
#: ``[definitions]``: at most this many named intermediate expressions, of at most this many
#: characters in all (each string is also bound by the parser's own limits, derive.expr).
MAX_DEFINITIONS = 500
MAX_DEFINITION_CHARS = 200_000
GUARD_KEYS = {
    "name": True,
    "h": False,
    "contact": False,
    "constraints": False,
    "law": False,
    "restitution": False,
    "position_map": False,
    "impact": False,
    "when": False,
}
IMPACT_KEYS = {"coordinates": True, "lagrangian": True, "contact": True}
SURFACE_KEYS = {"name": True, "x": False, "y": True, "domain": False, "parameter": False}
CONTACT_KEYS = {"surface": True, "centre": True, "radius": False, "rolling": False}
#: A graph surface's curvature is checked on this interval of its parameter unless ``domain`` is given.
GRAPH_CHECK_DOMAIN = (-10.0, 10.0)
SYMMETRY_KEYS = {"name": True, "generator": True}


def load_builtin(name: str) -> ImpactModel:
    """Load a built-in model by name."""
    return loads(builtin_text(name), source=builtin_path(name))


def load(spec: str | Path, *, fresh: bool = False) -> ImpactModel:
    """Load a model given a built-in name or a path to a TOML file.

    The same content loads as the same model, its derivation kept (:data:`LOADED_MODELS`);
    ``fresh=True`` builds a new model (and a new derivation) all the same."""
    data, source = read_model_data(spec)
    return from_dict(data, source=source, fresh=fresh)


def loads(text: str, source: str | None = None) -> ImpactModel:
    """Load a model from TOML text."""
    return from_dict(parse_toml(text, source), source=source)


def _str_list(value: object, key: str, ctx: FileContext) -> list[str]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ctx.err(SchemaError, "expected a list of strings", f"key '{key}'")
    return list(value)


def _table_list(value: object, key: str, ctx: FileContext) -> list[dict[str, Any]]:
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ctx.err(SchemaError, f"expected an array of tables ([[{key}]])", f"key '{key}'")
    return list(value)


class _Definitions:
    """The ``[definitions]`` table: named expressions, parsed in file order (each may use the declared
    names and the definitions above it) and expanded where they are used."""

    def __init__(
        self,
        table: object,
        declared: Mapping[str, sp.Symbol],
        ctx: FileContext,
        source: str | None,
        where_: list[str],
    ) -> None:
        if not isinstance(table, dict):
            raise ctx.err(SchemaError, "expected a table of name = expression string", "key 'definitions'")
        if len(table) > MAX_DEFINITIONS:
            raise ctx.err(
                SchemaError, f"{len(table)} definitions; at most {MAX_DEFINITIONS} are allowed", "key 'definitions'"
            )
        chars = sum(len(v) for v in table.values() if isinstance(v, str))
        if chars > MAX_DEFINITION_CHARS:
            raise ctx.err(
                SchemaError,
                f"the definitions hold {chars:,} characters; at most {MAX_DEFINITION_CHARS:,} are allowed",
                "key 'definitions'",
            )
        self.ctx = ctx
        self.symbols: dict[str, sp.Symbol] = {}  # name -> its placeholder symbol
        self.values: dict[sp.Symbol, sp.Expr] = {}  # placeholder -> expansion (in declared names only)
        names = list(table)
        for i, name in enumerate(names):
            key = f"key 'definitions.{name}'"
            where_.append(key)
            why = check_identifier(name)
            if why:
                raise ctx.err(NameConflictError, f"definition name {name!r} {why}", key)
            if name in declared or name.endswith("_dot"):
                what = "a declared name or velocity" if name in declared else "reserved for velocities"
                raise ctx.err(NameConflictError, f"definition name {name!r} is {what}; choose another name", key)
            value = table[name]
            if isinstance(value, bool) or not isinstance(value, str | int | float):
                raise ctx.err(SchemaError, "expected an expression string or a number", key)
            text = value if isinstance(value, str) else repr(value)
            later = [n for n in names[i:] if re.search(rf"\b{re.escape(n)}\b", text)]
            if later:
                raise ctx.err(
                    SchemaError,
                    f"definition {name!r} uses {later[0]!r}, "
                    + ("itself" if later[0] == name else "which is defined below it")
                    + "; a definition may use only the definitions above it",
                    key,
                )
            parsed = parse_expression(
                text,
                {**declared, **self.symbols},
                key=f"definitions.{name}",
                source=source,
                model=ctx.model,
                hint="a definition may use coordinates, velocities, controls, parameters and the definitions above it",
            )
            placeholder = real_symbol(name)
            self.symbols[name] = placeholder
            self.values[placeholder] = parsed.xreplace(self.values)
        self.hint = f", and the definitions {', '.join(self.symbols)}" if self.symbols else ""

    def expand(self, expr: sp.Expr, allowed: Mapping[str, sp.Symbol], key: str) -> sp.Expr:
        """``expr`` with every definition replaced by its expansion, which must use only ``allowed``."""
        used = [s for s in self.symbols.values() if s in expr.free_symbols]
        if not used:
            return expr
        ok = set(allowed.values())
        for s in used:
            bad = sorted(x.name for x in self.values[s].free_symbols - ok)
            if bad:
                raise self.ctx.err(
                    UnknownNameError,
                    f"definition '{s.name}' uses {', '.join(repr(b) for b in bad)}, which may not appear here "
                    f"(allowed: {', '.join(allowed) or 'nothing'})",
                    f"key '{key}'",
                )
        return expr.xreplace(self.values)


def _impact(
    raw: object,
    where: str,
    q: Mapping[str, sp.Symbol],
    qd: Mapping[str, sp.Symbol],
    p: Mapping[str, sp.Symbol],
    expr: Any,
    ctx: FileContext,
) -> ExtendedImpact:
    """A guard's ``[guards.impact]`` table (the walker's impact model, derive.model.ExtendedImpact)."""
    if not isinstance(raw, dict):
        raise ctx.err(SchemaError, "expected a table with coordinates, lagrangian and contact", f"key '{where}'")
    check_keys(raw, IMPACT_KEYS, where, ctx)
    extra = _str_list(raw["coordinates"], f"{where}.coordinates", ctx)
    for nm in extra:
        why = check_identifier(nm)
        if why or nm in q or nm in qd or nm in p or nm == "t":
            raise ctx.err(
                NameConflictError,
                f"extra coordinate {nm!r} {why or 'clashes with a declared name'}",
                f"key '{where}.coordinates'",
            )
    qb = {nm: real_symbol(nm) for nm in extra}
    qbd = {velocity_name(nm): real_symbol(velocity_name(nm)) for nm in extra}
    if not isinstance(raw["lagrangian"], str):
        raise ctx.err(SchemaError, "expected an expression string", f"key '{where}.lagrangian'")
    lag = expr(raw["lagrangian"], f"{where}.lagrangian", {**q, **qd, **qb, **qbd, **p}, IMPACT_HINT)
    contact = raw["contact"]
    if not isinstance(contact, list) or not contact:
        raise ctx.err(SchemaError, "expected a non-empty list of expressions", f"key '{where}.contact'")
    points = tuple(expr(c, f"{where}.contact[{k}]", {**q, **qb, **p}, IMPACT_HINT) for k, c in enumerate(contact))
    return ExtendedImpact(tuple(extra), lag, points)


def _surfaces(raw: object, p: Mapping[str, sp.Symbol], taken: set[str], expr: Any, ctx: FileContext) -> dict[str, Any]:
    """The ``[[surfaces]]`` tables (derive.surfaces): a graph ``y = f(s)`` or a parametric curve
    ``x = X(s), y = Y(s)`` with its ``domain``, in the curve's parameter (``parameter``, default s)
    and the model's parameters."""
    out: dict[str, Any] = {}
    for i, t in enumerate(_table_list(raw, "surfaces", ctx)):
        where = f"surfaces[{i}]"
        check_keys(t, SURFACE_KEYS, where, ctx)
        name = t["name"]
        why = check_identifier(name) if isinstance(name, str) else "must be a string"
        if why:
            raise ctx.err(NameConflictError, f"surface name {name!r} {why}", f"key '{where}.name'")
        if name in out:
            raise ctx.err(NameConflictError, f"duplicate surface name {name!r}", f"key '{where}.name'")
        pname = t.get("parameter", "s")
        why = check_identifier(pname) if isinstance(pname, str) else "must be a string"
        if why or pname in taken:
            raise ctx.err(
                NameConflictError,
                f'the curve parameter {pname!r} {why or "is a declared name"}; name another with parameter = "..."',
                f"key '{where}.parameter'",
            )
        s = real_symbol(pname)
        names = {**p, pname: s}
        hint = f"a surface may use its parameter {pname} and the model's parameters"
        for k in ("x", "y"):
            if k in t and (isinstance(t[k], bool) or not isinstance(t[k], str | int | float)):
                raise ctx.err(SchemaError, "expected an expression string", f"key '{where}.{k}'")
        Y = expr(t["y"], f"{where}.y", names, hint)
        domain = None
        if "domain" in t:
            d = t["domain"]
            ok = (
                isinstance(d, list)
                and len(d) == 2
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in d)
            )
            if not ok:
                raise ctx.err(SchemaError, "expected [lo, hi], two numbers", f"key '{where}.domain'")
            domain = (float(d[0]), float(d[1]))
        try:
            if "x" in t:
                if domain is None:
                    raise ctx.err(
                        SchemaError,
                        "a parametric surface (x and y given) needs domain = [lo, hi], the parameter interval searched",
                        f"key '{where}'",
                    )
                X = expr(t["x"], f"{where}.x", names, hint)
                # the foot function reads the parameters the curve reads, in the model's order
                params = [v for v in p.values() if X.has(v) or Y.has(v)]
                srf = surfaces_mod.parametric(name, X, Y, s, domain, params)
            else:
                srf = surfaces_mod.graph(name, Y, s, [v for v in p.values() if Y.has(v)])
        except ModelError as exc:
            raise ctx.err(type(exc), exc.message, f"key '{where}'") from None
        if not (srf.X.has(s) or srf.Y.has(s)):
            raise ctx.err(SchemaError, f"the curve does not depend on its parameter {pname}", f"key '{where}'")
        out[name] = (srf, domain if domain is not None else GRAPH_CHECK_DOMAIN)
    return out


def _contact_guard(
    raw: object,
    where: str,
    surfaces: Mapping[str, Any],
    q: Mapping[str, sp.Symbol],
    p: Mapping[str, sp.Symbol],
    defaults: Mapping[str, float],
    expr: Any,
    ctx: FileContext,
) -> tuple[sp.Expr, dict[str, sp.Expr] | None]:
    """A guard's ``contact`` table: the guard h = R - d of a disk (radius R, a point without it)
    centred at ``centre`` against a declared surface, and with ``rolling`` (the disk's angle) the
    rolling constraint form t . dc + R d(angle) (derive.surfaces.Contact.rolling_form)."""
    if not isinstance(raw, dict):
        raise ctx.err(SchemaError, "expected a table with surface, centre, radius and rolling", f"key '{where}'")
    check_keys(raw, CONTACT_KEYS, where, ctx)
    name = raw["surface"]
    if not isinstance(name, str) or name not in surfaces:
        known = ", ".join(surfaces) or "none are declared ([[surfaces]])"
        raise ctx.err(UnknownNameError, f"unknown surface {name!r}; surfaces: {known}", f"key '{where}.surface'")
    srf, check_domain = surfaces[name]
    centre = raw["centre"]
    if not isinstance(centre, list) or len(centre) != 2:
        raise ctx.err(SchemaError, "expected [x, y], two expressions of the coordinates", f"key '{where}.centre'")
    cx, cy = (
        expr(c, f"{where}.centre[{k}]", {**q, **p}, "the centre may use coordinates and parameters")
        for k, c in enumerate(centre)
    )
    radius = expr(raw.get("radius", 0), f"{where}.radius", p, "the radius may use parameters only")
    numeric = all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in defaults.values()
    )
    if not numeric:
        # a default that is not a finite number: the model refuses it, naming the parameter
        c = surfaces_mod.contact(srf, cx, cy, radius)
        return c.h, _rolling_form(raw, where, c, cx, cy, q, None, ctx)
    try:
        r_value = float(sp.sympify(radius.xreplace({p[k]: sp.Float(v) for k, v in defaults.items()})))
    except (TypeError, ValueError):
        r_value = math.nan
    if not r_value >= 0.0:
        raise ctx.err(
            SchemaError,
            f"the radius {radius} = {r_value:.6g} at the default parameters is not a finite number >= 0",
            f"key '{where}.radius'",
        )
    pv = [defaults[s.name] for s in srf.parameters]
    try:
        surfaces_mod.check_curvature(srf, r_value, pv, check_domain)
    except ModelError as exc:
        raise ctx.err(GuardError, exc.message, f"key '{where}'") from None
    c = surfaces_mod.contact(srf, cx, cy, radius)
    return c.h, _rolling_form(raw, where, c, cx, cy, q, r_value, ctx)


def _rolling_form(
    raw: Mapping[str, Any],
    where: str,
    c: Any,
    cx: sp.Expr,
    cy: sp.Expr,
    q: Mapping[str, sp.Symbol],
    r_value: float | None,
    ctx: FileContext,
) -> dict[str, sp.Expr] | None:
    """The ``rolling`` key of a guard's contact ``c`` (derive.surfaces.Contact): the no-slip form
    t . dc + R d(angle), or None."""
    form = None
    if "rolling" in raw:
        angle = raw["rolling"]
        if not isinstance(angle, str) or angle not in q:
            raise ctx.err(
                UnknownNameError,
                f"rolling names {angle!r}, not a coordinate; it names the disk's angle (counter-clockwise)",
                f"key '{where}.rolling'",
            )
        if r_value == 0.0:
            raise ctx.err(
                SchemaError, "a point (radius 0) cannot roll; drop rolling or give the radius", f"key '{where}.rolling'"
            )
        coords = list(q.values())
        form = {k.name: v for k, v in c.rolling_form((cx, cy), coords, q[angle]).items()}
    return form


def from_dict(data: Mapping[str, Any], source: str | None = None, *, fresh: bool = False) -> ImpactModel:
    """Build a model from parsed TOML data (a dict), validating the schema; the same data from the
    same source returns the model built before (:data:`LOADED_MODELS`) unless ``fresh``.

    Raises:
        ModelError: a subclass naming the model, the key and the fix; never another exception.
    """
    key = None if fresh else _memo_key(data, source)
    if key is not None and key in _LOADED:
        _LOADED.move_to_end(key)
        return _LOADED[key]
    where = ["top level"]
    name = data.get("name") if isinstance(data, Mapping) else None
    model = name if isinstance(name, str) else "?"
    with boundary(lambda exc: derivation_error("loading", exc, model=model, part=where[-1], source=source)):
        built = _from_dict(data, source, where)
    if key is not None:
        _LOADED[key] = built
        while len(_LOADED) > LOADED_MODELS:
            _LOADED.popitem(last=False)
    return built


#: Models kept by :func:`from_dict` (least recently used dropped first).  A model is immutable once
#: validated and its derivation (:mod:`derive.derivation`) is kept on it, so loading the same
#: content again (the same file, a built-in, the same text) returns the same model with the
#: derivation already done: ``impactgen run`` loads, renders and verifies each model once, and a
#: test session derives each shared model once per process.  A changed file is new content.
LOADED_MODELS = 64
_LOADED: OrderedDict[str, ImpactModel] = OrderedDict()


def _memo_key(data: Mapping[str, Any], source: str | None) -> str | None:
    """The content key of parsed TOML ``data`` read from ``source`` (None: not JSON-like data)."""
    try:
        blob = json.dumps([source, data], sort_keys=True, allow_nan=True)
    except (TypeError, ValueError):
        return None  # (TOML dates and times, or a caller's dict of other objects: built every time)
    return hashlib.sha256(blob.encode()).hexdigest()


def forget_loaded() -> None:
    """Drop every kept model (:data:`LOADED_MODELS`): the next load builds and derives afresh."""
    _LOADED.clear()


def _from_dict(data: Mapping[str, Any], source: str | None, where_: list[str]) -> ImpactModel:
    """The body of :func:`from_dict`; ``where_[-1]`` tracks the key being read."""
    if not isinstance(data, Mapping):
        raise SchemaError("expected a table at the top level", source=source)
    name = data.get("name")
    ctx = FileContext(model=name if isinstance(name, str) else "?", source=source)
    check_keys(data, TOP_KEYS, "top level", ctx)
    if not isinstance(name, str):
        raise ctx.err(SchemaError, "expected a string", "key 'name'")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ctx.err(SchemaError, "expected a string", "key 'description'")
    coordinates = _str_list(data["coordinates"], "coordinates", ctx)
    controls = _str_list(data.get("controls", []), "controls", ctx)
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise ctx.err(SchemaError, "expected a table of name = default value", "key 'parameters'")
    check_names(coordinates, controls, list(params), ctx)

    def sym(names: list[str]) -> dict[str, sp.Symbol]:
        return {n: real_symbol(n) for n in names}

    q, u, p = sym(coordinates), sym(controls), sym(list(params))
    qd = sym([velocity_name(c) for c in coordinates])
    clock = {"t": TIME}
    defs = _Definitions(data.get("definitions", {}), {**q, **qd, **u, **clock, **p}, ctx, source, where_)
    lag_names = {**q, **qd, **p}
    guard_names = {**q, **u, **clock, **p}
    gen_names = {**q, **p}

    def expr(value: object, key: str, names: Mapping[str, sp.Symbol], hint: str) -> sp.Expr:
        where_.append(f"key '{key}'")
        if isinstance(value, bool):
            raise ctx.err(SchemaError, "expected an expression string or a number, got a boolean", f"key '{key}'")
        if isinstance(value, int | float):
            return parse_expression(repr(value), names, key=key, source=source, model=ctx.model)
        if not defs.symbols or names is p:
            return parse_expression(value, names, key=key, source=source, model=ctx.model, hint=hint)
        parsed = parse_expression(
            value, {**names, **defs.symbols}, key=key, source=source, model=ctx.model, hint=hint + defs.hint
        )
        return defs.expand(parsed, names, key)

    if not isinstance(data["lagrangian"], str):
        raise ctx.err(SchemaError, "expected an expression string", "key 'lagrangian'")
    lagrangian = expr(data["lagrangian"], "lagrangian", lag_names, LAGRANGIAN_HINT)

    surfaces = _surfaces(data.get("surfaces", []), p, {*q, *qd, *u, *p, "t", *defs.symbols}, expr, ctx)
    guards = []
    for i, g in enumerate(_table_list(data["guards"], "guards", ctx)):
        where = f"guards[{i}]"
        check_keys(g, GUARD_KEYS, where, ctx)
        if not isinstance(g["name"], str):
            raise ctx.err(SchemaError, "expected a string", f"key '{where}.name'")
        rolling = None
        if ("h" in g) == ("contact" in g):
            raise ctx.err(
                SchemaError,
                "a guard needs exactly one of h (its function) and contact (a body on a declared surface)",
                f"key '{where}'",
            )
        if "contact" in g:
            h, rolling = _contact_guard(g["contact"], f"{where}.contact", surfaces, q, p, params, expr, ctx)
        else:
            if not isinstance(g["h"], str):
                raise ctx.err(SchemaError, "expected an expression string", f"key '{where}.h'")
            h = expr(g["h"], f"{where}.h", guard_names, GUARD_HINT)
        forms = [] if rolling is None else [rolling]
        for k, form in enumerate(_table_list(g.get("constraints", []), f"{where}.constraints", ctx)):
            coeffs: dict[str, sp.Expr] = {}
            for coord, value in form.items():
                key = f"{where}.constraints[{k}].{coord}"
                if coord not in q:
                    # Reported by the model as a ConstraintError naming the coordinate.
                    coeffs[coord] = sp.Integer(0)
                    continue
                coeffs[coord] = expr(value, key, guard_names, FORM_HINT)
            forms.append(coeffs)
        law = g.get("law", "energy")
        if not isinstance(law, str):
            raise ctx.err(SchemaError, "expected a string ('energy' or 'newton')", f"key '{where}.law'")
        restitution = None
        if "restitution" in g:
            restitution = expr(g["restitution"], f"{where}.restitution", p, "the restitution may use parameters only")
        pmap: dict[str, sp.Expr] | None = None
        if "position_map" in g:
            if not isinstance(g["position_map"], dict):
                raise ctx.err(SchemaError, "expected a table of coordinate = expression", f"key '{where}.position_map'")
            pmap = {
                # an unknown coordinate is reported by the model as a PositionMapError naming it
                coord: expr(value, f"{where}.position_map.{coord}", {**q, **p}, POSITION_MAP_HINT)
                if coord in q
                else sp.Integer(0)
                for coord, value in g["position_map"].items()
            }
        impact = _impact(g["impact"], f"{where}.impact", q, qd, p, expr, ctx) if "impact" in g else None
        when = None
        if "when" in g:
            if not isinstance(g["when"], str):
                raise ctx.err(SchemaError, "expected an expression string", f"key '{where}.when'")
            when = expr(g["when"], f"{where}.when", guard_names, GUARD_HINT)
        guards.append(
            Guard(
                name=g["name"],
                h=h,
                constraints=tuple(forms),
                law=law,
                restitution=restitution,
                position_map=pmap,
                impact=impact,
                when=when,
            )
        )

    forces: dict[str, sp.Expr] = {}
    raw_forces = data.get("forces", {})
    if not isinstance(raw_forces, dict):
        raise ctx.err(SchemaError, "expected a table of coordinate = force expression", "key 'forces'")
    for coord, value in raw_forces.items():
        if coord not in q:
            # Reported by the model as a ForceError naming the coordinate.
            forces[coord] = sp.Integer(0)
            continue
        forces[coord] = expr(value, f"forces.{coord}", {**q, **qd, **u, **clock, **p}, FORCE_HINT)
    dissipation: sp.Expr = sp.Integer(0)
    if "dissipation" in data:
        if not isinstance(data["dissipation"], str | int | float) or isinstance(data["dissipation"], bool):
            raise ctx.err(SchemaError, "expected an expression string", "key 'dissipation'")
        dissipation = expr(data["dissipation"], "dissipation", lag_names, DISSIPATION_HINT)
    period = None
    if "period" in data:
        if not isinstance(data["period"], str | int | float) or isinstance(data["period"], bool):
            raise ctx.err(SchemaError, "expected an expression string in the parameters", "key 'period'")
        period = expr(data["period"], "period", p, "the period may use parameters only")

    symmetries = []
    for i, s in enumerate(_table_list(data.get("symmetries", []), "symmetries", ctx)):
        where = f"symmetries[{i}]"
        check_keys(s, SYMMETRY_KEYS, where, ctx)
        if not isinstance(s["name"], str):
            raise ctx.err(SchemaError, "expected a string", f"key '{where}.name'")
        gen = s["generator"]
        if not isinstance(gen, dict):
            raise ctx.err(SchemaError, "expected an inline table of coordinate = component", f"key '{where}.generator'")
        comps: dict[str, sp.Expr] = {}
        for coord, value in gen.items():
            comps[coord] = (
                sp.Integer(0)
                if coord not in q
                else expr(
                    value,
                    f"{where}.generator.{coord}",
                    gen_names,
                    "generator components may use coordinates and parameters",
                )
            )
        symmetries.append(Symmetry(name=s["name"], generator=comps))

    domain = data.get("domain", {})
    if not isinstance(domain, dict):
        raise ctx.err(SchemaError, "expected a table of coordinate = [lo, hi]", "key 'domain'")
    try:
        model = ImpactModel(
            name=name,
            coordinates=coordinates,
            lagrangian=lagrangian,
            parameters=params,
            controls=controls,
            guards=guards,
            symmetries=symmetries,
            description=description,
            source=source,
            domain=domain,
            forces=forces,
            dissipation=dissipation,
            period=period,
            surfaces=[srf for srf, _ in surfaces.values()],
        )
    except ModelError as exc:
        raise exc.with_context(model=name, source=source) from None
    if "controllers" in data:
        from derive.control import parse_controllers

        where_.append("key 'controllers'")
        model.controllers = parse_controllers(model, data["controllers"], source=source)
    return model

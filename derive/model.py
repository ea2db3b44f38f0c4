"""The impact model: coordinates, natural Lagrangian, guards, constraints, symmetries.

An impact system (paper 1 §I) is the data (Q, L, h): a natural Lagrangian
L = 1/2 q_dot^T M(q) q_dot - V(q) (paper 1, Def. 1) and guards h(q, u) whose
zero level set is where impacts happen, reached from h < 0 (paper 1, eq. 2).
Guards may depend on controls u(t) (moving guards, paper 1 eq. 5 and §IV), and
may carry constraint 1-forms eta^i = sum_j a_ij(q, u) dq_j that act only at
impact (paper 1, Definition 4).  Symmetries are one-parameter group actions
given by their infinitesimal generator xi_Q (paper 1, Def. 2).  Beyond the papers' free
flights, a model may declare generalised forces Q_a(q, q_dot, u, p) and a Rayleigh dissipation
function R = 1/2 q_dot^T D(q) q_dot acting in flight (issue 16 §1; :mod:`derive.mechanics`).

:class:`ImpactModel` is the Python form of a model; :mod:`derive.loader` turns a
TOML file into exactly the same object.  Construction validates everything and
raises a :class:`derive.errors.ModelError` subclass naming the part that is
wrong; non-invariant symmetries produce entries in :attr:`ImpactModel.warnings`.

Bounded cost and one clean error.  Every validation step (the Lagrangian, the
mass matrix, each guard, each symmetry) runs inside a wall-clock budget of
:data:`derive.budget.STEP_SECONDS` that ends in a BudgetExceededError naming the
part; no step asks SymPy's assumption system about a user expression where a
numeric check serves (numbers are evaluated by :mod:`derive.sampling`'s tape or
by mpmath at bounded precision).  Construction is a boundary of ``derive``: any
unexpected exception (TypeError, OverflowError, LinAlgError, RecursionError ...)
becomes a :class:`derive.errors.DerivationError` naming the part being validated.
Numbers are limited: parameter defaults and domain bounds must be zero or of
magnitude in [1e-30, 1e30] (:data:`derive.expr.MIN_LITERAL`, ``MAX_LITERAL``),
and every constant or parameter-only subexpression must be a finite real at the
default parameters (``acos(2)`` is rejected).

Names.  Every declared name becomes ``sympy.Symbol(name, real=True)``.  The
velocity of coordinate ``q`` is ``q_dot``; the rate of control ``u`` is
``u_dot``.  User expressions are re-keyed by symbol *name*, so the Python API
accepts symbols with any assumptions.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, TypeAlias

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef

from derive import budget as budget_mod
from derive import sampling
from derive.budget import boundary, budget, derivation_error, shorten, step_error
from derive.errors import (
    ConstraintError,
    ForceError,
    GuardError,
    LinearVelocityTermError,
    MassConditioningError,
    MassMatrixError,
    ModelError,
    NameConflictError,
    NonQuadraticKineticError,
    NumericRangeError,
    PositionMapError,
    SchemaError,
    SymmetryError,
    UnknownNameError,
    VelocityDependentPotentialError,
)
from derive.expr import FUNCTIONS, MAX_CONSTANT, MAX_LITERAL, MIN_LITERAL, check_identifier, real_symbol
from derive.mechanics import Mechanics, SymmetryData, natural_split
from derive.size import dag_ops

ExprLike: TypeAlias = "sp.Expr | int | float"
NameLike: TypeAlias = "str | sp.Symbol"


def _name(x: NameLike) -> str:
    return x if isinstance(x, str) else x.name


#: What the error for a force or dissipation expression says it may use.
FORCE_HINT = (
    "forces may use coordinates, their velocities (q_dot), controls (actuator inputs, held constant over "
    "a flight), the time t and parameters"
)
DISSIPATION_HINT = (
    "the dissipation function may use coordinates, their velocities (q_dot) and parameters "
    "(a time-dependent damping is not supported)"
)
GUARD_HINT = "a guard may use coordinates, controls, the time t and parameters"
FORM_HINT = "constraint coefficients may use coordinates, controls, the time t and parameters"
LAGRANGIAN_HINT = (
    "the Lagrangian may use coordinates, their velocities (q_dot) and parameters; controls and the time t "
    "enter only through guards, constraint forms and forces"
)

#: The time (issue 16 §2): a reserved name that guards, constraint forms and forces may use.
TIME = real_symbol("t")
POSITION_MAP_HINT = "a position map may use coordinates and parameters (it maps configurations)"
IMPACT_HINT = (
    "an impact model's Lagrangian may use the coordinates, the extra coordinates, their velocities and "
    "parameters; its contact point the coordinates, the extra coordinates and parameters"
)
#: A position map's image counts as beyond a guard from this relative value (the guard tolerance
#: of derive.tolerances, loosened for the rounding of the map itself).
GUARD_TOL_MAP = 1e-9

#: Impact laws a guard may declare (``law`` key).
LAWS = ("energy", "newton")


def velocity_name(name: str) -> str:
    """The velocity name of a coordinate (or the rate name of a control)."""
    return f"{name}_dot"


@dataclass(frozen=True)
class Guard:
    """An impact surface h(q, u, p) = 0, reached from h < 0 (paper 1, eq. 2).

    Args:
        name: identifier, unique in the model.
        h: the guard function.
        constraints: constraint 1-forms on the guard (paper 1, Def. 4), each a
            mapping from coordinate (name or symbol) to its coefficient; missing
            coordinates have coefficient 0.
        law: ``"energy"`` (default: the paper's energy balance, eqs. 3, 5, 9, 10)
            or ``"newton"`` (restitution of the normal relative velocity).
        restitution: for ``law="newton"``, the coefficient e in [0, 1]: a number
            or an expression in the parameters.
    """

    name: str
    h: ExprLike
    constraints: tuple[Mapping[NameLike, ExprLike], ...] = ()
    law: str = "energy"
    restitution: ExprLike | None = None
    position_map: Mapping[NameLike, ExprLike] | None = None
    impact: ExtendedImpact | None = None
    when: ExprLike | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "constraints", tuple(self.constraints))


@dataclass(frozen=True)
class ExtendedImpact:
    """The impact of a walker's leg (issue 16 §3): the model extended by coordinates that are
    pinned before the impact (a stance foot's position), its kinetic energy in all of them, and the
    point that sticks after it (the new stance foot). The impact is plastic at that point: in the
    extended coordinates q_e = (q, q_b), M_e (q_dot_e^+ - q_dot_e^-) = J_c^T Lambda and
    J_c q_dot_e^+ = 0, with q_dot_e^- = (q_dot^-, 0) (the old stance foot at rest, released).

    Args:
        coordinates: the extra coordinates q_b (pinned, velocity 0 before the impact).
        lagrangian: L_e(q, q_b, their velocities, p); only its kinetic part (the extended mass
            matrix) enters the impact.
        contact: the coordinates of the point that sticks, expressions in q, q_b and p.
    """

    coordinates: tuple[str, ...]
    lagrangian: ExprLike
    contact: tuple[ExprLike, ...]


@dataclass(frozen=True)
class Symmetry:
    """A one-parameter symmetry given by its infinitesimal generator xi_Q.

    Args:
        name: identifier, unique in the model.
        generator: mapping from coordinate to the component of xi_Q (missing: 0).
    """

    name: str
    generator: Mapping[NameLike, ExprLike]


#: Expressions longer than this many LaTeX characters are summarised in the notebook view (_repr_markdown_).
REPR_LATEX_MAX = 600


@dataclass(frozen=True)
class ResolvedGuard:
    """A validated guard in canonical symbols.

    Attributes:
        name: the guard's name.
        h: h(q, u, t, p).
        dh: (1 x n) row of dh/dq.
        dh_du: (1 x n_u) row of dh/du.
        dh_dt: dh/dt, the guard's own motion in time (0 for a guard without t); it enters the
            moving-guard and Newton laws as a control's rate does, dh/du u_dot.
        position_map: (n x 1) R(q), the configuration after the impact (a relabelling: a walker's
            legs swap roles), or None; the velocities map by dR/dq.
        extended: the resolved :class:`ExtendedImpact` (its symbols, M_e and J_c), or None.
        when: the guard's condition (issue 16 §3), or None: a crossing of h = 0 is an impact only
            where when(q, u, t) > 0 (a walker's heel strike, with the swing foot ahead, against a
            scuff of the swing foot at mid-stance or just after the previous impact, where it is not).
        constraints: (k x n) matrix whose rows are the constraint forms (k may be 0).
        law: ``"energy"`` or ``"newton"``.
        restitution: e for the Newton law (None for the energy law).
    """

    name: str
    h: sp.Expr
    dh: sp.ImmutableMatrix
    dh_du: sp.ImmutableMatrix
    constraints: sp.ImmutableMatrix
    law: str = "energy"
    restitution: sp.Expr | None = None
    dh_dt: sp.Expr = sp.S.Zero
    position_map: sp.ImmutableMatrix | None = None
    extended: ResolvedExtended | None = None
    when: sp.Expr | None = None


@dataclass(frozen=True)
class ResolvedExtended:
    """A validated :class:`ExtendedImpact`: the extra coordinates q_b and velocities, the extended
    mass matrix M_e over (q, q_b) and the contact Jacobian J_c = d(contact)/d(q, q_b)."""

    coordinates: tuple[sp.Symbol, ...]
    velocities: tuple[sp.Symbol, ...]
    mass: sp.ImmutableMatrix
    contact: sp.ImmutableMatrix
    jacobian: sp.ImmutableMatrix


@dataclass
class FileContext:
    model: str
    source: str | None

    def err(self, cls: type[ModelError], msg: str, part: str | None = None) -> ModelError:
        return cls(msg, model=self.model, part=part, source=self.source)


def _finite_real(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        f = float(value)
    except OverflowError:
        return None
    return f if np.isfinite(f) else None


def _in_range(f: float) -> bool:
    """Zero, or a magnitude within [MIN_LITERAL, MAX_LITERAL]."""
    return f == 0.0 or MIN_LITERAL <= abs(f) <= MAX_LITERAL


_RANGE = f"{MIN_LITERAL:g} <= |x| <= {MAX_LITERAL:g} (or exactly 0)"


def _fmt_point(names: Sequence[str], values: np.ndarray) -> str:
    return ", ".join(f"{n}={v:.4g}" for n, v in zip(names, values, strict=True))


@dataclass(frozen=True)
class _Spec:
    """Raw constructor input, kept for the canonical form and hashing."""

    name: str
    coordinates: tuple[str, ...]
    controls: tuple[str, ...]
    parameters: tuple[tuple[str, float], ...]
    description: str = field(default="")


class ImpactModel:
    """A validated impact model (paper 1 §I–IV).

    Args:
        name: identifier; prefixes every generated C symbol.
        coordinates: q, names or symbols (at least one).
        lagrangian: L(q, q_dot, p); velocities are the symbols ``<q>_dot``.
        parameters: parameter name -> default value; the order is the
            parameter vector's order.
        controls: guard controls u (functions of time chosen by the user).
        guards: at least one :class:`Guard`.
        symmetries: optional :class:`Symmetry` generators.
        description: free text.
        source: the file the model came from (for error messages).
        domain: optional coordinate ranges (lo, hi) where validation samples
            configurations (default [-1.5, 1.5]); use it to avoid coordinate
            singularities such as r = 0 in polar coordinates.
        forces: optional generalised forces acting in flight, coordinate ->
            Q_a(q, q_dot, u, p) (issue 16 §1; a control there is an actuator input, held
            over a flight); coordinates left out get 0.
        dissipation: optional Rayleigh dissipation function
            R(q, q_dot, p) = 1/2 q_dot^T D(q) q_dot, D positive semi-definite
            (validated at sampled configurations, like the mass matrix).
        period: optional period T (an expression in the parameters) of the time dependence of
            the guards, constraint forms and forces (issue 16 §2): each must be T-periodic in t
            (checked at sampled points), and the Poincaré maps then carry the phase t mod T as a
            state. Without it, a time-dependent model's maps carry the absolute time.

    Raises:
        ModelError: a subclass naming the problem (see :mod:`derive.errors`).
    """

    def __init__(
        self,
        name: str,
        coordinates: Sequence[NameLike],
        lagrangian: ExprLike,
        parameters: Mapping[NameLike, float] | None = None,
        controls: Sequence[NameLike] = (),
        guards: Sequence[Guard] = (),
        symmetries: Sequence[Symmetry] = (),
        description: str = "",
        source: str | None = None,
        domain: Mapping[NameLike, tuple[float, float]] | None = None,
        forces: Mapping[NameLike, ExprLike] | None = None,
        dissipation: ExprLike = 0,
        period: ExprLike | None = None,
        surfaces: Sequence[Any] = (),
    ) -> None:
        ctx = FileContext(model=name if isinstance(name, str) else "?", source=source)
        self._ctx = ctx
        #: Feedback laws declared with the model (``[[controllers]]``, :mod:`derive.control`).
        self.controllers: tuple[Any, ...] = ()
        self._part = "key 'name'"
        advice = "; this model part is outside what impactgen can evaluate (simplify it or rescale its numbers)"
        with boundary(
            lambda exc: derivation_error(
                "validation", exc, model=ctx.model, part=self._part, source=source, advice=advice
            )
        ):
            self._build(
                name,
                coordinates,
                lagrangian,
                parameters,
                controls,
                guards,
                symmetries,
                description,
                source,
                domain,
                forces,
                dissipation,
                period,
                surfaces,
            )

    @contextmanager
    def _step(self, part: str, what: str) -> Iterator[None]:
        """One validation step: records the part (for the boundary) and bounds its wall-clock time."""
        self._part = part
        ctx = self._ctx

        def overrun(seconds: float) -> ModelError:
            return step_error(seconds, model=ctx.model, part=part, what=what, source=ctx.source)

        with budget(budget_mod.STEP_SECONDS, overrun):
            yield

    def _build(
        self,
        name: str,
        coordinates: Sequence[NameLike],
        lagrangian: ExprLike,
        parameters: Mapping[NameLike, float] | None,
        controls: Sequence[NameLike],
        guards: Sequence[Guard],
        symmetries: Sequence[Symmetry],
        description: str,
        source: str | None,
        domain: Mapping[NameLike, tuple[float, float]] | None,
        forces: Mapping[NameLike, ExprLike] | None,
        dissipation: ExprLike,
        period: ExprLike | None,
        surfaces: Sequence[Any] = (),
    ) -> None:
        ctx = self._ctx
        if not isinstance(name, str) or not name:
            raise ctx.err(SchemaError, "the model name must be a non-empty string", "key 'name'")
        why = check_identifier(name)
        if why:
            raise ctx.err(
                NameConflictError, f"model name {name!r} {why}; it prefixes generated C symbols", "key 'name'"
            )
        params = dict(parameters or {})
        coord_names = [_name(c) for c in coordinates]
        control_names = [_name(c) for c in controls]
        param_names = [_name(p) for p in params]
        check_names(coord_names, control_names, param_names, ctx)
        #: The curved surfaces the guards touch by geometry (derive.surfaces.Surface), by name.
        self.surfaces: dict[str, Any] = {}
        for srf in surfaces:
            if srf.name in self.surfaces:
                raise ctx.err(NameConflictError, f"duplicate surface name {srf.name!r}", "key 'surfaces'")
            self.surfaces[srf.name] = srf
        # the foot-point functions of those surfaces are the only undefined functions a model may read
        self._foot_functions = {f for srf in self.surfaces.values() for f in (srf.foot_class, srf.distance_class)}

        self.name = name
        self.description = description
        self.source = source
        self.coordinates: tuple[sp.Symbol, ...] = tuple(real_symbol(n) for n in coord_names)
        self.velocities: tuple[sp.Symbol, ...] = tuple(real_symbol(velocity_name(n)) for n in coord_names)
        self.controls: tuple[sp.Symbol, ...] = tuple(real_symbol(n) for n in control_names)
        self.control_rates: tuple[sp.Symbol, ...] = tuple(real_symbol(velocity_name(n)) for n in control_names)
        self.parameters: tuple[sp.Symbol, ...] = tuple(real_symbol(n) for n in param_names)
        defaults: dict[sp.Symbol, float] = {}
        for pname, value in zip(param_names, params.values(), strict=True):
            f = _finite_real(value)
            if f is None:
                raise ctx.err(SchemaError, f"default value {value!r} is not a finite number", f"parameter '{pname}'")
            if not _in_range(f):
                raise ctx.err(
                    NumericRangeError,
                    f"default value {f!r} is outside {_RANGE}; rescale the model's units",
                    f"parameter '{pname}'",
                )
            defaults[real_symbol(pname)] = f
        self.defaults: Mapping[sp.Symbol, float] = defaults
        self.warnings: list[str] = []
        self.bounds = np.array([[-1.5, 1.5]] * len(coord_names))
        for key, rng_ in (domain or {}).items():
            kname = _name(key)
            if kname not in coord_names:
                raise ctx.err(SchemaError, f"names unknown coordinate {kname!r}", "key 'domain'")
            ok = (
                isinstance(rng_, Sequence)
                and not isinstance(rng_, str)
                and len(rng_) == 2
                and all(_finite_real(v) is not None for v in rng_)
            )
            if not ok or not float(rng_[0]) < float(rng_[1]):
                raise ctx.err(
                    SchemaError,
                    f"range of {kname!r} must be [lo, hi] with finite lo < hi, got {rng_!r}",
                    "key 'domain'",
                )
            lo, hi = float(rng_[0]), float(rng_[1])
            if not (_in_range(lo) and _in_range(hi)) or not np.isfinite(hi - lo):
                raise ctx.err(
                    NumericRangeError,
                    f"range of {kname!r} is [{lo!r}, {hi!r}]; its bounds must be within {_RANGE}",
                    "key 'domain'",
                )
            self.bounds[coord_names.index(kname)] = [lo, hi]
        #: symmetry name -> {"lagrangian" or guard name -> invariant?} (numerical check, 1e-9).
        self.invariance: dict[str, dict[str, bool]] = {}

        self._names: dict[str, sp.Symbol] = {
            s.name: s
            for s in (*self.coordinates, *self.velocities, *self.controls, *self.control_rates, *self.parameters, TIME)
        }
        self._spec = _Spec(
            name,
            tuple(coord_names),
            tuple(control_names),
            tuple((p.name, defaults[p]) for p in self.parameters),
            description,
        )

        q, qd, u, p = set(self.coordinates), set(self.velocities), set(self.controls), set(self.parameters)
        with self._step("key 'lagrangian'", f"validating the Lagrangian L = {shorten(lagrangian)}"):
            self.lagrangian = self._canon(lagrangian, q | qd | p, "lagrangian", LAGRANGIAN_HINT)
            mass, potential = self._natural(self.lagrangian)
            self.mechanics = Mechanics(self.coordinates, self.velocities, mass, potential)
            self._check_somewhere_finite(
                potential, [*self.coordinates], "key 'lagrangian'", "the potential V = -L(q, 0)"
            )
        with self._step("key 'lagrangian'", f"checking the mass matrix of L = {shorten(self.lagrangian)}"):
            self._check_mass_matrix()
        self.forces = sp.ImmutableMatrix.zeros(len(coord_names), 1)
        self.dissipation: sp.Expr = sp.Integer(0)
        if forces:
            with self._step("key 'forces'", f"validating the generalised forces {shorten(forces)}"):
                self.forces = self._form_vector(forces, q | qd | u | p | {TIME}, "key 'forces'", ForceError, FORCE_HINT)
                self._check_somewhere_finite(
                    self.forces, [*self.coordinates], "key 'forces'", "the generalised forces", with_velocities=True
                )
        damping = None
        if isinstance(dissipation, bool) or not (isinstance(dissipation, int | float | sp.Basic) and dissipation == 0):
            with self._step("key 'dissipation'", f"validating the dissipation function R = {shorten(dissipation)}"):
                self.dissipation = self._canon(dissipation, q | qd | p, "key 'dissipation'", DISSIPATION_HINT)
                damping = self._damping(self.dissipation)
        if forces or damping is not None:
            self.mechanics = Mechanics(
                self.coordinates, self.velocities, mass, potential, forces=self.forces, damping=damping
            )

        if not guards:
            raise ctx.err(SchemaError, "at least one guard is required (key 'guards')", "key 'guards'")
        seen: set[str] = set()
        resolved = []
        for i, g in enumerate(guards):
            if not isinstance(g, Guard):
                raise ctx.err(SchemaError, f"expected a derive.Guard, got {type(g).__name__}", f"guards[{i}]")
            why = check_identifier(g.name) if isinstance(g.name, str) else "must be a string"
            if why:
                raise ctx.err(NameConflictError, f"guard name {g.name!r} {why}", f"guards[{i}]")
            if g.name in seen:
                raise ctx.err(NameConflictError, f"duplicate guard name {g.name!r}", f"guards[{i}]")
            seen.add(g.name)
            with self._step(f"guard '{g.name}'", f"validating h = {shorten(g.h)}"):
                resolved.append(self._resolve_guard(g, q | u | p | {TIME}))
        self.guards: tuple[ResolvedGuard, ...] = tuple(resolved)
        timed = [e for g in self.guards for e in (g.h, *g.constraints)] + list(self.forces)
        #: The time symbol t when a guard, constraint form or force depends on it, else None.
        self.time: sp.Symbol | None = TIME if any(TIME in e.free_symbols for e in timed) else None
        #: The declared period of the time dependence (an expression in the parameters), or None.
        self.period: sp.Expr | None = None
        if period is not None:
            with self._step("key 'period'", f"validating the period {shorten(period)}"):
                self.period = self._check_period(period, timed)
        for rg in self.guards:
            with self._step(f"guard '{rg.name}'", f"checking that zero is a regular value of h = {shorten(rg.h)}"):
                self._check_guard(rg)
            with self._step(f"guard '{rg.name}'", "checking its position map"):
                self._check_position_map(rg)

        seen = set()
        self._symmetry_input: list[tuple[str, sp.ImmutableMatrix]] = []
        for i, s in enumerate(symmetries):
            if not isinstance(s, Symmetry):
                raise ctx.err(SchemaError, f"expected a derive.Symmetry, got {type(s).__name__}", f"symmetries[{i}]")
            why = check_identifier(s.name) if isinstance(s.name, str) else "must be a string"
            if why:
                raise ctx.err(NameConflictError, f"symmetry name {s.name!r} {why}", f"symmetries[{i}]")
            if s.name in seen:
                raise ctx.err(NameConflictError, f"duplicate symmetry name {s.name!r}", f"symmetries[{i}]")
            seen.add(s.name)
            spart = f"symmetry '{s.name}'"
            with self._step(spart, f"validating the generator {shorten(s.generator)}"):
                xi = self._form_vector(
                    s.generator,
                    q | p,
                    spart,
                    SymmetryError,
                    "generator components may use coordinates and parameters",
                )
                if all(e == 0 for e in xi):
                    raise ctx.err(SymmetryError, "the generator is identically zero", spart)
                self._check_somewhere_finite(xi, [*self.coordinates], spart, "the generator")
            self._symmetry_input.append((s.name, xi))
        names_ = ", ".join(n for n, _ in self._symmetry_input)
        with self._step(f"symmetries ({names_})" if names_ else "symmetries", "computing momentum maps and invariance"):
            self._check_symmetries()

    # ------------------------------------------------------------------ names

    def _canon(self, expr: object, allowed: set[sp.Symbol], part: str, hint: str) -> sp.Expr:
        """Re-key ``expr`` onto canonical symbols and check which names it uses."""
        ctx = self._ctx
        if isinstance(expr, bool) or not isinstance(expr, sp.Basic | int | float):
            raise ctx.err(SchemaError, f"expected a SymPy expression or number, got {type(expr).__name__}", part)
        if isinstance(expr, sp.Basic):
            e = expr
        elif isinstance(expr, int):
            e = sp.Integer(expr)
        else:
            if not np.isfinite(expr):
                raise ctx.err(SchemaError, f"number {expr!r} is not finite", part)
            if not _in_range(expr):
                raise ctx.err(
                    NumericRangeError, f"number {expr!r} is outside {_RANGE}; rescale the model's units", part
                )
            e = sp.Rational(repr(expr))
        if not isinstance(e, sp.Expr):
            raise ctx.err(SchemaError, f"expected a scalar expression, got {type(e).__name__}", part)
        undefined = {type(f) for f in e.atoms(AppliedUndef)}
        if undefined - self._foot_functions or e.has(sp.Derivative) or e.has(sp.Integral):
            raise ctx.err(
                SchemaError,
                "undefined functions, derivatives and integrals are not supported; write the expression explicitly",
                part,
            )
        funcs = {type(f).__name__ for f in e.atoms(sp.Function) if type(f) not in undefined}
        unknown_funcs = funcs - set(FUNCTIONS) - {"re", "im", "sign", "Heaviside", "Max", "Min"}
        if unknown_funcs:
            raise ctx.err(
                SchemaError,
                f"unsupported function(s) {sorted(unknown_funcs)}; allowed are {', '.join(FUNCTIONS)}",
                part,
            )
        if e.has(sp.I) or e.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
            raise ctx.err(SchemaError, "the expression is not a finite real expression", part)
        for num in e.atoms(sp.Number):
            if num != 0 and not (1 / MAX_CONSTANT <= abs(float(num)) <= MAX_CONSTANT):
                raise ctx.err(
                    NumericRangeError,
                    f"the constant {float(num):.3g} is outside {1 / MAX_CONSTANT:g} <= |c| <= {MAX_CONSTANT:g}; "
                    "rescale the model's units",
                    part,
                )
        allowed_names = {s.name: s for s in allowed}
        mapping = {}
        for s in e.free_symbols:
            assert isinstance(s, sp.Symbol)
            if s.name not in allowed_names:
                raise ctx.err(UnknownNameError, f"unknown name {s.name!r}; {hint}", part)
            mapping[s] = allowed_names[s.name]
        e = e.xreplace(mapping)
        bad = sampling.constant_violation(e, self.parameters, [self.defaults[p] for p in self.parameters])
        if bad is not None:
            kind = "constant" if not bad.free_symbols else "parameter-only"
            raise ctx.err(
                NumericRangeError,
                f"the {kind} subexpression {shorten(bad)} is not a finite real number at the default parameters; "
                "every function argument must lie in its real domain (e.g. acos needs |x| <= 1, log needs x > 0)",
                part,
            )
        return e

    def _check_somewhere_finite(
        self,
        expr: sp.Expr | sp.MatrixBase,
        args: Sequence[sp.Symbol],
        part: str,
        what: str,
        with_velocities: bool = False,
    ) -> None:
        """Reject an expression that is non-finite or non-real at every sampled configuration
        (``with_velocities``: at every sampled state, q_dot uniform in [-1, 1] as well)."""
        if isinstance(expr, sp.MatrixBase):
            if all(not e.free_symbols for e in expr):
                return
        elif not expr.free_symbols:
            return
        vs = list(self.velocities) if with_velocities else []
        full = [*args, *vs, *self.controls, TIME, *self.parameters]  # at t = 0
        f = sampling.numeric(full, expr)
        gen = sampling.rng(f"{self.name}:{part}:finite")
        pvals = [self.defaults[p] for p in self.parameters]
        nu = len(self.controls)
        for k, qv in enumerate(sampling.sample_configurations(len(args), 12, gen, self.bounds)):
            uv = np.zeros(nu) if k % 2 == 0 else gen.uniform(-0.5, 0.5, nu)
            vv = gen.uniform(-1.0, 1.0, len(vs)) if vs else np.zeros(0)
            if np.all(np.isfinite(f(*qv, *vv, *uv, 0.0, *pvals))):
                return
        if with_velocities:
            msg = (
                f"{what} {shorten(expr)} are not finite real numbers at any of 12 sampled states "
                f"(q in the domain {self.bounds.tolist()}, q_dot in [-1, 1], u = 0 or in [-0.5, 0.5]) at the "
                "default parameters"
            )
        else:
            msg = (
                f"{what} {shorten(expr)} is not a finite real number at any of 12 sampled configurations in the "
                f"domain {self.bounds.tolist()} at the default parameters; check its domain or add a [domain] table"
            )
        raise ctx_err(self._ctx, NumericRangeError, msg, part)

    def _form_vector(
        self, components: object, allowed: set[sp.Symbol], part: str, cls: type[ModelError], hint: str
    ) -> sp.ImmutableMatrix:
        """A mapping coordinate -> expression as an (n x 1) column."""
        ctx = self._ctx
        if not isinstance(components, Mapping):
            raise ctx.err(
                SchemaError, f"expected a mapping from coordinate to coefficient, got {type(components).__name__}", part
            )
        coord_names = [c.name for c in self.coordinates]
        col = [sp.Integer(0)] * len(coord_names)
        for key, value in components.items():
            kname = _name(key) if isinstance(key, str | sp.Symbol) else repr(key)
            if kname not in coord_names:
                raise ctx.err(
                    cls, f"names unknown coordinate {kname!r}; coordinates are {', '.join(coord_names)}", part
                )
            col[coord_names.index(kname)] = self._canon(value, allowed, f"{part}, coefficient of {kname!r}", hint)
        return sp.ImmutableMatrix(col)

    # -------------------------------------------------------------- Lagrangian

    def _natural(self, lag: sp.Expr) -> tuple[sp.ImmutableMatrix, sp.Expr]:
        ctx = self._ctx
        vs = self.velocities
        vset = set(vs)
        for term in sp.Add.make_args(lag):
            if not term.free_symbols & vset:
                continue
            if not term.is_polynomial(*vs):
                raise ctx.err(
                    VelocityDependentPotentialError,
                    f"velocity-dependent potential: term '{term}' is not a polynomial in the velocities; "
                    "a natural Lagrangian is 1/2 q_dot^T M(q) q_dot - V(q)",
                    "key 'lagrangian'",
                )
        mass, potential, linear = natural_split(lag, vs)
        if any(e.free_symbols & vset for e in mass):
            bad = [t for t in sp.Add.make_args(lag) if t.free_symbols & vset and sp.Poly(t, *vs).total_degree() > 2]
            which = (
                f"term '{bad[0]}' has degree {sp.Poly(bad[0], *vs).total_degree()}"
                if bad
                else "its velocity Hessian depends on the velocities"
            )
            raise ctx.err(
                NonQuadraticKineticError,
                f"kinetic energy is not a quadratic form in the velocities: {which}",
                "key 'lagrangian'",
            )
        # Structural zero first, then numbers: no expand() of user expressions.
        nonzero = [e for e in linear if e != 0]
        if nonzero and self._numerically_nonzero(linear):
            terms = [
                str(t)
                for t in sp.Add.make_args(sp.expand(lag))
                if t.free_symbols & vset and sp.Poly(t, *vs).total_degree() == 1
            ]
            shown = ", ".join(f"'{t}'" for t in terms[:3]) or f"dL/dq_dot at q_dot=0 is {list(linear)}"
            raise ctx.err(
                LinearVelocityTermError,
                f"terms linear in the velocities ({shown}); a natural Lagrangian has none (no gyroscopic or magnetic "
                "terms); damping is not a Lagrangian term: give it as the model file's 'dissipation' key (a Rayleigh "
                'function, e.g. dissipation = "c/2*x_dot**2") or as a force in [forces]',
                "key 'lagrangian'",
            )
        return mass, potential

    def _damping(self, r: sp.Expr) -> sp.ImmutableMatrix | None:
        """D(q) = d^2 R / d q_dot^2 of a Rayleigh dissipation function, validated: R is a quadratic
        form in the velocities (no constant or linear part, D free of q_dot) and D is positive
        semi-definite at sampled configurations.  None when R is identically zero."""
        ctx = self._ctx
        part = "key 'dissipation'"
        vs = self.velocities
        vset = set(vs)
        if not r.free_symbols & vset:
            raise ctx.err(
                ForceError,
                f"the dissipation function R = {shorten(r)} does not depend on the velocities; "
                "R = 1/2 q_dot^T D(q) q_dot",
                part,
            )
        for term in sp.Add.make_args(r):
            if term.free_symbols & vset and not term.is_polynomial(*vs):
                raise ctx.err(
                    ForceError,
                    f"the dissipation function's term '{term}' is not a polynomial in the velocities; "
                    "R = 1/2 q_dot^T D(q) q_dot (write other friction laws under [forces])",
                    part,
                )
        d_mat, rest, linear = natural_split(r, vs)
        if any(e.free_symbols & vset for e in d_mat):
            raise ctx.err(
                ForceError,
                "the dissipation function is not a quadratic form in the velocities (its velocity Hessian "
                "depends on the velocities); R = 1/2 q_dot^T D(q) q_dot",
                part,
            )
        col = sp.ImmutableMatrix([*linear, rest])
        if any(e != 0 for e in col) and self._numerically_nonzero(col):
            raise ctx.err(
                ForceError,
                "the dissipation function has terms of degree 0 or 1 in the velocities; "
                "R = 1/2 q_dot^T D(q) q_dot is a quadratic form",
                part,
            )
        if all(e == 0 for e in d_mat):
            return None
        args = [*self.coordinates, *self.parameters]
        f = sampling.numeric(args, d_mat)
        gen = sampling.rng(f"{self.name}:dissipation")
        pvals = [self.defaults[p] for p in self.parameters]
        n = len(self.coordinates)
        for qv in sampling.sample_configurations(n, 16, gen, self.bounds):
            dv = np.asarray(f(*qv, *pvals), dtype=float).reshape(n, n)
            if not np.all(np.isfinite(dv)):
                continue
            lam = np.linalg.eigvalsh((dv + dv.T) / 2)
            scale = max(1.0, float(np.max(np.abs(dv))))
            if lam[0] < -1e-12 * scale:
                raise ctx.err(
                    ForceError,
                    f"the damping matrix D = d^2 R / d q_dot^2 is not positive semi-definite at "
                    f"{_fmt_point([c.name for c in self.coordinates], qv)} (smallest eigenvalue {lam[0]:.3g}); "
                    "a Rayleigh dissipation function never adds energy",
                    part,
                )
        return sp.ImmutableMatrix(d_mat)

    def _numerically_nonzero(self, column: sp.ImmutableMatrix) -> bool:
        args = [*self.coordinates, *self.parameters]
        f = sampling.numeric(args, column)
        gen = sampling.rng(f"{self.name}:linear")
        pvals = [self.defaults[p] for p in self.parameters]
        for qv in sampling.sample_configurations(len(self.coordinates), 8, gen, self.bounds):
            val = f(*qv, *pvals)
            if np.any(np.abs(val[np.isfinite(val)]) > 1e-12) or not np.all(np.isfinite(val)):
                return True
        return False

    def _mass_defect(
        self, m: np.ndarray, qv: Sequence[float] | np.ndarray, pvals: Sequence[float]
    ) -> tuple[str, float] | None:
        """What is wrong with the mass matrix ``m`` at ``qv`` (sampling.spd_report, and at 60 digits where
        double precision sees it as singular): None, or (verdict, number) with verdict ``ill-conditioned``
        (the scaled condition number), ``ill-conditioned-60`` (the same at 60 digits), ``not finite`` or
        ``not positive definite`` (the smallest eigenvalue)."""
        rep = sampling.spd_report(m)
        if rep.verdict == "ok":
            return None
        if rep.verdict == "ill-conditioned":
            return "ill-conditioned", rep.condition
        if rep.verdict == "not positive definite":
            # Double precision cannot tell a singular M from one whose scaled condition number is
            # above 1/eps (its scaled off-diagonal rounds to 1): look again at 60 digits (issue 33 §3).
            cond = self._mass_condition_precise(qv, pvals)
            if cond is not None:
                return "ill-conditioned-60", cond
        return rep.verdict, rep.min_eigenvalue

    def _check_mass_matrix(self) -> None:
        ctx = self._ctx
        args = [*self.coordinates, *self.parameters]
        f = sampling.numeric(args, self.mechanics.mass_matrix)
        pvals = [self.defaults[p] for p in self.parameters]
        gen = sampling.rng(f"{self.name}:mass")
        names = [c.name for c in self.coordinates]
        shown = shorten(list(self.mechanics.mass_matrix.tolist()), 300)
        for qv in sampling.sample_configurations(len(names), sampling.N_SAMPLES, gen, self.bounds):
            defect = self._mass_defect(f(*qv, *pvals).reshape(len(names), len(names)), qv, pvals)
            if defect is None:
                continue
            verdict, value = defect
            if verdict.startswith("ill-conditioned"):
                precise = " (at 60 digits; double precision sees it as singular)" if verdict.endswith("60") else ""
                raise ctx.err(
                    MassConditioningError,
                    f"the mass matrix M = {shown} is positive definite but ill-conditioned at the default parameters: "
                    f"at {_fmt_point(names, qv)} the condition number of D^-1/2 M D^-1/2 (D = diag M) is "
                    f"{value:.3g}{precise}, above the limit {sampling.COND_LIMIT:g}; "
                    "rescale or decouple the coordinates",
                    "key 'lagrangian'",
                )
            what = "is not finite" if verdict == "not finite" else f"has smallest eigenvalue {value:.3g}"
            raise ctx.err(
                MassMatrixError,
                f"the mass matrix M = {shown} is not symmetric positive definite "
                f"at the default parameters: at {_fmt_point(names, qv)} it {what}",
                "key 'lagrangian'",
            )

    def _mass_condition_precise(self, qv: Sequence[float] | np.ndarray, pvals: Sequence[float]) -> float | None:
        """The condition number of D^-1/2 M D^-1/2 at ``qv`` evaluated at 60 digits, where M is
        positive definite there; None where it is not (or cannot be evaluated)."""
        import mpmath

        sub = {c: sp.Float(repr(float(v)), 60) for c, v in zip(self.coordinates, qv, strict=True)}
        sub |= {p: sp.Float(repr(float(v)), 60) for p, v in zip(self.parameters, pvals, strict=True)}
        n = len(self.coordinates)
        try:
            with mpmath.workdps(60):
                vals = [sp.N(e.xreplace(sub), 60) for e in self.mechanics.mass_matrix]
                if not all(v.is_real and v.is_finite for v in vals):
                    return None
                a = mpmath.matrix(n, n)
                for i in range(n):
                    for j in range(n):
                        a[i, j] = mpmath.mpf(str(vals[i * n + j]))
                d = [a[i, i] for i in range(n)]
                if any(x <= 0 for x in d):
                    return None
                for i in range(n):
                    for j in range(n):
                        a[i, j] = a[i, j] / mpmath.sqrt(d[i] * d[j])
                ev = sorted(mpmath.eigsy(a, eigvals_only=True))
        except (TypeError, ValueError, ZeroDivisionError, ArithmeticError):
            return None
        if not ev[0] > 0:
            return None
        return float(ev[-1] / ev[0])

    def check_parameter_values(
        self, values: Sequence[float], q: Sequence[float] | None = None, where: str = ""
    ) -> None:
        """Hold parameter values given at run time (the command line, the Python API) to the checks the
        model file's defaults pass (issue 33 §2): finite, each Newton guard's restitution in [0, 1], every
        parameter-only subexpression a finite real, and a symmetric positive definite, well-conditioned
        mass matrix at ``q`` (and at the validation's sampled configurations).

        Raises:
            ModelError: a subclass naming the parameter values and what fails.
        """
        ctx = self._ctx
        vals = [float(v) for v in values]
        part = where or "parameter values"
        if len(vals) != len(self.parameters) or not all(np.isfinite(vals)):
            raise ctx.err(SchemaError, f"parameter values must be {len(self.parameters)} finite numbers", part)
        text = ", ".join(f"{p.name} = {v:.6g}" for p, v in zip(self.parameters, vals, strict=True))
        for g in self.guards:
            if g.restitution is None:
                continue
            z = complex(sampling.numeric(list(self.parameters), g.restitution)(*vals))
            e = z.real if z.imag == 0 else float("nan")
            if not 0.0 <= e <= 1.0:
                raise ctx.err(
                    SchemaError,
                    f"guard '{g.name}': restitution {g.restitution} = {e:.6g} at {text} is not in [0, 1]",
                    part,
                )
        exprs = [self.lagrangian, *(g.h for g in self.guards), *(e for g in self.guards for e in g.constraints)]
        for e in exprs:
            bad = sampling.constant_violation(e, self.parameters, vals)
            if bad is not None:
                raise ctx.err(
                    NumericRangeError, f"the subexpression {shorten(bad)} is not a finite real number at {text}", part
                )
        f = sampling.numeric([*self.coordinates, *self.parameters], self.mechanics.mass_matrix)
        names = [c.name for c in self.coordinates]
        gen = sampling.rng(f"{self.name}:mass")
        configs = [*([np.asarray(q, dtype=float)] if q is not None else [])]
        configs += list(sampling.sample_configurations(len(names), sampling.N_SAMPLES, gen, self.bounds))
        for qv in configs:
            defect = self._mass_defect(f(*qv, *vals).reshape(len(names), len(names)), qv, vals)
            if defect is None:
                continue
            verdict, value = defect
            if verdict.startswith("ill-conditioned"):
                what = f"is ill-conditioned (condition number {value:.3g} above {sampling.COND_LIMIT:g})"
            else:
                what = "is not finite" if verdict == "not finite" else f"has smallest eigenvalue {value:.3g}"
            cls = MassConditioningError if verdict.startswith("ill-conditioned") else MassMatrixError
            raise ctx.err(cls, f"at {text} the mass matrix at {_fmt_point(names, qv)} {what}", part)

    # ------------------------------------------------------------------ guards

    def _resolve_guard(self, g: Guard, allowed: set[sp.Symbol]) -> ResolvedGuard:
        part = f"guard '{g.name}'"
        h = self._canon(g.h, allowed, f"{part}, h", GUARD_HINT)
        dh = sp.ImmutableMatrix([[sp.diff(h, qi) for qi in self.coordinates]])
        dh_du = (
            sp.ImmutableMatrix([[sp.diff(h, ui) for ui in self.controls]])
            if self.controls
            else sp.ImmutableMatrix.zeros(1, 0)
        )
        rows = []
        for k, form in enumerate(g.constraints):
            col = self._form_vector(
                form,
                allowed,
                f"{part}, constraints[{k}]",
                ConstraintError,
                FORM_HINT,
            )
            if all(e == 0 for e in col):
                raise self._ctx.err(ConstraintError, f"constraint form {k} is identically zero", part)
            rows.append(list(col))
        n = len(self.coordinates)
        cons = sp.ImmutableMatrix(rows) if rows else sp.ImmutableMatrix.zeros(0, n)
        if g.law not in LAWS:
            raise self._ctx.err(SchemaError, f"unknown law {g.law!r}; use one of {', '.join(LAWS)}", part)
        e: sp.Expr | None = None
        if g.law == "newton":
            if g.restitution is None:
                raise self._ctx.err(SchemaError, "law 'newton' needs a restitution coefficient in [0, 1]", part)
            e = self._canon(
                g.restitution, set(self.parameters), f"{part}, restitution", "the restitution may use parameters only"
            )
            val = float("nan")
            if e.free_symbols <= set(self.parameters):
                z = complex(sampling.numeric(list(self.parameters), e)(*[self.defaults[p] for p in self.parameters]))
                val = z.real if z.imag == 0 else float("nan")
            if not (0.0 <= val <= 1.0):
                raise self._ctx.err(
                    SchemaError, f"restitution {e} = {val:.6g} at the default parameters is not in [0, 1]", part
                )
        elif g.restitution is not None:
            raise self._ctx.err(SchemaError, "a restitution coefficient needs law = 'newton'", part)
        pmap = None
        if g.position_map is not None:
            col = self._form_vector(
                g.position_map,
                set(self.coordinates) | set(self.parameters),
                f"{part}, position_map",
                PositionMapError,
                POSITION_MAP_HINT,
            )
            given = {_name(k) if isinstance(k, str | sp.Symbol) else repr(k) for k in g.position_map}
            pmap = sp.ImmutableMatrix([col[i] if c.name in given else c for i, c in enumerate(self.coordinates)])
        ext = self._resolve_extended(g, part) if g.impact is not None else None
        when = None if g.when is None else self._canon(g.when, allowed, f"{part}, when", GUARD_HINT)
        if ext is not None and (g.law != "energy" or g.restitution is not None or rows):
            raise self._ctx.err(
                SchemaError,
                "a guard with an impact model ([guards.impact]) takes its law from it: drop law, restitution and "
                "constraint forms",
                part,
            )
        return ResolvedGuard(
            name=g.name,
            h=h,
            dh=dh,
            dh_du=dh_du,
            constraints=cons,
            law=g.law,
            restitution=e,
            dh_dt=sp.diff(h, TIME),
            position_map=pmap,
            extended=ext,
            when=when,
        )

    def _resolve_extended(self, g: Guard, part: str) -> ResolvedExtended:
        """Validate a guard's :class:`ExtendedImpact`: new identifiers, a natural kinetic energy with a
        positive definite extended mass matrix at sampled configurations, a contact point in q, q_b."""
        ctx = self._ctx
        imp = g.impact
        assert imp is not None
        where = f"{part}, impact"
        taken = set(self._names)
        names = list(imp.coordinates)
        if not names:
            raise ctx.err(SchemaError, "the impact model needs at least one extra coordinate", where)
        for nm in names:
            why = check_identifier(nm) if isinstance(nm, str) else "must be a string"
            if why or nm in taken or nm.endswith("_dot") or names.count(nm) > 1:
                raise ctx.err(
                    NameConflictError,
                    f"extra coordinate {nm!r} {why or 'clashes with a declared name, a velocity or another one'}",
                    where,
                )
        qb = tuple(real_symbol(nm) for nm in names)
        qbd = tuple(real_symbol(velocity_name(nm)) for nm in names)
        q, qd, p = set(self.coordinates), set(self.velocities), set(self.parameters)
        lag = self._canon(imp.lagrangian, q | qd | set(qb) | set(qbd) | p, f"{where}, lagrangian", IMPACT_HINT)
        vel = [*self.velocities, *qbd]
        mass = sp.ImmutableMatrix(sp.hessian(lag, vel))
        if any(e.free_symbols & set(vel) for e in mass):
            raise ctx.err(
                PositionMapError, "the impact model's kinetic energy is not quadratic in the velocities", where
            )
        if not imp.contact:
            raise ctx.err(SchemaError, "the impact model needs the contact point's coordinates (contact)", where)
        contact = sp.ImmutableMatrix(
            [self._canon(c, q | set(qb) | p, f"{where}, contact", IMPACT_HINT) for c in imp.contact]
        )
        qe = [*self.coordinates, *qb]
        jac = sp.ImmutableMatrix(contact.jacobian(qe))
        # The contact point fixes the extra coordinates (J_b = d(contact)/d(q_b) square and
        # invertible), and the pinned model's mass matrix about it, N^T M_e N with N = [I; -J_b^-1 J_q],
        # is positive definite (M_e itself may be singular: a point mass on massless legs).
        n, k = len(self.coordinates), jac.rows
        if k != len(qb):
            raise ctx.err(
                PositionMapError,
                f"the contact point has {k} coordinates for {len(qb)} extra coordinates: it must fix them "
                "(one contact coordinate per extra coordinate)",
                where,
            )
        f = sampling.numeric([*qe, *self.parameters], sp.Matrix([*mass, *jac]))
        pvals = [self.defaults[s_] for s_ in self.parameters]
        gen = sampling.rng(f"{self.name}:{g.name}:impact")
        ne = len(qe)
        for _ in range(12):
            qv = np.concatenate([gen.uniform(self.bounds[:, 0], self.bounds[:, 1]), np.zeros(len(qb))])
            vals = np.asarray(f(*qv, *pvals), dtype=float).reshape(-1)
            mv, jv = vals[: ne * ne].reshape(ne, ne), vals[ne * ne :].reshape(k, ne)
            ok = bool(np.all(np.isfinite(vals))) and abs(np.linalg.det(jv[:, n:])) > 1e-12
            if ok:
                null = np.vstack([np.eye(n), -np.linalg.solve(jv[:, n:], jv[:, :n])])
                try:
                    np.linalg.cholesky(null.T @ mv @ null)
                except np.linalg.LinAlgError:
                    ok = False
            if not ok:
                raise ctx.err(
                    PositionMapError,
                    "the impact model is singular at a sampled configuration "
                    f"({_fmt_point([c.name for c in qe], qv)}): the contact point must fix the extra coordinates "
                    "and the mass matrix about it must be positive definite",
                    where,
                )
        return ResolvedExtended(qb, qbd, mass, contact, jac)

    def _check_position_map(self, g: ResolvedGuard) -> None:
        """The position map takes points of the guard into the admissible side of every guard
        (h <= GUARD_TOL (1 + max|q|) after it, a start on a guard is fine): checked at the points of
        the zero set that the regularity check's Newton projection finds."""
        if g.position_map is None:
            return
        ctl = [*self.controls, *((self.time,) if self.time is not None else ())]
        args = [*self.coordinates, *ctl, *self.parameters]
        hf = sampling.numeric(args, g.h)
        gf = sampling.numeric(args, g.dh)
        rf = sampling.numeric([*self.coordinates, *self.parameters], g.position_map)
        others = [(o.name, sampling.numeric(args, o.h)) for o in self.guards]
        pvals = [self.defaults[p] for p in self.parameters]
        zero = np.zeros(len(ctl))
        gen = sampling.rng(f"{self.name}:{g.name}:position_map")
        names = [c.name for c in self.coordinates]
        for qv in sampling.sample_configurations(len(names), sampling.N_SAMPLES, gen, self.bounds):
            z = sampling.project_to_zero_set(
                lambda x: float(hf(*x, *zero, *pvals)), lambda x: gf(*x, *zero, *pvals).reshape(-1), qv
            )
            if z is None:
                continue
            image = np.asarray(rf(*z, *pvals), dtype=float).reshape(-1)
            if not np.all(np.isfinite(image)):
                continue
            for oname, of in others:
                hv = float(of(*image, *zero, *pvals))
                if hv >= GUARD_TOL_MAP * (1.0 + float(np.max(np.abs(image)))):
                    raise self._ctx.err(
                        PositionMapError,
                        f"the position map takes the guard point {_fmt_point(names, z)} to "
                        f"{_fmt_point(names, image)}, beyond guard '{oname}' (h = {hv:.3g} > 0): after the impact "
                        "the state must be on the admissible side (h <= 0) of every guard",
                        f"guard '{g.name}'",
                    )

    def _check_period(self, period: ExprLike, timed: Sequence[sp.Expr]) -> sp.Expr:
        """The declared period: an expression in the parameters, positive and finite at the
        defaults, under which every time-dependent guard, constraint form and force is periodic
        (checked at 12 sampled points, relative 1e-9)."""
        ctx, part = self._ctx, "key 'period'"
        if self.time is None:
            raise ctx.err(
                SchemaError, "a period is declared but no guard, constraint form or force uses the time t", part
            )
        value = self._canon(period, set(self.parameters), part, "the period may use parameters only")
        pvals = [self.defaults[p] for p in self.parameters]
        z = complex(sampling.numeric(list(self.parameters), value)(*pvals))
        tv = z.real if z.imag == 0 else float("nan")
        if not (np.isfinite(tv) and tv > 0.0):
            raise ctx.err(SchemaError, f"the period {value} = {tv:.6g} at the default parameters is not positive", part)
        args = [*self.coordinates, *self.velocities, *self.controls, TIME, *self.parameters]
        gen = sampling.rng(f"{self.name}:period")
        n, nu = len(self.coordinates), len(self.controls)
        pts = [
            (gen.uniform(self.bounds[:, 0], self.bounds[:, 1]), gen.normal(size=n), gen.uniform(-0.5, 0.5, nu))
            for _ in range(12)
        ]
        for e in timed:
            if TIME not in e.free_symbols:
                continue
            f = sampling.numeric(args, e)
            for k, (qv, vv, uv) in enumerate(pts):
                t0 = gen.uniform(0.0, tv) + k * tv
                a, b = complex(f(*qv, *vv, *uv, t0, *pvals)), complex(f(*qv, *vv, *uv, t0 + tv, *pvals))
                if not (np.isfinite(a) and np.isfinite(b)):
                    continue
                if abs(a - b) > 1e-9 * (1.0 + abs(a)):
                    raise ctx.err(
                        SchemaError,
                        f"{shorten(e)} is not periodic in t with the declared period {value} = {tv:.6g}: "
                        f"it is {a.real:.6g} at t = {t0:.6g} and {b.real:.6g} one period later",
                        part,
                    )
        return value

    def _check_guard(self, g: ResolvedGuard) -> None:
        ctx = self._ctx
        part = f"guard '{g.name}'"
        names = [c.name for c in self.coordinates]
        if not g.h.free_symbols & set(self.coordinates):
            raise ctx.err(GuardError, f"h = {g.h} does not depend on the coordinates ({', '.join(names)})", part)
        if all(e == 0 for e in g.dh):
            raise ctx.err(GuardError, f"dh vanishes identically for h = {g.h}, so zero is not a regular value", part)
        n = len(names)
        k = g.constraints.rows
        if k + 1 > n:
            raise ctx.err(
                ConstraintError,
                f"{k} constraint forms together with dh exceed the {n} coordinates, so they are linearly dependent",
                part,
            )
        # The time is sampled like a control (t = 0 is its nominal value): a moving guard's
        # regularity holds at every instant.
        ctl = [*self.controls, *((self.time,) if self.time is not None else ())]
        args = [*self.coordinates, *ctl, *self.parameters]
        hf = sampling.numeric(args, g.h)
        gf = sampling.numeric(args, g.dh)
        cf = sampling.numeric(args, g.constraints) if k else None
        pvals = [self.defaults[p] for p in self.parameters]
        gen = sampling.rng(f"{self.name}:{g.name}:guard")
        starts = sampling.sample_configurations(n, sampling.N_SAMPLES, gen, self.bounds)
        self._check_somewhere_finite(g.h, [*self.coordinates], part, "h =")
        if self.controls:
            # u = 0 is the nominal control: validation, the Poincare section and the generated
            # code's defaults evaluate guards there, so h and dh must be finite at u = 0.
            zero_u = np.zeros(len(ctl))
            probe = sampling.sample_configurations(n, 12, sampling.rng(f"{self.name}:{g.name}:u0"), self.bounds)
            if not any(
                np.isfinite(float(hf(*qv, *zero_u, *pvals))) and np.all(np.isfinite(gf(*qv, *zero_u, *pvals)))
                for qv in probe
            ):
                raise ctx.err(
                    GuardError,
                    f"h = {shorten(g.h)} or dh is not finite at the nominal controls "
                    f"{', '.join(c.name for c in self.controls)} = 0 at any of 12 sampled configurations; "
                    "a guard must be defined at u = 0 (do not divide by a control)",
                    part,
                )
        typical = [float(np.linalg.norm(gf(*qv, *np.zeros(len(ctl)), *pvals))) for qv in starts]
        typical_norm = float(np.nanmedian(typical)) if typical else 1.0
        if not np.isfinite(typical_norm) or typical_norm == 0.0:
            typical_norm = 1.0
        found = 0
        for idx, qv in enumerate(starts):
            uv = np.zeros(len(ctl)) if idx % 2 == 0 else gen.uniform(-0.5, 0.5, len(ctl))

            def hq(x: np.ndarray, uv: np.ndarray = uv) -> float:
                return float(hf(*x, *uv, *pvals))

            def gq(x: np.ndarray, uv: np.ndarray = uv) -> np.ndarray:
                return gf(*x, *uv, *pvals).reshape(-1)

            z = sampling.project_to_zero_set(hq, gq, qv)
            if z is None:
                continue
            found += 1
            grad = gq(z)
            ctrl = f" with {_fmt_point([c.name for c in ctl], uv)}" if ctl else ""
            if not np.all(np.isfinite(grad)) or float(np.linalg.norm(grad)) <= sampling.REGULAR_TOL * typical_norm:
                raise ctx.err(
                    GuardError,
                    f"zero is not a regular value of h = {g.h}: dh vanishes on the zero set at {_fmt_point(names, z)}{ctrl}",
                    part,
                )
            if cf is not None:
                forms = cf(*z, *uv, *pvals).reshape(k, n)
                if not np.all(np.isfinite(forms)):
                    continue
                if sampling.rank_deficient(forms):
                    raise ctx.err(
                        ConstraintError,
                        f"the constraint forms {g.constraints.tolist()} are linearly dependent at {_fmt_point(names, z)}{ctrl}",
                        part,
                    )
                if sampling.rank_deficient(np.vstack([grad.reshape(1, n), forms])):
                    raise ctx.err(
                        ConstraintError,
                        f"the constraint forms {g.constraints.tolist()} are dependent on dh = {list(g.dh)} on the guard, "
                        f"at {_fmt_point(names, z)}{ctrl}; a form along dh vanishes after projection onto the guard",
                        part,
                    )
        # The sign convention: the admissible side is h < 0 (impact when h reaches 0 from below). Many
        # walking papers write the opposite (foot height h > 0); a guard that has a zero set but is
        # positive everywhere in the domain is almost surely written that way, and would make every
        # state "beyond the guard". (Without a zero set the warning below applies.)
        values = [float(hf(*qv, *np.zeros(len(ctl)), *pvals)) for qv in starts]
        if found and values and all(np.isfinite(v) and v > 0 for v in values):
            raise ctx.err(
                GuardError,
                f"h = {shorten(g.h)} is positive at all {len(values)} sampled configurations of the domain; "
                "impactgen's convention is h < 0 on the admissible side (the impact happens when h reaches 0 "
                "from below): if h > 0 is your admissible side, write h with the opposite sign, or set [domain] "
                "to where the motion happens",
                part,
            )
        if found == 0:
            self.warnings.append(
                f"guard '{g.name}': no point of the zero set h = 0 was found near the sampled configurations "
                "at the default parameters; regularity and constraint independence were not checked"
            )

    # -------------------------------------------------------------- symmetries

    def _check_symmetries(self) -> None:
        """Fill :attr:`invariance`; a non-invariant L or guard is a warning, not an error."""
        if not self._symmetry_input:
            return
        args = [*self.coordinates, *self.velocities, *self.controls, *self.parameters]
        pvals = [self.defaults[p] for p in self.parameters]
        gen = sampling.rng(f"{self.name}:symmetry")
        n, nu = len(self.coordinates), len(self.controls)
        pts = [
            (gen.uniform(self.bounds[:, 0], self.bounds[:, 1]), gen.normal(size=n), gen.uniform(-0.5, 0.5, nu))
            for _ in range(12)
        ]
        for data in self.symmetries:
            flags: dict[str, bool] = {}
            checks = [("lagrangian", "the Lagrangian", data.lagrangian_variation)]
            checks += [(g, f"guard '{g}'", v) for g, v in data.guard_variations]
            for key, what, variation in checks:
                flags[key] = True
                if variation == 0:
                    continue
                f = sampling.numeric(args, variation)
                worst = max(abs(float(f(*qv, *vv, *uv, *pvals))) for qv, vv, uv in pts)
                if not np.isfinite(worst) or worst > 1e-9:
                    flags[key] = False
                    self.warnings.append(
                        f"symmetry '{data.name}' does not leave {what} invariant "
                        f"(its variation along the generator is {variation}); its momentum map is not conserved"
                    )
            self.invariance[data.name] = flags

    @cached_property
    def symmetries(self) -> tuple[SymmetryData, ...]:
        """Momentum map, locked inertia and connection of each declared symmetry."""
        guards = [(g.name, g.h) for g in self.guards]
        return tuple(self.mechanics.symmetry(name, xi, self.lagrangian, guards) for name, xi in self._symmetry_input)

    # ----------------------------------------------------------------- access

    def guard(self, name: str) -> ResolvedGuard:
        """The guard called ``name``."""
        for g in self.guards:
            if g.name == name:
                return g
        raise KeyError(f"model '{self.name}' has no guard {name!r}; guards are {[g.name for g in self.guards]}")

    def symbol(self, name: str) -> sp.Symbol:
        """The canonical symbol of a declared name (coordinate, velocity, control, control rate or parameter)."""
        return self._names[name]

    @property
    def parameter_values(self) -> list[float]:
        """Default parameter values in parameter-vector order."""
        return [self.defaults[p] for p in self.parameters]

    def parameters_with(self, **changes: float) -> list[float]:
        """The parameter vector: the defaults, with ``changes`` (parameter name -> value) applied.

        Raises:
            KeyError: a name in ``changes`` is not a parameter of the model.
        """
        values = {p.name: v for p, v in self.defaults.items()}
        unknown = sorted(set(changes) - set(values))
        if unknown:
            raise KeyError(f"model '{self.name}' has no parameter {unknown[0]!r}; parameters are {list(values)}")
        values.update(changes)
        return [values[p.name] for p in self.parameters]

    def canonical(self) -> dict[str, Any]:
        """A JSON-serialisable canonical description (SymPy ``srepr`` of every expression)."""
        return {
            "name": self.name,
            "coordinates": list(self._spec.coordinates),
            "controls": list(self._spec.controls),
            "parameters": [[n, v] for n, v in self._spec.parameters],
            "lagrangian": sp.srepr(self.lagrangian),
            "guards": [
                {
                    "name": g.name,
                    "h": sp.srepr(g.h),
                    "constraints": sp.srepr(g.constraints),
                    "law": g.law,
                    "restitution": None if g.restitution is None else sp.srepr(g.restitution),
                    # only when present, so that the hashes of other models are unchanged
                    **({"position_map": sp.srepr(g.position_map)} if g.position_map is not None else {}),
                    **({"when": sp.srepr(g.when)} if g.when is not None else {}),
                    **(
                        {
                            "impact": [
                                [c.name for c in g.extended.coordinates],
                                sp.srepr(g.extended.mass),
                                sp.srepr(g.extended.contact),
                            ]
                        }
                        if g.extended is not None
                        else {}
                    ),
                }
                for g in self.guards
            ],
            "symmetries": [{"name": n, "generator": sp.srepr(xi)} for n, xi in self._symmetry_input],
            **({"domain": self.bounds.tolist()} if np.any(self.bounds != [-1.5, 1.5]) else {}),
            # Only when present, so that the hashes of models without them are unchanged.
            **({"forces": sp.srepr(self.forces)} if any(e != 0 for e in self.forces) else {}),
            **({"dissipation": sp.srepr(self.dissipation)} if self.dissipation != 0 else {}),
            **({"period": sp.srepr(self.period)} if self.period is not None else {}),
            **({"surfaces": [srf.canonical() for srf in self.surfaces.values()]} if self.surfaces else {}),
        }

    @cached_property
    def hash(self) -> str:
        """SHA-256 of :meth:`canonical`; identical models have identical hashes."""
        blob = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def __repr__(self) -> str:
        return f"ImpactModel({self.name!r}, coordinates={[c.name for c in self.coordinates]}, guards={[g.name for g in self.guards]})"

    def _repr_markdown_(self) -> str:
        """A summary table for Jupyter: the coordinates, controls, parameters, the Lagrangian, the
        forces and every guard with its law (expressions as LaTeX, long ones shortened)."""

        def tex(e: sp.Expr) -> str:
            text = sp.latex(e)
            return f"${text}$" if len(text) <= REPR_LATEX_MAX else f"({dag_ops([e])} operations; `impactgen show`)"

        rows = [
            ("coordinates", ", ".join(f"${sp.latex(c)}$" for c in self.coordinates)),
            ("controls", ", ".join(f"${sp.latex(u)}$" for u in self.controls) or "none"),
            ("parameters", ", ".join(f"${sp.latex(s)}$ = {v:g}" for s, v in self.defaults.items())),
            ("Lagrangian", "$L = $ " + tex(self.lagrangian)),
        ]
        if not self.mechanics.is_conservative:
            rows.append(("forces", "non-conservative forces or damping act in flight"))
        for g in self.guards:
            law = "plastic (extended impact model)" if g.extended is not None else g.law
            extra = f", restitution ${sp.latex(g.restitution)}$" if g.restitution is not None else ""
            rows.append((f"guard `{g.name}`", f"$h = $ {tex(g.h)} ({law} law{extra})"))
        if self.time is not None:
            rows.append(("time", "guards, forms or forces read $t$"))
        body = "\n".join(f"| {k} | {v} |" for k, v in rows)
        head = f"**{self.name}**" + (f": {self.description}" if self.description else "")
        return f"{head}\n\n| | |\n|---|---|\n{body}\n"


def ctx_err(ctx: FileContext, cls: type[ModelError], msg: str, part: str | None = None) -> ModelError:
    """``ctx.err`` as a function (for helpers that hold only the context)."""
    return ctx.err(cls, msg, part)


def check_names(
    coordinates: Sequence[str], controls: Sequence[str], parameters: Sequence[str], ctx: FileContext
) -> None:
    """Validate declared names: identifiers, no duplicates, no clash with velocities.

    Raises:
        SchemaError: the coordinate list is empty or a name is not a string.
        NameConflictError: a name is invalid, reserved, or used twice.
    """
    if not coordinates:
        raise ctx.err(SchemaError, "the coordinate list is empty; declare at least one coordinate", "key 'coordinates'")
    seen: dict[str, str] = {}
    for kind, names in (("coordinates", coordinates), ("controls", controls), ("parameters", parameters)):
        for n in names:
            if not isinstance(n, str):
                raise ctx.err(SchemaError, f"names must be strings, got {n!r}", f"key '{kind}'")
            why = check_identifier(n)
            if why:
                raise ctx.err(NameConflictError, f"name {n!r} {why}", f"key '{kind}'")
            if n.endswith("_dot"):
                raise ctx.err(
                    NameConflictError,
                    f"name {n!r} ends in '_dot', which is reserved for velocities and control rates",
                    f"key '{kind}'",
                )
            if n == TIME.name:
                raise ctx.err(
                    NameConflictError,
                    "name 't' is reserved for the time (guards, constraint forms and forces may use it)",
                    f"key '{kind}'",
                )
            if n in seen:
                where = "twice in" if seen[n] == kind else f"in both {seen[n]} and"
                raise ctx.err(NameConflictError, f"name {n!r} is declared {where} {kind}", f"key '{kind}'")
            seen[n] = kind

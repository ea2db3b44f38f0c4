"""Function specs: language-neutral descriptions of every function impactgen emits.

A :class:`FunctionSpec` names a function, its ordered inputs (each an array of
symbols) and outputs (each an array of expressions), its documentation and the
equation it implements.  Emitters (``impactgen.runtime.codegen``: C and CasADi) print
the expressions and lay them out with templates; nothing here prints code.

Kinds (the control flow an emitter wraps around the expressions):

* ``expr``: outputs are closed-form expressions of the inputs; ``checks``
  (expression, status) pairs return ``status`` when the expression is <= 0
  (e.g. the reset's on-guard condition GUARD_TOL - |h| / (1 + max|q|) > 0 and its
  impact condition sigma^- > 0, paper 1 eq. 2).

Tolerances (:mod:`derive.tolerances`) reach the generated code from here only:
``NAME_tolerances`` (:func:`tolerances_spec`) returns (GUARD_TOL, GRAZING_TOL) and
the flight and Poincaré code calls it; the resets' and Poincaré maps' on-guard
checks print the same constant into their check expressions.
* ``flight``: closed-form flight (:mod:`derive.flight`): for each candidate
  guard the coefficients of h(q(t), u) in t, (c0, c1, c2) for degrees 0 to 2 (a
  guard linear in t, such as a vertical wall under gravity, has c2 = 0; paper 2,
  Appendix, for the quadratic) and (c0, ..., c_d) for degrees 3 to
  MAX_POLY_DEGREE (a circle or an ellipse under gravity: d = 4), whose first
  contact the emitted code finds by root isolation (:mod:`derive.polyroots`);
  the first upward crossing t* is found at run time and the outputs are
  expressions in the inputs and the time symbol ``t``.
* ``poincare``: one Poincaré step from the section of a guard back to it
  (:mod:`derive.poincare`): the lift z0(x, u_prev) is an intermediate
  ``stage``, the flight is as for ``flight`` (in z0), and the outputs (the
  reduced post-impact state, or its Jacobians) are expressions in the inputs,
  z0 and t.  The Jacobians are derived symbolically with t as an independent
  symbol and the implicit function theorem dt/dw = -(dH/dw)/(dH/dt) for the hit
  condition H(w, t) = h(q(t; z0(w)), u) = 0.

Transforms return new specs and leave the original unchanged (as SymForce's
``with_jacobians``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import sympy as sp

from derive import surfaces
from derive.budget import boundary, derivation_error, step_error
from derive.derivation import Derivation, derivation
from derive.errors import ModelError, UnsupportedModelError
from derive.flight import ClosedFormFlow, flow_reads_controls, flow_reads_time
from derive.forward import ForwardJacobian, forward_jacobian
from derive.impact import ResetLaw, derive_reset
from derive.linsolve import RuntimeSolve, SolvedProgram, runtime_solve, solved_jacobian_program
from derive.model import ImpactModel
from derive.poincare import make_section
from derive.polyroots import MAX_POLY_DEGREE
from derive.size import dag_ops
from derive.tolerances import GRAZING_TOL, GUARD_TOL, on_guard_margin, symbolic_relative_guard_value


@dataclass(frozen=True)
class Input:
    """An input array: its C name, its symbols in order, and a description."""

    name: str
    symbols: tuple[sp.Symbol, ...]
    doc: str

    @property
    def size(self) -> int:
        return len(self.symbols)


@dataclass(frozen=True)
class Output:
    """An output array: its C name, its expressions (row-major for matrices), and a description."""

    name: str
    exprs: tuple[sp.Expr, ...]
    doc: str
    shape: tuple[int, int] = (0, 0)
    length: int = -1  # for outputs computed at run time (no expressions): their size

    @property
    def size(self) -> int:
        return len(self.exprs) if self.length < 0 else self.length


@dataclass(frozen=True)
class Candidate:
    """A guard a flight may reach: its index and the coefficients of h(q(t), u) in t.

    ``h`` is the *relative* guard value at the start, h(q0, u) / (1 + max_i |q0_i|)
    (:func:`derive.tolerances.symbolic_relative_guard_value`), which the emitted code
    compares with GUARD_TOL (on the guard iff |h| < GUARD_TOL, beyond iff h >= GUARD_TOL).
    """

    index: int
    guard: str
    coeffs: tuple[sp.Expr, ...]  # (c0, c1, c2) for degrees <= 2, (c0, ..., c_d) for d >= 3
    h: sp.Expr

    @property
    def degree(self) -> int:
        """2 for the closed-form quadratic (degrees 0-2), d >= 3 for root isolation (derive/polyroots.py)."""
        return len(self.coeffs) - 1


@dataclass(frozen=True)
class GuardImpact:
    """What the numerical impact map needs of one guard at a hit z = (q, q_dot^-): the reset's
    checks and q_dot^+, dh/dq (n) and dh/du (n_u) for the saltation through the impact time, and
    d q_dot^+ / d(q, q_dot^-, u, u_dot) as straight-line code (:mod:`derive.forward`; through the
    reset's runtime solve, :func:`derive.linsolve.solved_jacobian_program`, its solve reusing the
    value's factor)."""

    guard: str
    checks: tuple[tuple[sp.Expr, str], ...]
    qd_plus: tuple[sp.Expr, ...]
    dh: tuple[sp.Expr, ...]
    hu: tuple[sp.Expr, ...]
    jacobian: SolvedProgram
    rates: tuple[sp.Symbol, ...] = ()  # the model's control rates u_dot (the reset's ud)
    solves: tuple[RuntimeSolve, ...] = ()  # the reset's runtime solve (derive/linsolve.py), before qd_plus
    ht: tuple[sp.Expr, ...] = ()  # a model in t: dh/dt, the guard's own motion (the saltation's rate)
    # a position map (issue 16 §3): q+ = R(q) (n) and dR/dq (n x n, row-major); qd_plus and its
    # jacobian are then the relabelled velocities dR/dq q_dot^+
    q_plus: tuple[sp.Expr, ...] = ()
    q_jacobian: tuple[sp.Expr, ...] = ()


@dataclass(frozen=True)
class FunctionSpec:
    """One emitted function.

    Attributes:
        name: the full C symbol (``{model}_{guard}_{what}``).
        kind: ``expr``, ``flight`` or ``poincare`` (see the module docstring).
        inputs: ordered input arrays.
        outputs: output arrays.
        doc: one-paragraph description.
        equation: the equation it implements (paper references).
        checks: (expression, status) pairs; the status is returned when the expression is <= 0.
        t: the flight-time symbol (flight and poincare kinds).
        candidates: guards a flight may reach (flight and poincare kinds).
        target: for poincare, the index of the guard the step must reach.
        stage: for poincare, intermediate (symbol, expression) assignments (the lift z0).
        post_checks: checks evaluated after the flight (in t), e.g. the approach condition.
        batch: also emit a ``_batch`` variant looping over rows.
        reports_guard: a first-guard flight, which also returns the index of the guard reached.
        mass, forcing: kind ``solve`` (and ``rk_flight`` with a dense M): M (row-major) and F of
            M q_ddot = F, solved at run time by a small Cholesky factorisation.
        rhs: kind ``rk_flight``: the accelerations q_ddot(q, q_dot) when they are in closed form.
        guard_h: kind ``rk_flight``: every guard's h(q, u).
        at_hit: flight and poincare kinds with several candidates: per candidate (index, relative
            guard value h(q(t), u) / (1 + max|q(t)|), rate dh(q(t)) q_dot(t)) at the hit time t; a hit
            that is also on another candidate it approaches is IMPACTGEN_SIMULTANEOUS.
        variational: kind ``rk_flight``: the variational equations' pieces, d(accelerations)/dz
            (closed-form accelerations) or d(M, F)/dz (a dense M), z = (q, q_dot), as straight-line
            code; the generated code forms da/dz = M^{-1} (dF/dz - dM/dz a).
        impacts: kind ``rk_flight``: every guard's :class:`GuardImpact` (the C impact map).
        solves: kind ``expr``: linear solves done at run time before the outputs (a reset law's
            X = M^{-1} [dh^T | C^T], :mod:`derive.linsolve`); the outputs read their placeholders.
        flow_controls: kind ``rk_flight``: the controls appear in the forcing (actuator inputs in
            ``[forces]``, held over a flight), so the right-hand side reads u and the variational
            equations also differentiate with respect to u (columns 2n .. 2n + n_u of ``variational``),
            which the impact map integrates as the sensitivities S' = Df S + df/du.
        timed: kind ``rk_flight``: the model reads the time t (issue 16 §2): the integrated state
            carries the clock z[2n] = t (z' = (q_dot, q_ddot, 1)), the variational equations
            differentiate with respect to it (column 2n, before the controls), the flight takes t0,
            and the impact map's full state is (q, q_dot, t).
        guard_when: kind ``rk_flight``: per guard, its condition (issue 16 §3) or None: a crossing
            of h = 0 is an impact only where the condition is > 0, and a start where it is not is
            neither on nor beyond the guard.
    """

    name: str
    kind: str
    inputs: tuple[Input, ...]
    outputs: tuple[Output, ...]
    doc: str
    equation: str
    checks: tuple[tuple[sp.Expr, str], ...] = ()
    t: sp.Symbol | None = None
    candidates: tuple[Candidate, ...] = ()
    target: int | None = None
    stage: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()
    post_checks: tuple[tuple[sp.Expr, str], ...] = ()
    batch: bool = False
    reports_guard: bool = field(default=False)
    mass: tuple[sp.Expr, ...] = ()
    forcing: tuple[sp.Expr, ...] = ()
    rhs: tuple[sp.Expr, ...] = ()
    guard_h: tuple[sp.Expr, ...] = ()
    at_hit: tuple[tuple[int, sp.Expr, sp.Expr], ...] = ()
    variational: ForwardJacobian | None = None
    impacts: tuple[GuardImpact, ...] = ()
    solves: tuple[RuntimeSolve, ...] = ()
    flow_controls: bool = False
    timed: bool = False
    guard_when: tuple[sp.Expr | None, ...] = ()

    def with_batch(self) -> FunctionSpec:
        """The same spec, also emitted as a row-major batch function."""
        return replace(self, batch=True)

    def op_count(self) -> int:
        """Operations in the outputs (and the runtime solves' M and right-hand sides), each distinct
        subexpression once (:func:`derive.size.dag_ops`)."""
        solved = (e for s in self.solves for e in (*s.matrix, *s.rhs))
        return dag_ops([*(e for o in self.outputs for e in o.exprs), *solved])


def _inputs(model: ImpactModel, names: str) -> tuple[Input, ...]:
    """Standard inputs by letter: q, d (q_dot), m (qd_minus), u, r (u_dot), t (the time), p."""
    table = {
        "q": Input("q", model.coordinates, f"({len(model.coordinates)}) coordinates"),
        "d": Input("qd", model.velocities, f"({len(model.velocities)}) velocities"),
        "m": Input("qd_minus", model.velocities, f"({len(model.velocities)}) pre-impact velocities"),
        "u": Input("u", model.controls, f"({len(model.controls)}) controls (NULL if none)"),
        "r": Input("ud", model.control_rates, f"({len(model.controls)}) control rates u_dot (NULL if none)"),
        "p": Input("p", model.parameters, f"({len(model.parameters)}) parameters"),
        "t": Input("t", (model.time,) if model.time is not None else (), "(1) the time t"),
    }
    return tuple(table[c] for c in names)


#: Seconds allowed for all the function specs of one model (a backstop: see derive.budget).
SPECS_SECONDS = 300.0


def model_specs(model: ImpactModel | Derivation) -> list[FunctionSpec]:
    """Every function emitted for a model, in a stable order, kept on the model's
    :class:`~derive.derivation.Derivation` (formed once per model).

    This is a boundary of :mod:`derive`: a failure that is not a :class:`ModelError` becomes a
    :class:`DerivationError` naming the model, and the whole step has a :data:`SPECS_SECONDS` budget.

    Raises:
        ModelError: a subclass naming the part (UnsupportedModelError for what is not supported yet,
            BudgetExceededError, DerivationError).
    """
    d = derivation(model)
    model = d.model

    def overrun(seconds: float) -> ModelError:
        return step_error(
            seconds, model=model.name, part="code generation", what="forming the function specs", source=model.source
        )

    with boundary(
        lambda exc: derivation_error(
            "forming the function specs", exc, model=model.name, part="code generation", source=model.source
        ),
        seconds=SPECS_SECONDS,
        overrun=overrun,
    ):
        return list(d.memo("specs", lambda: _model_specs(d)))


def _model_specs(d: Derivation) -> list[FunctionSpec]:
    model = d.model
    specs = [tolerances_spec(model), eom_spec(model), energy_spec(model)]
    for g in model.guards:
        specs.append(guard_h_spec(model, g.name))
        specs.extend(contact_point_specs(model, g.name))
        specs.append(reset_spec(d.resets[g.name], model).with_batch())
    flow = d.flow
    if flow is None:
        # (Derivation.closed_form: a model in the time t always flies numerically, its functions
        # read the clock; so does a model with a guard condition, whose event loop passes over
        # crossings where it fails)
        specs.append(rk_flight_spec(model))
    else:
        for g in model.guards:
            specs.append(flight_spec(model, flow, g.name))
        specs.append(flight_spec(model, flow, None))
        for g in model.guards:
            if g.position_map is not None:
                continue  # a relabelled section: the Python map (derive.poincare.PoincareMap)
            try:
                make_section(model, g.name)
            except ModelError:  # a guard not linear in any coordinate has no reduced section
                continue
            specs.extend(poincare_specs(model, flow, g.name))
    for g in model.guards:
        specs.extend(contact_specs(model, g.name))
    return specs


def tolerances_spec(model: ImpactModel) -> FunctionSpec:
    """``NAME_tolerances``: the constants of :mod:`derive.tolerances`, read by the generated flights."""
    return FunctionSpec(
        name=f"{model.name}_tolerances",
        kind="expr",
        inputs=(),
        outputs=(
            Output(
                "tol",
                (sp.Float(GUARD_TOL), sp.Float(GRAZING_TOL)),
                "(2) GUARD_TOL (on a guard iff |h| / (1 + max|q|) < GUARD_TOL, beyond it iff >= GUARD_TOL) and "
                "GRAZING_TOL (a contact with normal rate <= GRAZING_TOL (1 + |c1| + 2 sqrt|c0 c2|) is grazing)",
            ),
        ),
        doc="The guard and grazing tolerances that every generated function uses (derive/tolerances.py).",
        equation="on guard: |h(q, u)| < GUARD_TOL (1 + max|q|); grazing: dh/dt <= GRAZING_TOL S (README)",
    )


def _time(model: ImpactModel) -> str:
    """The input letter of the time for a model in t (after the controls and their rates), else ''."""
    return "t" if model.time is not None else ""


def eom_spec(model: ImpactModel) -> FunctionSpec:
    mech = model.mechanics
    acc = mech.accelerations
    n = len(model.coordinates)
    ins = _inputs(
        model, "qd" + ("u" if flow_reads_controls(model) else "") + ("t" if flow_reads_time(model) else "") + "p"
    )
    if acc is None:
        # Dense M beyond the symbolic-solve size: M q_ddot = F solved numerically (Cholesky).
        return FunctionSpec(
            name=f"{model.name}_eom",
            kind="solve",
            inputs=ins,
            outputs=(Output("qdd", (), f"({n}) accelerations q_ddot", length=n),),
            doc="Accelerations of the flow between impacts, from a Cholesky solve of M(q) q_ddot = F.",
            equation="M(q) q_ddot = -c(q, q_dot) - grad V(q) (Euler–Lagrange)",
            mass=tuple(mech.mass_matrix),
            forcing=tuple(mech.forcing),
        )
    return FunctionSpec(
        name=f"{model.name}_eom",
        kind="expr",
        inputs=ins,
        outputs=(Output("qdd", tuple(acc), f"({len(acc)}) accelerations q_ddot"),),
        doc="Accelerations of the flow between impacts.",
        equation="M(q) q_ddot + c(q, q_dot) + grad V(q) = 0 (Euler–Lagrange; paper 1 §V)",
    )


def energy_spec(model: ImpactModel) -> FunctionSpec:
    return FunctionSpec(
        name=f"{model.name}_energy",
        kind="expr",
        inputs=_inputs(model, "qdp"),
        outputs=(Output("E", (model.mechanics.energy,), "(1) energy E = T + V"),),
        doc="Total energy.",
        equation="E = 1/2 q_dot^T M(q) q_dot + V(q) (paper 1, E_L)",
    )


def guard_h_spec(model: ImpactModel, guard: str) -> FunctionSpec:
    g = model.guard(guard)
    return FunctionSpec(
        name=f"{model.name}_{guard}_h",
        kind="expr",
        inputs=_inputs(model, "qu" + _time(model) + "p"),
        outputs=(Output("h", (g.h,), "(1) guard value; impacts happen when h reaches 0 from h < 0"),),
        doc=f"Guard function of '{guard}'.",
        equation="h(q, u) (paper 1, eq. 2)",
    )


def contact_point_specs(model: ImpactModel, guard: str) -> list[FunctionSpec]:
    """``NAME_GUARD_foot`` for a guard derived from a contact with a curved surface
    (derive.surfaces; a guard reading one distance function): the foot point's parameter s, the
    foot point, the unit normal and the unit tangent there (derive/surfaces.py (S1)-(S2))."""
    g = model.guard(guard)
    contacts = surfaces.contacts_in(g.h)
    if len(contacts) != 1:
        return []
    name, (s, X, Y, nx, ny, tx, ty) = contacts[0]
    return [
        FunctionSpec(
            name=f"{model.name}_{guard}_foot",
            kind="expr",
            inputs=_inputs(model, "qp"),
            outputs=(
                Output("s", (s,), f"(1) the foot parameter on surface '{name}' (the nearest point)"),
                Output("point", (X, Y), "(2) the foot point r(s)"),
                Output("normal", (nx, ny), "(2) the unit normal n(s) there, towards the body"),
                Output("tangent", (tx, ty), "(2) the unit tangent r'(s)/|r'(s)| there"),
            ),
            doc=f"The contact of guard '{guard}' with surface '{name}': the foot point of the body's centre.",
            equation="(c - r(s)) . r'(s) = 0 (derive/surfaces.py, S1); n = (-Y', X')/|r'|",
        )
    ]


def reset_spec(law: ResetLaw, model: ImpactModel) -> FunctionSpec:
    ref = {
        "elastic": "paper 1 eq. (4)",
        "moving": "paper 1 eq. (5)/(10)",
        "constrained": "paper 1 Def. 4, eqs. (9)-(10)",
        "extended": "the plastic impact of the guard's extended model (README: Walkers)",
    }[law.kind]
    n = len(law.qd_plus)
    if law.q_plus is None:
        outputs: tuple[Output, ...] = (Output("qd_plus", tuple(law.qd_plus), f"({n}) post-impact velocity, {ref}"),)
        what = "q_dot^+ = Delta(q, q_dot^-, u, u_dot)"
    else:
        assert law.qd_relabeled is not None
        outputs = (
            Output(
                "qd_plus",
                tuple(law.qd_relabeled),
                f"({n}) post-impact velocity, {ref}, in the relabelled coordinates: dR/dq q_dot^+",
            ),
            Output("q_plus", tuple(law.q_plus), f"({n}) the relabelled configuration R(q) (the guard's position map)"),
        )
        what = "q^+ = R(q), q_dot^+ = dR/dq Delta(q, q_dot^-, u, u_dot)"
    return FunctionSpec(
        name=f"{model.name}_{law.guard}_reset",
        kind="expr",
        inputs=_inputs(model, "qmur" + _time(model) + "p"),
        outputs=outputs,
        doc=f"Reset law of guard '{law.guard}' ({law.kind}, {law.law} law). Returns IMPACTGEN_DOMAIN when the "
        "state is not on the guard (|h(q, u)| / (1 + max|q|) >= GUARD_TOL, see NAME_tolerances) and "
        "IMPACTGEN_NO_IMPACT when it does not approach it.",
        equation=f"{what}, {ref}",
        checks=(
            (on_guard_margin(model.guard(law.guard).h, model.coordinates), "IMPACTGEN_DOMAIN"),
            (law.approach_rate, "IMPACTGEN_NO_IMPACT"),
        ),
        solves=law.solves,
    )


def _candidates(
    model: ImpactModel, flow: ClosedFormFlow, guards: list[str], sub: dict[sp.Symbol, sp.Expr] | None = None
) -> tuple[Candidate, ...]:
    names = [g.name for g in model.guards]
    out = []
    for name in guards:
        gt = flow.guard_times[name]
        if not 0 <= gt.degree <= MAX_POLY_DEGREE:
            raise UnsupportedModelError(
                f"h along a flight, h(q(t), u), has degree {gt.degree} in t; closed-form flights handle degrees "
                f"0 to {MAX_POLY_DEGREE}",
                model=model.name,
                part=f"guard '{name}'",
                source=model.source,
            )
        # Degrees 0 and 1 are the quadratic with zero leading coefficients (c2 = 0: a wall
        # reached at a constant rate; c1 = c2 = 0: a guard the flight never reaches or stays on).
        coeffs = tuple(gt.coeffs) + (sp.Integer(0),) * max(0, 3 - len(gt.coeffs))
        c = tuple(e if sub is None else e.xreplace(sub) for e in coeffs)
        h_rel = symbolic_relative_guard_value(model.guard(name).h, model.coordinates)
        out.append(Candidate(names.index(name), name, c, h_rel if sub is None else h_rel.xreplace(sub)))
    return tuple(out)


def _at_hit(
    model: ImpactModel, flow: ClosedFormFlow, guards: list[str], sub: dict[sp.Symbol, sp.Expr] | None = None
) -> tuple[tuple[int, sp.Expr, sp.Expr], ...]:
    """Per candidate guard: (index, h_rel, rate) at the flight's end, in the flight-time symbol."""
    if len(guards) < 2:
        return ()
    names = [g.name for g in model.guards]
    at_t = dict(zip(model.coordinates, flow.q_t, strict=True))
    out = []
    for name in guards:
        g = model.guard(name)
        h_rel = symbolic_relative_guard_value(g.h.xreplace(at_t), list(flow.q_t))
        rate = (sp.Matrix(g.dh).xreplace(at_t) * sp.Matrix(flow.qd_t))[0, 0]
        if sub is not None:
            h_rel, rate = h_rel.xreplace(sub), rate.xreplace(sub)
        out.append((names.index(name), h_rel, rate))
    return tuple(out)


def flight_spec(model: ImpactModel, flow: ClosedFormFlow, guard: str | None) -> FunctionSpec:
    """Closed-form flight to one guard, or (guard=None) to the first guard reached."""
    guards = [g.name for g in model.guards] if guard is None else [guard]
    q1, qd1 = flow.q_t, flow.qd_t
    n = len(model.coordinates)
    outputs = (
        Output("t_hit", (flow.t,), "(1) flight time"),
        Output("q1", tuple(q1), f"({n}) configuration at the hit"),
        Output("qd1", tuple(qd1), f"({n}) pre-impact velocity at the hit"),
    )
    name = f"{model.name}_flight" if guard is None else f"{model.name}_{guard}_flight"
    doc = (
        "Closed-form flight to the first guard reached (index in *guard)."
        if guard is None
        else f"Closed-form flight to guard '{guard}' (other guards ignored)."
    )
    n_u, n_q = len(model.controls), len(model.coordinates)
    ins = (
        Input("q0", model.coordinates, f"({n_q}) initial configuration"),
        Input("qd0", model.velocities, f"({n_q}) initial velocity"),
        Input("u", model.controls, f"({n_u}) controls, held constant (NULL if none)"),
        Input("p", model.parameters, f"({len(model.parameters)}) parameters"),
    )
    return FunctionSpec(
        name=name,
        kind="flight",
        inputs=ins,
        outputs=outputs,
        doc=doc + " Controls are held constant during the flight. A start beyond a guard"
        " (h / (1 + max|q0|) >= GUARD_TOL, see NAME_tolerances) is IMPACTGEN_DOMAIN; a start on a guard"
        " (|h| / (1 + max|q0|) < GUARD_TOL) is exactly on it: moving into it (dh(qd0) > GRAZING_TOL S) is"
        " IMPACTGEN_DOMAIN (apply the reset first), tangent to it is IMPACTGEN_GRAZING; never reaching a guard"
        " is IMPACTGEN_NO_IMPACT; a contact with normal rate <= GRAZING_TOL S, S = 1 + |c1| + 2 sqrt|c0 c2|,"
        " is IMPACTGEN_GRAZING.",
        equation="q(t) = q0 + q_dot0 t + a t^2/2; t* = first upward root of h(q(t), u) (paper 2, Appendix)",
        t=flow.t,
        candidates=_candidates(model, flow, guards),
        reports_guard=guard is None,
        at_hit=_at_hit(model, flow, guards),
    )


#: Defaults of the generated numerical flight's options (``impactgen_flight_options``, documented
#: in the header): DOP853's tolerances, the horizon, the step budget (accepted and rejected).
RK_RTOL = 1e-12
RK_ATOL = 1e-12
RK_T_MAX = 100.0
RK_MAX_STEPS = 1_000_000
#: Interior samples of the dense output per step are ``RK_SAMPLES - 1`` (events crossed and left
#: within one step); ``RK_PROBE`` is the step that tells persistent contact from grazing at a
#: tangent start.
RK_SAMPLES = 4
RK_PROBE = 1e-3


#: Numerical flows with at most this many coordinates also get the C impact map with its Jacobians
#: (NAME_impact, _impact_jac, _impact_sequence): its variational equations are differentiated
#: symbolically (derive/forward.py), whose cost grows fast with n (even with forward_jacobian's
#: symbol walk DAG-aware, the differentiation of the forcing's large CSE temps remains), so
#: larger models get the flight only for now (the 10-link chain keeps its 10 s budget).
IMPACT_MAP_MAX_N = 6


def rk_flight_spec(model: ImpactModel) -> FunctionSpec:
    """First-guard flight of a non-polynomial flow: DOP853 with SciPy's step control and the
    tolerances of an ``impactgen_flight_options`` (NULL: :data:`RK_RTOL`, :data:`RK_ATOL`,
    :data:`RK_T_MAX`, :data:`RK_MAX_STEPS`); every guard sampled on the dense output inside each
    step, the first upward crossing refined on single DOP853 steps to rounding (Illinois)."""
    mech = model.mechanics
    n, n_u = len(model.coordinates), len(model.controls)
    acc = mech.accelerations
    flow_u = flow_reads_controls(model)
    clock = (model.time,) if model.time is not None else ()
    ins = (
        Input("q0", model.coordinates, f"({n}) initial configuration"),
        Input("qd0", model.velocities, f"({n}) initial velocity"),
        Input("u", model.controls, f"({n_u}) controls, held constant (NULL if none)"),
        *((Input("t0", clock, "(1) the start time t0 (the guards and forces read t)"),) if clock else ()),
        Input("p", model.parameters, f"({len(model.parameters)}) parameters"),
    )
    outs = (
        Output("t_hit", (), "(1) flight time", length=1),
        Output("q1", (), f"({n}) configuration at the hit", length=n),
        Output("qd1", (), f"({n}) pre-impact velocity at the hit", length=n),
    )
    return FunctionSpec(
        name=f"{model.name}_flight",
        kind="rk_flight",
        inputs=ins,
        outputs=outs,
        doc="Numerical flight to the first guard reached: adaptive DOP853 (options opt, NULL for the defaults), "
        "every guard sampled on the dense output inside each step, the crossing refined on single steps to "
        "rounding; IMPACTGEN_NO_IMPACT beyond opt->t_max, IMPACTGEN_STEP_LIMIT after opt->max_steps steps, "
        "IMPACTGEN_STEP_UNDERFLOW when the step falls below 10 ulp of t.",
        equation="z' = (q_dot, q_ddot(q, q_dot)); first upward crossing of some h(q, u) = 0",
        reports_guard=True,
        rhs=tuple(acc) if acc is not None else (),
        mass=tuple(mech.mass_matrix) if acc is None else (),
        forcing=tuple(mech.forcing) if acc is None else (),
        guard_h=tuple(g.h for g in model.guards),
        guard_when=tuple(g.when for g in model.guards),
        variational=forward_jacobian(
            list(acc) if acc is not None else [*mech.mass_matrix, *mech.forcing],
            [*model.coordinates, *model.velocities, *clock, *(model.controls if flow_u else ())],
            "va",
        )
        if n <= IMPACT_MAP_MAX_N
        else None,
        flow_controls=flow_u,
        timed=bool(clock),
        impacts=tuple(guard_impact(model, g.name) for g in model.guards) if n <= IMPACT_MAP_MAX_N else (),
    )


def contact_specs(model: ImpactModel, guard: str) -> list[FunctionSpec]:
    """The contact mode of one guard (issue 16 §4, :mod:`derive.contact`): the guard held as a
    frictionless constraint, h = 0 and h_ddot = dh q_ddot + c = 0 with
    c = q_dot^T (d2h/dq2) q_dot + 2 (d dh/dt) q_dot + h_tt (the controls held), so that

        M q_ddot = F - lambda dh^T,   lambda = (dh M^-1 F + c) / (dh M^-1 dh^T),

    M^-1 [F | dh^T] solved at run time (:func:`derive.linsolve.runtime_solve`). Two functions:
    ``NAME_GUARD_contact_force`` (lambda, the constrained q_ddot, and h and its rate
    dh q_dot + h_t so that the caller sees whether the state is on the guard and at rest relative
    to it) and ``NAME_GUARD_contact``, the constrained flow integrated by DOP853 from a state on
    the guard at relative rest to lift-off, the first time lambda falls to 0."""
    g = model.guard(guard)
    mech = model.mechanics
    q, qd = model.coordinates, model.velocities
    n = len(q)
    dh = sp.Matrix(g.dh).reshape(1, n)
    qdv = sp.Matrix(qd)
    c = (qdv.T * sp.hessian(g.h, q) * qdv)[0, 0]
    rate = (dh * qdv)[0, 0]
    if model.time is not None:
        c += 2 * (sp.Matrix([[sp.diff(e, model.time) for e in dh]]) * qdv)[0, 0] + sp.diff(g.h, model.time, 2)
        rate += g.dh_dt
    solve = runtime_solve(
        sp.Matrix(n, n, list(mech.mass_matrix)), sp.Matrix.hstack(sp.Matrix(mech.forcing), dh.T), f"cx_{guard}"
    )
    x_free, x_dh = solve.column(0), solve.column(1)
    lam = ((dh * x_free)[0, 0] + c) / (dh * x_dh)[0, 0]
    qdd = x_free - lam * x_dh
    tt = "t" if model.time is not None else ""
    force = FunctionSpec(
        name=f"{model.name}_{guard}_contact_force",
        kind="expr",
        inputs=_inputs(model, "qdu" + tt + "p"),
        outputs=(
            Output("lambda", (lam,), "(1) the normal contact force lambda (> 0: the guard pushes; lift-off at 0)"),
            Output("qdd", tuple(qdd), f"({n}) the accelerations with the guard held, M^-1 (F - lambda dh^T)"),
            Output("h", (g.h,), "(1) the guard value (the contact needs |h| / (1 + max|q|) < GUARD_TOL)"),
            Output("rate", (rate,), "(1) the normal rate dh q_dot + h_t (0 at rest relative to the guard)"),
        ),
        doc=f"Contact mode of guard '{guard}' (derive/contact.py): the normal force and the accelerations of the "
        "frictionless constrained flow with the guard held (the controls held); meaningful on the guard at relative "
        "rest, which h and rate show. IMPACTGEN_DOMAIN when M is not positive definite or a value is not finite.",
        equation="lambda = (dh M^-1 F + c) / (dh M^-1 dh^T), M q_ddot = F - lambda dh^T (derive/contact.py)",
        solves=(solve,),
    )
    clock = (model.time,) if model.time is not None else ()
    flow = FunctionSpec(
        name=f"{model.name}_{guard}_contact",
        kind="contact_flight",
        inputs=(
            Input("q0", q, f"({n}) configuration on the guard"),
            Input("qd0", qd, f"({n}) velocity, at rest relative to the guard"),
            Input("u", model.controls, f"({len(model.controls)}) controls, held constant (NULL if none)"),
            *((Input("t0", clock, "(1) the start time t0"),) if clock else ()),
            Input("p", model.parameters, f"({len(model.parameters)}) parameters"),
        ),
        outputs=(
            Output("t_lift", (), "(1) time in contact, to lift-off (lambda = 0)", length=1),
            Output("q1", (), f"({n}) configuration at lift-off", length=n),
            Output("qd1", (), f"({n}) velocity at lift-off", length=n),
        ),
        doc=f"Contact on guard '{guard}' to lift-off: the constrained flow of {model.name}_{guard}_contact_force "
        "integrated by adaptive DOP853 (options opt, NULL for the defaults), lambda sampled on the dense output, "
        "its fall through 0 refined on single steps to rounding. IMPACTGEN_DOMAIN off the guard (|h| / (1 + max|q|) "
        ">= GUARD_TOL) or moving relative to it (|rate| > GRAZING_TOL (1 + max|q_dot|)); IMPACTGEN_NOT_IN_CONTACT "
        "when lambda <= 0 at the start (the state lifts off at once); IMPACTGEN_NO_LIFTOFF when the contact still "
        "holds at opt->t_max. Other guards are not watched (the contact mode holds one guard).",
        equation="z' = (q_dot, q_ddot with the guard held); the first time lambda(q, q_dot) falls to 0",
    )
    return [force, flow]


def guard_impact(model: ImpactModel, guard: str) -> GuardImpact:
    """The pieces of one guard's impact for the numerical impact map (the reset law of
    :func:`derive.impact.derive_reset`, written in q_dot as its pre-impact velocity)."""
    law = derive_reset(model, guard)
    g = model.guard(guard)
    clock = (model.time,) if model.time is not None else ()
    wrt = [*model.coordinates, *model.velocities, *clock, *model.controls, *model.control_rates]
    # a position map: the impact's velocities are the relabelled ones, dR/dq q_dot^+ (at the hit's q)
    qd_plus = law.qd_plus if law.qd_relabeled is None else law.qd_relabeled
    q_plus = () if law.q_plus is None else tuple(law.q_plus)
    q_jac = () if law.q_plus is None else tuple(sp.Matrix(law.q_plus).jacobian(list(model.coordinates)))
    return GuardImpact(
        guard=guard,
        checks=(
            (on_guard_margin(g.h, model.coordinates), "IMPACTGEN_DOMAIN"),
            (law.approach_rate, "IMPACTGEN_NO_IMPACT"),
        ),
        qd_plus=tuple(qd_plus),
        dh=tuple(sp.Matrix(g.dh)),
        hu=tuple(sp.diff(g.h, u) for u in model.controls),
        ht=(g.dh_dt,) if clock else (),
        jacobian=solved_jacobian_program(list(qd_plus), wrt, law.solves, "rj", first_index=0),
        rates=tuple(model.control_rates),
        solves=law.solves,
        q_plus=q_plus,
        q_jacobian=q_jac,
    )


def poincare_specs(model: ImpactModel, flow: ClosedFormFlow, guard: str) -> list[FunctionSpec]:
    """The return map to ``guard`` and its Jacobians (x and controls)."""
    sec = make_section(model, guard)
    law = derive_reset(model, guard)
    if law.solves:  # closed-form flights come with a constant M, which is solved symbolically
        raise UnsupportedModelError(
            "a closed-form Poincaré map through a reset with a runtime solve of M(q) is not supported",
            model=model.name,
            part=f"guard '{guard}'",
            source=model.source,
        )
    n = len(model.coordinates)
    t = flow.t
    x_syms = tuple(sp.Symbol(f"x_{s.name}", real=True) for s in sec.state)
    uprev = tuple(sp.Symbol(f"{u.name}_prev", real=True) for u in model.controls)
    z0 = tuple(sp.Symbol(f"z0_{i}", real=True) for i in range(2 * n))
    # The lift: the section state (other coordinates, velocities) and the eliminated coordinate.
    to_x = dict(zip(sec.state, x_syms, strict=True))
    to_prev = dict(zip(model.controls, uprev, strict=True))
    full = [sec.solution if c == sec.eliminate else c for c in model.coordinates] + list(model.velocities)
    lift = [sp.sympify(e).xreplace(to_prev).xreplace(to_x) for e in full]
    to_z0 = dict(zip([*model.coordinates, *model.velocities], z0, strict=True))
    cands = _candidates(model, flow, [g.name for g in model.guards], to_z0)
    target = [g.name for g in model.guards].index(guard)
    q1 = [e.xreplace(to_z0) for e in flow.q_t]
    qd1 = [e.xreplace(to_z0) for e in flow.qd_t]
    at_hit = {**dict(zip(model.coordinates, q1, strict=True)), **dict(zip(model.velocities, qd1, strict=True))}
    qd_plus = [e.xreplace(at_hit) for e in law.qd_plus]
    post = [*q1, *qd_plus]
    keep = [i for i, c in enumerate(model.coordinates) if c != sec.eliminate] + list(range(n, 2 * n))
    x_next = [post[i] for i in keep]
    sigma = law.approach_rate.xreplace(at_hit)
    # The reset's own on-guard check at the hit (always true after a flight, up to rounding).
    on_hit = on_guard_margin(model.guard(guard).h, model.coordinates).xreplace(at_hit)
    ins = (
        Input(
            "x",
            x_syms,
            f"({len(x_syms)}) section state ({', '.join(s.name for s in sec.state)}), post-impact on '{guard}'",
        ),
        Input("u_prev", uprev, f"({len(uprev)}) controls at the impact that produced x (NULL if none)"),
        Input(
            "u",
            model.controls,
            f"({len(model.controls)}) controls during the flight and at the next impact (NULL if none)",
        ),
        Input("ud", model.control_rates, f"({len(model.controls)}) control rates at the next impact (NULL if none)"),
        Input("p", model.parameters, f"({len(model.parameters)}) parameters"),
    )
    stage = tuple(zip(z0, lift, strict=True))
    # Off the section iff clearly entering the guard: dh(q_dot) >= GRAZING_TOL (1 + |dh(q_dot)|)
    # (derive.tolerances; a tangent state is on the section and its flight is GRAZING).
    rate = (sp.Matrix(model.guard(guard).dh) * sp.Matrix(model.velocities))[0, 0]
    leaving = sp.Float(GRAZING_TOL) * (1 + sp.Abs(rate)) - rate
    leaving = leaving.xreplace(to_prev).xreplace(to_z0)
    base = FunctionSpec(
        name=f"{model.name}_{guard}_poincare",
        kind="poincare",
        inputs=ins,
        outputs=(Output("x_next", tuple(x_next), f"({len(x_next)}) next section state"),),
        doc=f"Return map to guard '{guard}': lift x with u_prev ({sec.eliminate.name} solved from h = 0), fly with u "
        f"held constant, reset with (u, ud). The flight must reach '{guard}' first (else IMPACTGEN_OTHER_GUARD); "
        "starts on or beyond a guard and grazing follow NAME_flight (derive/tolerances.py).",
        equation="x[k+1] = P(x[k], u[k], u[k+1], u_dot[k+1]) (paper 2, eq. 2-3)",
        checks=((leaving.xreplace(dict(stage)), "IMPACTGEN_DOMAIN"),),
        t=t,
        candidates=cands,
        target=target,
        at_hit=_at_hit(model, flow, [g.name for g in model.guards], to_z0),
        stage=stage,
        post_checks=((on_hit, "IMPACTGEN_DOMAIN"), (sigma, "IMPACTGEN_NO_IMPACT")),
    )
    # Jacobians: F(w, t) with t free, H(w, t) = h(q(t; z0(w)), u) = 0 defines t(w).
    w_x = list(x_syms)
    w_u = [*uprev, *model.controls, *model.control_rates]
    sub_stage = dict(stage)
    f_full = sp.Matrix([e.xreplace(sub_stage) for e in x_next])
    hit = cands[target]
    h_t = sum((c * t**k for k, c in enumerate(hit.coeffs)), sp.Integer(0)).xreplace(sub_stage)
    dh_dt = sp.diff(h_t, t)
    f_t = f_full.diff(t)

    def jac(ws: list[sp.Symbol]) -> sp.Matrix:
        if not ws:
            return sp.zeros(len(x_next), 0)
        dh_dw = sp.Matrix([[sp.diff(h_t, w) for w in ws]])
        return f_full.jacobian(ws) - f_t * dh_dw / dh_dt

    jx, ju = jac(w_x), jac(w_u)
    d = len(x_next)
    w_all = [*w_x, *w_u]
    # The return time t*(w) and its gradient -(dH/dw) / (dH/dt): what a shooting problem over
    # several impacts needs besides the maps (a controllability sweep composes them over bounces).
    grad_t = tuple(-sp.diff(h_t, w) / dh_dt for w in w_all)
    timed = replace(
        base,
        name=f"{model.name}_{guard}_poincare_time",
        outputs=(Output("t_return", (t,), f"(1) flight time t* from the lifted x to the impact on '{guard}'"),),
        doc=f"Return time of {model.name}_{guard}_poincare: the flight time t* from the lifted section state to "
        "the next impact (same statuses as the map).",
        equation="t* with h(q(t*; z0(x, u_prev)), u) = 0, the first crossing (paper 2, eq. 2)",
    )
    return [
        base.with_batch(),
        replace(
            base,
            name=f"{model.name}_{guard}_poincare_jac_x",
            outputs=(Output("J", tuple(jx), f"({d}x{d}) row-major d x_next / d x", (d, d)),),
            doc=f"Jacobian of {model.name}_{guard}_poincare with respect to x (implicit function theorem through t*).",
        ).with_batch(),
        replace(
            base,
            name=f"{model.name}_{guard}_poincare_jac_u",
            outputs=(
                Output(
                    "J",
                    tuple(ju),
                    f"({d}x{len(w_u)}) row-major d x_next / d (u_prev, u, ud)",
                    (d, len(w_u)),
                ),
            ),
            doc=f"Jacobian of {model.name}_{guard}_poincare with respect to (u_prev, u, ud).",
        ).with_batch(),
        timed.with_batch(),
        replace(
            timed,
            name=f"{model.name}_{guard}_poincare_time_grad",
            outputs=(
                Output(
                    "g",
                    grad_t,
                    f"(1x{len(w_all)}) row-major d t* / d (x, u_prev, u, ud)",
                    (1, len(w_all)),
                ),
            ),
            doc=f"Gradient of {model.name}_{guard}_poincare_time with respect to (x, u_prev, u, ud) (implicit "
            "function theorem through t*).",
        ).with_batch(),
        # All five in one call, from one flight and one CSE: a shooting step over an impact.
        replace(
            base,
            name=f"{model.name}_{guard}_poincare_step",
            outputs=tuple(
                o
                for o in (
                    Output("x_next", tuple(x_next), f"({d}) next section state"),
                    Output("J_x", tuple(jx), f"({d}x{d}) row-major d x_next / d x", (d, d)),
                    Output("J_u", tuple(ju), f"({d}x{len(w_u)}) row-major d x_next / d (u_prev, u, ud)", (d, len(w_u))),
                    Output("t_return", (t,), f"(1) flight time t* to the impact on '{guard}'"),
                    Output("g", grad_t, f"(1x{len(w_all)}) row-major d t* / d (x, u_prev, u, ud)", (1, len(w_all))),
                )
                if o.size  # no J_u without controls
            ),
            doc=f"{model.name}_{guard}_poincare, _jac_x, _jac_u (models with controls), _time and _time_grad in "
            "one call (one flight, shared subexpressions): the step of a shooting problem over several impacts. "
            "Same statuses.",
            equation="x[k+1], d x[k+1] / d x[k], d x[k+1] / d u, t* and d t* / d (x, u) (paper 2, eq. 2-3)",
        ).with_batch(),
    ]

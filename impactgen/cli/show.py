"""Human-readable text for models and their mechanics (used by the CLI).

Printing lives here, not in ``derive``, which stays pure mathematics.  Every expression goes through a
:class:`ShowFormat`: ``sympy.sstr`` in full, or (``impactgen show`` without ``--full``) bounded, so that a
large model prints its sizes and truncated forms instead of megabytes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import sympy as sp
from sympy.printing.precedence import PRECEDENCE, precedence

from derive import ImpactModel, load_builtin
from derive.flight import closed_form_flow, polynomial_guard_times
from derive.impact import KINDS, ResetLaw, derive_reset
from derive.integrate import ATOL, RTOL
from derive.linsolve import RUNTIME_SOLVE_MIN_N

if TYPE_CHECKING:
    from derive.control import Controller

_KIND_REF = {
    "elastic": "Weierstrass–Erdmann, paper 1 eqs. (3)-(4)",
    "moving": "moving guard, paper 1 eq. (5) / (10)",
    "constrained": "symmetry-breaking constrained impact, paper 1 Def. 4, eqs. (9)-(10)",
    "extended": "a walker's plastic impact at the new contact, in the guard's extended model (issue 16 §3)",
}


def _e(obj: object) -> str:
    """``obj`` in full: ``sympy.sstr``."""
    return str(sp.sstr(obj))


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
            return _e(obj)
        if isinstance(obj, list):
            return "[" + ", ".join(self(x) for x in obj) + "]"
        if not isinstance(obj, sp.Basic):
            return _e(obj)
        tree = self.tree_size(obj)
        if tree <= SHOW_MAX_TREE:
            text = _e(obj)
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


def _full(fmt: ShowFormat | None) -> ShowFormat:
    """``fmt``, or (``None``) the printer that prints everything in full."""
    return fmt if fmt is not None else ShowFormat(full=True)


def _matrix(m: sp.MatrixBase, fmt: ShowFormat | None = None, indent: str = "    ") -> str:
    fmt = _full(fmt)
    rows = [[fmt(e) for e in m.row(i)] for i in range(m.rows)]
    if not rows:
        return f"{indent}(none)"
    widths = [max(len(r[j]) for r in rows) for j in range(m.cols)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(f"{indent}[ {line} ]" for line in lines)


def _forms(rows: sp.MatrixBase, k: int, model: ImpactModel, fmt: ShowFormat) -> str:
    """Row ``k`` of ``rows`` as a one-form in the coordinates: ``(a) dq1 + (b) dq2 ...`` (zero terms left out)."""
    coords = [c.name for c in model.coordinates]
    return " + ".join(f"({fmt(a)}) d{c}" for a, c in zip(rows.row(k), coords, strict=True) if a != 0)


def summary_line(model: ImpactModel) -> str:
    """One line: name, sizes, guards and symmetries."""
    guards = ", ".join(
        f"{g.name} ({g.constraints.rows} constraint{'s' if g.constraints.rows != 1 else ''})" for g in model.guards
    )
    syms = ", ".join(s.name for s in model.symmetries) or "none"
    return (
        f"{model.name}: n_q={len(model.coordinates)} n_u={len(model.controls)} n_p={len(model.parameters)}; "
        f"guards: {guards}; symmetries: {syms}"
    )


def equations_of_motion(model: ImpactModel, fmt: ShowFormat | None = None) -> list[str]:
    """The Euler–Lagrange equations, one line per coordinate (expressions through ``fmt``; default: in full)."""
    fmt = _full(fmt)
    mech = model.mechanics
    lines = []
    acc = mech.accelerations
    if acc is not None:
        for qi, a in zip(model.coordinates, acc, strict=True):
            lines.append(f"    {qi.name}_ddot = {fmt(a)}")
    else:
        lines.append("    M(q) q_ddot = F(q, q_dot), solved numerically (M is not diagonal and n > 3):")
        for qi, f in zip(model.coordinates, mech.forcing, strict=True):
            lines.append(f"    F[{qi.name}] = {fmt(f)}")
    return lines


def reset_law(law: ResetLaw, model: ImpactModel, fmt: ShowFormat | None = None) -> list[str]:
    """The derived reset law of one guard, as lines of text (expressions through ``fmt``; default: in full).

    Sizes (operations, DAG and tree nodes) are counted in DAG time (:mod:`derive.size`).
    """
    fmt = _full(fmt)
    if law.law == "extended":
        g = model.guard(law.guard)
        assert g.extended is not None
        ext = g.extended
        out = [f"  reset ({_KIND_REF['extended']}):"]
        out.append(
            "    extended coordinates (pinned before the impact, at 0): " + ", ".join(c.name for c in ext.coordinates)
        )
        out.append("    contact point (sticks after the impact) = [" + ", ".join(fmt(e) for e in ext.contact) + "]")
        out.append(f"    impact condition  sigma^- = dh(q_dot) + b = {fmt(law.approach_rate)} > 0")
        for i, lam in enumerate(law.lam):
            out.append(f"    contact impulse Lambda_{i + 1} = {fmt(lam)}")
        for v, e in zip(model.velocities, law.qd_plus, strict=True):
            out.append(f"    {v.name}^+ = {fmt(e)}")
        out.extend(_relabelling(law, model, fmt))
        return out
    if law.law == "energy":
        out = [f"  reset ({law.kind}: {_KIND_REF[law.kind]}; energy balance):"]
    else:
        # Newton's law replaces the energy balance: not the paper's (Weierstrass–Erdmann) law.
        what = {"elastic": "fixed guard", "moving": "moving guard", "constrained": "with constraint forms"}[law.kind]
        out = [
            f"  reset (Newton's restitution law, {what}: dh(q_dot^+) + b = -e (dh(q_dot^-) + b), "
            f"e = {fmt(law.restitution)}; impulse along dh{' and the lifted forms' if law.kind == 'constrained' else ''}):"
        ]
    rate = "h_u u_dot + h_t" if law.time else "h_u u_dot"
    out.append(f"    impact condition  sigma^- = dh(q_dot) + {rate} = {fmt(law.approach_rate)} > 0")
    out.append(f"    guard rate        b = {rate} = {fmt(law.guard_rate)}")
    for sv in law.solves:
        cols = "dh^T | C^T" if sv.k > 1 else "dh^T"
        out.append(
            f"    runtime solve     X = M(q)^-1 [{cols}] ({sv.n} x {sv.k}), solved numerically where the law is "
            f"evaluated (dense M(q), n >= {RUNTIME_SOLVE_MIN_N}; no symbolic inverse): "
            f"{sv.out[0].name.rsplit('_', 2)[0]}_c_i is X[i, c]"
        )
    out.append(f"    dh(grad h)        gamma = {fmt(law.gamma)}")
    if law.lam.rows:
        for i in range(law.lifted_constraints.rows):
            out.append(f"    lifted form       eta_g^{i + 1} = {_forms(law.lifted_constraints, i, model, fmt)}")
        out.append(f"    Gram matrix       G = {fmt(law.gram.tolist())}")
        for i, lam in enumerate(law.lam):
            out.append(f"    lam_{i + 1} = {fmt(lam)}")
    out.append(f"    eps = {fmt(law.eps)}")
    for v, e in zip(model.velocities, law.qd_plus, strict=True):
        out.append(f"    {v.name}^+ = {fmt(e)}")
    out.append(
        f"    (q_dot^+ has {law.op_count():,} operations, each distinct subexpression once; a DAG of "
        f"{fmt.dag_size(*law.qd_plus):,} nodes, {sum(fmt.tree_size(e) for e in law.qd_plus):,} as a tree)"
    )
    out.extend(_relabelling(law, model, fmt))
    return out


def _relabelling(law: ResetLaw, model: ImpactModel, fmt: ShowFormat) -> list[str]:
    """The position map's lines (issue 16 §3), if the guard has one."""
    if law.q_plus is None or law.qd_relabeled is None:
        return []
    out = ["    position map (after the impact): q+ = R(q), q_dot+ = dR/dq q_dot^+"]
    for c, e in zip(model.coordinates, law.q_plus, strict=True):
        out.append(f"      {c.name}+ = {fmt(e)}")
    for v, e in zip(model.velocities, law.qd_relabeled, strict=True):
        out.append(f"      {v.name}+ = {fmt(e)}")
    return out


def flights(model: ImpactModel, fmt: ShowFormat | None = None) -> list[str]:
    """The flight map: closed-form flow and guard-time polynomials, or the numerical method (expressions through
    ``fmt``; default: in full)."""
    if not polynomial_guard_times(model):
        return [
            "flight: numerical (Dormand–Prince 5(4) with event location, "
            f"rtol = {RTOL:g}, atol = {ATOL:g}; Jacobians from the variational equations)"
        ]
    fmt = _full(fmt)
    flow = closed_form_flow(model)
    t = flow.t
    rhs = "grad V" if model.mechanics.is_conservative else "right-hand side -grad V + Q"
    out = [f"flight: closed form (constant M and {rhs}), controls held constant during the flight"]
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


def wedge_maps() -> list[str]:
    """Paper 2's maps derived from the wedge model, with the verdicts on the printed equations."""
    from verify.paper2.wedge_claims import claims
    from verify.paper2.wedge_maps import WedgeDerivation

    w = WedgeDerivation()
    out = ["paper 2 in its variables (V_r = v_r/cos(theta), V_n = v_n/sin(theta), E; alpha = tan(theta)):"]
    out.append(
        f"  F1 (same edge):  t_c = {_e(w.F1['t_c'])},  V_r^- = {_e(w.F1['V_r'])},  V_n^- = {_e(w.F1['V_n'])},  E^- = E"
    )
    out.append(f"    applies while 2 g y[k+1] = {_e(sp.simplify(2 * w.g * w.F1['y']))} >= 0")
    out.append(f"  F2 (other edge): (V_n^-)^2 = {_e(sp.factor(w.F2['V_n_squared']))}")
    out.append(f"    V_r^- = {_e(w.F2['V_r'])}")
    out.append(f"  impact (5):  V^+ = {_e(list(w.elastic_rule))}   for V^- = (V_r, -V_n)")
    out.append(f"  momentum control (6):  V^+ = {_e(list(w.momentum_rule))}")
    out.append(f"  small angle (7), derived:  V^+ = {_e(list(w.small_angle_rule))}")
    out.append(f"  J(mu) = {_e(w.J.tolist())}")
    out.append(f"  square wedge (alpha = 1): B~ = {_e(w.B_tilde.tolist())}, eigenvalues {w.B_tilde.eigenvals()}")
    out.append("  the exact map (edge rotated by mu): derive.poincare.PoincareMap(model, ['left', 'right'])")
    out.append("verdicts on paper 2 (verify.paper2.wedge_claims):")
    for c in claims():
        out.append(f"  {c.id}: {c.verdict}")
    return out


def controller_lines(c: Controller, fmt: Callable[[sp.Basic], str] = sp.sstr) -> list[str]:
    """A declared controller (derive.control.Controller), as ``impactgen show`` lists it."""
    out = [f"controller {c.name}:" + (f"  {c.description}" if c.description else "")]
    out.append(
        f"    one step: the impacts {', '.join(c.sequence)}; gains {', '.join(f'{g.name} = {v:g}' for g, v in zip(c.gains, c.defaults, strict=True))}"
    )
    target = c.target if c.target is not None else c.guess
    what = "target" if c.target is not None else "target located from the guess"
    out.append(f"    {what}: " + ", ".join(f"{k} = {v:.10g}" for k, v in (target or {}).items()))
    for d, e in c.definitions.items():
        out.append(f"    {d.name} = {fmt(e)}")
    for s, e in c.states.items():
        out.append(f"    state {s.name}[k+1] = {fmt(e)}")
    for j, law in enumerate(c.impacts):
        for u, e in law.items():
            out.append(f"    impact {j + 1} ({c.sequence[j]}): {u.name} = {fmt(e)}")
    if c.conserved:
        out.append(f"    conserved: {', '.join(c.conserved)}")
    out.append(f"    analyse: impactgen stability MODEL --controller {c.name}")
    return out


def show(model: ImpactModel, *, full: bool = False) -> str:
    """Everything derived about a model, as text: what ``impactgen show`` prints.

    Unless ``full``, an expression longer than :data:`SHOW_MAX_CHARS` characters is cut (see :class:`ShowFormat`);
    with ``full``, or when nothing is that long, every expression is ``sympy.sstr``'s text.  Paper 2's maps
    (:func:`wedge_maps`, fixed and short) are always printed in full.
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
    if model.time is not None:
        period = (
            f"period T = {fmt(model.period)}: the Poincaré maps carry the phase t mod T, in [-T/2, T/2)"
            if model.period is not None
            else "no period declared: the Poincaré maps carry the absolute time t"
        )
        out.append(f"time t:         guards, constraint forms or forces depend on it; {period}")
    out.append("parameters p:")
    for p in model.parameters:
        out.append(f"    {p.name} = {model.defaults[p]!r}")
    out.append("")
    out.append(f"Lagrangian  L = {fmt(model.lagrangian)}")
    out.append("mass matrix M(q) =")
    out.append(_matrix(mech.mass_matrix, fmt))
    out.append(f"potential   V(q) = {fmt(mech.potential)}")
    out.append(f"energy      E = {fmt(mech.energy)}")
    if not mech.is_conservative:
        out.append(f"  not conserved in flight: dE/dt = q_dot^T Q = {fmt(mech.power)}")
    out.append("")
    acts = any(e.free_symbols & set(model.controls) for e in mech.applied_forces)
    timed = model.time is not None and any(model.time in e.free_symbols for e in mech.applied_forces)
    args = ", ".join(["q", "q_dot"] + (["u"] if acts else []) + (["t"] if timed else []))
    rhs = "0" if mech.is_conservative else f"Q({args})"
    out.append(f"equations of motion  M(q) q_ddot + c(q, q_dot) + grad V(q) = {rhs}:")
    out.append("  c(q, q_dot) = " + ("0" if all(e == 0 for e in mech.coriolis) else ""))
    if any(e != 0 for e in mech.coriolis):
        out.append(_matrix(mech.coriolis, fmt))
    out.append("  grad V = [" + ", ".join(fmt(e) for e in mech.potential_gradient) + "]")
    if not mech.is_conservative:
        if any(e != 0 for e in mech.applied_forces):
            out.append("  forces Q_a = [" + ", ".join(fmt(e) for e in mech.applied_forces) + "]")
        if model.dissipation != 0:
            out.append(f"  dissipation R = {fmt(model.dissipation)},  D(q) = d^2 R / d q_dot^2 =")
            out.append(_matrix(mech.damping_matrix, fmt))
            out.append("  Q = Q_a - D(q) q_dot = [" + ", ".join(fmt(e) for e in mech.generalized_force) + "]")
    out.extend(equations_of_motion(model, fmt))
    out.append("")
    out.extend(flights(model, fmt))
    out.append("")
    for srf in model.surfaces.values():
        params = ", ".join(p.name for p in srf.parameters)
        curve = (
            f"y = {fmt(srf.Y)}"
            if srf.graph
            else f"(x, y) = ({fmt(srf.X)}, {fmt(srf.Y)}), {srf.s} in {list(srf.domain or ())}"
        )
        out.append(f"surface {srf.name}:  {curve}")
        out.append(
            f"    foot_{srf.name}(x, y{', ' + params if params else ''}): the parameter {srf.s} of the point nearest to "
            "the centre (x, y), where (c - r) . r' = 0; its derivatives by the implicit function theorem"
        )
        out.append(
            f"    distance_{srf.name}(x, y{', ' + params if params else ''}): the signed distance (c - r) . n along the "
            "unit normal n there; its gradient is n (the envelope theorem)"
        )
        out.append("")
    for g in model.guards:
        out.append(f"guard {g.name}:  h = {fmt(g.h)}   (impact when h reaches 0 from h < 0)")
        out.append("    dh/dq = [" + ", ".join(fmt(e) for e in g.dh) + "]")
        if g.dh_du.cols:
            out.append("    dh/du = [" + ", ".join(fmt(e) for e in g.dh_du) + "]")
        if g.dh_dt != 0:
            out.append(f"    dh/dt = {fmt(g.dh_dt)}   (the guard moves in time)")
        for k in range(g.constraints.rows):
            out.append(f"    constraint eta^{k + 1} = {_forms(g.constraints, k, model, fmt)}")
        law = derive_reset(model, g.name)
        out.extend(reset_law(law, model, fmt))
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
    for c in model.controllers:
        out.extend(controller_lines(c, fmt))
        out.append("")
    if model.name == "wedge_billiard" and model.hash == load_builtin("wedge_billiard").hash:
        out.extend(wedge_maps())
        out.append("")
    if model.warnings:
        out.append("warnings:")
        out.extend(f"    - {w}" for w in model.warnings)
    return "\n".join(out).rstrip() + "\n"

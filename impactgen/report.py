"""Human-readable text for models and their mechanics (used by the CLI).

Printing lives here, not in ``derive``, which stays pure mathematics.
"""

from __future__ import annotations

import sympy as sp

from derive import ImpactModel, load_builtin
from derive.flight import ClosedFormFlow, polynomial_guard_times
from derive.impact import KINDS, ResetLaw, derive_reset
from derive.integrate import ATOL, RTOL

_KIND_REF = {
    "elastic": "Weierstrass–Erdmann, paper 1 eqs. (3)-(4)",
    "moving": "moving guard, paper 1 eq. (5) / (10)",
    "constrained": "symmetry-breaking constrained impact, paper 1 Def. 4, eqs. (9)-(10)",
}


def _e(expr: sp.Basic) -> str:
    return sp.sstr(expr)


def _matrix(m: sp.MatrixBase, indent: str = "    ") -> str:
    rows = [[_e(e) for e in m.row(i)] for i in range(m.rows)]
    if not rows:
        return f"{indent}(none)"
    widths = [max(len(r[j]) for r in rows) for j in range(m.cols)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(f"{indent}[ {line} ]" for line in lines)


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


def equations_of_motion(model: ImpactModel) -> list[str]:
    """The Euler–Lagrange equations, one line per coordinate."""
    mech = model.mechanics
    lines = []
    acc = mech.accelerations
    if acc is not None:
        for qi, a in zip(model.coordinates, acc, strict=True):
            lines.append(f"    {qi.name}_ddot = {_e(a)}")
    else:
        lines.append("    M(q) q_ddot = F(q, q_dot), solved numerically (M is not diagonal and n > 3):")
        for qi, f in zip(model.coordinates, mech.forcing, strict=True):
            lines.append(f"    F[{qi.name}] = {_e(f)}")
    return lines


def reset_law(law: ResetLaw, model: ImpactModel) -> list[str]:
    """The derived reset law of one guard, as lines of text."""
    if law.law == "energy":
        out = [f"  reset ({law.kind}: {_KIND_REF[law.kind]}; energy balance):"]
    else:
        # Newton's law replaces the energy balance: not the paper's (Weierstrass–Erdmann) law.
        what = {"elastic": "fixed guard", "moving": "moving guard", "constrained": "with constraint forms"}[law.kind]
        out = [
            f"  reset (Newton's restitution law, {what}: dh(q_dot^+) + b = -e (dh(q_dot^-) + b), "
            f"e = {_e(law.restitution)}; impulse along dh{' and the lifted forms' if law.kind == 'constrained' else ''}):"
        ]
    out.append(f"    impact condition  sigma^- = dh(q_dot) + h_u u_dot = {_e(law.approach_rate)} > 0")
    out.append(f"    guard rate        b = h_u u_dot = {_e(law.guard_rate)}")
    out.append(f"    dh(grad h)        gamma = {_e(law.gamma)}")
    if law.lam.rows:
        coords = [c.name for c in model.coordinates]
        for i in range(law.lifted_constraints.rows):
            terms = " + ".join(
                f"({_e(a)}) d{c}" for a, c in zip(law.lifted_constraints.row(i), coords, strict=True) if a != 0
            )
            out.append(f"    lifted form       eta_g^{i + 1} = {terms}")
        out.append(f"    Gram matrix       G = {_e(law.gram.tolist())}")
        for i, lam in enumerate(law.lam):
            out.append(f"    lam_{i + 1} = {_e(lam)}")
    out.append(f"    eps = {_e(law.eps)}")
    for v, e in zip(model.velocities, law.qd_plus, strict=True):
        out.append(f"    {v.name}^+ = {_e(e)}")
    out.append(f"    (q_dot^+ has {law.op_count()} operations before CSE)")
    return out


def flights(model: ImpactModel) -> list[str]:
    """The flight map: closed-form flow and guard-time polynomials, or the numerical method."""
    if not polynomial_guard_times(model):
        return [
            "flight: numerical (Dormand–Prince 5(4) with event location, "
            f"rtol = {RTOL:g}, atol = {ATOL:g}; Jacobians from the variational equations)"
        ]
    flow = ClosedFormFlow(model)
    t = flow.t
    out = ["flight: closed form (constant M and grad V), controls held constant during the flight"]
    for qi, e in zip(model.coordinates, flow.q_t, strict=True):
        out.append(f"    {qi.name}(t) = {_e(e)}")
    for name, gt in flow.guard_times.items():
        poly = " + ".join(
            f"({_e(c)})*{t}**{i}" if i > 1 else (f"({_e(c)})*{t}" if i == 1 else f"({_e(c)})")
            for i, c in enumerate(gt.coeffs)
        )
        out.append(f"  time to guard {name}: first root t > 0 of {poly} = 0")
        if gt.t_return is not None:
            out.append(f"    return to {name} after leaving it: t = {_e(gt.t_return)}")
    return out


def wedge_maps() -> list[str]:
    """Paper 2's maps derived from the wedge model, with the verdicts on the printed equations."""
    from derive.wedge import WedgeDerivation
    from verify.wedge_claims import claims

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
    out.append("verdicts on paper 2 (verify.wedge_claims):")
    for c in claims():
        out.append(f"  {c.id}: {c.verdict}")
    return out


def show(model: ImpactModel) -> str:
    """Everything derived about a model, as text."""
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
    out.append(f"Lagrangian  L = {_e(model.lagrangian)}")
    out.append("mass matrix M(q) =")
    out.append(_matrix(mech.mass_matrix))
    out.append(f"potential   V(q) = {_e(mech.potential)}")
    out.append(f"energy      E = {_e(mech.energy)}")
    out.append("")
    out.append("equations of motion  M(q) q_ddot + c(q, q_dot) + grad V(q) = 0:")
    out.append("  c(q, q_dot) = " + ("0" if all(e == 0 for e in mech.coriolis) else ""))
    if any(e != 0 for e in mech.coriolis):
        out.append(_matrix(mech.coriolis))
    out.append("  grad V = [" + ", ".join(_e(e) for e in mech.potential_gradient) + "]")
    out.extend(equations_of_motion(model))
    out.append("")
    out.extend(flights(model))
    out.append("")
    for g in model.guards:
        out.append(f"guard {g.name}:  h = {_e(g.h)}   (impact when h reaches 0 from h < 0)")
        out.append("    dh/dq = [" + ", ".join(_e(e) for e in g.dh) + "]")
        if g.dh_du.cols:
            out.append("    dh/du = [" + ", ".join(_e(e) for e in g.dh_du) + "]")
        if g.constraints.rows:
            coords = [c.name for c in model.coordinates]
            for k in range(g.constraints.rows):
                terms = " + ".join(
                    f"({_e(a)}) d{c}" for a, c in zip(g.constraints.row(k), coords, strict=True) if a != 0
                )
                out.append(f"    constraint eta^{k + 1} = {terms}")
        law = derive_reset(model, g.name)
        out.extend(reset_law(law, model))
        if law.kind != "elastic":
            out.append(
                f"  other laws for this guard: {', '.join(k for k in KINDS if k != law.kind)} (derive.impact.derive_reset)"
            )
        out.append("")
    for s in model.symmetries:
        comps = ", ".join(f"{c.name}: {_e(x)}" for c, x in zip(model.coordinates, s.generator, strict=True) if x != 0)
        out.append(f"symmetry {s.name}:  xi_Q = {{{comps}}}")
        out.append(f"    momentum map      J = {_e(s.momentum_map)}")
        out.append(f"    locked inertia    I_locked = {_e(s.locked_inertia)}")
        out.append(f"    connection        A = {_e(s.connection)}")
        flags = model.invariance[s.name]
        out.append(f"    L invariant: {'yes' if flags['lagrangian'] else 'no (see warnings)'}")
        for gname, _ in s.guard_variations:
            out.append(f"    guard {gname} invariant: {'yes' if flags[gname] else 'no (see warnings)'}")
        out.append("")
    if model.name == "wedge_billiard" and model.hash == load_builtin("wedge_billiard").hash:
        out.extend(wedge_maps())
        out.append("")
    if model.warnings:
        out.append("warnings:")
        out.extend(f"    - {w}" for w in model.warnings)
    return "\n".join(out).rstrip() + "\n"

"""Paper 1's equations and claims checked against the derivation (derive.impact).

Each function returns a :class:`verify.claims.Claim`.  Symbolic checks simplify
the difference between the derived and the printed expression (with m, I, R
positive where a square root needs it); numeric checks use seeded states and
the independent raw-impulse solve of :mod:`verify.reference`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import sympy as sp

import derive
from derive.evaluate import OK, ResetEvaluator
from derive.expr import real_symbol
from derive.impact import ResetLaw, derive_reset
from derive.model import ImpactModel
from verify.agreement_core import bound
from verify.claims import Check, Claim, Criterion, Direction, General
from verify.paper1.fig56_claims import spin_direction, stable_limit_cycle
from verify.reference import RawModel, sample_impacts, solve_impulse

S = real_symbol


@cache
def disk() -> ImpactModel:
    return derive.load_builtin("bouncing_disk")


@cache
def disk_law(kind: str | None = None) -> ResetLaw:
    return derive_reset(disk(), "table", kind)  # type: ignore[arg-type]


def _positive(expr: sp.Expr) -> sp.Expr:
    return expr.xreplace({S(n): sp.Symbol(n, positive=True) for n in ("m", "I", "R")})


def elastic_reset() -> Claim:
    ok_all = []
    for name in derive.builtin_names():
        model = derive.load_builtin(name)
        for g in model.guards:
            if g.law != "energy":
                continue  # eq. (4) is the energy-balance law (vibrating_table's guard uses Newton's)
            law = derive_reset(model, g.name, "elastic")
            m = sp.Matrix(model.mechanics.mass_matrix)
            a = sp.Matrix(g.dh)
            grad = m.LUsolve(a.T)
            v = sp.Matrix(model.velocities)
            printed = v - 2 * (a * v)[0, 0] / (a * grad)[0, 0] * grad
            ok_all.append(all(sp.simplify(x) == 0 for x in (sp.Matrix(law.qd_plus) - printed)))
    return Claim(
        "paper1.eq4.elastic_reset",
        "paper1",
        "eqs. (3)-(4)",
        "for a natural Lagrangian the Weierstrass–Erdmann conditions give Delta(v) = v - 2 dh(v)/dh(grad h) grad h",
        "confirmed-symbolic" if all(ok_all) else "refuted",
        f"the reset derived from the impulse equations and the energy balance (derive/impact.py) equals eq. (4) built "
        f"from M^-1 dh^T, symbolically, for all {len(ok_all)} energy-law guards of the built-in models; it is an "
        "involution and "
        "conserves energy (tests/derive/test_impact.py)",
        f"disk: {list(disk_law('elastic').qd_plus)}",
        kind="formula",
    )


def momentum_preserved() -> Claim:
    results = []
    for name in ("bouncing_disk", "disk_on_parabola"):
        model = derive.load_builtin(name)
        for sym in model.symmetries:
            for g in model.guards:
                law = derive_reset(model, g.name, "elastic")
                sub = dict(zip(model.velocities, law.qd_plus, strict=True))
                results.append(
                    sp.simplify(sym.momentum_map.xreplace(sub) - sym.momentum_map) == 0
                    and sp.simplify(sym.connection.xreplace(sub) - sym.connection) == 0
                )
    general = _momentum_identity()
    return Claim(
        "paper1.eq7.momentum_preserved",
        "paper1",
        "eq. (7), Definition 3",
        "for a G-invariant guard the elastic reset preserves the momentum map and the connection",
        "confirmed-symbolic" if all(results) and general else "refuted",
        "in general (any symmetric mass matrix M on three coordinates, any generator xi_Q and guard gradient a "
        "with a(xi_Q) = 0, the G-invariance of the guard): J = xi_Q^T M v and the reset (4) v+ = v - 2 a(v)/(a M^-1 "
        "a^T) M^-1 a^T give J+ - J- = -2 a(v)/(a M^-1 a^T) a(xi_Q) = 0 "
        f"({'symbolic, with M^-1 = adj(M)/det(M)' if general else 'NOT reproduced'}), and A = J/(xi_Q^T M xi_Q) with "
        "a denominator of q alone; on the paper's own case, J = I theta_dot and A = theta_dot are unchanged by the "
        "elastic reset of the table and of the parabola (both rotation-invariant), symbolically "
        f"({sum(results)}/{len(results)} guards); also for J = x y_dot - y x_dot at a circular guard (tests)",
        "J(Delta(v)) - J(v) = 0",
        kind="general",
        general=General(
            range="every natural mechanical system with a G-invariant guard and the elastic reset (4) (symbolic, n = 3)",
            paper_case="the disk of Example 1 on the table and on the parabola (§VI), J = I theta_dot",
            included=bool(results),
            holds_at_paper_case=all(results),
            holds="every G-invariant guard",
            fails="" if all(results) and general else "J or A changes at a G-invariant guard",
        ),
    )


def _momentum_identity() -> bool:
    """J(Delta(v)) = J(v) for the elastic reset (4) with a generic symmetric M (3 x 3), generator xi and guard
    gradient a with a(xi) = 0: xi^T M adj(M) a^T = det(M) a(xi), so the jump -2 a(v)/(a M^-1 a^T) xi^T a^T is 0."""
    m = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"m{min(i, j)}{max(i, j)}", real=True))
    xi = sp.Matrix(sp.symbols("xi1:4", real=True))
    a = sp.Matrix([sp.symbols("a1:4", real=True)])
    v = sp.Matrix(sp.symbols("v1:4", real=True))
    adj, det = m.adjugate(), m.det()
    grad = adj * a.T  # det(M) M^-1 a^T
    jump = -2 * (a * v)[0] / (a * grad)[0] * (xi.T * m * grad)[0]  # det(M) cancels
    invariant = {a[2]: -(a[0] * xi[0] + a[1] * xi[1]) / xi[2]}  # a(xi) = 0
    return sp.expand((xi.T * m * grad)[0] - det * (a * xi)[0]) == 0 and sp.simplify(jump.xreplace(invariant)) == 0


def constrained_reset() -> Claim:
    law = disk_law()
    model = disk()
    m = sp.Matrix(model.mechanics.mass_matrix)
    v = sp.Matrix(model.velocities)
    vp = sp.Matrix(law.qd_plus)
    a = sp.Matrix(model.guards[0].dh)
    impulse = m * (vp - v) - law.eps * a.T - law.lifted_constraints.T * law.lam
    constraint = law.lifted_constraints * vp
    e = model.mechanics.energy
    balance = e.xreplace(dict(zip(model.velocities, law.qd_plus, strict=True))) - e + law.eps * law.guard_rate
    # exact reduction first (:func:`_vanish`); SymPy's simplify where that does not decide
    ok_sym = _vanish([*impulse, *constraint], S("u")) or (
        all(sp.simplify(x) == 0 for x in impulse) and all(sp.simplify(x) == 0 for x in constraint)
    )
    ok_bal = _vanish([_positive(balance)], S("u")) or sp.simplify(_positive(sp.expand(balance))) == 0
    raw = RawModel(model, "table")
    ev = ResetEvaluator(law, model.parameter_values)
    p = np.array(model.parameter_values)
    worst = 0.0
    for q, qd, u, ud in sample_impacts(model, "table", 1000, seed=11):
        r = ev(q, qd, u, ud)
        assert r.status == OK and r.qd_plus is not None
        ref, _, _ = solve_impulse(raw.at(q, u, ud, p), qd)
        worst = max(worst, float(np.max(np.abs(r.qd_plus - ref)) / max(1.0, float(np.max(np.abs(ref))))))
    ok = ok_sym and ok_bal and worst <= 1e-10
    return Claim(
        "paper1.eq9.constrained_reset",
        "paper1",
        "Definition 4, eqs. (9)-(10); §V impact law",
        "M(v+ - v-) = eps dh + lam eta_g, eta_g(v+) = 0, -E+ + E- = eps (dh/du) u_dot",
        "confirmed-symbolic" if ok else "refuted",
        "the closed form (lam = -G^-1 eta_g(v-), eps the separating root of the energy quadratic) satisfies the "
        f"impulse equation, the constraint and the energy balance of the disk identically ({'yes' if ok_sym and ok_bal else 'no'}); "
        f"a generic root finder on the raw equations agrees at 1,000 states with u_dot != 0 (max rel. error {bound(worst)})",
        f"theta_dot+ = {law.qd_plus[2]}",
        kind="formula",
    )


def reset_u0() -> Claim:
    law = disk_law()
    m, inertia, r = S("m"), S("I"), S("R")
    x, xd, yd, thd = S("x"), S("x_dot"), S("y_dot"), S("theta_dot")
    ud, vd = S("u_dot"), S("v_dot")
    px, py, pth = m * xd, m * yd, inertia * thd
    printed = [
        r * m / (inertia + m * r**2) * (r * px - pth),
        sp.sqrt(
            px**2
            + (py - m * (ud * x + vd)) ** 2
            + m / inertia * pth**2
            - m / (inertia + m * r**2) * (r * px - pth) ** 2
        )
        + m * (ud * x + vd),
        inertia / (inertia + m * r**2) * (pth - r * px),
    ]
    ours = [m * law.qd_plus[0], m * law.qd_plus[1], inertia * law.qd_plus[2]]
    at0 = {S("u"): 0}
    ok = all(
        sp.simplify(_positive(sp.simplify(o.xreplace(at0)) - pr)) == 0 for o, pr in zip(ours, printed, strict=True)
    )
    return Claim(
        "paper1.sec5.reset_u0",
        "paper1",
        "§V, closed forms for u = 0",
        "p_x+ = Rm/(I + mR^2) (R p_x - p_theta), p_y+ = sqrt(...) + m(u_dot x + v_dot), p_theta+ = I/(I + mR^2)(p_theta - R p_x)",
        "confirmed-symbolic" if ok else "refuted",
        "the derived constrained reset at u = 0, with its u_dot and v_dot terms, minus the printed forms simplifies to 0 "
        "(m, I, R > 0)",
        f"p_theta+ = {sp.simplify(ours[2].xreplace(at0))}",
        kind="formula",
    )


def rotation_change_of_variables(n_states: int = 1000) -> Claim:
    law = disk_law()
    model = disk()
    u = S("u")
    still = {S("u_dot"): 0, S("v_dot"): 0}
    args = [*model.coordinates, *model.velocities, u, S("v"), *model.parameters]
    f = sp.lambdify(args, law.qd_plus.xreplace(still))
    rng = np.random.default_rng(11)
    p = model.parameter_values
    worst, done, agree = 0.0, 0, 0
    while done < n_states:
        q = rng.uniform(-1, 1, 3)
        v = rng.normal(size=3) * 2
        uu = rng.uniform(-1.2, 1.2)
        if v[0] * np.sin(uu) - v[1] * np.cos(uu) <= 0:
            continue
        rot = np.array([[np.cos(uu), -np.sin(uu)], [np.sin(uu), np.cos(uu)]])
        local = np.concatenate([rot.T @ v[:2], v[2:]])
        at0 = np.asarray(f(*q, *local, 0.0, 0.0, *p), dtype=float).ravel()
        predicted = np.concatenate([rot @ at0[:2], at0[2:]])
        got = np.asarray(f(*q, *v, uu, 0.0, *p), dtype=float).ravel()
        err = float(np.max(np.abs(got - predicted)) / max(1.0, float(np.max(np.abs(got)))))
        worst, agree = max(worst, err), agree + (err <= 1e-12)
        done += 1
    return Claim(
        "paper1.sec5.rotation_change_of_variables",
        "paper1",
        "§V",
        "with u_dot = v_dot = 0 the reset for u != 0 follows from the u = 0 one by a rotational change of variables",
        "confirmed-numeric" if worst <= 1e-12 else "refuted",
        f"Delta_u(v) = R(u) Delta_0(R(u)^T v) on (x_dot, y_dot), theta_dot unchanged, at {n_states} random approaching "
        f"states (max rel. error {bound(worst)})",
        "Delta_u = R(u) o Delta_0 o R(u)^T",
        kind="formula",
        checks=(Check("random approaching states within 1e-12", done, agree),),
    )


def spin_changes() -> Claim:
    law = disk_law()
    change = sp.simplify(law.qd_plus[2] - S("theta_dot"))
    ev = ResetEvaluator(law, disk().parameter_values)
    r = ev([0.0, 0.1, 0.0], [1.0, -2.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    ok = change != 0 and r.qd_plus is not None and abs(r.qd_plus[2]) > 0
    return Claim(
        "paper1.fig1.spin_changes",
        "paper1",
        "Fig. 1, Remark 1",
        "with the rolling constraint at impact the spin changes: omega- != omega+",
        "confirmed-symbolic" if ok else "refuted",
        f"theta_dot+ - theta_dot- = {change} (not identically 0); a disk dropped without spin at x_dot = 1 leaves with "
        f"theta_dot+ = {r.qd_plus[2] if r.qd_plus is not None else float('nan'):.6g}; the elastic law keeps theta_dot",
        str(change),
        kind="formula",
    )


def _polynomial_form(
    m: sp.MatrixBase, angle: sp.Symbol
) -> tuple[sp.Matrix, list[sp.Expr], tuple[sp.Symbol, ...]] | None:
    """``m`` with s = sin(angle), c = cos(angle) and r = sqrt(rho) put in (one square root at most),
    the polynomials r**2 - rho and s**2 + c**2 - 1 and the generators (r, s, c); None when ``m``
    has another root or the angle elsewhere.  The two polynomials' leading monomials (lex
    r > s > c) are coprime, so they are a Groebner basis and a remainder modulo them is
    canonical: an expression whose numerator reduces to 0 lies in the ideal, so it is zero
    wherever s, c and r are what they stand for."""
    s_, c_, r_ = sp.symbols("s_ c_ r_", real=True)
    e = sp.Matrix(m).xreplace({sp.sin(angle): s_, sp.cos(angle): c_})
    roots = {p.base for p in e.atoms(sp.Pow) if p.exp.is_Rational and p.exp.q == 2}
    if len(roots) > 1 or e.has(angle):
        return None
    basis = [s_**2 + c_**2 - 1]
    if roots:
        rho = roots.pop()
        e = e.replace(
            lambda z: z.is_Pow and z.base == rho and z.exp.is_Rational and z.exp.q == 2,
            lambda z: r_ ** int(2 * z.exp),
        )
        basis.insert(0, r_**2 - rho)
    return e, basis, (r_, s_, c_)


def _zero_modulo(expr: sp.Expr, basis: list[sp.Expr], gens: tuple[sp.Symbol, ...]) -> bool:
    """The numerator of ``expr`` reduces to 0 modulo ``basis`` (False where SymPy's polynomial
    algebra does not apply: the callers then simplify)."""
    num, _ = sp.fraction(sp.together(expr))
    try:
        _, rem = sp.reduced(sp.expand(num), basis, *gens, order="lex")
    except (sp.PolynomialError, NotImplementedError):
        return False
    return bool(rem == 0)


def _vanish(exprs: list[sp.Expr], angle: sp.Symbol) -> bool:
    """True when every expression (rational in sin(angle), cos(angle), one square root and other
    symbols) is exactly zero (:func:`_polynomial_form`); False when that is not shown (the caller
    then simplifies).  A generic ``simplify`` of the constrained disk law's identities takes 35 s."""
    form = _polynomial_form(sp.Matrix(exprs), angle)
    return form is not None and all(_zero_modulo(e, form[1], form[2]) for e in form[0])


def _det_vanishes(jac: sp.MatrixBase, angle: sp.Symbol) -> bool:
    """True when det ``jac`` is exactly zero, by :func:`_polynomial_form` on its entries (a generic
    ``simplify`` of the constrained disk reset's determinant takes about 40 s)."""
    form = _polynomial_form(jac, angle)
    return form is not None and _zero_modulo(form[0].det(method="berkowitz"), form[1], form[2])


def not_volume_preserving() -> Claim:
    model = disk()
    v = list(model.velocities)
    jac_c = _positive(sp.Matrix(disk_law().qd_plus).jacobian(v))
    det_c = sp.Integer(0) if _det_vanishes(jac_c, S("u")) else sp.simplify(jac_c.det())
    det_e = sp.simplify(sp.Matrix(disk_law("elastic").qd_plus).jacobian(v).det())
    ok = det_c == 0 and det_e == -1
    return Claim(
        "paper1.sec6.not_volume_preserving",
        "paper1",
        "§VI",
        "the constrained impact law (9) is not volume-preserving, unlike the slippery law (5)",
        "confirmed-symbolic" if ok else "refuted",
        f"the velocity Jacobian determinant of the constrained disk reset is {det_c}: every post-impact velocity "
        "satisfies eta_g(v+) = 0, so the map collapses one dimension; the elastic reset's is "
        f"{det_e} (a reflection: volume-preserving, orientation-reversing, so |det| = 1 rather than det = 1)",
        f"det = {det_c} (constrained), {det_e} (elastic)",
        kind="formula",
    )


def rolling_sign() -> Claim:
    g = disk().guards[0]
    form = g.constraints.row(0)
    ok = form[0].xreplace({S("u"): 0}) == 1 and form[2] == S("R")
    # The rule at u = 0 under both orientations of theta: the form's kernel, and the form with theta -> -theta.
    xd, td, r = S("x_dot"), S("theta_dot"), S("R")
    ccw = sp.solve(sp.Eq(form[0].xreplace({S("u"): 0}) * xd + form[2] * td, 0), xd)
    cw = sp.solve(sp.Eq(form[0].xreplace({S("u"): 0}) * xd - form[2] * td, 0), xd)
    holds_cw = ok and cw == [r * td]
    return Claim(
        "paper1.sec3.rolling_condition",
        "paper1",
        "§III",
        "rolling without slipping is x_dot = R theta_dot",
        "confirmed-symbolic" if holds_cw else ("corrected" if ok else "refuted"),
        "reading: theta measured clockwise (the usual rolling convention: a disk rolling towards +x turns "
        "clockwise); §III and Example 1 do not fix the orientation of theta, and under this reading the printed rule "
        f"is exact (the form's kernel with theta -> -theta at u = 0: x_dot = {cw[0] if cw else '?'}). The paper's own "
        "form eta~ = R dtheta + cos(u) dx + sin(u) dy (§V) fixes the opposite orientation: it vanishes at u = 0 for "
        f"x_dot = {sp.sstr(ccw[0]) if ccw else '?'}".replace("-R*theta_dot", "-R theta_dot")
        + " (theta counter-clockwise). So §III and §V use opposite orientations of theta; the rule itself is not "
        "wrong. impactgen uses the §V form, and the §V closed forms (paper1.sec5.reset_u0) agree with it",
        "x_dot = -R*theta_dot",
        judged={
            "reading": "theta clockwise-positive in §III (exact); theta counter-clockwise as in the §V form gives "
            "x_dot = -R theta_dot (the same rolling condition in the other orientation)",
            "consistency": "paper1.sec5.reset_u0 and paper1.eq9.constrained_reset use the §V form (theta "
            "counter-clockwise); paper1.fig6.spin_direction states its spins in both orientations",
        },
        kind="formula",
    )


#: Remark 1's test models (verify/models/): with the built-in bouncing_disk, the four
#: combinations of "D invariant under the rotation" and "eta(xi_Q) = 0" (see :func:`remark1_cause`).
REMARK1_MODELS = ("remark1_slanted_rolling", "remark1_slider", "remark1_sticky")
MODELS_DIR = Path(__file__).resolve().parents[1] / "models"


def _lie_derivative(form: sp.Matrix, xi: sp.Matrix, q: list[sp.Symbol]) -> sp.Matrix:
    """(L_xi eta)_j = xi^i d_i eta_j + eta_i d_j xi^i for a 1-form eta (a row) and a vector field xi on Q."""
    n = len(q)
    return sp.Matrix(
        [[sum(xi[i] * sp.diff(form[j], q[i]) + form[i] * sp.diff(xi[i], q[j]) for i in range(n)) for j in range(n)]]
    )


@dataclass(frozen=True)
class Remark1Case:
    """One model of Remark 1's test: whether D = ker(eta) is invariant under the group action, the form on
    the generator eta(xi_Q), the jump of J at the constrained impact (9) and its predicted form."""

    model: str
    constraint: str
    invariant: bool
    eta_xi: sp.Expr
    jump: sp.Expr
    identity: bool  # J+ - J- = lam . eta_g(xi_Q) and C_g xi_Q = eta(xi_Q), symbolically
    guard_invariant: bool  # dh(xi_Q) = 0

    @property
    def preserved(self) -> bool:
        return self.jump == 0

    def describe(self) -> str:
        return (
            f"{self.model} (constraint {self.constraint}; D {'invariant' if self.invariant else 'not invariant'}, "
            f"eta(xi_Q) = {self.eta_xi}): J+ - J- = {self.jump}"
        )


def remark1_case(model: ImpactModel) -> Remark1Case:
    """Remark 1's quantities for ``model`` (one guard with constraint forms, one symmetry), from impactgen's
    own derivation: the constrained law (9) of :func:`derive.impact.derive_reset`, the declared generator and
    momentum map.  D is invariant under the flow of xi_Q iff L_xi eta vanishes on D for each form, i.e. the
    rows of L_xi C lie in the span of C: rank [C; L_xi C] = rank C."""
    (sym,) = model.symmetries
    (g,) = model.guards
    law = derive_reset(model, g.name)
    q = list(model.coordinates)
    xi = sp.Matrix(sym.generator)
    c = sp.Matrix(g.constraints)
    lie = sp.Matrix.vstack(*[_lie_derivative(c.row(i), xi, q) for i in range(c.rows)])
    invariant = sp.Matrix.vstack(c, lie).rank(simplify=True) == c.rank(simplify=True)
    sub = dict(zip(model.velocities, law.qd_plus, strict=True))
    jump = sp.simplify(sym.momentum_map.xreplace(sub) - sym.momentum_map)
    eta_xi = sp.simplify((c * xi)[0, 0]) if c.rows == 1 else sp.simplify(c * xi)
    predicted = (law.lam.T * law.lifted_constraints * xi)[0, 0]
    lifted_same = all(sp.simplify(e) == 0 for e in law.lifted_constraints * xi - c * xi)  # C_g xi_Q = eta(xi_Q)
    constraint = " + ".join(
        f"({sp.sstr(c[0, j])}) d{q[j]}" if c[0, j].is_Add else f"{sp.sstr(c[0, j])} d{q[j]}".replace("1 d", "d")
        for j in range(len(q))
        if c[0, j] != 0
    )
    return Remark1Case(
        model=model.name,
        constraint=constraint,
        invariant=bool(invariant),
        eta_xi=eta_xi,
        jump=jump,
        identity=lifted_same and sp.simplify(jump - predicted) == 0,
        guard_invariant=sp.simplify((sp.Matrix(g.dh) * xi)[0, 0]) == 0,
    )


def remark1_cases() -> list[Remark1Case]:
    """The built-in disk and the three models of :data:`REMARK1_MODELS`."""
    models = [disk(), *(derive.load(MODELS_DIR / f"{name}.toml") for name in REMARK1_MODELS)]
    return [remark1_case(m) for m in models]


def remark1_cause() -> Claim:
    cases = {c.model: c for c in remark1_cases()}
    own, slanted, slider, sticky = (cases[n] for n in ("bouncing_disk", *REMARK1_MODELS))
    # X = D not invariant, Y = J not preserved.
    x_without_y = (not slider.invariant) and slider.preserved
    y_without_x = own.invariant and not own.preserved
    # The deciding criterion: J preserved iff eta(xi_Q) = 0, with the identity J+ - J- = lam . eta_g(xi_Q)
    # on every model (all four combinations of invariance and eta(xi_Q)).
    decides = all(c.identity and c.guard_invariant and (c.preserved == (c.eta_xi == 0)) for c in cases.values()) and {
        (c.invariant, c.eta_xi == 0) for c in cases.values()
    } == {(True, True), (True, False), (False, True), (False, False)}
    deciding = (
        "J is preserved at every impact iff the constraint forms vanish on the generator, eta_g(xi_Q) = 0 "
        "(xi_Q in D), whether D is invariant or not"
    )
    proof = (
        "for a G-invariant Lagrangian and guard (dh(xi_Q) = 0, checked on every model) J = xi_Q^T M q_dot, and "
        "the impulse equations of (9), M (q_dot+ - q_dot-) = eps dh^T + C_g^T lam, give J+ - J- = eps dh(xi_Q) + "
        "lam . C_g xi_Q = lam . eta_g(xi_Q) (C_g xi_Q = eta_g(xi_Q) since dh(xi_Q) = 0); lam = -G^-1 C_g q_dot- with "
        "G = C_g M^-1 C_g^T invertible, so as q_dot- varies lam covers R^k and J+ - J- vanishes for every "
        "pre-impact state iff eta_g(xi_Q) = 0. The identity J+ - J- = lam . eta_g(xi_Q) holds symbolically on "
        "the derived law of each model"
    )
    verdict = (
        "corrected"
        if decides and (x_without_y or y_without_x)
        else ("refuted" if not decides else "confirmed-symbolic")
    )
    listing = "; ".join(c.describe() for c in cases.values())
    return Claim(
        "paper1.remark1.symmetry_breaking",
        "paper1",
        "Remark 1",
        "if the constraint distribution D is not invariant under the group action, the momentum map is no longer "
        "preserved, i.e. (7) is no longer true (the invariance of D is what decides whether the constrained "
        "impact law (9) breaks the symmetry)",
        verdict,
        "judged as a criterion (X = D not invariant under the group action, Y = J not preserved at impact), in "
        "both directions, each with a model derived by impactgen (derive_reset, law (9); D = ker eta invariant "
        "under the flow of xi_Q iff L_xi eta vanishes on D): "
        f"{listing}. X without Y: {slider.model} has a non-invariant D and J preserved "
        f"({'counterexample' if x_without_y else 'not a counterexample'}). Y without X: the paper's own disk "
        f"(bouncing_disk, the rolling constraint of Example 1) has an invariant D and J jumps "
        f"({'counterexample' if y_without_x else 'not a counterexample'}); so does {slanted.model} with a "
        f"non-invariant D, and {sticky.model} with an invariant D preserves J. So invariance of D does not "
        f"decide. Corrected criterion: {deciding}. Proof: {proof}"
        + ("" if decides else " (NOT reproduced on every model)"),
        "J+ - J- = lam*eta_g(xi_Q)",
        judged={
            "reading": "Remark 1 read as the criterion it is used as (the rolling law breaks the symmetry because "
            "D is not invariant); the weaker reading 'non-invariance of D can break (7)' is true "
            f"({slanted.model}) but does not decide, since the paper's own invariant D breaks it too",
            "direction": f"X without Y ({slider.model}: D not invariant, J preserved) and Y without X (bouncing_disk: "
            "D invariant, J jumps): both counterexamples; the criterion eta_g(xi_Q) = 0 decides on all four models",
            "consistency": "paper1.eq7.momentum_preserved (elastic resets, no constraint) and paper1.fig1.spin_changes "
            "(the disk's jump) agree with the mechanism lam . eta_g(xi_Q)",
        },
        kind="criterion",
        criterion=Criterion(
            condition="the constraint distribution D is not invariant under the group action",
            consequence="the momentum map J is not preserved at the constrained impact (9)",
            x_without_y=Direction(slider.model, x_without_y, slider.describe()),
            y_without_x=Direction("bouncing_disk (the paper's disk)", y_without_x, own.describe()),
            deciding=deciding,
            proof=proof,
        ),
        checks=(
            Check(
                "models with J+ - J- = lam . eta_g(xi_Q) symbolically",
                len(cases),
                sum(c.identity for c in cases.values()),
            ),
        ),
    )


def moving_guard_energy() -> Claim:
    model = disk()
    law = disk_law("moving")
    ev = ResetEvaluator(law, model.parameter_values)
    raw = RawModel(model, "table")
    p = np.array(model.parameter_values)
    worst = 0.0
    for q, qd, u, ud in sample_impacts(model, "table", 500, seed=5):
        r = ev(q, qd, u, ud)
        assert r.qd_plus is not None and r.eps is not None
        de = raw.energy(q, r.qd_plus, p) - raw.energy(q, qd, p)
        worst = max(worst, abs(de + r.eps * raw.at(q, u, ud, p).b) / max(1.0, abs(de)))
    return Claim(
        "paper1.eq5.moving_guard",
        "paper1",
        "eq. (5), controlled form (10)",
        "with a moving guard the reset satisfies -E+ + E- = eps (dh/du) u_dot: energy is injected or removed",
        "confirmed-numeric" if worst <= 1e-10 else "refuted",
        f"the derived moving-guard reset of the table at 500 random states with u_dot != 0: max |E+ - E- + eps h_u u_dot| "
        f"relative {bound(worst)}",
        "E+ - E- = -eps*h_u*u_dot",
        kind="formula",
    )


def momentum_map_example() -> Claim:
    (rot,) = disk().symmetries
    ok = rot.momentum_map == S("I") * S("theta_dot") and rot.connection == S("theta_dot")
    return Claim(
        "paper1.ex1.momentum_map",
        "paper1",
        "Example 1",
        "for the planar disk J = I theta_dot and A = theta_dot",
        "corrected" if ok else "refuted",
        "derived J = xi_Q^T M q_dot = I theta_dot and A = J / (xi_Q^T M xi_Q) = theta_dot; the text reads "
        "'I(x, y, theta; x_dot, y_dot, theta) = I theta', a typo for J(...; theta_dot) = I theta_dot (the lost "
        "J and dots may be an artefact of the text version of the paper)",
        f"J = {rot.momentum_map}, A = {rot.connection}",
        judged={
            "reading": "the printed 'I(x, y, theta; x_dot, y_dot, theta) = I theta' has no reading as a momentum map "
            "(I theta is not linear in the velocities); the corrected term: J(x, y, theta; x_dot, y_dot, theta_dot) "
            "= I theta_dot",
        },
        kind="formula",
    )


@cache
def claims() -> list[Claim]:
    """Every paper-1 claim, in paper order."""
    return [
        elastic_reset(),
        moving_guard_energy(),
        momentum_map_example(),
        momentum_preserved(),
        rolling_sign(),
        constrained_reset(),
        remark1_cause(),
        reset_u0(),
        rotation_change_of_variables(),
        spin_changes(),
        not_volume_preserving(),
        stable_limit_cycle(),
        spin_direction(),
    ]

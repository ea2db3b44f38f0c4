"""Reset laws: Weierstrass–Erdmann, moving guards, symmetry-breaking constrained impacts.

Notation (all at the impact configuration q, controls u, rates u_dot):

    a     = dh/dq                      (1 x n row, the guard's differential)
    b     = (dh/du) . u_dot            (the guard's own rate, dh/dt; paper 1 eq. 10)
    grad  = M^{-1} a^T                 (metric gradient, g(grad h, .) = dh, paper 1 eq. 4)
    gamma = dh(grad h) = a M^{-1} a^T  (> 0)
    sigma = a q_dot + b                (rate of h along the motion; sigma^- > 0 means
                                        the state approaches the guard: the impact condition)

**Constraint lift** (paper 1 §III).  The guard's constraint forms eta^i (rows of C)
live on the level set N = {h = 0}.  They are lifted to TQ|_N with the
M-orthogonal projection onto TN,

    pi_g(w) = w - (a w / gamma) grad h,        eta_g = eta o pi_g,
    C_g     = C - (C grad h) a / gamma,

so that eta_g(grad h) = C_g grad h = 0 by construction.  (For the paper's disk on
the table and on the parabola, C grad h = 0 already, so C_g = C.)

**Impact equations** (paper 1 eq. 9; with a moving guard eq. 10):

    M (q_dot^+ - q_dot^-) = eps a^T + C_g^T lam                 (impulse)
    C_g q_dot^+ = 0                                             (constraints hold after impact)
    -E^+ + E^- = eps b                                          (energy balance)

*Multipliers in closed form.*  Write q_dot^+ = w + eps grad h with
w = q_dot^- + M^{-1} C_g^T lam.  Because C_g grad h = 0, the constraint equation
does not involve eps:

    G = C_g M^{-1} C_g^T   (k x k Gram matrix, SPD when dh and the forms are independent)
    lam = -G^{-1} C_g q_dot^-,     w = the M-orthogonal projection of q_dot^- onto ker C_g.

With a w = a q_dot^- and w^T M w = q_dot^-^T M q_dot^- - lam^T G lam, the energy
balance is the quadratic

    gamma/2 eps^2 + sigma^- eps - Q/2 = 0,     Q = lam^T G lam = -(C_g q_dot^-) . lam >= 0,

whose roots give the post-impact rate sigma^+ = sigma^- + gamma eps = +- sqrt(disc),
disc = (sigma^-)^2 + gamma Q.  *Root choice:* the post-impact velocity must leave
the guard (sigma^+ < 0, back into h < 0), so

    eps = -(sigma^- + sqrt(disc)) / gamma,     sigma^+ = -sqrt(disc).

The discriminant is never below (sigma^-)^2, so the root is always real.

Special cases (each derived by the same code, selected by ``kind``):

* ``elastic`` (paper 1 eqs. 3–4): no constraints, stationary guard (b = 0):
  Q = 0 and q_dot^+ = q_dot^- - 2 (a q_dot^-)/gamma grad h, an involution that
  conserves energy and, for a G-invariant guard, the momentum map (eq. 7).
* ``moving`` (eq. 5, controlled form eq. 10 without constraints):
  q_dot^+ = q_dot^- - 2 sigma^-/gamma grad h; the energy changes by -eps b.
* ``constrained`` (Definition 4, eqs. 9–10): the general case above.

**Newton law** (``law = "newton"``, restitution e in [0, 1]): the energy balance is
replaced by sigma^+ = -e sigma^-, so eps = -(1 + e) sigma^-/gamma and lam is the
same.  Without constraints and with e = 1 it coincides with the energy law.  With
constraints the two differ: enforcing eta_g removes the kinetic energy Q/2 of the
constrained tangential motion; the energy law returns it to the normal rebound
(|sigma^+| = sqrt(sigma^-^2 + gamma Q) > sigma^-), while Newton's law with e = 1
keeps |sigma^+| = sigma^- and so loses Q/2 (plus (1 - e^2) gamma^-1 sigma^-^2 / 2).

Simplification is targeted: only small scalars (gamma, C grad h, G, det G) go
through :func:`tidy`; no blind ``simplify`` is run on the final expressions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import sympy as sp

from derive.errors import ConstraintError, ModelError
from derive.model import ImpactModel, ResolvedGuard

Kind = Literal["elastic", "moving", "constrained"]
KINDS: tuple[Kind, ...] = ("elastic", "moving", "constrained")

#: Expressions with more operations than this are not passed to trigsimp.
TIDY_MAX_OPS = 300


def tidy(expr: sp.Expr, max_ops: int = TIDY_MAX_OPS) -> sp.Expr:
    """Targeted simplification of a small scalar: the smallest of a few cheap forms.

    Tries ``cancel``, ``trigsimp`` and ``factor_terms`` (each only when the input is
    small) and keeps whichever has the fewest operations; large inputs are
    returned unchanged, so this never blows up.
    """
    expr = sp.sympify(expr)
    if expr.is_number or expr.is_Symbol:
        return expr
    ops = sp.count_ops(expr)
    if ops > max_ops:
        return expr
    best, best_ops = expr, ops
    for f in (sp.cancel, lambda e: sp.trigsimp(sp.expand(e)), sp.factor_terms):
        try:
            cand = f(best)
        except (sp.PolynomialError, NotImplementedError, TypeError, ValueError):
            continue
        c_ops = sp.count_ops(cand)
        if c_ops < best_ops or (c_ops == best_ops and cand == 0):
            best, best_ops = cand, c_ops
    return best


def _keep(expr: sp.Expr, max_ops: int = TIDY_MAX_OPS) -> sp.Expr:
    """The no-simplification stand-in for :func:`tidy` (used to measure what tidy buys)."""
    return expr


def _tidy_matrix(m: sp.MatrixBase, t: Callable[[sp.Expr], sp.Expr] = tidy) -> sp.ImmutableMatrix:
    return sp.ImmutableMatrix(m.rows, m.cols, [t(e) for e in m])


#: Up to this size a dense M is inverted through its adjugate (det M then cancels from q_dot^+).
ADJUGATE_MAX_N = 4


def scaled_solve(
    mass: sp.MatrixBase, rhs: sp.MatrixBase, t: Callable[[sp.Expr], sp.Expr] = tidy
) -> tuple[sp.Matrix, sp.Expr]:
    """(Y, s) with M^{-1} rhs = Y / s, without a general symbolic inverse.

    Diagonal M: Y = rhs / diag(M), s = 1.  Dense M up to :data:`ADJUGATE_MAX_N`:
    Y = adj(M) rhs and s = det M (Berkowitz, division free), so that s cancels
    from every homogeneous ratio in the reset law.  Larger: an LU solve, s = 1.
    """
    if mass.is_diagonal():
        return sp.Matrix(rhs.rows, rhs.cols, lambda i, j: rhs[i, j] / mass[i, i]), sp.Integer(1)
    if mass.rows <= ADJUGATE_MAX_N:
        m = sp.Matrix(mass)
        return m.adjugate(method="berkowitz") * sp.Matrix(rhs), t(m.det(method="berkowitz"))
    return sp.Matrix(mass).LUsolve(sp.Matrix(rhs)), sp.Integer(1)


@dataclass(frozen=True)
class ResetLaw:
    """A reset law q_dot^+ = Delta(q, q_dot^-, u, u_dot, p) for one guard.

    Attributes:
        model: the model's name.
        guard: the guard's name.
        kind: ``"elastic"`` (eq. 4), ``"moving"`` (eqs. 5/10) or ``"constrained"`` (eqs. 9/10).
        law: ``"energy"`` or ``"newton"``.
        restitution: e for the Newton law, else None.
        q, qd_minus, u, u_dot, p: (n), (n), (n_u), (n_u), (n_p) input symbols.
        approach_rate: sigma^- = dh(q_dot^-) + h_u . u_dot; impact iff > 0.
        qd_plus: (n x 1) post-impact velocity.
        eps: the multiplier of dh.
        lam: (k x 1) multipliers of the lifted constraint forms.
        grad_h: (n x 1) metric gradient M^{-1} dh^T.
        gamma: dh(grad h).
        guard_rate: b = h_u . u_dot.
        lifted_constraints: (k x n) C_g, the forms eta_g = eta o pi_g.
        gram: (k x k) G = C_g M^{-1} C_g^T.
        energy_change: E^+ - E^- = -eps b for the energy law (general formula for Newton).
        separation_rate: sigma^+ = dh(q_dot^+) + b, < 0 after a valid impact.
    """

    model: str
    guard: str
    kind: Kind
    law: str
    restitution: sp.Expr | None
    q: tuple[sp.Symbol, ...]
    qd_minus: tuple[sp.Symbol, ...]
    u: tuple[sp.Symbol, ...]
    u_dot: tuple[sp.Symbol, ...]
    p: tuple[sp.Symbol, ...]
    approach_rate: sp.Expr
    qd_plus: sp.ImmutableMatrix
    eps: sp.Expr
    lam: sp.ImmutableMatrix
    grad_h: sp.ImmutableMatrix
    gamma: sp.Expr
    guard_rate: sp.Expr
    lifted_constraints: sp.ImmutableMatrix
    gram: sp.ImmutableMatrix
    energy_change: sp.Expr
    separation_rate: sp.Expr

    @property
    def args(self) -> tuple[sp.Symbol, ...]:
        """All inputs in ABI order: q, q_dot^-, u, u_dot, p."""
        return (*self.q, *self.qd_minus, *self.u, *self.u_dot, *self.p)

    def op_count(self) -> int:
        """Total SymPy operation count of q_dot^+ (before code generation's CSE)."""
        return int(sum(sp.count_ops(e) for e in self.qd_plus))


def default_kind(guard: ResolvedGuard, model: ImpactModel) -> Kind:
    """The law a guard uses: constrained if it has forms, moving if it has controls."""
    if guard.constraints.rows:
        return "constrained"
    if guard.dh_du.cols and any(e != 0 for e in guard.dh_du):
        return "moving"
    return "elastic"


def derive_reset(model: ImpactModel, guard: str, kind: Kind | None = None, *, simplify: bool = True) -> ResetLaw:
    """Derive the reset law of one guard in closed form.

    Args:
        model: the impact model.
        guard: the guard's name.
        kind: ``"elastic"`` drops constraints and guard motion (eq. 4);
            ``"moving"`` keeps guard motion, drops constraints (eqs. 5/10);
            ``"constrained"`` keeps both (eqs. 9/10).  Default: :func:`default_kind`.
        simplify: apply :func:`tidy` to the small intermediate scalars (default);
            ``False`` exists to measure what the targeted simplification buys.

    Returns:
        The :class:`ResetLaw`; the guard's ``law``/``restitution`` select the
        energy balance or Newton's rule.

    Raises:
        ConstraintError: the constraint Gram matrix is singular.
    """
    g = model.guard(guard)
    t = tidy if simplify else _keep
    kind = kind or default_kind(g, model)
    if kind not in KINDS:
        raise ModelError(f"unknown reset kind {kind!r}; use one of {', '.join(KINDS)}", model=model.name)
    mass = model.mechanics.mass_matrix
    qd = sp.Matrix(model.velocities)
    a = sp.Matrix(g.dh)
    n = len(model.coordinates)
    b = (
        sum((g.dh_du[i] * model.control_rates[i] for i in range(len(model.controls))), sp.Integer(0))
        if kind != "elastic"
        else sp.Integer(0)
    )
    # Scaled quantities (hats): Y = s grad h, gamma_hat = s gamma, Z = s M^-1 C_g^T,
    # G_hat = s G, lam = s lam_hat, eps = s eps_hat.  The scale s cancels from q_dot^+.
    y_hat, scale = scaled_solve(mass, a.T, t)
    gamma_hat = t((a * y_hat)[0, 0])
    sigma = (a * qd)[0, 0] + b

    cons = sp.Matrix(g.constraints) if kind == "constrained" else sp.zeros(0, n)
    k = cons.rows
    if k:
        c_grad = _tidy_matrix(cons * y_hat, t)
        c_g = (
            _tidy_matrix(cons - c_grad * a / gamma_hat, t) if any(e != 0 for e in c_grad) else sp.ImmutableMatrix(cons)
        )
        z_hat, _ = scaled_solve(mass, sp.Matrix(c_g).T, t)
        gram_hat = _tidy_matrix(sp.Matrix(c_g) * z_hat, t)
        det = t(gram_hat.det(method="berkowitz"))
        if det == 0:
            forms = [list(g.constraints.row(i)) for i in range(k)]
            raise ConstraintError(
                f"the constraint Gram matrix eta_g M^-1 eta_g^T of the forms {forms} is singular "
                "(the lifted forms are dependent or vanish on the guard)",
                model=model.name,
                part=f"guard '{guard}'",
                source=model.source,
            )
        cv = sp.Matrix(c_g) * qd
        if k == 1:
            lam_hat = sp.Matrix([-cv[0] / gram_hat[0, 0]])
            gamma_q = gamma_hat * cv[0] ** 2 / gram_hat[0, 0]
        else:
            lam_hat = -sp.Matrix(gram_hat).LUsolve(cv)
            gamma_q = -gamma_hat * (cv.T * lam_hat)[0, 0]
        w = qd + z_hat * lam_hat
        gram = sp.ImmutableMatrix(gram_hat / scale)
    else:
        c_g = sp.ImmutableMatrix.zeros(0, n)
        gram = sp.ImmutableMatrix.zeros(0, 0)
        lam_hat = sp.zeros(0, 1)
        w = qd
        gamma_q = sp.Integer(0)

    if g.law == "newton":
        e = g.restitution
        assert e is not None
        eps_hat = -(1 + e) * sigma / gamma_hat
    elif k:
        eps_hat = -(sigma + sp.sqrt(sigma**2 + gamma_q)) / gamma_hat
    else:
        # gamma Q = 0: the root sqrt(sigma^2) is |sigma| = sigma on the impact set sigma > 0.
        eps_hat = -2 * sigma / gamma_hat
    qd_plus = sp.ImmutableMatrix(w + eps_hat * y_hat)
    eps = scale * eps_hat
    lam = scale * lam_hat
    grad = y_hat / scale
    gamma = t(gamma_hat / scale)
    if g.law == "newton":
        # E^+ - E^- = 1/2 (q_dot^+ - q_dot^-)^T M (q_dot^+ + q_dot^-), evaluated in closed form.
        dv = sp.Matrix(qd_plus) - qd
        energy_change = sp.Rational(1, 2) * (dv.T * mass * (sp.Matrix(qd_plus) + qd))[0, 0]
    else:
        energy_change = -eps * b
    separation = (a * sp.Matrix(qd_plus))[0, 0] + b
    return ResetLaw(
        model=model.name,
        guard=guard,
        kind=kind,
        law=g.law,
        restitution=g.restitution,
        q=model.coordinates,
        qd_minus=model.velocities,
        u=model.controls,
        u_dot=model.control_rates,
        p=model.parameters,
        approach_rate=sigma,
        qd_plus=qd_plus,
        eps=eps,
        lam=sp.ImmutableMatrix(lam),
        grad_h=sp.ImmutableMatrix(grad),
        gamma=gamma,
        guard_rate=b,
        lifted_constraints=sp.ImmutableMatrix(c_g),
        gram=sp.ImmutableMatrix(gram),
        energy_change=energy_change,
        separation_rate=separation,
    )


def resets(model: ImpactModel) -> dict[str, ResetLaw]:
    """The default reset law of every guard, by guard name."""
    return {g.name: derive_reset(model, g.name) for g in model.guards}

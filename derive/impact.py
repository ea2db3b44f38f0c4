"""Reset laws: Weierstrass–Erdmann, moving guards, symmetry-breaking constrained impacts.

Notation (all at the impact configuration q, controls u, rates u_dot):

    a     = dh/dq                      (1 x n row, the guard's differential)
    b     = (dh/du) . u_dot + dh/dt   (the guard's own rate; dh/dt for a guard written in the
                                     time t, issue 16 §2; paper 1 eq. 10)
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

**Newton law with sticking** (``law = "newton"``, restitution e in [0, 1]).  The
energy balance of eq. (9)/(10) is replaced by Newton's rule for the normal rate and
every declared form holds, *raw*, on the post-impact velocity:

    M (q_dot^+ - q_dot^-) = eps a^T + C_g^T lam                 (impulse, same as eq. 9)
    a q_dot^+ + b = -e (a q_dot^- + b)                          (sigma^+ = -e sigma^-)
    C q_dot^+ = 0                                               (no slip after impact)

*Which rows carry the impulse.*  The rows [a; C_g] = T [a; C] with T = [[1, 0],
[-c/gamma, I]] (c = C grad h, a k-vector) span the same space as [a; C], so the
impulse, and with it q_dot^+, does not depend on the choice: writing
eps a^T + C_g^T lam = eps_raw a^T + C^T lam gives the same lam and

    eps_raw = eps - (c . lam) / gamma.

The lifted rows are kept because they decouple the unknowns (C_g grad h = 0, a M^-1
C_g^T = 0), so ResetLaw.eps and ResetLaw.lam keep their meaning for both laws:

    eps = -(1 + e) sigma^- / gamma,
    G lam = -C_g q_dot^- + (c / gamma) (e sigma^- + b),      G = C_g M^-1 C_g^T,
    q_dot^+ = q_dot^- + eps grad h + M^-1 C_g^T lam.

(From C q_dot^+ = C_g q_dot^+ + (c / gamma) a q_dot^+ and a q_dot^+ = -e sigma^- - b.)
Where C grad h = 0 (the paper's disk on the table and on the parabola) the extra
term vanishes and the law is the plain "Newton with lifted forms", C_g q_dot^+ = 0;
with c != 0 (a rod whose end strikes a rough floor) that older law let the
contact point slip by (c / gamma) a q_dot^+ after impact, which this law forbids.
For e = 0 on a stationary guard (b = 0) both laws coincide.  With a moving guard
and e = 0 they differ by M^-1 C_g^T G^-1 c b / gamma: the raw forms hold.

Without constraints and with e = 1 the Newton law coincides with the energy law
(also for a moving guard: eps = -2 sigma^-/gamma in both).  With constraints they
differ: the energy law returns the constrained tangential energy Q/2 to the normal
rebound (|sigma^+| = sqrt(sigma^-^2 + gamma Q) > sigma^-), Newton's keeps
|sigma^+| = e sigma^-.

*Energy of Newton with sticking* (stationary guard).  Split q_dot M-orthogonally into
ker A (A = [a; C], untouched by the impulse) and range M^-1 A^T; the kinetic energy
of the latter is 1/2 (A q_dot)^T W (A q_dot) with W = (A M^-1 A^T)^-1, so

    E^+ - E^- = 1/2 e^2 sigma^-^2 W_aa - 1/2 r^T W r,     r = A q_dot^- = (sigma^-, C q_dot^-).

Minimising r^T W r over C q_dot^- gives sigma^-^2 / gamma (the Schur complement of
W^-1), and W_aa = 1 / (gamma - kappa) with kappa = c^T G_0^-1 c, G_0 = C M^-1 C^T.
Hence the largest energy change over the states of one configuration is
1/2 sigma^-^2 (e^2 / (gamma - kappa) - 1 / gamma): the law never gains energy iff
e^2 <= 1 - kappa / gamma.  With c = 0 (kappa = 0) that is every e <= 1; with c != 0
and e near 1 some approaching states *gain* energy (tests/derive/test_newton_laws.py).

**Simultaneous impacts** (:func:`derive_simultaneous_reset`; paper 1 treats one guard
only).  Guards i = 1 .. m reached at the same instant each get their own impulse:
with A = [a_1; ...; a_m; C_1; ...; C_m] (raw forms),

    M (q_dot^+ - q_dot^-) = A^T mu,      (A M^-1 A^T) mu = (-(1 + e_i) sigma_i^-, -C q_dot^-),

i.e. a_i q_dot^+ + b_i = -e_i (a_i q_dot^- + b_i) and C_i q_dot^+ = 0 for every guard,
with e_i = 1 for an energy-law guard (energy conserving for stationary guards
without forms; the proof is in the function's docstring).  With one guard it is
the Newton law above (P = -eps_raw).  It is defined only where every normal
impulse P_i = -mu_i is >= 0.

**M^-1 at run time** (issue 15 §1).  Every law above reads M^-1 only through
X = M^-1 [a^T | C^T] (grad h = X e_1; M^-1 C_g^T = M^-1 C^T - grad h (C grad h)^T / gamma;
the stacked law's M^-1 A^T).  A diagonal M divides; a dense M(q) of up to
:data:`derive.mechanics.SYMBOLIC_SOLVE_MAX_N` coordinates is solved in closed form
(:func:`scaled_solve`: adjugate up to :data:`ADJUGATE_MAX_N`, LU beyond); from
:data:`derive.linsolve.RUNTIME_SOLVE_MIN_N` = 4 coordinates on, X is left as placeholder
symbols and recorded as a :class:`derive.linsolve.RuntimeSolve` (``ResetLaw.solves``), which
every backend solves numerically: the generated C by its Cholesky factorisation (the one the
equations of motion use), CasADi by ``casadi.solve``, NumPy by ``numpy.linalg.solve``.  The
k x k Gram matrices (G, K = A M^-1 A^T) stay symbolic in X: they are as small as the number of
forms and guards.  The runtime-solve law is the smaller one (operations of q_dot^+ and of the
solve's M and right-hand side, each subexpression once; tests/runtime/test_runtime_solve.py), the
chain benchmark of docs/benchmarks.md reports its size at each n, and the closed form of a
4-link chain's simultaneous corner impact does not finish within the 60 s derivation budget
while the runtime-solve law takes seconds (tests/runtime/test_runtime_solve.py).

Simplification is targeted: only small scalars (gamma, C grad h, G, det G) go
through :func:`tidy`; no blind ``simplify`` is run on the final expressions.

**Bounded cost.**  :func:`tidy` decides from the expression's structure alone
whether each candidate is affordable: ``cancel`` only
when the expanded form has at most :data:`TIDY_MAX_TERMS` terms (estimated without
expanding), at most :data:`TIDY_MAX_FUNCTIONS` distinct function applications and no
power that would make a polynomial of huge degree (``sin(u)**(1/512)``, ``x**40``);
``trigsimp(expand(e))`` only with at most :data:`TRIGSIMP_MAX_TERMS` terms and when every
function is sin, cos or tan of a linear argument (with hyperbolic functions trigsimp
factors polynomials for minutes).  Within those bounds SymPy's own running time
still varies with the process's hash seed (set iteration order): one trigsimp
of a 78-operation expression took 0.4 s or 24 s depending on PYTHONHASHSEED.
So each candidate also runs under a :data:`TIDY_CANDIDATE_SECONDS` budget and is
abandoned (its input kept) when it runs over.  This is the one place where
timing can change a derived form, so the structural bounds keep every built-in and
corpus candidate far below it: the slowest takes 0.35 s of the 5 s (measured over
two hash seeds).  A trigsimp of the compass gait's heel law (180 expanded terms) took
5.0 to 5.1 s, so its form depended on the machine (generated/ was stale on CI); it is
now beyond :data:`TRIGSIMP_MAX_TERMS`.  Each reset derivation also runs inside a
:data:`derive.budget.DERIVE_SECONDS` budget as a backstop.

**Boundary.**  :func:`derive_reset` and :func:`resets` are a boundary of
``derive``: a ModelError passes through unchanged; any other exception
(TypeError, ZeroDivisionError, OverflowError, PolynomialError, RecursionError ...)
becomes a :class:`derive.errors.DerivationError` naming the guard and the
original exception.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import sympy as sp

from derive import budget as budget_mod
from derive import sampling
from derive.budget import boundary, budget, derivation_error, step_error
from derive.errors import BudgetExceededError, ConstraintError, ModelError, SchemaError
from derive.linsolve import RuntimeSolve, needs_runtime_solve, runtime_solve
from derive.mechanics import is_diagonal
from derive.model import ImpactModel, ResolvedGuard
from derive.size import count_ops_at_most, dag_ops

Kind = Literal["elastic", "moving", "constrained", "extended"]
KINDS: tuple[Kind, ...] = ("elastic", "moving", "constrained")

#: Expressions with more operations than this are not passed to trigsimp.
TIDY_MAX_OPS = 300
#: cancel is tried only when the expansion has at most this many terms.
TIDY_MAX_TERMS = 200
#: trigsimp(expand(e)) is tried only when the expansion has at most this many terms.  The built-in
#: and corpus models' trigsimp inputs have at most 22; the compass gait's heel law has one of 180
#: whose trigsimp takes about 5 s, so near any time limit the law's form would depend on the machine.
TRIGSIMP_MAX_TERMS = 64
#: cancel and trigsimp are tried only with at most this many distinct function applications.
TIDY_MAX_FUNCTIONS = 12


#: A single simplification candidate in :func:`tidy` that runs longer than this is
#: abandoned (its input is kept).  The built-in and corpus models' slowest candidate takes 0.35 s.
TIDY_CANDIDATE_SECONDS = 5.0


class _SkipCandidate(BudgetExceededError):
    """Internal: one tidy candidate ran over :data:`TIDY_CANDIDATE_SECONDS`."""

    @classmethod
    def make(cls, seconds: float) -> ModelError:
        return cls(f"a simplification ran over {seconds:g} s")


def expanded_terms(expr: sp.Basic, cap: int = 10**6) -> int:
    """An upper estimate of the number of terms of ``expand(expr)``, computed without expanding.

    Sums add, products multiply, an integer power +-n of a k-term base gives
    C(k + n - 1, n) terms (denominators count too: ``cancel`` expands them);
    anything else counts as one term.  Saturates at ``cap``.
    """
    memo: dict[sp.Basic, int] = {}

    def count(e: sp.Basic) -> int:
        if e in memo:
            return memo[e]
        if e.is_Add:
            r = min(cap, sum(count(a) for a in e.args))
        elif e.is_Mul:
            r = 1
            for a in e.args:
                r = min(cap, r * count(a))
        elif e.is_Pow and e.args[1].is_Integer and int(e.args[1]) != 0:
            k, n = count(e.args[0]), abs(int(e.args[1]))
            r = cap if n > 64 else min(cap, math.comb(k + n - 1, n))
        else:
            r = 1
        memo[e] = r
        return r

    return count(expr)


#: trigsimp is tried only when every function is one of these, applied to a linear argument.
TRIGSIMP_FUNCTIONS = (sp.sin, sp.cos, sp.tan)


def _trigsimp_affordable(expr: sp.Basic) -> bool:
    """trigsimp's cost is bounded for sin/cos/tan of linear arguments (the guards' angles);
    with hyperbolic functions, exp or nonlinear arguments it factors polynomials for minutes."""
    for f in expr.atoms(sp.Function):
        if not isinstance(f, TRIGSIMP_FUNCTIONS):
            return False
        arg = f.args[0]
        if arg.has(sp.Function) or any(
            not (
                t.is_Symbol
                or t.is_Number
                or (t.is_Mul and len(t.args) == 2 and t.args[0].is_Number and t.args[1].is_Symbol)
            )
            for t in sp.Add.make_args(arg)
        ):
            return False
    return True


def _polynomial_friendly(expr: sp.Basic) -> bool:
    """False when a power would give the polynomial algorithms (cancel, factor) huge degrees:
    an exponent that is not an integer with denominator <= 2, or an integer beyond 16."""
    for p in expr.atoms(sp.Pow):
        e = p.exp
        if not e.free_symbols and e.is_Rational:
            if int(e.q) > 2 or abs(int(e.p)) > 16:
                return False
        elif not p.base.is_Symbol or p.base.is_Number:
            return False
    return True


def _nested_functions(expr: sp.Basic) -> bool:
    """True when a function application appears inside another one's argument."""
    return any(any(a.has(sp.Function) for a in f.args) for f in expr.atoms(sp.Function))


def tidy(expr: sp.Expr, max_ops: int = TIDY_MAX_OPS) -> sp.Expr:
    """Targeted simplification of a small scalar: the smallest of a few cheap forms.

    Tries ``cancel``, ``trigsimp`` and ``factor_terms`` (each only when the input is
    small: see the module docstring, "Bounded cost") and keeps whichever has the
    fewest operations; large inputs are returned unchanged, so this never blows up.
    """
    expr = sp.sympify(expr)
    if expr.is_Atom:
        return expr
    ops = count_ops_at_most(expr, max_ops)  # DAG time: a large derived expression is never walked as a tree
    if ops is None or ops > max_ops or not expr.free_symbols:
        return expr
    best, best_ops = expr, ops
    n_funcs = len(expr.atoms(sp.Function))
    nested = _nested_functions(expr)
    candidates: list[Callable[[sp.Expr], sp.Expr]] = []
    terms = expanded_terms(expr)
    if n_funcs <= TIDY_MAX_FUNCTIONS and terms <= TIDY_MAX_TERMS and _polynomial_friendly(expr):
        candidates.append(sp.cancel)
        if not nested and _trigsimp_affordable(expr):
            if terms <= TRIGSIMP_MAX_TERMS:
                candidates.append(lambda e: sp.trigsimp(sp.expand(e)))
    candidates.append(sp.factor_terms)
    for f in candidates:
        try:
            with budget(TIDY_CANDIDATE_SECONDS, _SkipCandidate.make):
                cand = f(best)
        except (sp.PolynomialError, NotImplementedError, TypeError, ValueError, _SkipCandidate):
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


#: Up to this size a dense M is inverted through its adjugate (det M then cancels from q_dot^+);
#: beyond, LU.  Measured on the chain against a wall (operations of q_dot^+ after CSE, adjugate /
#: LU): n = 2: 65 / 81, n = 3: 167 / 123, n = 4: 646 / 204.
ADJUGATE_MAX_N = 2


def scaled_solve(
    mass: sp.MatrixBase, rhs: sp.MatrixBase, t: Callable[[sp.Expr], sp.Expr] = tidy
) -> tuple[sp.Matrix, sp.Expr]:
    """(Y, s) with M^{-1} rhs = Y / s, without a general symbolic inverse.

    Diagonal M: Y = rhs / diag(M), s = 1.  Dense M up to :data:`ADJUGATE_MAX_N`:
    Y = adj(M) rhs and s = det M (Berkowitz, division free), so that s cancels
    from every homogeneous ratio in the reset law.  Larger: an LU solve, s = 1 (the reset laws
    use it only below :data:`derive.linsolve.RUNTIME_SOLVE_MIN_N`; from there on M is solved
    at run time, see the module docstring).
    """
    if is_diagonal(mass):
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
        h: the guard function h(q, u, p): the law is defined only where it vanishes
            (to :data:`derive.tolerances.GUARD_TOL`).
        solves: for a dense M(q) with at least :data:`derive.linsolve.RUNTIME_SOLVE_MIN_N`
            coordinates, the one solve X = M^{-1} [dh^T | C^T] that every backend does numerically;
            the expressions above are then in its placeholders (no symbolic inverse of M).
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
    h: sp.Expr
    solves: tuple[RuntimeSolve, ...] = ()
    time: tuple[sp.Symbol, ...] = ()
    q_plus: sp.ImmutableMatrix | None = None
    qd_relabeled: sp.ImmutableMatrix | None = None

    @property
    def args(self) -> tuple[sp.Symbol, ...]:
        """All inputs in ABI order: q, q_dot^-, u, u_dot, the time t (time-dependent models), p."""
        return (*self.q, *self.qd_minus, *self.u, *self.u_dot, *self.time, *self.p)

    def op_count(self) -> int:
        """Operations of q_dot^+ (and of the runtime solve's M and right-hand side), each distinct
        subexpression once (:func:`derive.size.dag_ops`)."""
        return dag_ops((*self.qd_plus, *(e for s in self.solves for e in (*s.matrix, *s.rhs))))

    def _repr_latex_(self) -> str:
        """The law for Jupyter: q_dot^+ as a column (summarised by its size when its LaTeX is
        longer than derive.model.REPR_LATEX_MAX characters per entry on average)."""
        from derive.model import REPR_LATEX_MAX

        name = f"\\text{{{self.guard}: {self.kind}, {self.law} law}}"
        if self.solves:
            return f"${name}:\\ \\dot q^+ \\text{{ by a runtime solve ({self.op_count()} operations)}}$"
        body = sp.latex(sp.Matrix(self.qd_plus))
        if len(body) > REPR_LATEX_MAX * max(1, len(self.qd_plus)):
            return f"${name}:\\ \\dot q^+ \\text{{ ({self.op_count()} operations; impactgen show)}}$"
        return f"${name}:\\ \\dot q^+ = {body}$"


def default_kind(guard: ResolvedGuard, model: ImpactModel) -> Kind:
    """The law a guard uses: constrained if it has forms, moving if it has controls."""
    if guard.constraints.rows:
        return "constrained"
    if (guard.dh_du.cols and any(e != 0 for e in guard.dh_du)) or guard.dh_dt != 0:
        return "moving"
    return "elastic"


def derivation_settings() -> tuple[object, ...]:
    """The module-level settings a derived law depends on (part of derive_reset's memo key)."""
    from derive import linsolve

    return (
        linsolve.RUNTIME_SOLVE_MIN_N,
        ADJUGATE_MAX_N,
        TIDY_MAX_OPS,
        TIDY_MAX_TERMS,
        TRIGSIMP_MAX_TERMS,
        TIDY_MAX_FUNCTIONS,
        TIDY_CANDIDATE_SECONDS,
    )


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
        energy balance or Newton's rule (with constraint forms: Newton with sticking,
        the raw forms hold after impact; module docstring).  Derived once per model object,
        (guard, kind, simplify) and size settings (RUNTIME_SOLVE_MIN_N, ADJUGATE_MAX_N, the
        TIDY_* limits); later calls return the same law.

    Raises:
        ConstraintError: the constraint Gram matrix is singular.
        BudgetExceededError: the derivation exceeded :data:`derive.budget.DERIVE_SECONDS`.
        DerivationError: any other failure of the derivation, naming the guard.
    """
    part = f"guard '{guard}'"

    def overrun(seconds: float) -> ModelError:
        return step_error(
            seconds,
            model=model.name,
            part=part,
            what=f"deriving the {kind or 'default'} reset law",
            source=model.source,
        )

    model.guard(guard)  # an unknown guard name is a KeyError (API misuse), before the boundary
    # One derivation per model object (a model is immutable once validated, and a ResetLaw is
    # frozen): ``impactgen run`` derives, then renders, and the renderer and verify's references
    # ask again.  The key holds the derivation's size settings too, so that a changed setting
    # derives again.  Failures are not kept: they raise again.
    memo: dict[tuple[object, ...], ResetLaw] = model.__dict__.setdefault("_derived_resets", {})
    key = (guard, kind, simplify, *derivation_settings())
    if key in memo:
        return memo[key]
    with boundary(
        lambda exc: derivation_error("deriving the reset law", exc, model=model.name, part=part, source=model.source),
        seconds=budget_mod.DERIVE_SECONDS,
        overrun=overrun,
    ):
        law = _derive_reset(model, guard, kind, simplify=simplify)
    memo[key] = law
    return law


def _derive_reset(model: ImpactModel, guard: str, kind: Kind | None, *, simplify: bool) -> ResetLaw:
    """The body of :func:`derive_reset` (no boundary)."""
    law = _derive_velocity_reset(model, guard, kind, simplify=simplify)
    g = model.guard(guard)
    if g.position_map is None:
        return law
    # The relabelling (issue 16 §3): q+ = R(q), q_dot+ = dR/dq (q) q_dot^+ (the velocity law in the
    # pre-impact coordinates, then mapped).
    jr = g.position_map.jacobian(model.coordinates)
    return replace(law, q_plus=g.position_map, qd_relabeled=sp.ImmutableMatrix(jr * sp.Matrix(law.qd_plus)))


def _derive_extended(model: ImpactModel, guard: str, t: Callable[[sp.Expr], sp.Expr]) -> ResetLaw:
    """A walker's plastic impact in the guard's extended model (derive.model.ExtendedImpact): with
    q_dot_e^- = (q_dot^-, 0), M_e (q_dot_e^+ - q_dot_e^-) = J_c^T Lambda and J_c q_dot_e^+ = 0 (the
    contact point sticks). M_e may be singular (a point mass on massless legs): the law is solved on
    the velocities that keep the contact at rest (below), where N^T M_e N (``gram``) is the pinned
    model's mass matrix about the new contact; M_e and J_c are evaluated with the extra coordinates
    at 0 (the pinned point at the origin of the model's frame)."""
    g = model.guard(guard)
    ext = g.extended
    assert ext is not None
    n, nb = len(model.coordinates), len(ext.coordinates)
    at0 = {c: sp.Integer(0) for c in ext.coordinates}
    mass = sp.Matrix(ext.mass).xreplace(at0)
    jc = sp.Matrix(ext.jacobian).xreplace(at0)
    qd = sp.Matrix(model.velocities)
    v_minus = qd.col_join(sp.zeros(nb, 1))
    # The velocities that keep the contact at rest, v = N xi, N = [I; -J_b^-1 J_q] (J_c = [J_q | J_b]
    # with J_b square and invertible: the contact point fixes the extra coordinates); the impulse
    # J_c^T Lambda is orthogonal to them, N^T M_e (N xi - v^-) = 0, an n x n solve.
    jq, jb = jc[:, :n], jc[:, n:]
    null = sp.eye(n).col_join(-_tidy_matrix(jb.LUsolve(jq), t))
    reduced = _tidy_matrix(null.T * mass * null, t)
    xi = reduced.LUsolve(null.T * mass * v_minus)
    v_plus = sp.Matrix([t(e) for e in null * xi])
    lam = sp.Matrix([t(e) for e in jb.T.LUsolve((mass * (v_plus - v_minus))[n:, :])])
    gram = reduced
    qd_plus = sp.ImmutableMatrix([t(e) for e in v_plus[:n]])
    a = sp.Matrix(g.dh)
    b = sum((g.dh_du[i] * model.control_rates[i] for i in range(len(model.controls))), g.dh_dt)
    sigma = (a * qd)[0, 0] + b
    dv = v_plus - v_minus
    energy_change = sp.Rational(1, 2) * (dv.T * mass * (v_plus + v_minus))[0, 0]
    return ResetLaw(
        model=model.name,
        guard=guard,
        kind="extended",
        law="extended",
        restitution=sp.Integer(0),
        q=model.coordinates,
        qd_minus=model.velocities,
        u=model.controls,
        u_dot=model.control_rates,
        p=model.parameters,
        approach_rate=sigma,
        qd_plus=qd_plus,
        eps=sp.Integer(0),
        lam=sp.ImmutableMatrix(lam),
        grad_h=sp.ImmutableMatrix(sp.zeros(n, 1)),
        gamma=sp.Integer(1),
        guard_rate=b,
        lifted_constraints=sp.ImmutableMatrix(jc[:, :n]),
        gram=sp.ImmutableMatrix(gram),
        energy_change=energy_change,
        h=g.h,
        separation_rate=(a * sp.Matrix(qd_plus))[0, 0] + b,
        time=() if model.time is None else (model.time,),
    )


def _derive_velocity_reset(model: ImpactModel, guard: str, kind: Kind | None, *, simplify: bool) -> ResetLaw:
    """The velocity law of :func:`derive_reset` (before a position map)."""
    g = model.guard(guard)
    t = tidy if simplify else _keep
    if g.extended is not None and kind in (None, "extended"):
        return _derive_extended(model, guard, t)
    kind = kind or default_kind(g, model)
    if kind not in KINDS:
        raise ModelError(f"unknown reset kind {kind!r}; use one of {', '.join(KINDS)}", model=model.name)
    assert kind != "extended"  # (a guard without an impact model)
    mass = model.mechanics.mass_matrix
    qd = sp.Matrix(model.velocities)
    a = sp.Matrix(g.dh)
    n = len(model.coordinates)
    # The guard's own motion: b = h_u . u_dot + h_t (a time-dependent guard moves at dh/dt).
    b = (
        sum((g.dh_du[i] * model.control_rates[i] for i in range(len(model.controls))), g.dh_dt)
        if kind != "elastic"
        else sp.Integer(0)
    )
    cons = sp.Matrix(g.constraints) if kind == "constrained" else sp.zeros(0, n)
    k = cons.rows
    # Scaled quantities (hats): Y = s grad h, gamma_hat = s gamma, Z = s M^-1 C_g^T,
    # G_hat = s G, lam = s lam_hat, eps = s eps_hat.  The scale s cancels from q_dot^+.
    solves: tuple[RuntimeSolve, ...] = ()
    if needs_runtime_solve(mass, model.coordinates):
        # One solve at run time, X = M^-1 [a^T | C^T] (derive/linsolve.py); s = 1.
        rs = runtime_solve(mass, sp.Matrix(a.T).row_join(cons.T), f"X.{guard}")
        solves = (rs,)
        y_hat, scale = rs.column(0), sp.Integer(1)
    else:
        y_hat, scale = scaled_solve(mass, a.T, t)
    gamma_hat = t((a * y_hat)[0, 0])
    sigma = (a * qd)[0, 0] + b

    if k:
        c_grad = _tidy_matrix(cons * y_hat, t)
        c_g = (
            _tidy_matrix(cons - c_grad * a / gamma_hat, t) if any(e != 0 for e in c_grad) else sp.ImmutableMatrix(cons)
        )
        if solves:
            # M^-1 C_g^T = M^-1 C^T - grad h (C grad h)^T / gamma (C_g = C - (C grad h) a / gamma).
            w_cols = sp.Matrix.hstack(*(solves[0].column(1 + i) for i in range(k)))
            z_hat = w_cols - y_hat * sp.Matrix(c_grad).T / gamma_hat if any(e != 0 for e in c_grad) else w_cols
        else:
            z_hat, _ = scaled_solve(mass, sp.Matrix(c_g).T, t)
        gram_hat = _tidy_matrix(sp.Matrix(c_g) * z_hat, t)
        det = t(gram_hat.det(method="berkowitz"))
        if structurally_or_numerically_zero(det, model):
            forms = [list(g.constraints.row(i)) for i in range(k)]
            raise ConstraintError(
                f"the constraint Gram matrix eta_g M^-1 eta_g^T of the forms {forms} is singular "
                "(the lifted forms are dependent or vanish on the guard)",
                model=model.name,
                part=f"guard '{guard}'",
                source=model.source,
            )
        cv = sp.Matrix(c_g) * qd
        if g.law == "newton" and any(x != 0 for x in c_grad):
            # Newton with sticking: the raw forms hold, C q_dot^+ = 0, so the lifted forms take
            # C_g q_dot^+ = (c / gamma)(e sigma^- + b) (module docstring); c / gamma = c_grad / gamma_hat.
            assert g.restitution is not None
            cv = cv - c_grad * ((g.restitution * sigma + b) / gamma_hat)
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
        h=g.h,
        separation_rate=separation,
        solves=solves,
        time=() if model.time is None else (model.time,),
    )


def structurally_or_numerically_zero(expr: sp.Expr, model: ImpactModel) -> bool:
    """``expr == 0`` structurally, or a constant that evaluates to 0 (no assumption queries)."""
    if expr == 0:
        return True
    if expr.free_symbols:
        return False
    z = complex(sp.N(expr, 30))
    return z == 0


def resets(model: ImpactModel) -> dict[str, ResetLaw]:
    """The default reset law of every guard, by guard name."""
    return {g.name: derive_reset(model, g.name) for g in model.guards}


# ------------------------------------------------------------- simultaneous impacts


@dataclass(frozen=True)
class SimultaneousReset:
    """The reset law of m >= 1 guards reached at the same instant (see :func:`derive_simultaneous_reset`).

    Stacked rows, guard by guard order: A = [a_1; ...; a_m; C_1; ...; C_m] ((m + K) x n,
    K = sum of the guards' numbers of forms).  The impulse is

        M (q_dot^+ - q_dot^-) = -sum_i P_i a_i^T + sum_j lam_j C_j^T,

    so P_i > 0 is a push of guard i back into h_i < 0.

    Attributes:
        model: the model's name.
        guards: the guards' names, in the order of every per-guard output.
        laws: each guard's declared law (``"energy"`` guards use e = 1 here).
        restitutions: (m) the e_i used (1 for energy-law guards).
        q, qd_minus, u, u_dot, p: the input symbols, as in :class:`ResetLaw`.
        qd_plus: (n x 1) post-impact velocity.
        impulses: (m x 1) normal impulses P_i.  The law applies only where every
            P_i >= 0; a negative P_i would pull, i.e. that guard does not stay in
            contact, and the caller reports ``IMPACTGEN_SIMULTANEOUS`` instead.
        form_impulses: (K x 1) multipliers lam_j of the raw forms.
        form_guards: (K) the guard each form row belongs to.
        approach_rates: (m x 1) sigma_i^- = a_i q_dot^- + b_i (each > 0 at a simultaneous impact).
        separation_rates: (m x 1) sigma_i^+ = a_i q_dot^+ + b_i (= -e_i sigma_i^- by construction).
        guard_rates: (m x 1) b_i = h_i,u . u_dot.
        stacked: the matrix A above.
        h: (m) the guard functions (the law is defined only where all vanish).
        energy_change: E^+ - E^- = 1/2 mu^T (r + A q_dot^-), mu = (-P, lam), r = A q_dot^+.
        solves: as :attr:`ResetLaw.solves` (X = M^{-1} A^T at run time for a large dense M).
    """

    model: str
    guards: tuple[str, ...]
    laws: tuple[str, ...]
    restitutions: tuple[sp.Expr, ...]
    q: tuple[sp.Symbol, ...]
    qd_minus: tuple[sp.Symbol, ...]
    u: tuple[sp.Symbol, ...]
    u_dot: tuple[sp.Symbol, ...]
    p: tuple[sp.Symbol, ...]
    qd_plus: sp.ImmutableMatrix
    impulses: sp.ImmutableMatrix
    form_impulses: sp.ImmutableMatrix
    form_guards: tuple[str, ...]
    approach_rates: sp.ImmutableMatrix
    separation_rates: sp.ImmutableMatrix
    guard_rates: sp.ImmutableMatrix
    stacked: sp.ImmutableMatrix
    h: tuple[sp.Expr, ...]
    energy_change: sp.Expr
    solves: tuple[RuntimeSolve, ...] = ()
    time: tuple[sp.Symbol, ...] = ()

    @property
    def args(self) -> tuple[sp.Symbol, ...]:
        """All inputs in ABI order: q, q_dot^-, u, u_dot, p (as :attr:`ResetLaw.args`)."""
        return (*self.q, *self.qd_minus, *self.u, *self.u_dot, *self.time, *self.p)

    def op_count(self) -> int:
        """Operations of q_dot^+ and the impulses, each distinct subexpression once (:func:`derive.size.dag_ops`)."""
        return dag_ops((*self.qd_plus, *self.impulses, *(e for s in self.solves for e in (*s.matrix, *s.rhs))))


#: Up to this many stacked rows the simultaneous system (A M^-1 A^T) mu = rhs is solved as
#: adj(K) rhs / det K (Berkowitz, division free; det K is tidied and tested for zero); beyond, by LU.
SIMULTANEOUS_ADJUGATE_MAX = 3

#: Random configurations at which the stacked rows are tested for dependence.
SIMULTANEOUS_PROBES = 8


def derive_simultaneous_reset(
    model: ImpactModel, guards: tuple[str, ...], *, simplify: bool = True
) -> SimultaneousReset:
    """The reset law of several guards reached at the same instant (a simultaneous impact).

    Every guard gets its own impulse; each guard's normal rate obeys Newton's rule and
    every declared form of every guard holds, raw, after the impact:

        M (q_dot^+ - q_dot^-) = A^T mu,          mu = (-P_1, ..., -P_m, lam)
        a_i q_dot^+ + b_i = -e_i (a_i q_dot^- + b_i)      (i = 1 .. m)
        C_i q_dot^+ = 0                                    (every guard's forms)

    with e_i the guard's restitution, and e_i = 1 for an energy-law guard.  Closed form:
    (A M^-1 A^T) mu = r - A q_dot^-, r - A q_dot^- = (-(1 + e_i) sigma_i^-, -C q_dot^-).

    *Energy.*  E^+ - E^- = 1/2 (q_dot^+ - q_dot^-)^T M (q_dot^+ + q_dot^-)
    = 1/2 mu^T A (q_dot^+ + q_dot^-), and a_i (q_dot^+ + q_dot^-) = (1 - e_i) sigma_i^- - 2 b_i, so

        E^+ - E^- = -1/2 sum_i P_i ((1 - e_i) sigma_i^- - 2 b_i) + 1/2 lam . (C q_dot^-).

    For stationary guards without forms and e_i = 1 (energy-law guards) every term
    vanishes: the law conserves energy, as paper 1's eqs. (3)-(4) do for one guard.
    With forms the energy law's balance (eq. 9) is *not* imposed (it has no unique
    generalisation to several guards); the forms' impulses do the work
    1/2 lam . (C q_dot^-), which has no fixed sign (see the module docstring on
    Newton with sticking).  With one guard the law is :func:`derive_reset`'s Newton
    law (with sticking), and for an energy-law guard without forms its energy law.

    The law is defined only where every P_i >= 0 (a contact can push, not pull) and
    every sigma_i^- > 0; the caller checks both (a negative P_i: the guards do not all
    stay in contact, status IMPACTGEN_SIMULTANEOUS).

    Args:
        model: the impact model.
        guards: the names of the guards hit together (at least one, no repeats).
        simplify: :func:`tidy` the small intermediate scalars (default).

    Raises:
        SchemaError: an empty set, a repeated or unknown guard name.
        ConstraintError: the stacked differentials and forms are linearly dependent
            (more rows than coordinates, a zero determinant, or rank deficient at
            every probed configuration).
        BudgetExceededError, DerivationError: as :func:`derive_reset`.
    """
    names = tuple(guards) if isinstance(guards, tuple | list) else (guards,)
    part = f"simultaneous guards {', '.join(repr(n) for n in names)}"
    known = [g.name for g in model.guards]
    if not names:
        raise SchemaError("a simultaneous impact needs at least one guard name", model=model.name, part=part)
    for nm in names:
        if not isinstance(nm, str) or nm not in known:
            raise SchemaError(
                f"model has no guard {nm!r}; guards are {', '.join(known)}",
                model=model.name,
                part=part,
                source=model.source,
            )
    if len(set(names)) != len(names):
        raise SchemaError("a guard is named twice", model=model.name, part=part, source=model.source)

    def overrun(seconds: float) -> ModelError:
        return step_error(
            seconds, model=model.name, part=part, what="deriving the simultaneous reset law", source=model.source
        )

    with boundary(
        lambda exc: derivation_error(
            "deriving the simultaneous reset law", exc, model=model.name, part=part, source=model.source
        ),
        seconds=budget_mod.DERIVE_SECONDS,
        overrun=overrun,
    ):
        return _derive_simultaneous(model, names, part, simplify=simplify)


def _derive_simultaneous(model: ImpactModel, names: tuple[str, ...], part: str, *, simplify: bool) -> SimultaneousReset:
    """The body of :func:`derive_simultaneous_reset` (no boundary)."""
    t = tidy if simplify else _keep
    gs = [model.guard(nm) for nm in names]
    mass = model.mechanics.mass_matrix
    qd = sp.Matrix(model.velocities)
    n, m = len(model.coordinates), len(gs)
    rates = [sum((g.dh_du[i] * model.control_rates[i] for i in range(len(model.controls))), g.dh_dt) for g in gs]
    es = [g.restitution if g.law == "newton" and g.restitution is not None else sp.Integer(1) for g in gs]
    rows = [list(g.dh) for g in gs]
    form_guards: list[str] = []
    for g in gs:
        for i in range(g.constraints.rows):
            rows.append(list(g.constraints.row(i)))
            form_guards.append(g.name)
    size = len(rows)
    dependent = (
        f"the guards' differentials and forms are linearly dependent ({m} differentials and "
        f"{size - m} forms stacked on {n} coordinates)"
    )
    if size > n:
        raise ConstraintError(dependent, model=model.name, part=part, source=model.source)
    stacked = sp.Matrix(rows)
    _check_independent(model, stacked, part, dependent)
    solves: tuple[RuntimeSolve, ...] = ()
    if needs_runtime_solve(mass, model.coordinates):
        rs = runtime_solve(mass, stacked.T, "X." + ".".join(names))  # M^-1 A^T at run time (derive/linsolve.py)
        solves = (rs,)
        y_hat, scale = sp.Matrix.hstack(*(rs.column(c) for c in range(size))), sp.Integer(1)
    else:
        y_hat, scale = scaled_solve(mass, stacked.T, t)  # M^-1 A^T = Y / s
    k_hat = _tidy_matrix(stacked * y_hat, t)  # s A M^-1 A^T
    sigmas = [(sp.Matrix(g.dh) * qd)[0, 0] + b for g, b in zip(gs, rates, strict=True)]
    aqd = stacked * qd
    rhs = sp.Matrix([-(1 + e) * sg for e, sg in zip(es, sigmas, strict=True)] + [-aqd[j] for j in range(m, size)])
    if size <= SIMULTANEOUS_ADJUGATE_MAX:
        det = t(sp.Matrix(k_hat).det(method="berkowitz"))
        # (with a runtime solve det K is in its placeholders: _check_independent has tested the rows)
        if structurally_or_numerically_zero(det, model):
            raise ConstraintError(dependent, model=model.name, part=part, source=model.source)
        mu_hat = sp.Matrix(k_hat).adjugate(method="berkowitz") * rhs / det
    else:
        mu_hat = sp.Matrix(k_hat).LUsolve(rhs)
    qd_plus = sp.ImmutableMatrix(qd + y_hat * mu_hat)
    mu = scale * mu_hat
    target = [-e * sg - b for e, sg, b in zip(es, sigmas, rates, strict=True)] + [sp.Integer(0)] * (size - m)
    energy = sp.Rational(1, 2) * sum((mu[j] * (target[j] + aqd[j]) for j in range(size)), sp.Integer(0))
    separation = [(sp.Matrix(g.dh) * qd_plus)[0, 0] + b for g, b in zip(gs, rates, strict=True)]
    return SimultaneousReset(
        model=model.name,
        guards=names,
        laws=tuple(g.law for g in gs),
        restitutions=tuple(es),
        q=model.coordinates,
        qd_minus=model.velocities,
        u=model.controls,
        u_dot=model.control_rates,
        p=model.parameters,
        qd_plus=qd_plus,
        impulses=sp.ImmutableMatrix([-mu[i] for i in range(m)]),
        form_impulses=sp.ImmutableMatrix(size - m, 1, [mu[j] for j in range(m, size)]),
        form_guards=tuple(form_guards),
        approach_rates=sp.ImmutableMatrix(sigmas),
        separation_rates=sp.ImmutableMatrix(separation),
        guard_rates=sp.ImmutableMatrix(rates),
        stacked=sp.ImmutableMatrix(stacked),
        h=tuple(g.h for g in gs),
        energy_change=energy,
        solves=solves,
        time=() if model.time is None else (model.time,),
    )


def _check_independent(model: ImpactModel, stacked: sp.Matrix, part: str, message: str) -> None:
    """ConstraintError when the stacked rows are rank deficient at every probed configuration
    (:data:`SIMULTANEOUS_PROBES` seeded points of the model's domain, default parameters, random
    controls); points where a row is not finite are skipped."""
    args = [*model.coordinates, *model.controls, *model.parameters]
    f = sampling.numeric(args, stacked)
    gen = sampling.rng(f"{model.name}:{part}:simultaneous")
    pts = sampling.sample_configurations(len(model.coordinates), SIMULTANEOUS_PROBES, gen, model.bounds)
    pv = model.parameter_values
    finite = 0
    for qv in pts:
        uv = gen.uniform(-0.5, 0.5, len(model.controls))
        rows = np.asarray(f(*qv, *uv, *pv), dtype=float).reshape(stacked.shape)
        if not np.all(np.isfinite(rows)):
            continue
        finite += 1
        if not sampling.rank_deficient(rows):
            return
    if finite:
        raise ConstraintError(message, model=model.name, part=part, source=model.source)

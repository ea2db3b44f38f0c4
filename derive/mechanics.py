"""Lagrangian mechanics of a natural system (paper 1, Definition 1 and §II).

A natural Lagrangian is

    L(q, q_dot) = 1/2 q_dot^T M(q) q_dot - V(q)            (paper 1, Def. 1)

with M symmetric positive definite.  :func:`natural_split` recovers M and V
from L without expanding L:

    M = d^2 L / d q_dot^2 (it must not depend on q_dot; formed from the Jacobians of the
        velocity components, M = sum_k 2 c_k J_k^T J_k, where T is written as a sum of
        c_k (J_k q_dot)^2 (:func:`jacobian_mass_matrix`), else as the Hessian; each entry
        tidied once, :func:`tidy_mass_entry`),
    V = -L(q, 0),
    dL/dq_dot (q, 0) = 0 (no terms linear in the velocities).

The Euler–Lagrange equations are formed from Jacobians of the kinetic energy
T = 1/2 q_dot^T M q_dot and the momentum p = M q_dot, never by differentiating
L with respect to time symbolically:

    M(q) q_ddot + c(q, q_dot) + grad V(q) = Q(q, q_dot),
    c = (dp/dq) q_dot - dT/dq                                  (Christoffel terms)

where Q = Q_a - dR/dq_dot collects what acts in flight beyond the papers' free flights
(issue 16 §1): the model's generalised forces Q_a (``[forces]``) and the Rayleigh dissipation
function R = 1/2 q_dot^T D(q) q_dot (``dissipation``, D positive semi-definite).  Then
dE/dt = q_dot^T Q = q_dot^T Q_a - 2R, and E is a first integral only when Q = 0
(:attr:`Mechanics.is_conservative`); the papers' systems all have Q = 0.

and q_ddot = f(q, q_dot) = M^{-1}(-c - grad V) is formed symbolically only when
that is cheap (M diagonal, constant, or of size <= 3); otherwise generated
code solves M x = b numerically.

For a one-parameter symmetry with infinitesimal generator xi_Q (paper 1 §II.A):

    J(v)      = g(v, xi_Q)   = xi_Q^T M q_dot     momentum map,
    I_locked  = g(xi_Q, xi_Q) = xi_Q^T M xi_Q      locked inertia tensor,
    A(v)      = I_locked^{-1} J(v)                 mechanical connection.

For the planar disk (paper 1, Example 1) with xi_Q = d/dtheta: J = I theta_dot,
A = theta_dot.

Cost.  Nothing here asks SymPy's assumption system about user expressions:
"is M diagonal" and LU pivoting test structural zeros (``e == 0``), and the
connection is ``cancel``-ed only when J and the locked inertia are small
(:data:`CANCEL_MAX_OPS`), so nested functions in a generator cannot blow up.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from derive.size import count_ops_at_most, dag_ops

#: Above this size q_ddot is not formed symbolically (unless M is diagonal or constant).
SYMBOLIC_SOLVE_MAX_N = 3
#: The connection J / I_locked is cancelled only when both have at most this many operations.
CANCEL_MAX_OPS = 200
#: An entry of M is tidied (:func:`tidy_mass_entry`) only when it has at most this many operations.
TIDY_MAX_OPS = 600
#: ... and when every power of a sum in it has an integer exponent of at most this (expand's cost).
TIDY_MAX_SUM_POWER = 4
#: ... and when expanding it gives at most this many terms (a product of sums multiplies out).
TIDY_MAX_TERMS = 4000


def _expanded_terms(e: sp.Expr, memo: dict[sp.Basic, int] | None = None) -> int:
    """An upper bound on the number of terms of ``sp.expand(e)`` (sums add, products multiply,
    a power of a sum with a small integer exponent multiplies its base's count), each distinct
    subexpression visited once."""
    memo = {} if memo is None else memo
    if e in memo:
        return memo[e]
    if isinstance(e, sp.Add):
        out = sum(_expanded_terms(a, memo) for a in e.args)
    elif isinstance(e, sp.Mul):
        out = 1
        for a in e.args:
            out = min(out * _expanded_terms(a, memo), 10**9)
    elif isinstance(e, sp.Pow) and e.exp.is_Integer and int(e.exp) > 1:
        out = min(_expanded_terms(e.base, memo) ** int(e.exp), 10**9)
    else:
        out = 1
    memo[e] = out
    return out


def structurally_zero(e: sp.Basic) -> bool:
    """A zero test with no assumption queries (``e == 0`` compares structure only)."""
    return bool(e == 0)


def is_diagonal(m: sp.MatrixBase) -> bool:
    """True when every off-diagonal entry is structurally zero (no assumption queries)."""
    return all(structurally_zero(m[i, j]) for i in range(m.rows) for j in range(m.cols) if i != j)


def _cheap_cancel(num: sp.Expr, den: sp.Expr) -> sp.Expr:
    """num / den, cancelled when both are small and free of nested functions."""
    if any((c := count_ops_at_most(e, CANCEL_MAX_OPS)) is None or c > CANCEL_MAX_OPS for e in (num, den)):
        return num / den
    if any(f.args and any(a.has(sp.Function) for a in f.args) for f in (num / den).atoms(sp.Function)):
        return num / den
    return sp.cancel(num / den)


def _collect_by_function_part(e: sp.Expr) -> sp.Expr:
    """A sum regrouped by the part of each term that is not a number or a plain symbol (the
    configuration-dependent factors: sin(q1)*sin(q2), r**2, ...), the coefficients of each group
    summed and their common factors pulled out: l1*l2*m2*s + l1*l2*m3*s -> l1*l2*(m2 + m3)*s."""
    groups: dict[sp.Expr, list[sp.Expr]] = {}
    for term in sp.Add.make_args(e):
        coeff: list[sp.Expr] = []
        rest: list[sp.Expr] = []
        for f in sp.Mul.make_args(term):
            (coeff if f.is_Number or f.is_Symbol else rest).append(f)
        groups.setdefault(sp.Mul(*rest), []).append(sp.Mul(*coeff))
    return sp.factor_terms(sp.Add(*(sp.factor_terms(sp.Add(*cs)) * key for key, cs in groups.items())))


def tidy_mass_entry(e: sp.Expr) -> sp.Expr:
    """One entry of M, rewritten by sin^2 = 1 - cos^2 and regrouped, kept only when smaller.

    Body positions written with sines and cosines give mass-matrix entries such as
    ``m*l**2*(sin(q)**2 + cos(q)**2)``, and a kinetic energy summed over bodies gives
    ``l1*l2*m2*c12 + l1*l2*m3*c12 + ...``: the entry is expanded, each sin(x)**k (k >= 2) rewritten
    as (1 - cos(x)**2)**(k // 2) sin(x)**(k % 2), expanded again, its terms regrouped by their
    configuration-dependent part (:func:`_collect_by_function_part`), which turns the first into
    a constant and the second into l1*l2*(m2 + m3 + ...)*c12.  The result is an identity of the
    input, and it is kept only when it has fewer operations each distinct subexpression counted
    once (:func:`derive.size.dag_ops`); no product of trigonometric functions is merged into a
    function of a sum (that would trade multiplications for libm calls at run time).  Entries
    above :data:`TIDY_MAX_OPS` operations, with a power of a sum whose exponent is not an
    integer of at most :data:`TIDY_MAX_SUM_POWER`, or whose expansion would have more than
    :data:`TIDY_MAX_TERMS` terms (a product of many sums) are returned unchanged, so the cost
    stays bounded.
    """
    if e.is_Atom or not e.free_symbols:
        return e
    before = dag_ops([e])
    if before > TIDY_MAX_OPS:
        return e
    for p in e.atoms(sp.Pow):
        if isinstance(p.base, sp.Add) and not (p.exp.is_Integer and abs(int(p.exp)) <= TIDY_MAX_SUM_POWER):
            return e
    if _expanded_terms(e) > TIDY_MAX_TERMS:
        return e
    expanded = sp.expand(e)
    rep = {}
    for p in expanded.atoms(sp.Pow):
        if isinstance(p.base, sp.sin) and p.exp.is_Integer and p.exp >= 2:
            k = int(p.exp)
            rep[p] = (1 - sp.cos(p.base.args[0]) ** 2) ** (k // 2) * p.base ** (k % 2)
    if rep:
        expanded = sp.expand(expanded.xreplace(rep))
    tidied = _collect_by_function_part(expanded)
    return tidied if dag_ops([tidied]) < before else e


def _linear_form(e: sp.Expr, vs: Sequence[sp.Symbol], vset: set[sp.Symbol]) -> list[sp.Expr] | None:
    """The coefficients j (e = j . q_dot) of an expression linear and homogeneous in the
    velocities, or None when it is not (a structural test: each de/dq_dot_i free of the velocities
    and e(q, 0) = 0)."""
    j = [sp.diff(e, v) for v in vs]
    if any(c.free_symbols & vset for c in j) or e.xreplace({v: 0 for v in vs}) != 0:
        return None
    return j


def jacobian_mass_matrix(lagrangian: sp.Expr, velocities: Sequence[sp.Symbol]) -> tuple[sp.Matrix, sp.Matrix] | None:
    """M from the Jacobians of the velocity components, where the Lagrangian is written that way.

    A kinetic energy written as the physicist writes it, T = sum_k c_k(q) (J_k(q) q_dot)^2
    (the squared velocity components of the bodies with their masses; nested sums and constant
    factors allowed; also products of two linear forms and plain q_dot_i q_dot_j terms), gives
    M = sum_k 2 c_k J_k^T J_k: one derivative of each small velocity component instead of the
    Hessian of the whole Lagrangian (issue 15 §1).  Returns ``(M, b)``, b = dL/dq_dot at
    q_dot = 0 (the linear terms' coefficients), or None when some velocity-dependent term is not
    of that shape (the caller then takes the Hessian); the entries are not tidied.
    """
    vs = list(velocities)
    vset = set(vs)
    n = len(vs)
    terms: dict[tuple[int, int], list[sp.Expr]] = {}
    linear: list[list[sp.Expr]] = [[] for _ in range(n)]

    def add_outer(c: sp.Expr, a: list[sp.Expr], b: list[sp.Expr]) -> None:
        # c (a . q_dot)(b . q_dot) contributes c (a b^T + b a^T) to M.
        for i in range(n):
            for k in range(i, n):
                t = a[i] * b[k] + b[i] * a[k]
                if t != 0:
                    terms.setdefault((i, k), []).append(c * t)

    def walk(expr: sp.Expr, coeff: sp.Expr) -> bool:
        if not expr.free_symbols & vset:
            return True
        if isinstance(expr, sp.Add):
            return all(walk(a, coeff) for a in expr.args)
        if isinstance(expr, sp.Mul):
            const = [f for f in expr.args if not f.free_symbols & vset]
            rest = [f for f in expr.args if f.free_symbols & vset]
            c = coeff * sp.Mul(*const)
            if len(rest) == 1:
                return walk(rest[0], c)
            if len(rest) == 2:
                a, b = (_linear_form(f, vs, vset) for f in rest)
                if a is None or b is None:
                    return False
                add_outer(c, a, b)
                return True
            return False
        if isinstance(expr, sp.Pow) and expr.exp == 2:
            j = _linear_form(expr.base, vs, vset)
            if j is None:
                return False
            add_outer(coeff, j, j)
            return True
        j = _linear_form(expr, vs, vset)  # a linear term: no part of M, a part of b
        if j is None:
            return False
        for i in range(n):
            if j[i] != 0:
                linear[i].append(coeff * j[i])
        return True

    if not walk(lagrangian, sp.Integer(1)):
        return None
    mass = sp.zeros(n, n)
    for (i, k), ts in terms.items():
        mass[i, k] = mass[k, i] = sp.Add(*ts)
    return mass, sp.Matrix([sp.Add(*ts) for ts in linear])


def natural_split(
    lagrangian: sp.Expr, velocities: Sequence[sp.Symbol]
) -> tuple[sp.ImmutableMatrix, sp.Expr, sp.ImmutableMatrix]:
    """Split L into the mass matrix, the potential and the linear-term residue.

    Args:
        lagrangian: L(q, q_dot, p).
        velocities: the n velocity symbols, in coordinate order.

    Returns:
        ``(M, V, b)``: M (n x n) the Hessian of L in the velocities, each entry of its upper
        triangle tidied once (:func:`tidy_mass_entry`), V = -L(q, 0),
        and b (n x 1) = dL/dq_dot at q_dot = 0, which is zero for a natural L.
        The caller validates that M does not depend on the velocities and b = 0.
    """
    zero = {v: 0 for v in velocities}
    n = len(velocities)
    potential = -lagrangian.xreplace(zero)
    formed = jacobian_mass_matrix(lagrangian, velocities)
    if formed is not None:
        raw, b = formed
    else:
        grad = [sp.diff(lagrangian, v) for v in velocities]
        raw = sp.zeros(n, n)
        for i in range(n):
            for j in range(i, n):
                raw[i, j] = sp.diff(grad[i], velocities[j])
        b = sp.Matrix([g.xreplace(zero) for g in grad])
    mass = sp.zeros(n, n)
    for i in range(n):
        for j in range(i, n):
            mass[i, j] = mass[j, i] = tidy_mass_entry(raw[i, j])
    return sp.ImmutableMatrix(mass), potential, sp.ImmutableMatrix(b)


def _is_zero_matrix(m: sp.MatrixBase) -> bool:
    return all(e == 0 for e in m)


@dataclass(frozen=True)
class SymmetryData:
    """Momentum map, locked inertia and mechanical connection of one symmetry.

    Attributes:
        name: the symmetry's name from the model.
        generator: (n x 1) infinitesimal generator xi_Q(q).
        momentum_map: J = xi_Q^T M q_dot (paper 1 §II.A).
        locked_inertia: I = xi_Q^T M xi_Q.
        connection: A = J / I.
        lagrangian_variation: the change of L along the lifted generator
            (zero iff L is invariant).
        guard_variations: per guard name, dh(xi_Q) (zero iff h is invariant).
    """

    name: str
    generator: sp.ImmutableMatrix
    momentum_map: sp.Expr
    locked_inertia: sp.Expr
    connection: sp.Expr
    lagrangian_variation: sp.Expr
    guard_variations: tuple[tuple[str, sp.Expr], ...]


class Mechanics:
    """Euler–Lagrange data of a natural Lagrangian, computed lazily and cached.

    Args:
        coordinates: q (n symbols).
        velocities: q_dot (n symbols).
        mass_matrix: M(q) (n x n).
        potential: V(q).

    All properties are SymPy objects; nothing is simplified blindly.
    """

    def __init__(
        self,
        coordinates: Sequence[sp.Symbol],
        velocities: Sequence[sp.Symbol],
        mass_matrix: sp.ImmutableMatrix,
        potential: sp.Expr,
        forces: sp.ImmutableMatrix | None = None,
        damping: sp.ImmutableMatrix | None = None,
    ) -> None:
        self.q = sp.ImmutableMatrix(list(coordinates))
        self.qd = sp.ImmutableMatrix(list(velocities))
        self.n = len(coordinates)
        self._mass = mass_matrix
        self._potential = potential
        n = self.n
        self._forces = sp.ImmutableMatrix.zeros(n, 1) if forces is None else sp.ImmutableMatrix(forces)
        self._damping = sp.ImmutableMatrix.zeros(n, n) if damping is None else sp.ImmutableMatrix(damping)

    @property
    def mass_matrix(self) -> sp.ImmutableMatrix:
        """M(q), (n x n), symmetric positive definite."""
        return self._mass

    @property
    def potential(self) -> sp.Expr:
        """V(q)."""
        return self._potential

    @cached_property
    def momentum(self) -> sp.ImmutableMatrix:
        """p = dL/dq_dot = M q_dot, (n x 1)."""
        return sp.ImmutableMatrix(self._mass * self.qd)

    @cached_property
    def kinetic_energy(self) -> sp.Expr:
        """T = 1/2 q_dot^T M q_dot."""
        return sp.Rational(1, 2) * (self.qd.T * self.momentum)[0, 0]

    @cached_property
    def energy(self) -> sp.Expr:
        """E = T + V (paper 1: E_L)."""
        return self.kinetic_energy + self._potential

    @cached_property
    def potential_gradient(self) -> sp.ImmutableMatrix:
        """grad V = dV/dq, (n x 1)."""
        return sp.ImmutableMatrix([sp.diff(self._potential, qi) for qi in self.q])

    @cached_property
    def coriolis(self) -> sp.ImmutableMatrix:
        """c(q, q_dot) = (dp/dq) q_dot - dT/dq, (n x 1), quadratic in q_dot."""
        if all(not e.has(*self.q) for e in self._mass):
            return sp.ImmutableMatrix.zeros(self.n, 1)
        dp_dq = self.momentum.jacobian(self.q)
        dT_dq = sp.Matrix([sp.diff(self.kinetic_energy, qi) for qi in self.q])
        return sp.ImmutableMatrix(dp_dq * self.qd - dT_dq)

    @property
    def applied_forces(self) -> sp.ImmutableMatrix:
        """Q_a(q, q_dot), (n x 1): the model's ``[forces]`` (zero where none are declared)."""
        return self._forces

    @property
    def damping_matrix(self) -> sp.ImmutableMatrix:
        """D(q) = d^2 R / d q_dot^2, (n x n), of the Rayleigh dissipation function R = 1/2 q_dot^T D q_dot."""
        return self._damping

    @cached_property
    def generalized_force(self) -> sp.ImmutableMatrix:
        """Q = Q_a - dR/dq_dot = Q_a - D(q) q_dot, (n x 1): the non-conservative forces in flight."""
        return sp.ImmutableMatrix(self._forces - self._damping * self.qd)

    @cached_property
    def is_conservative(self) -> bool:
        """True when no force or dissipation acts in flight (the energy E is then a first integral of the flow)."""
        return all(e == 0 for e in self.generalized_force)

    @cached_property
    def power(self) -> sp.Expr:
        """dE/dt along the flow: q_dot^T Q = q_dot^T Q_a - 2 R (zero for a conservative model)."""
        return sum((self.qd[i] * self.generalized_force[i] for i in range(self.n)), sp.Integer(0))

    @cached_property
    def forcing(self) -> sp.ImmutableMatrix:
        """The right-hand side F of M q_ddot = F, i.e. F = -c - grad V + Q, (n x 1)."""
        return sp.ImmutableMatrix(-self.coriolis - self.potential_gradient + self.generalized_force)

    def eom_residual(self, accelerations: Sequence[sp.Expr]) -> sp.ImmutableMatrix:
        """M q_ddot + c + grad V - Q for given accelerations (zero on solutions)."""
        a = sp.Matrix(list(accelerations))
        return sp.ImmutableMatrix(self._mass * a + self.coriolis + self.potential_gradient - self.generalized_force)

    @cached_property
    def mass_is_constant(self) -> bool:
        """True when M does not depend on q (the flights are then polynomial if V is linear)."""
        return all(not e.has(*self.q) for e in self._mass)

    @cached_property
    def accelerations(self) -> sp.ImmutableMatrix | None:
        """q_ddot = f(q, q_dot), (n x 1), or None where a symbolic solve is not tractable."""
        m = self._mass
        f = self.forcing
        if is_diagonal(m):
            return sp.ImmutableMatrix([f[i] / m[i, i] for i in range(self.n)])
        if self.mass_is_constant or self.n <= SYMBOLIC_SOLVE_MAX_N:
            return sp.ImmutableMatrix(sp.Matrix(m).LUsolve(sp.Matrix(f), iszerofunc=structurally_zero))
        return None

    def symmetry(
        self,
        name: str,
        generator: sp.ImmutableMatrix,
        lagrangian: sp.Expr,
        guards: Sequence[tuple[str, sp.Expr]],
    ) -> SymmetryData:
        """Momentum map, locked inertia and connection of a one-parameter symmetry.

        Args:
            name: the symmetry's name.
            generator: xi_Q(q), (n x 1).
            lagrangian: L, used for the invariance variation.
            guards: (name, h) pairs, for their invariance variations.
        """
        xi = sp.Matrix(generator)
        m = self._mass
        j = (xi.T * m * self.qd)[0, 0]
        locked = (xi.T * m * xi)[0, 0]
        # Lifted generator on TQ: (xi, (d xi/dq) q_dot).
        xi_dot = xi.jacobian(self.q) * self.qd
        dl = sum(
            (
                sp.diff(lagrangian, self.q[i]) * xi[i] + sp.diff(lagrangian, self.qd[i]) * xi_dot[i]
                for i in range(self.n)
            ),
            sp.Integer(0),
        )
        gv = tuple((g, sum((sp.diff(h, self.q[i]) * xi[i] for i in range(self.n)), sp.Integer(0))) for g, h in guards)
        return SymmetryData(
            name=name,
            generator=sp.ImmutableMatrix(xi),
            momentum_map=j,
            locked_inertia=locked,
            connection=_cheap_cancel(j, locked),
            lagrangian_variation=dl,
            guard_variations=gv,
        )

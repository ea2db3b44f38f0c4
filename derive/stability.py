"""Symbolic stability analysis of discrete maps (Poincaré maps and feedback laws).

For a linearisation x[k+1] = A(k) x[k] with symbolic parameters and gains k:

* :func:`jury_conditions` — the Schur–Cohn / Jury conditions for all roots of a
  real polynomial p(z) = z^n + a_{n-1} z^{n-1} + ... + a_0 to lie in |z| < 1, as
  explicit inequalities in the coefficients (the Jury table: p(1) > 0,
  (-1)^n p(-1) > 0 and |first column| conditions of the reduced rows);
* :func:`stability_region` — those conditions for det(zI - A), simplified where
  SymPy can, returned as a SymPy boolean and as a string ``sympy.sympify`` parses;
  :func:`simplify_region` reduces conditions that factor into linear forms in the
  gains to their minimal description (paper 2 eq. 13: 0 < k_I < k_P/2, k_P < 1);
* :func:`controllability` — the rank of [B, AB, ...] and the parameter values
  where it drops (from the vanishing of the maximal minors);
* :func:`check_region` — the numerical cross-check: eigenvalues on a grid of
  gains against the derived region;
* :func:`fixed_points` — fixed points of P^n solved symbolically, reported as
  families with their dimension (paper 2 §III: B~ has a one-parameter family,
  B~^2 a two-parameter one), and :func:`linearise` — the Jacobian there and its
  characteristic polynomial.

Where SymPy cannot solve, the numerical half (:mod:`derive.orbits`, re-exported
here) finds periodic orbits by damped Newton on P^n(x) - x with the map's
Jacobian, reports conserved-quantity multipliers and judges stability on the
level set (paper 1 §VI, Fig. 5).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from derive.orbits import (
    AnalysisError,
    ConservedQuantity,
    MapFailure,
    NoFixedPointError,
    PeriodicOrbit,
    ReducedPoincare,
    Step,
    Trajectory,
    conserved_along,
    cyclic_coordinates,
    detect_period,
    find_periodic_orbit,
    orbit_from_trajectory,
    perturbation_test,
    poincare_step,
    release,
    settle_index,
    simulate,
)

__all__ = [
    "AnalysisError",
    "ConservedQuantity",
    "FixedPointFamily",
    "MapFailure",
    "NoFixedPointError",
    "PeriodicOrbit",
    "ReducedPoincare",
    "Region",
    "Step",
    "Trajectory",
    "check_region",
    "closed_loop_with_memory",
    "compose",
    "conserved_along",
    "controllability",
    "cyclic_coordinates",
    "detect_period",
    "find_periodic_orbit",
    "fixed_points",
    "gain_intervals",
    "jury_conditions",
    "linearise",
    "orbit_from_trajectory",
    "perturbation_test",
    "poincare_step",
    "release",
    "settle_index",
    "simplify_region",
    "simulate",
    "spectral_radius",
    "stability_region",
]


def jury_conditions(poly: sp.Poly) -> list[sp.Rel]:
    """Strict inequalities equivalent to: every root of ``poly`` has modulus < 1.

    Args:
        poly: a polynomial in one variable with real (symbolic) coefficients, leading
            coefficient positive (it is normalised to be monic).

    Returns:
        The Jury conditions: p(1) > 0, (-1)^n p(-1) > 0, and for the Jury table rows
        |b_0| < |b_n| (as b_n^2 - b_0^2 > 0), for degrees >= 2.
    """
    z = poly.gens[0]
    n = poly.degree()
    lead = poly.LC()
    asc = [c / lead for c in reversed(poly.all_coeffs())]  # a_0, ..., a_n = 1
    p = sum((c * z**i for i, c in enumerate(asc)), sp.Integer(0))
    conds: list[sp.Rel] = [sp.factor(p.subs(z, 1)) > 0, sp.factor((-1) ** n * p.subs(z, -1)) > 0]
    if n >= 2:
        conds.append(sp.factor(asc[-1] ** 2 - asc[0] ** 2) > 0)
    cur = asc
    while len(cur) > 3:
        m = len(cur) - 1
        # Jury table: b_k = a_0 a_k - a_m a_{m-k}; require |b_0| > |b_{m-1}|.
        nxt = [sp.expand(cur[0] * cur[k] - cur[m] * cur[m - k]) for k in range(m)]
        conds.append(sp.factor(nxt[0] ** 2 - nxt[-1] ** 2) > 0)
        cur = nxt
    return conds


@dataclass(frozen=True)
class Region:
    """A derived stability region.

    Attributes:
        condition: the SymPy boolean (strict inequalities in the gains).
        text: ``str`` of it in SymPy syntax; ``sympy.sympify(text)`` rebuilds it.
        charpoly: det(zI - A).
        eigenvalues: the eigenvalues of A (symbolic, where SymPy finds them).
    """

    condition: sp.Basic
    text: str
    charpoly: sp.Expr
    eigenvalues: tuple[sp.Expr, ...]


def _factors(cp: sp.Poly) -> list[sp.Poly]:
    """Irreducible factors of the characteristic polynomial over its coefficient domain."""
    out = []
    for f, mult in sp.factor_list(cp.as_expr(), cp.gens[0])[1]:
        out.extend([sp.Poly(f, cp.gens[0])] * mult)
    return out


def stability_region(a: sp.MatrixBase, z: sp.Symbol | None = None) -> Region:
    """Exponential stability region of x[k+1] = A x[k]: every eigenvalue in |z| < 1.

    The characteristic polynomial is factored first, so the Jury conditions are
    taken per factor (smaller, and exactly as strong).
    """
    z = z or sp.Symbol("z")
    cp = sp.Poly(sp.Matrix(a).charpoly(z).as_expr(), z)
    conds: list[sp.Rel] = []
    for f in _factors(cp):
        if f.degree() == 0:
            continue
        conds.extend(jury_conditions(f))
    cond = sp.simplify(sp.And(*conds))
    eig = tuple(sp.Matrix(a).eigenvals().keys())
    return Region(cond, sp.sstr(cond), cp.as_expr(), eig)


def spectral_radius(a: np.ndarray, deflated: int = 0) -> float:
    """Spectral radius of ``a`` with the ``deflated`` eigenvalues nearest 1 left out (the multipliers of
    conserved quantities, which a region judged on their level set does not count)."""
    ev = np.linalg.eigvals(a) if a.size else np.zeros(0)
    for _ in range(deflated):
        if ev.size:
            ev = np.delete(ev, int(np.argmin(np.abs(ev - 1.0))))
    return float(np.max(np.abs(ev))) if ev.size else 0.0


def check_region(
    a: sp.MatrixBase,
    region: sp.Basic,
    gains: Sequence[sp.Symbol],
    grid: Sequence[np.ndarray],
    fixed: dict[sp.Symbol, float] | None = None,
    deflated: int = 0,
) -> tuple[int, int]:
    """Compare the region with eigenvalue moduli on a grid: (points checked, disagreements).

    Points within 1e-6 of the region's boundary (spectral radius within 1e-6 of 1)
    are skipped; ``deflated``: as for :func:`spectral_radius`.
    """
    fixed = fixed or {}
    fa = sp.lambdify(list(gains), sp.Matrix(a).xreplace(fixed), "numpy")
    fr = sp.lambdify(list(gains), region.xreplace(fixed) if isinstance(region, sp.Basic) else region, "numpy")
    checked = bad = 0
    for point in itertools.product(*grid):
        rho = spectral_radius(np.asarray(fa(*point), dtype=float), deflated)
        if abs(rho - 1.0) < 1e-6:
            continue
        checked += 1
        if bool(fr(*point)) != (rho < 1.0):
            bad += 1
    return checked, bad


def controllability(a: sp.MatrixBase, b: sp.MatrixBase) -> tuple[int, list[sp.Expr]]:
    """Generic rank of [B, AB, ..., A^{n-1}B] and the expressions whose zeros drop it.

    Returns:
        (rank for generic parameters, the maximal minors' common factors; the rank
        drops where all of them vanish).
    """
    a, b = sp.Matrix(a), sp.Matrix(b)
    n = a.rows
    blocks = [b]
    for _ in range(n - 1):
        blocks.append(a * blocks[-1])
    ctrb = sp.Matrix.hstack(*blocks)
    rank = ctrb.rank(simplify=True)
    minors = []
    for cols in itertools.combinations(range(ctrb.cols), n):
        d = sp.factor(ctrb[:, list(cols)].det())
        if d != 0:
            minors.append(d)
    common = sp.gcd_list(minors) if minors else sp.Integer(0)
    return rank, [sp.factor(common)]


# ----------------------------------------------------------------- symbolic fixed points


def compose(step: sp.MatrixBase, x: Sequence[sp.Symbol], n: int) -> sp.Matrix:
    """P^n for a symbolic map x -> step(x)."""
    out = sp.Matrix(list(x))
    for _ in range(n):
        out = sp.Matrix(step).xreplace(dict(zip(x, out, strict=True)))
    return sp.expand(out)


@dataclass(frozen=True)
class FixedPointFamily:
    """The fixed points of P^n, solved symbolically.

    Attributes:
        period: n.
        solutions: each a mapping from some state symbols to expressions in the others.
        free: per solution, the state symbols it leaves free (the family's parameters).
        dimension: the largest family dimension (0: isolated fixed points only).
    """

    period: int
    solutions: tuple[dict[sp.Symbol, sp.Expr], ...]
    free: tuple[tuple[sp.Symbol, ...], ...]
    dimension: int

    def describe(self, x: Sequence[sp.Symbol]) -> str:
        parts = []
        for sol, free in zip(self.solutions, self.free, strict=True):
            point = ", ".join(sp.sstr(sol.get(s, s)) for s in x)
            kind = f"a {len(free)}-parameter family (free: {', '.join(map(str, free))})" if free else "isolated"
            parts.append(f"({point}): {kind}")
        return "; ".join(parts) if parts else "no fixed points"


def fixed_points(step: sp.MatrixBase, x: Sequence[sp.Symbol], period: int = 1) -> FixedPointFamily:
    """All fixed points of P^n where SymPy can solve P^n(x) = x.

    Raises:
        AnalysisError: SymPy cannot solve the system (use :func:`find_periodic_orbit`).
    """
    x = list(x)
    eqs = list(compose(step, x, period) - sp.Matrix(x))
    try:
        sols = sp.solve(eqs, x, dict=True)
    except NotImplementedError as exc:
        raise AnalysisError(
            f"SymPy cannot solve P^{period}(x) = x symbolically ({exc}); use the numerical "
            "derive.stability.find_periodic_orbit from a guess"
        ) from None
    if all(e == 0 for e in eqs):  # P^n is the identity: every state is fixed
        sols = [{}]
    free = tuple(tuple(s for s in x if s not in sol) for sol in sols)
    dim = max((len(f) for f in free), default=0)
    return FixedPointFamily(period, tuple(sols), free, dim)


def linearise(
    step: sp.MatrixBase, x: Sequence[sp.Symbol], point: dict[sp.Symbol, sp.Expr], z: sp.Symbol | None = None
) -> tuple[sp.Matrix, sp.Expr]:
    """The Jacobian of the map at a (symbolic) fixed point and det(zI - A), factored."""
    z = z or sp.Symbol("z")
    full = {s: point.get(s, s) for s in x}
    a = sp.simplify(sp.Matrix(step).jacobian(list(x)).xreplace(full))
    return a, sp.factor(a.charpoly(z).as_expr())


# ----------------------------------------------------------------- simplifying regions


def _positive_form(rel: sp.Basic) -> sp.Expr | None:
    """``expr`` with rel <=> expr > 0, or None for anything but a strict inequality."""
    if isinstance(rel, sp.StrictGreaterThan):
        return sp.expand(rel.lhs - rel.rhs)
    if isinstance(rel, sp.StrictLessThan):
        return sp.expand(rel.rhs - rel.lhs)
    return None


def _linear_pieces(expr: sp.Expr | None, gains: Sequence[sp.Symbol]) -> list[list[sp.Expr]] | None:
    """expr > 0 as a disjunction of conjunctions of linear forms > 0, or None if a factor is not
    linear in the gains with numerical coefficients (such conditions are kept as they are)."""
    if expr is None or not expr.free_symbols <= set(gains) or not expr.is_polynomial(*gains):
        return None
    const, factors = sp.factor_list(expr, *gains)
    if not factors:
        return [[]] if const > 0 else []
    lin = []
    for f, mult in factors:
        if mult % 2 == 0 or sp.Poly(f, *gains).total_degree() != 1:
            return None  # even powers (f != 0) and nonlinear factors are left alone
        lin.append(f)
    out = []
    for signs in itertools.product((1, -1), repeat=len(lin)):
        if np.prod(signs) * (1 if const > 0 else -1) > 0:
            out.append([s * f for s, f in zip(signs, lin, strict=True)])
    return out


def _lp_rows(forms: Sequence[sp.Expr], gains: Sequence[sp.Symbol]) -> tuple[np.ndarray, np.ndarray]:
    """Rows (a, c) with form = a . gains + c."""
    a = np.array([[float(sp.diff(f, g)) for g in gains] for f in forms], dtype=float).reshape(len(forms), len(gains))
    c = np.array([float(f.xreplace(dict.fromkeys(gains, 0))) for f in forms], dtype=float)
    return a, c


def _interior_slack(forms: Sequence[sp.Expr], gains: Sequence[sp.Symbol]) -> float:
    """max t such that every form >= t somewhere (t capped at 1); > 0 iff the open polyhedron is non-empty."""
    from scipy.optimize import linprog

    if not forms:
        return 1.0
    a, c = _lp_rows(forms, gains)
    n = len(gains)
    # variables (x, t): maximise t subject to -(a x + c) + t <= 0
    res = linprog(
        np.r_[np.zeros(n), -1.0],
        A_ub=np.hstack([-a, np.ones((len(forms), 1))]),
        b_ub=c,
        bounds=[(None, None)] * n + [(None, 1.0)],
        method="highs",
    )
    return float(-res.fun) if res.status == 0 else -np.inf


def _redundant(form: sp.Expr, others: Sequence[sp.Expr], gains: Sequence[sp.Symbol]) -> bool:
    """Whether form >= 0 on the closure of {others > 0} (then form > 0 adds nothing to the open set)."""
    from scipy.optimize import linprog

    a, c = _lp_rows([form], gains)
    if others:
        ao, co = _lp_rows(others, gains)
        res = linprog(a[0], A_ub=-ao, b_ub=co, bounds=[(None, None)] * len(gains), method="highs")
    else:
        return bool(np.all(a == 0) and c[0] > 0)
    return res.status == 0 and float(res.fun) + c[0] >= -1e-12


def _as_bound(form: sp.Expr, gains: Sequence[sp.Symbol]) -> sp.Rel:
    """form > 0 written as a bound on the last gain it contains (k_I < k_P/2, k_P > 0, ...)."""
    for g in reversed(gains):
        b = sp.diff(form, g)
        if b != 0:
            rhs = sp.simplify(-(form - b * g) / b)
            return g > rhs if b > 0 else g < rhs
    return sp.Gt(form, 0)


def simplify_region(condition: sp.Basic, gains: Sequence[sp.Symbol]) -> sp.Basic:
    """Simplify a conjunction of strict inequalities whose sides factor into forms linear in the gains.

    Each product condition c f_1 ... f_m > 0 is split into its sign patterns, the
    resulting polyhedra are intersected, empty ones dropped (an LP for an interior
    point) and inequalities implied by the others removed (an LP per inequality);
    every remaining form is written as a bound on one gain.  Conditions that are not
    products of linear factors are kept as they are.  The LPs are numerical, so the
    result is cross-checked against ``condition`` by the callers (:func:`check_region`
    style grids); it is returned as a SymPy boolean.
    """
    rels = list(condition.args) if isinstance(condition, sp.And) else [condition]
    kept: list[sp.Basic] = []
    dnf: list[list[sp.Expr]] = [[]]
    for rel in rels:
        pieces = _linear_pieces(_positive_form(rel), gains) if isinstance(rel, sp.Rel) else None
        if pieces is None:
            kept.append(rel)
            continue
        dnf = [conj + piece for conj in dnf for piece in pieces]
    terms = []
    for conj in dnf:
        forms: list[sp.Expr] = []
        for f in conj:  # de-duplicate forms equal up to a positive factor
            scale = max(abs(sp.diff(f, g)) for g in gains) or 1
            nf = sp.expand(f / scale)
            if nf not in forms:
                forms.append(nf)
        if _interior_slack(forms, gains) <= 1e-12:
            continue
        changed = True
        while changed:
            changed = False
            for f in forms:
                rest = [o for o in forms if o is not f]
                if _redundant(f, rest, gains):
                    forms = rest
                    changed = True
                    break
        terms.append(sp.And(*[_as_bound(f, gains) for f in forms]))
    region = sp.Or(*terms) if terms else sp.false
    return sp.And(region, *kept)


def gain_intervals(
    condition: sp.Basic, gain: sp.Symbol, upper: float = 1e6, lower: float = 0.0
) -> list[tuple[float, float]]:
    """The open intervals of lower < gain < upper (default: gain > 0) where a conjunction of polynomial
    inequalities in one gain holds.

    For numerical coefficients (a linearisation evaluated on an orbit), where an exact
    ``solve_univariate_inequality`` is impractical: the breakpoints are the positive real
    roots of every condition's polynomial (NumPy), and each piece between breakpoints is
    kept when the condition holds at its midpoint.  Adjacent kept pieces are merged.
    Roots below 1e-12 count as 0 (a multiplier 1 at zero gain makes p(1) vanish there).
    """
    rels = list(condition.args) if isinstance(condition, sp.And) else [condition]
    polys = []
    for r in rels:
        if not isinstance(r, sp.Rel):
            raise AnalysisError(f"gain_intervals needs inequalities, got {r}")
        diff = sp.expand(r.lhs - r.rhs)
        if not diff.free_symbols <= {gain} or not diff.is_polynomial(gain):
            raise AnalysisError(f"gain_intervals needs polynomial inequalities in {gain} alone, got {r}")
        polys.append(sp.Poly(diff, gain))
    cuts = {lower, upper}
    for p in polys:
        if p.degree() < 1:
            continue
        for root in np.roots([float(c) for c in p.all_coeffs()]):
            r = float(root.real)
            if abs(r) <= 1e-12:
                r = 0.0
            if abs(root.imag) < 1e-9 * max(1.0, abs(root.real)) and lower < r < upper:
                cuts.add(r)
    edges = sorted(cuts)
    f = sp.lambdify([gain], sp.And(*rels), "numpy")
    out: list[tuple[float, float]] = []
    for lo, hi in itertools.pairwise(edges):
        if hi - lo < 1e-15 or not bool(f(0.5 * (lo + hi))):
            continue
        if out and out[-1][1] == lo:
            out[-1] = (out[-1][0], hi)
        else:
            out.append((lo, hi))
    return out


def closed_loop_with_memory(
    a: sp.MatrixBase | np.ndarray,
    b_prev: sp.MatrixBase | np.ndarray,
    b_next: sp.MatrixBase | np.ndarray,
    k: sp.MatrixBase,
) -> sp.Matrix:
    """The closed loop of x[k+1] = A x[k] + B_prev u[k] + B_next u[k+1] under u[k+1] = K x[k].

    This is a Poincaré map whose state was lifted with the previous impact's control
    (:mod:`derive.poincare`: x_{k+1} = P(x_k, u_k, w_{k+1})).  The state becomes (x, u):
    [[A + B_next K, B_prev], [K, 0]].  Numerical arrays are converted to exact rationals
    (their binary values), so :func:`stability_region` works on polynomials.
    """

    def exact(m: sp.MatrixBase | np.ndarray) -> sp.Matrix:
        if isinstance(m, np.ndarray):
            m2 = np.atleast_2d(m)
            return sp.Matrix(m2.shape[0], m2.shape[1], [sp.Rational(float(v)) for v in m2.ravel()])
        return sp.Matrix(m)

    a_, bp, bn, k_ = exact(a), exact(b_prev), exact(b_next), sp.Matrix(k)
    top = sp.Matrix.hstack(a_ + bn * k_, bp)
    bottom = sp.Matrix.hstack(k_, sp.zeros(k_.rows, bp.cols))
    return sp.Matrix.vstack(top, bottom)

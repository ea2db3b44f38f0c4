"""Feedback laws for the square wedge billiard (paper 2 §IV), linearised symbolically.

Model (12) in the coordinates (phi[k], V_n[k], V_n[k-1]) with mu = 0 and momentum
control, and the PI law (13), read exactly as printed:

    phi[k+2]  = phi[k] + (2/g)(|V_n[k]| - |V_n[k-1]|)
    V_n[k+2]  = V_n[k]   + 2 R[k+2] mu_dot[k+2]
    V_n[k+1]  = V_n[k-1] + 2 R[k+1] mu_dot[k+1]
    mu_dot[k+2] = -(k_P/R_bar)(V_n[k] - V_bar) - (g k_I/R_bar)(phi[k] - phi_bar)
    mu_dot[k+1] = -(k_P/R_bar)(V_n[k-1] + V_bar)

V_n[k] > 0 on the edge of impact k and V_n[k-1] < 0 on the other (eq. 9's sign
convention), so the equilibrium is (phi_bar, V_bar, -V_bar).  At the equilibrium
mu_dot = 0, so only R_bar enters the linearisation; the two-impact map's
Jacobian A is what :func:`derive.stability.stability_region` analyses.
"""

from __future__ import annotations

from functools import cached_property

import sympy as sp

from derive.stability import FixedPointFamily, Region, fixed_points, simplify_region, stability_region


class PIControl:
    """The PI law (13) on model (12), linearised at its equilibrium."""

    def __init__(self) -> None:
        self.k_P, self.k_I = sp.symbols("k_P k_I", real=True)
        self.g, self.R_bar, self.V_bar = sp.symbols("g R_bar V_bar", positive=True)
        self.phi_bar = sp.Symbol("phi_bar", positive=True)
        self.phi, self.Va, self.Vb = sp.symbols("phi V_a V_b", real=True)  # phi[k], V_n[k] > 0, V_n[k-1] < 0

    @cached_property
    def step(self) -> sp.Matrix:
        """The two-impact map (12)-(13), with |V_a| = V_a and |V_b| = -V_b near the equilibrium."""
        k_P, k_I, g, rb, vb = self.k_P, self.k_I, self.g, self.R_bar, self.V_bar
        mud2 = -(k_P / rb) * (self.Va - vb) - (g * k_I / rb) * (self.phi - self.phi_bar)
        mud1 = -(k_P / rb) * (self.Vb + vb)
        return sp.Matrix(
            [
                self.phi + 2 / g * (self.Va - (-self.Vb)),
                self.Va + 2 * rb * mud2,
                self.Vb + 2 * rb * mud1,
            ]
        )

    @cached_property
    def equilibrium(self) -> dict[sp.Symbol, sp.Expr]:
        """The fixed point of :attr:`step`, solved by :func:`derive.stability.fixed_points`:
        (phi_bar, V_bar, -V_bar), isolated."""
        fam = fixed_points(self.step, [self.phi, self.Va, self.Vb])
        if fam.dimension != 0 or len(fam.solutions) != 1:
            raise AssertionError(f"the PI map (12)-(13) should have one isolated fixed point: {fam.solutions}")
        return dict(fam.solutions[0])

    @cached_property
    def A(self) -> sp.Matrix:
        """Jacobian of :attr:`step` at the equilibrium (state order phi, V_n[k], V_n[k-1])."""
        x = sp.Matrix([self.phi, self.Va, self.Vb])
        assert sp.simplify(self.step.xreplace(self.equilibrium) - x.xreplace(self.equilibrium)) == sp.zeros(3, 1)
        return sp.simplify(self.step.jacobian(x).xreplace(self.equilibrium))

    @cached_property
    def region(self) -> Region:
        """Exact region of (k_P, k_I) where the linearisation is exponentially stable."""
        return stability_region(self.A)

    @cached_property
    def simple_region(self) -> sp.Basic:
        """:attr:`region` simplified by :func:`derive.stability.simplify_region` (the Jury conditions split
        into linear pieces, redundant ones removed): 0 < k_I < k_P/2, k_P < 1.  Cross-checked against the raw
        Jury conditions on a grid in the tests and the report."""
        return simplify_region(self.region.condition, [self.k_P, self.k_I])

    @cached_property
    def paper_region(self) -> sp.Basic:
        """The paper's stated condition below (13)."""
        return sp.And(self.k_P > 0, self.k_P < 1, self.k_I > 0, self.k_I < (1 - self.k_P) / 2)


class EnergyPreserving:
    """The energy-preserving law (15) on the angle-controlled map (14), alpha = 1.

    Map (14), one edge actuated, mu_dot = 0, with V_n > 0 on that edge:

        (V_n, V_r)[k+2] = M(2 mu) (V_n, V_r - 2|V_n| + 2 sqrt(4E - V_n^2)),
        M(2 mu) = [[cos 2mu, sin 2mu], [-sin 2mu, cos 2mu]],

    equilibria V_n = sqrt(2E), any V_r, mu = 0; law (15):
    mu = -eps sign(V_r_bar) ((V_n - V_n_bar) - eps sign(V_n_bar)(V_r - V_r_bar)).
    """

    def __init__(self) -> None:
        self.V_n, self.V_r, self.mu = sp.symbols("V_n V_r mu", real=True)
        self.E = sp.Symbol("E", positive=True)
        self.epsilon = sp.Symbol("epsilon", positive=True)
        self.V_n_bar = sp.Symbol("V_n_bar", positive=True)
        self.V_r_bar = sp.Symbol("V_r_bar", real=True)

    def step(self, mu: sp.Expr) -> sp.Matrix:
        c, s = sp.cos(2 * mu), sp.sin(2 * mu)
        w = self.V_r - 2 * self.V_n + 2 * sp.sqrt(4 * self.E - self.V_n**2)
        return sp.Matrix([[c, s], [-s, c]]) * sp.Matrix([self.V_n, w])

    @cached_property
    def equilibria(self) -> FixedPointFamily:
        """Fixed points of (14) at mu = 0 (:func:`derive.stability.fixed_points`): V_n = sqrt(2E), V_r free."""
        return fixed_points(self.step(sp.Integer(0)), [self.V_n, self.V_r])

    @cached_property
    def AB(self) -> tuple[sp.Matrix, sp.Matrix]:
        """Open-loop linearisation at (V_n_bar, V_r_bar), mu = 0, on the energy level E = V_n_bar^2/2."""
        x = [self.V_n, self.V_r]
        f = self.step(self.mu)
        at = {self.V_n: self.V_n_bar, self.V_r: self.V_r_bar, self.mu: 0, self.E: self.V_n_bar**2 / 2}
        a = sp.simplify(f.jacobian(x).xreplace(at))
        b = sp.simplify(f.diff(self.mu).xreplace(at))
        return a, b

    def gain(self, sign_r: int) -> sp.Matrix:
        """The law (15) as a row K (mu = K (x - x_bar)), for sign(V_r_bar) = sign_r, sign(V_n_bar) = +1."""
        eps = self.epsilon
        return sp.Matrix([[-eps * sign_r, eps**2 * sign_r]])

    def closed_loop(self, sign_r: int) -> sp.Matrix:
        a, b = self.AB
        return sp.simplify(a + b * self.gain(sign_r))

    def epsilon_interval(self, v_n_bar: sp.Expr, v_r_bar: sp.Expr) -> sp.Set:
        """The set of eps > 0 that makes the closed loop exponentially stable (Jury, degree 2:
        1 - tr + det > 0, 1 + tr + det > 0, |det| < 1), solved exactly in eps."""
        sign_r = 1 if v_r_bar > 0 else -1
        acl = self.closed_loop(sign_r).xreplace({self.V_n_bar: v_n_bar, self.V_r_bar: v_r_bar})
        tr, det = sp.expand(acl.trace()), sp.expand(acl.det())
        eps = sp.Symbol("eps_", real=True)
        conds = [1 - tr + det > 0, 1 + tr + det > 0, 1 - det > 0, 1 + det > 0]
        out: sp.Set = sp.Interval.open(0, sp.oo)
        for c in conds:
            c = c.xreplace({self.epsilon: eps})
            out = out.intersect(sp.solve_univariate_inequality(c, eps, relational=False))
        return sp.simplify(out)

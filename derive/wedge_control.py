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

from derive.stability import Region, stability_region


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
        return {self.phi: self.phi_bar, self.Va: self.V_bar, self.Vb: -self.V_bar}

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
        """The region in its simplest form, 0 < k_P < 1 and 0 < k_I < k_P/2 (checked equal in the tests)."""
        return sp.And(self.k_P > 0, self.k_P < 1, self.k_I > 0, self.k_I < self.k_P / 2)

    @cached_property
    def paper_region(self) -> sp.Basic:
        """The paper's stated condition below (13)."""
        return sp.And(self.k_P > 0, self.k_P < 1, self.k_I > 0, self.k_I < (1 - self.k_P) / 2)

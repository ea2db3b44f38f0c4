"""The wedge billiard (paper 2) derived from the Lagrangian and two guards.

Nothing here is typed in from the paper: every map is computed from the
built-in model ``wedge_billiard`` (L = |v|^2/2 - g y, guards h_r, h_l) with the
generic machinery — the closed-form flight (:mod:`derive.flight`) and the
moving-guard reset (:mod:`derive.impact`, paper 1 eq. 10) — and then expressed
in the paper's variables.  :mod:`verify.paper2.wedge_claims` compares the results with
the printed equations.

**Paper variables** (paper 2 §II and Appendix).  Each edge carries a
right-handed frame (e_r, e_n) with e_r along the edge, pointing away from O:

    right edge: e_r = ( sin th, cos th),  e_n = (-cos th,  sin th)   (inward),
    left edge:  e_r = (-sin th, cos th),  e_n = (-cos th, -sin th)   (outward),

so that V_n > 0 after an impact on the right edge and V_n < 0 after one on the
left, which is how eq. (9)'s sign(V_n[k]) labels the edges.  With alpha = tan th,

    V_r = v_r / cos th,  V_n = v_n / sin th,  R = r / cos th,  N = n / sin th,
    E = ( (V_r^2 + alpha^2 V_n^2)/2 + g (R + alpha^2 N) ) / (1 + alpha^2)      (eq. 1).

**Sign of mu.**  The model's mu_r and mu_l both open the wedge (h uses
theta + mu).  The paper's mu is read as the counter-clockwise rotation of the
impacted edge: mu = -mu_r on the right edge and mu = +mu_l on the left.  With
that reading eqs. (6)-(9) hold on both edges (the left edge is the mirror image).

Derived here, on the right edge (the left follows by the mirror x -> -x):

* F1 and F2 (eq. 4) with the F1 condition, from the flight times
  t_c = 2 V_n/g (same edge) and the first crossing of the other guard;
* the impact rules (5) (elastic) and (6) (momentum control, mu = 0);
* the small-angle rule (7): the moving-guard reset with the edge rotated by mu
  but the impact point left on the nominal edge (paper 2, Fig. 2 right);
* the square wedge (alpha = 1): B~ from F2 and the identity
  |V_n[k+1]| = f1[k] = |V_n[k-1]|, its eigenvalues and Jordan structure, the
  fixed points of B~ and B~^2, and the phase shift of eq. (10).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from derive.flight import closed_form_flow
from derive.impact import derive_reset
from derive.loader import load_builtin
from derive.model import ImpactModel


@dataclass(frozen=True)
class Frame:
    """An edge's right-handed frame at the nominal angle (mu = 0)."""

    edge: str
    e_r: sp.ImmutableMatrix
    e_n: sp.ImmutableMatrix


class WedgeDerivation:
    """Paper 2's maps, derived from the ``wedge_billiard`` model.

    Args:
        model: the wedge model (default: the built-in one).
    """

    def __init__(self, model: ImpactModel | None = None) -> None:
        self.model = model or load_builtin("wedge_billiard")
        s = self.model.symbol
        self.x, self.y, self.xd, self.yd = s("x"), s("y"), s("x_dot"), s("y_dot")
        self.theta, self.g = s("theta"), s("g")
        self.mu_r, self.mu_l, self.mu_r_dot, self.mu_l_dot = s("mu_r"), s("mu_l"), s("mu_r_dot"), s("mu_l_dot")
        # Paper symbols.  V_n is the post-impact normal velocity on the right
        # edge, which is positive; alpha = tan(theta) > 0 for 0 < theta < 90 deg.
        self.V_r = sp.Symbol("V_r", real=True)
        self.V_n = sp.Symbol("V_n", positive=True)
        self.E = sp.Symbol("E", real=True)
        self.R = sp.Symbol("R", positive=True)
        self.alpha = sp.Symbol("alpha", positive=True)
        self.mu = sp.Symbol("mu", real=True)
        self.mu_dot = sp.Symbol("mu_dot", real=True)
        self.flow = closed_form_flow(self.model)
        th = self.theta
        self.frames = {
            "right": Frame(
                "right", sp.ImmutableMatrix([sp.sin(th), sp.cos(th)]), sp.ImmutableMatrix([-sp.cos(th), sp.sin(th)])
            ),
            "left": Frame(
                "left", sp.ImmutableMatrix([-sp.sin(th), sp.cos(th)]), sp.ImmutableMatrix([-sp.cos(th), -sp.sin(th)])
            ),
        }

    # ------------------------------------------------------------- helpers
    def to_alpha(self, expr: sp.Expr | sp.MatrixBase) -> sp.Expr:
        """Rewrite theta through alpha = tan(theta) and simplify."""
        return sp.simplify(expr.xreplace({self.theta: sp.atan(self.alpha)}))

    def state(self, edge: str, radius: sp.Expr, v_r: sp.Expr, v_n: sp.Expr) -> dict[sp.Symbol, sp.Expr]:
        """Model state (x, y, x_dot, y_dot) at the point R on an edge with scaled velocities."""
        f, th = self.frames[edge], self.theta
        q = radius * sp.cos(th) * f.e_r
        v = v_r * sp.cos(th) * f.e_r + v_n * sp.sin(th) * f.e_n
        return {self.x: q[0], self.y: q[1], self.xd: v[0], self.yd: v[1]}

    def scaled_velocity(self, edge: str, v: sp.MatrixBase) -> tuple[sp.Expr, sp.Expr]:
        """(V_r, V_n) of a Cartesian velocity in an edge's frame."""
        f, th = self.frames[edge], self.theta
        return v.dot(f.e_r) / sp.cos(th), v.dot(f.e_n) / sp.sin(th)

    @cached_property
    def energy_equation(self) -> sp.Expr:
        """E at an impact point (N = 0) of the right edge, in (R, V_r, V_n) — eq. (1)."""
        st = self.state("right", self.R, self.V_r, self.V_n)
        return self.model.mechanics.energy.xreplace(st)

    @cached_property
    def R_of_E(self) -> sp.Expr:
        """R from the energy equation (1) (paper 2 below eq. 6: R obtained from (1))."""
        (sol,) = sp.solve(sp.Eq(self.E, self.energy_equation), self.R)
        return sol

    def _flight(self, target: str, start: str = "right") -> tuple[sp.Expr, sp.ImmutableMatrix, sp.ImmutableMatrix]:
        """Flight from a post-impact state (R, V_r, V_n) on ``start`` (mu = 0) to ``target``.

        On the left edge the post-impact normal velocity is -V_n (the frame's e_n
        points outward there), so |V_n| = V_n on both edges.
        """
        sign = 1 if start == "right" else -1
        st = self.state(start, self.R, self.V_r, sign * self.V_n)
        at0 = {**st, self.mu_r: 0, self.mu_l: 0}
        gt = self.flow.guard_times[target]
        if target == start:
            assert gt.t_return is not None
            t = sp.simplify(gt.t_return.xreplace(at0))
        else:
            c0, c1, c2 = (c.xreplace(at0) for c in gt.coeffs)
            # c2 = g sin(theta)/2 > 0 and c0 < 0: the positive root.
            t = (-c1 + sp.sqrt(c1**2 - 4 * c0 * c2)) / (2 * c2)
        q, v = self.flow.at_time(t)
        return t, sp.ImmutableMatrix(q.xreplace(at0)), sp.ImmutableMatrix(v.xreplace(at0))

    def F2_from(self, start: str) -> dict[str, sp.Expr]:
        """F2 from ``start`` to the other edge, in the target's frame (R eliminated through E):
        t_c, V_r^-, V_n^-, (V_n^-)^2 in alpha and E, and E^-."""
        target = "left" if start == "right" else "right"
        t, q, v = self._flight(target, start)
        vr, vn = self.scaled_velocity(target, v)
        sub = {self.R: self.R_of_E}
        e_minus = self.model.mechanics.energy.xreplace({self.x: q[0], self.y: q[1], self.xd: v[0], self.yd: v[1]})
        return {
            "t_c": self.to_alpha(t.xreplace(sub)),
            "V_r": self.to_alpha(vr.xreplace(sub)),
            "V_n": self.to_alpha(vn.xreplace(sub)),
            "V_n_squared": sp.expand(self.to_alpha((vn**2).xreplace(sub))),
            "E": sp.simplify(e_minus.xreplace(sub)),
        }

    # ------------------------------------------------------------ flights
    @cached_property
    def F1(self) -> dict[str, sp.Expr]:
        """Same-edge flight (eq. 4, F1): t_c, V_r^-, V_n^-, E^- and the impact height y."""
        t, q, v = self._flight("right")
        vr, vn = self.scaled_velocity("right", v)
        e_minus = self.model.mechanics.energy.xreplace({self.x: q[0], self.y: q[1], self.xd: v[0], self.yd: v[1]})
        return {
            "t_c": sp.simplify(t),
            "V_r": sp.simplify(vr),
            "V_n": sp.simplify(vn),
            "E": sp.simplify(e_minus.xreplace({self.R: self.R_of_E})),
            "y": sp.simplify(q[1].xreplace({self.R: self.R_of_E})),
        }

    @cached_property
    def F2(self) -> dict[str, sp.Expr]:
        """Other-edge flight (eq. 4, F2) from the right edge, in the left frame (see :meth:`F2_from`)."""
        return self.F2_from("right")

    # -------------------------------------------------------------- resets
    def reset_scaled(
        self, edge: str, mu: sp.Expr, mu_dot: sp.Expr, v_r: sp.Expr | None = None, v_n: sp.Expr | None = None
    ) -> sp.ImmutableMatrix:
        """(V_r^+, V_n^+) on an edge from pre-impact (V_r^-, V_n^-) at the point R of the
        *nominal* edge, with the edge's guard rotated by the paper's mu (counter-clockwise)
        and turning at mu_dot.  Default pre-impact velocity: (V_r, -V_n) on the right
        edge, (V_r, +V_n) on the left (approaching either edge)."""
        law = derive_reset(self.model, edge, "moving")
        if v_r is None:
            v_r = self.V_r
        if v_n is None:
            v_n = -self.V_n if edge == "right" else self.V_n
        st = self.state(edge, self.R, v_r, v_n)
        if edge == "right":
            ctrl = {self.mu_r: -mu, self.mu_r_dot: -mu_dot, self.mu_l: 0, self.mu_l_dot: 0}
        else:
            ctrl = {self.mu_l: mu, self.mu_l_dot: mu_dot, self.mu_r: 0, self.mu_r_dot: 0}
        v = law.qd_plus.xreplace({**st, **ctrl})
        vr, vn = self.scaled_velocity(edge, v)
        return sp.ImmutableMatrix([self.to_alpha(vr), self.to_alpha(vn)])

    def _reset_scaled(self, mu: sp.Expr, mu_dot: sp.Expr) -> sp.ImmutableMatrix:
        return self.reset_scaled("right", mu, mu_dot)

    @cached_property
    def elastic_rule(self) -> sp.ImmutableMatrix:
        """Eq. (5): the reset at mu = mu_dot = 0, applied to V^- = (V_r, -V_n)."""
        return self._reset_scaled(sp.Integer(0), sp.Integer(0))

    @cached_property
    def momentum_rule(self) -> sp.ImmutableMatrix:
        """Eq. (6): mu = 0, paper mu_dot (= -mu_r_dot on the right edge), V^- = (V_r, -V_n)."""
        return self._reset_scaled(sp.Integer(0), self.mu_dot)

    @cached_property
    def small_angle_rule(self) -> sp.ImmutableMatrix:
        """Eq. (7) as derived: paper mu (= -mu_r), impact point on the nominal edge, V^- = (V_r, -V_n)."""
        return self._reset_scaled(self.mu, self.mu_dot)

    def M(self, mu: sp.Expr) -> sp.Matrix:
        """The paper's M(mu) (below eq. 7), with alpha."""
        a = self.alpha
        return sp.Matrix([[sp.cos(mu), a * sp.sin(mu)], [-sp.sin(mu) / a, sp.cos(mu)]])

    @cached_property
    def J(self) -> sp.Matrix:
        """J(mu) = M(-mu) diag(1, -1) M(mu), formed from M (below eq. 9)."""
        return sp.simplify(self.M(-self.mu) * sp.diag(1, -1) * self.M(self.mu))

    # ------------------------------------------------------- square wedge
    @cached_property
    def square_f1(self) -> sp.Expr:
        """f1 = |V_n^-[k+1]| of F2 at alpha = 1."""
        return sp.sqrt(self.F2["V_n_squared"].xreplace({self.alpha: 1}))

    @cached_property
    def B_tilde(self) -> sp.Matrix:
        """The linear map of Z = (V_r[k], |V_n[k]|, |V_n[k-1]|) for alpha = 1.

        From F2 at alpha = 1: |V_n[k+1]| = f1[k] = sqrt(4E - V_n[k]^2) and, one
        impact earlier, |V_n[k]| = sqrt(4E - V_n[k-1]^2), so 4E = |V_n[k]|^2 + |V_n[k-1]|^2
        and f1[k] = |V_n[k-1]|.  V_r[k+1] = V_r^-[k+1] (eq. 5) comes from F2.
        """
        a, b = sp.symbols("a b", positive=True)  # |V_n[k]|, |V_n[k-1]|
        four_e = a**2 + b**2
        sub = {self.alpha: 1, self.E: four_e / 4, self.V_n: a}
        f1 = sp.sqrt(sp.expand(self.F2["V_n_squared"].xreplace(sub)))
        vr_next = sp.simplify(self.F2["V_r"].xreplace(sub))
        z = sp.Matrix([self.V_r, a, b])
        z_next = sp.Matrix([vr_next, sp.simplify(f1), a])
        return (
            sp.simplify(z_next.jacobian(z))
            if sp.simplify(z_next - z_next.jacobian(z) * z) == sp.zeros(3, 1)
            else sp.Matrix([])
        )

    @cached_property
    def square_phase(self) -> sp.Expr:
        """g t_c - (|V_n[k-1]| - V_r[k]) for alpha = 1 (zero iff eq. 10 holds)."""
        sub = {self.alpha: 1}
        return sp.simplify(self.g * self.F2["t_c"].xreplace(sub) - (self.V_n - self.F2["V_r"].xreplace(sub)))

"""Flight maps: the flow between impacts and the time to each guard.

**Closed-form flows.**  When M is constant and the generalised force is constant
(grad V does not depend on q), the Euler–Lagrange equations
M q_ddot + grad V = 0 have the polynomial flow

    q(t) = q0 + q_dot0 t + 1/2 a t^2,   q_dot(t) = q_dot0 + a t,   a = -M^{-1} grad V,

which covers the ballistic flights of both papers (paper 1 §V; paper 2 §II and
Appendix).  Controls u are held constant during a flight: tables and edges are
stationary between control updates (paper 2, eq. 2: F1 depends on mu[k-1], mu[k]).

**Time to a guard.**  h(q(t), u) is then a polynomial in t.  For degree <= 2,
h = c0 + c1 t + c2 t^2 with c0 = h(q0) < 0 in flight, and the first crossing of
h = 0 from below is

    t* = -2 c0 / (c1 + sqrt(D)),   D = c1^2 - 4 c0 c2,

valid when D >= 0 and c1 + sqrt(D) > 0 (the rationalised root is stable as
c2 -> 0).  At t* the approach rate is dh/dt = sqrt(D) > 0; D = 0 is a grazing
contact (a double root).  A flight that starts on a guard (|h(q0)| / (1 + max|q0|)
< GUARD_TOL, :mod:`derive.tolerances`; then c0 := 0) and leaves it (c1 < 0)
returns at t* = -c1 / c2 if c2 > 0, with rate -c1 (paper 2, Appendix:
t_c = 2 V_n(0)/g for F1).  With several guards the first one reached wins (the
F1/F2 selection of paper 2).  Degrees 0 and 1 are the same formulas with
c2 = 0 (a vertical wall under gravity, two bodies colliding on a line: t* = -c0 / c1
for c1 > 0); degree 0 is a guard the flight never reaches (or, started on it, a
tangential contact).  Degrees 3 to MAX_POLY_DEGREE (a circle or an ellipse under
gravity has degree 4) are solved by exact root isolation of the same polynomial
(:mod:`derive.polyroots`, mirrored by the generated C).

Statuses (:mod:`derive.evaluate`): OK, NO_IMPACT ("never reaches a guard"),
GRAZING (a contact whose normal rate is at most GRAZING_TOL (1 + |c1| +
2 sqrt|c0 c2|): a double root up to that tolerance, or a tangential start on a
guard) and DOMAIN (non-finite input, a start beyond a guard, or a start on a
guard moving into it, where the reset applies first).  The thresholds are those
of :mod:`derive.tolerances`, shared with the generated C.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import sympy as sp

from derive.model import ImpactModel


def time_symbol(model: ImpactModel) -> sp.Symbol:
    """A real symbol for flight time that no declared name uses."""
    name = "t"
    while True:
        try:
            model.symbol(name)
        except KeyError:
            return sp.Symbol(name, real=True)
        name += "_"


@dataclass(frozen=True)
class GuardTime:
    """Time-to-guard data for one guard under the closed-form flow.

    Attributes:
        guard: the guard's name.
        coeffs: polynomial coefficients (c0, c1, ..., c_d) of h(q(t), u) in t.
        degree: d (<= 2 gives closed-form times; -1: h(q(t)) is not a polynomial in t).
        disc: D = c1^2 - 4 c0 c2 (degree 2), c1^2 (degree 1).
        t_hit: first crossing time from h < 0 (None when degree > 2).
        t_return: first return time for a flight that starts on this guard (c0 = 0).
    """

    guard: str
    coeffs: tuple[sp.Expr, ...]
    degree: int
    disc: sp.Expr | None
    t_hit: sp.Expr | None
    t_return: sp.Expr | None


class ClosedFormFlow:
    """The polynomial flow of a ballistic model and its guard times.

    Args:
        model: a model with constant M and a constant right-hand side (see :func:`is_ballistic`).
    """

    def __init__(self, model: ImpactModel) -> None:
        if not is_ballistic(model):
            raise ValueError(
                f"model '{model.name}': the flow is not polynomial (M, grad V or a force depends on the state)"
            )
        self.model = model
        self.t = time_symbol(model)
        mech = model.mechanics
        acc = mech.accelerations
        assert acc is not None  # constant M is always solvable
        self.acceleration = sp.ImmutableMatrix(acc)
        q0, qd0, t = sp.Matrix(model.coordinates), sp.Matrix(model.velocities), self.t
        self.q_t = sp.ImmutableMatrix(q0 + qd0 * t + self.acceleration * t**2 / 2)
        self.qd_t = sp.ImmutableMatrix(qd0 + self.acceleration * t)

    def at_time(self, tau: sp.Expr) -> tuple[sp.ImmutableMatrix, sp.ImmutableMatrix]:
        """(q(tau), q_dot(tau)) in terms of the initial state."""
        return self.q_t.xreplace({self.t: tau}), self.qd_t.xreplace({self.t: tau})

    @cached_property
    def guard_times(self) -> dict[str, GuardTime]:
        """Per guard, the time-to-guard polynomial and its closed-form roots."""
        out = {}
        t = self.t
        sub = dict(zip(self.model.coordinates, self.q_t, strict=True))
        for g in self.model.guards:
            ht = sp.expand(g.h.xreplace(sub))
            if not ht.is_polynomial(t):
                # e.g. sin(phi(t)): the flow is closed-form but the hit time is not.
                out[g.name] = GuardTime(g.name, (), -1, None, None, None)
                continue
            poly = sp.Poly(ht, t) if ht.has(t) else None
            if poly is None:
                coeffs: tuple[sp.Expr, ...] = (ht,)
            else:
                coeffs = tuple(sp.factor_terms(c) for c in reversed(poly.all_coeffs()))
            degree = len(coeffs) - 1
            disc = t_hit = t_return = None
            if degree == 2:
                c0, c1, c2 = coeffs
                disc = c1**2 - 4 * c0 * c2
                t_hit = -2 * c0 / (c1 + sp.sqrt(disc))
                t_return = -c1 / c2
            elif degree == 1:
                c0, c1 = coeffs
                disc = c1**2
                t_hit = -c0 / c1
            out[g.name] = GuardTime(g.name, coeffs, degree, disc, t_hit, t_return)
        return out

    def flight_jacobian(self, guard: str) -> tuple[sp.ImmutableMatrix, sp.ImmutableMatrix]:
        """Symbolic Jacobian of the flight to ``guard`` through the impact time (IFT).

        With z = (q, q_dot), the flow z(t; z0), the hit condition h(q(t*), u) = 0 and
        the rate r = dh(q(t*)) q_dot(t*):

            dt*/dz0 = -(h_z dz/dz0) / r,   dt*/du = -(h_u + h_z dz/du) / r,
            dz(t*)/dz0 = dz/dz0 + f dt*/dz0,   dz(t*)/du = dz/du + f dt*/du,   f = (q_dot(t*), a),

        where dz/du (at fixed t) is zero unless the controls act in the forces.

        Returns:
            (d z(t*)/d z0 (2n x 2n), d z(t*)/du (2n x n_u)) in the initial state, the
            controls, the parameters and the flight-time symbol :attr:`t` (set t = t*).
        """
        model, t = self.model, self.t
        g = model.guard(guard)
        n = len(model.coordinates)
        at_t = dict(zip(model.coordinates, self.q_t, strict=True))
        dh = sp.Matrix(g.dh).xreplace(at_t)
        f1 = sp.Matrix([*self.qd_t, *self.acceleration])
        dz = sp.Matrix(sp.BlockMatrix([[sp.eye(n), t * sp.eye(n)], [sp.zeros(n, n), sp.eye(n)]]))
        hz = sp.Matrix.hstack(dh, sp.zeros(1, n))
        rate = (dh * sp.Matrix(self.qd_t))[0, 0]
        dt_dz = -(hz * dz) / rate
        jac_z = dz + f1 * dt_dz
        if model.controls:
            hu = sp.Matrix(g.dh_du).xreplace(at_t)
            # Controls in the forces (actuator inputs): the acceleration depends on u, and so does
            # the flow at fixed t, dz(t)/du = (da/du t^2/2, da/du t); dt*/du = -(h_u + dh dq(t)/du) / r.
            da = sp.Matrix(self.acceleration).jacobian(list(model.controls))
            if any(e != 0 for e in da):
                dz_du = sp.Matrix.vstack(da * t**2 / 2, da * t)
                jac_u = dz_du + f1 * (-(hu + dh * da * t**2 / 2) / rate)
            else:
                jac_u = f1 * (-hu / rate)
        else:
            jac_u = sp.zeros(2 * n, 0)
        return sp.ImmutableMatrix(jac_z), sp.ImmutableMatrix(jac_u)


def closed_form_flow(model: ImpactModel) -> ClosedFormFlow:
    """The model's one :class:`ClosedFormFlow` (kept on the model: a model is immutable once
    validated, and the flow's guard times are derived on first use).

    Raises:
        ValueError: the flow is not polynomial (:func:`is_ballistic`)."""
    kept = model.__dict__.get("_closed_form_flow")
    if kept is None:
        kept = model.__dict__["_closed_form_flow"] = ClosedFormFlow(model)
    assert isinstance(kept, ClosedFormFlow)
    return kept


def polynomial_guard_times(model: ImpactModel, max_degree: int | None = None) -> bool:
    """True when the flow is polynomial and every guard's h(q(t)) is a polynomial in t
    (of degree at most ``max_degree``, if given): the flight map is then closed-form."""
    if not is_ballistic(model):
        return False
    if model.time is not None and any(model.time in g.h.free_symbols for g in model.guards):
        return False  # a guard moving in time: h(q(tau), t0 + tau) is not a polynomial in tau
    times = closed_form_flow(model).guard_times.values()
    return all(gt.degree >= 0 and (max_degree is None or gt.degree <= max_degree) for gt in times)


def is_ballistic(model: ImpactModel) -> bool:
    """True when the flow is polynomial in time: constant M and a constant right-hand side
    F = -grad V + Q (no force or damping that depends on the state or on the time t)."""
    mech = model.mechanics
    z = set(model.coordinates) | set(model.velocities) | ({model.time} if model.time is not None else set())
    return mech.mass_is_constant and all(not (e.free_symbols & z) for e in mech.forcing)


def flow_reads_time(model: ImpactModel) -> bool:
    """Whether the flight's equations of motion read the time t (a force in t): then
    ``NAME_eom`` takes t after u."""
    return model.time is not None and any(model.time in e.free_symbols for e in model.mechanics.forcing)


def flow_reads_controls(model: ImpactModel) -> bool:
    """Whether the flight's equations of motion read the controls (actuator inputs in ``[forces]``):
    then ``NAME_eom`` takes (q, qd, u, p) instead of (q, qd, p)."""
    uset = set(model.controls)
    return bool(uset) and any(bool(e.free_symbols & uset) for e in model.mechanics.forcing)

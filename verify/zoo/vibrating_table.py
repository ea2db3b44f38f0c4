"""The ball on a vibrating table (issue 16 §2): period-one orbits in closed form, from the model.

The built-in model ``vibrating_table`` (derive/models/vibrating_table.toml) is a ball of height y under gravity over a
table at s(t) = A sin(omega t), guard h = s(t) - y, Newton's law with restitution e at the
moving guard (derive.impact: dh(q_dot^+) + h_t = -e (dh(q_dot^-) + h_t)), period T = 2 pi / omega.
Everything below is derived by SymPy from the model's own pieces (its flow's acceleration, its
guard and the reset law impactgen derives), not typed in:

* A period-one orbit with n table periods per bounce: post-impact velocity v*, impact phase
  phi* (t mod T). The flight returns to the same table height after nT, so v* = -a nT / 2 with
  a = -g the flow's acceleration, and the reset's fixed point fixes the table velocity at impact:
  cos(omega phi*) = Gamma_n / Gamma with Gamma = A omega^2 / g and the threshold
  Gamma_n = n pi (1 - e) / (1 + e) (:func:`period_one`). The orbits exist for Gamma >= Gamma_n,
  born in a saddle-node pair phi* = +-arccos(Gamma_n / Gamma) / omega.
* Their stability: the Jacobian of the exact map (v, t) -> (v', t') at the orbit by the implicit
  function theorem through the impact condition, det = e^2 and
  trace = 1 + e^2 -+ (1 + e)^2 sqrt(Gamma^2 - Gamma_n^2) (the upper sign for phi* > 0, the
  table decelerating at impact). The stable branch loses stability by a flip (a multiplier -1,
  the first period doubling) at Gamma_pd = sqrt(Gamma_n^2 + (2 (1 + e^2) / (1 + e)^2)^2).
* Holmes (1982) analysed the high-bounce approximation of this map (the table's displacement
  neglected): phi_{j+1} = phi_j + v_j, v_{j+1} = e v_j - gamma cos(phi_j + v_j) with
  gamma = 2 (1 + e) Gamma. :func:`holmes_period_one` derives the same two quantities for that
  map: the existence threshold is the same, Gamma_n, but its Jacobian has det = e (not e^2) and
  the flip is at sqrt(Gamma_n^2 + 1). The two agree as e -> 1 (where 2 (1 + e^2) / (1 + e)^2 -> 1)
  and differ for dissipative impacts: at e = 0.5, n = 1 the exact map doubles at Gamma = 1.52682
  and Holmes' at 1.44797 (``python -m verify.zoo.vibrating_table`` prints them).

tests/derive/test_time.py checks every closed form here against impactgen's numerical orbit analysis
(:func:`derive.orbits.find_periodic_orbit` on :class:`derive.poincare.PoincareMap`) over a
range of Gamma and e, and against a hand-written map solved by SciPy.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from derive.impact import derive_reset
from derive.model import ImpactModel


@dataclass(frozen=True)
class PeriodOne:
    """Closed forms of the period-one orbits (n table periods per bounce), in the model's
    parameters and Gamma = A omega^2 / g (with A eliminated).

    Attributes:
        gamma: the symbol Gamma.
        velocity: the post-impact velocity v*.
        cos_phase: cos(omega phi*) at the impact.
        threshold: Gamma_n, where cos(omega phi*) = 1 (the saddle-node).
        trace, det: of the map's Jacobian at the orbit with sin(omega phi*) > 0 (the stable branch).
        trace_other: the trace on the branch with sin(omega phi*) < 0 (a saddle).
        flip: Gamma_pd, where the stable branch has trace = -(1 + det) (a multiplier -1).
    """

    gamma: sp.Symbol
    velocity: sp.Expr
    cos_phase: sp.Expr
    threshold: sp.Expr
    trace: sp.Expr
    det: sp.Expr
    trace_other: sp.Expr
    flip: sp.Expr


def _names(model: ImpactModel) -> dict[str, sp.Symbol]:
    return {p.name: p for p in model.parameters}


def period_one(model: ImpactModel, n: int = 1) -> PeriodOne:
    """The period-one orbits of the vibrating table with ``n`` table periods per bounce.

    Derived from the model: the flow's (constant) acceleration, the guard h = s(t) - y solved
    for the table height s(t), the period T, and the Newton reset law impactgen derives.
    """
    (guard,) = model.guards
    assert model.time is not None and model.period is not None
    tm, period = model.time, model.period
    (y,), (yd,) = model.coordinates, model.velocities
    acc = model.mechanics.accelerations
    assert acc is not None
    a = sp.sympify(acc[0])
    table = sp.solve(guard.h, y)[0]  # s(t)
    law = derive_reset(model, guard.name)
    p = _names(model)
    g, amp, omega, e = p["g"], p["A"], p["omega"], p["e"]
    gam = sp.Symbol("Gamma", positive=True)
    v, ph, tau = sp.symbols("v phi tau", real=True)
    n_t = n * period
    # One bounce from (v, phi): flight time tau from the impact condition G(tau, v, phi) = 0.
    ball = table.subs(tm, ph) + v * tau + a * tau**2 / 2
    cond = ball - table.subs(tm, ph + tau)
    v_minus = v + a * tau
    v_next = law.qd_plus[0].subs({yd: v_minus}).subs(tm, ph + tau)
    t_next = ph + tau
    # The orbit: tau = nT returns the ball to the same table height, so v* = -a nT / 2.
    v_star = sp.simplify(sp.solve(cond.subs(tau, n_t).subs(table.subs(tm, ph + n_t), table.subs(tm, ph)), v)[0])
    c = sp.Symbol("c", real=True)
    fixed = sp.simplify((v_next - v).subs({tau: n_t, v: v_star}))
    fixed = sp.expand_trig(sp.simplify(fixed.subs(tm, ph)))
    fixed = fixed.subs(sp.cos(omega * ph), c)
    (cos_star,) = sp.solve(fixed, c)
    cos_star = sp.simplify(cos_star.subs(amp, gam * g / omega**2))
    threshold = sp.simplify(sp.solve(sp.Eq(cos_star, 1), gam)[0])
    # The Jacobian of (v, phi) -> (v_next, t_next) by the implicit function theorem through cond.
    dtau = {w: -sp.diff(cond, w) / sp.diff(cond, tau) for w in (v, ph)}
    jac = sp.Matrix([[sp.diff(f, w) + sp.diff(f, tau) * dtau[w] for w in (v, ph)] for f in (v_next, t_next)])
    at = {tau: n_t, v: v_star}
    s = sp.Symbol("s", real=True)  # sin(omega phi*)

    def on_orbit(expr: sp.Expr) -> sp.Expr:
        out = sp.expand_trig(sp.simplify(expr.subs(at)))
        out = out.subs(amp, gam * g / omega**2)
        return sp.simplify(out.subs({sp.sin(omega * ph): s, sp.cos(omega * ph): cos_star}))

    tr, det = on_orbit(jac.trace()), on_orbit(jac.det())
    sin_star = sp.sqrt(1 - cos_star**2)
    trace = sp.simplify(tr.subs(s, sin_star))
    trace_other = sp.simplify(tr.subs(s, -sin_star))
    det = sp.simplify(det.subs(s, sin_star))
    flip = _positive_root(sp.solve(sp.Eq(trace, -(1 + det)), gam), {e: sp.Rational(1, 2)})
    return PeriodOne(gam, v_star, cos_star, threshold, trace, det, trace_other, flip)


def holmes_period_one(n: int = 1) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """(threshold, det, flip) in Gamma and e for Holmes' (1982) high-bounce map
    phi' = phi + v, v' = e v - gamma cos(phi + v), gamma = 2 (1 + e) Gamma (phases in radians of
    omega t, velocities scaled by 2 omega / g): fixed points v = 2 n pi, gamma cos(phi') = -(1 - e) 2 n pi."""
    e = sp.Symbol("e", positive=True)
    gam = sp.Symbol("Gamma", positive=True)
    phi, v = sp.symbols("phi v", real=True)
    gamma = 2 * (1 + e) * gam
    nxt = sp.Matrix([phi + v, e * v - gamma * sp.cos(phi + v)])
    jac = nxt.jacobian([phi, v])
    v_star = 2 * n * sp.pi
    cos_star = -(1 - e) * v_star / gamma  # cos(phi + v*) at the fixed point
    threshold = sp.simplify(sp.solve(sp.Eq(-cos_star, 1), gam)[0])
    s = sp.Symbol("s", real=True)  # sin(phi* + v*)
    tr = jac.trace().subs(v, v_star)
    tr = tr.subs(sp.sin(phi + v_star), s)
    det = sp.simplify(jac.det().subs(v, v_star).subs(sp.sin(phi + v_star), s))
    # the branch that can flip: trace = 1 + e + gamma s decreasing to -(1 + e): s = -sqrt(1 - cos^2)
    trace = sp.simplify(tr.subs(s, -sp.sqrt(1 - cos_star**2)))
    return threshold, det, _positive_root(sp.solve(sp.Eq(trace, -(1 + det)), gam), {e: sp.Rational(1, 2)})


def _positive_root(roots: list[sp.Expr], at: dict[sp.Symbol, sp.Expr]) -> sp.Expr:
    """The one root that is positive at the sample point ``at`` (SymPy cannot decide the signs of
    expressions in parameters declared only real)."""
    (root,) = [r for r in roots if float(sp.N(r.subs(at))) > 0]
    return sp.simplify(root)


def main() -> None:
    """Print the closed forms derived from the built-in vibrating_table and their values at e = 0.5."""
    import derive

    model = derive.load_builtin("vibrating_table")
    po = period_one(model)
    e = next(s for s in model.parameters if s.name == "e")
    threshold, det, flip = holmes_period_one()
    eh = next(iter(det.free_symbols))
    print(f"period-one orbits of {model.name} (n = 1), derived from the model:")
    print(f"  v*                   = {po.velocity}")
    print(f"  cos(omega phi*)      = {po.cos_phase}")
    print(f"  threshold Gamma_1    = {po.threshold} = {float(po.threshold.subs(e, 0.5)):.5f} at e = 0.5")
    print(f"  det                  = {po.det}")
    print(f"  trace (stable)       = {po.trace}")
    print(f"  flip Gamma_pd        = {po.flip} = {float(po.flip.subs(e, 0.5)):.5f} at e = 0.5")
    print("Holmes' (1982) high-bounce map:")
    print(f"  threshold            = {threshold} = {float(threshold.subs(eh, 0.5)):.5f} at e = 0.5")
    print(f"  det                  = {det}")
    print(f"  flip                 = {flip} = {float(flip.subs(eh, 0.5)):.5f} at e = 0.5")


if __name__ == "__main__":
    main()

"""The vibrating table's claims (issue 16 §2, §5): the built-in ``vibrating_table`` beside the papers.

Five claims, under the same verdict rules (verify/rules.py):

* ``table.period_one.threshold``: period-one orbits (one bounce every n table periods) exist for
  Gamma = A omega^2 / g >= Gamma_n = n pi (1 - e) / (1 + e) (Holmes 1982 for his map). The threshold
  derived from the model (:func:`verify.zoo.vibrating_table.period_one`) against the printed form, and
  impactgen's orbit analysis (Newton on the phase Poincaré map of the generated C, the compiled
  impact map on (y, y_dot, t)) finds the orbit just above it and none just below.
* ``table.period_one.multipliers``: at the orbit, det = e^2 and trace = 1 + e^2 -+ (1 + e)^2
  sqrt(Gamma^2 - Gamma_n^2): the derived forms against the multipliers of the orbit analysis over
  e in {0.3, 0.5, 0.8} and Gamma from 1.02 Gamma_n to 1.1 Gamma_pd.
* ``table.period_one.flip``: the first period doubling at Gamma_pd = sqrt(Gamma_n^2 + (2 (1 + e^2) /
  (1 + e)^2)^2): bisection on Gamma for the multiplier -1 of the orbit analysis.
* ``holmes1982.high_bounce_flip``: Holmes' high-bounce map phi' = phi + v, v' = e v - gamma cos(phi + v)
  period-doubles at Gamma = sqrt(Gamma_n^2 + 1): derived from the map as printed (confirmed), and
  judged at its own order (rule 2) against the exact map: the two agree as the bounces get high
  (n -> infinity) and as e -> 1, and differ at n = 1 for dissipative impacts.
* ``table.sticking.superstable``: sticking solutions (Tufillaro, Abbott & Reilly 1992, sec. 1.4) are
  eventually periodic and not invertible: the return map through the contact mode
  (:func:`derive.contact.contact_orbit`) is locally constant (every multiplier 0) and lifts off at
  sin(omega t) = 1 / Gamma, at three (Gamma, e).
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

import derive
from derive.orbits import MapFailure, NoFixedPointError, PeriodicOrbit, find_periodic_orbit
from impactgen.runtime.compiled import poincare_step
from verify.claims import Claim
from verify.zoo.vibrating_table import PeriodOne, holmes_period_one, period_one

PAPER = "vibrating_table"
WHERE = "built-in vibrating_table (issue 16 §2); Holmes, J. Sound Vib. 84 (1982)"


def _at(expr: sp.Expr, model: derive.ImpactModel, po: PeriodOne, gamma: float, e: float) -> float:
    names = {s.name: s for s in model.parameters}
    sub = {po.gamma: gamma, names["e"]: e, **{names[k]: v for k, v in _named(model).items() if k != "e"}}
    return float(sp.N(expr.subs(sub)))


def _named(model: derive.ImpactModel) -> dict[str, float]:
    return {s.name: v for s, v in model.defaults.items()}


def _orbit(model: derive.ImpactModel, gamma: float, e: float, sign: float = 1.0) -> PeriodicOrbit:
    """impactgen's period-one orbit at (Gamma, e) from a start 1% off the closed form (the map
    on the generated code where a compiler is present)."""
    p = _named(model)
    g, om = p["g"], p["omega"]
    gn = math.pi * (1 - e) / (1 + e)
    rp = poincare_step(model, parameters=model.parameters_with(A=gamma * g / om**2, e=e))
    ph = sign * math.acos(min(1.0, gn / gamma)) / om
    return find_periodic_orbit(rp.step, np.array([g * math.pi / om * 1.01, ph * 0.97]), 1, roundoff=rp.roundoff)


def claims() -> list[Claim]:
    model = derive.load_builtin("vibrating_table")
    po = period_one(model)
    names = {s.name: s for s in model.parameters}
    e_sym = names["e"]
    gn_printed = sp.pi * (1 - e_sym) / (1 + e_sym)
    out: list[Claim] = []

    # 1. The threshold.
    same = sp.simplify(po.threshold - gn_printed) == 0
    e0 = 0.5
    gn = math.pi * (1 - e0) / (1 + e0)
    found = _orbit(model, 1.02 * gn, e0)
    v_star = _at(po.velocity, model, po, 1.0, e0)
    below = "finds a fixed point"
    try:
        _orbit(model, 0.98 * gn, e0)
    except (NoFixedPointError, MapFailure) as exc:
        below = f"finds none ({type(exc).__name__})"
    ok = same and abs(found.points[0][0] - v_star) <= 1e-9 * v_star and below.startswith("finds none")
    out.append(
        Claim(
            id="table.period_one.threshold",
            paper=PAPER,
            where=WHERE,
            statement="period-one orbits (one bounce every n table periods) exist for Gamma = A omega^2 / g >= "
            "Gamma_n = n pi (1 - e) / (1 + e)",
            verdict="confirmed-symbolic" if ok else "refuted",
            evidence=f"derived from the model (verify/zoo/vibrating_table.py): v* = {po.velocity}, cos(omega phi*) = "
            f"{po.cos_phase}, threshold {po.threshold} (equal to the printed form: {same}); at e = 0.5 impactgen's "
            f"orbit analysis finds the orbit at 1.02 Gamma_1 (y_dot = {found.points[0][0]:.6f}, closed form "
            f"{v_star:.6f}) and at 0.98 Gamma_1 {below}",
            derived=str(po.threshold),
            judged={
                "reading": "Holmes states the threshold for his high-bounce map; here it is derived for the exact "
                "map (the ball meets the moving table, Newton's law in the table's frame) and holds there "
                "exactly, as it does for his map (holmes_period_one)"
            },
            kind="formula",
        )
    )

    # 2. The multipliers along Gamma and e.
    worst_tr = worst_det = 0.0
    scanned = 0
    for e in (0.3, 0.5, 0.8):
        gn_e = math.pi * (1 - e) / (1 + e)
        flip_e = _at(po.flip, model, po, 1.0, e)
        for gamma in np.linspace(1.02 * gn_e, 1.1 * flip_e, 4):
            for sign, tr_expr in ((1.0, po.trace), (-1.0, po.trace_other)):
                mono = _orbit(model, float(gamma), e, sign).monodromy
                worst_tr = max(worst_tr, abs(float(np.trace(mono)) - _at(tr_expr, model, po, float(gamma), e)))
                worst_det = max(worst_det, abs(float(np.linalg.det(mono)) - e * e))
                scanned += 1
    det_ok = sp.simplify(po.det - e_sym**2) == 0
    ok = det_ok and worst_tr <= 1e-6 and worst_det <= 1e-8
    out.append(
        Claim(
            id="table.period_one.multipliers",
            paper=PAPER,
            where=WHERE,
            statement="at the period-one orbits det DP = e^2 and trace DP = 1 + e^2 -+ (1 + e)^2 sqrt(Gamma^2 - "
            "Gamma_n^2) (upper sign: the orbit with the table decelerating at impact, stable until the flip)",
            verdict="confirmed-numeric" if ok else "refuted",
            evidence=f"the derived det = {po.det} and trace = {po.trace} against the monodromy matrices of "
            f"impactgen's orbit analysis at {scanned} orbits (both branches): max |trace error| = {worst_tr:.1e}, "
            f"max |det - e^2| = {worst_det:.1e}",
            derived=f"det = {po.det}; trace = {po.trace}",
            judged={
                "range": "e in {0.3, 0.5, 0.8}, Gamma at 4 points from 1.02 Gamma_1 to 1.1 Gamma_pd for each e, "
                "n = 1, both branches"
            },
            kind="formula",
        )
    )

    # 3. The first period doubling, by bisection on impactgen's multipliers.
    want = _at(po.flip, model, po, 1.0, e0)

    def smallest(gamma: float) -> float:
        mult = _orbit(model, gamma, e0).multipliers
        return float(min(m.real for m in mult)) if np.all(np.isreal(mult)) else 0.0

    lo, hi = 1.4, 1.7
    bracket = smallest(lo) > -1 > smallest(hi)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if smallest(mid) > -1 else (lo, mid)
    located = 0.5 * (lo + hi)
    ok = bracket and abs(located - want) <= 1e-7
    out.append(
        Claim(
            id="table.period_one.flip",
            paper=PAPER,
            where=WHERE,
            statement="the stable period-one orbit loses stability by period doubling at Gamma_pd = "
            "sqrt(Gamma_n^2 + (2 (1 + e^2) / (1 + e)^2)^2)",
            verdict="confirmed-numeric" if ok else "refuted",
            evidence=f"the derived flip {po.flip} = {want:.7f} at e = 0.5, n = 1; bisection on Gamma for the "
            f"multiplier -1 of impactgen's orbit analysis locates it at {located:.7f}",
            derived=str(po.flip),
            extra={"flip_e05": want, "located_e05": located},
            kind="value",
        )
    )

    # 4. Holmes' high-bounce flip, judged at its own order.
    threshold_h, det_h, flip_h = holmes_period_one()
    eh = next(iter(det_h.free_symbols))
    printed = sp.sqrt((sp.pi * (1 - eh) / (1 + eh)) ** 2 + 1)
    same = sp.simplify(flip_h - printed) == 0 and sp.simplify(threshold_h - gn_printed.subs(e_sym, eh)) == 0
    holmes = float(printed.subs(eh, e0))
    gaps = []
    for n in (1, 2, 4, 8):
        gn_n = n * math.pi * (1 - e0) / (1 + e0)
        exact_n = math.sqrt(gn_n**2 + (2 * (1 + e0 * e0) / (1 + e0) ** 2) ** 2)
        gaps.append((n, (exact_n - math.sqrt(gn_n**2 + 1)) / exact_n))
    out.append(
        Claim(
            id="holmes1982.high_bounce_flip",
            paper=PAPER,
            where="Holmes, J. Sound Vib. 84 (1982): the high-bounce map phi' = phi + v, v' = e v - gamma cos(phi + v)",
            statement="the period-one orbit of the high-bounce map period-doubles at gamma^2 = (2 n pi (1 - e))^2 + "
            "4 (1 + e)^2, i.e. Gamma = sqrt(Gamma_n^2 + 1) with gamma = 2 (1 + e) Gamma",
            verdict="confirmed-symbolic" if same else "refuted",
            evidence=f"derived from the map as printed: threshold {threshold_h}, det {det_h} (the exact map's is "
            f"e^2), flip {flip_h} (equal to the printed form: {same}); = {holmes:.5f} at e = 0.5, n = 1, where "
            f"the exact map's first period doubling is at {want:.5f} (table.period_one.flip)",
            derived=str(flip_h),
            judged={
                "order": "the high-bounce approximation neglects the table's displacement against the flight "
                "height; along the period-one family its flip agrees with the exact map's as the bounces get "
                "high (n -> infinity, where the difference falls as 1/n^2 against Gamma_n) and as e -> 1 (where "
                "2 (1 + e^2) / (1 + e)^2 -> 1): the relative difference of the two flips at e = 0.5 is "
                + ", ".join(f"{g:.2e} at n = {n}" for n, g in gaps)
                + "; at n = 1 the approximation moves the first period doubling down by "
                f"{want - holmes:.5f} in Gamma",
                "consistency": "table.period_one.flip gives the exact map's value compared here",
            },
            kind="formula",
        )
    )

    # 5. Sticking solutions through the contact mode (issue 16 §4).
    out.append(_sticking(model))
    return out


#: (Gamma, e) of the sticking claim: below and above Gamma_1 = pi (1 - e) / (1 + e), three restitutions.
STICKING_POINTS = ((1.05, 0.5), (1.5, 0.3), (1.05, 0.8))


def _sticking(model: derive.ImpactModel) -> Claim:
    """``table.sticking.superstable``: derive.contact.contact_orbit from a 5 cm release."""
    from derive.contact import NoContactCycle, contact_orbit

    p = _named(model)
    omega = p["omega"]
    period = 2 * math.pi / omega
    rows: list[str] = []
    ok = True
    for gamma, e in STICKING_POINTS:
        pv = model.parameters_with(e=e, A=gamma * p["g"] / omega**2)
        try:
            orbit = contact_orbit(model, [0.05], [0.0], t_end=4.0, p=pv)
        except NoContactCycle as exc:
            rows.append(f"Gamma = {gamma}, e = {e}: no cycle ({exc})")
            ok = False
            continue
        mu = float(np.max(np.abs(orbit.multipliers)))
        phase = orbit.liftoffs[-1] - period * math.floor(orbit.liftoffs[-1] / period)
        err = abs(gamma * math.sin(omega * phase) - 1.0)
        ok = ok and orbit.periods == 1 and mu < 1e-6 and err < 1e-9 and orbit.residual < 1e-12
        # (bounds, not the values: the differences' noise, ~1e-8, varies between machines)
        rows.append(
            f"Gamma = {gamma}, e = {e}: lift-off every {orbit.periods} period(s), max |mu| "
            f"{'< 1e-6' if mu < 1e-6 else f'= {mu:.3g}'}, |Gamma sin(omega t_lift) - 1| "
            f"{'< 1e-9' if err < 1e-9 else f'= {err:.3g}'}"
        )
    return Claim(
        id="table.sticking.superstable",
        paper=PAPER,
        where="built-in vibrating_table (issue 16 §4); Tufillaro, Abbott & Reilly, An Experimental Approach to "
        "Nonlinear Dynamics and Chaos (1992), sec. 1.4 'Sticking solutions'",
        statement="a sticking solution (impacts accumulating to rest on the table, the ball riding it until the "
        "table's acceleration falls below -g, sin(omega t) = 1 / Gamma) is eventually periodic and not invertible: "
        "a whole set of initial conditions arrives at the same sticking solution",
        verdict="confirmed-numeric" if ok else "refuted",
        evidence="impactgen's return map through the contact mode (derive.contact.contact_orbit: flights, Newton "
        "impacts, the Zeno extrapolation, the guard held to lift-off, the section a fixed delay after the lift-off, "
        "the state (y, y_dot, t)) from a release at 5 cm: " + "; ".join(rows) + ". Every multiplier of the "
        "central-difference Jacobian vanishes (DP = 0: a neighbourhood of the cycle lifts off as one motion)",
        derived="lift-off at sin(omega t) = 1 / Gamma (lambda = m (g - A omega^2 sin(omega t)) = 0); DP = 0",
        judged={
            "reading": "'not invertible' read as the return map through the contact phase being locally constant, "
            "so that its Jacobian vanishes (checked by central differences at step 1e-6, whose accuracy is about "
            "1e-8 here)",
            "range": "Gamma and e at " + ", ".join(f"({g}, {e})" for g, e in STICKING_POINTS) + ": below Gamma_1 "
            "at e = 0.5, above it at e = 0.3 (where the period-one orbit coexists), and a nearly elastic ball at "
            "e = 0.8",
        },
        kind="behaviour",
    )

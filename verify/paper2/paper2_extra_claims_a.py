"""Paper 2: further claims (Appendix F2 steps, §III decoupling and period ratio, §IV equilibrium range,
eq. (2)'s dependence on both mu, the simulation's "vertical drop").

Conventions as in :mod:`verify.paper2.wedge_maps`: right-handed edge frames with e_r along the edge away from O,
so e_n points into the wedge on the right edge and out of it on the left; V_r = v_r/cos(theta),
V_n = v_n/sin(theta); the paper's mu is the counter-clockwise rotation of the impacted edge
(= -mu_r on the right edge, +mu_l on the left).  Exact dynamics come from the model-free simulator
:mod:`verify.paper2.wedge_sim` and from :class:`derive.poincare.PoincareMap` on the ``wedge_billiard`` model.
"""

from __future__ import annotations

import dataclasses
from functools import cache
from typing import Any

import numpy as np
import sympy as sp

from verify.claims import Claim, Criterion, Direction
from verify.paper2 import wedge_sim
from verify.paper2.wedge_claims import derivation

SEED = 20261214
TH45 = np.pi / 4


def _claim(*args: str, judged: dict[str, str], extra: dict[str, Any] | None = None, **records: Any) -> Claim:
    """A Claim from (id, paper, where, statement, verdict, evidence, derived), with ``judged`` as its own
    field where :class:`verify.claims.Claim` has one (issue 13), else under ``extra['judged']``; either
    way ``as_dict()['judged']`` is the same.  ``records``: the kind and the rules' records (issue 32)."""
    names = ("id", "paper", "where", "statement", "verdict", "evidence", "derived")
    kw: dict[str, Any] = dict(zip(names, args, strict=False)) | records
    kw["extra"] = dict(extra or {})
    if "judged" in {f.name for f in dataclasses.fields(Claim)}:
        kw["judged"] = judged
    else:
        kw["extra"]["judged"] = judged
    return Claim(**kw)


def _zero(expr: sp.Expr) -> bool:
    return bool(sp.simplify(expr) == 0)


# ----------------------------------------------------------------- Appendix, F2
@cache
def _f2_steps() -> dict[str, Any]:
    """Each printed step of the Appendix's F2 derivation against the derived flight (right -> left)."""
    w = derivation()
    th, g, tau = w.theta, w.g, sp.Symbol("tau", nonnegative=True)
    st = w.state("right", w.R, w.V_r, w.V_n)
    at0 = {**st, w.mu_r: 0, w.mu_l: 0}
    q, v = w.flow.at_time(tau)
    q, v = sp.Matrix(q.xreplace(at0)), sp.Matrix(v.xreplace(at0))
    left = w.frames["left"]
    vn_t = sp.simplify(v.dot(left.e_n) / sp.sin(th))  # V_n(tau) in the target (left) frame
    vr_t = sp.simplify(v.dot(left.e_r) / sp.cos(th))
    n_t = sp.simplify(q.dot(left.e_n) / sp.sin(th))  # N(tau)
    vn0, vr0, n0 = (sp.simplify(e.xreplace({tau: 0})) for e in (vn_t, vr_t, n_t))
    out: dict[str, Any] = {}
    out["accel_n"] = sp.simplify(sp.diff(vn_t, tau))  # g
    out["accel_r"] = sp.simplify(sp.diff(vr_t, tau))  # -g
    # (17): N(t_c) = N(0) + int_0^t_c V_n = 0.
    out["eq17"] = _zero(n_t - (n0 + sp.integrate(vn_t, (tau, 0, tau))))
    tc_printed = -vn0 / g + sp.sqrt(vn0**2 - 2 * g * n0) / g
    sub = {w.R: w.R_of_E}
    out["t_c"] = _zero(w.to_alpha(tc_printed.xreplace(sub)) - w.F2["t_c"])
    out["eq17_root"] = _zero(n_t.xreplace({tau: tc_printed}))
    vn_tc = vn_t.xreplace({tau: tc_printed})
    out["eq18"] = _zero(vn_tc - (vn0 + g * tc_printed))
    out["eq19"] = _zero(vn_tc - sp.sqrt(vn0**2 - 2 * g * n0))
    out["eq20"] = _zero(vr_t.xreplace({tau: tc_printed}) - (vr0 - g * tc_printed))
    out["sum_identity"] = sp.simplify(vr0 + vn0)  # V_n - V_r (start-frame variables)
    # (21) with V_p, V_q the start-frame (right) scaled components, E the energy.
    a = w.alpha
    rhs21 = 4 * w.E - 2 / (1 + a**2) * (w.V_r**2 + a**2 * w.V_n**2)
    out["eq21"] = _zero(w.to_alpha((-2 * g * n0).xreplace(sub)) - rhs21)
    vn0_a = w.to_alpha(vn0)
    out["vn0_alpha"] = sp.factor(vn0_a)
    out["eq4_sq_from_19_21"] = _zero(sp.expand(vn0_a**2 + rhs21) - w.F2["V_n_squared"])
    out["eq4_r_from_18_20"] = _zero(w.to_alpha(vr0 + vn0) - (w.V_n - w.V_r))
    out["n0"] = sp.factor(n0)
    # Other readings of V_n(0), N(0) in the printed t_c:
    # (a) the start (right) frame: N(0) = 0, so t_c = (-V_n + |V_n|)/g = 0, the trivial root;
    out["reading_start_frame"] = sp.simplify(-w.V_n / g + sp.sqrt(w.V_n**2) / g)
    # (b) the target frame with the inward normal (V_n -> -V_n, N -> -N, dV_n/dt = -g): the printed
    # formula in these variables, -(-vn0)/g + sqrt(vn0^2 + 2 g n0)/g, is not the flight time.
    tc_b = vn0 / g + sp.sqrt(vn0**2 + 2 * g * n0) / g
    vals = {w.R: 1.0, w.V_r: 0.3, w.V_n: 1.1, g: 1.0, th: 0.6}
    out["reading_inward_target"] = (
        complex(tc_b.xreplace(vals).evalf()),
        float(tc_printed.xreplace(vals).evalf()),
    )
    return out


def appendix_F2_steps() -> Claim:
    s = _f2_steps()
    w = derivation()
    ok = all(
        s[k]
        for k in ("eq17", "t_c", "eq17_root", "eq18", "eq19", "eq20", "eq21", "eq4_sq_from_19_21", "eq4_r_from_18_20")
    ) and (s["accel_n"] == w.g and s["accel_r"] == -w.g)
    tb, tp = s["reading_inward_target"]
    evidence = (
        "Derived: the closed-form flight of the wedge_billiard model from a post-impact state (R, V_r, V_n) on the "
        "right edge, projected on the target (left) edge's frame (e_n outward there): dV_n/dt = "
        f"{s['accel_n']}, dV_r/dt = {s['accel_r']}, N(0) = {s['n0']} < 0. Under the reading 'V_n(0), V_r(0), N(0) "
        "are the initial velocity and position in the frame of the edge to be hit, with its normal pointing out of "
        "the wedge' every printed step holds symbolically: (17) is N(t_c) = 0; the printed t_c = -V_n(0)/g + "
        "sqrt(V_n(0)^2 - 2 g N(0))/g is its positive root and equals the derived F2 flight time; (18) V_n(t_c) = "
        "V_n(0) + g t_c; (19) = sqrt(V_n(0)^2 - 2 g N(0)); (20) V_r(t_c) = V_r(0) - g t_c; (21) -2 g N(0) = 4E - "
        "2/(1+alpha^2)(V_p^2 + alpha^2 V_q^2) with V_p, V_q the start-edge components (V_r[k], V_n[k]). "
        "(18)+(20) gives V_r(t_c) + V_n(t_c) = V_r(0) + V_n(0), and the unstated frame change V_r(0) + V_n(0) = "
        f"{s['sum_identity']} (start-frame variables, any alpha) turns it into eq. (4)'s second line; (19) with "
        f"(21) and V_n(0) = {s['vn0_alpha']} gives eq. (4)'s first line. "
        "Defects: (i) in the text the block (18)-(20) is printed twice — the labels '(18) (19)' sit after a first "
        "copy of the three lines, then '(19)' and '(20)' are repeated; the repeated (19) reads "
        "'sqrt(V_n(0)^2 - 2qN(0))': q for g (the same q-for-g as in the Appendix's F1 t_c = (2/q)V_n(0), eq. (10) "
        "and t[k+2] - t[k] = (2/q)|V_n[k]|, plausibly an extraction artefact); the corrected (19) is V_n(t_c) = "
        "sqrt(V_n(0)^2 - 2 g N(0)). (ii) 'Equation (4) is obtained by summing (18) and (20) while Equation (4) is "
        "obtained from (19) and (21)' cites (4) twice: the first is eq. (4)'s V_r^- line, the second its "
        "(V_n^-)^2 line. (iii) (21) mixes frames (N(0) in the target frame, V_p, V_q in the start frame), which is "
        "what the derivation needs but is not said. Readings tried for t_c: the start-edge frame (N(0) = 0, the "
        f"formula gives the trivial root {s['reading_start_frame']}): fails; the target frame with the inward "
        "normal (V_n(0), N(0) of opposite sign, dV_n/dt = -g): the printed formula then gives "
        f"{tb.real:.6g} at R = 1, V_r = 0.3, V_n = 1.1, g = 1, theta = 0.6, not the flight time {tp:.6g}: fails; "
        "the target frame with the outward normal: holds."
    )
    return _claim(
        "paper2.appendix.F2_steps",
        "paper2",
        "Appendix, flight map F2, eqs. (17)-(21)",
        "t_c = -V_n(0)/g + sqrt(V_n(0)^2 - 2gN(0))/g; V_n(t_c) = V_n(0) + g t_c (18) = sqrt(V_n(0)^2 - 2gN(0)) (19); "
        "V_r(t_c) = V_r(0) - g t_c (20); (4) from (18)+(20) and from (19) with -2gN(0) = 4E - 2/(1+alpha^2)"
        "(V_p^2 + alpha^2 V_q^2) (21)",
        "corrected" if ok else "refuted",
        evidence,
        f"V_n(0) = {s['vn0_alpha']}, N(0) = {s['n0']}",
        judged={
            "reading": "V_n(0), V_r(0), N(0) in the frame of the edge to be hit, normal pointing out of the "
            "wedge (verify.paper2.wedge_maps's left frame); V_p, V_q in the start edge's frame. Tried and failing: the start "
            "edge's frame (N(0) = 0, trivial root), the target frame with the inward normal",
            "consistency": "the map these steps produce is paper2.eq4.flight_F2 (confirmed-symbolic); the q-for-g "
            "is the same as in paper2.appendix.flight_time_F1 and paper2.eq10.phase (both corrected)",
        },
        extra={
            "steps": {
                k: bool(s[k])
                for k in ("eq17", "t_c", "eq18", "eq19", "eq20", "eq21", "eq4_sq_from_19_21", "eq4_r_from_18_20")
            },
            "duplicated": ["(19)", "(20)"],
            "mistyped": "(19): 2qN(0) for 2gN(0)",
        },
        kind="formula",
    )


# ---------------------------------------------------------------- §III decoupling
def _cartesian_from_oscillators(x1: float, x2: float, v1: float, v2: float) -> tuple[np.ndarray, np.ndarray]:
    """(x, y), (x_dot, y_dot) from the distances to the edges at theta = 45 deg:
    x1 = -h_r = -x cos + y sin, x2 = -h_l = x cos + y sin."""
    c = np.sqrt(0.5)
    p = np.array([(x2 - x1) / (2 * c), (x1 + x2) / (2 * c)])
    v = np.array([(v2 - v1) / (2 * c), (v1 + v2) / (2 * c)])
    return p, v


def _oscillators(p: np.ndarray, v: np.ndarray) -> tuple[float, float, float, float]:
    c = np.sqrt(0.5)
    return -p[0] * c + p[1] * c, p[0] * c + p[1] * c, -v[0] * c + v[1] * c, v[0] * c + v[1] * c


def _simulate(p: np.ndarray, v: np.ndarray, n: int, g: float, start: str | None) -> list[wedge_sim.Hit]:
    hits = []
    for _ in range(n):
        h = wedge_sim.step(p, v, g=g, theta=TH45, mu_r=0.0, mu_l=0.0, start=start)
        if h is None:
            break
        hits.append(h)
        p, v, start = h.p, h.v_plus, h.edge
    return hits


def _oscillator_state(w1: float, w2: float, s: float, g: float) -> tuple[np.ndarray, np.ndarray]:
    """Just after an impact on the right edge (x1 = 0, x1_dot = w1); oscillator 2 a time s after its impact."""
    a = g * np.sqrt(0.5)
    return _cartesian_from_oscillators(0.0, w2 * s - a * s * s / 2, w1, w2 - a * s)


@cache
def _decoupling() -> dict[str, Any]:
    w = derivation()
    m = w.model
    x, y, xd, yd, th, g = w.x, w.y, w.xd, w.yd, w.theta, w.g
    x1, x2, v1, v2 = sp.symbols("x_1 x_2 xdot_1 xdot_2", real=True)
    # x1 = -h_r, x2 = -h_l at mu = 0 (the distances to the edges), inverted.
    inv = {x: (x2 - x1) / (2 * sp.cos(th)), y: (x1 + x2) / (2 * sp.sin(th))}
    inv_d = {xd: (v2 - v1) / (2 * sp.cos(th)), yd: (v1 + v2) / (2 * sp.sin(th))}
    hr = m.guard("right").h.xreplace({w.mu_r: 0})
    hl = m.guard("left").h.xreplace({w.mu_l: 0})
    ok_coords = _zero(hr.xreplace(inv) + x1) and _zero(hl.xreplace(inv) + x2)
    lag = sp.expand(m.lagrangian.xreplace({**inv, **inv_d}))
    cross = sp.simplify(sp.diff(lag, v1, v2))  # coefficient of xdot_1 xdot_2
    if _zero(cross - sp.cos(2 * th) / sp.sin(2 * th) ** 2):
        cross = sp.cos(2 * th) / sp.sin(2 * th) ** 2
    lag45 = sp.expand(lag.xreplace({th: sp.pi / 4}))
    acc = [sp.simplify(sp.diff(lag45, xi) / sp.diff(lag45, vi, 2)) for xi, vi in ((x1, v1), (x2, v2))]
    decoupled = _zero(sp.diff(lag45, v1, v2)) and _zero(sp.diff(lag45, x1, v2)) and _zero(sp.diff(lag45, v1, x2))
    # The elastic reset on the right edge (mu = mu_dot = 0) in (xdot_1, xdot_2).
    from derive.impact import derive_reset

    law = derive_reset(m, "right", "moving")
    at = {w.mu_r: 0, w.mu_r_dot: 0, th: sp.pi / 4, **{k: v.xreplace({th: sp.pi / 4}) for k, v in inv.items()}}
    at.update({k: v.xreplace({th: sp.pi / 4}) for k, v in inv_d.items()})
    qp = sp.Matrix(law.qd_plus).xreplace(at)
    c = sp.sqrt(2) / 2
    v1p, v2p = sp.simplify(-qp[0] * c + qp[1] * c), sp.simplify(qp[0] * c + qp[1] * c)
    law_l = derive_reset(m, "left", "moving")
    at_l = {**{k: v for k, v in at.items() if k not in (w.mu_r, w.mu_r_dot)}, w.mu_l: 0, w.mu_l_dot: 0}
    ql = sp.Matrix(law_l.qd_plus).xreplace(at_l)
    v1l, v2l = sp.simplify(-ql[0] * c + ql[1] * c), sp.simplify(ql[0] * c + ql[1] * c)
    ok_reset = _zero(v1p + v1) and _zero(v2p - v2) and _zero(v1l - v1) and _zero(v2l + v2)
    # Return time of a bouncing ball with acceleration a = g sqrt(2)/2 and impact speed v.
    vv = sp.Symbol("v", positive=True)
    a = -acc[0]
    t_ret = sp.simplify(2 * vv / a)
    ok_T = _zero(t_ret - 2 * sp.sqrt(2) * vv / g)
    # In the scaled V = v / sin(45 deg) = sqrt(2) v: t_ret = 2 V / g, the printed discrete map, and the
    # derived same-edge flight time F1 (any theta) 2 V_n / g.
    ok_scaled = _zero(t_ret.xreplace({vv: w.V_n / sp.sqrt(2)}) - 2 * w.V_n / g) and _zero(w.F1["t_c"] - 2 * w.V_n / g)
    # Numerics: the exact billiard at 45 deg, random states, 60 impacts each.
    rng = np.random.default_rng(SEED)
    gg = 9.81
    worst_v, worst_t, n_checked = 0.0, 0.0, 0
    for _ in range(20):
        w1, w2, s = rng.uniform(0.5, 3.0), rng.uniform(0.5, 3.0), rng.uniform(0.05, 0.95)
        t2 = 2 * np.sqrt(2) * w2 / gg
        p, v = _oscillator_state(w1, w2, s * t2, gg)
        hits = _simulate(p, v, 60, gg, "right")
        times: dict[str, list[float]] = {"right": [0.0], "left": []}
        t = 0.0
        for h in hits:
            t += h.t
            times[h.edge].append(t)
            o = _oscillators(h.p, h.v_plus)
            speed = abs(o[2]) if h.edge == "right" else abs(o[3])
            worst_v = max(worst_v, abs(speed - (w1 if h.edge == "right" else w2)) / (w1 + w2))
            n_checked += 1
        for edge, ww in (("right", w1), ("left", w2)):
            d = np.diff(times[edge])
            if d.size:
                worst_t = max(worst_t, float(np.max(np.abs(d - 2 * np.sqrt(2) * ww / gg))))
    return {
        "coords": ok_coords,
        "cross": cross,
        # its zeros over the wedge angles the paper considers (0 < theta < 90 deg), in degrees
        "cross_zeros": sorted(
            float(z * 180 / sp.pi)
            for z in sp.solveset(sp.numer(sp.together(cross)), th, sp.Interval.open(0, sp.pi / 2))
        ),
        "decoupled": decoupled,
        "acc": acc,
        "reset": ok_reset,
        "T": ok_T,
        "scaled": ok_scaled,
        "worst_speed": float(worst_v),
        "worst_period": worst_t,
        "n_impacts": n_checked,
    }


def sec3_decoupling() -> Claim:
    d = _decoupling()
    w = derivation()
    acc_ok = all(_zero(a + sp.sqrt(2) / 2 * w.g) for a in d["acc"])
    ok = (
        d["coords"]
        and d["decoupled"]
        and acc_ok
        and d["reset"]
        and d["T"]
        and d["scaled"]
        and d["worst_speed"] < 1e-9
        and d["worst_period"] < 1e-9
    )
    evidence = (
        "With x_1 = -h_r, x_2 = -h_l (the distances to the two edges at mu = 0), the model's Lagrangian has the "
        f"velocity cross term coefficient {d['cross']}, whose zeros in 0 < theta < 90 deg are theta = "
        f"{', '.join(f'{z:g}' for z in d['cross_zeros'])} deg (solveset; at every other angle the two "
        "motions are coupled through the kinetic energy). At theta = 45 deg L = sum_i (xdot_i^2/2 - g x_i/sqrt(2)), so "
        f"xddot_i = {d['acc'][0]} (the printed -sqrt(2)/2 g); the derived elastic reset on the right edge gives "
        "xdot_1^+ = -xdot_1^-, xdot_2^+ = xdot_2^- (on the left edge xdot_2^+ = -xdot_2^-, xdot_1 unchanged). Each x_i is a bouncing ball with "
        "return time 2 v/(g sqrt(2)/2) = 2 sqrt(2) v/g (symbolic), which is the printed T_i with v_n^i = |xdot_i| the "
        "unscaled normal impact speed; in the scaled V_i = v/sin(45 deg) = sqrt(2) v it is the printed discrete map "
        "t[k_i+1] = t[k_i] + (2/g) V_i[k_i], the same as the derived same-edge flight time t_c = 2 V_n/g. Exact "
        f"billiard (verify.paper2.wedge_sim, theta = 45 deg, g = 9.81, 20 seeded states, {d['n_impacts']} impacts): the "
        f"impact speed on each edge is constant to {d['worst_speed']:.1e} (relative) and the times between impacts "
        f"on the same edge equal 2 sqrt(2)|xdot_i|/g to {d['worst_period']:.1e} s. Correction: the printed impact "
        "law 'x_i(t) = 0 => x_i^+(t) = -x_i^-(t)' is vacuous for positions (x_i = 0 on both sides); it must read "
        "xdot_i^+ = -xdot_i^- (a dropped dot). Reading of T_i: v_n^i (printed |Xdot_i|) is the unscaled normal "
        "speed; read as the scaled V_n it would be sqrt(2) too large."
    )
    return _claim(
        "paper2.sec3.decoupling",
        "paper2",
        "§III",
        "for theta = 45 deg the motion decouples in the wedge frame: xddot_i = -(sqrt(2)/2) g, x_i = 0 => "
        "x_i^+ = -x_i^-; V_i[k_i+1] = V_i[k_i], t[k_i+1] = t[k_i] + (2/g) V_i[k_i]; period T_i = 2 sqrt(2) v_n^i/g",
        "corrected" if ok else "refuted",
        evidence,
        "L = xdot_1^2/2 + xdot_2^2/2 - sqrt(2) g (x_1 + x_2)/2 at theta = pi/4",
        judged={
            "reading": "x_i = distance to edge i (e_i its inward normal); v_n^i = |xdot_i| unscaled; V_i the "
            "scaled V_n = sqrt(2)|xdot_i|; impact law with xdot (dot lost in print). Tried: v_n^i as the scaled "
            "V_n (T_i too large by sqrt(2)): fails",
            "consistency": "t[k_i+1] - t[k_i] = (2/g)V_i is the same-edge flight time of paper2.eq4.flight_F1 and "
            "paper2.appendix.flight_time_F1 (2V_n/g, q read as g)",
        },
        extra={
            "cross_term": str(d["cross"]),
            "worst_period_error": d["worst_period"],
            "worst_speed_error": d["worst_speed"],
        },
        kind="formula",
    )


# --------------------------------------------------------------- §III period ratio
def _return_error(w1: float, w2: float, s_frac: float, n: int, g: float = 9.81) -> tuple[float, list[str]]:
    """Distance of the state after n impacts from the initial post-impact state (right edge)."""
    t2 = 2 * np.sqrt(2) * w2 / g
    p0, v0 = _oscillator_state(w1, w2, s_frac * t2, g)
    hits = _simulate(p0, v0, n, g, "right")
    if len(hits) < n:
        return float("inf"), [h.edge for h in hits]
    h = hits[-1]
    err = float(np.linalg.norm(np.concatenate([h.p - p0, h.v_plus - v0]))) / (1 + float(np.linalg.norm(v0)))
    return err, [h.edge[0].upper() for h in hits]


@cache
def _period_ratio() -> dict[str, Any]:
    rng = np.random.default_rng(SEED + 1)
    out: dict[str, Any] = {"sufficient": {}, "counter": {}}
    # Sufficient: T_1 = q T_2 (w1 = q w2) returns after q + 1 impacts, for random phases.
    for q in (1, 2, 3):
        errs = []
        for _ in range(5):
            w2 = rng.uniform(1.0, 2.0)
            errs.append(_return_error(q * w2, w2, rng.uniform(0.05, 0.95), q + 1)[0])
        out["sufficient"][q] = max(errs)
    # Necessary? T_1 : T_2 = m : n returns after m + n impacts... with n impacts on edge 1 and m on edge 2
    # (time lcm = n T_1 = m T_2).
    for m_, n_ in ((1, 2), (2, 3), (3, 2), (3, 5), (4, 7)):
        w2 = 1.3
        w1 = w2 * m_ / n_
        err, seq = _return_error(w1, w2, 0.37, m_ + n_)
        # no earlier return
        early = min(_return_error(w1, w2, 0.37, k)[0] for k in range(1, m_ + n_))
        out["counter"][(m_, n_)] = (err, "".join(seq), early)
    # Irrational ratio: never returns (closest approach over 400 impacts).
    w2 = 1.3
    w1 = w2 / np.sqrt(2)
    t2 = 2 * np.sqrt(2) * w2 / 9.81
    p0, v0 = _oscillator_state(w1, w2, 0.37 * t2, 9.81)
    hits = _simulate(p0, v0, 400, 9.81, "right")
    closest = min(
        float(np.linalg.norm(np.concatenate([h.p - p0, h.v_plus - v0]))) for h in hits if h.edge == "right"
    ) / (1 + float(np.linalg.norm(v0)))
    out["irrational_closest"] = closest
    out["irrational_impacts"] = len(hits)
    return out


def sec3_period_ratio() -> Claim:
    r = _period_ratio()
    suff_ok = all(e < 1e-9 for e in r["sufficient"].values())
    cx = r["counter"]
    counter_ok = all(e < 1e-9 and early > 1e-3 for e, _, early in cx.values())
    e23, seq23, early23 = cx[(2, 3)]
    e12, seq12, _ = cx[(1, 2)]
    ok_refute = suff_ok and counter_ok and r["irrational_closest"] > 1e-4
    deciding = "a motion of the square billiard is periodic iff T_1/T_2 is rational (n T_1 = m T_2, m, n in N)"
    proof = (
        "the two decoupled oscillators (paper2.sec3.decoupling) have minimal periods T_1 and T_2, so the "
        "state returns at a time t > 0 iff t = n T_1 = m T_2 for integers m, n >= 1, i.e. iff T_1/T_2 = m/n is "
        "rational; then it returns after n + m impacts"
    )
    evidence = (
        "Exact square billiard (verify.paper2.wedge_sim, theta = 45 deg, g = 9.81), oscillators set up from impact speeds "
        "w_i (T_i = 2 sqrt(2) w_i/g) and a phase. Sufficient: with T_1 = q T_2 the state returns after q + 1 "
        "impacts for every sampled phase (worst relative return error "
        + ", ".join(f"q = {q}: {e:.1e}" for q, e in r["sufficient"].items())
        + "). Not necessary: every rational ratio gives a periodic orbit — T_1 : T_2 = 2 : 3 returns after 5 impacts "
        f"(edge sequence {seq23}, error {e23:.1e}, no earlier return: min error {early23:.2g}); likewise "
        + ", ".join(f"{m}:{n} ({s}, {e:.1e})" for (m, n), (e, s, _) in cx.items() if (m, n) != (2, 3))
        + ". Literally (T_1 the first edge's period, q in N) the smallest counterexample is T_1 : T_2 = 1 : 2 "
        f"(sequence {seq12}, error {e12:.1e}); reading the condition up to relabelling the edges (T_1 = q T_2 or "
        "T_2 = q T_1), it is 2 : 3. Complete condition: the orbit is periodic iff T_1/T_2 is rational (the two "
        "1-DOF motions have minimal periods T_1, T_2, so a common period exists iff n T_1 = m T_2 for integers m, n), "
        "with n impacts on edge 1 and m on edge 2 per period; with T_1/T_2 = 1/sqrt(2) the closest return over "
        f"{r['irrational_impacts']} impacts is {r['irrational_closest']:.2g} (quasi-periodic). The paper's q = 1 case "
        "(equal periods, alternating impacts) is a special case of the rational family and is correct as used. "
        "Judged as a criterion (X = T_1 = q T_2 with q in N, Y = periodic) in both directions: X without Y: no "
        "counterexample (q = 1, 2, 3 return); Y without X: T_1 : T_2 = 2 : 3 (counterexample). So the stated "
        f"criterion does not decide; corrected criterion: {deciding}. Proof: {proof}"
    )
    return _claim(
        "paper2.sec3.period_ratio",
        "paper2",
        "§III",
        "the periodic orbits of the square wedge billiard satisfy T_1 = q T_2, q in N",
        "corrected" if ok_refute else "confirmed-numeric",
        evidence,
        "periodic <=> n T_1 = m T_2 with m, n in N (T_1/T_2 rational)",
        judged={
            "direction": "as stated (periodic => T_1 = q T_2, q in N, i.e. necessary): false, counterexample "
            "T_1 : T_2 = 1 : 2 literally, 2 : 3 with the edges relabelled (5 impacts); converse (T_1 = q T_2 => "
            "periodic, sufficient): true; complete condition: T_1/T_2 rational",
            "reading": "T_i the period of oscillator i (edge i); tried: literal, edges relabelled (T_2 = q T_1), "
            "both fail; the corrected term: q in Q (T_1/T_2 = m/n rational) for q in N, the criterion that decides "
            "(verify/rules.py rule 9), not a typo of the printed N",
            "consistency": "the q = 1 orbits used later (paper2.sec3.period_two_family) are unaffected",
        },
        extra={
            "sufficient_worst": max(r["sufficient"].values()),
            "counterexample_2_3": {"return_error": e23, "sequence": seq23, "earliest_other_return": early23},
            "irrational_closest": r["irrational_closest"],
        },
        kind="criterion",
        criterion=Criterion(
            condition="T_1 = q T_2 with q in N",
            consequence="the motion of the square billiard is periodic",
            x_without_y=Direction(
                "exact square billiard (verify.paper2.wedge_sim), T_1 = q T_2, q = 1, 2, 3, 5 random phases each",
                not suff_ok,
                "every case returns after q + 1 impacts (worst error "
                + ", ".join(f"q = {q}: {e:.1e}" for q, e in r["sufficient"].items())
                + ")",
            ),
            y_without_x=Direction(
                "exact square billiard, T_1 : T_2 = 2 : 3",
                e23 < 1e-9 and early23 > 1e-3,
                f"periodic after 5 impacts ({seq23}, error {e23:.1e}), T_1 not an integer multiple of T_2",
            ),
            deciding=deciding,
            proof=proof,
        ),
    )


# ----------------------------------------------------------- §IV equilibrium range
@cache
def _equilibrium_range() -> dict[str, Any]:
    w = derivation()
    g, phi, vbar = w.g, sp.Symbol("phi", real=True), sp.Symbol("V_bar", positive=True)
    r45 = w.R_of_E.xreplace({w.theta: sp.pi / 4})
    # Period-two orbit: E = V_bar^2/2, |V_n| = V_bar, V_r[k] = |V_n[k-1]| - g phi[k] (eq. 10 with g).
    r_phi = sp.factor(sp.simplify(r45.xreplace({w.E: vbar**2 / 2, w.V_n: vbar, w.V_r: vbar - g * phi})))
    roots = sp.solve(r_phi, phi)
    sol = sp.solve_univariate_inequality(
        (r_phi > 0).xreplace({g: 1, vbar: 1}), phi, relational=False
    )  # at g = V_bar = 1
    # Numerics: the exact billiard at phi_bar / T in (0, 1) and the ends.
    gg, vb = 9.81, np.sqrt(11.0)
    period = 2 * vb / gg
    rows = []
    c = np.sqrt(0.5)
    e_r, e_n = np.array([c, c]), np.array([-c, c])
    for frac in (0.01, 0.25, 0.5, 0.75, 0.99):
        ph = frac * period
        vr = vb - gg * ph
        big_r = float(r_phi.xreplace({g: gg, vbar: vb, phi: ph}))
        p = big_r * c * e_r
        v = vr * c * e_r + vb * c * e_n
        hits = _simulate(p, v, 4, gg, "right")
        times = [h.t for h in hits]
        err = float(np.linalg.norm(np.concatenate([hits[1].p - p, hits[1].v_plus - v])))
        rows.append((frac, big_r, times[0] / period, times[1] / period, err, "".join(h.edge[0].upper() for h in hits)))
    return {"R_phi": r_phi, "roots": roots, "interval_unit": sol, "rows": rows}


def sec4_equilibrium_range() -> Claim:
    d = _equilibrium_range()
    w = derivation()
    vbar = sp.Symbol("V_bar", positive=True)
    ok_sym = set(d["roots"]) == {0, 2 * vbar / w.g} and d["interval_unit"] == sp.Interval.open(0, 2)
    ok_num = all(
        abs(t0 - (1 - f)) < 1e-9 and abs(t1 - f) < 1e-9 and err < 1e-9 and seq == "LRLR"
        for f, _, t0, t1, err, seq in d["rows"]
    )
    rows = "; ".join(
        f"phi_bar/T = {f:g}: R = {r:.4g} m, flights {t0:.4f} T, {t1:.4f} T, return error {err:.1e}"
        for f, r, t0, t1, err, _ in d["rows"]
    )
    evidence = (
        "phi[k] = t[k] - t[k-1] is the flight time from the other edge; by the (corrected) eq. (10) V_r[k] = "
        "|V_n[k-1]| - g phi[k]. On a period-two orbit (E = V_bar^2/2, |V_n| = V_bar, alpha = 1) the energy equation (1) "
        f"then places the impact point at R = {d['R_phi']} (derived from verify.paper2.wedge_maps's R(E, V_r, V_n)), which is "
        f"zero at phi = {sorted(d['roots'], key=str)} and positive exactly on 0 < phi < 2 V_bar/g. So the range is "
        "necessary and sufficient: inside it the orbit impacts both edges strictly above the vertex; at either end "
        "R = 0 (the ball hits the vertex, both edges at once, and the map is undefined); outside, R < 0 (no impact "
        "point on the edge). 2 V_bar/g is the period T of each oscillator (§III), and the two flights of the orbit "
        "are phi_bar and T - phi_bar. Exact billiard (theta = 45 deg, g = 9.81, V_bar = sqrt(11), started on the "
        f"right edge at the orbit state): {rows}; every case alternates L, R and returns after 2 impacts. The fixed "
        "points of model (12) exist for every phi_bar; the bound comes from the geometry, not from (12)."
    )
    return _claim(
        "paper2.sec4.equilibrium_range",
        "paper2",
        "§IV, below eq. (12)",
        "the equilibrium |V_n| = V_bar > 0, 0 < phi_bar < 2 V_bar/g",
        "confirmed-symbolic" if ok_sym and ok_num else "refuted",
        evidence,
        f"R(phi) = {d['R_phi']}",
        judged={
            "direction": "necessary and sufficient: R > 0 iff 0 < phi_bar < 2 V_bar/g; both ends give R = 0",
            "reading": "phi[k] = t[k] - t[k-1] the flight time onto edge k; eq. (10) with g for q",
            "consistency": "uses paper2.eq10.phase (corrected, g for q) on the orbits of "
            "paper2.sec3.period_two_family; in V_r terms the range is |V_r_bar| < V_bar (R > 0), so the closed "
            "range -sqrt(2E) <= V_r_bar <= sqrt(2E) of §V includes the two vertex (R = 0) end points",
        },
        extra={
            "R_of_phi": str(d["R_phi"]),
        },
        kind="criterion",
        criterion=Criterion(
            condition="0 < phi_bar < 2 V_bar/g",
            consequence="the period-two equilibrium exists (both impacts on the edges, R > 0)",
            x_without_y=Direction(
                "the exact square billiard at phi_bar/T in " + str([f for f, *_ in d["rows"]]),
                not ok_num,
                "every case alternates L, R and returns after 2 impacts" if ok_num else "a case fails to return",
            ),
            y_without_x=Direction(
                "R(phi) of verify.paper2.wedge_maps on the period-two orbits, phi outside (0, 2 V_bar/g)",
                not ok_sym,
                f"R = {d['R_phi']} <= 0 there (zero at phi = {sorted(d['roots'], key=str)}): no impact point on the "
                "edge, no orbit",
            ),
        ),
    )


# ---------------------------------------------------------- eq. (2): both mu
def _edge_frame(edge: str, mu_model: float, th: float) -> tuple[np.ndarray, np.ndarray]:
    a = th + mu_model
    if edge == "right":
        return np.array([np.sin(a), np.cos(a)]), np.array([-np.cos(a), np.sin(a)])
    return np.array([-np.sin(a), np.cos(a)]), np.array([-np.cos(a), -np.sin(a)])


def _paper_flight(
    x: tuple[float, float, float], mu_prev: float, mu: float, target: str, g: float, th: float
) -> np.ndarray | None:
    """(V_r^-, V_n^-, E^-) at the next impact, from (V_r, V_n, E) on the right edge rotated by the paper's
    mu_prev (mu_r = -mu_prev), with the target edge at the paper's mu (right: mu_r = -mu, left: mu_l = mu);
    components in the rotated target edge's frame, scaled by the nominal theta."""
    vr, vn, en = x
    e_r, e_n = _edge_frame("right", -mu_prev, th)
    v = vr * np.cos(th) * e_r + vn * np.sin(th) * e_n
    r = (en - 0.5 * float(v @ v)) / (g * e_r[1])
    p = r * e_r
    mu_r = -mu if target == "right" else -mu_prev
    mu_l = mu if target == "left" else 0.0
    hit = wedge_sim.fly(p, v, g=g, theta=th, mu_r=mu_r, mu_l=mu_l, start=None if target == "right" else "right")
    if hit is None or hit[0] != target:
        return None
    _, _, ph, vm = hit
    t_r, t_n = _edge_frame(target, mu_r if target == "right" else mu_l, th)
    return np.array([vm @ t_r / np.cos(th), vm @ t_n / np.sin(th), 0.5 * float(vm @ vm) + g * ph[1]])


@cache
def _both_mu() -> dict[str, Any]:
    rng = np.random.default_rng(SEED + 2)
    g, th, h = 1.0, TH45, 1e-6
    res: dict[str, Any] = {}
    for target in ("right", "left"):
        d_prev: list[float] = []
        d_cur: list[float] = []
        d_e: list[float] = []
        while len(d_prev) < 25:
            vr, vn = rng.normal(), abs(rng.normal()) + 0.3
            big_r = rng.uniform(0.3, 2.0)
            en = 0.5 * (vr**2 * np.cos(th) ** 2 + vn**2 * np.sin(th) ** 2) + g * big_r * np.cos(th) ** 2
            mp, mc = rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05)
            x = (vr, vn, en)
            fs = [
                _paper_flight(x, mp + h, mc, target, g, th),
                _paper_flight(x, mp - h, mc, target, g, th),
                _paper_flight(x, mp, mc + h, target, g, th),
                _paper_flight(x, mp, mc - h, target, g, th),
            ]
            if any(f is None for f in fs):
                continue
            f0, f1, f2, f3 = (np.asarray(f) for f in fs)
            dp, dc = (f0 - f1) / (2 * h), (f2 - f3) / (2 * h)
            d_prev.append(float(np.linalg.norm(dp[:2])))
            d_cur.append(float(np.linalg.norm(dc[:2])))
            d_e.append(max(abs(dp[2]), abs(dc[2])))
        res[target] = {
            "prev_median": float(np.median(d_prev)),
            "prev_min": float(np.min(d_prev)),
            "cur_median": float(np.median(d_cur)),
            "cur_min": float(np.min(d_cur)),
            "E_max": float(np.max(d_e)),
        }
    # The derived controlled Poincaré map (derive.poincare.PoincareMap) on wedge_billiard, one impact on the
    # right edge: Jacobians with respect to u_prev (the section) and u (the current controls), against
    # central differences of the independent simulator (flight only, Cartesian).
    from derive.loader import load_builtin
    from derive.poincare import PoincareMap

    model = load_builtin("wedge_billiard")
    pm = PoincareMap(model, ["right"])
    pv = np.array([g, th])
    jp: list[float] = []
    jc: list[float] = []
    fd_err = 0.0
    tries = 0
    while len(jp) < 10 and tries < 200:
        tries += 1
        yy, xd, yd = rng.uniform(0.5, 1.5), rng.normal() * 0.3, rng.uniform(0.8, 1.5)
        up, u = np.array([rng.uniform(-0.05, 0.05), 0.0]), np.array([rng.uniform(-0.05, 0.05), 0.0])
        xs = np.array([yy, xd, yd])
        r = pm(xs, up, [(u, np.zeros(2))], jacobian=True)
        if r.status != 0 or r.jac_u_prev is None or r.jac_controls is None:
            continue
        jp.append(float(np.linalg.norm(r.jac_u_prev[:, 0])))
        jc.append(float(np.linalg.norm(r.jac_controls[0][:, 0])))
        z = pm.lift(xs, up, pv)
        fl = pm.flight(z[:2], z[2:], u, pv, start_guard="right", jacobian=True)
        if fl.jac_u is None:
            continue

        def sim(mr: float, z: np.ndarray = z) -> np.ndarray:
            hh = wedge_sim.fly(z[:2], z[2:], g=g, theta=th, mu_r=mr, mu_l=0.0, start=None)
            assert hh is not None
            return np.concatenate([hh[2], hh[3]])

        fd = (sim(u[0] + h) - sim(u[0] - h)) / (2 * h)
        fd_err = max(fd_err, float(np.max(np.abs(fd - fl.jac_u[:, 0]))))
    res["poincare"] = {
        "u_prev_median": float(np.median(jp)),
        "u_prev_min": float(np.min(jp)),
        "u_median": float(np.median(jc)),
        "u_min": float(np.min(jc)),
        "n": len(jp),
        "flight_fd_err": fd_err,
    }
    return res


def eq2_flight_depends_on_both_mu() -> Claim:
    d = _both_mu()
    pc = d["poincare"]
    ok = (
        all(d[t]["prev_min"] > 1e-3 and d[t]["cur_min"] > 1e-3 and d[t]["E_max"] < 1e-6 for t in ("right", "left"))
        and pc["u_prev_min"] > 1e-3
        and pc["u_min"] > 1e-3
        and pc["flight_fd_err"] < 1e-5
    )

    def fmt(t: str) -> str:
        x = d[t]
        return (
            f"|d(V_r^-, V_n^-)/d mu[k-1]| median {x['prev_median']:.3g} (min {x['prev_min']:.3g}), "
            f"|d/d mu[k]| median {x['cur_median']:.3g} (min {x['cur_min']:.3g}), |dE^-/d mu| <= {x['E_max']:.1e}"
        )

    evidence = (
        "Exact flight (verify.paper2.wedge_sim, theta = 45 deg, g = 1) from a post-impact paper state x[k-1] = (V_r, V_n, E) "
        "on the right edge rotated by mu[k-1] to the edge rotated by mu[k], components in the rotated target "
        "edge's frame; central differences (h = 1e-6) at 25 seeded generic states with |mu| <= 0.05 each. Same edge "
        f"(F1): {fmt('right')}. Other edge (F2): {fmt('left')}. So both dependences are genuine and first order "
        "(O(1) at |mu| <= 0.05, so nonzero at mu = 0 by continuity), while E^- = E[k-1] depends on neither. Sense: mu[k-1] enters because x[k-1] holds "
        "velocities in the edge frame and the energy, not the position — the impact point R and its height lie on "
        "the edge rotated by mu[k-1]; mu[k] enters because the flight ends where the parabola meets the edge at its "
        "angle at impact k (and the pre-impact components are taken in that rotated frame). In the derived "
        "controlled Poincaré map (derive.poincare.PoincareMap(wedge_billiard, ['right']), Cartesian section "
        f"(y, x_dot, y_dot)), over {pc['n']} generic states: |d x[k]/d u_prev(mu_r)| median {pc['u_prev_median']:.3g} "
        f"(min {pc['u_prev_min']:.3g}) — u_prev places the section point on the guard — and |d x[k]/d u(mu_r)| "
        f"median {pc['u_median']:.3g} (min {pc['u_min']:.3g}); its flight Jacobian in u agrees with central "
        f"differences of the independent simulator to {pc['flight_fd_err']:.1e}. Order: the paper's own simplified "
        "model (Fig. 2 right) keeps F1, F2 independent of mu, i.e. it drops these O(mu) terms (the derivatives are "
        "O(1) at mu = 0, the same order as the deflection effect it retains in (7)); eq. (2) is the exact model's "
        "statement and holds there."
    )
    return _claim(
        "paper2.eq2.flight_depends_on_both_mu",
        "paper2",
        "eq. (2)",
        "x^-(t[k]) = F_1(x[k-1], mu[k-1], mu[k]): the flight map depends on both mu[k-1] and mu[k]",
        "confirmed-numeric" if ok else "refuted",
        evidence,
        "",
        judged={
            "reading": "x = (V_r, V_n, E) in the frame of the impacted (rotated) edge; mu[k-1] the start edge's "
            "angle at impact k-1, mu[k] the target edge's at impact k; the exact (not the small-angle) model",
            "order": "both partial derivatives are nonzero at mu = 0 (first order); the simplified model of "
            "§II drops them",
            "typical": "medians beside minima in the evidence (25 states per edge case, 10 for the Poincaré map)",
            "consistency": "the dropped O(mu) flight terms are the approximation judged by "
            "paper2.sec2.small_angle_model and paper2.eq7.small_angle_impact",
        },
        extra={
            "derivatives": {t: d[t] for t in ("right", "left")},
            "poincare": pc,
        },
        kind="formula",
    )


# ---------------------------------------------------------- simulation: vertical drop
@cache
def _vertical_drop() -> dict[str, Any]:
    w = derivation()
    s = sp.Symbol("s", positive=True)
    down = sp.Matrix([0, -s])
    pre = {e: w.scaled_velocity(e, down) for e in ("right", "left")}
    pre = {e: tuple(sp.simplify(c) for c in v) for e, v in pre.items()}
    # Converse: the post-impact state (V_r, V_n) = (-c, +-c) comes from a vertical pre-impact velocity.
    c = sp.Symbol("c", positive=True)
    th = w.theta
    f = w.frames["right"]
    v_pre = sp.simplify(-c * sp.cos(th) * f.e_r - c * sp.sin(th) * f.e_n)  # (V_r^-, V_n^-) = (-c, -c)
    rows = []
    vn0, vbar, vrbar = 3.25, np.sqrt(11.0), -1.7
    e0 = vbar**2 / 2
    for gg in (9.81, 9.8, 10.0, 1.0):
        big_r = (2 * e0 - vn0**2) / gg  # alpha = 1: E = ((V_r^2 + V_n^2)/2 + g R)/2
        r_bar = (2 * e0 - 0.5 * (vrbar**2 + vbar**2)) / gg
        height = vn0**2 / (2 * gg)  # |v| = 3.25 at alpha = 1: v_r^2 + v_n^2 = (V_r^2 + V_n^2)/2
        px = big_r * np.cos(TH45) * np.sin(TH45)
        py = big_r * np.cos(TH45) ** 2
        top = py + height
        # Released from rest at (px, top): does the fall hit the right edge at the impact point first?
        hit = wedge_sim.fly(np.array([px, top]), np.array([0.0, 0.0]), g=gg, theta=TH45, mu_r=0.0, mu_l=0.0, start=None)
        ok_fall = hit is not None and hit[0] == "right" and np.allclose(hit[2], [px, py], atol=1e-9)
        vm = hit[3] if hit is not None else np.zeros(2)
        post = wedge_sim.reflect(hit[2], vm, wedge_sim.normals(TH45, 0.0, 0.0)["right"], 0.0) if hit else vm
        e_r, e_n = _edge_frame("right", 0.0, TH45)
        vr_post, vn_post = post @ e_r / np.cos(TH45), post @ e_n / np.sin(TH45)
        rows.append(
            {
                "g": gg,
                "R0": big_r,
                "R_bar": r_bar,
                "drop_height": height,
                "release": (px, top),
                "fall_ok": bool(ok_fall),
                "V_post": (float(vr_post), float(vn_post)),
            }
        )
    # With the edge deflected by mu[0] at the first impact (small-angle model, nominal frame, mu_dot = 0):
    # V^- = J(mu) V^+, whose direction is the vertical turned by 2 mu.
    devs = {}
    for mu in (0.0, 0.01, 0.05, 0.1):
        cm, sm = np.cos(2 * mu), np.sin(2 * mu)
        vminus = np.array([[cm, sm], [sm, -cm]]) @ np.array([-vn0, vn0])
        # alpha = 1: (V_r, V_n) are the Cartesian components in (e_r, e_n) times sqrt(2).
        vcart = (vminus[0] * e_r + vminus[1] * e_n) / np.sqrt(2)
        devs[mu] = float(np.degrees(np.arctan2(abs(vcart[0]), -vcart[1])))
    return {"pre": pre, "converse": v_pre, "rows": rows, "deviation_deg": devs}


def sim_vertical_drop() -> Claim:
    d = _vertical_drop()
    s = sp.Symbol("s", positive=True)
    ok_sym = d["pre"]["right"] == (-s, -s) and d["pre"]["left"] == (-s, s) and d["converse"][0] == 0
    ok_rows = all(
        r["fall_ok"] and r["R0"] > 0 and abs(r["V_post"][0] + 3.25) < 1e-9 and abs(r["V_post"][1] - 3.25) < 1e-9
        for r in d["rows"]
    )
    r981 = d["rows"][0]
    rng_txt = "; ".join(
        f"g = {r['g']:g}: R[0] = {r['R0']:.4g} m (orbit R_bar = {r['R_bar']:.3g}), dropped from rest "
        f"{r['drop_height']:.3g} m above it at x = {r['release'][0]:.3g}"
        for r in d["rows"]
    )
    devs = ", ".join(f"mu[0] = {m:g}: {v:.3g} deg" for m, v in d["deviation_deg"].items())
    evidence = (
        "Symbolic, any theta: a vertical pre-impact velocity (0, -s) has (V_r^-, V_n^-) = "
        f"{d['pre']['right']} on the right edge and {d['pre']['left']} on the left, so after the elastic impact (5) "
        "V_r = -s = -|V_n|; conversely (V_r^-, V_n^-) = (-c, -c) is the Cartesian velocity "
        f"{list(d['converse'])}. So V_r[0] = -|V_n[0]| holds exactly — not roughly — for a ball arriving vertically "
        "at an edge at rest in its nominal position (mu[0] = 0), whatever theta and g. Unstated parameters, judged "
        "over plausible ranges: E[0] must be the orbit's E = V_bar^2/2 = 5.5 m^2/s^2 (law (15) uses mu only and "
        f"preserves E, and Fig. 4 converges); g in {{9.81, 9.8, 10}} m/s^2 (and 1 for dimensionless runs): {rng_txt}. "
        "In each case a ball released from rest at that point falls inside the wedge onto the right edge at R[0] "
        "(exact simulator) and leaves with (V_r, V_n) = (-3.25, 3.25) to 1e-9. The quantitative content of 'roughly': "
        "the first impact point is close to the vertex (R[0] = 0.0446 m for g = 9.81, a tenth of the orbit's "
        f"R_bar = {r981['R_bar']:.3g} m), and if the first impact were on the actuated edge deflected by mu[0] "
        f"(small-angle model), the incoming direction would be 2|mu[0]| off vertical: {devs}. 'Roughly vertical' "
        "therefore means exactly vertical at mu[0] = 0 and within 2|mu[0]| otherwise."
    )
    return _claim(
        "paper2.sim.vertical_drop",
        "paper2",
        "simulation results (Fig. 4)",
        "the initial condition V_r[0] = -|V_n[0]| = -3.25 m/s roughly corresponds to an initial vertical drop of the ball",
        "confirmed-symbolic" if ok_sym and ok_rows else "refuted",
        evidence,
        "(V_r^-, V_n^-) of (0, -s) = (-s, -s) (right edge, any theta)",
        judged={
            "reading": "x[0] post-impact (paper's convention); the drop is the incoming velocity at impact 0; "
            "mu[0] = 0 before the control acts",
            "range": "g in {9.81, 9.8, 10, 1}; E[0] = 5.5 (the orbit's energy); mu[0] in [0, 0.1] rad",
            "consistency": "same initial condition and energy as paper2.fig4.simulation",
        },
        extra={
            "R0_g981": float(r981["R0"]),
            "drop_height_g981": r981["drop_height"],
            "deviation_deg": {str(k): v for k, v in d["deviation_deg"].items()},
        },
        kind="formula",
    )


def claims() -> list[Claim]:
    """The claims of this module, in order."""
    return [
        appendix_F2_steps(),
        sec3_decoupling(),
        sec3_period_ratio(),
        sec4_equilibrium_range(),
        eq2_flight_depends_on_both_mu(),
        sim_vertical_drop(),
    ]

"""Paper 2's equations checked against the derivation (verify.paper2.wedge_maps) and the exact simulator.

Each function returns a :class:`verify.claims.Claim`; :func:`claims` returns
them all.  Symbolic checks compare the derived expression with the printed one
by ``sympy.simplify`` of the difference; numeric checks run the independent
simulator :mod:`verify.paper2.wedge_sim` at seeded random states.

Conventions (see verify/paper2/wedge_maps.py): right-handed edge frames, V_n > 0 after a
right-edge impact; the paper's mu is the counter-clockwise rotation of the
impacted edge (= -mu_r on the right edge, +mu_l on the left).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp

from verify.claims import Check, Claim, Criterion, Direction, Orbit
from verify.paper2 import wedge_sim
from verify.paper2.wedge_maps import WedgeDerivation

SEED = 20261213


@cache
def derivation() -> WedgeDerivation:
    """The shared derivation (symbolic work is done once)."""
    return WedgeDerivation()


def _zero(expr: sp.Expr | sp.MatrixBase) -> bool:
    e = sp.simplify(expr)
    if isinstance(e, sp.MatrixBase):
        return all(sp.simplify(x) == 0 for x in e)
    return bool(e == 0)


def flight_F1() -> Claim:
    w = derivation()
    f1 = w.F1
    ok = _zero(f1["V_r"] - (w.V_r - 2 * sp.Abs(w.V_n))) and _zero(f1["V_n"] + w.V_n) and _zero(f1["E"] - w.E)
    return Claim(
        "paper2.eq4.flight_F1",
        "paper2",
        "eq. (4), F1; Appendix",
        "same edge: V_n^-[k+1] = -V_n[k], V_r^-[k+1] = V_r[k] - 2|V_n[k]|, E^-[k+1] = E[k]",
        "confirmed-symbolic" if ok else "refuted",
        "closed-form flight of the wedge_billiard model from the right edge back to it "
        f"(t_c = {f1['t_c']}), expressed in V_r = v_r/cos(theta), V_n = v_n/sin(theta); "
        "the difference with the printed map simplifies to 0",
        f"(V_r^-, V_n^-, E^-) = ({f1['V_r']}, {f1['V_n']}, {f1['E']})",
        kind="formula",
    )


def flight_time_F1() -> Claim:
    w = derivation()
    t = w.F1["t_c"]
    ok = _zero(t - 2 * w.V_n / w.g)
    return Claim(
        "paper2.appendix.flight_time_F1",
        "paper2",
        "Appendix, flight map F1",
        "t_c = (2/q) V_n(0)",
        "corrected" if ok else "refuted",
        "the derived same-edge flight time is t_c = 2 V_n(0)/g: the printed 'q' is a typo for g "
        "(the same q-for-g typo appears in eq. (10) and in t[k+2] - t[k] = (2/q)|V_n[k]|; it may be an "
        "artefact of the text version of the paper)",
        str(t),
        judged={
            "reading": "q is defined nowhere in the paper; read as the gravitational acceleration g the formula holds "
            "exactly (the corrected term: g in place of q); no other reading gives a flight time",
            "consistency": "the same q-for-g reading corrects paper2.eq10.phase",
        },
        kind="formula",
    )


def flight_F2() -> Claim:
    w = derivation()
    a = w.alpha
    f2 = w.F2
    paper_sq = 4 * w.E + 2 * (1 - a**2) / (1 + a**2) ** 2 * (sp.Abs(w.V_n) - w.V_r) ** 2 - w.V_n**2
    ok_sq = _zero(f2["V_n_squared"] - paper_sq)
    # In the left frame the pre-impact V_n^- is the non-negative square root, so |V_n^-| = V_n^-.
    ok_r = _zero(f2["V_r"] - (sp.Abs(w.V_n) - w.V_r - f2["V_n"]))
    ok_e = _zero(f2["E"] - w.E)
    mirror = w.F2_from("left")
    ok_m = _zero(mirror["V_n_squared"] - f2["V_n_squared"]) and _zero(mirror["V_r"] - f2["V_r"])
    ok = ok_sq and ok_r and ok_e and ok_m
    return Claim(
        "paper2.eq4.flight_F2",
        "paper2",
        "eq. (4), F2; Appendix eqs. (17)-(21)",
        "other edge: V_n^-[k+1]^2 = 4E + 2(1-alpha^2)/(1+alpha^2)^2 (|V_n| - V_r)^2 - V_n^2, "
        "V_r^-[k+1] = |V_n| - V_r - |V_n^-[k+1]|, E^- = E",
        "confirmed-symbolic" if ok else "refuted",
        "closed-form flight from the right edge to the first crossing of the left guard, in the left "
        "edge's frame, with R eliminated through the energy (1); both printed relations and energy "
        "conservation simplify to 0, and the flight from the left edge gives the same map (mirror)",
        f"V_n^-[k+1]^2 = {sp.factor(f2['V_n_squared'])}",
        kind="formula",
    )


def _f1_selection_counts(n_states: int) -> tuple[int, int, str, dict[str, int]]:
    """Compare the printed F1 condition with the exact first-edge selection; also the states in each
    direction: the condition holding (``x``) and failing, and the mismatches of each (``x_without_y``:
    the condition holds, the next impact is on the other edge; ``y_without_x``: the converse)."""
    rng = np.random.default_rng(SEED)
    mismatches, checked, example = 0, 0, ""
    sides = {"x": 0, "not_x": 0, "x_without_y": 0, "y_without_x": 0}
    for theta_deg in (30.0, 45.0, 60.0):
        th = np.radians(theta_deg)
        e_r, e_n = np.array([np.sin(th), np.cos(th)]), np.array([-np.cos(th), np.sin(th)])
        for _ in range(n_states // 3):
            big_r = rng.uniform(0.05, 3.0)
            vr, vn = rng.normal() * 2, abs(rng.normal()) * 2 + 1e-3
            p = big_r * np.cos(th) * e_r
            v = vr * np.cos(th) * e_r + vn * np.sin(th) * e_n
            energy = 0.5 * float(v @ v) + float(p[1])
            cond = 2 * energy - vn**2 * np.sin(th) ** 2 - (vr - 2 * vn) ** 2 * np.cos(th) ** 2
            if abs(cond) < 1e-9:
                continue
            hit = wedge_sim.fly(p, v, g=1.0, theta=th, mu_r=0.0, mu_l=0.0, start="right")
            assert hit is not None
            checked += 1
            sides["x" if cond >= 0 else "not_x"] += 1
            if (cond >= 0) != (hit[0] == "right"):
                mismatches += 1
                sides["x_without_y" if cond >= 0 else "y_without_x"] += 1
                if not example:
                    example = f"theta = {theta_deg:g} deg, R = {big_r:.6g}, V_r = {vr:.6g}, V_n = {vn:.6g}: condition {cond:.4g}, exact next edge '{hit[0]}'"
    return checked, mismatches, example, sides


def F1_condition(n_states: int = 30_000) -> Claim:
    w = derivation()
    th = w.theta
    paper = (2 * w.E - w.V_n**2 * sp.sin(th) ** 2 - (w.V_r - 2 * sp.Abs(w.V_n)) ** 2 * sp.cos(th) ** 2) / (2 * w.g)
    ok_sym = _zero(w.F1["y"] - paper)
    checked, bad, example, sides = _f1_selection_counts(n_states)
    verdict = "confirmed-numeric" if ok_sym and bad == 0 else "refuted"
    evidence = (
        f"the height of the next same-edge impact point, y[k+1] = {w.F1['y']}, equals the printed expression "
        f"({'symbolically' if ok_sym else 'NOT'}); the selection 'F1 iff the condition >= 0' agrees with the "
        f"exact simulator's first edge at {checked - bad} of {checked} random post-impact states "
        "(theta = 30, 45, 60 deg, seeded)"
    )
    if bad:
        evidence += f"; counterexample: {example}"
    return Claim(
        "paper2.eq4.F1_condition",
        "paper2",
        "below eq. (4)",
        "F1 applies iff 2 g y[k+1] = 2E - V_n^2 sin^2(theta) - (V_r - 2|V_n|)^2 cos^2(theta) >= 0, else F2",
        verdict,
        evidence,
        f"2*g*y[k+1] = {sp.simplify(2 * w.g * w.F1['y'])}",
        kind="criterion",
        criterion=Criterion(
            condition="2 g y[k+1] >= 0 (the printed condition)",
            consequence="the next impact is on the same edge (F1)",
            x_without_y=Direction(
                f"the exact billiard (verify.paper2.wedge_sim) at the {sides['x']} sampled states where the condition holds",
                sides["x_without_y"] > 0,
                f"{sides['x_without_y']} of them reach the other edge first",
            ),
            y_without_x=Direction(
                f"the exact billiard at the {sides['not_x']} sampled states where it fails",
                sides["y_without_x"] > 0,
                f"{sides['y_without_x']} of them reach the same edge first",
            ),
        ),
        checks=(
            Check("states where the condition holds", sides["x"], sides["x"] - sides["x_without_y"]),
            Check("states where the condition fails", sides["not_x"], sides["not_x"] - sides["y_without_x"]),
        ),
    )


def impact_rule() -> Claim:
    w = derivation()
    ok = _zero(w.elastic_rule - sp.Matrix([w.V_r, w.V_n]))
    return Claim(
        "paper2.eq5.impact_rule",
        "paper2",
        "eq. (5)",
        "V_r^+ = V_r^-, V_n^+ = -V_n^-",
        "confirmed-symbolic" if ok else "refuted",
        "the elastic Weierstrass–Erdmann reset of the model's right guard (paper 1 eq. 4), applied to "
        "V^- = (V_r, -V_n) in the edge frame, gives (V_r, V_n)",
        str(list(w.elastic_rule)),
        kind="formula",
    )


def momentum_control() -> Claim:
    w = derivation()
    rule = w.momentum_rule
    ok = _zero(rule[1] - (w.V_n + 2 / w.alpha * w.R * w.mu_dot)) and _zero(rule[0] - w.V_r)
    return Claim(
        "paper2.eq6.momentum_control",
        "paper2",
        "eq. (6)",
        "V_n^+ = -V_n^- + (2/alpha) R mu_dot, R = r / cos(theta)",
        "confirmed-symbolic" if ok else "refuted",
        "the moving-guard reset (paper 1 eq. 10) of the model's right guard at mu_r = 0 with rate "
        "mu_r_dot = -mu_dot (the paper's mu turns the edge counter-clockwise; the model's mu_r opens "
        "the wedge, i.e. turns the right edge clockwise); V_r is unchanged",
        f"V^+ = {list(rule)}",
        kind="formula",
    )


def _paper_eq7(w: WedgeDerivation, v_minus: sp.Matrix) -> sp.Matrix:
    return w.J * v_minus + w.M(-w.mu) * sp.Matrix([0, 2 * w.R / w.alpha]) * w.mu_dot


def _eq7_counterexample(w: WedgeDerivation, derived: sp.MatrixBase, paper: sp.MatrixBase) -> str:
    vals = {w.mu: sp.Rational(3, 10), w.mu_dot: 1, w.R: 1, w.alpha: 1, w.V_r: 0, w.V_n: 1, w.E: 2}
    d = [float(x.xreplace(vals)) for x in derived]
    p = [float(x.xreplace(vals)) for x in paper]
    return f"at mu = 0.3, mu_dot = 1, R = 1, alpha = 1, V^- = (0, -1): derived V^+ = ({d[0]:.6f}, {d[1]:.6f}), printed ({p[0]:.6f}, {p[1]:.6f})"


#: Where the readings of the mu_dot term of eqs. (7)-(9) are stated (paper2.eq7.small_angle_impact).
R_READING = (
    "R(t[k]) read as the impact point's distance from the vertex measured along the impacted, rotated edge "
    "(the edge velocity is that of the rotated edge at the point a distance r from the vertex, normal "
    "component r mu_dot); readings tried: (a) this one, exact; (b) the edge velocity at the nominal impact "
    "point r e_r of Fig. 2 (right), normal component r cos(mu) mu_dot, which differs from the printed term by "
    "the factor cos(mu), i.e. at second order in mu"
)
ORDER_7 = (
    "small-angle model (|mu| << theta, impact-point displacement neglected): the printed rule and reading (b) "
    "agree at orders 0 and 1 in mu and differ at order 2 ((1 - cos mu)(2/alpha) R mu_dot = O(mu^2) mu_dot), "
    "below the model's own first-order error (paper2.sec2.small_angle_model)"
)


def _order2(diff: sp.MatrixBase, mu: sp.Symbol) -> bool:
    """Whether ``diff`` vanishes to first order in mu (and not identically)."""
    first = all(sp.simplify(sp.series(x, mu, 0, 2).removeO()) == 0 for x in diff)
    return first and not _zero(diff)


def small_angle_impact() -> Claim:
    w = derivation()
    derived = w.small_angle_rule
    paper = _paper_eq7(w, sp.Matrix([w.V_r, -w.V_n]))
    corrected = (
        w.J * sp.Matrix([w.V_r, -w.V_n]) + sp.cos(w.mu) * w.M(-w.mu) * sp.Matrix([0, 2 * w.R / w.alpha]) * w.mu_dot
    )
    along = {w.R: w.R / sp.cos(w.mu)}  # the nominal point's along-edge coordinate on the rotated edge is r cos(mu)
    exact = _zero(derived - paper)
    exact_along = _zero(derived.xreplace(along) - paper)
    fixed = _zero(derived - corrected)
    at_rest = _zero((derived - paper).xreplace({w.mu_dot: 0}))
    second = _order2(derived - paper, w.mu)
    left = w.reset_scaled("left", w.mu, w.mu_dot)
    left_printed = w.J * sp.Matrix([w.V_r, w.V_n]) + w.M(-w.mu) * sp.Matrix([0, 2 * w.R / w.alpha]) * w.mu_dot
    left_fixed = _zero(
        left
        - (w.J * sp.Matrix([w.V_r, w.V_n]) + sp.cos(w.mu) * w.M(-w.mu) * sp.Matrix([0, 2 * w.R / w.alpha]) * w.mu_dot)
    )
    left_along = _zero(left.xreplace(along) - left_printed)
    if exact or (exact_along and left_along):
        verdict = "confirmed-symbolic"
    else:
        verdict = "confirmed-numeric" if second and at_rest else "refuted"
    rel = ", ".join(f"mu = {m:g}: {1 - np.cos(m):.1e}" for m in (0.01, 0.1, 0.3))
    evidence = (
        "derived: the moving-guard reset with the edge's guard rotated by mu (paper 2, Fig. 2 right). "
        "Reading: R(t[k]) is the impact point's distance from the vertex along the impacted, rotated edge, whose "
        "normal velocity there is r mu_dot; with it the printed rule holds exactly (the derived rule with "
        f"R -> R/cos(mu): {'verified symbolically' if exact_along else 'NOT verified'} on the right edge, "
        f"{'and' if left_along else 'but NOT'} on the left edge with mu = +mu_l). Reading tried besides: the edge "
        "velocity at the nominal impact point r e_r, where the rotated edge's normal velocity is r cos(mu) mu_dot, "
        "giving M(mu) V^+ = diag(1, -1) M(mu) V^- + (0, (2/alpha) R cos(mu) mu_dot)"
        f" ({'verified symbolically' if fixed else 'NOT verified'} on the right edge, "
        f"{'and' if left_fixed else 'but NOT'} on the left edge with mu = +mu_l); it agrees with the printed rule "
        f"when mu_dot = 0 ({'yes' if at_rest else 'no'}) and to first order in mu "
        f"({'yes' if second else 'no'}: the difference (1 - cos mu)(2/alpha) R mu_dot is second order), inside "
        "the small-angle model's own first-order error (paper2.sec2.small_angle_model), so it does not refute "
        f"the model's rule. Relative size of that difference in the mu_dot term, 1 - cos(mu): {rel}; at the "
        + _eq7_counterexample(w, derived, paper).replace("at mu = 0.3", "large angle mu = 0.3", 1)
    )
    return Claim(
        "paper2.eq7.small_angle_impact",
        "paper2",
        "eq. (7)",
        "M(mu) V^+ = diag(1, -1) M(mu) V^- + (0, (2/alpha) R) mu_dot",
        verdict,
        evidence,
        f"V^+ = {list(derived)}",
        judged={
            "reading": R_READING,
            "order": ORDER_7,
            "consistency": "paper2.eq8.controlled_map_same_edge and paper2.eq9.controlled_map_other_edge compose "
            "this rule under the same reading; paper2.eq14.energy_preserving_map uses it with mu_dot = 0 (the same "
            "under every reading); paper2.sec2.small_angle_model judges the model itself against the exact billiard",
        },
        kind="formula",
    )


def J_matrix() -> Claim:
    w = derivation()
    a, mu = w.alpha, w.mu
    printed = sp.Matrix([[sp.cos(2 * mu), a * sp.sin(2 * mu)], [sp.sin(2 * mu) / a, -sp.cos(2 * mu)]])
    ok = _zero(w.J - printed)
    return Claim(
        "paper2.eq9.J_matrix",
        "paper2",
        "below eq. (9)",
        "J(mu) = M(-mu) diag(1, -1) M(mu) = [[cos 2mu, alpha sin 2mu], [sin 2mu / alpha, -cos 2mu]]",
        "confirmed-symbolic" if ok else "refuted",
        "the product formed from the printed M(mu) simplifies to the printed J(mu); it is also the "
        "mu_dot = 0 part of the derived rule (7)",
        str(w.J.tolist()),
        kind="formula",
    )


def _controlled_map(edge_map: str) -> Claim:
    w = derivation()
    if edge_map == "same":
        f = w.F1
        v_minus = sp.Matrix([f["V_r"], f["V_n"]])  # (V_r - 2V_n, -V_n) on the right edge
        derived = w.reset_scaled("right", w.mu, w.mu_dot, v_minus[0], v_minus[1])
        printed = _paper_eq7(w, sp.Matrix([w.V_r - 2 * sp.Abs(w.V_n), -w.V_n]))
        ident, where, name = "paper2.eq8.controlled_map_same_edge", "eq. (8)", "same edge"
        statement = "V[k+1] = J(mu) (V_r - 2|V_n|, -V_n) + (2/alpha) (-R alpha sin mu, R cos mu) mu_dot[k+1]"
    else:
        f = w.F2
        v_minus = sp.Matrix([f["V_r"], f["V_n"]])  # pre-impact on the left edge, left frame
        derived = w.reset_scaled("left", w.mu, w.mu_dot, v_minus[0], v_minus[1])
        f1 = f["V_n"]  # = sqrt of the printed f1^2 (paper2.eq4.flight_F2), non-negative
        printed = _paper_eq7(w, sp.Matrix([sp.Abs(w.V_n) - w.V_r - f1, f1 * sp.sign(w.V_n)]))
        ident, where, name = "paper2.eq9.controlled_map_other_edge", "eq. (9)", "other edge"
        statement = (
            "V[k+1] = J(mu) (|V_n| - V_r - f1, f1 sign(V_n)) + (2/alpha) (-R alpha sin mu, R cos mu) mu_dot[k+1]"
        )
    diff = sp.simplify(derived - printed)
    at_rest = _zero(diff.xreplace({w.mu_dot: 0}))
    corrected_term = (sp.cos(w.mu) - 1) * w.M(-w.mu) * sp.Matrix([0, 2 * w.R / w.alpha]) * w.mu_dot
    fixed = _zero(diff - corrected_term)
    ok = _zero(diff)
    along = _zero(derived.xreplace({w.R: w.R / sp.cos(w.mu)}) - printed)
    second = _order2(diff, w.mu)
    evidence = (
        f"composition of the derived {name} flight with the derived rule (7) "
        f"({'on the right edge' if edge_map == 'same' else 'on the left edge, mu = +mu_l'}). "
    )
    if not ok:
        evidence += (
            "Reading (as paper2.eq7.small_angle_impact): R[k+1] is the impact point's distance from the vertex "
            "along the rotated edge; with it the composition equals the printed map exactly "
            f"({'verified symbolically' if along else 'NOT verified'}). "
            f"With mu_dot = 0 it equals the printed map ({'yes' if at_rest else 'NO'}) under every reading; with "
            "the edge velocity taken at the nominal impact point the mu_dot term is "
            "(2/alpha) R cos(mu) (-alpha sin mu, cos mu) mu_dot instead of (2/alpha) R (-alpha sin mu, cos mu) "
            f"mu_dot ({'verified symbolically' if fixed else 'NOT verified'}), equal to first order in mu "
            f"({'yes' if second else 'no'}): a second-order difference inside the small-angle model's own error."
        )
    if ok or along:
        verdict = "confirmed-symbolic"
    else:
        verdict = "confirmed-numeric" if second and at_rest else "refuted"
    return Claim(
        ident,
        "paper2",
        where,
        statement,
        verdict,
        evidence,
        f"V[k+1] = {list(derived)}",
        judged={
            "reading": R_READING,
            "order": ORDER_7,
            "consistency": "built from paper2.eq7.small_angle_impact under the same reading of R",
        },
        kind="formula",
    )


def controlled_map_same_edge() -> Claim:
    return _controlled_map("same")


def controlled_map_other_edge() -> Claim:
    return _controlled_map("other")


def energy_update() -> Claim:
    w = derivation()
    vr_m, vn_m, vr_p, vn_p = sp.symbols("V_r_minus V_n_minus V_r_plus V_n_plus", real=True)
    model_e = w.model.mechanics.energy
    e_minus = model_e.xreplace(w.state("right", w.R, vr_m, vn_m))
    e_plus = model_e.xreplace(w.state("right", w.R, vr_p, vn_p))
    a = w.alpha
    printed = a**2 / (1 + a**2) * (vn_p**2 - vn_m**2) / 2 + (vr_p**2 - vr_m**2) / (2 * (1 + a**2))
    ok = _zero(w.to_alpha(e_plus - e_minus) - printed)
    return Claim(
        "paper2.energy_update",
        "paper2",
        "below eq. (9)",
        "E[k+1] = E[k] + 1/2 alpha^2/(1+alpha^2) (V_n[k+1]^2 - V_n^-^2) + 1/2 1/(1+alpha^2) (V_r[k+1]^2 - V_r^-^2)",
        "confirmed-symbolic" if ok else "refuted",
        "the model's energy at the (unchanged) impact point before and after the impact, in the scaled "
        "velocities; the difference equals the printed update",
        str(sp.simplify(w.to_alpha(e_plus - e_minus))),
        kind="formula",
    )


def B_tilde() -> Claim:
    w = derivation()
    printed = sp.Matrix([[-1, 1, -1], [0, 0, 1], [0, 1, 0]])
    ok = w.B_tilde.shape == (3, 3) and w.B_tilde == printed
    return Claim(
        "paper2.sec3.B_tilde",
        "paper2",
        "§III",
        "for alpha = 1, Z[k+1] = B~ Z[k] with Z = (V_r[k], |V_n[k]|, |V_n[k-1]|), B~ = [[-1, 1, -1], [0, 0, 1], [0, 1, 0]]",
        "confirmed-symbolic" if ok else "refuted",
        "from the derived F2 at alpha = 1, f1 = sqrt(4E - V_n^2); |V_n[k+1]| = f1[k] = |V_n[k-1]| "
        "(so 4E = |V_n[k]|^2 + |V_n[k-1]|^2); the map is linear in Z and its matrix is the printed B~",
        str(w.B_tilde.tolist()),
        kind="formula",
    )


#: The wedge angle of the criterion's "unstable without a double eigenvalue on the unit circle" model.
HYPERBOLIC_DEG = 60


def _bounded_powers(a: sp.Matrix) -> bool:
    """Whether every power of ``a`` is bounded, from its Jordan form: every eigenvalue of modulus <= 1 and
    those on the unit circle in 1 x 1 blocks (the entries of a k x k block grow as n^(k-1) |lambda|^n)."""
    _, jordan = a.jordan_form()
    blocks = jordan.get_diag_blocks()
    return all(
        abs(complex(b[0, 0])) < 1 or (abs(abs(complex(b[0, 0])) - 1) < 1e-12 and b.shape == (1, 1)) for b in blocks
    )


def B_tilde_eigenvalues() -> Claim:
    from verify.paper2.general_wedge import multipliers

    w = derivation()
    b = w.B_tilde
    eig = b.eigenvals()
    geo = {lam: len((b - lam * sp.eye(3)).nullspace()) for lam in eig}
    ok = eig == {-1: 2, 1: 1} and geo[-1] == 1
    unstable = not _bounded_powers(b)
    nil = b**2 - sp.eye(3)  # B~^2 = I + N with N != 0, N^2 = 0, so B~^(2n) = I + n N: linear growth
    growth = nil != sp.zeros(3, 3) and nil**2 == sp.zeros(3, 3)
    # X without Y: a linear map with a double eigenvalue -1 on the unit circle, semisimple: every orbit bounded.
    semisimple = sp.diag(-1, -1, 1)
    x_without_y = semisimple.eigenvals() == {-1: 2, 1: 1} and _bounded_powers(semisimple)
    # Y without X: the wedge's symmetric period-one orbit at HYPERBOLIC_DEG: simple multipliers, one outside.
    mult, trace = multipliers(np.radians(HYPERBOLIC_DEG))
    moduli = sorted(float(abs(m)) for m in mult)
    simple = len({round(complex(m).real, 8) + 1j * round(complex(m).imag, 8) for m in mult}) == len(mult)
    y_without_x = simple and max(moduli) > 1 + 1e-6
    deciding = (
        "the fixed points of a linear map Z' = A Z are unstable iff A has an eigenvalue of modulus > 1 or a "
        "defective eigenvalue on the unit circle (fewer eigenvectors than its multiplicity); B~'s double "
        "eigenvalue -1 is defective (one eigenvector), which is what makes the period-one orbits unstable"
    )
    proof = (
        "A^n = P J^n P^-1 with J the Jordan form; a k x k block of eigenvalue lambda has entries binom(n, j) "
        "lambda^(n - j), j < k, bounded in n iff |lambda| < 1, or |lambda| = 1 and k = 1; B~'s Jordan form has a "
        f"2 x 2 block at -1 ({'unbounded powers: B~^(2n) = I + n (B~^2 - I)' if growth else 'NOT reproduced'})"
    )
    verdict = (
        "corrected" if ok and unstable and (x_without_y or y_without_x) else ("confirmed-symbolic" if ok else "refuted")
    )
    return Claim(
        "paper2.sec3.B_tilde_eigenvalues",
        "paper2",
        "§III",
        "all period-one orbits are unstable because B~ has an eigenvalue of (algebraic) multiplicity 2 on the unit circle",
        verdict,
        f"eigenvalues {eig} (algebraic multiplicities), geometric multiplicities {geo}: the double "
        "eigenvalue -1 has a single eigenvector, so B~ has a 2x2 Jordan block on the unit circle and "
        f"perturbations grow linearly ({'B~^(2n) = I + n (B~^2 - I)' if growth else 'growth NOT reproduced'}): the "
        "period-one orbits are unstable, as stated. The reason is judged as a criterion (X = an eigenvalue of "
        "multiplicity 2 on the unit circle, Y = unstable) in both directions: X without Y: the linear map "
        f"diag(-1, -1, 1) has the same eigenvalues, semisimple, and bounded powers "
        f"({'counterexample' if x_without_y else 'not a counterexample'}); Y without X: the wedge's symmetric "
        f"period-one orbit at theta = {HYPERBOLIC_DEG} deg (paper2.sec1.wedge_regimes) has simple multipliers of "
        f"modulus {', '.join(f'{m:.4f}' for m in moduli)} (pair trace {trace:.4f}) and is unstable "
        f"({'counterexample' if y_without_x else 'not a counterexample'}). So multiplicity 2 does not decide; "
        f"corrected criterion: {deciding}. Proof: {proof}. The orbits lie on a 1-dimensional family "
        "(paper2.sec3.period_one_family) with every multiplier on the unit circle (spectrally neutral); the "
        "defective -1 makes them drift linearly: unstable, never attracting",
        f"charpoly = {sp.factor(b.charpoly().as_expr())}",
        judged={
            "reading": "'because' read as the criterion that decides the instability; the corrected term: a "
            "defective eigenvalue on the unit circle (or one outside it), for 'an eigenvalue of multiplicity 2'",
            "direction": f"X without Y: diag(-1, -1, 1) (bounded: {'counterexample' if x_without_y else 'no'}); "
            f"Y without X: the {HYPERBOLIC_DEG} deg wedge orbit (unstable, simple multipliers: "
            f"{'counterexample' if y_without_x else 'no'})",
        },
        orbits=(
            Orbit("the period-one orbits (fixed points of B~)", 1, (1.0, 1.0, 1.0), "unstable", defective=geo[-1] < 2),
        ),
        kind="criterion",
        criterion=Criterion(
            condition="B~ has an eigenvalue of algebraic multiplicity 2 on the unit circle",
            consequence="the period-one orbits are unstable",
            x_without_y=Direction(
                "the linear map diag(-1, -1, 1)", x_without_y, "double eigenvalue -1, powers bounded"
            ),
            y_without_x=Direction(
                f"the wedge billiard's symmetric period-one orbit at theta = {HYPERBOLIC_DEG} deg",
                y_without_x,
                f"simple multipliers of modulus {', '.join(f'{m:.4f}' for m in moduli)}: unstable",
            ),
            deciding=deciding,
            proof=proof,
        ),
    )


def _z_symbols() -> list[sp.Symbol]:
    return list(sp.symbols("V_r V_n V_n_prev", real=True))  # Z = (V_r[k], |V_n[k]|, |V_n[k-1]|)


def period_one_family() -> Claim:
    from derive.stability import fixed_points

    w = derivation()
    z = _z_symbols()
    fam = fixed_points(w.B_tilde * sp.Matrix(z), z, 1)
    _, vn, vp = z
    ok_fp = (
        fam.dimension == 1
        and len(fam.solutions) == 1
        and sp.Matrix(z).xreplace(fam.solutions[0])
        in (
            sp.Matrix([0, vn, vn]),
            sp.Matrix([0, vp, vp]),
        )
    )
    f1_fixed = sp.solve(sp.Eq(w.square_f1, w.V_n), w.E)
    ok_e = f1_fixed == [w.V_n**2 / 2]
    moduli = tuple(sorted(float(abs(complex(lam))) for lam, k in w.B_tilde.eigenvals().items() for _ in range(k)))
    defective = not _bounded_powers(w.B_tilde) and max(moduli) <= 1.0
    return Claim(
        "paper2.sec3.period_one_family",
        "paper2",
        "§III",
        "fixed points of B~ are Z = (0, V_n, V_n): a one-parameter family with E = V_n^2/2",
        "confirmed-symbolic" if ok_fp and ok_e else "refuted",
        f"derive.stability.fixed_points(B~ Z, Z = (V_r, V_n, V_n_prev)): {fam.describe(z)}, family dimension "
        f"{fam.dimension}; f1 = V_n gives E = {f1_fixed}. Each orbit lies on this {fam.dimension}-dimensional family, "
        f"its multipliers (the eigenvalues of B~) of modulus {', '.join(f'{m:g}' for m in moduli)}: spectrally "
        "neutral, and "
        + (
            "unstable by the defective eigenvalue -1 (paper2.sec3.B_tilde_eigenvalues), never attracting"
            if defective
            else "NOT defective"
        ),
        "Z = (0, V_n, V_n), E = V_n**2/2",
        kind="formula",
        orbits=(
            Orbit(
                "a period-one orbit Z = (0, V_n, V_n)",
                fam.dimension,
                moduli,
                "unstable" if defective else "neutral",
                defective=defective,
            ),
        ),
    )


def _billiard_period_two() -> tuple[int, int, str]:
    """Newton on the real billiard's two-impact Poincaré map (theta = 45 deg) near a period-two orbit."""
    from derive.stability import find_periodic_orbit, poincare_step

    rp = poincare_step(derivation().model, ["left", "right"])
    th = np.pi / 4
    r, vr, vn = 1.3, 0.4, 1.1  # a post-impact state on the right edge (not on an orbit)
    x0 = np.array([r * np.cos(th), vr * np.sin(th) - vn * np.cos(th), vr * np.cos(th) + vn * np.sin(th)])
    orbit = find_periodic_orbit(rp.step, x0, 1, [rp.energy])
    return orbit.family_dimension, orbit.level_family_dimension, orbit.verdict


def period_two_family() -> Claim:
    from derive.stability import fixed_points

    w = derivation()
    z = _z_symbols()
    b2 = w.B_tilde**2
    fam = fixed_points(b2 * sp.Matrix(z), z, 1)
    fam_b = fixed_points(w.B_tilde * sp.Matrix(z), z, 2)
    vr, vn, vp = z
    ok_fp = (
        fam.dimension == 2
        and fam_b.dimension == 2
        and sp.Matrix(z).xreplace(fam.solutions[0]) in (sp.Matrix([vr, vn, vn]), sp.Matrix([vr, vp, vp]))
    )
    null = (b2 - sp.eye(3)).nullspace()
    jordan_block = len(null) < 3  # eigenvalue 1 with algebraic multiplicity 3 but fewer eigenvectors
    dim, dim_level, verdict = _billiard_period_two()
    ok_num = dim == 2 and dim_level == 1
    return Claim(
        "paper2.sec3.period_two_family",
        "paper2",
        "§III",
        "fixed points of B~^2 are Z = (V_r, V_n, V_n): a two-parameter family, all unstable",
        "confirmed-symbolic" if ok_fp and jordan_block and ok_num else "refuted",
        f"B~^2 = {b2.tolist()}; derive.stability.fixed_points: {fam.describe(z)} (the same from P^2 with P = B~), "
        f"family dimension {fam.dimension}; eigenvalue 1 has algebraic multiplicity 3 and {len(null)} eigenvectors, "
        "so a Jordan block makes them unstable (linear growth). Cross-check on the real billiard (45 deg, two-impact "
        "Poincaré map, damped Newton from a state off any orbit, energy level kept): a family of dimension "
        f"{dim} ({dim_level} on the energy level), {verdict}. Each orbit lies on this {fam.dimension}-dimensional "
        "family with every multiplier 1 (spectrally neutral), unstable by the Jordan block (linear drift), never "
        "attracting",
        "Z = (V_r, V_n, V_n)",
        kind="formula",
        orbits=(
            Orbit(
                "a period-two orbit Z = (V_r, V_n, V_n)",
                fam.dimension,
                (1.0, 1.0, 1.0),
                "unstable" if jordan_block else "neutral",
                defective=jordan_block,
            ),
        ),
    )


def phase() -> Claim:
    w = derivation()
    ok = _zero(w.square_phase)
    return Claim(
        "paper2.eq10.phase",
        "paper2",
        "eq. (10)",
        "V_r[k] - |V_n[k-1]| = -q (t[k] - t[k-1]) = -q phi[k]",
        "corrected" if ok else "refuted",
        "for alpha = 1 the derived F2 flight time t_c satisfies g t_c = |V_n[k-1]| - V_r[k]: true with g "
        "in place of the printed q (a typo, as in the Appendix)",
        f"g*t_c - (|V_n[k-1]| - V_r[k]) = {w.square_phase}",
        judged={
            "reading": "q read as g (as in paper2.appendix.flight_time_F1): exact, the corrected term is g phi[k] in "
            "place of q phi[k]; phi[k] = t[k] - t[k-1] is the F2 flight time",
            "consistency": "paper2.eq11.phase_update builds on this relation with g",
        },
        kind="formula",
    )


def phase_update() -> Claim:
    w = derivation()
    vr, a, b = sp.symbols("V_r a b", real=True)  # V_r[k], |V_n[k]|, |V_n[k-1]|
    z = sp.Matrix([vr, a, b])
    z2 = w.B_tilde**2 * z
    g = w.g
    phi_k = (b - vr) / g  # eq. (10) at k
    phi_k2 = (z2[2] - z2[0]) / g  # eq. (10) at k+2: (|V_n[k+1]| - V_r[k+2]) / g
    ok = _zero(phi_k2 - (phi_k + 2 / g * (a - b)))
    return Claim(
        "paper2.eq11.phase_update",
        "paper2",
        "eq. (11)",
        "phi[k+2] = phi[k] + (2/g)(|V_n[k]| - |V_n[k-1]|)",
        "confirmed-symbolic" if ok else "refuted",
        "from B~^2 and the (corrected) phase relation (10)",
        str(sp.simplify(phi_k2)),
        kind="formula",
    )


def energy_preserving_map() -> Claim:
    """Eq. (14): two uncontrolled F2 flights then the derived rule (7) with mu_dot = 0, alpha = 1."""
    w = derivation()
    sub1 = {w.alpha: 1}
    f2 = w.F2
    # k (right, post) -> k+1 (left): pre-impact left-frame velocity, elastic reset.
    vr1 = f2["V_r"].xreplace(sub1)
    f1 = sp.sqrt(f2["V_n_squared"].xreplace(sub1))
    # k+1 (left, post: V_r1, -f1) -> k+2 (right): the same F2 map with |V_n| = f1 (mirror).
    back = w.F2_from("left")
    vr2 = sp.simplify(back["V_r"].xreplace(sub1).xreplace({w.V_r: vr1, w.V_n: f1}))
    vn2 = -sp.sqrt(sp.expand(back["V_n_squared"].xreplace(sub1).xreplace({w.V_r: vr1, w.V_n: f1})))
    after = w.reset_scaled("right", w.mu, sp.Integer(0), vr2, vn2).xreplace(sub1)
    c, s = sp.cos(2 * w.mu), sp.sin(2 * w.mu)
    m2 = sp.Matrix([[c, s], [-s, c]])  # M(2 mu) at alpha = 1
    printed = m2 * sp.Matrix([w.V_n, w.V_r - 2 * sp.Abs(w.V_n) + 2 * sp.sqrt(4 * w.E - w.V_n**2)])
    derived = sp.Matrix([after[1], after[0]])
    # |V_n^-[k+2]| = sqrt(4E - f1^2) = V_n needs 4E >= V_n^2 (f1 real), i.e. the flight exists.
    ok = _zero((derived - printed).xreplace({w.E: (w.V_n**2 + sp.Symbol("s", positive=True) ** 2) / 4}))
    return Claim(
        "paper2.eq14.energy_preserving_map",
        "paper2",
        "eq. (14)",
        "(V_n[k+2], V_r[k+2]) = M(2 mu) (V_n[k], V_r[k] - 2|V_n[k]| + 2 sqrt(4E - V_n[k]^2)) on the actuated edge",
        "confirmed-symbolic" if ok else "refuted",
        "composition of the derived F2 (right to left), the elastic rule (5), F2 (left to right) and the "
        "derived rule (7) with mu_dot = 0 at alpha = 1 (exact for the small-angle model: with mu_dot = 0 "
        "rule (7) is the same under every reading of R, see paper2.eq7.small_angle_impact)",
        f"(V_n, V_r)[k+2] = {[sp.simplify(e) for e in derived]}",
        judged={
            "consistency": "uses paper2.eq7.small_angle_impact at mu_dot = 0 (confirmed there); whether the "
            "small-angle model approximates the real billiard is paper2.sec2.small_angle_model",
        },
        kind="formula",
    )


def pi_model(n_states: int = 2000) -> Claim:
    """Eq. (12) on the exact square billiard with mu = 0 and momentum control on both edges."""
    rng = np.random.default_rng(SEED + 12)
    th = np.pi / 4
    worst = 0.0
    checked = 0
    for _ in range(n_states):
        big_r = rng.uniform(0.3, 2.0)
        vr, vn = rng.normal(), abs(rng.normal()) + 0.5
        e_r, e_n = np.array([np.sin(th), np.cos(th)]), np.array([-np.cos(th), np.sin(th)])
        p = big_r * np.cos(th) * e_r
        v = vr * np.cos(th) * e_r + vn * np.sin(th) * e_n
        mdl, mdr = rng.normal() * 0.1, rng.normal() * 0.1  # paper mu_dot on the left, right edge
        h1 = wedge_sim.step(p, v, g=1.0, theta=th, mu_r=0.0, mu_l=0.0, mu_l_dot=mdl, start="right")
        n_left = wedge_sim.normals(th, 0.0, 0.0)["left"]
        # A receding edge can leave the ball moving outward after the impact; with the
        # edges held between impacts that state has no next impact (outside the map).
        if h1 is None or h1.edge != "left" or float(h1.v_plus @ n_left) >= 0:
            continue
        h2 = wedge_sim.step(h1.p, h1.v_plus, g=1.0, theta=th, mu_r=0.0, mu_l=0.0, mu_r_dot=-mdr, start="left")
        if h2 is None or h2.edge != "right" or h2.p[1] <= 0:
            continue
        r2 = float(np.linalg.norm(h2.p)) / np.cos(th)
        vn2 = float(h2.v_plus @ e_n) / np.sin(th)
        predicted = vn + 2 * r2 * mdr  # V_n[k+2] = V_n[k] + 2 R[k+2] mu_dot[k+2]
        worst = max(worst, abs(vn2 - predicted) / max(1.0, abs(predicted)))
        checked += 1
    ok = worst <= 1e-12 and checked > n_states // 4
    return Claim(
        "paper2.eq12.pi_model",
        "paper2",
        "eq. (12)",
        "with mu = 0: V_n[k+2] = V_n[k] + 2 R[k+2] mu_dot[k+2] (and likewise on the other edge); "
        "phi[k+2] = phi[k] + (2/g)(|V_n[k]| - |V_n[k-1]|)",
        "confirmed-numeric" if ok else "refuted",
        f"exact simulator of the square billiard with moving edges, {checked} seeded alternating impact "
        f"pairs with random mu_dot on both edges: max relative deviation {'<= 1e-12' if ok else f'{worst:.3g}'} "
        "(the momentum control changes only the impacted edge's oscillator); the phase line is eq. (11)",
        "V_n[k+2] = V_n[k] + 2*R[k+2]*mu_dot[k+2]",
        kind="formula",
    )


def _small_angle_samples(mu: float, n_states: int, theta: float = np.pi / 4) -> tuple[float, np.ndarray, np.ndarray]:
    """Exact vs small-angle map for one right-edge impact from the left edge.

    The exact map flies to the really rotated right edge (paper mu = -mu_r) and
    reflects there (the exact simulator); the approximate map flies to the
    nominal edge and applies the derived rule (7) with mu_dot = 0, i.e. J(mu)
    (paper 2 eqs. 7-9).  Returns the max relative state error of V = (V_r, V_n)
    and, per state, |approximate - exact change| / |exact change| of the
    control's effect V(mu) - V(0) and the relative state error.
    """
    w = derivation()
    rng = np.random.default_rng(SEED + 7)
    alpha = np.tan(theta)
    e_r, e_n = np.array([np.sin(theta), np.cos(theta)]), np.array([-np.cos(theta), np.sin(theta)])
    scale = np.array([np.cos(theta), np.sin(theta)])
    j = np.asarray(sp.lambdify([w.mu, w.alpha], w.J)(mu, alpha), dtype=float)
    worst, ratios, errs = 0.0, list[float](), list[float]()
    d_l = np.array([-np.sin(theta), np.cos(theta)])
    n_l = wedge_sim.normals(theta, 0.0, 0.0)["left"]
    while len(ratios) < n_states:
        p = rng.uniform(0.3, 2.0) * np.cos(theta) * d_l
        v = rng.normal(size=2)
        if v @ n_l >= -0.2:
            continue
        exact = wedge_sim.step(p, v, g=1.0, theta=theta, mu_r=-mu, mu_l=0.0, start="left")
        base = wedge_sim.step(p, v, g=1.0, theta=theta, mu_r=0.0, mu_l=0.0, start="left")
        if exact is None or base is None or exact.edge != "right" or base.edge != "right":
            continue

        def scaled(vel: np.ndarray) -> np.ndarray:
            return np.array([vel @ e_r, vel @ e_n]) / scale

        approx = j @ scaled(base.v_minus)
        ex, ex0 = scaled(exact.v_plus), scaled(base.v_plus)
        err = float(np.max(np.abs(approx - ex))) / max(1.0, float(np.max(np.abs(ex))))
        worst = max(worst, err)
        errs.append(err)
        ratios.append(float(np.linalg.norm((approx - ex0) - (ex - ex0)) / np.linalg.norm(ex - ex0)))
    return worst, np.array(ratios), np.array(errs)


def small_angle_accuracy() -> Claim:
    runs = {m: _small_angle_samples(m, 300) for m in (0.01, 0.03, 0.1)}
    errs = {m: r[0] for m, r in runs.items()}
    meds = {m: float(np.median(r[2])) for m, r in runs.items()}
    _, ratios, _ = _small_angle_samples(1e-3, 500)
    med, p90 = float(np.median(ratios)), float(np.percentile(ratios, 90))
    table = ", ".join(f"|mu| = {m:g}: {e:.2e}" for m, e in errs.items())
    med_table = ", ".join(f"{m:g}: {e:.2e}" for m, e in meds.items())
    slopes = ", ".join(f"{meds[m] / m:.2f}" for m in meds)
    refuted = med > 0.05
    return Claim(
        "paper2.sec2.small_angle_model",
        "paper2",
        "§II, Fig. 2",
        "for |mu| << theta the displacement of the impact point can be neglected: the flight maps stay "
        "those of the uncontrolled wedge and mu only rotates the impact frame",
        "refuted" if refuted else "confirmed-numeric",
        "exact controlled map (the edge really rotated, exact simulator) against the small-angle map "
        f"(nominal flight, then J(mu)), theta = 45 deg, 300 seeded impacts per angle: max relative state error {table} "
        f"(medians {med_table}; median / |mu| = {slopes}), i.e. first order in mu, the same order as the control's "
        "own effect. At mu = 1e-3 the small-angle map's "
        f"change V(mu) - V(0) misses the exact change by a median {med:.0%} (90th percentile {p90:.0%}) of its size "
        "over 500 impacts: the neglected displacement of the impact point (which shifts the impact time and the "
        "pre-impact velocity at first order) enters dV^+/dmu, so the model's control Jacobian is wrong at first order. "
        "Judged at the model's own order: the model is exact at order 0 (mu = 0, as the paper says) and is used "
        "for the first-order effect of mu (its linearisations design (15)); the neglected displacement is of that "
        "same first order, so the statement that it can be neglected fails at the model's own order, not only "
        "beyond it (the resulting control law still stabilises the exact billiard: paper2.eq15.stabilizing_epsilon, "
        "paper2.fig4.simulation)",
        table,
        judged={
            "reading": "'can be neglected' read as: the model's error is of higher order in mu than the effect it "
            "retains (the deflection J(mu), first order); the weaker reading 'the error vanishes as mu -> 0' holds "
            "(error O(mu)) but says nothing about the control's first-order effect the model is built for",
            "order": "agree at order 0 in mu (exact at mu = 0); differ at order 1: median state error / |mu| "
            f"= {slopes} at |mu| = 0.01, 0.03, 0.1, and the first-order control effect dV/dmu is missed by a "
            f"median {med:.0%} (90th percentile {p90:.0%})",
            "range": "theta = 45 deg (the paper's square billiard, where all its designs live); seeded states with "
            "R in [0.3, 2] and random velocities; |mu| in {0.001, 0.01, 0.03, 0.1}",
            "typical": f"median control-effect miss {med:.0%} beside the 90th percentile {p90:.0%}; median state "
            f"errors {med_table} beside the maxima {table}",
            "consistency": "paper2.eq7/eq8/eq9 judge the model's rule within the model (confirmed); this claim "
            "judges the model against the exact billiard",
        },
        kind="formula",
    )


@cache
def claims() -> list[Claim]:
    """Every paper-2 claim checked by the flight-map issue, in paper order."""
    return [
        flight_F1(),
        flight_time_F1(),
        flight_F2(),
        F1_condition(),
        impact_rule(),
        momentum_control(),
        small_angle_impact(),
        controlled_map_same_edge(),
        controlled_map_other_edge(),
        J_matrix(),
        energy_update(),
        B_tilde(),
        B_tilde_eigenvalues(),
        period_one_family(),
        period_two_family(),
        phase(),
        phase_update(),
        pi_model(),
        energy_preserving_map(),
        small_angle_accuracy(),
    ]

"""Reset laws (derive.impact): paper 1's closed forms, invariants, and an independent solve."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import derive
from derive import errors, zoo
from derive.evaluate import DOMAIN, NO_IMPACT, OK, ResetEvaluator
from derive.expr import real_symbol
from derive.impact import ResetLaw, derive_reset
from derive.model import Guard, ImpactModel, Symmetry
from tests.examples import examples
from verify.reference import RawModel, lift, sample_impacts, solve_impulse

S = real_symbol
DISK = derive.load_builtin("bouncing_disk")
DISK_LAW = derive_reset(DISK, "table")


def _own_models() -> list[ImpactModel]:
    return [zoo.dumbbell(), zoo.double_pendulum_wall()]


ALL = [derive.load_builtin(n) for n in derive.builtin_names()] + _own_models()
#: the models whose guards use paper 1's laws (eq. 10, Newton's); the walkers' extended law is
#: checked against a raw KKT solve in tests/verify/test_walkers.py
EQ10 = [m for m in ALL if all(g.extended is None for g in m.guards)]


def _positive(expr: sp.Expr) -> sp.Expr:
    """Replace m, I, R by positive symbols (they are a mass, an inertia and a radius)."""
    pos = {S(n): sp.Symbol(n, positive=True) for n in ("m", "I", "R")}
    return expr.xreplace(pos)


# ---------------------------------------------------------------- paper 1, §V


def test_paper1_sec5_reset_u0() -> None:
    """p_x^+, p_y^+, p_theta^+ of paper 1 §V at u = 0, with the u_dot and v_dot terms."""
    m, inertia, r = S("m"), S("I"), S("R")
    x, xd, yd, thd = S("x"), S("x_dot"), S("y_dot"), S("theta_dot")
    ud, vd = S("u_dot"), S("v_dot")
    at0 = {S("u"): 0}
    px, py, pth = m * xd, m * yd, inertia * thd
    paper_px = r * m / (inertia + m * r**2) * (r * px - pth)
    paper_py = sp.sqrt(
        px**2 + (py - m * (ud * x + vd)) ** 2 + m / inertia * pth**2 - m / (inertia + m * r**2) * (r * px - pth) ** 2
    ) + m * (ud * x + vd)
    paper_pth = inertia / (inertia + m * r**2) * (pth - r * px)
    ours = [m * DISK_LAW.qd_plus[0], m * DISK_LAW.qd_plus[1], inertia * DISK_LAW.qd_plus[2]]
    for derived, paper in zip(ours, [paper_px, paper_py, paper_pth], strict=True):
        diff = _positive(sp.simplify(derived.xreplace(at0)) - paper)
        assert sp.simplify(diff) == 0


def test_paper1_sec5_rotation_change_of_variables() -> None:
    """With u_dot = v_dot = 0 the u != 0 reset is R(u) Delta_0 R(u)^T on (x_dot, y_dot)."""
    u = S("u")
    still = {S("u_dot"): 0, S("v_dot"): 0}
    law = DISK_LAW.qd_plus.xreplace(still)
    rot = sp.Matrix([[sp.cos(u), -sp.sin(u)], [sp.sin(u), sp.cos(u)]])
    xd, yd, thd = S("x_dot"), S("y_dot"), S("theta_dot")
    local = rot.T * sp.Matrix([xd, yd])
    at0 = law.xreplace({u: 0})
    # Delta_0 applied to the velocity expressed in the table frame.
    d0 = at0.xreplace({xd: sp.Dummy("a"), yd: sp.Dummy("b")})
    a_, b_ = sorted(d0.free_symbols - {thd, *DISK.parameters, S("x"), S("y")}, key=lambda s: s.name)
    d0 = d0.xreplace({a_: local[0], b_: local[1]})
    predicted = sp.Matrix([*(rot * sp.Matrix(d0[:2])), d0[2]])
    # Symbolically (on the approaching side, where the square root is of a square) ...
    f_law = sp.lambdify([*DISK.coordinates, xd, yd, thd, u, S("v"), *DISK.parameters], law)
    f_pred = sp.lambdify([*DISK.coordinates, xd, yd, thd, u, S("v"), *DISK.parameters], predicted)
    diff = sp.simplify(_positive(sp.expand_trig(law[2] - predicted[2])))
    assert diff == 0
    # ... and at 1,000 random states for all three components.
    rng = np.random.default_rng(11)
    p = DISK.parameter_values
    checked = 0
    while checked < 1000:
        q = rng.uniform(-1, 1, 3)
        v = rng.normal(size=3) * 2
        uu = rng.uniform(-1.2, 1.2)
        if v[0] * np.sin(uu) - v[1] * np.cos(uu) <= 0:  # not approaching
            continue
        a1 = np.asarray(f_law(*q, *v, uu, 0.0, *p), dtype=float).ravel()
        a2 = np.asarray(f_pred(*q, *v, uu, 0.0, *p), dtype=float).ravel()
        np.testing.assert_allclose(a1, a2, rtol=1e-12, atol=1e-12)
        checked += 1


def test_fig1_spin_changes() -> None:
    """Paper 1 Fig. 1 / Remark 1: the constrained law changes the spin, omega^+ != omega^-."""
    thd = S("theta_dot")
    change = sp.simplify(DISK_LAW.qd_plus[2] - thd)
    assert change != 0
    ev = ResetEvaluator(DISK_LAW, DISK.parameter_values)
    res = ev([0.0, 0.1, 0.0], [1.0, -2.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert res.status == OK
    assert res.qd_plus is not None and abs(res.qd_plus[2]) > 1.0  # spun up from rest
    # The elastic law of the same guard keeps the spin (eq. 7, J = I theta_dot).
    elastic = derive_reset(DISK, "table", "elastic")
    assert elastic.qd_plus[2] == thd


# ----------------------------------------------------------------- elastic law


def _eq4_numpy(mass: np.ndarray, a: np.ndarray, v: np.ndarray) -> np.ndarray:
    grad = np.linalg.solve(mass, a)
    return v - 2 * (a @ v) / (a @ grad) * grad


@pytest.mark.parametrize("model", [*ALL, zoo.n_link_pendulum(3)], ids=lambda m: m.name)
def test_elastic_equals_eq4_involution_energy(model: ImpactModel) -> None:
    """The elastic law (guard motion dropped) is eq. (4), an involution that keeps the energy; a
    Newton guard's elastic law is the same reflection scaled by its restitution (the vibrating table)."""
    guard = model.guards[0].name
    law = derive_reset(model, guard, "elastic")
    assert law.guard_rate == 0 and law.lam.rows == 0
    raw = RawModel(model, guard)
    f = sp.lambdify(law.args, law.qd_plus)
    p = np.array(model.parameter_values)
    nu = len(model.controls)
    e = raw.restitution(p)
    for q, v, u, _, *clock in sample_impacts(model, guard, 200, seed=5, moving=False, with_time=bool(law.time)):
        tt = [float(clock[0][0])] if clock else []  # the impact time of a guard in t
        r = raw.at(q, u, np.zeros(nu), p, *tt)
        ours = np.asarray(f(*q, *v, *u, *np.zeros(nu), *tt, *p), dtype=float).ravel()
        if e is not None:  # Newton: v - (1 + e) (a v) / (a M^-1 a) M^-1 a
            grad = np.linalg.solve(r.mass, r.a)
            want = v - (1 + e) * (r.a @ v) / (r.a @ grad) * grad
            np.testing.assert_allclose(ours, want, rtol=1e-11, atol=1e-11)
            continue
        np.testing.assert_allclose(ours, _eq4_numpy(r.mass, r.a, v), rtol=1e-11, atol=1e-11)
        twice = np.asarray(f(*q, *ours, *u, *np.zeros(nu), *tt, *p), dtype=float).ravel()
        np.testing.assert_allclose(twice, v, rtol=1e-10, atol=1e-10)
        assert raw.energy(q, ours, p) == pytest.approx(raw.energy(q, v, p), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("name", ["bouncing_disk", "wedge_billiard"])
def test_elastic_symbolic_involution_and_energy(name: str) -> None:
    model = derive.load_builtin(name)
    law = derive_reset(model, model.guards[0].name, "elastic")
    back = law.qd_plus.xreplace(dict(zip(model.velocities, law.qd_plus, strict=True)))
    assert sp.simplify(back - sp.Matrix(model.velocities)) == sp.zeros(len(model.velocities), 1)
    e = model.mechanics.energy
    e_plus = e.xreplace(dict(zip(model.velocities, law.qd_plus, strict=True)))
    assert sp.simplify(e_plus - e) == 0


def _ring() -> ImpactModel:
    x, y = sp.symbols("x y")
    xd, yd = sp.symbols("x_dot y_dot")
    k, rad = sp.symbols("k r")
    return ImpactModel(
        "ring",
        [x, y],
        (xd**2 + yd**2) / 2 - k * (x**2 + y**2) / 2,
        {k: 1.0, rad: 2.0},
        guards=[Guard("ring", x**2 + y**2 - rad**2)],
        symmetries=[Symmetry("rotation", {x: -y, y: x})],
    )


@pytest.mark.parametrize("model", [DISK, derive.load_builtin("disk_on_parabola_vertical"), _ring()], ids=lambda m: m.name)
def test_elastic_preserves_momentum_map_and_connection(model: ImpactModel) -> None:
    """Paper 1 eq. (7): for a G-invariant guard the elastic reset preserves J and A."""
    for sym in model.symmetries:
        for g in model.guards:
            assert model.invariance[sym.name][g.name]
            law = derive_reset(model, g.name, "elastic")
            sub = dict(zip(model.velocities, law.qd_plus, strict=True))
            assert sp.simplify(sym.momentum_map.xreplace(sub) - sym.momentum_map) == 0
            assert sp.simplify(sym.connection.xreplace(sub) - sym.connection) == 0


# ------------------------------------------------- every law: post-impact facts


@pytest.mark.parametrize("model", EQ10, ids=lambda m: m.name)
def test_after_every_impact(model: ImpactModel) -> None:
    """Constraints hold, the velocity separates, and E^+ - E^- = -eps b (the energy law; b = h_u u_dot,
    + h_t for a guard in t); Newton's law instead reverses the normal rate, sigma^+ = -e sigma^-."""
    for g in model.guards:
        law = derive_reset(model, g.name)
        ev = ResetEvaluator(law, model.parameter_values)
        raw = RawModel(model, g.name)
        p = np.array(model.parameter_values)
        e = raw.restitution(p)
        for q, v, u, ud, *clock in sample_impacts(model, g.name, 300, seed=17, with_time=bool(law.time)):
            t = float(clock[0][0]) if clock else 0.0
            res = ev(q, v, u, ud, t=t)
            assert res.status == OK, res.message
            assert res.qd_plus is not None and res.eps is not None
            r = raw.at(q, u, ud, p, t)
            vp = res.qd_plus
            scale = max(1.0, float(np.abs(v).max()))
            assert np.all(np.abs(lift(r) @ vp) <= 1e-11 * scale)
            assert r.a @ vp + r.b < 0
            if e is not None:
                assert r.a @ vp + r.b == pytest.approx(-e * (r.a @ v + r.b), rel=1e-11, abs=1e-11 * scale)
                continue
            de = raw.energy(q, vp, p) - raw.energy(q, v, p)
            assert de == pytest.approx(-res.eps * r.b, rel=1e-10, abs=1e-10 * scale**2)


def test_constraint_lift_differs_from_raw_form_for_the_dumbbell() -> None:
    db = zoo.dumbbell()
    law = derive_reset(db, "floor")
    raw_form = sp.Matrix(db.guards[0].constraints)
    assert sp.simplify(law.lifted_constraints - raw_form) != sp.zeros(1, 3)
    # eta_g(grad h) = 0 (the decoupling of lam from eps).
    assert sp.simplify((law.lifted_constraints * law.grad_h)[0, 0]) == 0
    # While the paper's disk forms are already M-orthogonal to dh: eta_g = eta.
    assert DISK_LAW.lifted_constraints == DISK.guards[0].constraints


# ------------------------------------------------- independent numerical solve


@pytest.mark.parametrize("model", EQ10, ids=lambda m: m.name)
def test_closed_form_matches_generic_solve_of_raw_equations(model: ImpactModel) -> None:
    """Paper 1 eq. (10) solved by scipy.optimize.root, 1,000 states per model, u_dot != 0."""
    per_guard = -(-1000 // len(model.guards))
    worst = 0.0
    for g in model.guards:
        law = derive_reset(model, g.name)
        ev = ResetEvaluator(law, model.parameter_values)
        raw = RawModel(model, g.name)
        p = np.array(model.parameter_values)
        states = sample_impacts(model, g.name, per_guard, seed=23, with_time=bool(law.time))
        assert sum(np.any(row[3] != 0) for row in states) == len(states) or not model.controls
        for q, v, u, ud, *clock in states:
            t = float(clock[0][0]) if clock else 0.0  # the impact time of a guard in t
            res = ev(q, v, u, ud, t=t)
            assert res.status == OK and res.qd_plus is not None and res.lam is not None and res.eps is not None
            vp, eps, lam = solve_impulse(raw.at(q, u, ud, p, t), v, raw.restitution(p))
            ref = np.concatenate([vp, [eps], lam])
            got = np.concatenate([res.qd_plus, [res.eps], res.lam])
            err = float(np.max(np.abs(got - ref)) / max(1.0, float(np.max(np.abs(ref)))))
            worst = max(worst, err)
    assert worst <= 1e-10, worst


# -------------------------------------------------------------- property tests


@st.composite
def _linear_systems(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    n = draw(st.integers(2, 4))
    k = draw(st.integers(0, n - 2))
    floats = st.floats(-2, 2, allow_nan=False, allow_infinity=False)
    a_mat = np.array(draw(st.lists(st.lists(floats, min_size=n, max_size=n), min_size=n, max_size=n)))
    mass = a_mat @ a_mat.T + 0.5 * np.eye(n)
    dh = np.array(draw(st.lists(floats, min_size=n, max_size=n)))
    forms = np.array(draw(st.lists(st.lists(floats, min_size=n, max_size=n), min_size=k, max_size=k))).reshape(k, n)
    rate = draw(st.floats(-1, 1))
    return mass, dh, forms, rate


def _rational(x: object) -> sp.Rational:
    return sp.Rational(round(float(x) * 1000), 1000)  # type: ignore[arg-type]


@settings(max_examples=examples(30), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_linear_systems(), st.integers(0, 2**31 - 1))
def test_property_random_spd_linear_guards(system: tuple[np.ndarray, np.ndarray, np.ndarray, float], seed: int) -> None:
    """Random constant SPD M, linear moving guard h = a.q + w, random constant forms."""
    mass, dh, forms, rate = system
    n, k = mass.shape[0], forms.shape[0]
    mass_r = sp.Matrix(n, n, lambda i, j: _rational(mass[i, j]))
    mass_r = (mass_r + mass_r.T) / 2
    dh_r = [_rational(c) for c in dh]
    forms_r = [[_rational(c) for c in row] for row in forms]
    assume(np.linalg.eigvalsh(np.array(mass_r, dtype=float)).min() > 1e-3)
    stacked = np.array([dh_r, *forms_r], dtype=float)
    assume(np.linalg.svd(stacked, compute_uv=False).min() > 1e-2 * np.linalg.norm(stacked))
    q = sp.symbols(f"q0:{n}", real=True)
    qd = sp.symbols(" ".join(f"q{i}_dot" for i in range(n)), real=True)
    w = sp.Symbol("w", real=True)
    lag = (sp.Matrix(qd).T * mass_r * sp.Matrix(qd))[0, 0] / 2 - q[0]
    h = sum((c * qi for c, qi in zip(dh_r, q, strict=True)), sp.Integer(0)) + w
    model = ImpactModel(
        "prop",
        list(q),
        lag,
        controls=[w],
        guards=[Guard("g", h, tuple({q[j]: row[j] for j in range(n)} for row in forms_r))],
    )
    law = derive_reset(model, "g")
    ev = ResetEvaluator(law, [])
    rng = np.random.default_rng(seed)
    m_np = np.array(mass_r, dtype=float)
    a_np = np.array(dh_r, dtype=float)
    for _ in range(10):
        v = np.asarray(rng.normal(size=n)) * 2.0
        x = np.asarray(rng.normal(size=n))
        wv = -float(a_np @ x)  # on the guard
        if a_np @ v + rate <= 1e-3:
            v = v - 2 * (a_np @ v + rate - 1.0) * a_np / (a_np @ a_np)
        res = ev(x, v, [wv], [rate])
        assert res.status == OK, res.message
        vp = res.qd_plus
        assert vp is not None and res.eps is not None
        if k:
            cg = np.array(law.lifted_constraints, dtype=float)
            assert np.max(np.abs(cg @ vp)) <= 1e-10 * max(1.0, np.abs(v).max())
        assert a_np @ vp + rate < 0
        de = 0.5 * vp @ m_np @ vp - 0.5 * v @ m_np @ v
        assert de == pytest.approx(-res.eps * rate, rel=1e-9, abs=1e-9 * max(1.0, np.abs(v).max()) ** 2)
    # With a stationary guard, energy is conserved exactly.
    res = ev(np.zeros(n), 3 * a_np / np.linalg.norm(a_np), [0.0], [0.0])
    assert res.status == OK and res.qd_plus is not None
    v0 = 3 * a_np / np.linalg.norm(a_np)
    assert 0.5 * res.qd_plus @ m_np @ res.qd_plus == pytest.approx(0.5 * v0 @ m_np @ v0, rel=1e-12)


# ----------------------------------------------------------------- Newton law


def _with_law(text: str, law: str) -> str:
    return text.replace('h = "x*sin(u) - y*cos(u) + R + v"', f'h = "x*sin(u) - y*cos(u) + R + v"\n{law}')


def _disk_text() -> str:
    with open(derive.__path__[0] + "/models/bouncing_disk.toml") as fh:
        return fh.read()


def test_newton_e1_without_constraints_equals_energy_law() -> None:
    text = (
        _disk_text().split("[[guards.constraints]]")[0]
        + '\n[[symmetries]]\nname = "rotation"\ngenerator = { theta = "1" }\n'
    )
    energy = derive.loads(text)
    newton = derive.loads(_with_law(text, 'law = "newton"\nrestitution = 1'))
    a = derive_reset(energy, "table").qd_plus
    b = derive_reset(newton, "table").qd_plus
    assert sp.simplify(a - b) == sp.zeros(3, 1)


@pytest.mark.parametrize("e", [0.0, 0.5, 1.0])
def test_newton_law_with_constraints(e: float) -> None:
    model = derive.loads(_with_law(_disk_text(), f'law = "newton"\nrestitution = {e}'))
    law = derive_reset(model, "table")
    assert law.law == "newton"
    energy_law = DISK_LAW
    ev, ev_energy = ResetEvaluator(law, model.parameter_values), ResetEvaluator(energy_law, DISK.parameter_values)
    raw = RawModel(model, "table")
    p = np.array(model.parameter_values)
    for q, v, u, ud in sample_impacts(model, "table", 200, seed=31):
        res = ev(q, v, u, ud)
        assert res.status == OK and res.qd_plus is not None
        r = raw.at(q, u, ud, p)
        sigma = r.a @ v + r.b
        assert r.a @ res.qd_plus + r.b == pytest.approx(-e * sigma, rel=1e-11, abs=1e-12)
        assert np.all(np.abs(lift(r) @ res.qd_plus) <= 1e-11 * max(1.0, np.abs(v).max()))
        vp, _, _ = solve_impulse(r, v, restitution=e) if e > 0 else (res.qd_plus, 0, 0)
        np.testing.assert_allclose(res.qd_plus, vp, rtol=1e-10, atol=1e-10)
        # The energy law returns the constrained tangential energy to the rebound.
        other = ev_energy(q, v, u, ud)
        assert other.qd_plus is not None
        assert -(r.a @ other.qd_plus + r.b) >= -(r.a @ res.qd_plus + r.b) - 1e-12


# ----------------------------------------------------------------- bad input


def test_gram_singular_fails_at_derivation() -> None:
    x, y = sp.symbols("x y")
    xd, yd = sp.symbols("x_dot y_dot")
    # The guard's zero set is empty at the defaults, so validation only warns;
    # the form x dx + y dy is along dh = 2x dx + 2y dy and vanishes when lifted.
    model = ImpactModel("gram", [x, y], (xd**2 + yd**2) / 2, guards=[Guard("bowl", x**2 + y**2 + 1, ({x: x, y: y},))])
    assert any("no point of the zero set" in w for w in model.warnings)
    with pytest.raises(errors.ConstraintError) as info:
        derive_reset(model, "bowl")
    msg = str(info.value)
    assert "guard 'bowl'" in msg and "Gram matrix" in msg and "[[x, y]]" in msg


def test_not_approaching_reports_no_impact() -> None:
    ev = ResetEvaluator(DISK_LAW, DISK.parameter_values)
    for v in ([0.0, 1.0, 0.0], [0.0, 0.0, 5.0]):  # leaving, and tangential (grazing)
        res = ev([0.0, 0.1, 0.0], v, [0.0, 0.0], [0.0, 0.0])
        assert res.status == NO_IMPACT and res.qd_plus is None
        assert "no impact" in res.message
    # A table rising faster than the ball falls is an impact even for y_dot > 0.
    res = ev([0.0, 0.1, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0], [0.0, 1.0])
    assert res.status == OK and res.qd_plus is not None and res.qd_plus[1] > 1.0


def test_bad_state_reports_domain_or_raises() -> None:
    ev = ResetEvaluator(DISK_LAW, DISK.parameter_values)
    res = ev([0.0, np.inf, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert res.status == DOMAIN and "non-finite input q" in res.message and res.qd_plus is None
    with pytest.raises(ValueError, match="qd_minus: expected 3 values, got 2"):
        ev([0.0, 0.1, 0.0], [0.0, -1.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="u: expected 2 values, got 1"):
        ev([0.0, 0.1, 0.0], [0.0, -1.0, 0.0], [0.0], [0.0, 0.0])


def test_reset_law_records_inputs() -> None:
    law: ResetLaw = DISK_LAW
    assert law.kind == "constrained" and law.law == "energy"
    assert [s.name for s in law.args] == [
        "x", "y", "theta", "x_dot", "y_dot", "theta_dot", "u", "v", "u_dot", "v_dot", "m", "R", "I", "g",
    ]  # fmt: skip
    assert (
        sp.expand(law.guard_rate - ((S("x") * sp.cos(S("u")) + S("y") * sp.sin(S("u"))) * S("u_dot") + S("v_dot"))) == 0
    )


def test_remark1_criterion_is_eta_of_generator() -> None:
    """Paper 1, Remark 1 blames symmetry breaking on a non-invariant constraint distribution.

    The disk's distribution is invariant under theta-shifts (its coefficients do
    not depend on theta), yet J = I theta_dot changes.  The jump is
    J^+ - J^- = eps dh(xi_Q) + lam . eta_g(xi_Q) = lam . eta_g(xi_Q) for an
    invariant guard, so J is preserved for every impact iff eta_g(xi_Q) = 0.
    """
    (rot,) = DISK.symmetries
    assert all(sp.diff(c, S("theta")) == 0 for c in DISK.guards[0].constraints)  # D is theta-invariant
    sub = dict(zip(DISK.velocities, DISK_LAW.qd_plus, strict=True))
    jump = rot.momentum_map.xreplace(sub) - rot.momentum_map
    predicted = (DISK_LAW.lam.T * DISK_LAW.lifted_constraints * rot.generator)[0, 0]
    assert sp.simplify(jump - predicted) == 0
    assert (DISK_LAW.lifted_constraints * rot.generator)[0, 0] == S("R")  # eta_g(xi_Q) = R != 0

"""Newton's law with sticking (issue 12 §2): the verify reference solves the declared law, the
declared no-slip forms hold on the post-impact velocity, and what happens to the energy.

Models: a Newton ball, a disk on a rough floor (C grad h = 0) and a rod whose end strikes a
rough floor (C grad h != 0, where Newton with lifted forms used to let the contact point slip).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import derive
from derive.evaluate import OK, ResetEvaluator
from derive.impact import derive_reset
from verify.reference import Raw, RawModel, lift, reference_reset, sample_impacts, solve_impulse

BALL = """
name = "nball"
coordinates = ["y"]
lagrangian = "m/2*y_dot**2 - m*g*y"

[parameters]
m = 1.0
g = 9.81
e = 0.7

[[guards]]
name = "floor"
h = "-y"
law = "newton"
restitution = "e"
"""

DISK = """
name = "ndisk"
coordinates = ["x", "y", "theta"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) + I/2*theta_dot**2 - m*g*y"

[parameters]
m = 1.0
R = 0.1
I = 0.005
g = 9.81
e = 0.6

[[guards]]
name = "floor"
h = "R - y"
law = "{law}"
{restitution}

[[guards.constraints]]
x = "1"
theta = "R"
"""

#: A rod (centre x, y; angle theta; half-length l) whose end (x - l cos, y - l sin) strikes a
#: rough floor at height v (a control); the form is the end point's horizontal velocity.
ROD = """
name = "nrod"
coordinates = ["x", "y", "theta"]
{controls}
lagrangian = "m/2*(x_dot**2 + y_dot**2) + I/2*theta_dot**2 - m*g*y"

[parameters]
m = 1.0
l = 0.5
I = 0.0833
g = 9.81
e = {e}

[[guards]]
name = "floor"
h = "l*sin(theta) - y{floor}"
law = "newton"
restitution = "e"

[[guards.constraints]]
x = "1"
theta = "l*sin(theta)"
"""


def ball() -> derive.ImpactModel:
    return derive.loads(BALL)


def disk(law: str = "newton") -> derive.ImpactModel:
    rest = 'restitution = "e"' if law == "newton" else ""
    return derive.loads(DISK.format(law=law, restitution=rest))


def rod(e: float = 0.5, moving: bool = False) -> derive.ImpactModel:
    return derive.loads(ROD.format(e=e, controls='controls = ["v"]' if moving else "", floor=" + v" if moving else ""))


def _scale(v: np.ndarray) -> float:
    return max(1.0, float(np.abs(v).max()))


# ------------------------------------------------------------- task 1: verify's reference


def _agreement(model: derive.ImpactModel, n_states: int = 30) -> list:
    from impactgen.runtime import codegen
    from verify.agreement import check_model
    from verify.agreement_core import compiled

    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / model.name
        codegen.write_atomic(codegen.render(model), d)
        return check_model(model, d, compiled(d), n_states=n_states)


def _needs_cc() -> None:
    from impactgen.runtime.cbuild import compiler

    if compiler() is None:
        pytest.skip("no C compiler on this machine (CI always has one)")


@pytest.mark.parametrize("make", [ball, disk, rod], ids=["ball", "rough-disk", "rough-rod"])
def test_verify_agreement_passes_for_newton_guards(make: object) -> None:
    """`impactgen verify`'s agreement check (verify.agreement.check_model) on Newton-guard models."""
    _needs_cc()
    model = make()  # type: ignore[operator]
    recs = _agreement(model)
    assert any(r.function.endswith("_reset") for r in recs)
    assert all(r.ok for r in recs), [r.as_dict() for r in recs if not r.ok]


@pytest.mark.parametrize("make", [ball, disk, rod], ids=["ball", "rough-disk", "rough-rod"])
def test_verify_reference_discriminates_the_law(make: object, monkeypatch: pytest.MonkeyPatch) -> None:
    """With the reference's law swapped to the energy law, the same check fails (reset and Poincaré)."""
    _needs_cc()
    model = make()  # type: ignore[operator]
    monkeypatch.setattr(RawModel, "restitution", lambda self, p: None)
    recs = _agreement(model)
    failed = {r.function for r in recs if not r.ok}
    assert f"{model.name}_floor_reset" in failed
    if model.name != "nrod":  # the rod's flight is not closed form: it has no Poincaré map spec
        assert f"{model.name}_floor_poincare" in failed


def test_reference_follows_the_declared_law() -> None:
    """reference_reset solves Newton for a Newton guard and the energy balance for an energy guard."""
    for model, e in ((disk("newton"), 0.6), (disk("energy"), None)):
        raw = RawModel(model, "floor")
        p = np.array(model.parameter_values)
        assert raw.restitution(p) == e
        ev = ResetEvaluator(derive_reset(model, "floor"), p)
        for q, v, u, ud in sample_impacts(model, "floor", 20, seed=3):
            vp, _, _ = reference_reset(raw, q, v, u, ud, p)
            res = ev(q, v, u, ud)
            assert res.qd_plus is not None
            np.testing.assert_allclose(vp, res.qd_plus, rtol=1e-10, atol=1e-10)


# ------------------------------------------------------------ task 2: Newton with sticking


def _old_newton(r: Raw, v: np.ndarray, e: float) -> np.ndarray:
    """The previous Newton law: C_g q_dot^+ = 0 with the lifted forms, eps = -(1 + e) sigma / gamma."""
    grad = np.linalg.solve(r.mass, r.a)
    gamma = r.a @ grad
    cg = lift(r)
    z = np.linalg.solve(r.mass, cg.T)
    lam = -np.linalg.solve(cg @ z, cg @ v)
    eps = -(1 + e) * (r.a @ v + r.b) / gamma
    return v + eps * grad + z @ lam


@pytest.mark.parametrize("e", [0.0, 0.5, 1.0])
def test_rod_on_rough_floor_does_not_slip(e: float) -> None:
    """Zero contact-point slip after impact, Newton's normal rule, and the generic raw solve."""
    model = rod(e)
    law = derive_reset(model, "floor")
    ev = ResetEvaluator(law, model.parameter_values)
    raw = RawModel(model, "floor")
    p = np.array(model.parameter_values)
    slip_old = 0.0
    for q, v, u, ud in sample_impacts(model, "floor", 60, seed=5):
        res = ev(q, v, u, ud)
        assert res.status == OK and res.qd_plus is not None and res.eps is not None and res.lam is not None
        r = raw.at(q, u, ud, p)
        sigma = r.a @ v + r.b
        vp = res.qd_plus
        # The end's horizontal velocity x_dot + l sin(theta) theta_dot vanishes after impact.
        assert abs(vp[0] + 0.5 * np.sin(q[2]) * vp[2]) <= 1e-12 * _scale(v)
        assert np.max(np.abs(r.forms @ vp)) <= 1e-12 * _scale(v)
        assert r.a @ vp + r.b == pytest.approx(-e * sigma, rel=1e-11, abs=1e-12 * _scale(v))
        ref, eps, lam = solve_impulse(r, v, restitution=e)
        np.testing.assert_allclose(vp, ref, rtol=1e-10, atol=1e-10 * _scale(v))
        np.testing.assert_allclose([res.eps, *res.lam], [eps, *lam], rtol=1e-9, atol=1e-10 * _scale(v))
        slip_old = max(slip_old, float(np.max(np.abs(r.forms @ _old_newton(r, v, e)))))
    # The previous law (lifted forms) let the end slip whenever e sigma^- != 0.
    assert (slip_old > 1e-2) == (e > 0)


def test_raw_and_lifted_impulse_rows_give_the_same_law() -> None:
    """[a; C] and [a; C_g] span the same space: q_dot^+ and lam agree, eps_raw = eps - (c . lam)/gamma."""
    for model in (rod(0.5), rod(0.8, moving=True), disk()):
        raw = RawModel(model, "floor")
        p = np.array(model.parameter_values)
        e = raw.restitution(p)
        assert e is not None
        for q, v, u, ud in sample_impacts(model, "floor", 40, seed=7):
            r = raw.at(q, u, ud, p)
            v1, eps1, lam1 = solve_impulse(r, v, e, rows="lifted")
            v2, eps2, lam2 = solve_impulse(r, v, e, rows="raw")
            grad = np.linalg.solve(r.mass, r.a)
            c = r.forms @ grad
            np.testing.assert_allclose(v1, v2, rtol=1e-10, atol=1e-10 * _scale(v))
            np.testing.assert_allclose(lam1, lam2, rtol=1e-9, atol=1e-10 * _scale(v))
            assert eps2 == pytest.approx(eps1 - c @ lam1 / (r.a @ grad), rel=1e-9, abs=1e-10 * _scale(v))


def test_e0_agrees_with_the_previous_law_on_a_stationary_guard() -> None:
    model = rod(0.0)
    ev = ResetEvaluator(derive_reset(model, "floor"), model.parameter_values)
    raw = RawModel(model, "floor")
    p = np.array(model.parameter_values)
    for q, v, u, ud in sample_impacts(model, "floor", 100, seed=9):
        res = ev(q, v, u, ud)
        assert res.qd_plus is not None
        np.testing.assert_allclose(res.qd_plus, _old_newton(raw.at(q, u, ud, p), v, 0.0), rtol=1e-11, atol=1e-11)


def test_moving_rough_floor() -> None:
    """With a moving floor (b != 0) the raw form still holds; at e = 0 the law differs from the
    previous one by M^-1 C_g^T G^-1 c b / gamma (the module docstring)."""
    for e in (0.0, 0.7):
        model = rod(e, moving=True)
        ev = ResetEvaluator(derive_reset(model, "floor"), model.parameter_values)
        raw = RawModel(model, "floor")
        p = np.array(model.parameter_values)
        for q, v, u, ud in sample_impacts(model, "floor", 40, seed=13):
            res = ev(q, v, u, ud)
            assert res.status == OK and res.qd_plus is not None
            r = raw.at(q, u, ud, p)
            np.testing.assert_allclose(res.qd_plus, solve_impulse(r, v, e)[0], rtol=1e-10, atol=1e-10 * _scale(v))
            assert np.max(np.abs(r.forms @ res.qd_plus)) <= 1e-12 * _scale(v)
            grad = np.linalg.solve(r.mass, r.a)
            gamma = r.a @ grad
            cg = lift(r)
            z = np.linalg.solve(r.mass, cg.T)
            c = r.forms @ grad
            shift = z @ np.linalg.solve(cg @ z, c) * (e * (r.a @ v + r.b) + r.b) / gamma
            np.testing.assert_allclose(res.qd_plus - _old_newton(r, v, e), shift, rtol=1e-9, atol=1e-11 * _scale(v))


def test_disk_newton_law_is_the_lifted_forms_law_where_c_vanishes() -> None:
    """C grad h = 0 (the disk): the sticking law is the lifted-forms law, in closed form."""
    law = derive_reset(disk(), "floor")
    x_dot, y_dot, th_dot = (sp.Symbol(n, real=True) for n in ("x_dot", "y_dot", "theta_dot"))
    m, big_r, inertia, e = (sp.Symbol(n, real=True) for n in ("m", "R", "I", "e"))
    lam = -(x_dot + big_r * th_dot) / (1 / m + big_r**2 / inertia)
    expected = sp.Matrix([x_dot + lam / m, y_dot - (1 + e) * y_dot, th_dot + big_r * lam / inertia])
    assert sp.simplify(law.qd_plus - expected) == sp.zeros(3, 1)


# ----------------------------------------------------------------------------- energy


def _energy_bound(r: Raw, sigma: float, e: float) -> tuple[float, float]:
    """(largest E^+ - E^- over the states of this configuration with this sigma^-, threshold e*)."""
    grad = np.linalg.solve(r.mass, r.a)
    gamma = float(r.a @ grad)
    c = r.forms @ grad
    g0 = r.forms @ np.linalg.solve(r.mass, r.forms.T)
    kappa = float(c @ np.linalg.solve(g0, c))
    return 0.5 * sigma**2 * (e**2 / (gamma - kappa) - 1 / gamma), float(np.sqrt(1 - kappa / gamma))


@pytest.mark.parametrize("e", [0.0, 0.3, 0.6, 0.9, 1.0])
def test_energy_of_newton_with_sticking(e: float) -> None:
    """Random approaching states of the rod: E^+ - E^- never exceeds 1/2 sigma^2 (e^2/(gamma - kappa) - 1/gamma),
    which is attained; so no state gains energy iff e <= e* = sqrt(1 - kappa/gamma).  For e near 1 some do."""
    model = rod(e)
    ev = ResetEvaluator(derive_reset(model, "floor"), model.parameter_values)
    raw = RawModel(model, "floor")
    p = np.array(model.parameter_values)
    gained = 0
    below_threshold = 0
    states = sample_impacts(model, "floor", 300, seed=17)
    for q, v, u, ud in states:
        res = ev(q, v, u, ud)
        assert res.qd_plus is not None
        r = raw.at(q, u, ud, p)
        de = raw.energy(q, res.qd_plus, p) - raw.energy(q, v, p)
        bound, e_star = _energy_bound(r, float(r.a @ v), e)
        assert de <= bound + 1e-10 * _scale(v) ** 2
        if e <= e_star:
            below_threshold += 1
            assert de <= 1e-10 * _scale(v) ** 2
        gained += de > 1e-10 * _scale(v) ** 2
    if e <= 0.6:
        assert gained == 0 and below_threshold == len(states)
    if e == 1.0:
        assert gained > 0 and below_threshold == 0


def test_energy_bound_is_attained() -> None:
    """The worst state of a configuration, q_dot^- = sigma^- grad h / gamma, gains exactly the bound
    (for e = 1 a positive amount)."""
    model = rod(1.0)
    ev = ResetEvaluator(derive_reset(model, "floor"), model.parameter_values)
    raw = RawModel(model, "floor")
    p = np.array(model.parameter_values)
    q = np.array([0.0, 0.5 * np.sin(0.6), 0.6])  # the end on the floor, theta = 0.6
    r = raw.at(q, np.zeros(0), np.zeros(0), p)
    grad = np.linalg.solve(r.mass, r.a)
    sigma = 1.0
    # The worst state: along grad h (M-orthogonal to ker dh), where C q_dot^- = c sigma / gamma minimises E^-.
    v = sigma * grad / (r.a @ grad)
    res = ev(q, v)
    assert res.qd_plus is not None
    de = raw.energy(q, res.qd_plus, p) - raw.energy(q, v, p)
    bound, _ = _energy_bound(r, sigma, 1.0)
    assert de == pytest.approx(bound, rel=1e-10) and de > 0


@pytest.mark.parametrize("e", [0.0, 0.5, 1.0])
def test_disk_newton_with_sticking_never_gains_energy(e: float) -> None:
    """C grad h = 0 (kappa = 0, e* = 1): every e <= 1 dissipates on every state."""
    model = derive.loads(DISK.format(law="newton", restitution=f"restitution = {e}"))
    ev = ResetEvaluator(derive_reset(model, "floor"), model.parameter_values)
    raw = RawModel(model, "floor")
    p = np.array(model.parameter_values)
    for q, v, u, ud in sample_impacts(model, "floor", 200, seed=19):
        res = ev(q, v, u, ud)
        assert res.qd_plus is not None
        assert raw.energy(q, res.qd_plus, p) - raw.energy(q, v, p) <= 1e-12 * _scale(v) ** 2


def test_energy_law_leaves_a_rough_floor_faster_newton_does_not() -> None:
    """Paper 1's energy law (eq. 9) returns the spin energy removed by the rolling constraint to the
    normal rebound: |sigma^+| = sqrt(sigma^-^2 + gamma Q) > sigma^-; Newton with e = 1 keeps sigma^-."""
    energy = ResetEvaluator(derive_reset(disk("energy"), "floor"), disk("energy").parameter_values)
    newton_model = derive.loads(DISK.format(law="newton", restitution="restitution = 1"))
    newton = ResetEvaluator(derive_reset(newton_model, "floor"), newton_model.parameter_values)
    q, v = np.array([0.0, 0.1, 0.0]), np.array([0.0, -1.0, 20.0])  # falling at 1 m/s, spinning at 20 rad/s
    a, b = energy(q, v), newton(q, v)
    assert a.qd_plus is not None and b.qd_plus is not None
    assert a.qd_plus[1] == pytest.approx(np.sqrt(1 + (0.1 * 20) ** 2 * 0.005 / (0.005 + 0.01)), rel=1e-12)
    assert a.qd_plus[1] > 1.0 and b.qd_plus[1] == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(a.qd_plus[[0, 2]], b.qd_plus[[0, 2]], rtol=1e-12)

"""The Lagrangian core against sympy.physics.mechanics and against ODE integration."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from sympy.physics.mechanics import LagrangesMethod, dynamicsymbols

import derive
from derive.expr import real_symbol
from derive.model import ImpactModel
from derive.zoo import n_link_pendulum


def _models() -> list[ImpactModel]:
    return [derive.load_builtin(n) for n in derive.builtin_names()] + [n_link_pendulum(n) for n in (2, 3, 4)]


MODELS = _models()


def _lagranges_method(model: ImpactModel) -> tuple[sp.Matrix, sp.Matrix]:
    """Mass matrix and forcing from sympy.physics.mechanics, back in impactgen's symbols."""
    t = dynamicsymbols._t
    qt = [dynamicsymbols(q.name + "_t") for q in model.coordinates]
    to_t = {q: f for q, f in zip(model.coordinates, qt, strict=True)}
    to_t.update({v: f.diff(t) for v, f in zip(model.velocities, qt, strict=True)})
    lm = LagrangesMethod(model.lagrangian.xreplace(to_t), qt)
    lm.form_lagranges_equations()
    back = {f.diff(t): v for v, f in zip(model.velocities, qt, strict=True)}
    back_q = dict(zip(qt, model.coordinates, strict=True))
    mass = lm.mass_matrix.xreplace(back).xreplace(back_q)
    forcing = lm.forcing.xreplace(back).xreplace(back_q)
    return mass, forcing


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_equations_match_lagranges_method(model: ImpactModel) -> None:
    mass, forcing = _lagranges_method(model)
    mech = model.mechanics
    # impactgen tidies M's entries by sin^2 = 1 - cos^2 (derive.mechanics.tidy_mass_entry):
    # SymPy's own trigsimp of the difference is the exact check.
    assert sp.expand(sp.Matrix(mech.mass_matrix) - mass).applyfunc(sp.trigsimp) == sp.zeros(*mass.shape)
    assert sp.expand(sp.Matrix(mech.forcing) - forcing) == sp.zeros(*forcing.shape)
    # And numerically, as an independent reading of the same comparison.
    args = [*model.coordinates, *model.velocities, *model.parameters]
    ours = sp.lambdify(args, sp.Matrix.hstack(mech.mass_matrix, mech.forcing))
    theirs = sp.lambdify(args, sp.Matrix.hstack(mass, forcing))
    rng = np.random.default_rng(7)
    for _ in range(50):
        vals = [*rng.uniform(-2, 2, 2 * len(model.coordinates)), *model.parameter_values]
        np.testing.assert_allclose(ours(*vals), theirs(*vals), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_eom_residual_vanishes_on_accelerations(model: ImpactModel) -> None:
    mech = model.mechanics
    acc = mech.accelerations
    if acc is None:
        assert len(model.coordinates) > 3 and not mech.mass_matrix.is_diagonal()
        return
    res = mech.eom_residual(list(acc))
    args = [*model.coordinates, *model.velocities, *model.parameters]
    f = sp.lambdify(args, res)
    rng = np.random.default_rng(3)
    for _ in range(20):
        vals = [*rng.uniform(-2, 2, 2 * len(model.coordinates)), *model.parameter_values]
        assert np.max(np.abs(f(*vals))) < 1e-10


@pytest.mark.parametrize("n", [2, 3, 4])
def test_pendulum_flow_conserves_energy(n: int) -> None:
    """Integrate M q'' = F with SciPy (numerical solve of M) and check E is conserved."""
    model = n_link_pendulum(n)
    mech = model.mechanics
    args = [*model.coordinates, *model.velocities, *model.parameters]
    mf = sp.lambdify(args, sp.Matrix.hstack(mech.mass_matrix, mech.forcing))
    ef = sp.lambdify(args, mech.energy)
    p = model.parameter_values

    def rhs(_t: float, s: np.ndarray) -> np.ndarray:
        a = np.asarray(mf(*s, *p), dtype=float)
        return np.concatenate([s[n:], np.linalg.solve(a[:, :n], a[:, n])])

    s0 = np.concatenate([np.linspace(0.3, 0.9, n), np.linspace(-0.5, 0.5, n)])
    sol = solve_ivp(rhs, (0, 3), s0, rtol=1e-11, atol=1e-12)
    assert sol.success
    e = [ef(*s, *p) for s in sol.y.T]
    assert max(e) - min(e) < 1e-8 * max(1.0, abs(e[0]))


def test_disk_momentum_map_is_I_theta_dot() -> None:
    """Paper 1, Example 1: J = I theta_dot, A = theta_dot."""
    for name in ("bouncing_disk", "disk_on_parabola_vertical"):
        (rot,) = derive.load_builtin(name).symmetries
        inertia, thd = real_symbol("I"), real_symbol("theta_dot")
        assert rot.momentum_map == inertia * thd
        assert rot.locked_inertia == inertia
        assert rot.connection == thd
        assert rot.lagrangian_variation == 0
        assert dict(rot.guard_variations) == {"table" if name == "bouncing_disk" else "surface": 0}


def test_translation_symmetry_of_a_free_particle() -> None:
    """A second symmetry case: x-translation of the wedge ball, J = x_dot, not guard-invariant."""
    text = """name = "ball"
coordinates = ["x", "y"]
lagrangian = "m*(x_dot**2 + y_dot**2)/2 - m*g*y"
[parameters]
m = 2.0
g = 9.81
[[guards]]
name = "floor"
h = "-y"
[[guards]]
name = "wall"
h = "x - 1"
[[symmetries]]
name = "shift"
generator = { x = "1" }
"""
    model = derive.loads(text)
    (shift,) = model.symmetries
    m, xd = real_symbol("m"), real_symbol("x_dot")
    assert shift.momentum_map == m * xd
    assert shift.connection == xd
    assert model.invariance["shift"] == {"lagrangian": True, "floor": True, "wall": False}


def test_rotation_symmetry_with_configuration_dependent_generator() -> None:
    """Rotation about the origin of a central-force particle: J = x y_dot - y x_dot."""
    text = """name = "central"
coordinates = ["x", "y"]
lagrangian = "(x_dot**2 + y_dot**2)/2 - k*(x**2 + y**2)/2"
[parameters]
k = 1.0
[[guards]]
name = "ring"
h = "x**2 + y**2 - 4"
[[symmetries]]
name = "rotation"
generator = { x = "-y", y = "x" }
"""
    model = derive.loads(text)
    (rot,) = model.symmetries
    x, y, xd, yd = (real_symbol(n) for n in ["x", "y", "x_dot", "y_dot"])
    assert sp.expand(rot.momentum_map - (x * yd - y * xd)) == 0
    assert sp.expand(rot.locked_inertia - (x**2 + y**2)) == 0
    assert sp.expand(rot.lagrangian_variation) == 0
    assert model.invariance["rotation"] == {"lagrangian": True, "ring": True}
    assert model.warnings == []


def test_energy_and_potential() -> None:
    m = derive.load_builtin("bouncing_disk")
    mass, g, y, inertia = (real_symbol(n) for n in ["m", "g", "y", "I"])
    xd, yd, thd = (real_symbol(n) for n in ["x_dot", "y_dot", "theta_dot"])
    assert m.mechanics.potential == mass * g * y
    assert sp.expand(m.mechanics.energy - (mass * (xd**2 + yd**2) / 2 + inertia * thd**2 / 2 + mass * g * y)) == 0
    assert m.mechanics.mass_is_constant
    assert not n_link_pendulum(2).mechanics.mass_is_constant


def test_mass_matrix_entries_are_tidied_once() -> None:
    """Issue 15 §1: each entry of M is tidied once.  A pendulum chain's diagonal entries, written
    by the user as sums of sin^2 and cos^2 of the same angle, come out as constants; the tidy never
    grows an entry, and leaves entries without a power of a sine alone (the same object)."""
    from derive.mechanics import tidy_mass_entry
    from derive.size import dag_ops

    model = n_link_pendulum(4)
    m = model.mechanics.mass_matrix
    assert all(not m[i, i].free_symbols & set(model.coordinates) for i in range(4))
    raw = sp.hessian(model.lagrangian, model.velocities)
    for i in range(4):
        for j in range(4):
            assert dag_ops([m[i, j]]) <= dag_ops([raw[i, j]])
            assert sp.trigsimp(sp.expand(m[i, j] - raw[i, j])) == 0
    x, y = real_symbol("x"), real_symbol("y")
    plain = x * sp.cos(y) ** 2 + sp.sin(y)
    assert tidy_mass_entry(plain) is plain
    assert tidy_mass_entry(x * sp.sin(y) ** 2 + x * sp.cos(y) ** 2) == x
    # sin^3 keeps one sine: x (sin^3 + sin cos^2) = x sin.
    assert tidy_mass_entry(x * sp.sin(y) ** 3 + x * sp.sin(y) * sp.cos(y) ** 2) == x * sp.sin(y)
    # Bounded: a power of a sum above TIDY_MAX_SUM_POWER is not expanded.
    big = (x + sp.sin(y) ** 2) ** 9 + sp.cos(y) ** 2
    assert tidy_mass_entry(big) is big


def test_mass_matrix_from_the_velocity_jacobians() -> None:
    """Issue 15 §1: M = sum_k 2 c_k J_k^T J_k where T is written as squared velocity components
    (derive.mechanics.jacobian_mass_matrix), against SymPy's Hessian of L; products of two linear
    forms count too; a term of another shape leaves the Hessian to natural_split."""
    from derive.mechanics import jacobian_mass_matrix, natural_split

    q, r, m, c = (real_symbol(s) for s in ("q", "r", "m", "c"))
    qd, rd = real_symbol("q_dot"), real_symbol("r_dot")
    lag = m / 2 * ((r * sp.cos(q) * qd + sp.sin(q) * rd) ** 2 + (rd * sp.cos(q) - r * sp.sin(q) * qd) ** 2)
    lag += c * qd * (rd + qd * sp.cos(q)) + 3 * qd - m * r
    formed = jacobian_mass_matrix(lag, [qd, rd])
    assert formed is not None
    mass, b = formed
    hess = sp.hessian(lag, [qd, rd])
    assert (sp.expand(mass - hess)).applyfunc(sp.trigsimp) == sp.zeros(2, 2)
    assert list(b) == [3, 0]
    tidied, potential, linear = natural_split(lag, [qd, rd])
    assert sp.simplify(tidied[1, 1] - m) == 0 and potential == m * r and list(linear) == [3, 0]
    # Not a sum of squared linear forms: None (the Hessian path then reports what is wrong).
    assert jacobian_mass_matrix(qd**2 * rd, [qd, rd]) is None
    assert jacobian_mass_matrix(qd**4, [qd, rd]) is None
    assert jacobian_mass_matrix((qd + 1) ** 2, [qd, rd]) is None
    # Every built-in and corpus model is written this way, and agrees with the Hessian.
    for model in MODELS:
        formed = jacobian_mass_matrix(model.lagrangian, model.velocities)
        assert formed is not None, model.name
        diff = sp.expand(formed[0] - sp.hessian(model.lagrangian, model.velocities))
        assert diff.applyfunc(sp.trigsimp) == sp.zeros(*diff.shape), model.name


def test_mass_matrix_tidy_is_bounded() -> None:
    """A product of many sums (2^14 terms expanded) is left alone, not multiplied out."""
    from derive.mechanics import TIDY_MAX_TERMS, _expanded_terms, tidy_mass_entry

    xs = [real_symbol(f"x{i}") for i in range(14)]
    y = real_symbol("y")
    prod = sp.Mul(*(x + sp.sin(y) ** 2 for x in xs))
    assert _expanded_terms(prod) == 2**14 > TIDY_MAX_TERMS
    assert tidy_mass_entry(prod) is prod
    assert _expanded_terms((xs[0] + xs[1]) ** 3 * (xs[2] + 1)) == 16

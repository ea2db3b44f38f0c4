"""Forces and damping in flight (issue 16 §1): ``[forces]`` (generalised forces Q_a(q, q_dot, p))
and ``dissipation`` (a Rayleigh function R = 1/2 q_dot^T D(q) q_dot), on field models beyond the
papers: a pendulum with joint damping and a motor torque against a wall, a van der Pol oscillator
striking a stop (a self-excited limit cycle), a ball with quadratic air drag on a floor
(tests/models/), and a ball in a constant wind (a closed-form flight with a force).

Independent checks: every right-hand side below is written out by hand from the physics (not
from impactgen's mechanics); SciPy's DOP853 with events integrates it; the energy balance
E(z1) - E(z0) = integral of q_dot^T Q dt comes from SciPy integrating the hand-written power
alongside; the van der Pol limit cycle's fixed point and multiplier come from SciPy's root
finder on the hand-written return map and central differences of it; the wind's closed-form
Poincaré map is checked against its hand-derived formula.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import derive
from derive.errors import ForceError, NumericRangeError, SchemaError, UnknownNameError
from derive.flight import is_ballistic
from derive.orbits import find_periodic_orbit
from impactgen.runtime import codegen, compiled
from impactgen.runtime.cbuild import compiler
from tests.paths import TESTS
from verify.agreement_core import casadi_module

MODELS = TESTS / "models"
OK = codegen.STATUS["IMPACTGEN_OK"]
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")

WIND = """
name = "ball_in_wind"
description = "a point mass in a constant wind force w along x, bouncing elastically on the floor y = 0"
coordinates = ["x", "y"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) - m*g*y"
[parameters]
m = 2.0
g = 9.81
w = 0.7
[forces]
x = "w"
[[guards]]
name = "floor"
h = "-y"
"""


def _load(name: str) -> derive.ImpactModel:
    return derive.load(MODELS / f"{name}.toml")


def _by_hand(name: str, p: dict[str, float]) -> tuple[Any, Any, Any, float | None]:
    """(rhs(z), power(z), guard h(z), Newton restitution or None), written from the physics."""
    if name == "damped_pendulum_wall":
        m, length, g, c, tau, a = (p[k] for k in ("m", "l", "g", "c", "tau", "a"))

        def rhs(z: np.ndarray) -> np.ndarray:
            th, w = z
            return np.array([w, (tau - c * w - m * g * length * math.sin(th)) / (m * length**2)])

        return rhs, lambda z: z[1] * (tau - c * z[1]), lambda z: z[0] - a, p["e"]
    if name == "vdp_wall":
        m, k, mu, a = (p[s] for s in ("m", "k", "mu", "a"))

        def rhs(z: np.ndarray) -> np.ndarray:
            x, v = z
            return np.array([v, (-k * x + mu * (1 - x * x) * v) / m])

        return rhs, lambda z: mu * (1 - z[0] ** 2) * z[1] ** 2, lambda z: z[0] - a, p["e"]
    if name == "ball_drag_floor":
        m, g, k = p["m"], p["g"], p["k"]

        def rhs(z: np.ndarray) -> np.ndarray:
            _, _, vx, vy = z
            s = math.hypot(vx, vy)
            return np.array([vx, vy, -k * s * vx / m, -g - k * s * vy / m])

        return rhs, lambda z: -k * math.hypot(z[2], z[3]) ** 3, lambda z: -z[1], None
    raise KeyError(name)


FIELD = ["damped_pendulum_wall", "vdp_wall", "ball_drag_floor"]


def _params(model: derive.ImpactModel) -> dict[str, float]:
    return {s.name: v for s, v in model.defaults.items()}


def _scipy_flight(
    rhs: Callable[[np.ndarray], np.ndarray],
    guard: Callable[[np.ndarray], float],
    z0: np.ndarray,
    t_max: float = 20.0,
    power: Callable[[np.ndarray], float] | None = None,
) -> tuple[float, np.ndarray, float] | None:
    """First upward zero of the guard after leaving it: (t, z, work) by DOP853 at 1e-13."""

    def f(_t: float, y: np.ndarray) -> np.ndarray:
        z = y[:-1]
        return np.concatenate([rhs(z), [power(z) if power is not None else 0.0]])

    def ev(_t: float, y: np.ndarray) -> float:
        return float(guard(y[:-1]))

    ev.terminal, ev.direction = True, 1  # type: ignore[attr-defined]
    y0 = np.concatenate([z0, [0.0]])
    sol = solve_ivp(f, (0.0, t_max), y0, method="DOP853", rtol=1e-13, atol=1e-13, events=[ev])
    if not sol.t_events[0].size:
        return None
    y = sol.y_events[0][0]
    return float(sol.t_events[0][0]), y[:-1], float(y[-1])


def _hit(
    rhs: Callable[[np.ndarray], np.ndarray], guard: Callable[[np.ndarray], float], z0: np.ndarray
) -> tuple[float, np.ndarray, float]:
    """:func:`_scipy_flight` where the flight must reach the guard."""
    ref = _scipy_flight(rhs, guard, z0)
    assert ref is not None, f"SciPy's flight from {z0} does not reach the guard"
    return ref


# ------------------------------------------------------------------ the file format and validation

GOOD = (MODELS / "damped_pendulum_wall.toml").read_text()


@pytest.mark.parametrize(
    ("edit", "error", "fragment"),
    [
        (('dissipation = "c/2*th_dot**2"', 'dissipation = "-c/2*th_dot**2"'), ForceError, "not positive semi-"),
        (('dissipation = "c/2*th_dot**2"', 'dissipation = "c*th_dot"'), ForceError, "degree 0 or 1"),
        (('dissipation = "c/2*th_dot**2"', 'dissipation = "c*th_dot**2 + 1"'), ForceError, "degree 0 or 1"),
        (('dissipation = "c/2*th_dot**2"', 'dissipation = "c*th_dot**4"'), ForceError, "not a quadratic form"),
        (('dissipation = "c/2*th_dot**2"', 'dissipation = "c*cos(th_dot)"'), ForceError, "not a polynomial"),
        (('dissipation = "c/2*th_dot**2"', 'dissipation = "c*th**2"'), ForceError, "does not depend on the velocities"),
        (('dissipation = "c/2*th_dot**2"', "dissipation = true"), SchemaError, "expected an expression string"),
        (('th = "tau"', 'phi = "tau"'), ForceError, "unknown coordinate 'phi'"),
        (('dissipation = "c/2*th_dot**2"', 'dissipation = "c*cos(t)*th_dot**2"'), UnknownNameError, "time-dependent"),
        (('th = "tau"', 'th = "u_dot"'), UnknownNameError, "unknown name 'u_dot'"),
        (('th = "tau"', 'th = "log(-1 - th**2)"'), NumericRangeError, "not finite real numbers at any of 12"),
        (('[forces]\nth = "tau"\n', ""), None, None),
    ],
)
def test_bad_forces_are_named(edit: tuple[str, str], error: type | None, fragment: str | None) -> None:
    text = GOOD.replace(*edit)
    assert text != GOOD
    if error is None:  # forces not a table
        text = text.replace('name = "damped_pendulum_wall"', 'name = "damped_pendulum_wall"\nforces = 3')
        error, fragment = SchemaError, "expected a table of coordinate = force expression"
    with pytest.raises(error) as info:
        derive.loads(text)
    assert fragment is not None and fragment in str(info.value), str(info.value)
    assert isinstance(info.value, derive.ModelError)


def test_models_without_forces_keep_their_hash() -> None:
    """``forces`` and ``dissipation`` enter the canonical form only when present (the built-in
    models' generated code and caches stay valid); they change the hash when present."""
    bare = GOOD.replace('dissipation = "c/2*th_dot**2"\n', "").replace('[forces]\nth = "tau"\n', "")
    plain = derive.loads(bare)
    assert "forces" not in plain.canonical() and "dissipation" not in plain.canonical()
    assert plain.mechanics.is_conservative
    damped = derive.loads(GOOD)
    assert damped.hash != plain.hash
    assert derive.loads(bare.replace("[parameters]", '[forces]\nth = "0"\n[parameters]')).hash == plain.hash


@pytest.mark.parametrize("name", FIELD)
def test_equations_of_motion_by_hand(name: str) -> None:
    """M q_ddot = F with F = -c - grad V + Q_a - D q_dot, against the hand-written accelerations at
    random states; dE/dt = q_dot^T Q against the hand-written power."""
    model = _load(name)
    mech = model.mechanics
    assert not mech.is_conservative
    rhs, power, _, _ = _by_hand(name, _params(model))
    n = len(model.coordinates)
    args = [*model.coordinates, *model.velocities, *model.parameters]
    mf = sp.lambdify(args, [sp.Matrix(mech.mass_matrix), sp.Matrix(mech.forcing), mech.power])
    rng = np.random.default_rng(1)
    for _ in range(20):
        z = rng.uniform(-1.5, 1.5, 2 * n)
        m_, f_, pw = mf(*z, *model.parameter_values)
        acc = np.linalg.solve(np.asarray(m_, float), np.asarray(f_, float).ravel())
        np.testing.assert_allclose(acc, rhs(z)[n:], rtol=1e-13, atol=1e-13)
        assert abs(float(pw) - power(z)) <= 1e-13 * (1 + abs(power(z)))


def test_constant_force_keeps_the_closed_form_flight() -> None:
    """A constant force keeps the flow polynomial; a state-dependent one makes it numerical."""
    wind = derive.loads(WIND)
    assert is_ballistic(wind) and not wind.mechanics.is_conservative
    assert not is_ballistic(_load("ball_drag_floor"))


# ------------------------------------------------------------------------- flights in C and Python


@needs_cc
@pytest.mark.parametrize("name", FIELD)
def test_c_flight_against_scipy_and_the_energy_balance(name: str) -> None:
    """The generated C flight (DOP853, events) against SciPy on the hand-written equations: impact
    time and state to 1e-9; and E(z1) - E(z0) equals the work of Q along the flight (1e-9)."""
    model = _load(name)
    lib = compiled.library(model)
    p = np.array(model.parameter_values)
    rhs, power, guard, _ = _by_hand(name, _params(model))
    n = len(model.coordinates)
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(40):
        if name == "ball_drag_floor":
            z0 = np.array([rng.uniform(-1, 1), rng.uniform(0.1, 2.0), rng.normal(), rng.normal()])
        else:
            a = _params(model)["a"]
            z0 = np.array([rng.uniform(-1.0, a - 0.05), rng.normal(scale=2.0)])
        ref = _scipy_flight(rhs, guard, z0, power=power)
        c = lib.call(f"{model.name}_flight", z0[:n], z0[n:], [], p)
        if ref is None:
            continue
        t_ref, z_ref, work = ref
        assert c.status == OK, (z0, c)
        assert abs(c.outputs["t_hit"][0] - t_ref) <= 1e-9 * (1 + t_ref)
        z1 = np.concatenate([c.outputs["q1"], c.outputs["qd1"]])
        assert np.max(np.abs(z1 - z_ref)) <= 1e-9 * (1 + np.max(np.abs(z_ref)))
        e0 = lib.call(f"{model.name}_energy", z0[:n], z0[n:], p).outputs["E"][0]
        e1 = lib.call(f"{model.name}_energy", z1[:n], z1[n:], p).outputs["E"][0]
        assert abs((e1 - e0) - work) <= 1e-9 * (1 + abs(e0))
        assert abs(work) > 1e-6  # the forces act: energy is not conserved
        compared += 1
        if compared == 8:
            break
    assert compared >= 4, f"only {compared} flights of {name} reached the guard"


@pytest.mark.parametrize("name", FIELD)
def test_python_flight_against_scipy(name: str) -> None:
    """The Python flight (derive.poincare.FlightEvaluator, the fallback without a compiler)."""
    from derive.poincare import FlightEvaluator

    model = _load(name)
    fe = FlightEvaluator(model)
    p = np.array(model.parameter_values)
    rhs, _, guard, _ = _by_hand(name, _params(model))
    n = len(model.coordinates)
    z0 = np.array([0.3, 1.0, 0.5, 0.2]) if n == 2 else np.array([0.1, 1.5])
    t_ref, z_ref, _ = _hit(rhs, guard, z0)
    res = fe(z0[:n], z0[n:], np.zeros(0), p)
    assert res.status == 0, res.message
    assert res.t is not None and res.q is not None and res.qd is not None
    assert abs(res.t - t_ref) <= 1e-8 * (1 + t_ref)
    assert np.max(np.abs(np.concatenate([res.q, res.qd]) - z_ref)) <= 1e-8 * (1 + np.max(np.abs(z_ref)))


@needs_cc
def test_impact_map_jacobian_against_scipy_differences() -> None:
    """The compiled impact map's J_z (variational equations with the drag's velocity derivatives,
    saltation, reset) against central differences of SciPy flights and the hand-written reset."""
    model = _load("ball_drag_floor")
    im = compiled.impact_map(model)
    p = np.array(model.parameter_values)
    rhs, _, guard, _ = _by_hand("ball_drag_floor", _params(model))

    def hand_map(z: np.ndarray) -> np.ndarray:
        _, z1, _ = _hit(rhs, guard, z)
        return np.array([z1[0], z1[1], z1[2], -z1[3]])  # the elastic floor flips y_dot

    z0 = np.array([0.2, 0.0, 0.8, 2.5])  # just after a bounce, on the floor, leaving it
    res = im(z0, [], [], p, target=0, jacobian=True)
    assert res.status == OK
    np.testing.assert_allclose(res.z, hand_map(z0), rtol=1e-9, atol=1e-9)
    z0 = np.array([0.2, 0.3, 0.8, 2.5])  # off the floor: every direction is a genuine perturbation
    res = im(z0, [], [], p, target=0, jacobian=True)
    fd = np.empty((4, 4))
    eps = 1e-6
    for k in range(4):
        e = np.zeros(4)
        e[k] = eps
        fd[:, k] = (hand_map(z0 + e) - hand_map(z0 - e)) / (2 * eps)
    assert res.J_z is not None
    assert np.max(np.abs(res.J_z - fd)) <= 1e-6 * max(1.0, np.max(np.abs(fd)))


# --------------------------------------------------------------------- orbits and stability


def _vdp_return_map(p: dict[str, float]) -> Callable[[float], float]:
    """Post-impact speed v (x = a, x_dot = -v) -> the next post-impact speed, by SciPy."""
    rhs, _, guard, e = _by_hand("vdp_wall", p)

    def step(v: float) -> float:
        _, z1, _ = _hit(rhs, guard, np.array([p["a"], -v]))
        return e * z1[1]

    return step


@pytest.mark.parametrize("backend", ["python", "c"])
def test_vdp_limit_cycle_against_an_independent_return_map(backend: str) -> None:
    """The self-excited orbit striking the stop once per period: impactgen's fixed point and
    multiplier (Poincaré map and Jacobian through the flight's variational equations, compiled or
    Python) against SciPy's root of the hand-written return map and its central difference."""
    if backend == "c" and compiler() is None:
        pytest.skip("no C compiler")
    model = _load("vdp_wall")
    prm = _params(model)
    ret = _vdp_return_map(prm)
    v_star = brentq(lambda v: ret(v) - v, 1.0, 8.0, xtol=1e-14)
    h = 1e-5
    mult = (ret(v_star + h) - ret(v_star - h)) / (2 * h)
    rp = compiled.poincare_step(model, backend=backend)
    assert rp.backend == backend
    assert rp.names == ["x_dot"]
    orbit = find_periodic_orbit(rp.step, np.array([-v_star * 1.05]), 1, [], roundoff=rp.roundoff)
    assert abs(orbit.points[0][0] + v_star) <= 1e-8 * v_star
    assert abs(orbit.multipliers[0].real - mult) <= 1e-6
    assert 0 < mult < 1  # stable: the force pumps the small orbits up and damps the large ones


def test_wind_poincare_map_in_closed_form() -> None:
    """The constant wind: closed-form flight, one bounce later x_dot^+ = x_dot + (w/m) 2 y_dot/g and
    y_dot^+ = y_dot, so dx_dot^+/dy_dot = 2w/(m g) (the generated C Poincaré map and Jacobian
    against this formula)."""
    model = derive.loads(WIND)
    m, g, w = 2.0, 9.81, 0.7
    rp = compiled.poincare_step(model)
    x = np.array([0.4, 3.0])
    assert rp.names == ["x_dot", "y_dot"]
    x1, jac = rp.step(x)
    np.testing.assert_allclose(x1, [0.4 + w / m * 2 * 3.0 / g, 3.0], rtol=1e-14)
    np.testing.assert_allclose(jac, [[1.0, 2 * w / (m * g)], [0.0, 1.0]], rtol=1e-13, atol=1e-15)


def test_casadi_flow_with_damping(tmp_path: Path) -> None:
    """CasADi's flow NAME_flow(T, z0, u, p) of the damped, driven pendulum against SciPy on the
    hand-written equations."""
    model = _load("damped_pendulum_wall")
    out = tmp_path / model.name
    codegen.write_atomic(codegen.render(model), out)
    flow = casadi_module(out, model.name).functions()[f"{model.name}_flow"]
    rhs, _, _, _ = _by_hand(model.name, _params(model))
    p = np.array(model.parameter_values)
    z0 = np.array([-0.4, 1.2])
    for t in (0.4, 1.3):
        got = np.array(flow(t, z0, ca.DM.zeros(0, 1), p)).ravel()
        sol = solve_ivp(lambda _t, z: rhs(z), (0.0, t), z0, method="DOP853", rtol=1e-13, atol=1e-13)
        assert np.max(np.abs(got - sol.y[:, -1])) <= 1e-8 * (1 + np.max(np.abs(sol.y[:, -1])))


# ------------------------------------------------------------- actuator inputs: controls in forces

ACTUATED = """
name = "actuated_cart"
description = "a cart on a spring, pushed by an actuator force u, with viscous damping, against a stop"
coordinates = ["x"]
controls = ["u"]
lagrangian = "m/2*x_dot**2 - k/2*x**2"
dissipation = "c/2*x_dot**2"
[parameters]
m = 1.0
k = 4.0
c = 0.2
a = 0.5
e = 0.7
[forces]
x = "u"
[[guards]]
name = "stop"
h = "x - a"
law = "newton"
restitution = "e"
"""

THRUST = (
    WIND.replace('name = "ball_in_wind"', 'name = "ball_thrust"')
    .replace('coordinates = ["x", "y"]', 'coordinates = ["x", "y"]\ncontrols = ["u"]')
    .replace('x = "w"', 'x = "w + u"')
)


def test_actuator_inputs_in_a_numerical_flight() -> None:
    """Controls in [forces] (actuator inputs held over a flight): the Python flight and its d z / du
    (sensitivities integrated with the variational equations) against SciPy on the hand-written
    equation m x'' = u - k x - c x' and central differences in u; then the compiled impact map (the C
    flight with S' = Df S + df/du, the Newton reset -e) against the same, J_u = d z_next / d(u, ud)."""
    from derive.poincare import FlightEvaluator

    model = derive.loads(ACTUATED)
    assert not is_ballistic(model)
    fe = FlightEvaluator(model)
    p = np.array(model.parameter_values)
    m, k, c, a, e_r = 1.0, 4.0, 0.2, 0.5, 0.7

    def hand(z0: np.ndarray, u: float) -> np.ndarray:
        def rhs(z: np.ndarray) -> np.ndarray:
            return np.array([z[1], (u - k * z[0] - c * z[1]) / m])

        _, z1, _ = _hit(rhs, lambda z: z[0] - a, z0)
        return z1

    z0, u0 = np.array([0.1, 0.8]), 1.2
    res = fe(z0[:1], z0[1:], np.array([u0]), p, jacobian=True)
    assert res.status == 0, res.message
    assert res.q is not None and res.qd is not None and res.jac_u is not None and res.jac_z is not None
    np.testing.assert_allclose(np.concatenate([res.q, res.qd]), hand(z0, u0), rtol=1e-9, atol=1e-9)
    h = 1e-6
    fd_u = (hand(z0, u0 + h) - hand(z0, u0 - h)) / (2 * h)
    np.testing.assert_allclose(res.jac_u[:, 0], fd_u, rtol=1e-6, atol=1e-7)
    e = np.array([0.0, h])
    fd_v = (hand(z0 + e, u0) - hand(z0 - e, u0)) / (2 * h)
    np.testing.assert_allclose(res.jac_z[:, 1], fd_v, rtol=1e-6, atol=1e-7)
    if compiler() is None:
        return
    reset = np.array([1.0, -e_r])  # the stop's Newton law: x_dot^+ = -e x_dot^-
    im = compiled.impact_map(model)
    out = im(z0, [u0], [0.0], p, target=0, jacobian=True)
    assert out.status == OK
    assert out.J_u is not None and out.J_u.shape == (2, 2)
    np.testing.assert_allclose(out.z, reset * hand(z0, u0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(out.J_u[:, 0], reset * fd_u, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(out.J_u[:, 1], 0.0, atol=1e-15)  # a fixed stop: the rate does not enter


def _chain_torque_toml(n: int) -> str:
    """An n-link chain (absolute angles, point masses at the joints and the tip) driven by a pivot
    torque u (an actuator input), damped at the pivot, its tip against a wall x = d."""
    terms = []
    for i in range(1, n + 1):
        cx = " + ".join(f"cos(q{j})*q{j}_dot" for j in range(1, i + 1))
        sy = " + ".join(f"sin(q{j})*q{j}_dot" for j in range(1, i + 1))
        terms.append(f"({cx})**2 + ({sy})**2")
    pot = " + ".join(f"{n - j + 1}*cos(q{j})" for j in range(1, n + 1))
    coords = ", ".join(f'"q{j}"' for j in range(1, n + 1))
    tip = " + ".join(f"sin(q{j})" for j in range(1, n + 1))
    return f"""
name = "chain{n}_torque"
coordinates = [{coords}]
controls = ["u"]
lagrangian = "m*l**2/2*({" + ".join(terms)}) + m*g*l*({pot})"
dissipation = "c/2*q1_dot**2"
[parameters]
m = 1.0
l = 0.25
g = 9.81
d = 0.6
c = 0.3
[forces]
q1 = "u"
[[guards]]
name = "wall"
h = "l*({tip}) - d"
"""


def test_actuator_inputs_on_a_dense_chain() -> None:
    """A 4-link chain (dense M(q): the Cholesky solve in flight and in the reset) with a pivot
    torque u: the compiled impact map's J_u and the Python flight's d z / du against central
    differences in u of SciPy flights on SymPy's LagrangesMethod equations (independent of
    impactgen's mechanics), with the elastic reset written out from its M and the wall's normal."""
    from sympy.physics.mechanics import LagrangesMethod, dynamicsymbols

    from derive.poincare import FlightEvaluator

    n = 4
    model = derive.loads(_chain_torque_toml(n))
    assert model.mechanics.accelerations is None  # the dense path
    m, length, g, d, c = 1.0, 0.25, 9.81, 0.6, 0.3
    q = dynamicsymbols(f"q1:{n + 1}")
    qd = [sp.diff(x) for x in q]
    kinetic = sp.Integer(0)
    for i in range(1, n + 1):
        vx = sum(sp.cos(q[j]) * qd[j] for j in range(i))
        vy = sum(sp.sin(q[j]) * qd[j] for j in range(i))
        kinetic += m * length**2 / 2 * (vx**2 + vy**2)
    potential = -m * g * length * sum((n - j) * sp.cos(q[j]) for j in range(n))
    lm = LagrangesMethod(kinetic - potential, q)
    lm.form_lagranges_equations()
    qs, vs = sp.symbols(f"a0:{n}"), sp.symbols(f"b0:{n}")
    to_plain = {**dict(zip(qd, vs, strict=True)), **dict(zip(q, qs, strict=True))}
    mass = sp.lambdify([qs], lm.mass_matrix.subs(to_plain))
    force = sp.lambdify([qs, vs], lm.forcing.subs(to_plain))

    def flight(z0: np.ndarray, u: float) -> np.ndarray:
        def rhs(z: np.ndarray) -> np.ndarray:
            gen = np.zeros(n)
            gen[0] = u - c * z[n]
            acc = np.linalg.solve(np.array(mass(z[:n]), float), np.array(force(z[:n], z[n:]), float).ravel() + gen)
            return np.concatenate([z[n:], acc])

        return _hit(rhs, lambda z: length * float(np.sum(np.sin(z[:n]))) - d, z0)[1]

    def impact(z0: np.ndarray, u: float) -> np.ndarray:
        z1 = flight(z0, u)
        mq = np.array(mass(z1[:n]), float)
        normal = length * np.cos(z1[:n])
        w = np.linalg.solve(mq, normal)
        return np.concatenate([z1[:n], z1[n:] - 2 * (normal @ z1[n:]) / (normal @ w) * w])

    z0, u0, h = np.array([0.3] * n + [2.0] * n), 0.4, 1e-6
    fd_flight = (flight(z0, u0 + h) - flight(z0, u0 - h)) / (2 * h)
    p = np.array(model.parameter_values)
    res = FlightEvaluator(model)(z0[:n], z0[n:], np.array([u0]), p, jacobian=True)
    assert res.status == 0 and res.jac_u is not None, res.message
    np.testing.assert_allclose(res.jac_u[:, 0], fd_flight, rtol=1e-6, atol=1e-7)
    if compiler() is None:
        return
    out = compiled.impact_map(model)(z0, [u0], [0.0], p, target=0, jacobian=True)
    assert out.status == OK and out.J_u is not None
    np.testing.assert_allclose(out.z, impact(z0, u0), rtol=1e-9, atol=1e-9)
    fd_impact = (impact(z0, u0 + h) - impact(z0, u0 - h)) / (2 * h)
    np.testing.assert_allclose(out.J_u[:, 0], fd_impact, rtol=1e-6, atol=1e-6)
    assert np.max(np.abs(fd_impact)) > 0.05  # the torque moves the impact


def test_actuator_inputs_in_a_closed_form_flight() -> None:
    """A constant thrust w + u keeps the closed form; one bounce (T = 2 y_dot / g, independent of u)
    moves x by (w + u) T^2 / (2m): d z / du = (T^2 / (2m), 0, T / m, 0) exactly."""
    from derive.poincare import FlightEvaluator

    model = derive.loads(THRUST)
    assert is_ballistic(model)
    fe = FlightEvaluator(model)
    m, g, w, u = 2.0, 9.81, 0.7, 0.3
    res = fe(
        np.array([0.0, 0.0]),
        np.array([0.5, 3.0]),
        np.array([u]),
        np.array(model.parameter_values),
        start_guard="floor",
        jacobian=True,
    )
    assert res.status == 0, res.message
    assert res.q is not None and res.jac_u is not None
    t = 2 * 3.0 / g
    np.testing.assert_allclose(res.q, [0.5 * t + (w + u) * t * t / (2 * m), 0.0], atol=1e-12)
    np.testing.assert_allclose(res.jac_u[:, 0], [t * t / (2 * m), 0.0, t / m, 0.0], rtol=1e-12, atol=1e-14)
    if compiler() is None:
        return
    # The generated closed-form Poincaré map: J = d(x, x_dot, y_dot)^+ / d(u_prev, u, u_dot).
    lib = compiled.library(model)
    out = lib.call("ball_thrust_floor_poincare_jac_u", [0.0, 0.5, 3.0], [0.0], [u], [0.0], model.parameter_values)
    assert out.status == OK
    np.testing.assert_allclose(
        out.outputs["J"].reshape(3, 3),
        np.array([[0.0, t * t / (2 * m), 0.0], [0.0, t / m, 0.0], [0.0, 0.0, 0.0]]),
        rtol=1e-12,
        atol=1e-14,
    )


def test_casadi_flow_with_an_actuator(tmp_path: Path) -> None:
    """CasADi's flow reads u where the forces do: the actuated cart against SciPy."""
    model = derive.loads(ACTUATED)
    out = tmp_path / model.name
    codegen.write_atomic(codegen.render(model), out)
    flow = casadi_module(out, model.name).functions()[f"{model.name}_flow"]
    m, k, c = 1.0, 4.0, 0.2
    z0 = np.array([0.1, 0.8])
    for u in (0.0, 1.2):
        got = np.array(flow(0.7, z0, [u], model.parameter_values)).ravel()
        sol = solve_ivp(
            lambda _t, z, u=u: [z[1], (u - k * z[0] - c * z[1]) / m], (0.0, 0.7), z0, rtol=1e-13, atol=1e-13
        )
        assert np.max(np.abs(got - sol.y[:, -1])) <= 1e-8

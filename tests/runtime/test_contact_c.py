"""The generated contact mode (issue 16 §4; derive/specs.py contact_specs): ``NAME_GUARD_contact_force``
in C and CasADi, and ``NAME_GUARD_contact``, the constrained flow integrated in C to lift-off.

Independent checks:

* closed forms: the ball riding the vibrating table (lambda = m (g - A omega^2 sin(omega t)), lift-off
  where sin(omega t) = 1 / Gamma) and the particle leaving a dome (cos(th) = (2/3) cos(th0), at the
  speed v^2 = 2 g R (cos(th0) - cos(th)));
* on field models with coupled mass matrices, damping, motor torques and time-dependent guards: the
  force and accelerations against the saddle-point reference of verify/agreement_contact.py (a KKT
  solve of [[M, a^T], [a, 0]] [q_ddot; lambda] = [F; -b] at 30 digits, with h_ddot = a q_ddot + b
  formed by differentiating h along the motion, not the hessian formula of derive.contact), and the
  lift-off against scipy.integrate.solve_ivp with a terminal event on that lambda;
* the C and CasADi forces against each other and against derive.contact.ContactMode;
* a hybrid run (derive.contact.simulate) whose contact phases run in C, against the Python run;
* bad input: each documented status (DOMAIN off the guard, moving, non-finite; NOT_IN_CONTACT;
  NO_LIFTOFF; BAD_OPTIONS).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import derive
from derive.contact import ContactMode, simulate
from derive.model import ImpactModel
from impactgen.runtime import codegen, compiled
from impactgen.runtime.cbuild import FlightOptions, compiler
from tests.paths import TESTS
from verify.agreement_contact import KKTContact

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")

MODELS = TESTS / "models"
STATUS = codegen.STATUS
TABLE = derive.load_builtin("vibrating_table")
DOME = derive.load(MODELS / "particle_dome.toml")


def _p(model: ImpactModel, **values: float) -> np.ndarray:
    d = {s.name: v for s, v in model.defaults.items()}
    d.update(values)
    return np.array([d[s.name] for s in model.parameters])


def _time(model: ImpactModel, t: float) -> list[list[float]]:
    return [[t]] if model.time is not None else []


def _casadi(model: ImpactModel, name: str) -> ca.Function:
    return ca.Function.load(str(compiled.library(model).directory / "casadi" / f"{name}.casadi"))


# ------------------------------------------------------------------ closed forms


def test_vibrating_table_force_and_liftoff_in_c_and_casadi() -> None:
    p = _p(TABLE)
    m, g, amp, omega = (p[i] for i in range(4))
    gamma = amp * omega**2 / g
    mode = compiled.contact_mode(TABLE, "table")
    fn = _casadi(TABLE, "vibrating_table_table_contact_force")
    period = 2 * math.pi / omega
    for t in np.linspace(-period / 4, period, 9):
        q, qd = [amp * math.sin(omega * t)], [amp * omega * math.cos(omega * t)]
        want = m * (g - amp * omega**2 * math.sin(omega * t))
        assert mode.force(q, qd, [], p, float(t)) == pytest.approx(want, rel=1e-13, abs=1e-12)
        lam_ca = float(fn(q, qd, [], [t], p)[0])
        assert lam_ca == pytest.approx(want, rel=1e-13, abs=1e-12)
    t0 = -period / 4  # the table's lowest point
    res = mode([amp * math.sin(omega * t0)], [0.0], [], p, t0)
    assert res.status == "liftoff"
    t_lift = math.asin(1 / gamma) / omega
    assert t0 + res.t == pytest.approx(t_lift, abs=1e-12)
    np.testing.assert_allclose(
        [res.q[0], res.qd[0]], [amp * math.sin(omega * t_lift), amp * omega * math.cos(omega * t_lift)], atol=1e-12
    )


@pytest.mark.parametrize("th0", [0.05, 0.3, 0.7])
def test_particle_leaves_the_dome_where_cos_th_is_two_thirds_cos_th0(th0: float) -> None:
    p = _p(DOME)
    g, radius = p[1], p[2]
    q0 = [radius * math.sin(th0), radius * math.cos(th0)]
    c_mode, py_mode = compiled.contact_mode(DOME, "dome"), ContactMode(DOME, "dome")
    res, ref = c_mode(q0, [0.0, 0.0], [], p), py_mode(q0, [0.0, 0.0], [], p)
    assert res.status == ref.status == "liftoff"
    th = math.atan2(res.q[0], res.q[1])
    assert math.cos(th) == pytest.approx(2 / 3 * math.cos(th0), abs=1e-11)
    assert math.hypot(*res.q) == pytest.approx(radius, abs=1e-11)
    assert float(res.qd @ res.qd) == pytest.approx(2 * g * radius * (math.cos(th0) - math.cos(th)), rel=1e-10)
    assert res.t == pytest.approx(ref.t, rel=1e-9)
    # the force at release: m g cos(th0) (no speed yet)
    assert res.force == pytest.approx(p[0] * g * math.cos(th0) / (2 * radius), rel=1e-12)


# ------------------------------------------------------------------ field models

FIELD = {
    # model file or built-in, guard, controls
    "rod_smooth_floor": ("end_a", []),
    "dumbbell_floor": ("end_a", []),
    "chain2_wall": ("wall", []),
    "cart_pendulum_wall": ("right", []),
    "damped_pendulum_wall": ("wall", []),
    "ball_controlled_table": ("table", [0.2]),
    "particle_dome": ("dome", []),
    "vibrating_table": ("table", []),
}


def _field(name: str) -> ImpactModel:
    path = MODELS / f"{name}.toml"
    return derive.load(path) if path.exists() else derive.load_builtin(name)


def _contact_states(ref: KKTContact, u: np.ndarray, p: np.ndarray, k: int) -> list[tuple[np.ndarray, float]]:
    """k random states put on the guard at rest relative to it (KKTContact.settle), with their times."""
    rng = np.random.default_rng(7)
    out: list[tuple[np.ndarray, float]] = []
    while len(out) < k:
        z = np.concatenate([rng.uniform(-0.6, 0.6, ref.n), rng.uniform(-0.5, 0.5, ref.n)])
        t = float(rng.uniform(0.0, 0.2))
        settled = ref.settle(z, u, t, p)
        if settled is not None:
            out.append((settled, t))
    return out


@pytest.mark.parametrize("name", sorted(FIELD))
def test_contact_force_against_kkt_casadi_and_python(name: str) -> None:
    guard, controls = FIELD[name]
    model = _field(name)
    u, p = np.array(controls, dtype=float), _p(model)
    n = len(model.coordinates)
    ref, py = KKTContact(model, guard), ContactMode(model, guard)
    lib = compiled.library(model)
    fname = f"{model.name}_{guard}_contact_force"
    fn = _casadi(model, fname)
    for z, t in _contact_states(ref, u, p, 6):
        r = lib.call(fname, z[:n], z[n:], u, *_time(model, t), p)
        assert r.status == STATUS["IMPACTGEN_OK"]
        want = ref.exact(z, u, t, p)  # (lambda, q_ddot, h, rate) at 30 digits
        lam, qdd, h, rate = float(want[0]), want[1 : n + 1], float(want[n + 1]), float(want[n + 2])
        scale = 1.0 + abs(lam) + float(np.max(np.abs(qdd)))
        assert float(r.outputs["lambda"][0]) == pytest.approx(lam, abs=1e-11 * scale)
        np.testing.assert_allclose(r.outputs["qdd"], qdd, atol=1e-11 * scale)
        assert abs(float(r.outputs["h"][0])) < 1e-12 and abs(h) < 1e-12
        assert float(r.outputs["rate"][0]) == pytest.approx(rate, abs=1e-12)
        ca_out = fn(z[:n], z[n:], u, *([[t]] if model.time is not None else []), p)
        assert float(ca_out[0]) == pytest.approx(lam, abs=1e-11 * scale)
        np.testing.assert_allclose(np.array(ca_out[1]).reshape(-1), qdd, atol=1e-11 * scale)
        assert py.force(z[:n], z[n:], u, p, t) == pytest.approx(lam, abs=1e-11 * scale)


SPINNING = {
    # (angle, angular velocity) before settling: each lifts off within 1 s (scanned on a grid)
    "rod_smooth_floor": [(-2.0, -5.0), (-2.5, 6.0)],
    "dumbbell_floor": [(-1.0, 6.0), (-2.0, 6.0)],
}


@pytest.mark.parametrize("name", ["rod_smooth_floor", "dumbbell_floor", "particle_dome", "vibrating_table"])
def test_liftoff_against_solve_ivp(name: str) -> None:
    """From contact states with lambda > 0 the C contact lifts off where SciPy's terminal event on
    this test's lambda does, at the same state."""
    guard, _ = FIELD[name]
    model = _field(name)
    u, p = np.zeros(len(model.controls)), _p(model)
    n = len(model.coordinates)
    ref = KKTContact(model, guard)
    mode = compiled.contact_mode(model, guard, t_max=5.0)
    checked = 0
    starts = _contact_states(ref, u, p, 12)
    if name in SPINNING:
        # the rod and the dumbbell lift an end off the floor when spinning fast enough with the
        # centre above the end (random settled states mostly hang below the floor line, a slider
        # pendulum whose lambda stays positive)
        spun = [ref.settle(np.array([0.0, 0.0, th, 0.0, 0.0, w]), u, 0.0, p) for th, w in SPINNING[name]]
        starts = [(z, 0.0) for z in spun if z is not None]
    for z, t in starts:
        if ref.parts(z, u, t, p)[1] <= 0.0:
            assert mode(z[:n], z[n:], u, p, t).status == "not in contact"
            continue
        res = mode(z[:n], z[n:], u, p, t)
        if res.status == "no liftoff":
            continue
        assert res.status == "liftoff", res.status
        found = ref.liftoff(z, u, t, p, 5.0)
        assert found is not None, "the reference contact does not lift off"
        t_ref, z_ref = found
        assert res.t == pytest.approx(t_ref, rel=1e-8, abs=1e-10)
        np.testing.assert_allclose(np.concatenate([res.q, res.qd]), z_ref, atol=1e-8 * (1 + np.abs(z_ref).max()))
        checked += 1
    assert checked >= 2


def test_hybrid_run_with_contact_phases_in_c() -> None:
    """The complete-chattering run on the vibrating table (1 < Gamma < pi (1 - e) / (1 + e)): the
    same events and times with the contact phases integrated in C as in Python."""
    p = _p(TABLE)
    g, omega = p[1], p[3]
    amp = 1.03 * g / omega**2
    pv = _p(TABLE, A=amp)
    py = simulate(TABLE, [0.05], [0.0], t_end=0.8, p=pv)
    cc = simulate(TABLE, [0.05], [0.0], t_end=0.8, p=pv, contact_mode=lambda gd: compiled.contact_mode(TABLE, gd))
    assert [e.kind for e in cc.events] == [e.kind for e in py.events]
    assert len(cc.times("liftoff")) >= 3
    np.testing.assert_allclose([e.t for e in cc.events], [e.t for e in py.events], atol=1e-9)
    phase = math.asin(1 / 1.03) / omega
    period = 2 * math.pi / omega
    for t in cc.times("liftoff"):
        assert t - period * math.floor(t / period) == pytest.approx(phase, abs=1e-9)


# ------------------------------------------------------------------ statuses and bad input


def test_contact_statuses() -> None:
    lib = compiled.library(DOME)
    p = _p(DOME)
    name = "particle_dome_dome_contact"

    def status(q: list[float], qd: list[float], pv: np.ndarray = p, **opt: float) -> int:
        return lib.call(name, q, qd, [], pv, options=FlightOptions.defaults(**opt) if opt else None).status

    on = [math.sin(0.3), math.cos(0.3)]
    assert status(on, [0.0, 0.0]) == STATUS["IMPACTGEN_OK"]
    assert status([0.0, 1.01], [0.0, 0.0]) == STATUS["IMPACTGEN_DOMAIN"]  # off the dome
    assert status(on, [math.sin(0.3), math.cos(0.3)]) == STATUS["IMPACTGEN_DOMAIN"]  # moving away from it
    assert status([math.nan, 1.0], [0.0, 0.0]) == STATUS["IMPACTGEN_DOMAIN"]
    assert status(on, [0.0, math.inf]) == STATUS["IMPACTGEN_DOMAIN"]
    assert status(on, [0.0, 0.0], _p(DOME, g=math.nan)) == STATUS["IMPACTGEN_DOMAIN"]
    # below the equator gravity pulls the particle off the dome: not in contact
    assert status([math.sin(2.0), math.cos(2.0)], [0.0, 0.0]) == STATUS["IMPACTGEN_NOT_IN_CONTACT"]
    # fast along the top: the centripetal pull exceeds gravity, lambda < 0 at once
    assert status([0.0, 1.0], [5.0, 0.0]) == STATUS["IMPACTGEN_NOT_IN_CONTACT"]
    assert status(on, [0.0, 0.0], t_max=0.01) == STATUS["IMPACTGEN_NO_LIFTOFF"]
    assert status(on, [0.0, 0.0], rtol=-1.0) == STATUS["IMPACTGEN_BAD_OPTIONS"]
    assert status(on, [0.0, 0.0], max_steps=2) == STATUS["IMPACTGEN_STEP_LIMIT"]
    # at the unstable top at rest the contact holds for ever
    assert status([0.0, 1.0], [0.0, 0.0], t_max=2.0) == STATUS["IMPACTGEN_NO_LIFTOFF"]
    # the Python mode names the same cases
    py = ContactMode(DOME, "dome")
    assert py([0.0, 1.01], [0.0, 0.0], [], p).status == "off the guard"
    assert py(on, [math.sin(0.3), math.cos(0.3)], [], p).status == "moving"
    assert py([0.0, 1.0], [5.0, 0.0], [], p).status == "not in contact"
    c = compiled.contact_mode(DOME, "dome", t_max=0.01)
    assert c(on, [0.0, 0.0], [], p).status == "no liftoff"
    assert c([0.0, 1.01], [0.0, 0.0], [], p).status.startswith("domain")


def test_contact_mode_names_an_unknown_guard() -> None:
    with pytest.raises(ValueError, match="has no guard 'floor'"):
        compiled.contact_mode(DOME, "floor")

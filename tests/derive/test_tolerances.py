"""One tolerance definition (derive/tolerances.py) for every backend: the Python evaluators and
the generated C return the same status, and the same times and states when OK, on a grid of
near-guard states, at a near double root, and along the Zeno run of a Newton ball."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sympy as sp

import derive
from derive.evaluate import DOMAIN, NO_IMPACT, OK, ResetEvaluator
from derive.impact import derive_reset
from derive.poincare import CONTACT, GRAZING, FlightEvaluator, PoincareMap, make_section
from derive.tolerances import GRAZING_TOL, GUARD_TOL, config_scale
from impactgen.runtime import codegen
from impactgen.runtime.cbuild import CLibrary, build, compiler
from tests.paths import ROOT
from verify.agreement_core import casadi_module
from verify.reference import sample_impacts

BUILTINS = ["bouncing_disk", "disk_on_parabola_vertical", "wedge_billiard"]
#: Relative offsets from the guard (in units of 1 + max|q|): h(q) = offset (1 + max|q|) to first order.
OFFSETS = [0.0, 1e-14, -1e-14, 1e-12, -1e-12, 1e-10, -1e-10, 1e-9, -1e-9, 1e-8, -1e-8]

BALL = """
name = "newton_ball_{tag}"
coordinates = ["y"]
lagrangian = "m/2*y_dot**2 - m*g*y"

[parameters]
m = 1.0
g = 9.81

[[guards]]
name = "floor"
h = "-y"
law = "newton"
restitution = {e}
"""

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine (CI always has one)")
pytestmark = needs_cc


def ball(e: float) -> derive.ImpactModel:
    return derive.loads(BALL.format(tag=str(e).replace(".", ""), e=e))


MODELS: dict[str, derive.ImpactModel] = {
    **{name: derive.load_builtin(name) for name in BUILTINS},
    "newton_ball_05": ball(0.5),
    "newton_ball_08": ball(0.8),
}


@pytest.fixture(scope="module")
def libs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, CLibrary]:
    root = tmp_path_factory.mktemp("tol")
    out = {}
    for name, model in MODELS.items():
        d = root / name
        codegen.write_atomic(codegen.render(model), d)
        out[name] = CLibrary(d, build(d))
    return out


def _rel(a: Any, b: Any) -> float:
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


class Backends:
    """The Python evaluators of one model and the compiled C, called on the same states."""

    def __init__(self, model: derive.ImpactModel, lib: CLibrary) -> None:
        self.model, self.lib = model, lib
        self.casadi = {
            n: f for n, f in casadi_module(lib.directory, model.name).functions().items() if n.endswith("_flight")
        }
        self.p = np.array(model.parameter_values)
        self.flight = FlightEvaluator(model)
        self.resets = {g.name: ResetEvaluator(derive_reset(model, g.name), self.p, guard_h=g.h) for g in model.guards}
        self.maps = {g.name: PoincareMap(model, [g.name]) for g in model.guards}
        args = [*model.coordinates, *model.controls, *model.parameters]
        self.dh = {g.name: sp.lambdify(args, list(g.dh)) for g in model.guards}
        self.dh_du = {g.name: sp.lambdify(args, list(g.dh_du)) for g in model.guards} if model.controls else {}

    def grad(self, guard: str, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(self.dh[guard](*q, *u, *self.p), dtype=float).reshape(-1)

    def compare_flight(self, q: np.ndarray, v: np.ndarray, u: np.ndarray, p: np.ndarray | None = None) -> int:
        p = self.p if p is None else p
        py = self.flight(q, v, u, p)
        c = self.lib.call(f"{self.model.name}_flight", q, v, u, p)
        assert c.status == py.status, (q.tolist(), v.tolist(), u.tolist(), c.status, py.status, py.message)
        ca_fn = self.casadi.get(f"{self.model.name}_flight")
        ca_t = float(ca_fn(q, v, u, p)[0]) if ca_fn is not None else None
        if py.status == OK:
            assert py.t is not None and py.q is not None and py.qd is not None
            assert self.model.guards[c.guard].name == py.guard  # type: ignore[index]
            got = np.concatenate([c.outputs["t_hit"], c.outputs["q1"], c.outputs["qd1"]])
            assert _rel(got, [py.t, *py.q, *py.qd]) <= 1e-12
            if ca_t is not None:  # CasADi has no status, but the same time
                assert _rel([ca_t], [py.t]) <= 1e-12, (q.tolist(), v.tolist(), ca_t, py.t)
        else:
            if ca_t is not None and py.status in (DOMAIN, NO_IMPACT) and np.all(np.isfinite([*q, *v, *u])):
                # No flight: CasADi's time is infinite (a start beyond a guard is the caller's to check).
                h_rel = [self.flight.guard_value(g.name, q, u, p) / config_scale(q) for g in self.model.guards]
                if max(h_rel) < GUARD_TOL:
                    assert ca_t == np.inf, (q.tolist(), v.tolist(), ca_t, py.status)
            assert np.all(np.isnan(c.outputs["t_hit"]))  # outputs untouched unless OK
        if len(self.model.guards) == 1:  # the single-guard flight is the same map
            g = self.model.guards[0].name
            c1 = self.lib.call(f"{self.model.name}_{g}_flight", q, v, u, p)
            assert c1.status == py.status
            if py.status == OK:
                assert np.array_equal(c1.outputs["t_hit"], c.outputs["t_hit"])
        return py.status

    def compare_reset(self, guard: str, q: np.ndarray, v: np.ndarray, u: np.ndarray, ud: np.ndarray) -> int:
        py = self.resets[guard](q, v, u, ud)
        c = self.lib.call(f"{self.model.name}_{guard}_reset", q, v, u, ud, self.p)
        assert c.status == py.status, (guard, q.tolist(), v.tolist(), c.status, py.status, py.message)
        if py.status == OK:
            assert _rel(c.outputs["qd_plus"], py.qd_plus) <= 1e-12
        else:
            assert np.all(np.isnan(c.outputs["qd_plus"]))
        return py.status

    def compare_poincare(
        self, guard: str, x: np.ndarray, u_prev: np.ndarray, u: np.ndarray, ud: np.ndarray
    ) -> tuple[int, np.ndarray | None]:
        py = self.maps[guard](x, u_prev, [(u, ud)])
        c = self.lib.call(f"{self.model.name}_{guard}_poincare", x, u_prev, u, ud, self.p)
        assert c.status == py.status, (guard, x.tolist(), u_prev.tolist(), u.tolist(), c.status, py.status, py.message)
        if py.status == OK:
            assert _rel(c.outputs["x_next"], py.x) <= 1e-11
            return OK, c.outputs["x_next"]
        assert np.all(np.isnan(c.outputs["x_next"]))
        return py.status, None


def _velocities(a: np.ndarray, v0: np.ndarray) -> dict[str, np.ndarray]:
    """Velocities into (dh(v) = +1), out of (-1) and tangent to (0) the guard with normal a."""
    w = a / float(a @ a)
    tangent = v0 - float(a @ v0) * w
    return {"into": tangent + w, "out": tangent - w, "tangent": tangent}


# ------------------------------------------------------------------ constants


def test_c_reads_the_one_definition(libs: dict[str, CLibrary]) -> None:
    """NAME_tolerances returns the Python constants bit for bit, and the generated C holds no other
    tolerance literal (the old 1e-9 and 1e-12 thresholds are gone)."""
    for name, lib in libs.items():
        res = lib.call(f"{name}_tolerances")
        assert res.status == OK and res.outputs["tol"].tolist() == [GUARD_TOL, GRAZING_TOL]
    for name in BUILTINS:
        text = (ROOT / "generated" / name / f"{name}.c").read_text()
        assert not re.search(r"\b1e-(9|12)\b", text)
        assert f"{name}_tolerances(tol_)" in text


# ---------------------------------------------------------- near-guard grid


@pytest.mark.parametrize("name", list(MODELS))
def test_near_guard_grid_flight_and_reset(libs: dict[str, CLibrary], name: str) -> None:
    """Offsets 0, ±1e-14 ... ±1e-8 (relative) times velocities into, out of and tangent to each
    guard: the flight and the reset return the same status in Python and C."""
    model = MODELS[name]
    be = Backends(model, libs[name])
    nu = len(model.controls)
    seen: dict[tuple[str, str, str], set[int]] = {}
    for g in model.guards:
        used = 0
        for q, v0, u, _ud in sample_impacts(model, g.name, 6, seed=23, u_scale=0.2):
            if any(be.flight.guard_value(o.name, q, u, be.p) > -0.05 for o in model.guards if o.name != g.name):
                continue  # on the line of an edge but outside the wedge: beyond the other edge
            used += 1
            a = be.grad(g.name, q, u)
            step = a / float(a @ a) * config_scale(q)
            for off in OFFSETS:
                qo = q + off * step
                for kind, v in _velocities(a, v0).items():
                    fs = be.compare_flight(qo, v, u)
                    rs = be.compare_reset(g.name, qo, v, u, np.zeros(nu))
                    band = "on" if abs(off) < 1e-9 else ("beyond" if off > 0 else "off")
                    seen.setdefault((band, kind, "flight"), set()).add(fs)
                    seen.setdefault((band, kind, "reset"), set()).add(rs)
        assert used >= 2, g.name
    # The definition itself, as both backends apply it (derive/tolerances.py).
    assert seen[("beyond", "out", "flight")] == {DOMAIN} and seen[("beyond", "into", "reset")] == {DOMAIN}
    assert seen[("off", "into", "reset")] == {DOMAIN}  # a reset needs a state on its guard
    assert seen[("on", "into", "reset")] == {OK} and seen[("on", "out", "reset")] == {NO_IMPACT}
    assert seen[("on", "tangent", "reset")] <= {NO_IMPACT, OK}  # dh(v) = 0 up to rounding
    # A tangential start that gravity accelerates into the guard (every built-in model's guards):
    # persistent contact, not a flight (a tangential start the flow pulls away is GRAZING at t = 0).
    assert seen[("on", "tangent", "flight")] == {CONTACT}
    if len(model.guards) == 1:
        assert seen[("on", "into", "flight")] == {DOMAIN}  # in the impact set: the reset applies first
        assert seen[("off", "into", "flight")] == {OK}  # hits within ~1e-9 of the start
    assert OK in seen[("on", "out", "flight")] or NO_IMPACT in seen[("on", "out", "flight")]


def test_off_guard_reset_is_domain(libs: dict[str, CLibrary]) -> None:
    """Issue 11, item 4: h = -5 used to return OK; now DOMAIN in C (single and batch) and Python."""
    model = MODELS["bouncing_disk"]
    be = Backends(model, libs["bouncing_disk"])
    q, v, u, ud = sample_impacts(model, "table", 1, seed=5)[0]
    a = be.grad("table", q, u)
    far = q - 5.0 * a / float(a @ a)  # h = -5
    assert be.compare_reset("table", far, v, u, ud) == DOMAIN
    assert "not on guard 'table'" in be.resets["table"](far, v, u, ud).message
    assert be.compare_reset("table", q, v, u, ud) == OK
    first, outs, status = be.lib.call_batch(
        "bouncing_disk_table_reset", np.stack([q, far]), np.stack([v, v]), np.stack([u, u]), np.stack([ud, ud]), be.p
    )
    assert first == DOMAIN and status.tolist() == [OK, DOMAIN]
    assert np.all(np.isfinite(outs["qd_plus"][0])) and np.all(np.isnan(outs["qd_plus"][1]))


@pytest.mark.parametrize("name", list(MODELS))
def test_near_guard_grid_poincare(libs: dict[str, CLibrary], name: str) -> None:
    """Section states leaving, tangent to and entering their guard, with the flight's controls
    moving the guard by the grid's offsets (controlled models): Python and C Poincaré maps agree."""
    model = MODELS[name]
    be = Backends(model, libs[name])
    nu = len(model.controls)
    rng = np.random.default_rng(31)
    statuses: set[int] = set()
    for g in model.guards:
        sec = make_section(model, g.name)
        keep = [i for i, c in enumerate(model.coordinates) if c != sec.eliminate]
        for q, v0, u, _ud in sample_impacts(model, g.name, 3, seed=29, u_scale=0.2):
            a = be.grad(g.name, q, u)
            hu = np.asarray(be.dh_du[g.name](*q, *u, *be.p), dtype=float).reshape(-1) if nu else np.zeros(0)
            for off in OFFSETS if nu and float(hu @ hu) > 0 else [0.0]:
                un = u + off * config_scale(q) * hu / float(hu @ hu) if nu else u
                for v in _velocities(a, v0).values():
                    ud = rng.normal(size=nu) * 0.2
                    st, _ = be.compare_poincare(g.name, np.concatenate([q[keep], v]), u, un, ud)
                    statuses.add(st)
    # Tangent section states under gravity are persistent contacts (CONTACT), in both backends.
    assert OK in statuses and DOMAIN in statuses and CONTACT in statuses


def test_near_double_root(libs: dict[str, CLibrary]) -> None:
    """A fall onto the parabola's vertex that exactly touches it (gravity reversed: D = 0), moved by
    ±offsets: GRAZING within the rate tolerance on both sides (a near miss included), else OK / NO_IMPACT."""
    be = Backends(MODELS["disk_on_parabola_vertical"], libs["disk_on_parabola_vertical"])
    pp = np.array([1.0, 0.125, 0.005, -2.0, 1.0])  # c0 = -1/4 - d, c1 = 1, c2 = -1: D = -4 d
    got = {}
    for d in [0.0, 1e-14, -1e-14, 1e-12, -1e-12, 1e-10, -1e-10, 1e-8, -1e-8]:
        got[d] = be.compare_flight(np.array([0.0, 0.375 + d, 0.0]), np.array([0.0, -1.0, 0.0]), np.zeros(0), pp)
    assert got[0.0] == got[1e-14] == got[-1e-14] == GRAZING
    assert got[1e-12] == got[1e-10] == NO_IMPACT and got[-1e-12] == got[-1e-10] == OK


# -------------------------------------------------------------------- Zeno


def _zeno_steps(v0: float, e: float) -> int:
    """Bounces before the first grazing flight: v_k = e^k v0 while v_k > GRAZING_TOL (1 + v_k)."""
    k, v = 0, v0
    while v > GRAZING_TOL * (1.0 + v):
        k, v = k + 1, v * e
    assert v < 0.99 * GRAZING_TOL and v / e > 1.01 * GRAZING_TOL  # not decided by rounding
    return k


@pytest.mark.parametrize("e", [0.5, 0.8])
def test_zeno_run_ends_at_the_same_bounce(libs: dict[str, CLibrary], e: float) -> None:
    """A Newton ball dropped from 1 m: the Poincaré maps (Python and C) and the flight + reset
    chains (Python and C) all stop at the same bounce, with the same states before, with CONTACT: the
    last rebound is below the grazing tolerance and gravity holds the ball on the floor (persistent
    contact, issue 12: one status in every backend)."""
    name = f"newton_ball_{str(e).replace('.', '')}"
    be = Backends(MODELS[name], libs[name])
    v0 = float(np.sqrt(2.0 * 9.81))
    none = np.zeros(0)
    expected = _zeno_steps(v0, e)
    assert 20 < expected < 200

    # Poincaré maps on the section x = (y_dot), post-impact on the floor.
    x, k = np.array([v0]), 0
    while True:
        st, nxt = be.compare_poincare("floor", x, none, none, none)
        if st != OK:
            break
        assert nxt is not None and nxt[0] == pytest.approx(e * x[0], rel=1e-12)
        x, k = nxt, k + 1
    assert (k, st) == (expected, CONTACT)

    # Flight + reset chains from a drop at rest (the first flight is the fall).
    q, v, steps, chain_c = np.array([1.0]), np.array([0.0]), 0, (np.array([1.0]), np.array([0.0]))
    while True:
        fs = be.compare_flight(q, v, none)
        c = be.lib.call(f"{name}_flight", *chain_c, none, be.p)
        assert c.status == fs
        if fs != OK:
            break
        fl = be.flight(q, v, none, be.p)
        assert fl.q is not None and fl.qd is not None
        assert be.compare_reset("floor", fl.q, fl.qd, none, none) == OK
        rr = be.resets["floor"](fl.q, fl.qd)
        rc = be.lib.call(f"{name}_floor_reset", c.outputs["q1"], c.outputs["qd1"], none, none, be.p)
        assert rr.qd_plus is not None and rc.status == OK
        q, v = fl.q, rr.qd_plus
        chain_c = (c.outputs["q1"], rc.outputs["qd_plus"])
        assert _rel([*chain_c[0], *chain_c[1]], [*q, *v]) <= 1e-12
        steps += 1
    # The fall and `expected - 1` bounces; the next flight starts on the floor tangentially.
    assert (steps, fs) == (expected, CONTACT)


def test_numerical_flight_statuses_agree(tmp_path: Path) -> None:
    """A double pendulum above a floor (no closed-form flight): the Python Dormand–Prince flight
    and the generated DOP853 flight apply the same on/beyond/grazing rules on the near-guard grid."""
    from derive.zoo import n_link_pendulum

    model = n_link_pendulum(2)
    codegen.write_atomic(codegen.render(model), tmp_path / "p2")
    lib = CLibrary(tmp_path / "p2", build(tmp_path / "p2"))
    fe = FlightEvaluator(model, t_max=20.0)
    assert not fe.closed
    p = np.array(model.parameter_values)
    guard = model.guards[0]
    dh = sp.lambdify([*model.coordinates, *model.parameters], list(guard.dh))
    seen: dict[tuple[str, str], set[int]] = {}
    for q, v0, _u, _ud in sample_impacts(model, guard.name, 3, seed=7):
        a = np.asarray(dh(*q, *p), dtype=float).reshape(-1)
        step = a / float(a @ a) * config_scale(q)
        for off in OFFSETS:
            for kind, v in _velocities(a, v0).items():
                qo = q + off * step
                py = fe(qo, v, np.zeros(0), p)
                c = lib.call(f"{model.name}_flight", qo, v, np.zeros(0), p)
                assert c.status == py.status, (off, kind, c.status, py.status, py.message)
                if py.status == OK and py.t is not None:
                    assert abs(c.outputs["t_hit"][0] - py.t) <= 1e-6 * max(1.0, py.t)
                band = "on" if abs(off) < 1e-9 else ("beyond" if off > 0 else "off")
                seen.setdefault((band, kind), set()).add(py.status)
    assert seen[("on", "into")] == {DOMAIN} and seen[("on", "tangent")] == {CONTACT}  # gravity holds it there
    assert seen[("beyond", "out")] == {DOMAIN} and seen[("off", "into")] == {OK}

"""Reset laws of large dense mass matrices solved at run time (derive/linsolve.py, issue 15 §1).

For a dense M(q) with at least ``RUNTIME_SOLVE_MIN_N`` coordinates the reset laws of paper 1
(eqs. (4), (5)/(10), (9)-(10)) and the stacked simultaneous law keep X = M^-1 [dh^T | C^T] as
placeholders solved numerically by every backend.  Checked here, on field models beyond the
papers (4-link chains with a joint locking at a moving wall, and in a corner):

* the Python law against the generic numerical solve of the raw impulse equations
  (verify.reference: SciPy's root finder, NumPy's least squares on the stacked system);
* the runtime-solve law against the closed form (symbolic LU, forced by raising the size);
* the generated C reset against the Python law and the generated CasADi function;
* the C impact map's Jacobians (thlocking the reset's solve and the derivative solve) against
  central differences of SciPy-integrated flights and the Python reset.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import sympy as sp

import derive
import derive.linsolve
from derive.evaluate import OK, ResetEvaluator
from derive.impact import derive_reset, derive_simultaneous_reset
from derive.zoo import chain_wall_toml
from impactgen.cli import show as show_cmd
from impactgen.runtime import compiled
from impactgen.runtime.cbuild import FlightOptions, ImpactMap, compiler
from tests.rk_helpers import Reference
from verify.agreement_core import casadi_module
from verify.reference import RawModel, reference_reset, sample_impacts, solve_simultaneous

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine (CI always has one)")


def _chain_lagrangian(n: int) -> str:
    """The Lagrangian line of derive.zoo.chain_wall_toml(n) (n equal links, masses at the joints)."""
    line = next(s for s in chain_wall_toml(n).splitlines() if s.startswith("lagrangian"))
    return line


def locking_chain(n: int = 4) -> str:
    """An n-link chain whose tip strikes a wall at x = w (a control) and whose last joint locks at
    impact (a knee lock at heel strike): the form dq_n - dq_{n-1} holds after impact; Newton's
    law with e = 0.6.  (A no-slip form along the wall, l sum sin(q_i) dq_i, vanishes with the
    hanging chain at q = 0, and the loader rejects it there as dependent.)"""
    tip = " + ".join(f"sin(q{i})" for i in range(1, n + 1))
    coords = ", ".join(f'"q{i}"' for i in range(1, n + 1))
    forms = f'q{n - 1} = "-1"\nq{n} = "1"'
    return f"""name = "chain{n}_locking_wall"
description = "{n}-link chain, tip against a wall at x = w, last joint locks at impact (Newton e)"
coordinates = [{coords}]
controls = ["w"]
{_chain_lagrangian(n)}

[parameters]
m = 1.0
l = 0.25
g = 9.81
e = 0.6

[[guards]]
name = "wall"
h = "l*({tip}) - w"
law = "newton"
restitution = "e"

[[guards.constraints]]
{forms}
"""


def corner(n: int = 4) -> str:
    """An n-link chain whose tip meets a wall at x = d and a floor at y = -f (elastic both)."""
    tip_x = " + ".join(f"sin(q{i})" for i in range(1, n + 1))
    tip_y = " + ".join(f"cos(q{i})" for i in range(1, n + 1))
    coords = ", ".join(f'"q{i}"' for i in range(1, n + 1))
    return f"""name = "chain{n}_corner"
description = "{n}-link chain whose tip meets a wall and a floor (elastic)"
coordinates = [{coords}]
{_chain_lagrangian(n)}

[parameters]
m = 1.0
l = 0.25
g = 9.81
d = {0.12 * n:.2f}
f = {0.2 * n:.2f}

[[guards]]
name = "wall"
h = "l*({tip_x}) - d"

[[guards]]
name = "floor"
h = "l*({tip_y}) - f"
law = "newton"
restitution = "0.5"
"""


@pytest.fixture(scope="module")
def locking() -> derive.ImpactModel:
    return derive.loads(locking_chain(4), source="chain4_locking_wall.toml")


def _rel(a: Any, b: Any) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, float(np.max(np.abs(b)))))


def test_large_dense_resets_use_a_runtime_solve(locking: derive.ImpactModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """From RUNTIME_SOLVE_MIN_N coordinates on, a dense M(q) gets one solve X = M^-1 [dh^T | C^T]
    (n x (1 + k)) and no symbolic inverse; below that size, or with the size raised, the closed
    form.  The runtime-solve law is the smaller one (operation counts, each subexpression once)."""
    assert derive.linsolve.RUNTIME_SOLVE_MIN_N == 4
    small = derive.loads(locking_chain(3), source="chain3.toml")
    assert derive_reset(small, "wall").solves == ()
    law = derive_reset(locking, "wall")
    assert len(law.solves) == 1 and (law.solves[0].n, law.solves[0].k) == (4, 2)
    placeholders = law.solves[0].symbols
    assert all(e.free_symbols & placeholders for e in law.qd_plus)
    assert not any(e.free_symbols & placeholders for s in law.solves for e in (*s.matrix, *s.rhs))
    shown = show_cmd.reset_law(law, locking)
    assert any("runtime solve" in line and "(4 x 2)" in line for line in shown)
    monkeypatch.setattr(derive.linsolve, "RUNTIME_SOLVE_MIN_N", 100)
    # a fresh model object: derive_reset keeps one law per model object
    closed = derive_reset(derive.loads(locking_chain(4), source="chain4_locking_wall.toml"), "wall")
    assert closed.solves == ()
    assert law.op_count() < closed.op_count()


@pytest.mark.parametrize("source", ["locking", "chain4", "chain5"])
def test_runtime_reset_against_the_raw_impulse_equations(
    source: str, locking: derive.ImpactModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    """q_dot^+ of the runtime-solve law against SciPy's root of the raw impulse equations
    (verify.reference.solve_impulse): 1e-10 relative; and, for the plain chains, against the
    closed form (symbolic LU): 1e-12.  (The locking chain's closed form takes about a minute to
    derive at n = 4; the raw equations are its independent check.)"""
    model = locking if source == "locking" else derive.loads(chain_wall_toml(int(source[-1])))
    p = np.array(model.parameter_values)
    law = derive_reset(model, "wall")
    assert law.solves
    ev = ResetEvaluator(law, p)
    closed = None
    if source != "locking":
        monkeypatch.setattr(derive.linsolve, "RUNTIME_SOLVE_MIN_N", 100)
        closed = ResetEvaluator(derive_reset(model, "wall"), p)
    raw = RawModel(model, "wall")
    checked = 0
    for q, v, u, ud in sample_impacts(model, "wall", 12, seed=3):
        r = ev(q, v, u, ud)
        assert r.status == OK, r.message
        ref, _, _ = reference_reset(raw, q, v, u, ud, p)
        assert _rel(r.qd_plus, ref) <= 1e-10
        if closed is not None:
            c = closed(q, v, u, ud)
            assert c.status == OK and _rel(r.qd_plus, c.qd_plus) <= 1e-12
            assert r.eps is not None and c.eps is not None
            assert abs(r.eps - c.eps) <= 1e-10 * max(1.0, abs(c.eps))
        checked += 1
    assert checked == 12


def _corner_states(model: derive.ImpactModel, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Configurations on both guards (minimum-norm Newton steps from random starts) with
    velocities approaching both."""
    p = dict(zip(model.parameters, model.parameter_values, strict=True))
    guards = [model.guard(g) for g in ("wall", "floor")]
    h = sp.lambdify([model.coordinates], [g.h.xreplace(p) for g in guards])
    dh = sp.lambdify([model.coordinates], sp.Matrix.vstack(*(g.dh for g in guards)).xreplace(p))
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for _ in range(200):
        x = rng.uniform(-1.2, 1.2, len(model.coordinates))
        for _ in range(30):
            x = x - np.linalg.pinv(np.asarray(dh(x), dtype=float)) @ np.asarray(h(x), dtype=float)
        if max(abs(v) for v in h(x)) > 1e-13:
            continue
        a = np.asarray(dh(x), dtype=float)
        for _ in range(50):
            v = rng.normal(size=len(model.coordinates))
            if np.all(a @ v > 0.2):
                out.append((x, v))
                break
        if len(out) == count:
            return out
    raise AssertionError(f"only {len(out)} corner states found")


def test_simultaneous_runtime_law_against_the_stacked_raw_system() -> None:
    """The corner's stacked law (X = M^-1 A^T at run time) against NumPy's least squares on the
    raw stacked equations (verify.reference.solve_simultaneous): 1e-10.  (The closed form of the
    same law, a symbolic solve with the 4 x 4 M(q), does not finish within the 60 s derivation
    budget.)"""
    from derive.poincare import PoincareMap

    model = derive.loads(corner(4), source="chain4_corner.toml")
    law = derive_simultaneous_reset(model, ("wall", "floor"))
    assert law.solves and law.solves[0].k == 2
    p = np.array(model.parameter_values)
    fn = PoincareMap(model).simultaneous_law(("wall", "floor"))
    raws = [RawModel(model, g) for g in ("wall", "floor")]
    none = np.zeros(0)
    for q, v in _corner_states(model, 6, seed=4):
        qd, imp = fn(q, v, none, none, p)
        ref = solve_simultaneous([r.at(q, none, none, p) for r in raws], v, [r.restitution(p) for r in raws])
        assert _rel(qd, ref.qd_plus) <= 1e-10 and _rel(imp, ref.impulses) <= 1e-10


@needs_cc
def test_c_and_casadi_resets_with_a_runtime_solve(locking: derive.ImpactModel) -> None:
    """The generated C reset (Cholesky at run time) against the Python law and the generated
    CasADi function (casadi.solve) on 200 approaching states: 1e-12; a state off the guard and a
    non-finite input are DOMAIN with the outputs untouched."""
    lib = compiled.library(locking)
    fname = f"{locking.name}_wall_reset"
    cas = casadi_module(lib.directory, locking.name).functions()[fname]
    p = np.array(locking.parameter_values)
    ev = ResetEvaluator(derive_reset(locking, "wall"), p)
    worst_py = worst_ca = 0.0
    for q, v, u, ud in sample_impacts(locking, "wall", 200, seed=11):
        res = lib.call(fname, q, v, u, ud, p)
        py = ev(q, v, u, ud)
        assert res.status == OK == py.status
        worst_py = max(worst_py, _rel(res.outputs["qd_plus"], py.qd_plus))
        worst_ca = max(worst_ca, _rel(res.outputs["qd_plus"], np.ravel(np.array(cas(q, v, u, ud, p)))))
    assert worst_py <= 1e-12 and worst_ca <= 1e-12, (worst_py, worst_ca)
    domain = lib.manifest["abi"]["status"]["IMPACTGEN_DOMAIN"]
    q, v, u, ud = sample_impacts(locking, "wall", 1, seed=2)[0]
    for args in ((q, v, u + 0.1, ud), (q, np.array([np.nan, 0, 0, 0]), u, ud)):
        res = lib.call(fname, *args, p)
        assert res.status == domain and np.all(np.isnan(res.outputs["qd_plus"]))


@needs_cc
def test_impact_map_jacobians_through_the_runtime_solve(locking: derive.ImpactModel) -> None:
    """The C impact map of the locking chain (flight by DOP853, reset by the runtime solve): z_next
    and t against SciPy + the Python reset to 1e-9; J_z and J_u (the variational equations, the
    saltation and the reset's Jacobian through M^-1 by the derivative solve) against central
    differences of the value-only map (no variational equations, no reset Jacobian), both at
    rtol = atol = 1e-13, to 1e-6 of their size."""
    lib = compiled.library(locking)
    im = ImpactMap(lib)
    flight = Reference(locking)
    p = np.array(locking.parameter_values)
    ev = ResetEvaluator(derive_reset(locking, "wall"), p)
    opts = FlightOptions.defaults(rtol=1e-13, atol=1e-13)
    n = 4
    rng = np.random.default_rng(6)
    compared = 0
    for _ in range(40):
        z = np.concatenate([rng.uniform(-0.4, 0.2, n), 2 * rng.normal(size=n)])
        u, ud = np.array([0.25]), np.array([0.3])
        r = im(z, u, ud, p, options=opts, jacobian=True)
        if r.status != OK or r.t > 2.0:
            continue
        hit = flight(z[:n], z[n:], u, p, 10.0)
        assert hit is not None
        t_ref, zt, _ = hit
        reset = ev(zt[:n], zt[n:], u, ud)
        assert reset.status == OK
        assert abs(r.t - t_ref) <= 1e-9 * (1 + t_ref)
        assert _rel(r.z, np.concatenate([zt[:n], reset.qd_plus])) <= 1e-9

        assert r.J_z is not None and r.J_u is not None

        def value(z_: np.ndarray, u_: np.ndarray, ud_: np.ndarray, guard: int = r.guard) -> np.ndarray:
            v = im(z_, u_, ud_, p, options=opts)
            assert v.status == OK and v.guard == guard
            return v.z

        eps = 1e-6
        jz = np.empty((2 * n, 2 * n))
        for j in range(2 * n):
            e = np.zeros(2 * n)
            e[j] = eps
            jz[:, j] = (value(z + e, u, ud) - value(z - e, u, ud)) / (2 * eps)
        ju = np.empty((2 * n, 2))
        for j, (du, dud) in enumerate(((eps, 0.0), (0.0, eps))):
            ju[:, j] = (value(z, u + du, ud + dud) - value(z, u - du, ud - dud)) / (2 * eps)
        assert np.max(np.abs(r.J_z - jz)) <= 1e-6 * max(1.0, np.max(np.abs(r.J_z)))
        assert np.max(np.abs(r.J_u - ju)) <= 1e-6 * max(1.0, np.max(np.abs(r.J_u)))
        assert np.any(np.abs(ju[n:, 1]) > 1e-3)  # the wall's velocity enters the reset
        compared += 1
        if compared == 3:
            return
    raise AssertionError(f"only {compared} impacts compared")

"""The compiled impact map of numerically integrated flows (issue 15, section 3): the DOP853
flight with its variational equations, the saltation through the impact time and the reset's
Jacobian (straight-line forward differentiation, derive/forward.py), for the next impact whatever
guard, for a given guard, and composed over a sequence of guards.

Independent checks: the value against SciPy's DOP853 flight with events followed by the Python
reset (``derive.evaluate.ResetEvaluator``); the Jacobians against central finite differences of
that SciPy + Python map (no generated code in the reference); the symbolic forward Jacobian
against finite differences of the reset it differentiates.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import derive
from derive.evaluate import ResetEvaluator
from derive.forward import forward_jacobian
from derive.impact import derive_reset
from derive.zoo import chain_wall_toml, double_pendulum_wall, n_link_pendulum
from impactgen.runtime import codegen
from impactgen.runtime.cbuild import CLibrary, FlightOptions, ImpactMap, compiler
from tests.paths import TESTS
from tests.rk_helpers import NUMERICAL, Reference, build_lib, post_impact_starts

MODELS = TESTS / "models"
OK = codegen.STATUS["IMPACTGEN_OK"]
OTHER_GUARD = codegen.STATUS["IMPACTGEN_OTHER_GUARD"]
DOMAIN = codegen.STATUS["IMPACTGEN_DOMAIN"]
BAD_OPTIONS = codegen.STATUS["IMPACTGEN_BAD_OPTIONS"]

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler")

#: Models with controls among them (double_pendulum_wall: the wall's position w is a control).
EXTRA = ("pendulum_4", "double_pendulum_wall")


@pytest.fixture(scope="module")
def maps(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[derive.ImpactModel, ImpactMap, CLibrary]]:
    out: dict[str, tuple[derive.ImpactModel, ImpactMap, CLibrary]] = {}
    models = [derive.load(MODELS / f"{n}.toml") for n in NUMERICAL] + [n_link_pendulum(4), double_pendulum_wall()]
    for model in models:
        lib = build_lib(model, tmp_path_factory.mktemp(model.name))
        out[model.name] = (model, ImpactMap(lib), lib)
    return out


class ReferenceMap:
    """SciPy's flight with events, then the Python reset: z -> z_next, t, guard."""

    def __init__(self, model: derive.ImpactModel) -> None:
        self.model = model
        self.flight = Reference(model)
        self.n = len(model.coordinates)
        self.p = np.array(model.parameter_values)
        self.resets = [ResetEvaluator(derive_reset(model, g.name), self.p) for g in model.guards]

    def __call__(self, z: np.ndarray, u: np.ndarray, ud: np.ndarray) -> tuple[np.ndarray, float, int]:
        n = self.n
        hit = self.flight(z[:n], z[n:], u, self.p, 10.0)
        assert hit is not None
        t, zt, k = hit
        r = self.resets[k](zt[:n], zt[n:], u, ud)
        assert r.qd_plus is not None
        return np.concatenate([zt[:n], r.qd_plus]), float(t), k


def _states(model: derive.ImpactModel, lib: CLibrary, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    if model.name == "pendulum_4":
        rng = np.random.default_rng(8)
        p = np.array(model.parameter_values)
        out: list[tuple[np.ndarray, np.ndarray]] = []
        while len(out) < count:
            q, v = rng.uniform(-1.0, 1.0, 4), rng.normal(size=4)
            if lib.call("pendulum_4_floor_h", q, [], p).outputs["h"][0] < -0.05:
                out.append((np.concatenate([q, v]), np.zeros(0)))
        return out
    if model.controls:  # the double pendulum's wall at w = 0.6, the batted pendulum's paddle at u = 0.6
        rng = np.random.default_rng(9)
        n, nu = len(model.coordinates), len(model.controls)
        return [
            (np.concatenate([rng.uniform(-0.3, 0.3, n), 2 * rng.normal(size=n)]), np.full(nu, 0.6))
            for _ in range(3 * count)  # a slow swing may not reach its guard within the flight limit
        ]
    return [(np.concatenate([q, v]), u) for q, v, u in post_impact_starts(model, lib, 40, seed=5)[:count]]


@pytest.mark.parametrize("name", [*NUMERICAL, *EXTRA])
def test_impact_map_and_jacobians_against_scipy_finite_differences(name: str, maps: dict) -> None:
    """z_next and t to 1e-9 against SciPy + the Python reset; J_z, J_u and g_t to 1e-5 of their size
    against central differences (step 1e-6) of that reference, on flights of at most 3 s."""
    model, im, lib = maps[name]
    ref = ReferenceMap(model)
    p = ref.p
    nz, nu = 2 * ref.n, len(model.controls)
    compared = 0
    enough = 1 if name == "chain5_wall" else 3  # the SciPy reference of 5 links is slow in Python
    for z, u in _states(model, lib, 8):
        if compared == enough:
            break
        ud = np.full(nu, 0.3)
        r = im(z, u, ud, p, jacobian=True)
        value = im(z, u, ud, p)
        if r.status != OK or r.t > 3.0:
            continue
        assert value.status == OK and value.guard == r.guard
        assert abs(value.t - r.t) <= 1e-9 * (1 + r.t)  # the two paths take different steps
        z_ref, t_ref, k_ref = ref(z, u, ud)
        assert r.guard == k_ref and abs(r.t - t_ref) <= 1e-9 * (1 + t_ref)
        assert np.max(np.abs(r.z - z_ref)) <= 1e-9 * (1 + np.max(np.abs(z_ref)))
        eps = 1e-6
        jz = np.empty((nz, nz))
        gt = np.empty(nz + nu)
        for j in range(nz):
            e = np.zeros(nz)
            e[j] = eps
            (zp, tp, _), (zm, tm, _) = ref(z + e, u, ud), ref(z - e, u, ud)
            jz[:, j] = (zp - zm) / (2 * eps)
            gt[j] = (tp - tm) / (2 * eps)
        scale = max(1.0, np.max(np.abs(r.J_z)))
        assert np.max(np.abs(r.J_z - jz)) <= 1e-5 * scale, np.max(np.abs(r.J_z - jz)) / scale
        if nu:
            ju = np.empty((nz, 2 * nu))
            for j in range(2 * nu):
                e = np.zeros(2 * nu)
                e[j] = eps
                (zp, tp, _), (zm, tm, _) = ref(z, u + e[:nu], ud + e[nu:]), ref(z, u - e[:nu], ud - e[nu:])
                ju[:, j] = (zp - zm) / (2 * eps)
                if j < nu:
                    gt[nz + j] = (tp - tm) / (2 * eps)
            assert np.max(np.abs(r.J_u - ju)) <= 1e-5 * max(1.0, np.max(np.abs(r.J_u)))
        assert np.max(np.abs(r.g_t - gt)) <= 1e-5 * max(1.0, np.max(np.abs(r.g_t)))
        compared += 1
    assert compared == enough, f"only {compared} impacts of {name} compared"


def test_sequence_composes_impacts_and_checks_the_guards(maps: dict) -> None:
    """Three impacts of the cart pendulum (two walls): the sequence's final state and time are the
    chained single impacts', its Jacobian their product; a wrong guard is OTHER_GUARD with the
    outputs untouched, for the sequence and for a single impact."""
    model, im, lib = maps["cart_pendulum_wall"]
    p = np.array(model.parameter_values)
    z, u = _states(model, lib, 1)[0]
    zc, jac, total, guards = z.copy(), np.eye(z.size), 0.0, []
    for _ in range(3):
        r = im(zc, u, u, p, jacobian=True)
        assert r.status == OK
        zc, jac, total = r.z, r.J_z @ jac, total + r.t
        guards.append(r.guard)
    status, z_final, j_seq, t_total = im.sequence(z, guards, np.tile(u, 3), np.tile(u, 3), p)
    assert status == OK
    np.testing.assert_allclose(z_final, zc, rtol=0, atol=1e-13)
    np.testing.assert_allclose(j_seq, jac, rtol=1e-12, atol=1e-12 * np.max(np.abs(jac)))
    assert abs(t_total - total) <= 1e-13 * total
    free = im.sequence(z, [-1, -1, -1], np.tile(u, 3), np.tile(u, 3), p, jacobian=False)
    assert free[0] == OK and np.max(np.abs(free[1] - zc)) <= 1e-9
    wrong = [guards[0], 1 - guards[1], guards[2]]
    status, z_final, j_seq, _ = im.sequence(z, wrong, np.tile(u, 3), np.tile(u, 3), p)
    assert status == OTHER_GUARD and np.isnan(z_final).all() and j_seq is not None and np.isnan(j_seq).all()
    single = im(z, u, u, p, target=1 - guards[0], jacobian=True)
    assert single.status == OTHER_GUARD and np.isnan(single.z).all() and np.isnan(single.J_z).all()


def test_bad_states_and_options(maps: dict) -> None:
    model, im, lib = maps["chain3_wall"]
    p = np.array(model.parameter_values)
    z, u = _states(model, lib, 1)[0]
    for bad in (np.where(np.arange(z.size) == 2, math.nan, z), np.where(np.arange(z.size) == 4, math.inf, z)):
        assert im(bad, u, u, p).status == DOMAIN
        assert im(bad, u, u, p, jacobian=True).status == DOMAIN
    assert im(z, u, u, p, target=5).status == DOMAIN  # no such guard
    assert im(z, u, u, p, options=FlightOptions.defaults(rtol=-1.0), jacobian=True).status == BAD_OPTIONS
    with pytest.raises(ValueError, match="z needs 6 values"):
        im(z[:4], u, u, p)


def test_forward_jacobian_of_a_large_reset(monkeypatch: pytest.MonkeyPatch) -> None:
    """The straight-line forward Jacobian of the 5-link chain's reset in closed form (the symbolic
    LU solve, forced by raising the runtime-solve size) against central differences of the reset
    itself: 1e-7 relative."""
    import derive.linsolve

    monkeypatch.setattr(derive.linsolve, "RUNTIME_SOLVE_MIN_N", 100)
    model = derive.loads(chain_wall_toml(5))
    law = derive_reset(model, "wall")
    wrt = [*model.coordinates, *model.velocities]
    fj = forward_jacobian(list(law.qd_plus), wrt, "t")
    args = [*wrt, *model.parameters]
    jac = sp.lambdify(args, list(fj.jacobian), cse=lambda e: (list(fj.assignments), e))
    val = sp.lambdify(args, list(law.qd_plus), cse=lambda e: sp.cse(e, order="none", list=False))
    p = model.parameter_values
    rng = np.random.default_rng(2)
    for _ in range(3):
        x = rng.uniform(-0.5, 0.5, 10)
        j = np.array(jac(*x, *p), dtype=float).reshape(5, 10)
        fd = np.empty_like(j)
        for k in range(10):
            e = np.zeros(10)
            e[k] = 1e-6
            fd[:, k] = (np.array(val(*(x + e), *p)) - np.array(val(*(x - e), *p))) / 2e-6
        assert np.max(np.abs(j - fd)) <= 1e-7 * max(1.0, np.max(np.abs(j)))


def test_larger_numerical_models_get_the_flight_only() -> None:
    """Above IMPACT_MAP_MAX_N coordinates the generated code has the DOP853 flight but no impact map
    (its symbolic variational equations would dominate the derivation); the manifest says so."""
    import json

    from derive.specs import IMPACT_MAP_MAX_N

    model = derive.loads(chain_wall_toml(IMPACT_MAP_MAX_N + 1))
    files = codegen.render(model)
    manifest = json.loads(files["manifest.json"])
    flight = next(f for f in manifest["functions"] if f["kind"] == "rk_flight")
    assert flight["options"] and flight["impact_map"] is False
    header = files[f"{model.name}.h"].decode()
    assert f"{model.name}_flight(" in header and f"{model.name}_impact(" not in header
    assert f"{model.name}_flow" not in files[f"{model.name}_casadi.py"].decode()


def test_forward_jacobian_names_never_clash_with_the_model_symbols() -> None:
    """A parameter named like a generated temp (f0) stays itself: the temps are numbered past it."""
    x, f0 = sp.symbols("x f0", real=True)
    exprs = [sp.sin(x * f0) ** 2 + sp.sin(x * f0), f0 * x]
    fj = forward_jacobian(exprs, [x], "f")
    assert f0 not in {s for s, _ in fj.assignments}
    point = {x: 0.3, f0: 1.7}
    values: dict[sp.Symbol, float] = dict(point)
    for s, e in fj.assignments:
        values[s] = float(e.xreplace(values))
    got = [float(sp.sympify(j).xreplace(values)) for j in fj.jacobian]
    want = [float(sp.diff(e, x).xreplace(point)) for e in exprs]
    assert got == pytest.approx(want, rel=1e-15)


@pytest.mark.slow
def test_five_link_monodromy_over_impacts_against_scipy(maps: dict) -> None:
    """Issue 15 section 6: the 5-link chain against a wall (the size of a planar biped), the
    monodromy of two successive impacts from the compiled ``NAME_impact_sequence`` against central
    differences (Richardson-extrapolated) of SciPy flights followed by the Python reset, composed
    twice, along two random directions (the full 10 x 10 matrix would take 40 five-link SciPy
    flights per difference)."""
    model, im, lib = maps["chain5_wall"]
    ref = ReferenceMap(model)
    p, nz = ref.p, 2 * ref.n
    u = np.zeros(0)

    def two_impacts(z: np.ndarray) -> np.ndarray:
        z1, _, _ = ref(z, u, u)
        z2, _, _ = ref(z1, u, u)
        return z2

    def central(z: np.ndarray, d: np.ndarray, h: float) -> np.ndarray:
        return (two_impacts(z + h * d) - two_impacts(z - h * d)) / (2 * h)

    rng = np.random.default_rng(17)
    for z, _ in _states(model, lib, 20):
        status, z_final, j_seq, t_total = im.sequence(z, [-1, -1], u, u, p)
        # a chaotic chain: over long runs the monodromy reaches 1e5 and differences lose their
        # accuracy to the map's curvature; two impacts within 4 s with a moderate monodromy
        if status != OK or t_total > 4.0 or j_seq is None or np.max(np.abs(j_seq)) > 1e3:
            continue
        z_ref = two_impacts(z)
        assert np.max(np.abs(z_final - z_ref)) <= 1e-8 * (1 + np.max(np.abs(z_ref)))
        for _ in range(2):
            d = rng.normal(size=nz)
            d /= np.linalg.norm(d)
            h = 1e-5
            fd = (4 * central(z, d, h / 2) - central(z, d, h)) / 3  # Richardson: O(h^4)
            jd = j_seq @ d
            assert np.max(np.abs(jd - fd)) <= 1e-5 * max(1.0, np.max(np.abs(jd))), np.max(np.abs(jd - fd))
        return
    pytest.fail("no two-impact run of the 5-link chain within 4 s (monodromy below 1e3) from the sampled starts")

"""The simultaneous impact law (issue 12 §2, task 3): derive.impact.derive_simultaneous_reset against
the generic solve of the raw stacked equations (verify.reference.solve_simultaneous), and what
sequential resolution would do instead."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import sympy as sp

import derive
from derive import errors
from derive.evaluate import ResetEvaluator
from derive.impact import SimultaneousReset, derive_reset, derive_simultaneous_reset
from derive.model import Guard, ImpactModel
from verify.reference import RawModel, SimultaneousSolution, solve_impulse, solve_simultaneous

#: A rod (centre x, y; angle theta; half-length l) with both ends on a frictionless floor y = 0.
ROD = """
name = "rod2"
coordinates = ["x", "y", "theta"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) + I/2*theta_dot**2 - m*g*y"

[parameters]
m = 1.0
l = 0.5
I = 0.0833
g = 9.81
e = 0.5

[[guards]]
name = "right"
h = "-y - l*sin(theta)"
{law}

[[guards]]
name = "left"
h = "-y + l*sin(theta)"
{law}
"""

#: A ladder: the bottom end (x - l cos, y - l sin) on a rough floor at height v (a control, Newton),
#: the top end (x + l cos, y + l sin) against a frictionless wall x = W (energy law).
LADDER = """
name = "ladder"
coordinates = ["x", "y", "theta"]
controls = ["v"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) + I/2*theta_dot**2 - m*g*y"

[parameters]
m = 1.0
l = 0.5
I = 0.0833
g = 9.81
W = 1.0
e = 0.5

[[guards]]
name = "floor"
h = "v - y + l*sin(theta)"
law = "newton"
restitution = "e"

[[guards.constraints]]
x = "1"
theta = "l*sin(theta)"

[[guards]]
name = "wall"
h = "x + l*cos(theta) - W"
"""

NEWTON = 'law = "newton"\nrestitution = "e"'


def rod(law: str = NEWTON) -> ImpactModel:
    return derive.loads(ROD.format(law=law))


LADDER_MODEL = derive.loads(LADDER)
ROD_MODEL = rod()


def _numeric(law: SimultaneousReset) -> Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(q, qd, u, ud, p) -> (qd_plus, impulses P, form impulses, approach rates), lambdified."""
    outs = [*law.qd_plus, *law.impulses, *law.form_impulses, *law.approach_rates]
    f = sp.lambdify(list(law.args), outs, modules="numpy", cse=True)
    n, m, k = law.qd_plus.rows, law.impulses.rows, law.form_impulses.rows

    def call(
        q: np.ndarray, qd: np.ndarray, u: np.ndarray, ud: np.ndarray, p: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        o = np.array(f(*q, *qd, *u, *ud, *p), dtype=float)
        return o[:n], o[n : n + m], o[n + m : n + m + k], o[n + m + k :]

    return call


#: Lambdified raw data per (model, guards), built once (the model is kept alive with it).
_RAWS: dict[tuple[int, tuple[str, ...]], tuple[ImpactModel, list[RawModel]]] = {}


def _reference(
    model: ImpactModel,
    guards: tuple[str, ...],
    q: np.ndarray,
    qd: np.ndarray,
    u: np.ndarray,
    ud: np.ndarray,
    p: np.ndarray,
) -> SimultaneousSolution:
    key = (id(model), guards)
    if key not in _RAWS:
        _RAWS[key] = (model, [RawModel(model, g) for g in guards])
    raws = _RAWS[key][1]
    return solve_simultaneous([r.at(q, u, ud, p) for r in raws], qd, [r.restitution(p) for r in raws])


# ------------------------------------------------------------------------ (a) flat landing


def test_flat_symmetric_landing_keeps_the_rod_from_spinning() -> None:
    law = derive_simultaneous_reset(ROD_MODEL, ("right", "left"))
    _, y, th = ROD_MODEL.coordinates
    xd, yd, thd = ROD_MODEL.velocities
    m, e = ROD_MODEL.symbol("m"), ROD_MODEL.symbol("e")
    flat = {y: 0, th: 0, thd: 0}
    assert sp.simplify(law.qd_plus[2].xreplace(flat)) == 0  # exactly no spin
    assert sp.simplify(law.qd_plus[1].xreplace(flat) + e * yd) == 0  # y_dot^+ = -e y_dot^-
    assert sp.simplify(law.qd_plus[0].xreplace(flat) - xd) == 0  # frictionless: x_dot unchanged
    for p_i in law.impulses:
        assert sp.simplify(p_i.xreplace(flat) + (1 + e) * m * yd / 2) == 0  # P = (1 + e) m |y_dot| / 2
    f = _numeric(law)
    p = np.array(ROD_MODEL.parameter_values)
    vp, imp, _, rates = f(np.zeros(3), np.array([0.7, -2.0, 0.0]), [], [], p)
    assert vp[2] == 0.0 and np.all(imp > 0) and np.all(rates > 0)
    np.testing.assert_allclose(imp, [1.5, 1.5], rtol=1e-14)


# ---------------------------------------------------------------- (b) sequential resolution


def test_sequential_resolution_spins_the_rod() -> None:
    """Resolving the right end and then the left end (single-guard laws) leaves the rod spinning."""
    p = np.array(ROD_MODEL.parameter_values)
    q, v = np.zeros(3), np.array([0.7, -2.0, 0.0])
    right = ResetEvaluator(derive_reset(ROD_MODEL, "right"), p)
    left = ResetEvaluator(derive_reset(ROD_MODEL, "left"), p)
    first = right(q, v)
    assert first.qd_plus is not None
    second = left(q, first.qd_plus)  # the left end still approaches after the right end's impulse
    assert second.qd_plus is not None
    sequential = second.qd_plus
    simultaneous, _, _, _ = _numeric(derive_simultaneous_reset(ROD_MODEL, ("right", "left")))(q, v, [], [], p)
    assert simultaneous[2] == 0.0
    assert abs(sequential[2]) > 1.0  # rad/s of spin that the simultaneous law does not produce
    # The order matters too: left-then-right spins the other way.
    other = right(q, left(q, v).qd_plus)  # type: ignore[arg-type]
    assert other.qd_plus is not None and other.qd_plus[2] == pytest.approx(-sequential[2], rel=1e-12)


# ---------------------------------------------------------------- (c) a pulling impulse


def test_negative_impulse_is_reported_as_not_defined() -> None:
    """A body with I > m l^2 landing with spin: the slow end would have to pull (P < 0)."""
    law = derive_simultaneous_reset(ROD_MODEL, ("right", "left"))
    f = _numeric(law)
    p = np.array(ROD_MODEL.parameter_values)
    p[ROD_MODEL.parameters.index(ROD_MODEL.symbol("I"))] = 0.5  # 2 m l^2
    q, v = np.zeros(3), np.array([0.0, -1.0, 1.5])  # right end approaches at 0.25, left at 1.75 m/s
    _, imp, _, rates = f(q, v, [], [], p)
    assert np.all(rates > 0)
    assert imp[0] < 0 < imp[1]
    ref = _reference(ROD_MODEL, ("right", "left"), q, v, np.zeros(0), np.zeros(0), p)
    assert not ref.defined
    np.testing.assert_allclose(ref.impulses, imp, rtol=1e-12)
    # The thin rod (I = m l^2 / 3) at the same state: both push, the law applies.
    _, imp_thin, _, _ = f(q, v, [], [], np.array(ROD_MODEL.parameter_values))
    assert np.all(imp_thin > 0)


# ------------------------------------------------------------- (d) closed form vs generic


def _ladder_states(count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Both ends in contact: y = v + l sin(theta), x = W - l cos(theta); both approach."""
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    while len(out) < count:
        th, v_h = rng.uniform(0.2, 1.3), rng.uniform(-0.5, 0.5)
        q = np.array([1.0 - 0.5 * np.cos(th), v_h + 0.5 * np.sin(th), th])
        qd, ud = rng.normal(size=3) * 2.0, rng.normal(size=1) * 0.5
        s_floor = ud[0] - qd[1] + 0.5 * np.cos(th) * qd[2]
        s_wall = qd[0] - 0.5 * np.sin(th) * qd[2]
        if s_floor > 0.05 and s_wall > 0.05:
            out.append((q, qd, np.array([v_h]), ud))
    return out


def test_closed_form_matches_generic_solve_ladder() -> None:
    """200 random approaching states of the ladder (moving rough floor, Newton; frictionless wall, e = 1)."""
    law = derive_simultaneous_reset(LADDER_MODEL, ("floor", "wall"))
    assert law.restitutions[1] == 1 and law.form_guards == ("floor",)
    f = _numeric(law)
    p = np.array(LADDER_MODEL.parameter_values)
    raws = [RawModel(LADDER_MODEL, g) for g in ("floor", "wall")]
    worst = 0.0
    undefined = 0
    for q, qd, u, ud in _ladder_states(200, seed=1):
        vp, imp, lam, rates = f(q, qd, u, ud, p)
        ref = _reference(LADDER_MODEL, ("floor", "wall"), q, qd, u, ud, p)
        got, want = np.concatenate([vp, imp, lam]), np.concatenate([ref.qd_plus, ref.impulses, ref.form_impulses])
        worst = max(worst, float(np.max(np.abs(got - want)) / max(1.0, float(np.max(np.abs(want))))))
        assert np.all(rates > 0)
        undefined += not ref.defined
        rf, rw = (r.at(q, u, ud, p) for r in raws)
        assert rf.forms @ vp == pytest.approx(0.0, abs=1e-11)  # the bottom end does not slip
        assert rf.a @ vp + rf.b == pytest.approx(-0.5 * (rf.a @ qd + rf.b), rel=1e-10, abs=1e-11)
        assert rw.a @ vp + rw.b == pytest.approx(-(rw.a @ qd + rw.b), rel=1e-10, abs=1e-11)
    assert worst <= 1e-9, worst
    assert 0 < undefined < 200  # both cases occur among random states


def test_closed_form_matches_generic_solve_rod() -> None:
    """200 random approaching states of the two-ended rod (theta = 0 or pi, any velocities)."""
    for law_text in (NEWTON, ""):
        model = rod(law_text)
        f = _numeric(derive_simultaneous_reset(model, ("right", "left")))
        p = np.array(model.parameter_values)
        rng = np.random.default_rng(2)
        n_ok = 0
        while n_ok < 100:
            q = np.array([rng.uniform(-1, 1), 0.0, rng.choice([0.0, np.pi])])
            qd = rng.normal(size=3) * 2
            vp, imp, lam, rates = f(q, qd, [], [], p)
            if not np.all(rates > 0.05):
                continue
            n_ok += 1
            ref = _reference(model, ("right", "left"), q, qd, np.zeros(0), np.zeros(0), p)
            np.testing.assert_allclose(
                np.concatenate([vp, imp]), np.concatenate([ref.qd_plus, ref.impulses]), rtol=1e-9, atol=1e-9
            )
            assert lam.size == 0


def test_energy_law_guards_conserve_energy_without_forms() -> None:
    """e_i = 1 for energy-law guards: E^+ = E^- on stationary frictionless guards (the docstring's proof),
    and the energy_change expression equals the computed change."""
    model = rod("")
    law = derive_simultaneous_reset(model, ("right", "left"))
    assert law.laws == ("energy", "energy") and law.restitutions == (1, 1)
    f = _numeric(law)
    de_f = sp.lambdify(list(law.args), law.energy_change)
    raw = RawModel(model, "right")
    p = np.array(model.parameter_values)
    rng = np.random.default_rng(4)
    for _ in range(50):
        q, qd = np.array([0.0, 0.0, 0.0]), rng.normal(size=3)
        qd[1] = -abs(qd[1]) - 0.5 * abs(qd[2]) - 0.1  # both ends approach
        vp, *_ = f(q, qd, [], [], p)
        assert raw.energy(q, vp, p) == pytest.approx(raw.energy(q, qd, p), rel=1e-12)
        assert float(de_f(*q, *qd, *p)) == pytest.approx(0.0, abs=1e-12)
    # With forms (the ladder) the energy_change expression still equals E^+ - E^-.
    law = derive_simultaneous_reset(LADDER_MODEL, ("floor", "wall"))
    f, de_f = _numeric(law), sp.lambdify(list(law.args), law.energy_change)
    lad = RawModel(LADDER_MODEL, "floor")
    p = np.array(LADDER_MODEL.parameter_values)
    for q, qd, u, ud in _ladder_states(30, seed=6):
        vp, *_ = f(q, qd, u, ud, p)
        assert float(de_f(*q, *qd, *u, *ud, *p)) == pytest.approx(
            lad.energy(q, vp, p) - lad.energy(q, qd, p), abs=1e-10
        )


# --------------------------------------------------------------- (e) one guard = Newton law


@pytest.mark.parametrize("guard", ["floor", "wall"])
def test_one_guard_reduces_to_the_single_guard_law(guard: str) -> None:
    """floor: Newton with sticking (c != 0); wall: the energy law without forms (= Newton e = 1)."""
    single = derive_reset(LADDER_MODEL, guard)
    ev = ResetEvaluator(single, LADDER_MODEL.parameter_values)
    f = _numeric(derive_simultaneous_reset(LADDER_MODEL, (guard,)))
    raw = RawModel(LADDER_MODEL, guard)
    p = np.array(LADDER_MODEL.parameter_values)
    for q, qd, u, ud in _ladder_states(50, seed=8):
        res = ev(q, qd, u, ud)
        assert res.qd_plus is not None and res.eps is not None and res.lam is not None
        vp, imp, lam, _ = f(q, qd, u, ud, p)
        np.testing.assert_allclose(vp, res.qd_plus, rtol=1e-11, atol=1e-11)
        # Normal impulse: P = -eps_raw = -(eps - (c . lam) / gamma) (derive.impact, "which rows").
        r = raw.at(q, u, ud, p)
        grad = np.linalg.solve(r.mass, r.a)
        eps_raw = res.eps - (r.forms @ grad) @ res.lam / (r.a @ grad)
        assert imp[0] == pytest.approx(-eps_raw, rel=1e-10)
        np.testing.assert_allclose(lam, res.lam, rtol=1e-10, atol=1e-12)
        ref, eps2, _ = solve_impulse(r, qd, raw.restitution(p), rows="raw") if guard == "floor" else (vp, -imp[0], 0)
        np.testing.assert_allclose(ref, vp, rtol=1e-10, atol=1e-10)
        assert eps2 == pytest.approx(-imp[0], rel=1e-9)


# ------------------------------------------------------------------------------ bad input


def test_bad_guard_sets_are_model_errors() -> None:
    with pytest.raises(errors.SchemaError, match=r"model has no guard 'ceiling'; guards are right, left"):
        derive_simultaneous_reset(ROD_MODEL, ("right", "ceiling"))
    with pytest.raises(errors.SchemaError, match="named twice"):
        derive_simultaneous_reset(ROD_MODEL, ("right", "right"))
    with pytest.raises(errors.SchemaError, match="at least one guard"):
        derive_simultaneous_reset(ROD_MODEL, ())


def test_dependent_stacks_are_constraint_errors() -> None:
    # Both ends rough: 2 differentials + 2 forms on 3 coordinates.
    rough = ROD.replace("{law}", NEWTON + '\n\n[[guards.constraints]]\nx = "1"\ntheta = "l*sin(theta)"')
    with pytest.raises(errors.ConstraintError, match="differentials and forms are linearly dependent") as info:
        derive_simultaneous_reset(derive.loads(rough.format()), ("right", "left"))
    assert "\n" not in str(info.value)
    # Two guards with parallel differentials (a floor and a lower floor): dependent everywhere.
    y, yd = sp.symbols("y y_dot")
    model = ImpactModel("two_floors", [y], yd**2 / 2 - 9.81 * y, guards=[Guard("a", -y), Guard("b", -y - 1)])
    with pytest.raises(errors.ConstraintError, match="linearly dependent"):
        derive_simultaneous_reset(model, ("a", "b"))
    x, xd = sp.symbols("x x_dot")
    model = ImpactModel(
        "parallel", [x, y], (xd**2 + yd**2) / 2, guards=[Guard("a", x + y), Guard("b", 2 * x + 2 * y - 1)]
    )
    with pytest.raises(errors.ConstraintError, match="linearly dependent"):
        derive_simultaneous_reset(model, ("a", "b"))


def _particle(n: int, guards: list[Guard]) -> ImpactModel:
    """A particle with a constant dense mass matrix M = I + 0.4 (ones - I) on n coordinates."""
    q = sp.symbols(f"q0:{n}", real=True)
    qd = sp.symbols(" ".join(f"q{i}_dot" for i in range(n)), real=True)
    mass = sp.Matrix(n, n, lambda i, j: 1 if i == j else sp.Rational(2, 5))
    lag = (sp.Matrix(qd).T * mass * sp.Matrix(qd))[0, 0] / 2
    return ImpactModel(f"particle{n}", list(q), lag, parameters={"e": 0.3}, guards=guards)


@pytest.mark.parametrize("case", ["dense-3-adjugate", "dense-4-lu"])
def test_dense_mass_matrix_and_the_lu_path(case: str) -> None:
    """A corner of two walls q0 <= 1, q1 <= 1 for a particle with a dense M: the adjugate path
    (3 coordinates, 2 rows) and the LU path (4 coordinates, 2 walls with one form each, 4 rows)."""
    q0, q1, q2, q3 = sp.symbols("q0:4", real=True)
    e = sp.Symbol("e", real=True)
    if case == "dense-3-adjugate":
        model = _particle(3, [Guard("a", q0 - 1, law="newton", restitution=e), Guard("b", q1 - 1)])
    else:
        model = _particle(
            4,
            [
                Guard("a", q0 - 1, ({q2: 1, q3: 1},), law="newton", restitution=e),
                Guard("b", q1 - 1, ({q2: 1, q3: -1},)),
            ],
        )
    n = len(model.coordinates)
    f = _numeric(derive_simultaneous_reset(model, ("a", "b")))
    p = np.array(model.parameter_values)
    rng = np.random.default_rng(10)
    for _ in range(50):
        q = np.concatenate([[1.0, 1.0], rng.normal(size=n - 2)])
        qd = rng.normal(size=n)
        qd[:2] = np.abs(qd[:2]) + 0.1  # both walls approached
        vp, imp, lam, rates = f(q, qd, [], [], p)
        assert np.all(rates > 0)
        ref = _reference(model, ("a", "b"), q, qd, np.zeros(0), np.zeros(0), p)
        np.testing.assert_allclose(
            np.concatenate([vp, imp, lam]),
            np.concatenate([ref.qd_plus, ref.impulses, ref.form_impulses]),
            rtol=1e-10,
            atol=1e-10,
        )
        np.testing.assert_allclose(vp[:2], [-0.3 * qd[0], -qd[1]], rtol=1e-12)

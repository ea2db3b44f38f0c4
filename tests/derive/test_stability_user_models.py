"""`impactgen stability` on user models that it used to refuse (issue 12 §3): guards linear in no
coordinate (double and triple pendulum against a wall, a point mass in a circle or an ellipse under
gravity) get the full-state section, a rod whose two ends can strike the floor the sequence-free map
("the next impact, whatever guard"); runs that end are named (Zeno, persistent contact, no further
impact), each with exit status 2 and one line.  One orbit of each kind is checked independently: the
flight evaluator and the reset evaluators re-run over several periods, and the multipliers against
finite differences of the map."""

from __future__ import annotations

import functools
import math
import re
from pathlib import Path

import numpy as np
import pytest

import derive
from derive.orbits import find_periodic_orbit, newton_tolerance, orbit_from_trajectory
from derive.return_maps import (
    NO_FURTHER_IMPACT,
    PERSISTENT_CONTACT,
    ZENO,
    FullSection,
    classify_ending,
    release_full,
    simulate_impacts,
    zeno_estimate,
)
from impactgen.cli import main

CHAIN_L = {
    2: "(m1 + m2)/2*l1**2*q1_dot**2 + m2/2*l2**2*q2_dot**2 + m2*l1*l2*cos(q1 - q2)*q1_dot*q2_dot"
    " + (m1 + m2)*g*l1*cos(q1) + m2*g*l2*cos(q2)",
    3: "(m1 + m2 + m3)/2*l1**2*q1_dot**2 + (m2 + m3)/2*l2**2*q2_dot**2 + m3/2*l3**2*q3_dot**2"
    " + (m2 + m3)*l1*l2*cos(q1 - q2)*q1_dot*q2_dot + m3*l1*l3*cos(q1 - q3)*q1_dot*q3_dot"
    " + m3*l2*l3*cos(q2 - q3)*q2_dot*q3_dot"
    " + (m1 + m2 + m3)*g*l1*cos(q1) + (m2 + m3)*g*l2*cos(q2) + m3*g*l3*cos(q3)",
}


def chain_wall(n: int, w: float = 0.5, law: str = "") -> str:
    """An n-link pendulum (unit masses and lengths) whose tip strikes a wall at x = w."""
    qs = [f"q{i + 1}" for i in range(n)]
    params = "".join(f"m{i + 1} = 1.0\nl{i + 1} = 1.0\n" for i in range(n))
    tip = " + ".join(f"l{i + 1}*sin(q{i + 1})" for i in range(n))
    return (
        f'name = "pendulum{n}_wall"\ncoordinates = {qs!r}\nlagrangian = "{CHAIN_L[n]}"\n\n'
        f'[parameters]\n{params}g = 9.81\nw = {w}\n\n[[guards]]\nname = "wall"\n{law}h = "{tip} - w"\n'
    ).replace("'", '"')


def container(a: float = 1.0, b: float = 1.0, law: str = "") -> str:
    """A point mass under gravity inside the ellipse x^2/a^2 + y^2/b^2 <= 1 (a circle for a = b)."""
    return f"""name = "container"
coordinates = ["x", "y"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) - m*g*y"

[parameters]
m = 1.0
g = 9.81
a = {a}
b = {b}

[[guards]]
name = "rim"
{law}h = "x**2/a**2 + y**2/b**2 - 1"
"""


def rod(law: str = "") -> str:
    """A rod (centre x, y, angle phi) falling onto the floor y = 0; either end can strike it."""
    return f"""name = "falling_rod"
coordinates = ["x", "y", "phi"]
lagrangian = "m/2*(x_dot**2 + y_dot**2) + m*l**2/24*phi_dot**2 - m*g*y"

[parameters]
m = 1.0
l = 1.0
g = 9.81

[[guards]]
name = "left"
{law}h = "l/2*sin(phi) - y"

[[guards]]
name = "right"
{law}h = "-l/2*sin(phi) - y"
"""


NEWTON = 'law = "newton"\nrestitution = {e}\n'


def cli(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, *args: str) -> tuple[int, str, str]:
    path = tmp_path / "model.toml"
    path.write_text(text)
    rc = main(["stability", str(path), *args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "nan" not in out.lower()
    return rc, out, err


def one_line_error(rc: int, out: str, err: str, *needles: str) -> None:
    assert rc == 2, out + err
    assert len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, (needle, err)


@functools.cache
def loaded(text: str) -> derive.ImpactModel:
    return derive.loads(text)


def tangent_multipliers_by_differences(fs: FullSection, x: np.ndarray, period: int, h: float = 1e-6) -> np.ndarray:
    """Eigenvalues of the central-difference Jacobian of P^n restricted to the guard's tangent space."""

    def pn(y: np.ndarray) -> np.ndarray:
        for _ in range(period):
            y = fs.step(y)[0]
        return y

    jac = np.column_stack([(pn(x + h * e) - pn(x - h * e)) / (2 * h) for e in np.eye(x.size)])
    grad = fs.constraint(fs.section_guard(x)).gradient(x)
    _, _, vt = np.linalg.svd(grad.reshape(1, -1))
    basis = vt[1:].T
    return np.linalg.eigvals(basis.T @ jac @ basis)


def replay(fs: FullSection, x: np.ndarray, impacts: int) -> tuple[np.ndarray, list[str]]:
    """The state after ``impacts`` impacts from x, by the flight evaluator and the reset evaluators alone."""
    pm, n = fs.poincare, fs.n
    z = fs.full(x)
    guards = []
    for _ in range(impacts):
        fl = pm.flight(z[:n], z[n:], [], fs.p)
        assert fl.status == 0 and fl.q is not None and fl.qd is not None and fl.guard is not None, fl.message
        r = pm.resets[fl.guard].evaluate(fl.q, fl.qd, [], [], fs.p)
        assert r.status == 0 and r.qd_plus is not None, r.message
        z = np.concatenate([fl.q, r.qd_plus])
        guards.append(fl.guard)
    return fs.reduce(z), guards


def same_moduli(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    return bool(np.allclose(np.sort(np.abs(a)), np.sort(np.abs(b)), atol=tol))


# ---------------------------------------------------------------- circle and ellipse under gravity


def test_circle_billiard_vertical_bounce(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Dropped from rest at height H above the bottom of a circle of radius R, the mass bounces vertically:
    a period-1 orbit whose multipliers on the energy level have the trace 2 - 8H/R (the billiard's
    focusing at the curved bottom; H = 1.5, R = 1: -10), i.e. -0.101021 and -9.898979."""
    rc, out, err = cli(tmp_path, capsys, container(), "--release", "0,0.5", "--bounces", "20")
    assert rc == 0, err
    for needle in [
        "on the full post-impact state (x, y, x_dot, y_dot)",
        "full-state section (guard 'rim' is linear in no coordinate, so none can be eliminated)",
        "periodic orbit: period 1 (map steps)",
        "guards hit along one period: rim",
        "point 0: x = 0.000000, y = -1.000000, x_dot = 0.000000, y_dot = 5.424942",
        "trivial multiplier 0.000000: the direction off the section (guard rim",
        "multipliers on the section (the guard's tangent space): moduli 0.101021, 1.000000, 9.898979",
        "energy direction: multiplier 1.0000000000",
        "multipliers on the energy level: 0.101021, 9.898979",
        "verdict: unstable",
    ]:
        assert needle in out, needle

    model = loaded(container())
    fs = FullSection(model)
    for drop, trace in [(0.5, -10.0), (-0.75, 0.0)]:
        x0 = release_full(model, fs, [0.0, drop])
        run = simulate_impacts(fs.advance, x0, 10, energy=fs.energy.value)
        assert run.ending.ok and run.guards == ["rim"] * 10
        orbit = orbit_from_trajectory(
            fs.step, run.trajectory, [fs.energy], constraints=[fs.constraint("rim")], roundoff=fs.roundoff
        )
        assert orbit.period == 1 and orbit.constraints[0][1] == pytest.approx(0.0, abs=1e-12)
        assert float(np.sum(orbit.level_multipliers).real) == pytest.approx(trace, abs=1e-9)
        assert same_moduli(tangent_multipliers_by_differences(fs, orbit.points[0], 1), orbit.tangent_multipliers, 1e-6)
    assert orbit.verdict == "not exponentially stable (a multiplier on the unit circle)"  # H = R/4: elliptic


def test_ellipse_billiard_and_the_c_backend_falls_back(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = cli(tmp_path, capsys, container(1.5, 1.0), "--release", "0,0", "--bounces", "5", "--backend", "c")
    assert rc == 0, err
    assert "this model's full-state section uses the symbolic map" in out  # closed-form flights: no impact map
    assert "evaluated by the symbolic map (Python)" in out
    assert "periodic orbit: period 1 (map steps)" in out and "point 0: x = 0.000000, y = -1.000000" in out


def test_zeno_in_a_container_with_restitution(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Restitution e = 0.5: the gaps 2 v_k / g shrink by e, and the impacts accumulate at
    t_inf = 2 v_0 e / (g (1 - e)) after the first section state (v_0 = sqrt(2 g H), H = 1.5)."""
    text = container(law=NEWTON.format(e=0.5))
    rc, out, err = cli(tmp_path, capsys, text, "--release", "0,0.5")
    one_line_error(rc, out, err, "Zeno: the impacts accumulate", "ratio r = 0.5 per impact", "comes to rest")
    model = loaded(text)
    fs = FullSection(model)
    run = simulate_impacts(
        fs.advance, release_full(model, fs, [0.0, 0.5]), 1000, normal_acceleration=fs.normal_acceleration
    )
    v0 = math.sqrt(2 * 9.81 * 1.5)
    assert run.ending.kind == ZENO and run.ending.ratio == pytest.approx(0.5, rel=1e-6)
    assert run.ending.t_inf == pytest.approx(2 * v0 * 0.5 / (9.81 * 0.5), rel=1e-6)


def test_persistent_contact_after_a_plastic_impact(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = cli(tmp_path, capsys, container(law=NEWTON.format(e=0.0)), "--release", "0.1,0.3")
    one_line_error(rc, out, err, "persistent contact:", "on guard 'rim' has zero normal velocity", "d2h/dt2 = 20 > 0")


def test_full_section_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = container()
    one_line_error(*cli(tmp_path, capsys, text, "--section", "reduced"), "--section reduced: guard 'rim' is linear")
    one_line_error(*cli(tmp_path, capsys, text, "--eliminate", "x"), "cannot eliminate 'x' from guard 'rim'")
    one_line_error(*cli(tmp_path, capsys, text, "--sequence", "any", "--eliminate", "y"), "--eliminate chooses")
    one_line_error(*cli(tmp_path, capsys, text, "--start", "0,0,0,1"), "--start: a full-section state is a post")
    one_line_error(*cli(tmp_path, capsys, text, "--release", "0,0.5", "--tol", "0.5"), "--tol must be a number")
    one_line_error(*cli(tmp_path, capsys, text, "--release", "0,-2"), "beyond guard 'rim'")
    # A start on the guard with --period: Newton from it; a demanding --tol is honoured or named.
    rc, out, err = cli(tmp_path, capsys, text, "--start", "0,-1,0,4", "--period", "1", "--tol", "1e-13")
    assert rc == 0 and "Newton on P^1 from the start" in out and "(tolerance 5.00e-13" in out, out + err


# ---------------------------------------------------------------- pendulums against a wall


def test_double_pendulum_against_a_wall(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A brake orbit (released from rest, it strikes the wall along its normal and retraces its path):
    Newton from one flight after a nearby release; elliptic (multipliers on |z| = 1 on the level)."""
    text = chain_wall(2)
    rc, out, err = cli(tmp_path, capsys, text, "--release=-0.5,-0.37", "--bounces", "1", "--period", "1")
    assert rc == 0, err
    for needle in [
        "full-state section (guard 'wall' is linear in no coordinate",
        "periodic orbit: period 1 (map steps)",
        "point 0: q1 = 0.139407, q2 = 0.369387, q1_dot = -0.175878, q2_dot = -1.925126",
        "trivial multiplier 0.000000",
        "multipliers on the energy level: 1.000000, 1.000000",
        "verdict: not exponentially stable (a multiplier on the unit circle)",
    ]:
        assert needle in out, needle

    model = loaded(text)
    fs = FullSection(model)
    assert fs.roundoff == pytest.approx(1e-12)  # numerical flights: the integrator's tolerance
    x0 = release_full(model, fs, [-0.5, -0.37])
    orbit = find_periodic_orbit(fs.step, x0, 1, [fs.energy], constraints=[fs.constraint("wall")], roundoff=1e-12)
    assert orbit.tolerance > 1e-11 * (1 + float(np.max(np.abs(x0))))  # scaled to the map's accuracy
    x = orbit.points[0]
    back, guards = replay(fs, x, 3)
    assert guards == ["wall"] * 3 and np.max(np.abs(back - x)) < 3 * orbit.tolerance
    assert same_moduli(tangent_multipliers_by_differences(fs, x, 1), orbit.tangent_multipliers, 1e-5)


def test_double_pendulum_endings(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Restitution 0.5 against a wall left of the hanging position (w = -0.2): the pendulum leans on it
    and the impacts accumulate; against a wall right of it (w = 0.5, e = 0.2) the swing dies out below it."""
    rc, out, err = cli(tmp_path, capsys, chain_wall(2, -0.2, NEWTON.format(e=0.5)), "--release=-0.3,-0.3")
    # Flight durations halve (r = e = 0.5): the impacts accumulate at t_inf ~ 1.9986. (Before the
    # event location bracketed returns within one step from the step's lowest point, a spurious
    # root at t ~ 0 let the tip pass through the wall for 2.86 s and put t_inf at 5.54.)
    one_line_error(rc, out, err, "Zeno: the impacts accumulate", "ratio r = ", "t_inf ~ ")
    # The fitted ratio and limit depend on the last few gaps, which differ by rounding between
    # machines (0.4998 and 0.499792 seen): compare them with the restitution, not digit by digit.
    r = float(re.search(r"ratio r = ([0-9.eE+-]+)", err).group(1))  # type: ignore[union-attr]
    t_inf = float(re.search(r"t_inf ~ ([0-9.eE+-]+)", err).group(1))  # type: ignore[union-attr]
    assert abs(r - 0.5) < 2e-3 and abs(t_inf - 1.9986) < 2e-3, (r, t_inf)
    model = loaded(chain_wall(2, 0.5, NEWTON.format(e=0.2)))
    fs = FullSection(model, t_max=5.0)
    run = simulate_impacts(fs.advance, release_full(model, fs, [-0.5, -0.37]), 50, energy=fs.energy.value)
    assert run.ending.kind == NO_FURTHER_IMPACT and "never reaches a guard" in run.ending.summary


def test_triple_pendulum_against_a_wall(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = cli(tmp_path, capsys, chain_wall(3), "--release=-0.5,-0.4,-0.3", "--bounces", "1", "--period", "1")
    assert rc == 0, err
    for needle in [
        "state (q1, q2, q3, q1_dot, q2_dot, q3_dot)",
        "periodic orbit: period 1 (map steps)",
        "point 0: q1 = 0.164886, q2 = 0.160326, q3 = 0.177145",
        "trivial multiplier 0.000000",
        "multipliers on the energy level: 1.000000, 1.000000, 1.000000, 1.000000",
    ]:
        assert needle in out, needle


# ---------------------------------------------------------------- the falling rod: no fixed guard order


def test_falling_rod_sequence_free(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Dropped upright, the rod bounces on its lower end (an unstable period-1 orbit); tilted, it strikes
    the floor with either end in no fixed order (the sequence-free map follows it)."""
    upright = "0,1," + repr(math.pi / 2)
    rc, out, err = cli(tmp_path, capsys, rod(), "--release", upright, "--bounces", "1", "--period", "1")
    assert rc == 0, err
    for needle in [
        "one step is the next impact, whatever guard",
        "2 guards and no --sequence",
        "cyclic coordinates dropped (absent from M, V, guards and constraints): x",
        "guards hit along one period: left",
        "multipliers on the energy level: 0.038519, 1.000000, 25.961481",
        "verdict: unstable",
    ]:
        assert needle in out, needle
    one_line_error(
        *cli(tmp_path, capsys, rod(), "--release", "0,1,0.5", "--sequence", "left"),
        "other guard: after 1 impact",
        "use --sequence any",
    )
    one_line_error(*cli(tmp_path, capsys, rod(), "--release", "0,1,0.5", "--bounces", "30"), "does not repeat")
    rc, out, err = cli(tmp_path, capsys, rod(NEWTON.format(e=0.5)), "--release", "0,1,0.5")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "the run from the start ends: " in err

    model = loaded(rod())
    fs = FullSection(model)
    run = simulate_impacts(fs.advance, release_full(model, fs, [0.0, 1.0, 0.5]), 30)
    assert run.ending.ok and {"left", "right"} <= set(run.guards)
    i = next(k for k in range(1, 30) if run.guards[k] == run.guards[k - 1])  # the order is not alternating
    assert i > 0
    x = run.states[5]
    back, guards = replay(fs, x, 4)
    assert guards == run.guards[5:9] and np.max(np.abs(back - run.states[9])) < 1e-9


def test_full_section_reproduces_the_reduced_one(capsys: pytest.CaptureFixture[str]) -> None:
    """Paper 1's disk on the parabola on the full-state section (--sequence any): the same period-2 orbit,
    det(zI - DP^2) gains the trivial factor z, and the multipliers on the energy level are unchanged."""
    assert main(["stability", "disk_on_parabola_vertical", "--sequence", "any"]) == 0
    out = capsys.readouterr().out
    for needle in [
        "one step is the next impact, whatever guard",
        "point 0: x = 0.570088, y = 0.425000",
        "guards hit along one period: surface, surface",
        "coefficients (z^5 first): [1, -2.79906, 2.7765, -0.977444,",
        "trivial multiplier 0.000000",
        "multipliers on the energy level: 0.000000, 0.988658, 0.988658",
        "verdict: exponentially stable on its level set (spectral radius 0.988658)",
        "along the level: converges",
    ]:
        assert needle in out, needle


# ---------------------------------------------------------------- the pieces


def test_classify_and_estimate() -> None:
    gaps = [0.5 * 0.8**k for k in range(30)]
    r, t_inf, w = zeno_estimate(gaps)  # type: ignore[misc]
    assert w == 1 and r == pytest.approx(0.8) and t_inf == pytest.approx(sum(gaps) + gaps[-1] * 4, rel=1e-12)
    alternating = [g for k in range(20) for g in (0.3 * 0.7**k, 0.1 * 0.7**k)]
    assert zeno_estimate(alternating) is not None and zeno_estimate([1.0, 0.5, 1.0, 0.5] * 5) is None
    settling = [1.0 + 5.0 * 0.9**k for k in range(30)]
    assert zeno_estimate(settling) is not None  # steady shrinking ratios ...
    states = np.zeros((31, 1))
    assert classify_ending(states, ["g"] * 30, settling, 30, None).ok  # ... but gaps tending to 1 do not accumulate
    assert classify_ending(states, ["g"] * 30, gaps, 30, None).kind == ZENO
    assert classify_ending(states[:1], [], [], 5, None, blowup="step 1: |x| > 1e8").kind == "diverges"


def test_default_tolerance_follows_the_conditioning() -> None:
    a = np.diag([3.0, 1e6])

    def step(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return a @ x, a

    tol, kappa = newton_tolerance(step, [0.0, 0.0], 2)
    assert kappa == pytest.approx(1 + 1e6 + 1e12)
    assert tol == 1e-6  # capped: 64 eps kappa = 1.4e-2
    tol, kappa = newton_tolerance(step, [0.0, 0.0], 1, roundoff=1e-20)
    assert tol == 1e-11 and kappa == pytest.approx(1 + 1e6)
    assert PERSISTENT_CONTACT == "persistent contact"

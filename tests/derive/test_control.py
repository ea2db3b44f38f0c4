"""Feedback laws as data (issue 18, derive.control): declaring, linearising, regions in the gains.

Independent checks:

* the ball on an elastic moving table (tests/models/ball_controlled_table.toml): v[k+1] = v[k] + 2 u_dot
  exactly, so each law's characteristic polynomial and region are derived by hand here;
* paper 2's PI law (13) as controller 'pi' of wedge_billiard, on the exact billiard, against the region
  that verify.paper2.wedge_control derives from the paper's model (12), and against the independent exact
  simulator (verify.paper2.pi_control, verify.paper2.wedge_sim) at gains inside and outside;
* law (15) as controller 'energy': its interval against verify.paper2.stability_claims' exact-billiard
  interval (built in paper coordinates (V_n, V_r), cross-checked there against the independent simulator)
  and the independent exact runs (verify.paper2.energy_control.exact);
* the vibrating table with a discrete kick (examples/table_feedback.toml): the target against the
  period-one closed form, and J against central differences of an independent NumPy/SciPy simulator
  of the ball, the table and the law; closed-loop runs of that simulator inside and outside the region.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq

import derive
from derive.control import ClosedLoop, ControllerError, analyse, grid_check, load_controller_file, run
from derive.errors import ModelError
from impactgen.cli import main
from tests.paths import ROOT

TABLE = ROOT / "tests" / "models" / "ball_controlled_table.toml"
TABLE_CONTROLLERS = ROOT / "tests" / "controllers" / "ball_controlled_table.toml"
FEEDBACK = ROOT / "examples" / "table_feedback.toml"


def _table_controller(name: str, fresh: bool = False):
    model = derive.load(str(TABLE), fresh=fresh)
    (c,) = [c for c in load_controller_file(str(TABLE_CONTROLLERS), model) if c.name == name]
    return model, c


def _same_region(a: sp.Basic, b: sp.Basic, gains: list[sp.Symbol], box: float = 3.0, n: int = 61) -> bool:
    fa, fb = sp.lambdify(gains, a, "numpy"), sp.lambdify(gains, b, "numpy")
    pts = np.linspace(-box, box, n) + 1e-3  # off the rational grid lines where boundaries sit
    grid = np.meshgrid(*[pts] * len(gains))
    return bool(np.all(np.asarray(fa(*grid)) == np.asarray(fb(*grid))))


# ------------------------------------------------------------------ hand-derived regions


def test_proportional_law_on_the_elastic_table() -> None:
    model, c = _table_controller("p")
    an = analyse(ClosedLoop(model, c))
    (k,) = c.gains
    z = sp.Symbol("z")
    assert an.lin.exact and an.lin.names == ["y_dot"]
    assert sp.expand(an.lin.charpoly - (z - (1 - 2 * k))) == 0  # v' - v_bar = (1 - 2k)(v - v_bar)
    assert an.simple == sp.And(k > 0, k < 1)
    assert an.intervals["k"] == [pytest.approx((0.0, 1.0), abs=1e-12)]
    assert an.rank == 1 and an.stable_at_defaults and an.radius_at_defaults == pytest.approx(0.5)


def test_pi_law_with_a_controller_state() -> None:
    model, c = _table_controller("pi")
    loop = ClosedLoop(model, c)
    an = analyse(loop)
    kp, ki = c.gains
    z = sp.Symbol("z")
    # e' = e + 2(-k_p e - k_i I), I' = I + e: z^2 - (2 - 2k_p) z + 1 - 2k_p + 2k_i
    assert loop.names == ["y_dot", "I"]
    assert sp.expand(an.lin.charpoly - (z**2 - (2 - 2 * kp) * z + 1 - 2 * kp + 2 * ki)) == 0
    # Jury by hand: p(1) = 2k_i > 0, p(-1) = 4 - 4k_p + 2k_i > 0, |1 - 2k_p + 2k_i| < 1
    hand = sp.And(ki > 0, 4 - 4 * kp + 2 * ki > 0, 1 - 2 * kp + 2 * ki < 1, 1 - 2 * kp + 2 * ki > -1)
    assert _same_region(an.simple, hand, [kp, ki])
    checked, bad, _ = grid_check(an)
    assert checked > 1000 and bad == 0


def test_memory_of_the_previous_state() -> None:
    model, c = _table_controller("memory")
    loop = ClosedLoop(model, c)
    an = analyse(loop)
    k, cc = c.gains
    z = sp.Symbol("z")
    # e' = e - 2k e - 2c (e - e_prev): z^2 - (1 - 2k - 2c) z - 2c
    assert loop.names == ["y_dot", "y_dot_prev"]
    assert sp.expand(an.lin.charpoly - (z**2 - (1 - 2 * k - 2 * cc) * z - 2 * cc)) == 0
    hand = sp.And(1 - (1 - 2 * k - 2 * cc) - 2 * cc > 0, 1 + (1 - 2 * k - 2 * cc) - 2 * cc > 0, 4 * cc**2 < 1)
    assert _same_region(an.simple, hand, [k, cc])


def test_saturation_keeps_the_linearisation_and_bounds_the_control() -> None:
    model, c = _table_controller("saturated")
    loop = ClosedLoop(model, c)
    an = analyse(loop)
    (k,) = c.gains
    assert an.simple == sp.And(k > 0, k < 1)  # the saturation is inactive at the target
    x = loop.target.copy()
    x[0] += 1.0  # a large error: the law saturates at |u_dot| = 0.1
    w, _ = loop.law(x, loop.bar_values(loop.target), c.defaults)
    assert abs(float(w[0][1][0])) == pytest.approx(0.1)
    assert run(loop, c.defaults, perturbation=0.2) == "converges"


# ------------------------------------------------------------------ paper 2's laws as controllers


def test_pi_law_13_reproduces_the_derived_region_on_the_exact_billiard() -> None:
    from verify.paper2.pi_control import Orbit, simulate
    from verify.paper2.wedge_control import PIControl

    model = derive.load_builtin("wedge_billiard")
    (c,) = [c for c in model.controllers if c.name == "pi"]
    an = analyse(ClosedLoop(model, c))
    kp, ki = c.gains
    pi = PIControl()
    assert an.lin.exact
    assert an.simple == pi.simple_region.xreplace({pi.k_P: kp, pi.k_I: ki})  # 0 < k_I < k_P/2, k_P < 1
    f = sp.lambdify([kp, ki], an.region)
    for gains in [(0.5, 0.1), (0.8, 0.3), (0.2, 0.3), (1.2, 0.1)]:
        assert (simulate(*gains, Orbit()) == "converges") == bool(f(*gains)), gains


def test_energy_law_15_reproduces_the_exact_billiard_interval() -> None:
    from verify.paper2.energy_control import exact
    from verify.paper2.stability_claims import E_ORBIT, VR_ORBIT, exact_billiard_interval
    from verify.paper2.wedge_control import EnergyPreserving

    model = derive.load_builtin("wedge_billiard")
    (c,) = [c for c in model.controllers if c.name == "energy"]
    loop = ClosedLoop(model, c)
    an = analyse(loop)
    e_f, vr_f = float(E_ORBIT), float(VR_ORBIT)
    ref = exact_billiard_interval(EnergyPreserving(), e_f, math.sqrt(2 * e_f), vr_f)["intervals"]
    assert loop.names == ["y", "x_dot", "y_dot", "mu_r_prev"] and an.lin.deflated == 1
    (iv,) = an.intervals["epsilon"]
    assert len(ref) == 1 and iv == pytest.approx(ref[0], abs=1e-9)
    assert an.rank == 2  # the energy is not controllable by the edge's angle
    for eps in (0.1, 0.19, 0.25):
        assert (exact(math.sqrt(2 * e_f) + 0.05, vr_f + 0.05, e_f, eps, vr_f) == "converges") == (iv[0] < eps < iv[1])


# ------------------------------------------------------------------ the vibrating table with a kick


class TableReference:
    """The ball on the table A sin(omega t), the kick u_dot added to the table's velocity in Newton's law,
    flown and reset in NumPy/SciPy (no derive)."""

    def __init__(self, model: derive.ImpactModel) -> None:
        d = dict(zip([p.name for p in model.parameters], model.parameter_values, strict=True))
        self.g, self.a, self.w, self.e = d["g"], d["A"], d["omega"], d["e"]
        self.period = 2 * math.pi / self.w

    def phase(self, t: float) -> float:
        return t - self.period * math.floor(t / self.period + 0.5)

    def step(self, v: float, t: float, u_dot: float) -> tuple[float, float]:
        g, a, w = self.g, self.a, self.w
        y0 = a * math.sin(w * t)

        def gap(s: float) -> float:
            return a * math.sin(w * (t + s)) - (y0 + v * s - 0.5 * g * s * s)

        s, ds = 1e-9, self.period / 400
        while gap(s + ds) < 0.0:
            s += ds
            if s > 50 * self.period:
                raise RuntimeError("no impact")
        s1 = brentq(gap, s, s + ds, xtol=1e-15, rtol=1e-15)
        t1 = t + s1
        table_v = a * w * math.cos(w * t1) + u_dot
        v_minus = v - g * s1
        return (1 + self.e) * table_v - self.e * v_minus, self.phase(t1)

    def closed(self, x: np.ndarray, gains: tuple[float, float], bar: np.ndarray) -> np.ndarray:
        k_v, k_t = gains
        u_dot = k_v * (x[0] - bar[0]) + k_t * self.g * (x[1] - bar[1])
        return np.array(self.step(float(x[0]), float(x[1]), u_dot))


def test_table_feedback_against_an_independent_simulator() -> None:
    model = derive.load(str(FEEDBACK))
    (c,) = model.controllers
    loop = ClosedLoop(model, c)
    ref = TableReference(model)
    # the target: the period-one orbit, y_dot = g T / 2 and Gamma cos(omega t) = pi (1 - e)/(1 + e)
    gamma = ref.a * ref.w**2 / ref.g
    t_bar = math.acos(math.pi * (1 - ref.e) / (1 + ref.e) / gamma) / ref.w
    assert loop.target == pytest.approx([ref.g * ref.period / 2, t_bar], rel=1e-9)
    an = analyse(loop)
    assert an.radius_at_defaults < 1 and an.stable_at_defaults
    bar = loop.target
    for gains in [(1.0, 0.5), (1.1, 0.6), (0.0, 0.0)]:
        h = 1e-6
        fd = np.column_stack(
            [(ref.closed(bar + h * e, gains, bar) - ref.closed(bar - h * e, gains, bar)) / (2 * h) for e in np.eye(2)]
        )
        assert np.asarray(an.lin.numeric(*gains), dtype=float) == pytest.approx(fd, abs=1e-6)
    f = sp.lambdify(list(c.gains), an.region)
    assert not f(0.0, 0.0)  # the uncontrolled period-one bounce is unstable at Gamma = 2
    for gains in [(1.0, 0.5), (1.0, 0.2), (1.4, 0.5), (0.0, 0.0)]:
        x = bar + np.array([1e-3, 1e-5])
        for _ in range(400):
            x = ref.closed(x, gains, bar)
            if not np.all(np.abs(x - bar) < 0.05):
                break
        converged = bool(np.all(np.abs(x - bar) < 1e-8))
        assert converged == bool(f(*gains)), gains


# ------------------------------------------------------------------ the Poincaré map's impact states


def test_impact_state_jacobians_against_central_differences() -> None:
    from derive.poincare import PoincareMap

    pm = PoincareMap(derive.load_builtin("wedge_billiard"), ["left", "right"])
    x = np.array([0.9375, -0.75, 1.25])
    zero = np.zeros(2)
    # the left edge turned to 0.01 for both flights (a guard that jumps while the state is on it is a
    # start beyond it), the right edge to -0.01 for the second; rates at both impacts
    w = [(np.array([0.0, 0.01]), np.array([0.0, 0.02])), (np.array([-0.01, 0.01]), np.array([0.03, 0.0]))]
    res = pm(x, zero, w, jacobian=True)
    assert res.status == 0 and len(res.impact_states) == 2
    h = 1e-6
    for i in range(3):
        e = np.eye(3)[i] * h
        a, b = pm(x + e, zero, w), pm(x - e, zero, w)
        fd = (a.impact_states[0] - b.impact_states[0]) / (2 * h)
        assert res.jac_impacts[0][0][:, i] == pytest.approx(fd, abs=1e-7)
    # impact 2's state in impact 1's control rates (columns nu ... 2 nu - 1 of w_1)
    for k in (2, 3):

        def shifted(s: float, k: int = k) -> np.ndarray:
            wk = [(w[0][0].copy(), w[0][1].copy()), w[1]]
            (wk[0][0] if k < 2 else wk[0][1])[k % 2] += s
            return pm(x, zero, wk).impact_states[1]

        fd = (shifted(h) - shifted(-h)) / (2 * h)
        assert res.jac_impacts[1][2][0][:, k] == pytest.approx(fd, abs=1e-7)
    assert np.all(res.jac_impacts[0][2][1] == 0)  # impact 1 does not see impact 2's controls


# ------------------------------------------------------------------ bad input

GOOD = """
name = "ball"
coordinates = ["y"]
controls = ["u"]
lagrangian = "y_dot**2/2 - g*y"
[parameters]
g = 9.81
[[guards]]
name = "table"
h = "u - y"
"""

CASES = {
    "unknown key": (
        'name = "p"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "k" }]\ngain = 1',
        "unknown key 'gain'",
    ),
    "no gains": ('name = "p"\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "1" }]', "missing required key 'gains'"),
    "unknown guard": (
        'name = "p"\nsequence = ["floor"]\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "k" }]',
        "unknown guard 'floor'",
    ),
    "impact count": (
        'name = "p"\nsequence = ["table", "table"]\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "k" }]',
        "1 [[controllers.impacts]] tables for a sequence of 2 impacts",
    ),
    "unknown output": (
        'name = "p"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ v_dot = "k" }]',
        "'v_dot' is not a control",
    ),
    "unknown name": (
        'name = "p"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "k*(y_dot - w)" }]',
        "'w'",
    ),
    "code in a law": (
        'name = "p"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "__import__(\'os\').getcwd()" }]',
        "not allowed",
    ),
    "gain named like a parameter": (
        'name = "p"\ngains = { g = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "g" }]',
        "'g' is a parameter",
    ),
    "target without the state": (
        'name = "p"\ngains = { k = 1 }\ntarget = { I = 2 }\nimpacts = [{ u_dot = "k" }]',
        "'I' is not a section state",
    ),
    "no target": ('name = "p"\ngains = { k = 1 }\nimpacts = [{ u_dot = "k" }]', "give the target"),
    "both": (
        'name = "p"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nguess = { y_dot = 2 }\nimpacts = [{ u_dot = "k" }]',
        "either target or guess",
    ),
    "conserved": (
        'name = "p"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nconserved = ["momentum"]\nimpacts = [{ u_dot = "k" }]',
        "expected a list of energy",
    ),
    "bad name": (
        'name = "a b"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "k" }]',
        "expected a name",
    ),
    "sets nothing": ('name = "p"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{}]', "sets no control"),
    "definition order": (
        'name = "p"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\ndefinitions = { a = "b", b = "1" }\nimpacts = [{ u_dot = "k*a" }]',
        "defined below it",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_controller_tables(case: str) -> None:
    table, message = CASES[case]
    text = GOOD + "[[controllers]]\n" + table + "\n"
    with pytest.raises(ModelError) as exc:
        derive.loads(text, source="bad.toml")
    assert message in str(exc.value) and "bad.toml" in str(exc.value)


def test_bad_targets_and_laws_are_named() -> None:
    model = derive.loads(
        GOOD
        + '[[controllers]]\nname = "off"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "0.5" }]\n'
        + '[[controllers]]\nname = "gainy"\ngains = { k = 1 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "k*(y_dot - y_dot_bar) + 0*k" }]\n'
        + '[[controllers]]\nname = "biased"\ngains = { k = 0 }\ntarget = { y_dot = 2 }\nimpacts = [{ u_dot = "k" }]\n'
    )
    with pytest.raises(ControllerError, match="not a fixed point of the closed loop"):
        ClosedLoop(model, model.controllers[0])
    ClosedLoop(model, model.controllers[1])  # 0*k vanishes: fine
    with pytest.raises(ControllerError, match="depend on the gains"):
        ClosedLoop(model, model.controllers[2])


def test_controller_file_errors(tmp_path: Path) -> None:
    model = derive.load(str(TABLE))
    f = tmp_path / "c.toml"
    f.write_text('model = "wedge_billiard"\n[[controllers]]\nname = "p"\n', encoding="utf-8")
    with pytest.raises(ModelError, match="for model 'wedge_billiard', not 'ball_controlled_table'"):
        load_controller_file(str(f), model)
    f.write_text("model = 1 +\n", encoding="utf-8")
    with pytest.raises(ModelError, match="invalid TOML"):
        load_controller_file(str(f), model)
    with pytest.raises(ModelError, match="no controller file"):
        load_controller_file(str(tmp_path / "missing.toml"), model)


# ------------------------------------------------------------------ the command line


def _readme_blocks() -> list[list[str]]:
    """The console blocks of docs/controllers.md, each the output of its ``$ impactgen ...`` line."""
    section = (ROOT / "docs" / "controllers.md").read_text(encoding="utf-8")
    blocks = [b.splitlines() for b in re.findall(r"```console\n(.*?)```", section, flags=re.S)]
    assert [b[0] for b in blocks] == [
        "$ impactgen stability wedge_billiard --controller pi",
        "$ impactgen stability examples/table_feedback.toml --controller kick",
    ]
    return [b[1:] for b in blocks]


def test_cli_controller_report(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stability", "wedge_billiard", "--controller", "pi"]) == 0
    out = capsys.readouterr().out
    assert "region: (k_I > 0) & (k_P < 1) & (k_I < k_P/2)" in out
    assert "k_P stabilises in (0.2, 1) (with k_I = 0.1)" in out
    assert "runs consistent with the region: 7/7" in out
    assert "1681/1681 points agree" in out and "verdict: at the default gains" in out
    pi_block, kick_block = _readme_blocks()
    for line in pi_block:  # the README's block is this command's output
        assert line in out.splitlines(), line
    assert main(["stability", str(FEEDBACK), "--controller", "kick"]) == 0
    out = capsys.readouterr().out
    for line in kick_block:
        assert line in out.splitlines(), line


def test_cli_controller_file_and_gains(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    args = ["stability", str(TABLE), "--controllers", str(TABLE_CONTROLLERS), "--controller", "pi"]
    assert main([*args, "--gains", "k_i=0.5"]) == 0
    out = capsys.readouterr().out
    assert "k_p = 0.4, k_i = 0.5: outside the region" in out and "diverges" in out
    assert main([*args, "--gains", "0.4,0.1"]) == 0
    assert "inside the region" in capsys.readouterr().out
    work = tmp_path / "sweeps"
    assert main([*args, "--basin", "4", "--work", str(work), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "basin at the default gains (fraction of 4 random perturbations" in out and "0.001: 100%" in out
    from impactgen.runtime.cbuild import compiler

    if compiler() is not None:  # the generated C's section-map Jacobians against derive's, at the target
        assert "the generated C: ball_controlled_table_table_poincare_jac_x, _jac_u at the target agree" in out
    assert (work / "controller-basin-pi-0.4-0.1-k4" / "sweep.json").is_file()  # through the sweep engine
    assert main([*args, "--basin", "4", "--work", str(work), "--workers", "1", "--resume"]) == 0
    assert capsys.readouterr().out.count("0.001: 100%") == 1


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["wedge_billiard", "--controller", "nope"], "no controller named 'nope'; wedge_billiard declares pi, energy"),
        (["vibrating_table", "--controller", "p"], "declares no controllers"),
        (["wedge_billiard", "--controller", "pi", "--law", "pi"], "exclude each other"),
        (["wedge_billiard", "--controller", "pi", "--gains", "1"], "--gains"),
        (["wedge_billiard", "--controller", "pi", "--gains", "k_X=1"], "NAME one of k_P, k_I"),
        (["wedge_billiard", "--controller", "pi", "--release", "1"], "--release does not apply"),
        (["wedge_billiard", "--basin", "3"], "--basin needs --controller"),
    ],
)
def test_cli_controller_errors(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stability", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ a field model with numerical flights

PADDLE = ROOT / "tests" / "models" / "pendulum_paddle.toml"


def _paddle_map(model: derive.ImpactModel, x: np.ndarray, gains: tuple[float, float], bar: float) -> np.ndarray:
    """The batted pendulum in SciPy (no derive): from the paddle at u_prev + u0 with q_dot, the pendulum flies
    until it reaches the paddle at its new angle moving towards it; q_dot+ = 2 u_dot - q_dot-.  The law
    of controller 'rate_and_angle'; x = (q_dot, u_prev)."""
    from scipy.integrate import solve_ivp

    d = dict(zip([p.name for p in model.parameters], model.parameter_values, strict=True))
    k, c = gains
    qd, u_prev = float(x[0]), float(x[1])
    u_dot, u = -k * (qd - bar), c * (qd - bar)
    wall = u + d["u0"]

    def hit(_t: float, z: np.ndarray) -> float:
        return float(z[0] - wall)

    hit.terminal, hit.direction = True, 1.0  # type: ignore[attr-defined]
    sol = solve_ivp(
        lambda _t, z: [z[1], -d["g"] / d["l"] * math.sin(z[0])],
        (0.0, 20.0),
        [u_prev + d["u0"], qd],
        events=hit,
        rtol=1e-12,
        atol=1e-12,
        method="DOP853",
    )
    (q_minus_dot,) = sol.y_events[0][0][1:]
    return np.array([2 * u_dot - q_minus_dot, u])


def test_pendulum_paddle_rate_law_is_exact_on_numerical_flights() -> None:
    model = derive.load(str(PADDLE))
    (c,) = [c for c in model.controllers if c.name == "rate"]
    an = analyse(ClosedLoop(model, c))
    (k,) = c.gains
    # q_dot[k+1] = q_dot[k] + 2 u_dot exactly: 1 - 2k, recognised from the integrated Jacobians
    assert an.lin.exact and an.lin.change < 1e-10 and an.simple == sp.And(k > 0, k < 1)


def test_pendulum_paddle_position_law_against_scipy() -> None:
    model = derive.load(str(PADDLE))
    (c,) = [c for c in model.controllers if c.name == "rate_and_angle"]
    loop = ClosedLoop(model, c)
    an = analyse(loop)
    assert loop.names == ["q_dot", "u_prev"]
    bar = float(loop.target[0])
    f = sp.lambdify(list(c.gains), an.region)
    for gains in [(0.3, 0.05), (0.5, -0.3), (1.2, 0.05), (0.3, 0.8)]:
        h = 1e-6
        fd = np.column_stack(
            [
                (
                    _paddle_map(model, loop.target + h * e, gains, bar)
                    - _paddle_map(model, loop.target - h * e, gains, bar)
                )
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        jac = np.asarray(an.lin.numeric(*gains), dtype=float)
        assert jac == pytest.approx(fd, abs=1e-6), gains
        assert bool(f(*gains)) == (max(abs(np.linalg.eigvals(fd))) < 1), gains
    # derive's own runs refuse the steps where the paddle would jump through the bob
    assert run(loop, c.defaults) == "undefined"


def test_a_law_may_read_the_eliminated_coordinate() -> None:
    """y is solved from the section guard (h = u - y): a law reading it reads y = u_prev."""
    model = derive.loads(
        GOOD + '[[controllers]]\nname = "p"\ngains = { k = 0.25 }\ntarget = { y_dot = 2 }\n'
        'impacts = [{ u_dot = "-k*(y_dot - y_dot_bar)*(1 + y)" }]\n'
    )
    (c,) = model.controllers
    (law,) = c.impacts
    assert sp.Symbol("u_prev", real=True) in next(iter(law.values())).free_symbols
    loop = ClosedLoop(model, c)
    assert loop.names == ["y_dot", "u_prev"]  # u_prev enters the state because the law reads it
    (k,) = c.gains
    assert analyse(loop).simple == sp.And(k > 0, k < 1)


def test_the_analysis_is_bounded_in_time(monkeypatch: pytest.MonkeyPatch) -> None:
    import derive.control as control
    from derive.errors import BudgetExceededError

    model, c = _table_controller("pi", fresh=True)  # (not derived yet: the analysis has work to do)
    loop = ClosedLoop(model, c)
    monkeypatch.setattr(control, "ANALYSIS_SECONDS", 1e-4)
    with pytest.raises(BudgetExceededError, match="controllers 'pi': the closed loop's region in 2 gains"):
        analyse(loop)


def test_pi_law_13_with_the_phase_read_as_a_flight_time() -> None:
    """phi[k] = t[k] - t[k-1] read directly as the second flight's time tau_2 (its Jacobian through the
    impact time) gives the region that eq. (10)'s reading gives."""
    text = (ROOT / "derive" / "models" / "wedge_billiard.toml").read_text(encoding="utf-8")
    text += """
[[controllers]]
name = "pi_times"
sequence = ["left", "right"]
eliminate = "x"
gains = { k_P = 0.5, k_I = 0.1 }
target = { y = 0.9375, x_dot = -0.75, y_dot = 1.25 }
[controllers.definitions]
V_n = "(y_dot*sin(theta) - x_dot*cos(theta))/sin(theta)"
V_n_left = "-(x_dot_1*cos(theta) + y_dot_1*sin(theta))/sin(theta)"
R = "y/cos(theta)**2"
[[controllers.impacts]]
mu_l_dot = "-(k_P/R_bar)*(V_n_left - V_n_left_bar)"
[[controllers.impacts]]
mu_r_dot = "(k_P/R_bar)*(V_n - V_n_bar) + (g*k_I/R_bar)*(tau_2 - tau_2_bar)"
"""
    model = derive.loads(text)
    c = next(c for c in model.controllers if c.name == "pi_times")
    loop = ClosedLoop(model, c)
    assert "tau_2" in loop.names
    assert loop.target[loop.names.index("tau_2")] == pytest.approx(1.5)  # phi_bar = 1.5 on this orbit
    an = analyse(loop)
    kp, ki = c.gains
    assert an.simple == sp.And(ki > 0, kp < 1, ki < kp / 2)
    jd = np.asarray(an.lin.numeric(*c.defaults), dtype=float)
    fd, one_sided = loop.numeric_jacobian(c.defaults)
    assert not one_sided and np.max(np.abs(fd - jd)) < 1e-6


def test_flight_time_jacobians_against_central_differences() -> None:
    from derive.poincare import PoincareMap

    cases = [
        ("wedge_billiard", ["left", "right"], [0.9375, -0.75, 1.25], 2),
        (str(FEEDBACK), ["table"], [0.981, 0.0325], 1),  # time-dependent guard, numerical flight
        (str(PADDLE), ["paddle"], [-2.0], 1),  # numerical flight
    ]
    for spec, seq, x0, nu in cases:
        pm = PoincareMap(derive.load(spec), seq)
        x = np.array(x0)
        up = np.zeros(nu)
        w = [(np.zeros(nu), np.full(nu, 0.02)) for _ in seq]
        res = pm(x, up, w, jacobian=True)
        assert res.status == 0 and len(res.jac_times) == len(seq), spec
        h = 1e-6
        for i in range(x.size):
            e = np.eye(x.size)[i] * h
            fd = (np.array(pm(x + e, up, w).times) - np.array(pm(x - e, up, w).times)) / (2 * h)
            assert [jt[0][i] for jt in res.jac_times] == pytest.approx(fd, abs=1e-7), spec
        for j in range(len(seq)):  # the control rates of each impact (they move the later flights)
            for k in range(nu):
                sides = []
                for sgn in (1.0, -1.0):
                    wk = [(a.copy(), b.copy()) for a, b in w]
                    wk[j][1][k] += sgn * h
                    sides.append(np.array(pm(x, up, wk).times))
                fd = (sides[0] - sides[1]) / (2 * h)
                assert [jt[2][j][nu + k] for jt in res.jac_times] == pytest.approx(fd, abs=1e-7), spec

"""The command line: every command, --help, and clean errors (exit 2, no traceback)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import derive
from tests.cli_runner import Result, run_cli
from tests.paths import TESTS

BAD = TESTS / "bad_models"


def run(*args: str) -> Result:
    """``impactgen ARGS`` in-process (tests/cli_runner.py); the console script and a closed pipe are
    tested as subprocesses below."""
    return run_cli(*args)


@pytest.mark.parametrize("cmd", [[], ["models"], ["show"], ["run"]])
def test_help(cmd: list[str]) -> None:
    r = run(*cmd, "--help")
    assert r.returncode == 0
    assert r.stdout.startswith("usage: impactgen")


def test_models_lists_builtins() -> None:
    r = run("models")
    assert r.returncode == 0
    names = [line.split(":")[0] for line in r.stdout.splitlines()]
    assert names == derive.builtin_names()
    assert {"bouncing_disk", "compass_gait", "disk_on_parabola_vertical", "rimless_wheel", "vibrating_table"} < set(
        names
    )


def test_show_disk() -> None:
    r = run("show", "bouncing_disk")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for needle in [
        "coordinates q:  x, y, theta",
        "    I = 0.005",
        "    [ m  0  0 ]",
        "potential   V(q) = g*m*y",
        "y_ddot = -g",
        "guard table:  h = R + v + x*sin(u) - y*cos(u)",
        "constraint eta^1 = (cos(u)) dx + (sin(u)) dy + (R) dtheta",
        "momentum map      J = I*theta_dot",
        "connection        A = theta_dot",
        "reset (constrained: symmetry-breaking constrained impact, paper 1 Def. 4, eqs. (9)-(10); energy balance):",
        "impact condition  sigma^- = dh(q_dot) + h_u u_dot = u_dot*(x*cos(u) + y*sin(u)) + v_dot + x_dot*sin(u) - y_dot*cos(u) > 0",
        "Gram matrix       G = [[1/m + R**2/I]]",
        "theta_dot^+ = theta_dot + R*(-R*theta_dot - x_dot*cos(u) - y_dot*sin(u))/(I*(1/m + R**2/I))",
    ]:
        assert needle in out, needle


def test_show_file_path(tmp_path: Path) -> None:
    f = tmp_path / "pend.toml"
    f.write_text(
        'name = "pend"\ncoordinates = ["phi"]\nlagrangian = "l**2*phi_dot**2/2 + g*l*cos(phi)"\n'
        '[parameters]\nl = 1.0\ng = 9.81\n[[guards]]\nname = "wall"\nh = "phi - 1"\n'
    )
    r = run("show", str(f))
    assert r.returncode == 0, r.stderr
    assert "phi_ddot = -g*sin(phi)/l" in r.stdout


def test_show_gram_singular_exits_2(tmp_path: Path) -> None:
    f = tmp_path / "bowl.toml"
    f.write_text(
        'name = "bowl"\ncoordinates = ["x", "y"]\nlagrangian = "(x_dot**2 + y_dot**2)/2"\n'
        '[[guards]]\nname = "bowl"\nh = "x**2 + y**2 + 1"\n[[guards.constraints]]\nx = "x"\ny = "y"\n'
    )
    r = run("show", str(f))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "guard 'bowl'" in r.stderr and "Gram matrix" in r.stderr


def test_run_summarises_every_builtin() -> None:
    r = run("run")
    assert r.returncode == 0, r.stderr
    for name in ["bouncing_disk", "disk_on_parabola_vertical", "wedge_billiard"]:
        assert f"== {name}:" in r.stdout
    assert "symmetry rotation: J = I*theta_dot" in r.stdout
    assert "reset table: constrained (energy), 1 multiplier(s) lam" in r.stdout
    assert "reset right: moving (energy), 0 multiplier(s) lam" in r.stdout


@pytest.mark.parametrize(
    "args, phrase",
    [
        (["show", str(BAD / "linear_velocity.toml")], "terms linear in the velocities"),
        (["show", str(BAD / "hostile_injection.toml")], "attribute access"),
        (["show", str(BAD / "invalid_toml.toml")], "invalid TOML"),
        (["show", "no_such_model"], "no built-in model or file named 'no_such_model'"),
        (["run", "no_such_model"], "no built-in model or file named 'no_such_model'"),
    ],
)
def test_model_errors_exit_2_without_traceback(args: list[str], phrase: str) -> None:
    r = run(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert phrase in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""


@pytest.mark.parametrize("args", [["frobnicate"], ["show"], ["models", "extra"], []])
def test_usage_errors_exit_2(args: list[str]) -> None:
    r = run(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert "usage: impactgen" in r.stderr


def test_stability_command(tmp_path: Path) -> None:
    r = run("stability", "wedge_billiard", "--law", "pi", "--figures", str(tmp_path / "fig"))
    assert r.returncode == 0, r.stderr
    assert "simplified:      (k_I > 0) & (k_P < 1) & (k_I < k_P/2)" in r.stdout
    assert "k_P = 0.2  k_I = 0.3   derived out  paper in   -> diverges" in r.stdout
    svg = (tmp_path / "fig" / "pi_region.svg").read_text()
    assert svg.startswith("<?xml") and 'id="derived_region"' in svg and 'id="paper_region"' in svg
    assert (tmp_path / "fig" / "pi_region.png").read_bytes()[:4] == b"\x89PNG"
    assert "basin estimate" in r.stdout and "(k_P, k_I) = (0.2, 0.3): 0.05: 0%" in r.stdout


def test_stability_uncontrolled_orbits() -> None:
    r = run("stability", "disk_on_parabola_vertical")
    assert r.returncode == 0, r.stderr
    for needle in [
        "cyclic coordinates dropped (absent from M, V, guards and constraints): theta",
        "periodic orbit: period 2 (map steps)",
        "point 0: x = 0.570088",
        "energy direction: multiplier 1.0000000000",
        "multipliers on the energy level: 0.000000, 0.988658, 0.988658",
        "det(zI - DP^2) coefficients (z^4 first): [1, -2.79906, 2.7765, -0.977444,",
        "verdict: exponentially stable on its level set (spectral radius 0.988658)",
        "along the level: converges",
    ]:
        assert needle in r.stdout, needle
    r = run("stability", "wedge_billiard")
    assert r.returncode == 0, r.stderr
    assert "period 2: (V_r, V_n_prev, V_n_prev): a 2-parameter family" in r.stdout
    assert "a family of fixed points of P^1 of dimension 2 (1 within the level set)" in r.stdout


@pytest.mark.parametrize(
    ("args", "out", "err"),
    [
        (
            ["wedge_billiard", "--law", "pi", "--gains", "0.9,0.6"],
            "outside the derived region; exact billiard from a 1e-3 perturbation: diverges",
            "",
        ),
        (
            ["wedge_billiard", "--law", "energy"],
            "stabilising eps: (0.000000, 0.220393); exact runs: eps = 0.19 converges",
            "",
        ),
        (
            ["wedge_billiard", "--law", "energy", "--epsilon", "0.05"],
            "the map (14) converges, the exact billiard converges",
            "",
        ),
        (
            ["disk_on_parabola_vertical", "--release", "0.3,1.0,0", "--period", "3"],
            "",
            "no fixed point of P^3 found: damped Newton stalled at residual",
        ),
        (["disk_on_parabola_vertical", "--start", "1,2"], "", "--start: expected 4 numbers, got 2"),
        (["disk_on_parabola_vertical", "--release", "0.3,nan,0"], "", "--release: 'nan' is not finite"),
        (["disk_on_parabola_vertical", "--bounces", "0"], "", "argument --bounces: 0 must be at least 1"),
        (["bouncing_disk"], "", "give a start: --start with the section state (x, x_dot, y_dot, theta_dot)"),
        (["bouncing_disk", "--law", "pi"], "", "law 'pi' is paper 2's law for the square wedge billiard"),
        (
            ["disk_on_parabola_vertical", "--eliminate", "x"],
            "",
            "cannot eliminate 'x' from guard 'surface': h must be linear in it",
        ),
        (
            ["wedge_billiard", "--backend", "c"],
            "",
            "single-impact Poincaré maps only, not the sequence ['left', 'right']",
        ),
        (
            ["disk_on_parabola_vertical", "--backend", "c"],
            "verdict: exponentially stable on its level set (spectral radius 0.988658)",
            "",
        ),
        (["wedge_billiard", "--law", "pi", "--gains", "0.5"], "", "--gains: expected 2 numbers, got 1"),
        (["wedge_billiard", "--law", "energy", "--epsilon", "-1"], "", "law (15) needs eps > 0"),
    ],
)
def test_stability_inputs(args: list[str], out: str, err: str) -> None:
    r = run("stability", *args)
    assert "Traceback" not in r.stderr and "nan" not in r.stdout.lower()
    if err:
        assert r.returncode == 2 and err in r.stderr, r.stderr
    else:
        assert r.returncode == 0 and out in r.stdout, r.stdout + r.stderr


PENDULUM = """name = "pendulum_wall"
coordinates = ["th"]
lagrangian = "th_dot**2/2 + g*cos(th)"

[parameters]
g = 1.0
w = 0.3

[[guards]]
name = "wall"
h = "th - w"
"""


def test_stability_of_a_user_model_with_numerical_flights(tmp_path: Path) -> None:
    """A pendulum against a wall (no closed-form flight: Dormand-Prince events): the one-dimensional section
    leaves nothing on the energy level, and the command says so instead of dividing by zero."""
    path = tmp_path / "pendulum.toml"
    path.write_text(PENDULUM)
    r = run("stability", str(path), "--release", "-0.5", "--bounces", "200")
    assert r.returncode == 0, r.stderr
    for needle in [
        "state (th_dot)",
        "energy along the run: conserved",
        "multipliers on the energy level: none (a 0-dimensional level)",
        "a family of fixed points of P^1 of dimension 1 (0 within the level set)",
        "verdict: trivially stable on its level set",
        "along the level: no transverse direction",
    ]:
        assert needle in r.stdout, needle
    r = run("stability", str(path), "--start", "1.0")
    assert r.returncode == 2 and "the state is off the section: it does not leave guard 'wall'" in r.stderr


def test_closed_pipe_is_not_a_traceback() -> None:
    """`impactgen ... | head` : the reader goes away before the output is written."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "impactgen", "models"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=300) == 141 and "Traceback" not in err, err

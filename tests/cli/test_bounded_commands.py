"""Issue 33: commands whose cost or answer was unbounded, written as the user types them.  Each ends
in exit 2 with one line naming the problem, before any work starts, and writes nothing."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from tests.cli_runner import Result, run_cli
from tests.paths import TESTS

BALL = str(TESTS / "models" / "ball_newton.toml")


def _refused(r: Result, fragment: str) -> None:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(lines) == 1 and fragment in lines[0], r.stderr
    assert "Traceback" not in r.stderr + r.stdout


def test_simulate_caps_bound_their_product(tmp_path: Path) -> None:
    """--impacts 1000000 --t-max 1000000 --samples-per-flight 10000 (each within its range) ask for
    10^10 samples: refused before the run, naming the size and the cap, and --out stays unwritten."""
    out = tmp_path / "run"
    r = run_cli(
        "simulate", BALL, "--start", "1,0", "--impacts", "1000000", "--t-max", "1000000",
        "--samples-per-flight", "10000", "--out", str(out),
    )  # fmt: skip
    _refused(r, "over the 256 MiB cap")
    assert "1,000,000 impacts x 10,000 samples per flight" in r.stderr
    assert not out.exists()


def test_simulate_refuses_a_t0_where_the_horizon_is_lost(tmp_path: Path) -> None:
    r = run_cli("simulate", BALL, "--start", "1,0", "--t0", "1e308", "--out", str(tmp_path / "run"))
    _refused(r, "is lost to rounding")
    assert not (tmp_path / "run").exists()


def test_simulate_refuses_an_overflowing_start(tmp_path: Path) -> None:
    """--start 1e308,1e308 was 'grazing contact', exit 0, energy = inf."""
    r = run_cli("simulate", BALL, "--start", "1e308,1e308", "--out", str(tmp_path / "run"))
    _refused(r, "energy is not finite")
    assert not (tmp_path / "run").exists()


def test_stability_basin_is_capped() -> None:
    r = run_cli("stability", str(TESTS / "models" / "ball_controlled_table.toml"), "--basin", "1000000000")
    assert r.returncode == 2 and "--basin" in r.stderr and "between 1 and 100000" in r.stderr


@pytest.mark.parametrize("where", ["model", "controller"])
def test_an_underflowing_literal_is_refused(tmp_path: Path, where: str) -> None:
    """1e-400 rounds to 0 and escaped the literal range check, in models and controller files alike."""
    model = (TESTS / "models" / "ball_newton.toml").read_text()
    if where == "model":
        path = tmp_path / "m.toml"
        path.write_text(model.replace('lagrangian = "', 'lagrangian = "1e-400*y + ', 1))
        r = run_cli("show", str(path))
    else:
        ctl = tmp_path / "c.toml"
        ctl.write_text(
            'model = "ball_controlled_table"\n[[controllers]]\nname = "c"\nsequence = ["table"]\n'
            'gains = { k = 0.5 }\ntarget = { y_dot = 3.0 }\nimpacts = [{ u = "1e-400*k*y_dot" }]\n'
        )
        r = run_cli("stability", str(TESTS / "models" / "ball_controlled_table.toml"), "--controllers", str(ctl),
                    "--controller", "c")  # fmt: skip
    _refused(r, "'1e-400' underflows to 0")


@pytest.mark.parametrize(
    ("model", "start", "param", "fragment"),
    [
        (BALL, ("--start", "1,0"), "e=2", "restitution e = 2 at m = 1, g = 9.81, r = 0.05, e = 2 is not in [0, 1]"),
        (
            "bouncing_disk",
            ("--release=0,1,0",),
            "m=-1",
            "the mass matrix at x=0, y=1, theta=0 has smallest eigenvalue -1",
        ),
    ],
)
def test_simulate_params_pass_the_model_file_checks(
    tmp_path: Path, model: str, start: tuple[str, ...], param: str, fragment: str
) -> None:
    """--params e=2 ran 20 impacts with the energy growing to 1e13; the same value as the file's default
    is refused, and so is it now on the command line (and through the Python API, the same check)."""
    r = run_cli("simulate", model, *start, "--params", param, "--out", str(tmp_path / "run"))
    _refused(r, fragment)
    assert not (tmp_path / "run").exists()
    import derive
    from impactgen.analysis.simulate import SimulationError, simulate

    name, value = param.split("=")
    with pytest.raises(SimulationError, match="restitution|mass matrix"):
        m = derive.load(model)
        if start[0] == "--start":
            simulate(m, start=[1.0, 0.0], params={name: float(value)})
        else:
            simulate(m, release=[0.0, 1.0, 0.0], params={name: float(value)})


def test_simulate_from_beyond_a_guard_names_the_guard(tmp_path: Path) -> None:
    """A start below the floor ended in an unclear IMPACTGEN_DOMAIN with exit 0."""
    r = run_cli("simulate", BALL, "--start=-1,0", "--out", str(tmp_path / "run"))
    _refused(r, "the start state is beyond guard 'floor' (h = 1.05 > 0")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "args",
    [
        ("simulate", "bouncing_disk", "--release", "-0.3,1,0", "--impacts", "2"),
        ("simulate", "bouncing_disk", "--start", "-2e-1,1,0,0.5,0,0", "--impacts", "2"),
        ("stability", "disk_on_parabola_vertical", "--release", "-0.3,1.0,0", "--bounces", "50", "--period", "2"),
    ],
)
def test_a_negative_first_number_needs_no_equals_sign(args: tuple[str, ...]) -> None:
    """--release -0.3,1,0 was read as an option ('expected one argument'); it is the natural form now,
    the same run as --release=-0.3,1,0."""
    joined = [*args[:2], f"{args[2]}={args[3]}", *args[4:]]
    natural, equals = run_cli(*args), run_cli(*joined)
    assert natural.returncode == equals.returncode == 0, natural.stderr
    assert natural.stdout == equals.stdout


def test_stability_gains_that_overflow_the_law_are_named() -> None:
    """--gains=1e308 ended in internal error (LinAlgError ...), exit 3."""
    r = run_cli(
        "stability", str(TESTS / "models" / "ball_controlled_table.toml"), "--controllers",
        str(TESTS / "controllers" / "ball_controlled_table.toml"), "--controller", "p", "--gains=1e308", "--no-progress",
    )  # fmt: skip
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "the closed loop's linearisation is not finite at k = 1e+308" in lines[0]


@pytest.mark.parametrize(
    ("law", "kink"),
    [
        ('{ u_dot = "-k*sign(y_dot - y_dot_bar)" }', "sign(y_dot - y_dot_bar) has its kink there"),
        ('{ u = "k*(y_dot - 3)**0.5" }', "sqrt(y_dot - 3) has its kink there"),
        ('{ u = "k*Abs(y_dot - y_dot_bar)" }', "Abs(y_dot - y_dot_bar) has its kink there"),
        ('{ u = "max(k*(y_dot - y_dot_bar), 0)" }', "has its kink there"),
    ],
)
def test_a_law_with_a_kink_at_its_target_is_refused(tmp_path: Path, law: str, kink: str) -> None:
    """sign at the target was linearised with d sign/dx = 0 and got a verdict with an empty grid
    cross-check; a fractional power ended in 'TypeError: Cannot convert complex to float'."""
    ctl = tmp_path / "c.toml"
    ctl.write_text(
        'model = "ball_controlled_table"\n[[controllers]]\nname = "c"\nsequence = ["table"]\n'
        f"gains = {{ k = 0.5 }}\ntarget = {{ y_dot = 3.0 }}\nimpacts = [{law}]\n"
    )
    r = run_cli(
        "stability", str(TESTS / "models" / "ball_controlled_table.toml"), "--controllers", str(ctl),
        "--controller", "c", "--no-progress",
    )  # fmt: skip
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "the law is not differentiable at the target" in lines[0] and kink in lines[0]


def test_an_empty_grid_cross_check_is_not_run_and_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    """'grid cross-check: 0/0 points agree' was printed as a pass, exit 0: a check that compared nothing
    says 'not run' and the command exits 1, naming it (the grid stubbed to evaluate no point)."""
    from impactgen.cli import control

    monkeypatch.setattr(control, "grid_check", lambda an: (0, 0, [[0.1, 0.2]]))
    r = run_cli(
        "stability", str(TESTS / "models" / "ball_controlled_table.toml"), "--controllers",
        str(TESTS / "controllers" / "ball_controlled_table.toml"), "--controller", "p", "--no-progress",
    )  # fmt: skip
    assert r.returncode == 1, r.stdout
    assert "grid cross-check (eigenvalue moduli of J on 2 gains): not run" in r.stdout
    assert r.stdout.strip().splitlines()[-1] == "cross-checks FAILED: the grid cross-check compared no point"


@pytest.mark.parametrize(
    ("extra", "lagrangian", "fragment"),
    [
        (
            'position_reset = { y = "y" }\n',
            "y_dot**2/2 - 9.81*y",
            "unknown key 'position_reset'; did you mean 'position_map'?",
        ),
        (
            "",
            "y_dot**2/2 - 9.81*y - 0.1*y_dot",
            "damping is not a Lagrangian term: give it as the model file's 'dissipation' key",
        ),
    ],
)
def test_messages_point_to_the_right_key(tmp_path: Path, extra: str, lagrangian: str, fragment: str) -> None:
    path = tmp_path / "m.toml"
    path.write_text(
        f'name = "m"\ncoordinates = ["y"]\nlagrangian = "{lagrangian}"\n[[guards]]\nname = "floor"\nh = "-y"\n{extra}'
    )
    _refused(run_cli("show", str(path)), fragment)


def test_an_ill_conditioned_positive_definite_mass_matrix_is_named_so(tmp_path: Path) -> None:
    """M = I + 2 (x + y + 3)^64 [[1, 1], [1, 1]] is positive definite; double precision saw 'smallest
    eigenvalue 0' and called it not positive definite. The documented MassConditioningError now."""
    path = tmp_path / "ill.toml"
    path.write_text(
        'name = "ill"\ncoordinates = ["x", "y"]\n'
        'lagrangian = "(x_dot**2 + y_dot**2)/2 + (x_dot + y_dot)**2*(x + y + 3)**64 - y"\n'
        '[[guards]]\nname = "floor"\nh = "-y"\n'
    )
    r = run_cli("show", str(path))
    _refused(r, "is positive definite but ill-conditioned")
    assert "at 60 digits; double precision sees it as singular" in r.stderr
    import derive
    from derive.errors import MassConditioningError

    with pytest.raises(MassConditioningError):
        derive.load(path)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "run"
    assert run_cli("simulate", BALL, "--start", "1,0", "--impacts", "3", "--out", str(out)).returncode == 0
    return out


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (lambda m: m | {"parameters": [1, 2]}, "key 'parameters' must be an object of name: finite number, got [1, 2]"),
        (lambda m: {k: v for k, v in m.items() if k != "model"}, "missing key 'model'"),
        (lambda m: m | {"ending": "done"}, "key 'ending' must be an object with kind and message"),
        (lambda m: m | {"coordinates": []}, "key 'coordinates' must be a non-empty list of names"),
    ],
)
def test_plot_names_the_malformed_key_of_run_json(
    run_dir: Path, tmp_path: Path, edit: Callable[[dict], dict], fragment: str
) -> None:
    """parameters as a list ended in internal error (AttributeError), a missing model in 'KeyError: model'."""
    import json
    import shutil

    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    meta = json.loads((d / "run.json").read_text())
    (d / "run.json").write_text(json.dumps(edit(meta)))
    r = run_cli("plot", str(d), "--out", str(tmp_path / "f.png"))
    _refused(r, fragment)
    assert not (tmp_path / "f.png").exists()


def test_plot_of_a_header_only_table_and_a_misshapen_npz(run_dir: Path, tmp_path: Path) -> None:
    import shutil

    import numpy as np

    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    head = (d / "samples.csv").read_text().splitlines()[0]
    (d / "samples.csv").write_text(head + "\n")
    r = run_cli("plot", str(d), "--out", str(tmp_path / "f.png"))
    _refused(r, "samples.csv has a header and no rows")
    assert "Warning" not in r.stderr
    npz = tmp_path / "npz"
    assert (
        run_cli("simulate", BALL, "--start", "1,0", "--impacts", "3", "--format", "npz", "--out", str(npz)).returncode
        == 0
    )
    data = dict(np.load(npz / "trajectory.npz"))
    data["q"] = data["q"].reshape(-1)[:-1]  # rows of the wrong shape
    np.savez(npz / "trajectory.npz", **data)
    _refused(run_cli("plot", str(npz), "--out", str(tmp_path / "g.png")), "trajectory.npz: array 'q' has shape")


@pytest.mark.parametrize("target", ["run/samples.csv/x.png", "missing/x.png", "/proc/x.png"])
def test_plot_checks_its_target_before_drawing(run_dir: Path, tmp_path: Path, target: str) -> None:
    """The figure was rendered first, and the failure then named impactgen's temporary file."""
    import shutil

    shutil.copytree(run_dir, tmp_path / "run")
    out = target if target.startswith("/") else str(tmp_path / target)
    r = run_cli("plot", str(tmp_path / "run"), "--out", out)
    _refused(r, f"{out}: cannot write the figure there")
    assert "impactgen-tmp" not in r.stderr

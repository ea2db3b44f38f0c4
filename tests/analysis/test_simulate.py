"""``impactgen simulate`` and impactgen.analysis.simulate (issue 17 §1).

Acceptance: on every built-in model and three corpus models (a double pendulum on a wall, a
dumbbell on a floor, a van der Pol oscillator on a stop), the run's first ten impact times agree
to 1e-9 with an independent SciPy integration: ``solve_ivp`` (DOP853, rtol = atol = 1e-13) with a
terminal upward event on every guard (a crossing where a walker's guard condition fails, a scuff,
is passed over) and the raw-impulse reset of verify/reference.py (the position map applied
numerically). Also: the samples lie on the flights (the energy of an elastic run is conserved
along them), the files (CSV, NPZ, the manifest), the endings, and bad arguments.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import derive
from derive.model import ImpactModel
from derive.poincare import PoincareMap
from impactgen import cli
from impactgen.analysis.simulate import SimulationError, Trajectory, simulate
from impactgen.runtime.cbuild import compiler
from tests.paths import TESTS
from verify.reference import RawModel, relabeled_reset

MODELS = TESTS / "models"
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")


class SciPyRun:
    """The independent reference: SciPy flights with events on every guard and the raw resets."""

    def __init__(self, model: ImpactModel, p: np.ndarray) -> None:
        self.model, self.p = model, p
        self.n = len(model.coordinates)
        self.raw = {g.name: RawModel(model, g.name) for g in model.guards}
        tt = [model.time] if model.time is not None else [sp.Symbol("t_unused")]
        args = [*model.coordinates, *model.velocities, *model.controls, *tt, *model.parameters]
        self._mf = sp.lambdify(args, [*model.mechanics.mass_matrix, *model.mechanics.forcing], "numpy")
        self.u = np.zeros(len(model.controls))

    def rhs(self, t: float, z: np.ndarray) -> np.ndarray:
        n = self.n
        v = np.asarray(self._mf(*z, *self.u, t, *self.p), dtype=float).reshape(-1)
        return np.concatenate([z[n:], np.linalg.solve(v[: n * n].reshape(n, n), v[n * n :])])

    def impact_times(self, q: np.ndarray, qd: np.ndarray, t0: float, k: int, t_end: float) -> list[float]:
        n, u, p = self.n, self.u, self.p
        z, t = np.concatenate([q, qd]), t0
        out: list[float] = []
        below: str | None = None  # a guard crossed where its condition fails (a scuff): watched for its return
        fresh = True  # a flight's start: on a guard after an impact
        while len(out) < k and t < t_end:
            if fresh:
                # SciPy reports an event at a start that lies on the guard: fly a hair (1e-8, far below
                # any gap between impacts here) without events, then see which guards it is beyond
                # (a walker's new swing foot dips below the slope at once: a scuff)
                step = solve_ivp(self.rhs, (t, t + 1e-8), z, method="DOP853", rtol=1e-13, atol=1e-13)
                z, t, fresh = step.y[:, -1], t + 1e-8, False
                for name, raw in self.raw.items():
                    if raw.h(z[:n], u, p, t) > 0.0:
                        assert not raw.active(z[:n], u, p, t), f"the reference starts beyond guard {name}"
                        below = name
            events, names = [], []
            for name, raw in self.raw.items():

                def ev(tt: float, zz: np.ndarray, raw: RawModel = raw) -> float:
                    return raw.h(zz[:n], u, p, tt)

                # upward crossings are impacts; a scuffing guard's downward one re-arms it
                ev.terminal, ev.direction = True, (-1 if name == below else 1)  # type: ignore[attr-defined]
                events.append(ev)
                names.append(name)
            sol = solve_ivp(self.rhs, (t, t_end), z, method="DOP853", rtol=1e-13, atol=1e-13, events=events)
            hits = [
                (te[0], ye[0], names[j])
                for j, (te, ye) in enumerate(zip(sol.t_events, sol.y_events, strict=True))
                if te.size
            ]
            if not hits:
                break
            t_hit, z_hit, guard = min(hits, key=lambda h: h[0])
            z, t = z_hit, float(t_hit)
            raw = self.raw[guard]
            if guard == below:  # back on the admissible side: an impact again from here on
                below = None
                continue
            if not raw.active(z_hit[:n], u, p, t_hit):
                below = guard  # a scuff: passed over
                continue
            qp, vp = relabeled_reset(raw, z_hit[:n], z_hit[n:], u, u, p, t_hit)
            out.append(float(t_hit))
            z, t, fresh = np.concatenate([qp, vp]), float(t_hit), True
        return out


def _p(model: ImpactModel, **values: float) -> np.ndarray:
    d = {s.name: v for s, v in model.defaults.items()}
    d.update(values)
    return np.array([d[s.name] for s in model.parameters])


def _gait_start() -> tuple[np.ndarray, dict[str, float]]:
    """The compass gait's post-impact state on its 3-degree gait (tests/verify/test_walkers.py's section state)."""
    model = derive.load_builtin("compass_gait")
    params = {"gamma": math.radians(3.0)}
    p = _p(model, **params)
    pm = PoincareMap(model, ["heel"])
    z_on = pm.lift(np.array([0.2186688, -1.0923836, -0.3773740]), np.zeros(0), p)
    z0, _ = pm.relabel_start(z_on, p)
    return z0, params


CASES: dict[str, tuple[list[float] | None, list[float] | None, dict[str, float], float] | None] = {
    # name: (release or None, start or None, params, t_max)
    "bouncing_disk": ([0.0, 1.0, 0.0], None, {}, 10.0),
    "wedge_billiard": ([0.3, 1.0], None, {}, 40.0),
    "disk_on_parabola_vertical": ([0.3, 1.0, 0.0], None, {}, 20.0),
    "vibrating_table": ([0.05], None, {}, 10.0),
    "rimless_wheel": (None, [-0.3, 1.2], {}, 20.0),
    "compass_gait": None,  # (the gait's start, below)
    "chain2_wall": ([-1.0, -0.5], None, {}, 40.0),
    "dumbbell_floor": ([0.0, 1.0, 0.3], None, {}, 20.0),
    "vdp_wall": ([0.2], None, {}, 40.0),
}


def _model(name: str) -> ImpactModel:
    path = MODELS / f"{name}.toml"
    return derive.load(path) if path.exists() else derive.load_builtin(name)


@needs_cc
@pytest.mark.parametrize("name", sorted(CASES))
def test_impact_times_against_scipy(name: str) -> None:
    model = _model(name)
    case = CASES[name]
    release: list[float] | None
    start: list[float] | None
    if case is None:
        z0, params = _gait_start()
        release, start, t_max = None, [float(x) for x in z0], 20.0
    else:
        release, start, params, t_max = case
    traj = simulate(model, release=release, start=start, params=params, impacts=10, t_max=t_max, backend="c")
    assert traj.backend == "c"
    got = traj.impact_times()
    assert got.size >= 5, (traj.ending, got)
    n = len(model.coordinates)
    z = np.concatenate([np.asarray(release, dtype=float), np.zeros(n)]) if release is not None else np.asarray(start)
    want = SciPyRun(model, _p(model, **params)).impact_times(z[:n], z[n:], 0.0, got.size, t_max)
    assert len(want) == got.size, (want, got)
    np.testing.assert_allclose(got, want, atol=1e-9, rtol=0)


@needs_cc
def test_c_and_python_backends_agree() -> None:
    model = derive.load_builtin("disk_on_parabola_vertical")
    c = simulate(model, release=[0.3, 1.0, 0.0], impacts=10, backend="c")
    py = simulate(model, release=[0.3, 1.0, 0.0], impacts=10, backend="python")
    assert (c.backend, py.backend) == ("c", "python")
    np.testing.assert_allclose(c.impact_times(), py.impact_times(), atol=1e-12)
    np.testing.assert_allclose(c.q, py.q, atol=1e-10)


def test_samples_follow_the_flights_and_conserve_energy() -> None:
    """An elastic disk on the parabola: E = T + V is the same at every sample, and each flight's
    samples start at the previous impact's post-impact state and end at its pre-impact state."""
    model = derive.load_builtin("disk_on_parabola_vertical")
    traj = simulate(model, release=[0.3, 1.0, 0.0], impacts=6, samples_per_flight=7, backend="python")
    assert traj.t.size == 7 * 6 and traj.q.shape == (42, 3)
    np.testing.assert_allclose(traj.energy, traj.energy[0], rtol=1e-12)
    impacts = [e for e in traj.events if e["kind"] == "impact"]
    for k, ev in enumerate(impacts):
        rows = traj.flight == k
        assert traj.t[rows][-1] == pytest.approx(ev["t"], abs=1e-15)
        np.testing.assert_allclose(traj.q[rows][-1], ev["q_minus"], atol=1e-15)
        np.testing.assert_allclose(traj.qd[rows][-1], ev["qd_minus"], atol=1e-15)
        if k + 1 < len(impacts):
            np.testing.assert_allclose(traj.qd[traj.flight == k + 1][0], ev["qd_plus"], atol=1e-15)
    assert traj.ending.kind == "impact budget"


def test_impulse_is_the_momentum_jump() -> None:
    """The Newton ball on a floor: the impulse is m (v+ - v-) = -m (1 + e) v-."""
    model = derive.load(MODELS / "ball_newton.toml")
    d = {s.name: v for s, v in model.defaults.items()}
    traj = simulate(model, release=[1.0], impacts=3, backend="python")
    for ev in traj.events:
        assert ev["impulse"][0] == pytest.approx(-d["m"] * (1 + d["e"]) * ev["qd_minus"][0], rel=1e-12)


def test_zeno_and_contact_endings() -> None:
    ball = derive.load(MODELS / "ball_newton.toml")
    d = {s.name: v for s, v in ball.defaults.items()}
    g, e, r = d["g"], d["e"], d["r"]
    traj = simulate(ball, release=[1.0], impacts=1000, t_max=20.0, backend="python")
    assert traj.ending.kind == "zeno accumulation"
    t1 = math.sqrt(2 * (1.0 - r) / g)
    assert traj.ending.t == pytest.approx(t1 + (2 * g * t1 / g) * e / (1 - e), rel=1e-8)
    through = simulate(ball, release=[1.0], impacts=1000, t_max=10.0, backend="python", through_contact=True)
    assert through.ending.kind == "persistent contact"
    assert [ev["kind"] for ev in through.events][-1] == "accumulation"


def test_endings_by_name() -> None:
    wedge = derive.load_builtin("wedge_billiard")
    assert simulate(wedge, release=[0.3, 1.0], impacts=100, t_max=2.0, backend="python").ending.kind == "time budget"
    wall = derive.load(MODELS / "wall_point_mass.toml")
    n = len(wall.coordinates)
    traj = simulate(wall, release=[0.0] * n, impacts=10, backend="python")
    assert traj.ending.kind in ("no further impact", "time budget")


def test_files(tmp_path: Path) -> None:
    model = derive.load_builtin("vibrating_table")
    traj = simulate(model, release=[0.05], impacts=4, backend="python")
    out = tmp_path / "run"
    traj.to_csv(out)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["events.csv", "manifest.json", "run.json", "samples.csv"]
    header = (out / "samples.csv").read_text().splitlines()[0]
    assert header == "t,flight,y,y_dot,energy"
    rows = (out / "events.csv").read_text().splitlines()
    assert rows[0].startswith("index,kind,t,guard,status,y_minus") and len(rows) == 5
    meta = json.loads((out / "run.json").read_text())
    assert meta["ending"]["kind"] == "impact budget" and meta["impacts"] == 4
    files = traj.files("npz")
    import io

    data = np.load(io.BytesIO(files["trajectory.npz"]))
    np.testing.assert_array_equal(data["t"], traj.t)
    assert data["event_q_minus"].shape == (4, 1)
    with pytest.raises(SimulationError, match="format must be one of"):
        traj.files("xlsx")
    # a directory that is not impactgen's is refused, and left alone
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    with pytest.raises(Exception, match="notes.txt"):
        traj.write(foreign)
    assert (foreign / "notes.txt").read_text() == "keep"


def test_plot(tmp_path: Path) -> None:
    traj = simulate(derive.load_builtin("vibrating_table"), release=[0.05], impacts=4, backend="python")
    path = tmp_path / "run.png"
    traj.plot(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    traj.plot(path)  # its own figure: replaced
    traj.plot(tmp_path / "run.svg")
    traj.plot(tmp_path / "run.svg")
    for name in ("mine.png", "mine.svg"):
        mine = tmp_path / name
        mine.write_bytes(b"not impactgen's")
        with pytest.raises(SimulationError, match="is not a figure impactgen wrote"):
            traj.plot(mine)
        assert mine.read_bytes() == b"not impactgen's"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({}, "exactly one of release"),
        ({"release": [0.1], "start": [0.1, 0.0]}, "exactly one of release"),
        ({"release": [0.1, 0.2]}, "release: expected 1 values, got 2"),
        ({"release": [math.nan]}, "release: every value must be finite"),
        ({"release": [0.1], "params": {"B": 1.0}}, "unknown parameter 'B'"),
        ({"release": [0.1], "params": {"A": math.inf}}, "parameter A: must be finite"),
        ({"release": [0.1], "impacts": 0}, "impacts must be an integer"),
        ({"release": [0.1], "t_max": -1.0}, "t_max must be a number"),
        ({"release": [0.1], "samples_per_flight": 1}, "samples_per_flight must be an integer"),
        ({"release": [0.1], "backend": "gpu"}, "backend must be auto, c or python"),
    ],
)
def test_bad_arguments(kwargs: dict, message: str) -> None:
    with pytest.raises(SimulationError, match=message.replace("(", r"\(")):
        simulate(derive.load_builtin("vibrating_table"), **kwargs)


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        code = cli.main(["simulate", *args])
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_cli(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_dir = tmp_path / "traj"
    code, out, err = _cli(
        capsys,
        "vibrating_table",
        "--release",
        "0.05",
        "--impacts",
        "5",
        "--out",
        str(out_dir),
        "--no-progress",
        "--backend",
        "python",
        "--plot",
        str(tmp_path / "run.svg"),
    )
    assert code == 0, err
    assert "simulated 'vibrating_table' by the Python maps: 5 impacts" in out
    assert "ending: impact budget (5 impacts)" in out
    assert (out_dir / "events.csv").is_file() and (tmp_path / "run.svg").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("vibrating_table",), "one of the arguments --release --start is required"),
        (("vibrating_table", "--release", "x"), "--release: 'x' is not a number"),
        (("vibrating_table", "--release", "0.05", "--params", "A"), "--params: expected NAME=VALUE"),
        (("vibrating_table", "--release", "0.05", "--params", "A=nan"), "--params A: 'nan' is not finite"),
        (("vibrating_table", "--release", "0.05", "--params", "A=1,2"), "--params A: expected one number"),
        (("vibrating_table", "--release", "0.05", "--impacts", "0"), "0 must be at least 1"),
        (("vibrating_table", "--release", "0.05", "--plot", "x.pdf"), "--plot: the figure must be a .png or .svg"),
        (("no_such_model", "--release", "0.05"), "no_such_model"),
    ],
)
def test_cli_errors(capsys: pytest.CaptureFixture[str], args: tuple[str, ...], message: str) -> None:
    code, _, err = _cli(capsys, *args)
    assert code == 2, err
    assert message in err and "Traceback" not in err


def test_dataframes_and_parquet() -> None:
    pd = pytest.importorskip("pandas")
    traj = simulate(derive.load_builtin("vibrating_table"), release=[0.05], impacts=3, backend="python")
    samples, events = traj.to_dataframe()
    assert isinstance(samples, pd.DataFrame) and list(samples.columns) == traj.sample_columns()
    assert list(events["kind"]) == ["impact"] * 3
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        with pytest.raises(SimulationError, match="parquet output needs pyarrow"):
            traj.files("parquet")
    else:
        assert set(traj.files("parquet")) == {"samples.parquet", "events.parquet", "run.json"}


def test_cli_refuses_to_overwrite_a_foreign_figure(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    mine = tmp_path / "mine.png"
    mine.write_bytes(b"a user's picture")
    code, out, err = _cli(capsys, "vibrating_table", "--release", "0.05", "--plot", str(mine), "--no-progress")
    assert code == 2 and "is not a figure impactgen wrote" in err and "simulated" not in out
    run = simulate(derive.load_builtin("vibrating_table"), release=[0.05], impacts=2, backend="python")
    run.write(tmp_path / "r")
    assert cli.main(["plot", str(tmp_path / "r"), "--out", str(mine)]) == 2
    assert mine.read_bytes() == b"a user's picture"


def test_cli_refuses_a_foreign_out_directory_before_the_run(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / "mine.txt").write_text("keep")
    code, out, err = _cli(capsys, "vibrating_table", "--release", "0.05", "--out", str(tmp_path), "--no-progress")
    assert code == 2 and "mine.txt" in err and "left untouched" in err
    assert "simulated" not in out  # refused before the run
    assert (tmp_path / "mine.txt").read_text() == "keep" and sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_trajectory_is_a_dataclass_with_tables() -> None:
    traj = simulate(derive.load_builtin("vibrating_table"), release=[0.05], impacts=2, backend="python")
    assert isinstance(traj, Trajectory)
    assert traj.sample_table().shape == (traj.t.size, len(traj.sample_columns()))
    assert all(len(r) == len(traj.event_columns()) for r in traj.event_rows())


def test_progress_bars_on_a_terminal(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """simulate and stability show a tqdm bar when stderr is a terminal, and none with --no-progress."""
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    code, _, err = _cli(capsys, "vibrating_table", "--release", "0.05", "--impacts", "5", "--backend", "python")
    assert code == 0 and "impact" in err and "/5 [" in err  # (tqdm redraws at most every 0.1 s)
    code, _, err = _cli(
        capsys, "vibrating_table", "--release", "0.05", "--impacts", "5", "--backend", "python", "--no-progress"
    )
    assert code == 0 and err == ""
    code = cli.main(
        ["stability", "tests/models/impact_pendulum.toml", "--release=-0.5", "--bounces", "10", "--backend", "python"]
    )
    out, err = capsys.readouterr()
    assert code == 0 and "periodic orbit: period 1" in out
    assert "step" in err and "/10 [" in err

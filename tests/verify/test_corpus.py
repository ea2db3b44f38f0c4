"""The acceptance corpus (issue 12 §5): models from the field, each through every command.

Every file in tests/models/ goes through ``impactgen show``, ``derive``, ``build``,
``verify`` and, where it has a periodic orbit or a natural release, ``stability``.  A
command either succeeds (exit 0) or exits 2 with one line naming the limitation (``verify``
exits 1 where a function's check compares no state, as :data:`NOT_RUN` lists); an
internal error (exit 3) or a traceback is a failure.  :data:`PLANS` says, per model,
what each command is expected to do: ``OK`` or the fragment its one-line exit-2
message must contain.  An unexpected success fails too, so the table stays true.

Independently of impactgen's derivations (tests/corpus_checks.py), the compiled C
flight and reset of most models are compared with SciPy event integration of an
Euler–Lagrange ODE formed here and a generic root solve of the raw impulse
conditions.  Two closed results: Galperin's collision counts (31 for M/m = 100, 314
for 10^4) and the Zeno accumulation time of a Newton ball.

Cost: each model's commands run in one subprocess (:data:`SHIM`: through
``impactgen.cli.main``, what the console script calls, with stdout and stderr captured per
command), two models at a time, once per module (:func:`runs`).  ``impactgen verify MODEL`` on a
user's model file checks its generated functions only (the papers' claims, about 90 s and
independent of the model, run with ``--claims`` or for built-in models; they are asserted by
tests/verify/test_verify.py).
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import tomllib
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import derive
from impactgen.runtime.cbuild import CLibrary, compiler
from tests.corpus_checks import Reference, rel_err
from tests.paths import ROOT, TESTS

#: slow (make test only): every command on every corpus model, about 150 s of CPU
pytestmark = pytest.mark.slow

MODELS = TESTS / "models"
OK = "ok"
COMMANDS = ("show", "derive", "build", "verify", "stability")


@dataclass(frozen=True)
class Plan:
    """What each command does on one model.

    Attributes:
        stability: the ``impactgen stability`` arguments after the model, or None when the model has
            neither a periodic orbit nor a natural release (``why`` says so).
        expect: command -> ``OK`` or the fragment of its one-line exit-2 message (default ``OK``).
        excluded: command -> why it is not run here (cost); the model still loads and validates.
        known: command -> a known impactgen bug that makes it fail today (an exit 3, or an exit 2 that is
            not a limitation); the test is a strict xfail, so a fix turns it into a failure that asks
            for this entry to be removed.
        stdout: command -> fragments its output must contain (on success, or before its exit-2 line).
        why: a note on the model.
    """

    stability: tuple[str, ...] | None = None
    expect: dict[str, str] = field(default_factory=dict)
    excluded: dict[str, str] = field(default_factory=dict)
    known: dict[str, str] = field(default_factory=dict)
    stdout: dict[str, tuple[str, ...]] = field(default_factory=dict)
    why: str = ""

    def expected(self, command: str) -> str:
        return self.expect.get(command, OK)


ZENO = "Zeno: the impacts accumulate"
NO_REPEAT = "does not repeat with a period"

PLANS: dict[str, Plan] = {
    "wall_point_mass": Plan(why="no periodic orbit: after the wall it falls for ever"),
    "pendulum_paddle": Plan(
        why="a pendulum batted by a paddle: its [[controllers]] are analysed and checked against SciPy in "
        "tests/derive/test_control.py; uncontrolled, the elastic paddle leaves a family of orbits (multiplier 1)"
    ),
    "disk_wall_rough": Plan(why="no periodic orbit"),
    "disk_wall_smooth": Plan(why="no periodic orbit"),
    "two_masses_walls": Plan(why="e < 1 between the beads; from rest nothing moves"),
    "galperin": Plan(why="finitely many collisions (the closed count), no orbit"),
    "rod_smooth_floor": Plan(stability=("--release=0,1,0.3", "--bounces", "50"), expect={"stability": ZENO}),
    "rod_rough_floor": Plan(stability=("--release=0,1,0.3", "--bounces", "50"), expect={"stability": ZENO}),
    "rod_flat_landing": Plan(
        stability=("--release=0,1,0", "--bounces", "20"),
        expect={"stability": "not differentiable through a simultaneous impact"},
        why="released flat, both ends strike at once (a simultaneous impact)",
    ),
    "incline_point": Plan(why="bounces down the slope for ever: no orbit"),
    "chain2_wall": Plan(stability=("--release=-1,-0.5", "--bounces", "10"), expect={"stability": NO_REPEAT}),
    "chain3_wall": Plan(
        excluded={"stability": "from a release the chain stops reaching the wall; the run integrates to t = 50 (~25 s)"}
    ),
    "chain5_wall": Plan(
        # The full-state section evaluated by the generated C (in Python, Dormand-Prince flights of
        # the dense 5 x 5 chain take minutes for a few bounces).
        stability=("--release=-0.6,-0.6,-0.6,-0.6,-0.6", "--backend", "c", "--bounces", "3", "--no-progress"),
        expect={"stability": NO_REPEAT},
        excluded={"verify": "the agreement checks integrate the dense 5-link chain at 30 digits (minutes)"},
        stdout={
            "stability": (
                "evaluated by the generated C code, compiled",
                "full-state section",
                "energy along the run: conserved",
            )
        },
        why="show and derive each take about 20 s (under 60 s), so they run",
    ),
    "circle_billiard": Plan(
        stability=("--release=0,0", "--bounces", "50"),
        stdout={"stability": ("periodic orbit: period 1",)},
        why="released at the centre it bounces vertically at the bottom: a period-1 orbit",
    ),
    "ellipse_billiard": Plan(
        stability=("--release=0,0", "--bounces", "50"),
        stdout={"stability": ("periodic orbit: period 1",)},
    ),
    "ball_controlled_table": Plan(
        stability=("--release=1", "--bounces", "50"),
        stdout={"stability": ("periodic orbit: period 1", "trivially stable")},
        why="elastic at u = 0: period 1",
    ),
    "ball_newton": Plan(stability=("--release=1", "--bounces", "200"), expect={"stability": ZENO}),
    "wedge_fixed": Plan(
        # The symmetric period-one orbit (perpendicular strikes, r = s^2 cos(theta)/g, s = 1): the
        # multipliers are 1 (energy) and a pair of trace -1.75 at 30 degrees (README, the general wedge).
        stability=(
            "--sequence",
            "left,right",
            "--start=0.75,-0.8660254037844386,0.5",
            "--period",
            "1",
            "--bounces",
            "20",
        ),
        stdout={"stability": ("det(zI - DP^1) coefficients (z^3 first): [1, 0.75, -0.75, -1]", "on the unit circle")},
    ),
    "dumbbell_floor": Plan(stability=("--release=0,1,0.3", "--bounces", "30"), expect={"stability": NO_REPEAT}),
    "cart_pendulum_wall": Plan(stability=("--release=0,0.8", "--bounces", "10"), expect={"stability": NO_REPEAT}),
    "impact_pendulum": Plan(
        stability=("--release=-0.5", "--bounces", "10"),
        stdout={"stability": ("periodic orbit: period 1", "trivially stable")},
    ),
    "box_ball": Plan(why="released from rest it comes to rest on the Newton floor (Zeno), as ball_newton does"),
    "impact_oscillator": Plan(
        excluded={"stability": "the decaying Newton run ends near grazing, where Newton on P^1 takes ~150 s"},
    ),
    "disk_rough_newton": Plan(stability=("--release=0,1,0", "--bounces", "200"), expect={"stability": ZENO}),
    "parabolic_bowl": Plan(
        stability=("--release=0,0.5", "--bounces", "50"),
        stdout={"stability": ("periodic orbit: period 1", "verdict: unstable")},
        why="vertical period-1 orbit at the bottom, unstable",
    ),
    "stacked_balls": Plan(stability=("--release=1,1.2", "--bounces", "50"), expect={"stability": NO_REPEAT}),
    "vdp_wall": Plan(
        stability=("--release=0.2", "--bounces", "50", "--backend", "c"),
        stdout={
            "stability": (
                "periodic orbit: period 1",
                "exponentially stable",
                "energy along the run: not conserved",
                "evaluated by the generated C code",
            )
        },
        why="issue 16 §1: a van der Pol force; its self-excited orbit strikes the stop once per period",
    ),
    "damped_pendulum_wall": Plan(
        stability=("--release=-0.5", "--bounces", "20"),
        expect={"stability": "no further impact"},
        why="issue 16 §1: joint damping and a motor torque; after one impact it settles below the wall",
    ),
    "particle_dome": Plan(
        why="issue 16 §4: on the dome it slides in contact and leaves it where cos(th) = (2/3) cos(th0) "
        "(tests/runtime/test_contact_c.py); released above it, it bounces off and falls for ever: no orbit",
    ),
    "ball_drag_floor": Plan(
        why="issue 16 §1: quadratic drag; the bounces decay towards rest on the floor (y_dot -> 0), "
        "a degenerate fixed point with multipliers 1, so no stability run",
    ),
    "disk_on_sine_floor": Plan(
        stability=("--release=0.3,0.5,0", "--bounces", "300"),
        stdout={"stability": ("full-state section", "periodic orbit: period 2", "exponentially stable")},
        why="issue 32: contact by geometry on a graph; rolling at the foot point",
    ),
    "ball_in_elliptic_bowl": Plan(
        stability=("--release=0,0.2", "--bounces", "50"),
        stdout={"stability": ("periodic orbit: period 1", "a multiplier on the unit circle")},
        why="issue 32: contact by geometry on a parametric curve; the vertical bounce is elliptic (neutral)",
    ),
}


def model_files() -> list[Path]:
    return sorted(MODELS.glob("*.toml"))


def path_of(name: str) -> Path:
    return MODELS / f"{name}.toml"


# ---------------------------------------------------------------------------------- the runs


@dataclass
class Run:
    """One command's outcome."""

    args: list[str]
    returncode: int
    stdout: str
    stderr: str
    seconds: float

    def describe(self) -> str:
        return f"impactgen {' '.join(self.args)} -> exit {self.returncode}\n{self.stderr.strip()[-2000:]}"


#: Runs one model's commands in one interpreter, each through ``impactgen.cli.main`` (what the
#: console script calls) with its own captured stdout and stderr; prints a JSON list of outcomes.
#: A ``SystemExit`` (argparse) keeps its code; any other escape is printed as a traceback with
#: exit 99, which test_command reports.  ``build`` runs only after a successful ``derive``.
SHIM = r"""
import contextlib, io, json, sys, time, traceback
from impactgen.cli import main
MARK = sys.argv[2]
done = {}
for command, args in json.loads(sys.argv[1]):
    if command == "build" and done.get("derive") != 0:
        continue
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(args)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        except BaseException:
            traceback.print_exc()
            rc = 99
    done[command] = rc
    print(MARK + json.dumps([command, args, rc, out.getvalue(), err.getvalue(), time.perf_counter() - t0]))
"""
#: Starts each outcome line of :data:`SHIM` (anything a command writes to the process's own file
#: descriptor 1 around the captured streams is ignored).
MARK = "@@corpus-outcome@@ "


#: The functions whose agreement check compares no state at ``verify --states 2`` (a flight from a vertical
#: wall never comes back to it first; gravity along a wall presses no state on it): each is reported as
#: not run, with its reason, and the report fails (exit 1; verify/rules.py rule 10).  A function that
#: starts to run, or a new one that does not, fails test_command, so the table stays true.
#: A return map's functions (the map, its Jacobian, its time and the time's gradient, the fused step).
POINCARE = ("poincare", "poincare_jac_x", "poincare_time", "poincare_time_grad", "poincare_step")


def _never_returns(model: str, *guards: str, single: bool = False) -> tuple[str, ...]:
    """The functions of guards that no sampled post-impact flight reaches again: each guard's flight,
    return map and contact (and the model's own flight, ``single``: a model with one guard)."""
    names = [f"{model}_{g}_{f}" for g in guards for f in ("flight", *POINCARE, "contact")]
    return (*names, *([f"{model}_flight"] if single else []))


NOT_RUN: dict[str, tuple[str, ...]] = {
    "box_ball": _never_returns("box_ball", "left", "right"),
    "damped_pendulum_wall": ("damped_pendulum_wall_wall_contact",),
    "disk_wall_rough": _never_returns("disk_wall_rough", "wall", single=True),
    "disk_wall_smooth": _never_returns("disk_wall_smooth", "wall", single=True),
    "galperin": _never_returns("galperin", "wall", "collide"),
    "impact_oscillator": ("impact_oscillator_stop_contact",),
    "impact_pendulum": ("impact_pendulum_stop_contact",),
    "stacked_balls": _never_returns("stacked_balls", "contact"),
    "two_masses_walls": _never_returns("two_masses_walls", "left", "collide", "right"),
    "vdp_wall": ("vdp_wall_stop_contact",),
    "wall_point_mass": _never_returns("wall_point_mass", "wall", single=True),
}


def _commands(name: str, out: Path) -> list[tuple[str, list[str]]]:
    """(command, args) for one model, in the order they run."""
    plan = PLANS[name]
    model = str(path_of(name))
    gen = out / name
    commands: list[tuple[str, list[str]]] = [("derive", ["derive", model, "--out", str(gen)])]
    if compiler() is not None:
        commands.append(("build", ["build", str(gen)]))
    commands.append(("show", ["show", model]))
    if "verify" not in plan.excluded:
        commands.append(("verify", ["verify", model, "--states", "2", "--out", str(out / f"{name}-verify")]))
    if plan.stability is not None and "stability" not in plan.excluded:
        commands.append(("stability", ["stability", model, *plan.stability]))
    return commands


def _run_model(name: str, out: Path) -> dict[str, Run]:
    """Every command of one model, in one subprocess (:data:`SHIM`)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("IMPACTGEN_TRACEBACK", None)
    cmd = [sys.executable, "-c", SHIM, json.dumps(_commands(name, out)), MARK]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    done: dict[str, Run] = {}
    for line in proc.stdout.splitlines():
        if line.startswith(MARK):
            command, args, rc, stdout, stderr, seconds = json.loads(line[len(MARK) :])
            done[command] = Run(args, rc, stdout, stderr, seconds)
    if proc.returncode != 0:  # the interpreter itself failed: every command not reported fails with it
        for command, args in _commands(name, out):
            done.setdefault(command, Run(args, 99, proc.stdout, proc.stderr, 0.0))
    return done


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Run]]:
    """Every command on every model, two model subprocesses at a time; model -> command -> Run.

    The commands of one model share an interpreter (:data:`SHIM`): a subprocess per command
    cost about 1.2 s of start-up and a fresh derivation each: the corpus alone took 310 s of CPU
    that way, 212 s this way (tests/verify/test_corpus.py alone, 2 cores)."""
    out = tmp_path_factory.mktemp("corpus")
    # The slowest first, so that the two workers finish together.
    names = sorted(PLANS, key=lambda n: (not n.startswith("chain"), n))
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = dict(zip(names, pool.map(lambda n: _run_model(n, out), names), strict=True))
    summary = os.environ.get("IMPACTGEN_CORPUS_SUMMARY")
    if summary:  # a table of outcomes and times, for whoever maintains PLANS
        rows = [
            {"model": n, "command": c, "exit": r.returncode, "seconds": round(r.seconds, 2), "stderr": r.stderr.strip()}
            for n, cmds in results.items()
            for c, r in cmds.items()
        ]
        Path(summary).write_text(json.dumps(rows, indent=1))
    return {n: results[n] for n in PLANS}


@pytest.fixture(scope="module")
def libraries(runs: dict[str, dict[str, Run]]) -> dict[str, CLibrary]:
    """The compiled library of every model whose derive and build succeeded."""
    libs = {}
    for name, cmds in runs.items():
        build = cmds.get("build")
        if build is not None and build.returncode == 0:
            libs[name] = CLibrary(Path(cmds["derive"].args[3]))
    return libs


def library(libraries: dict[str, CLibrary], name: str) -> CLibrary:
    if compiler() is None:
        pytest.skip("no C compiler on this machine (CI always has one)")
    if name not in libraries:
        pytest.fail(f"{name}: no compiled library (derive or build failed; see test_command)")
    return libraries[name]


# ------------------------------------------------------------------------ the table and the CLI


def test_every_file_is_in_the_table_and_loads() -> None:
    """Every model file has a plan and a description, and loads and validates (even where commands are excluded)."""
    names = [p.stem for p in model_files()]
    assert sorted(names) == sorted(PLANS), "tests/models/ and PLANS differ"
    assert len(names) >= 20
    for p in model_files():
        data = tomllib.loads(p.read_text())
        assert data["name"] == p.stem
        assert data.get("description", "").strip(), f"{p.name} has no description"
        model = derive.load(str(p))
        assert model.name == p.stem
    for name, plan in PLANS.items():
        assert set(plan.expect) <= set(COMMANDS) and set(plan.excluded) <= set(COMMANDS), name
        assert not set(plan.expect) & set(plan.excluded), name
        if "stability" in plan.expect or "stability" in plan.excluded:
            assert plan.stability is not None or "stability" in plan.excluded, name


CASES = [
    (name, command)
    for name, plan in PLANS.items()
    for command in COMMANDS
    if command not in plan.excluded and (command != "stability" or plan.stability is not None)
]


@pytest.mark.parametrize(("name", "command"), CASES, ids=[f"{n}-{c}" for n, c in CASES])
def test_command(request: pytest.FixtureRequest, runs: dict[str, dict[str, Run]], name: str, command: str) -> None:
    """Exit 0, or exit 2 with one line naming the limitation, as the table says; never a traceback or exit 3."""
    known = PLANS[name].known.get(command)
    if known:
        request.applymarker(pytest.mark.xfail(reason=f"known bug: {known}", strict=True))
    if command == "build" and compiler() is None:
        pytest.skip("no C compiler on this machine (CI always has one)")
    if command == "build" and runs[name]["derive"].returncode != 0:
        pytest.fail(f"{name}: derive failed, so build did not run:\n{runs[name]['derive'].describe()}")
    r = runs[name][command]
    assert "Traceback" not in r.stderr + r.stdout, r.describe()
    idle = NOT_RUN.get(name, ()) if command == "verify" else ()
    if idle:
        # the report fails on checks that compared no state, and says which and why; nothing else fails
        assert r.returncode == 1, f"expected exit 1 with {len(idle)} functions not run; {r.describe()}"
        assert f"FAILED, not run ({len(idle)}): " in r.stdout, r.describe()
        assert all(f"{f} (" in r.stdout for f in idle), r.describe()
        assert not [line for line in r.stdout.splitlines() if line.startswith("  FAILED ") and "not run" not in line]
        return
    assert r.returncode in (0, 2), r.describe()
    expected = PLANS[name].expected(command)
    for fragment in PLANS[name].stdout.get(command, ()):
        assert fragment in r.stdout, f"{fragment!r} not in the output of impactgen {' '.join(r.args)}:\n{r.stdout}"
    if expected == OK:
        assert r.returncode == 0, f"expected success; {r.describe()}"
        return
    assert r.returncode == 2, f"expected exit 2 with {expected!r} (update PLANS if it now succeeds); {r.describe()}"
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("impactgen: error: "), r.describe()
    assert expected in lines[0], r.describe()


# -------------------------------------------------------------- independent flight and reset checks


@dataclass(frozen=True)
class Check:
    """Starts for the flight + reset comparison of one model.

    Attributes:
        starts: (q0, qd0) pairs in the admissible region.
        bounces: flight + reset steps from each start (each step starts both sides from the C state).
        u, ud: the controls and their rates (held during a flight).
        params: parameter overrides, one comparison per entry.
        tol: agreement of flights (1e-9 for closed forms and for the C's numerical flights, adaptive
            DOP853 at its default tolerances, unless stated).
        t_max: the reference's horizon (and the longest flight a numerical model is compared on).
    """

    starts: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...]
    bounces: int = 3
    u: tuple[float, ...] = ()
    ud: tuple[float, ...] = ()
    params: tuple[dict[str, float], ...] = ({},)
    tol: float = 1e-9
    t_max: float = 20.0


CHECKS: dict[str, Check] = {
    "wall_point_mass": Check((((0.0, 0.0), (2.0, 3.0)), ((0.5, 1.0), (1.0, -1.0))), bounces=1),
    "disk_wall_rough": Check((((0.0, 0.0, 0.0), (2.0, 3.0, 5.0)), ((0.2, 1.0, 1.0), (3.0, -2.0, -20.0))), bounces=1),
    "disk_wall_smooth": Check((((0.0, 0.0, 0.0), (2.0, 3.0, 5.0)),), bounces=1),
    "two_masses_walls": Check((((0.3, 0.6), (1.0, -0.5)), ((0.2, 0.9), (-0.7, 0.3))), bounces=6),
    "galperin": Check((((1.0, 2.0), (0.0, -1.0)),), bounces=6),
    "rod_smooth_floor": Check(
        (((0.0, 1.0, 0.3), (0.0, 0.0, 0.0)), ((0.0, 0.8, -0.7), (0.5, 1.0, 2.0))),
        bounces=1,
        params=({"e": 0.0}, {"e": 0.5}, {"e": 1.0}),
        t_max=2.0,
    ),
    "rod_rough_floor": Check(
        (((0.0, 1.0, 0.3), (0.0, 0.0, 0.0)), ((0.0, 0.8, -0.7), (0.5, 1.0, 2.0))),
        bounces=1,
        params=({"e": 0.0}, {"e": 0.5}, {"e": 1.0}),
        t_max=2.0,
    ),
    "incline_point": Check((((0.0, 0.5), (1.0, 0.0)),), bounces=4),
    "chain2_wall": Check((((0.0, 0.0), (5.0, 5.0)), ((-0.5, 0.2), (3.0, 6.0))), bounces=1, t_max=2.0),
    "chain3_wall": Check((((0.0, 0.0, 0.0), (4.0, 4.0, 4.0)),), bounces=1, t_max=2.0),
    "chain5_wall": Check((((0.0, 0.0, 0.0, 0.0, 0.0), (4.0, 4.0, 4.0, 4.0, 4.0)),), bounces=1, t_max=2.0),
    "circle_billiard": Check((((0.0, 0.0), (1.0, 0.5)), ((0.3, -0.2), (-2.0, 1.0))), bounces=4),
    "ellipse_billiard": Check((((0.0, 0.0), (1.0, 0.5)), ((0.3, -0.2), (-2.0, 1.0))), bounces=4),
    "ball_controlled_table": Check((((1.0,), (0.0,)), ((0.5,), (2.0,))), bounces=2, u=(0.1,), ud=(0.7,)),
    "wedge_fixed": Check((((0.0, 1.0), (0.3, 0.0)), ((0.1, 2.0), (-1.0, 0.5))), bounces=4),
    "dumbbell_floor": Check(
        (((0.0, 1.0, 0.3), (0.0, 0.0, 0.0)), ((0.0, 0.8, -0.7), (0.5, 1.0, 2.0))), bounces=1, t_max=2.0
    ),
    "cart_pendulum_wall": Check((((0.0, 0.8), (0.0, 0.0)), ((0.0, -0.3), (0.4, 2.0))), bounces=1, t_max=2.0),
    "impact_pendulum": Check((((-0.5,), (0.0,)), ((0.0,), (2.0,))), bounces=1, t_max=3.0),
    "box_ball": Check((((0.3, 0.8), (2.0, 1.0)),), bounces=5),
    "impact_oscillator": Check((((-1.0,), (0.0,)), ((0.0,), (1.5,))), bounces=1, t_max=3.0),
    "disk_rough_newton": Check((((0.0, 1.0, 0.0), (1.0, 0.0, 3.0)),), bounces=3),
    "parabolic_bowl": Check((((0.3, 0.5), (0.5, 0.0)),), bounces=4),
    "stacked_balls": Check((((0.5, 0.8), (0.0, 0.0)),), bounces=4),
}


def _compare(lib: CLibrary, ref: Reference, check: Check, p: np.ndarray, compared: list[str]) -> Iterator[str]:
    """Flight and reset agreement from every start; yields a description of each disagreement and
    appends each compared impact's guard to ``compared``."""
    name = ref.name
    u, ud = np.array(check.u, dtype=float), np.array(check.ud, dtype=float)
    for q0, qd0 in check.starts:
        q, qd = np.array(q0), np.array(qd0)
        for k in range(check.bounces):
            where = f"{name} p={p.tolist()} start {q0}, {qd0}, bounce {k}"
            c = lib.call(f"{name}_flight", q, qd, u, p)
            r = ref.flight(q, qd, u, p, t_max=check.t_max)
            if r is None:
                if c.status != 1:  # IMPACTGEN_NO_IMPACT
                    yield f"{where}: no guard within t = {check.t_max} by SciPy, C status {c.status}"
                break
            if c.status != 0:
                yield f"{where}: C flight status {c.status}, SciPy hits guard {r.guard} at t = {r.t}"
                break
            o = c.outputs
            if c.guard != r.guard:
                yield f"{where}: C reaches guard {c.guard}, SciPy {r.guard}"
                break
            scale = max(1.0, r.t)
            errs = {
                "t_hit": abs(float(o["t_hit"][0]) - r.t) / scale,
                "q1": rel_err(o["q1"], r.q),
                "qd1": rel_err(o["qd1"], r.qd),
            }
            bad = {k2: v for k2, v in errs.items() if not v <= check.tol}
            if bad:
                yield f"{where}: flight disagrees {bad}"
            guard = ref.guard_names[c.guard]
            cr = lib.call(f"{name}_{guard}_reset", o["q1"], o["qd1"], u, ud, p)
            if cr.status != 0:
                yield f"{where}: C reset on {guard} status {cr.status}"
                break
            expected = ref.reset(c.guard, o["q1"], o["qd1"], u, ud, p)
            err = rel_err(cr.outputs["qd_plus"], expected)
            if not err <= 1e-9:
                yield f"{where}: reset on {guard} disagrees by {err:.2e}: C {cr.outputs['qd_plus']}, generic {expected}"
            compared.append(guard)
            q, qd = o["q1"], cr.outputs["qd_plus"]


@pytest.mark.parametrize("name", list(CHECKS))
def test_flight_and_reset_against_independent_references(libraries: dict[str, CLibrary], name: str) -> None:
    """C flight (hit time, pre-impact state, guard) against SciPy events on our own Euler–Lagrange ODE,
    and the C reset against a generic root solve of the raw impulse conditions."""
    lib = library(libraries, name)
    ref = Reference(path_of(name))
    check = CHECKS[name]
    compared: list[str] = []
    problems = [msg for over in check.params for msg in _compare(lib, ref, check, ref.params(**over), compared)]
    assert not problems, "\n".join(problems)
    # Every start reaches a guard at least once (a check that compared nothing would pass vacuously).
    assert len(compared) >= len(check.starts) * len(check.params), compared


def test_checks_cover_half_the_corpus() -> None:
    assert set(CHECKS) <= set(PLANS) and len(CHECKS) >= len(PLANS) / 2


# ------------------------------------------------------------------------------- closed results


def _impacts(lib: CLibrary, name: str, guards: list[str], q: np.ndarray, qd: np.ndarray, p: np.ndarray, limit: int):
    """Flight + reset with the generated C until a flight does not return OK: (impact times, guards, final status)."""
    t, times, hit = 0.0, list[float](), list[int]()
    for _ in range(limit):
        c = lib.call(f"{name}_flight", q, qd, [], p)
        if c.status != 0:
            return times, hit, c.status
        t += float(c.outputs["t_hit"][0])
        assert c.guard is not None
        r = lib.call(f"{name}_{guards[c.guard]}_reset", c.outputs["q1"], c.outputs["qd1"], [], [], p)
        assert r.status == 0, f"{name}: reset on {guards[c.guard]} returned {r.status} after {len(times)} impacts"
        times.append(t)
        hit.append(c.guard)
        q, qd = c.outputs["q1"], r.outputs["qd_plus"]
    raise AssertionError(f"{name}: still impacting after {limit} impacts")


@pytest.mark.parametrize(("ratio", "count"), [(100.0, 31), (1e4, 314)])
def test_galperin_counts_digits_of_pi(libraries: dict[str, CLibrary], ratio: float, count: int) -> None:
    """Galperin (2003): the small mass between the wall and the big one M = ratio*m moving towards it
    makes exactly floor(pi*sqrt(ratio)) collisions (wall and mass-mass) before both recede for good."""
    lib = library(libraries, "galperin")
    p = np.array([1.0, ratio])  # (m, M)
    times, hit, status = _impacts(
        lib, "galperin", ["wall", "collide"], np.array([1.0, 2.0]), np.array([0.0, -1.0]), p, 1000
    )
    assert status == 1, f"the last flight returned {status}, not IMPACTGEN_NO_IMPACT"
    assert len(times) == count
    assert hit[0] == 1 and all(a != b for a, b in itertools.pairwise(hit)), "collisions must alternate"


def test_newton_ball_impact_times_accumulate(libraries: dict[str, CLibrary]) -> None:
    """Newton's law with e < 1: t_k -> t_inf = t_1 + (2 v_1/g) e/(1 - e), term by term a geometric series."""
    lib = library(libraries, "ball_newton")
    ref = Reference(path_of("ball_newton"))
    m, g, r, e = 1.0, 9.81, 0.05, 0.8
    p = ref.params(m=m, g=g, r=r, e=e)
    y0 = 1.0
    times, _, status = _impacts(lib, "ball_newton", ["floor"], np.array([y0]), np.array([0.0]), p, 1000)
    t1 = np.sqrt(2 * (y0 - r) / g)
    v1 = g * t1
    t_inf = t1 + (2 * v1 / g) * e / (1 - e)
    k = np.arange(len(times))
    predicted = t1 + (2 * v1 / g) * e * (1 - e**k) / (1 - e)
    assert len(times) > 40, f"only {len(times)} impacts before status {status}"
    err = np.max(np.abs(np.array(times) - predicted)) / t_inf
    assert err < 1e-9, f"impact times off the geometric series by {err:.2e} (relative to t_inf)"
    assert abs(times[-1] - t_inf) / t_inf < 1e-6  # the run stops within the grazing tolerance of t_inf


def test_flat_landing_is_simultaneous_and_symmetric(libraries: dict[str, CLibrary]) -> None:
    """A rod dropped flat reaches both guards at t = sqrt(2 y0/g): the generated C reports
    IMPACTGEN_SIMULTANEOUS (never one end after the other), the Python map applies the stacked
    law and the rod leaves straight up with no spin, as the symmetric elastic answer says."""
    from derive.poincare import SIMULTANEOUS, FlightEvaluator, PoincareMap

    lib = library(libraries, "rod_flat_landing")
    status = lib.manifest["abi"]["status"]
    model = derive.load(str(path_of("rod_flat_landing")))
    p = np.array(model.parameter_values)
    assert [s.name for s in model.parameters] == ["m", "l", "g"]
    y0 = 1.0
    c = lib.call("rod_flat_landing_flight", [0.0, y0, 0.0], [0.0, 0.0, 0.0], [], p)
    assert c.status == status["IMPACTGEN_SIMULTANEOUS"], f"flight status {c.status}"
    fl = FlightEvaluator(model)(np.array([0.0, y0, 0.0]), np.zeros(3), [], p)
    assert fl.status == SIMULTANEOUS and fl.simultaneous == ("end_a", "end_b")
    assert fl.t is not None and abs(fl.t - np.sqrt(2 * y0 / p[2])) < 1e-9
    assert fl.q is not None and fl.qd is not None
    # From the floor (both ends on it) leaving straight up: the next impact is both ends again.
    v = np.sqrt(2 * p[2] * y0)
    step = PoincareMap(model, None)(np.array([0.0, 0.0, 0.0, 0.0, v, 0.0]), [], [([], [])])
    assert step.status == 0 and step.x is not None and step.guards == ["end_a+end_b"], step.message
    assert rel_err(step.x[3:], [0.0, v, 0.0]) < 1e-9, step.x  # straight up again, no spin

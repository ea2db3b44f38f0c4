"""The Python API on compiled code (impactgen.runtime.compiled, issue 15 sections 3-4): the cached library,
``NAME_GUARD_poincare_n`` and the value-only simulation, checked against the symbolic/NumPy map
(derive.orbits.poincare_step: SymPy-derived flights and resets evaluated by NumPy, an
independent backend) on the built-in models and on field models of the test corpus."""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

import numpy as np
import pytest

import derive
from derive.evaluate import ResetEvaluator
from derive.impact import derive_reset
from derive.orbits import MapFailure, ReducedPoincare, simulate
from derive.orbits import poincare_step as python_poincare_step
from derive.stability import release
from impactgen.runtime import compiled, output
from impactgen.runtime.cbuild import compiler
from tests.paths import TESTS
from verify.reference import sample_impacts

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")
MODELS = TESTS / "models"

#: Field models with closed-form flights (so the generated code has the section maps), one
#: section guard each, and the fewest map steps the two sampled runs must make: a Newton ball,
#: a rough disk with restitution, a point on an incline and in a bowl (40-step runs); a ball in a
#: box (a few floor-to-floor returns, then a wall first); a fixed wedge and two colliding masses,
#: whose single-guard return maps end at the first step (the other guard comes first): the
#: C and Python endings must agree there too.
CORPUS = [
    ("ball_newton", "floor", 80),
    ("disk_rough_newton", "table", 80),
    ("incline_point", "slope", 80),
    ("parabolic_bowl", "bowl", 80),
    ("box_ball", "floor", 1),
    ("wedge_fixed", "right", 0),
    ("galperin", "collide", 0),
]


def _post_impact_start(model: derive.ImpactModel, rp: ReducedPoincare, seed: int) -> np.ndarray:
    """A reduced section state just after an impact on the section's guard."""
    p = np.array(model.parameter_values)
    reset = ResetEvaluator(derive_reset(model, rp.guard), p)
    for q, v, u, ud in sample_impacts(model, rp.guard, 20, seed=seed):
        if np.any(u) or np.any(ud):
            continue
        r = reset(q, v, u, ud)
        if r.qd_plus is None:
            continue
        assert rp.poincare.section is not None
        z = dict(zip([*model.coordinates, *model.velocities], [*q, *r.qd_plus], strict=True))
        return np.array([z[s] for s in rp.poincare.section.state], dtype=float)[rp.keep]
    raise AssertionError(f"no uncontrolled impact state sampled on {model.name}.{rp.guard}")


def _agree(model: derive.ImpactModel, rp: ReducedPoincare, rc: ReducedPoincare, x0: np.ndarray, n: int) -> int:
    """C and Python runs from x0: same length, same ending, same states; returns the steps compared."""
    a, b = simulate(rc, x0, n), simulate(rp, x0, n)
    assert len(a.states) == len(b.states), (model.name, a.status, b.status)
    assert (a.status == "ok") == (b.status == "ok"), (a.status, b.status)
    scale = 1.0 + np.max(np.abs(b.states))
    assert np.max(np.abs(a.states - b.states)) <= 1e-9 * scale
    return len(a.states) - 1


@needs_cc
def test_builtin_disk_on_parabola_compiled_by_default() -> None:
    model = derive.load("disk_on_parabola_vertical")
    rc = compiled.poincare_step(model)
    rp = compiled.poincare_step(model, backend="python")
    assert rc.backend == "c" and rp.backend == "python" and rc.names == rp.names
    x0 = release(model, rp, [0.3, 1.0, 0.0])
    assert _agree(model, rp, rc, x0, 300) == 300
    xc, jc = rc.step(x0)
    xp, jp = rp.step(x0)
    assert np.allclose(xc, xp, rtol=0, atol=1e-12) and np.allclose(jc, jp, rtol=0, atol=1e-10)
    assert rc.value is not None and np.allclose(rc.value(x0), xp, rtol=0, atol=1e-12)


@needs_cc
@pytest.mark.parametrize(("name", "guard", "min_steps"), CORPUS)
def test_corpus_compiled_runs_match_python(name: str, guard: str, min_steps: int) -> None:
    model = derive.load(MODELS / f"{name}.toml")
    rp = python_poincare_step(model, [guard])
    rc = compiled.compiled_section(model, rp)
    assert rc.backend == "c"
    steps = 0
    for seed in (3, 4):
        x0 = _post_impact_start(model, rp, seed)
        steps += _agree(model, rp, rc, x0, 40)
        try:
            xp, jp = rp.step(x0)
        except MapFailure:
            continue
        xc, jc = rc.step(x0)
        assert np.allclose(xc, xp, rtol=1e-11, atol=1e-11)
        assert np.allclose(jc, jp, rtol=1e-9, atol=1e-9)
    assert steps >= min_steps


@needs_cc
def test_poincare_n_abi_partial_run() -> None:
    """_poincare_n writes the rows of the successful steps only and returns the failing step's status,
    the status the one-step map gives there; a run that fails on its first step writes nothing."""
    model = derive.load("wedge_billiard")
    lib = compiled.library(model)
    fn = lib.lib.wedge_billiard_right_poincare_n
    dptr = ctypes.POINTER(ctypes.c_double)
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_size_t, *([dptr] * 6), ctypes.POINTER(ctypes.c_size_t)]
    p = np.array(model.parameter_values)
    rp = python_poincare_step(model, ["right"], drop_cyclic=False)
    k = 50
    # right -> right needs the other edge not to be reached first: most starts fail within a few steps
    found = False
    rng = np.random.default_rng(5)
    for _ in range(200):
        x0 = np.array([rng.uniform(0.2, 2.0), rng.uniform(-1.0, 1.0), rng.uniform(0.5, 3.0)])
        traj = np.full((k, 3), np.nan)
        steps = ctypes.c_size_t(99)
        u = np.zeros(2 * k)
        status = fn(k, *(a.ctypes.data_as(dptr) for a in (x0, np.zeros(2), u, u, p, traj)), ctypes.byref(steps))
        m = int(steps.value)
        py = simulate(rp, x0, k)
        assert len(py.states) - 1 == m
        assert np.all(np.isnan(traj[m:])) and np.all(np.isfinite(traj[:m]))
        if m:
            assert np.allclose(traj[:m], py.states[1:], rtol=1e-10, atol=1e-10)
        if status != 0:
            last = x0 if m == 0 else traj[m - 1]
            assert (
                lib.call("wedge_billiard_right_poincare", last, np.zeros(2), np.zeros(2), np.zeros(2), p).status
                == status
            )
            found = found or m > 0
        if found:
            break
    assert found, "no start that fails after at least one step"


@needs_cc
def test_cache_is_reused_and_keyed_by_model(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("IMPACTGEN_CACHE", str(tmp_path))
    model = derive.load("wedge_billiard")
    lib = compiled.library(model)
    so = lib.directory / "libwedge_billiard.so"
    before = so.stat().st_mtime_ns
    assert compiled.library(model).directory == lib.directory and so.stat().st_mtime_ns == before
    text = (Path(derive.__file__).parent / "models" / "wedge_billiard.toml").read_text()
    other = derive.loads(text.replace("theta = 0.7853981633974483", "theta = 0.9"))
    assert other.hash != model.hash and compiled.cache_dir(other) != lib.directory


@needs_cc
def test_changed_cache_entry_is_refused_not_overwritten(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("IMPACTGEN_CACHE", str(tmp_path))
    model = derive.load("wedge_billiard")
    lib = compiled.library(model)
    (lib.directory / "wedge_billiard.c").write_text("/* someone's edit */\n")
    with pytest.raises(compiled.CompiledUnavailable, match="impactgen did not write, so it is left untouched"):
        compiled.library(model)
    assert (lib.directory / "wedge_billiard.c").read_text() == "/* someone's edit */\n"
    # the default backend falls back to the Python map and says so
    rp = compiled.poincare_step(model)
    assert rp.backend == "python"


def test_no_compiler_falls_back(monkeypatch: pytest.MonkeyPatch) -> None:
    import impactgen.runtime.cbuild

    monkeypatch.setattr(impactgen.runtime.cbuild, "compiler", lambda: None)
    model = derive.load("wedge_billiard")
    assert compiled.poincare_step(model).backend == "python"
    with pytest.raises(compiled.CompiledUnavailable, match="no C compiler"):
        compiled.poincare_step(model, backend="c")
    with pytest.raises(ValueError, match="backend must be one of"):
        compiled.poincare_step(model, backend="fortran")


@needs_cc
@needs_cc
def test_numerical_flight_reduced_section_on_the_compiled_impact_map() -> None:
    """The generated code has no NAME_GUARD_poincare for numerically integrated flights: the reduced
    section is served by the compiled impact map (lift, NAME_impact_jac to the section guard,
    reduce), by default, and agrees with the Python map in value and Jacobian."""
    model = derive.load(MODELS / "impact_pendulum.toml")
    rc = compiled.poincare_step(model)
    rp = compiled.poincare_step(model, backend="python")
    assert rc.backend == "c" and rp.backend == "python" and rc.names == rp.names
    assert rp.names == ["th_dot"]
    x = np.array([-1.3])  # just after the stop, swinging away from it
    xc, jc = rc.step(x)
    xp, jp = rp.step(x)
    assert np.max(np.abs(xc - xp)) <= 1e-9 * (1 + np.max(np.abs(xp)))
    assert np.max(np.abs(jc - jp)) <= 1e-6 * (1 + np.max(np.abs(jp)))


def test_cache_root_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("IMPACTGEN_CACHE", str(tmp_path / "c"))
    assert output.cache_root() == tmp_path / "c"
    monkeypatch.delenv("IMPACTGEN_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert output.cache_root() == tmp_path / "x" / "impactgen"
    assert os.environ.get("XDG_CACHE_HOME") == str(tmp_path / "x")


@needs_cc
def test_full_section_of_a_numerical_model_is_compiled_by_default() -> None:
    """chain2_wall (a double pendulum against a wall): impactgen.runtime.compiled.full_section serves the
    full-state map from NAME_impact_jac, at the Python flight's horizon, and agrees with the
    Python map (SciPy-free here: the Python flight is impactgen's own DOP853 in NumPy)."""
    from derive.return_maps import FullSection

    model = derive.load(MODELS / "chain2_wall.toml")
    section = compiled.full_section(model)
    python = FullSection(model, None)
    assert section.compiled and not python.compiled
    assert not compiled.full_section(model, backend="python").compiled
    lib = compiled.library(model)
    p = np.array(model.parameter_values)
    compared = 0
    for q, v, u, ud in sample_impacts(model, "wall", 10, seed=2, moving=False):
        r = lib.call("chain2_wall_wall_reset", q, v, u, ud, p)
        if r.status != 0:
            continue
        x = np.concatenate([q, r.outputs["qd_plus"]])
        try:
            xp, jp = python.step(x)
        except MapFailure:
            continue
        xc, jc = section.step(x)
        assert np.max(np.abs(xc - xp)) <= 1e-9 * (1 + np.max(np.abs(xp)))
        assert np.max(np.abs(jc - jp)) <= 1e-6 * max(1.0, np.max(np.abs(jp)))
        compared += 1
        if compared == 2:
            break
    assert compared == 2
    with pytest.raises(compiled.CompiledUnavailable, match="no full-state impact map"):
        compiled.full_section(derive.load("wedge_billiard"), backend="c")


@needs_cc
def test_a_busy_cache_entry_is_waited_for(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Another process writing the same cache entry (its lock held): library() waits, then builds."""
    import threading
    import time

    from impactgen.runtime.output import locked

    monkeypatch.setenv("IMPACTGEN_CACHE", str(tmp_path))
    model = derive.load("wedge_billiard")
    out = compiled.cache_dir(model)
    out.parent.mkdir(parents=True, exist_ok=True)
    result: dict[str, object] = {}
    with locked(out):
        worker = threading.Thread(target=lambda: result.setdefault("lib", compiled.library(model)))
        worker.start()
        time.sleep(1.0)
        assert worker.is_alive()  # waiting, not failing
    worker.join(300)
    assert not worker.is_alive() and getattr(result["lib"], "directory", None) == out

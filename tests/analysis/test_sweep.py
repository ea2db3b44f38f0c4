"""The sweep engine: chunked, resumable, scheduling-independent results (impactgen.analysis.sweep)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from impactgen.analysis.sweep import Sweep, SweepError, SweepTaskError, example_task, load_sweep, point_seed, run_sweep
from impactgen.runtime.output import OutputError, foreign_files
from tests.paths import ROOT

COUNTER = "IMPACTGEN_TEST_SWEEP_COUNTER"
DELAY = "IMPACTGEN_TEST_SWEEP_DELAY"


def counted_task(point: dict[str, Any], seed: int) -> dict[str, Any]:
    """example_task, recording each call (point index) in the file $COUNTER, slowed by $DELAY seconds."""
    if os.environ.get(DELAY):
        time.sleep(float(os.environ[DELAY]))
    if os.environ.get(COUNTER):
        with open(os.environ[COUNTER], "a") as f:
            f.write(f"{point['i']}\n")
    return example_task(point, seed)


def failing_task(point: dict[str, Any], seed: int) -> dict[str, Any]:
    if point["i"] == 37:
        raise ValueError("no root for this point\nsecond line")
    return example_task(point, seed)


def points(n: int = 200) -> list[dict[str, Any]]:
    return [{"i": i, "a": 0.5 + 0.01 * i, "samples": 50} for i in range(n)]


def sweep(**kw: Any) -> Sweep:
    args: dict[str, Any] = {"task": counted_task, "points": points(), "chunk_size": 10, "seed": 7}
    args.update(kw)
    return Sweep(**args)


def calls(counter: Path) -> list[int]:
    return [int(x) for x in counter.read_text().split()] if counter.exists() else []


def chunk_files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "chunks").glob("chunk-*.json"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[dict[str, Any]], Path]:
    out = tmp_path_factory.mktemp("ref") / "sweep"
    return run_sweep(sweep(), out), out


def test_results_in_order_seeded_and_owned(reference: tuple[list[dict[str, Any]], Path]) -> None:
    results, out = reference
    assert len(results) == 200
    assert results[5] == json.loads(json.dumps(example_task(points()[5], point_seed(7, 5))))
    assert abs(results[0]["root"] ** 3 + 0.5 * results[0]["root"] - 1) < 1e-12
    assert len(chunk_files(out)) == 20
    assert foreign_files(out) == []  # impactgen.runtime.output recognises the directory as its own
    desc, loaded = load_sweep(out)
    assert desc["task"] == "tests.analysis.test_sweep:counted_task" and desc["seed"] == 7 and desc["chunk_size"] == 10
    assert loaded == results


def test_processes_give_identical_results(tmp_path: Path, reference: tuple[list[dict[str, Any]], Path]) -> None:
    seen: list[tuple[int, int]] = []
    got = run_sweep(sweep(), tmp_path / "p", executor="processes", workers=2, progress=lambda d, t: seen.append((d, t)))
    assert got == reference[0]
    assert chunk_files(tmp_path / "p") == chunk_files(reference[1])
    assert seen[0] == (0, 200) and seen[-1] == (200, 200) and len(seen) == 21
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_seed_changes_results(tmp_path: Path, reference: tuple[list[dict[str, Any]], Path]) -> None:
    got = run_sweep(sweep(seed=8, points=points(20)), tmp_path / "s")
    assert [r["mc"] for r in got] != [r["mc"] for r in reference[0][:20]]
    assert [r["root"] for r in got] == [r["root"] for r in reference[0][:20]]


def test_killed_then_resumed(tmp_path: Path, reference: tuple[list[dict[str, Any]], Path]) -> None:
    out = tmp_path / "k"
    counter = tmp_path / "calls-killed"
    code = (
        "from impactgen.analysis.sweep import Sweep, run_sweep\n"
        "from tests.analysis.test_sweep import sweep\n"
        f"run_sweep(sweep(), {str(out)!r})\n"
    )
    env = {**os.environ, COUNTER: str(counter), DELAY: "0.01"}
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=env)
    try:
        deadline = time.monotonic() + 20
        while len(list((out / "chunks").glob("chunk-*.json")) if (out / "chunks").is_dir() else []) < 4:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
    kept = {p: (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "chunks").glob("chunk-*.json")}
    assert 4 <= len(kept) < 20
    assert foreign_files(out) == []  # a kill leaves impactgen's own directory

    with pytest.raises(SweepError, match="holds a previous sweep"):
        run_sweep(sweep(), out)  # without resume: refused, nothing changed

    recount = tmp_path / "calls-resumed"
    os.environ[COUNTER] = str(recount)
    try:
        got = run_sweep(sweep(), out, resume=True)
    finally:
        del os.environ[COUNTER]
    assert got == reference[0]
    assert chunk_files(out) == chunk_files(reference[1])
    for p, (ino, mtime, data) in kept.items():  # finished chunks untouched
        assert (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) == (ino, mtime, data)
    done = {i for p in kept for i in json.loads(p.read_bytes())["indices"]}
    assert sorted(calls(recount)) == sorted(set(range(200)) - done)  # each missing point once, no other

    again = tmp_path / "calls-again"
    os.environ[COUNTER] = str(again)
    try:
        assert run_sweep(sweep(), out, resume=True) == reference[0]
    finally:
        del os.environ[COUNTER]
    assert calls(again) == []


def test_mismatching_sweep_refused(tmp_path: Path) -> None:
    out = tmp_path / "m"
    run_sweep(sweep(points=points(30)), out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    with pytest.raises(SweepError, match=r"different sweep \(seed: 7 there, 8 here\)"):
        run_sweep(sweep(points=points(30), seed=8), out, resume=True)
    with pytest.raises(SweepError, match="points_sha256"):
        run_sweep(sweep(points=points(31)), out, resume=True)
    with pytest.raises(
        SweepError, match="task: 'tests.analysis.test_sweep:counted_task' there, 'tests.analysis.test_sweep:failing_task'"
    ):
        run_sweep(sweep(points=points(30), task=failing_task), out, resume=True)
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_foreign_files_refused(tmp_path: Path) -> None:
    out = tmp_path / "f"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"notes.txt \(no impactgen manifest.json lists it\)"):
        run_sweep(sweep(points=points(5)), out)
    with pytest.raises(OutputError, match="notes.txt"):
        run_sweep(sweep(points=points(5)), out, resume=True)
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    good = tmp_path / "g"
    run_sweep(sweep(points=points(25)), good)
    (good / "chunks" / "extra.json").write_text("{}")
    with pytest.raises(OutputError, match=r"chunks/extra.json \(not written by impactgen\)"):
        run_sweep(sweep(points=points(25)), good, resume=True)


def test_corrupt_chunk_and_leftover_tmp_recomputed(tmp_path: Path) -> None:
    out = tmp_path / "c"
    ref = run_sweep(sweep(points=points(40)), out)
    chunk1 = out / "chunks" / "chunk-000001.json"
    good = chunk1.read_bytes()
    chunk1.write_bytes(good[: len(good) // 2])  # truncated
    (out / "chunks" / "chunk-000003.json").unlink()
    leftover = out / ".chunk-000003.json.impactgen-tmp-12345-0badcafe"
    leftover.write_bytes(b'{"format": 1, "sw')  # a killed write's temporary
    counter = tmp_path / "calls"
    os.environ[COUNTER] = str(counter)
    try:
        assert run_sweep(sweep(points=points(40)), out, resume=True) == ref
    finally:
        del os.environ[COUNTER]
    assert sorted(calls(counter)) == [*range(10, 20), *range(30, 40)]
    assert chunk1.read_bytes() == good
    assert not leftover.exists()
    assert foreign_files(out) == []


def test_edited_chunk_refused(tmp_path: Path) -> None:
    out = tmp_path / "e"
    run_sweep(sweep(points=points(20)), out)
    chunk = out / "chunks" / "chunk-000000.json"
    data = json.loads(chunk.read_bytes())
    data["results"][0]["root"] = 0.0
    chunk.write_text(json.dumps(data))  # still a valid chunk, but not what impactgen wrote
    with pytest.raises(OutputError, match=r"chunk-000000.json \(changed since impactgen wrote it\)"):
        run_sweep(sweep(points=points(20)), out, resume=True)
    assert json.loads(chunk.read_bytes()) == data


@pytest.mark.parametrize("executor", ["inprocess", "processes"])
def test_failing_task_names_point_and_keeps_chunks(tmp_path: Path, executor: str) -> None:
    out = tmp_path / executor
    s = sweep(task=failing_task, points=points(60))
    with pytest.raises(SweepTaskError, match=r"failed at point 37: ValueError: no root for this point \(") as info:
        run_sweep(s, out, executor=executor, workers=2)
    assert info.value.index == 37
    assert "second line" not in str(info.value)
    names = set(chunk_files(out))
    assert "chunk-000003.json" not in names
    if executor == "inprocess":
        assert names == {f"chunk-00000{c}.json" for c in range(3)}
    assert foreign_files(out) == []
    saved = chunk_files(out)
    with pytest.raises(SweepTaskError, match="point 37"):  # resume continues, and fails at the same point
        run_sweep(s, out, resume=True)
    after = chunk_files(out)
    assert saved.items() <= after.items() and "chunk-000003.json" not in after
    assert {f"chunk-00000{c}.json" for c in range(3)} <= set(after)


def test_bad_sweeps() -> None:
    with pytest.raises(SweepError, match="module-level"):
        Sweep(task=lambda p, s: {}, points=[])
    with pytest.raises(SweepError, match="point 1 is not JSON-serialisable"):
        Sweep(task=example_task, points=[{"a": 1}, {"a": object()}])
    with pytest.raises(SweepError, match="chunk_size"):
        Sweep(task=example_task, points=[], chunk_size=0)


@pytest.mark.filterwarnings("ignore:Mean of empty slice", "ignore:invalid value encountered")
def test_nan_result_is_a_point_error(tmp_path: Path) -> None:
    with pytest.raises(SweepTaskError, match="point 0: ValueError: Out of range float"):
        run_sweep(Sweep(task=example_task, points=[{"a": 1.0, "samples": 0}]), tmp_path / "n")


def test_empty_sweep(tmp_path: Path) -> None:
    assert run_sweep(Sweep(task=example_task, points=[]), tmp_path / "z") == []

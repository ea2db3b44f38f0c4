"""The sweep engine on Dask, its progress bar and its command-line options (impactgen.analysis.sweep).

One ``distributed.LocalCluster`` of two worker processes on 127.0.0.1 serves the module
(reached by its ``tcp://`` address, as a remote cluster would be); one test starts and
stops a cluster of its own through ``DaskExecutor(local_workers=2)``.  The workers read
the control file named by ``$IMPACTGEN_TEST_DASK_CTL`` (set before they start) on every
point, so a test can slow the task down or record its calls in the workers too.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import distributed
import psutil  # type: ignore[import-untyped]  # (a dependency of distributed)
import pytest

from impactgen.analysis.sweep import (
    DASK_MISSING,
    DaskExecutor,
    InProcessExecutor,
    ProcessExecutor,
    Sweep,
    SweepError,
    SweepTaskError,
    example_task,
    executor_from_args,
    make_executor,
    run_sweep,
)
from impactgen.cli.common import add_sweep_arguments
from impactgen.runtime.output import foreign_files
from tests.paths import ROOT

CTL = "IMPACTGEN_TEST_DASK_CTL"


def ctl_task(point: dict[str, Any], seed: int) -> dict[str, Any]:
    """example_task; records the point's index in ``calls`` and sleeps ``delay`` s as the control file says."""
    path = os.environ.get(CTL)
    if path and os.path.exists(path):
        ctl = json.loads(Path(path).read_text())
        if ctl.get("calls"):
            with open(ctl["calls"], "a") as f:
                f.write(f"{point['i']}\n")
        if ctl.get("delay"):
            time.sleep(ctl["delay"])
    if point.get("fail"):
        raise ValueError(f"no root at a={point['a']}\nsecond line")
    return example_task(point, seed)


def points(n: int = 120) -> list[dict[str, Any]]:
    return [{"i": i, "a": 0.5 + 0.01 * i, "samples": 40} for i in range(n)]


def sweep(n: int = 120) -> Sweep:
    return Sweep(task=ctl_task, points=points(n), chunk_size=5, seed=11)


def chunk_files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "chunks").glob("chunk-*.json"))}


def calls(path: Path) -> list[int]:
    return sorted(int(x) for x in path.read_text().split()) if path.exists() else []


def _scheduler_tasks(dask_scheduler: Any) -> int:
    return len(dask_scheduler.tasks)


@pytest.fixture(scope="module")
def control(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """``control(delay=..., calls=...)`` sets what ctl_task does, here and in the workers."""
    path = tmp_path_factory.mktemp("ctl") / "ctl.json"
    old = os.environ.get(CTL)
    os.environ[CTL] = str(path)

    def set_control(delay: float = 0.0, calls: Path | None = None) -> None:
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"delay": delay, "calls": str(calls) if calls else None}))
        os.replace(tmp, path)  # a worker reading it never sees half a file

    set_control()
    yield set_control
    if old is None:
        del os.environ[CTL]
    else:
        os.environ[CTL] = old


@pytest.fixture(scope="module")
def cluster(control: Any) -> Iterator[Any]:
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as c:
        yield c


@pytest.fixture(scope="module")
def client(cluster: Any) -> Iterator[Any]:
    with distributed.Client(cluster, set_as_default=False) as c:
        yield c


@pytest.fixture(scope="module")
def dask_ex(cluster: Any) -> Iterator[DaskExecutor]:
    """One connection to the module's cluster by its tcp:// address, shared by the tests."""
    with DaskExecutor(scheduler=cluster.scheduler_address) as ex:
        yield ex


def wait_idle(client: Any) -> None:
    """Until the scheduler holds no task: a sweep leaves nothing running."""
    deadline = time.monotonic() + 10
    while (n := client.run_on_scheduler(_scheduler_tasks)) != 0:
        assert time.monotonic() < deadline, f"{n} tasks still on the scheduler"
        time.sleep(0.05)


def wait_quiet(path: Path, quiet: float = 0.5) -> None:
    """Until ``path`` has not grown for ``quiet`` s (no point started on a worker meanwhile)."""
    deadline = time.monotonic() + 15
    size, since = -1, time.monotonic()
    while time.monotonic() - since < quiet:
        assert time.monotonic() < deadline
        now = path.stat().st_size if path.exists() else 0
        if now != size:
            size, since = now, time.monotonic()
        time.sleep(0.05)


def test_example_task_on_an_owned_local_cluster(tmp_path: Path) -> None:
    grid = [{"a": a, "samples": n} for a in (0.25, 0.5, 1.0, 2.0, 4.0) for n in (10, 100, 1000)]
    s = Sweep(task=example_task, points=grid, chunk_size=2, seed=5)
    ref = run_sweep(s, tmp_path / "inprocess")
    before = {p.pid for p in psutil.Process().children(recursive=True)}
    ex = make_executor("dask", workers=2)
    assert isinstance(ex, DaskExecutor) and ex.local_workers == 2 and ex.scheduler is None
    assert run_sweep(s, tmp_path / "dask", executor=ex, progress=False) == ref
    assert chunk_files(tmp_path / "dask") == chunk_files(tmp_path / "inprocess")
    assert foreign_files(tmp_path / "dask") == []
    assert ex.client is None and ex.cluster is None  # closed after the run
    deadline = time.monotonic() + 10
    while left := [
        p
        for p in psutil.Process().children(recursive=True)
        if p.pid not in before and p.is_running() and "resource_tracker" not in " ".join(p.cmdline())
    ]:
        assert time.monotonic() < deadline, f"worker processes left running: {left}"
        time.sleep(0.1)


def test_shared_cluster_gives_identical_results(tmp_path: Path, dask_ex: DaskExecutor, client: Any) -> None:
    ref = run_sweep(sweep(), tmp_path / "inprocess")
    assert run_sweep(sweep(), tmp_path / "dask", executor=dask_ex) == ref
    assert chunk_files(tmp_path / "dask") == chunk_files(tmp_path / "inprocess")
    assert dask_ex.client is not None  # the entered executor stays connected between sweeps
    wait_idle(client)


def test_killed_through_dask_then_resumed(
    tmp_path: Path, control: Any, cluster: Any, dask_ex: DaskExecutor, client: Any
) -> None:
    ref_out = tmp_path / "ref"
    ref = run_sweep(sweep(), ref_out)
    out = tmp_path / "k"
    killed_calls = tmp_path / "calls-killed"
    control(delay=0.04, calls=killed_calls)
    code = (
        "from impactgen.analysis.sweep import DaskExecutor, run_sweep\n"
        "from tests.analysis.test_sweep_dask import sweep\n"
        f"run_sweep(sweep(), {str(out)!r}, executor=DaskExecutor(scheduler={cluster.scheduler_address!r}))\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while len(list((out / "chunks").glob("chunk-*.json")) if (out / "chunks").is_dir() else []) < 4:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.01)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    wait_quiet(killed_calls)  # the dead client's chunks running on the workers have stopped
    control()
    kept = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "chunks").glob("*.json")}
    assert 4 <= len(kept) < sweep().n_chunks
    assert foreign_files(out) == []
    done = {i for data in chunk_files(out).values() for i in json.loads(data)["indices"]}
    missing = sorted(set(range(120)) - done)

    # In process, on a copy of the killed directory.
    copy = tmp_path / "k-copy"
    shutil.copytree(out, copy)
    kept_copy = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in (copy / "chunks").glob("*.json")}
    inproc_calls = tmp_path / "calls-inprocess"
    control(calls=inproc_calls)
    assert run_sweep(sweep(), copy, resume=True) == ref
    assert calls(inproc_calls) == missing  # each missing point once, no other
    assert chunk_files(copy) == chunk_files(ref_out)
    for name, (mtime, data) in kept_copy.items():
        assert ((copy / "chunks" / name).stat().st_mtime_ns, (copy / "chunks" / name).read_bytes()) == (mtime, data)

    # Through Dask, in the killed directory itself.
    dask_calls = tmp_path / "calls-dask"
    control(calls=dask_calls)
    try:
        assert run_sweep(sweep(), out, resume=True, executor=dask_ex) == ref
    finally:
        control()
    assert calls(dask_calls) == missing
    assert chunk_files(out) == chunk_files(ref_out)
    for name, (ino, mtime, data) in kept.items():
        p = out / "chunks" / name
        assert (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) == (ino, mtime, data)
    assert foreign_files(out) == []
    wait_idle(client)


def test_unreachable_scheduler_is_a_prompt_sweep_error(tmp_path: Path) -> None:
    start = time.monotonic()
    ex = DaskExecutor(scheduler="tcp://127.0.0.1:1", connect_timeout=1)
    with pytest.raises(SweepError, match=r"cannot connect to the Dask scheduler at tcp://127\.0\.0\.1:1: ") as info:
        run_sweep(sweep(10), tmp_path / "u", executor=ex)
    assert time.monotonic() - start < 8
    assert "\n" not in str(info.value)
    assert not (tmp_path / "u").exists()  # nothing written before the executor is up
    for bad, needle in [
        ("127.0.0.1:8786", "not a Dask scheduler address"),
        ("http://127.0.0.1:8786", "not a Dask scheduler address"),
        ("tcp://127.0.0.1", "not a Dask scheduler address"),
        ("tcp://127.0.0.1:70000", "between 1 and 65535"),
    ]:
        with pytest.raises(SweepError, match=needle):
            DaskExecutor(scheduler=bad)
    with pytest.raises(SweepError, match="not both"):
        DaskExecutor(scheduler="tcp://127.0.0.1:8786", local_workers=2)
    with pytest.raises(SweepError, match="local_workers must be a positive integer"):
        DaskExecutor(local_workers=0)
    with pytest.raises(SweepError, match="needs the 'dask' executor"):
        make_executor("processes", scheduler="tcp://127.0.0.1:8786")


def test_task_error_through_dask(tmp_path: Path, dask_ex: DaskExecutor, client: Any) -> None:
    pts = points(40)
    pts[17]["fail"] = True
    s = Sweep(task=ctl_task, points=pts, chunk_size=5, seed=11)
    out = tmp_path / "f"
    with pytest.raises(SweepTaskError, match=r"failed at point 17: ValueError: no root at a=0\.67 \(") as info:
        run_sweep(s, out, executor=dask_ex)
    assert info.value.index == 17
    assert "second line" not in str(info.value)
    assert "chunk-000003.json" not in chunk_files(out)
    assert foreign_files(out) == []
    wait_idle(client)  # the other chunks were cancelled or finished: nothing of the sweep runs on
    with pytest.raises(SweepTaskError, match="point 17"):
        run_sweep(s, out, resume=True, executor=dask_ex)
    wait_idle(client)


def test_interrupt_cancels_the_rest(tmp_path: Path, control: Any, dask_ex: DaskExecutor, client: Any) -> None:
    def interrupt(done: int, total: int) -> None:
        if done >= 10:
            raise KeyboardInterrupt

    control(delay=0.02)
    try:
        with pytest.raises(KeyboardInterrupt):
            run_sweep(sweep(40), tmp_path / "i", executor=dask_ex, progress=interrupt)
    finally:
        control()
    assert 2 <= len(chunk_files(tmp_path / "i")) < 8
    wait_idle(client)  # the chunks not finished were cancelled
    assert run_sweep(sweep(40), tmp_path / "i", executor=dask_ex, resume=True) == run_sweep(sweep(40), tmp_path / "r")


def test_task_the_workers_cannot_import(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, dask_ex: DaskExecutor) -> None:
    (tmp_path / "only_on_the_client.py").write_text(
        "from impactgen.analysis.sweep import example_task\n\ndef task(point, seed):\n    return example_task(point, seed)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    from only_on_the_client import task  # type: ignore[import-not-found]

    s = Sweep(task=task, points=points(10), chunk_size=5)
    with pytest.raises(
        SweepError,
        match=r"workers cannot load the job \(ModuleNotFoundError: No module named .only_on_the_client.\).*0 of 2 chunks are saved",
    ):
        run_sweep(s, tmp_path / "m", executor=dask_ex)


def test_dask_is_imported_lazily(monkeypatch: pytest.MonkeyPatch) -> None:
    code = (
        "import sys\n"
        "import impactgen.analysis.sweep\n"
        "assert not {'dask', 'distributed', 'tqdm'} & set(sys.modules), sorted(sys.modules)\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if not installed
    for make in (lambda: DaskExecutor(local_workers=1), lambda: make_executor("dask")):
        with pytest.raises(SweepError, match=re.escape(DASK_MISSING)):
            make()


# ------------------------------------------------------------------ the command-line helpers


def parser() -> argparse.ArgumentParser:
    return add_sweep_arguments(argparse.ArgumentParser(prog="impactgen reproduce"))


def test_cli_defaults_and_choices() -> None:
    args = parser().parse_args([])
    assert (args.workers, args.executor, args.scheduler, args.dask_local) == (os.cpu_count(), None, None, None)
    assert (args.resume, args.progress) == (False, None)
    ex = executor_from_args(args)
    assert isinstance(ex, ProcessExecutor) and ex.workers == os.cpu_count()
    args = parser().parse_args(["--resume", "--no-progress", "--workers", "3", "--executor", "inprocess"])
    assert (args.resume, args.progress, args.workers) == (True, False, 3)
    assert isinstance(executor_from_args(args), InProcessExecutor)
    ex = executor_from_args(parser().parse_args(["--scheduler", "tcp://127.0.0.1:8786"]))
    assert isinstance(ex, DaskExecutor) and ex.scheduler == "tcp://127.0.0.1:8786" and ex.client is None
    ex = executor_from_args(parser().parse_args(["--dask-local", "3", "--workers", "7"]))
    assert isinstance(ex, DaskExecutor) and ex.local_workers == 3 and ex.scheduler is None
    ex = executor_from_args(parser().parse_args(["--executor", "dask", "--workers", "2"]))
    assert isinstance(ex, DaskExecutor) and ex.local_workers == 2
    ex = executor_from_args(parser().parse_args(["--executor", "dask", "--scheduler", "tls://[::1]:8786"]))
    assert isinstance(ex, DaskExecutor) and ex.scheduler == "tls://[::1]:8786"


CLI_BAD = [
    (["--workers", "0"], "argument --workers: 0 must be at least 1"),
    (["--workers", "two"], "argument --workers: 'two' is not an integer"),
    (["--dask-local", "0"], "argument --dask-local: 0 must be at least 1"),
    (["--executor", "threads"], "argument --executor: invalid choice: 'threads'"),
    (["--scheduler", "127.0.0.1:8786"], "'127.0.0.1:8786' is not a Dask scheduler address (expected tcp://HOST:PORT"),
    (["--scheduler", "tcp://host:99999"], "the port must be between 1 and 65535"),
    (["--scheduler", "tcp://a:1", "--dask-local", "2"], "argument --dask-local: not allowed with argument --scheduler"),
]


@pytest.mark.parametrize(("argv", "needle"), CLI_BAD, ids=[" ".join(a) for a, _ in CLI_BAD])
def test_cli_bad_values_exit_2_with_one_error_line(
    capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    with pytest.raises(SystemExit) as info:
        parser().parse_args(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1 and err.splitlines()[-1] == errors[0], err
    assert errors[0].startswith("impactgen reproduce: error: ") and needle in errors[0], err
    assert "Traceback" not in err


def test_cli_contradicting_executor(capsys: pytest.CaptureFixture[str]) -> None:
    p = parser()
    args = p.parse_args(["--executor", "processes", "--scheduler", "tcp://127.0.0.1:8786"])
    with pytest.raises(SweepError, match="--scheduler runs on Dask; it contradicts --executor processes"):
        executor_from_args(args)
    with pytest.raises(SystemExit) as info:
        executor_from_args(args, p)
    assert info.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == (
        "impactgen reproduce: error: --scheduler runs on Dask; it contradicts --executor processes"
    )
    args = p.parse_args(["--executor", "inprocess", "--dask-local", "2"])
    with pytest.raises(SweepError, match="--dask-local runs on Dask; it contradicts --executor inprocess"):
        executor_from_args(args)


# ------------------------------------------------------------------ the progress bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    s = sweep(20)
    run_sweep(s, tmp_path / "forced", progress=True)
    err = capsys.readouterr().err
    assert "sweep:" in err and "20/20" in err and "point/s" in err and "100%" in err

    run_sweep(s, tmp_path / "off", progress=False)
    run_sweep(s, tmp_path / "auto-not-a-terminal")  # stderr is pytest's capture: no terminal
    assert capsys.readouterr().err == ""

    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    run_sweep(s, tmp_path / "auto-terminal")
    monkeypatch.undo()
    assert "20/20" in terminal.getvalue()

    out = tmp_path / "resumed"
    run_sweep(s, out)
    (out / "chunks" / "chunk-000002.json").unlink()
    assert run_sweep(s, out, resume=True, progress=True) == run_sweep(s, tmp_path / "forced", resume=True)
    err = capsys.readouterr().err
    first = next(part for part in err.split("\r") if part.strip())
    assert "15/20" in first  # starts at the points already done
    assert "20/20" in err

    seen: list[tuple[int, int]] = []
    run_sweep(s, tmp_path / "callback", progress=lambda d, t: seen.append((d, t)))
    assert seen[0] == (0, 20) and seen[-1] == (20, 20)
    assert capsys.readouterr().err == ""  # a callback replaces the bar


"""``impactgen reproduce paper1-fig3`` (verify.reproduce): the coarse map through the command line
in-process, on a Dask LocalCluster (byte-identical table), killed and resumed, bad command lines, the
CSV round trip, and the committed reproduction (:func:`test_committed_reproduction_is_current`, run
alone with ``pytest tests/verify/test_reproduce.py -k committed``): every solution re-simulated by the
independent closed-form simulator, the counts, and the committed figures drawn from the table.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from impactgen.analysis.sweep import SweepError, run_sweep
from impactgen.cli import main
from impactgen.runtime.output import foreign_files
from tests.paths import ROOT
from verify.paper1 import controllability as ctl
from verify.paper1 import disk_sim
from verify.paper1.controllability import read_fig3_csv
from verify.reproduce import fig3_csv, fig3_sweep, figure_files

HEADER = "theta_f,T,bounces,E," + ",".join(f"u_{k},v_{k}" for k in range(1, 6)) + ",start,E_check"
FIGURES = {"paper1_fig3.svg", "paper1_fig3.png", "paper1_fig4.svg", "paper1_fig4.png", "pi_region.svg", "pi_region.png"}


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """main(argv) in-process: (exit status, stdout, stderr); argparse's SystemExit counts as a status."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def coarse_argv(out: Path, work: Path, *extra: str) -> list[str]:
    return ["reproduce", "paper1-fig3", "--coarse", "--out", str(out), "--work", str(work), "--no-progress", *extra]


def without_timing(path: Path) -> dict[str, Any]:
    body = json.loads(path.read_bytes())
    del body["timing"]
    return body


def check_reproduction(repro: Path, figs: Path, coarse: bool) -> None:
    """The checks shared by the coarse run and the committed reproduction (see the module docstring)."""
    csv_path, json_path = repro / "paper1_fig3.csv", repro / "paper1_fig3.json"
    assert csv_path.read_text().splitlines()[0] == HEADER
    rows = read_fig3_csv(csv_path)
    meta = json.loads(json_path.read_bytes())
    want_points = ctl.grid_points(coarse)
    assert len(rows) == (160 if coarse else 4000) == len(want_points)
    assert [(r["theta_f"], r["T"]) for r in rows] == [(p["theta_f"], p["T"]) for p in want_points]
    final_state, form = meta["final_state"], meta["error_form"]
    assert meta["reading"] == f"{final_state}-{form}"
    params = disk_sim.DiskParams(**meta["parameters"])
    bad = []
    for r in rows:
        n = r["bounces"]
        assert -1 <= n <= 5
        if n < 0:
            assert r["controls"] == [] and r["start"] is None and r["E_check"] is None, r
            continue
        assert len(r["controls"]) == 2 * n, r
        assert (r["start"] is None) == (n == 0), r
        sim = disk_sim.simulate(np.array(r["controls"]), r["theta_f"], r["T"], final_state, params)
        e = sim.E(form)
        if not (sim.accepted_physics and e < 1e-2):
            bad.append((r, sim.reason, e))
            continue
        assert e == pytest.approx(r["E"], rel=1e-6, abs=1e-10), r
        assert r["E_check"] is not None and r["E_check"] == pytest.approx(e, rel=1e-5, abs=1e-9), r
    assert not bad, f"{len(bad)} reported solutions not confirmed by disk_sim.simulate, e.g. {bad[:3]}"
    counts = Counter(str(r["bounces"]) for r in rows)
    assert meta["counts"] == dict(counts)
    solved = sum(1 for r in rows if r["bounces"] >= 0)
    assert meta["check"]["solutions"] == solved
    # the figures directory is exactly what the table draws
    committed = {p.name: p.read_bytes() for p in figs.iterdir() if p.is_file()}
    assert FIGURES <= set(committed)
    drawn = figure_files(repro)
    stale = sorted(name for name in set(drawn) | set(committed) if drawn.get(name) != committed.get(name))
    assert not stale, f"{figs} is not what figure_files({repro}) draws: {stale}"


# ----------------------------------------------------------------------- the coarse run


@pytest.fixture(scope="module")
def coarse(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str, str]:
    """The coarse reproduction through the CLI, in-process: (output directory, status, stdout, stderr)."""
    tmp = tmp_path_factory.mktemp("coarse")
    rc, out, err = run_cli(coarse_argv(tmp / "out", tmp / "work", "--executor", "inprocess"))
    return tmp / "out", rc, out, err


def test_coarse_reproduction_through_cli(coarse: tuple[Path, int, str, str]) -> None:
    out, rc, stdout, stderr = coarse
    assert rc == 0, stderr
    assert stderr == ""
    assert "paper1-fig3: 160 points" in stdout
    repro, figs = out / "reproductions", out / "figures"
    assert {p.name for p in repro.iterdir()} == {"paper1_fig3.csv", "paper1_fig3.json", "manifest.json"}
    assert {p.name for p in figs.iterdir()} == FIGURES | {"manifest.json"}
    assert foreign_files(repro) == [] and foreign_files(figs) == []
    lines = (repro / "paper1_fig3.csv").read_text().splitlines()
    assert lines[0] == HEADER and len(lines) == 161
    for line in lines[1:]:
        cells = line.split(",")
        assert len(cells) == 16
        n = int(cells[2])
        ctrl = cells[4:14]
        if n < 0:
            assert ctrl == [""] * 10 and cells[14] == "" and cells[15] == "", line
        else:
            assert all(c != "" for c in ctrl[: 2 * n]) and ctrl[2 * n :] == [""] * (10 - 2 * n), line
    meta = json.loads((repro / "paper1_fig3.json").read_bytes())
    assert meta["final_state"] == "apex" and meta["error_form"] == "quartic"
    assert isinstance(meta["seed"], int)
    assert {"name", "options", "max_bounces", "error_tol"} <= set(meta["solver"])
    assert meta["timing"]["points"] == 160 and meta["timing"]["wall_seconds"] > 0
    check = meta["check"]
    assert check["confirmed"] == check["solutions"] == check["checked"] > 0
    assert check["max_E_check"] < 1e-2
    assert meta["grid"]["coarse"] is True
    check_reproduction(repro, figs, coarse=True)


def test_dask_local_cluster_gives_identical_table(tmp_path: Path, coarse: tuple[Path, int, str, str]) -> None:
    ref = coarse[0] / "reproductions"
    rc, _, err = run_cli(coarse_argv(tmp_path / "out", tmp_path / "work", "--dask-local", "2"))
    assert rc == 0, err
    got = tmp_path / "out" / "reproductions"
    assert (got / "paper1_fig3.csv").read_bytes() == (ref / "paper1_fig3.csv").read_bytes()
    assert without_timing(got / "paper1_fig3.json") == without_timing(ref / "paper1_fig3.json")
    assert json.loads((got / "paper1_fig3.json").read_bytes())["timing"]["executor"] == "DaskExecutor"
    for name in FIGURES:
        assert (tmp_path / "out" / "figures" / name).read_bytes() == (coarse[0] / "figures" / name).read_bytes()


def chunk_files(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "chunks").glob("chunk-*.json"))}


def test_killed_then_resumed(tmp_path: Path, coarse: tuple[Path, int, str, str]) -> None:
    sweep = dataclasses.replace(fig3_sweep(True, "apex-quartic"), chunk_size=20)
    assert sweep.n_chunks == 8
    out = tmp_path / "killed"
    code = (
        "import dataclasses\n"
        "from verify.reproduce import fig3_sweep\n"
        "from impactgen.analysis.sweep import run_sweep\n"
        "sweep = dataclasses.replace(fig3_sweep(True, 'apex-quartic'), chunk_size=20)\n"
        f"run_sweep(sweep, {str(out)!r})\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while len(list((out / "chunks").glob("chunk-*.json")) if (out / "chunks").is_dir() else []) < 2:
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    kept = {p: (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) for p in (out / "chunks").glob("chunk-*.json")}
    assert 2 <= len(kept) < 8, sorted(p.name for p in kept)
    assert foreign_files(out) == []
    with pytest.raises(SweepError, match="holds a previous sweep"):
        run_sweep(sweep, out)  # without resume: refused

    got = run_sweep(sweep, out, resume=True)
    ref_dir = tmp_path / "uninterrupted"
    ref = run_sweep(sweep, ref_dir)
    assert got == ref
    assert chunk_files(out) == chunk_files(ref_dir)
    for p, (ino, mtime, data) in kept.items():  # the chunks finished before the kill are untouched
        assert (p.stat().st_ino, p.stat().st_mtime_ns, p.read_bytes()) == (ino, mtime, data), p.name
    # and the chunking does not change the answers: the CLI's run had one chunk of 160 points
    # (the sweep visits the grid angle by angle; the table is in grid order, by each point's index)
    in_grid_order = [r for _, r in sorted(zip((p["index"] for p in sweep.points), got, strict=True))]
    assert fig3_csv(in_grid_order) == (coarse[0] / "reproductions" / "paper1_fig3.csv").read_bytes()


# ----------------------------------------------------------------------- bad command lines

BAD = [
    (["reproduce", "paper2-fig9"], "invalid choice: 'paper2-fig9'"),
    (["reproduce", "paper1-fig3", "--reading", "nonsense"], "invalid choice: 'nonsense'"),
    (["reproduce", "paper1-fig3", "--params", "R=-1"], "positive finite number"),
    (["reproduce", "paper1-fig3", "--params", "Q=1"], "'Q=1'"),
    (["reproduce", "paper1-fig3", "--params", "R=abc"], "'abc' is not a number"),
    (["reproduce", "paper1-fig3", "--workers", "0"], "0 must be at least 1"),
    (["reproduce", "paper1-fig3", "--scheduler", "notanaddress"], "'notanaddress' is not a Dask scheduler address"),
    (["reproduce", "paper1-fig3", "--executor", "inprocess", "--dask-local", "2"], "contradicts --executor inprocess"),
]


def one_error_line(err: str) -> str:
    """The single error line of ``err`` (argparse's usage lines may precede it; nothing may follow)."""
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1 and err.splitlines()[-1] == errors[0], err
    return errors[0]


@pytest.mark.parametrize(("argv", "needle"), BAD, ids=[" ".join(a[2:]) or a[1] for a, _ in BAD])
def test_bad_command_line_one_line_exit_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, argv: list[str], needle: str
) -> None:
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_cli([*argv, "--out", "o", "--work", "w", "--no-progress"])
    assert rc == 2 and out == "", err
    assert needle in one_error_line(err), err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_out_under_proc_refused_before_any_work(tmp_path: Path) -> None:
    work = tmp_path / "work"
    rc, _, err = run_cli(coarse_argv(Path("/proc/impactgen-x"), work, "--executor", "inprocess"))
    assert rc == 2, err
    assert "/proc" in one_error_line(err) and err.count("\n") == 1
    # BUG (verify/reproduce.py, run(): the --out directories are only checked for foreign files before
    # the sweep; the /proc refusal comes from write_atomic after the whole sweep has run and written --work)
    assert not work.exists(), (
        "impactgen reproduce --out /proc/... ran the whole sweep and wrote the --work directory "
        f"({sorted(p.name for p in work.rglob('*'))[:5]}) before refusing the output directory"
    )


def test_foreign_file_in_out_refused_untouched(tmp_path: Path) -> None:
    repro = tmp_path / "out" / "reproductions"
    repro.mkdir(parents=True)
    notes = repro / "notes.txt"
    notes.write_text("mine\n")
    before = notes.stat().st_mtime_ns
    rc, _, err = run_cli(coarse_argv(tmp_path / "out", tmp_path / "work", "--executor", "inprocess"))
    assert rc == 2, err
    line = one_error_line(err)
    assert err.count("\n") == 1 and "notes.txt" in line and "did not write" in line, err
    assert notes.read_text() == "mine\n" and notes.stat().st_mtime_ns == before
    assert sorted(p.name for p in repro.iterdir()) == ["notes.txt"]
    assert not (tmp_path / "out" / "figures").exists() and not (tmp_path / "work").exists()


# ----------------------------------------------------------------------- the CSV


def test_csv_round_trip(tmp_path: Path, coarse: tuple[Path, int, str, str]) -> None:
    rows: list[dict[str, Any]] = [
        {
            "theta_f": 0.0,
            "T": 0.1,
            "bounces": 0,
            "E": 5e-4,
            "controls": [],
            "start": None,
            "E_check": 5.000000000000001e-4,
        },
        {
            "theta_f": 1 / 3,
            "T": 1.5,
            "bounces": 5,
            "E": 0.009999999999999998,
            "controls": [0.1 * k - 0.7 + 1e-17 for k in range(10)],
            "start": 9,
            "E_check": 1e-300,
        },
        {
            "theta_f": 6.283185307179586,
            "T": 0.7,
            "bounces": -1,
            "E": None,
            "controls": [],
            "start": None,
            "E_check": None,
        },
        {
            "theta_f": 2.0,
            "T": 0.2,
            "bounces": 2,
            "E": 1.2345678901234567e-05,
            "controls": [-1.5, -5.0, 1.5, 1.0],
            "start": 0,
            "E_check": 3e-6,
        },
    ]
    path = tmp_path / "t.csv"
    path.write_bytes(fig3_csv(rows))
    assert read_fig3_csv(path) == rows
    # and the other way round on the coarse run's table
    table = coarse[0] / "reproductions" / "paper1_fig3.csv"
    assert fig3_csv(read_fig3_csv(table)) == table.read_bytes()


# ----------------------------------------------------------------------- the committed reproduction


def test_committed_reproduction_is_current() -> None:
    """generated/reproductions/paper1_fig3.{csv,json} (Table 1's 100 x 40 grid) re-checked, and
    generated/figures exactly what it draws."""
    repro, figs = ROOT / "generated" / "reproductions", ROOT / "generated" / "figures"
    missing = [
        str(p.relative_to(ROOT)) for p in (repro / "paper1_fig3.csv", repro / "paper1_fig3.json") if not p.is_file()
    ]
    if missing:
        pytest.fail(
            f"the committed reproduction is missing: {', '.join(missing)} (run `impactgen reproduce paper1-fig3` and "
            "commit generated/reproductions and generated/figures)"
        )
    assert foreign_files(repro) == [] and foreign_files(figs) == []
    check_reproduction(repro, figs, coarse=False)

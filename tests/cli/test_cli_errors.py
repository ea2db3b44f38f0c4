"""Bad command lines (issue 11, item 4): each ends with one line on stderr and exit status 2,
never a traceback, a hang or a file written; checked in-process through ``impactgen.cli.main``."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from impactgen.cli import main


@pytest.fixture()
def scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "afile").write_text("x\n")
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "latin1.toml").write_bytes(b"name = '\xe9'\n")
    monkeypatch.chdir(tmp_path)
    return tmp_path


BAD = [
    (["show", "fifo"], "is not a file"),  # a FIFO would block a reader forever
    (["show", "/"], "is not a file"),
    (["show", "afile"], "invalid TOML"),
    (["show", "latin1.toml"], "not UTF-8"),
    (["derive", "bouncing_disk", "--out", ""], "empty string"),
    (["derive", "bouncing_disk", "--out", "."], "afile (no impactgen manifest.json lists it)"),
    (["derive", "bouncing_disk", "--out", "/"], "give a directory name"),
    (["derive", "bouncing_disk", "--out", "/proc/self/x"], "/proc"),
    (["derive", "bouncing_disk", "--out", "afile"], "not a directory"),
    (["build", "afile"], "no manifest.json"),
    (["build", "."], "no manifest.json"),
    (["verify", "nosuch", "--out", "v"], "no built-in model or file named 'nosuch'"),
    (["verify", "--out", "afile"], "not a directory"),
    (["stability", "disk_on_parabola_vertical", "--start", "nan,1,1,1"], "'nan' is not finite"),
    (["stability", "disk_on_parabola_vertical", "--start", "1,2"], "expected 4 numbers"),
    (["stability", "disk_on_parabola_vertical", "--period", "100000"], "between 1 and 1000"),
    (["stability", "disk_on_parabola_vertical", "--release", "0.3,1,0", "--eliminate", "zz"], "cannot eliminate 'zz'"),
    (["stability", "disk_on_parabola_vertical", "--sequence", "nosuch"], "unknown guard 'nosuch'"),
    (["stability", "wedge_billiard", "--law", "pi", "--gains", "1"], "expected 2 numbers"),
    (["stability", "wedge_billiard", "--law", "pi", "--figures", "afile"], "not a directory"),
    (["stability", "wedge_billiard", "--law", "energy", "--epsilon", "x"], "is not a number"),
    (["stability", "bouncing_disk", "--law", "pi"], "paper 2's law"),
    (["run", "nosuch"], "no built-in model or file named"),
    (["regen", "--out", "/proc/x"], "/proc"),
]


@pytest.mark.parametrize(("argv", "needle"), BAD, ids=[" ".join(a) or "empty" for a, _ in BAD])
def test_bad_command_line_is_one_line_exit_2(
    scratch: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    before = sorted(p.name for p in scratch.iterdir())
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("impactgen: error: ") and needle in err, err
    assert "Traceback" not in err
    assert sorted(p.name for p in scratch.iterdir()) == before  # nothing written, nothing left


@pytest.mark.parametrize(
    "argv",
    [["verify", "--states", "0"], ["verify", "--states", "-5"], ["stability", "x", "--bounces", "two"], ["nosuch"]],
)
def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def test_overflowing_gains_answer_diverges_without_warnings(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["stability", "wedge_billiard", "--law", "energy", "--epsilon", "1e308"])
    out, err = capsys.readouterr()
    assert rc == 0 and "diverges" in out and err == ""


def test_internal_errors_are_one_line_exit_3(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import impactgen.cli as cli

    def broken(args: object) -> int:
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "_cmd_models", broken)  # build_parser looks the handler up when main runs
    assert main(["models"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error (RuntimeError: a bug)" in err and "IMPACTGEN_TRACEBACK" in err

"""impactgen.analysis.progress: the one progress display (issue 30 §4), tqdm on a terminal only."""

from __future__ import annotations

import io
import sys

import pytest

from impactgen.analysis.progress import Progress, progress, stderr_is_terminal


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_silent_when_stderr_is_not_a_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    assert not stderr_is_terminal()  # pytest captures stderr
    with progress(10, unit="step") as bar:
        assert not bar.shown
        bar.advance()
        bar.to(5, 1.0)
        bar.say("working")
    assert capsys.readouterr().err == ""


def test_a_terminal_shows_a_tqdm_bar_and_no_progress_silences_it(monkeypatch: pytest.MonkeyPatch) -> None:
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert stderr_is_terminal()
    with progress(4, unit="impact", leave=True) as bar:
        assert bar.shown
        bar.to(3, 2.5)
        bar.advance()
    text = terminal.getvalue()
    assert "4/4" in text and "impact" in text and "t = 2.5" in text
    with progress(4, unit="impact", enabled=False) as bar:
        assert not bar.shown
        bar.advance(4)
    assert terminal.getvalue() == text  # --no-progress: nothing more drawn


def test_closed_stderr_is_not_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    closed = io.StringIO()
    closed.close()
    monkeypatch.setattr(sys, "stderr", closed)
    assert not stderr_is_terminal()
    monkeypatch.setattr(sys, "stderr", None)
    assert not stderr_is_terminal()
    assert isinstance(progress(3, unit="x"), Progress) and not progress(3, unit="x").shown

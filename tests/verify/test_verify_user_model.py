"""`impactgen verify MODEL` on a user's model file (issue 13, item 3): that model's functions only,
progress on a terminal, the report in ./verification (never in the repository's generated/), and
report.json's errors as numbers (the largest over the row's backend pairs, and every pair)."""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

import pytest

from impactgen.cli import main
from tests.derive.test_guard_degrees import WALL
from tests.paths import ROOT

COMMITTED = ROOT / "generated" / "verification"


def _digest(d: Path) -> str:
    return hashlib.sha256(b"".join(p.read_bytes() for p in sorted(d.iterdir()) if p.is_file())).hexdigest()


def test_user_model_verify(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "wall.toml"
    model.write_text(WALL)
    before = _digest(COMMITTED)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)  # a terminal: progress is shown
    rc = main(["verify", str(model), "--states", "20"])
    captured = capsys.readouterr()
    # the wall's return map, its two Jacobians, its return time, the time's gradient and the fused step,
    # and the wall's contact (gravity along the wall: lambda = 0, so no state presses on it) compare no
    # state: reported as not run, with the reason, and the report fails (verify/rules.py rule 10)
    assert rc == 1, captured.err
    assert "verify wall_ball: wall_ball_floor_reset" in captured.err  # progress, one overwritten line
    assert "claims: 0" in captured.out and "FAILED, not run (7)" in captured.out
    assert "wall_ball_wall_contact (no sampled contact state presses on the guard (lambda > 0))" in captured.out
    assert "returns to the guard first" in captured.out
    data = json.loads((tmp_path / "verification" / "report.json").read_text())
    assert data["claims"] == []  # the papers' claims are not about this model (--claims runs them)
    assert {a["model"] for a in data["agreement"]} == {"wall_ball"}
    for row in data["agreement"]:
        assert isinstance(row["pairs"], dict) and all(isinstance(v, float) for v in row["pairs"].values())
        if row["states"]:
            assert isinstance(row["max_rel_error"], float) and math.isfinite(row["max_rel_error"])
            assert row["max_rel_error"] == max(row["pairs"].values())
            assert all(row["pairs"][k] <= row["limits"][k] for k in row["pairs"])
        else:
            assert row["max_rel_error"] is None and not row["pairs"] and not row["passed"] and row["not_run"]
    assert _digest(COMMITTED) == before  # the repository's own report is untouched
    assert "<= 1e" in (tmp_path / "verification" / "REPORT.md").read_text()  # rounded, for reading only

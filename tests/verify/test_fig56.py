"""Paper 1 Figs. 5 and 6 under both contact geometries (issue 32): the committed spin search
(``impactgen reproduce paper1-fig6``) covers the product it claims and its rows recompute; the
vertical-offset disk's overlap against a dense sampling of the parabola."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from verify.paper1 import spin_search as ss
from verify.paper1.fig56_claims import search
from verify.paper1.limit_cycle import vertical_overlap


def test_the_committed_search_covers_the_whole_product() -> None:
    meta, rows = search()
    expected = {
        (g, k, r, i, x0, h0)
        for g, k, r, i, (x0, h0) in itertools.product(ss.GEOMETRY_NAMES, ss.KAPPAS, ss.RADII, ss.RATIOS, ss.RELEASES)
        if 2 * k * r < 1
    }
    got = {(r["geometry"], r["kappa"], r["R"], r["I_ratio"], r["x0"], r["h0"]) for r in rows}
    assert got == expected and len(rows) == len(expected) == len(ss.points())
    # the default disk (R = 0.1, I/(m R^2) = 1/2) at every curvature, in both geometries
    for g, k in itertools.product(ss.GEOMETRY_NAMES, ss.KAPPAS):
        assert (g, k, 0.1, 0.5, 0.3, 0.3) in got
    assert meta["search"]["bounces"] == ss.BOUNCES
    assert meta["summary"] == json.loads(json.dumps(ss.summary(rows)))  # (tuples are lists in JSON)
    assert sum(r["completed"] for r in rows) >= 0.9 * len(rows)


@pytest.mark.parametrize("pick", [0, 1, 2])
def test_committed_rows_recompute(pick: int) -> None:
    """Rows of the committed table recomputed: the default disk at kappa = 1 released at (0.3, h0 = 0.3)
    in each geometry, and one row with a steady spin if the search found any (else another cell)."""
    _, rows = search()
    if pick < 2:
        g = ss.GEOMETRY_NAMES[pick]
        row = next(
            r
            for r in rows
            if (r["geometry"], r["kappa"], r["R"], r["I_ratio"], r["x0"], r["h0"]) == (g, 1.0, 0.1, 0.5, 0.3, 0.3)
        )
    else:
        steady = [r for r in rows if r["steady"]]
        row = steady[0] if steady else next(r for r in rows if r["kappa"] == 2.0 and r["R"] == 0.05)
    fresh = ss.run_point(row)
    assert fresh["completed"] == row["completed"]
    for key in ("steady", "opposite"):
        assert fresh[key] == row[key], key
    if row["completed"]:
        assert fresh["first"] == pytest.approx(row["first"], rel=1e-9, abs=1e-12)
        for key in ("tail_max", "tail_min"):
            small = max(abs(fresh[key]), abs(row[key])) < 1e-8  # rounding-level spins: digits not reproducible
            assert small or fresh[key] == pytest.approx(row[key], rel=1e-6), key


def test_basin_rows_are_recorded_for_both_geometries() -> None:
    meta, _ = search()
    basin = meta["basin"]["rows"]
    for g in ss.GEOMETRY_NAMES:
        mine = [r for r in basin if r["geometry"] == g]
        assert [r["x0"] for r in mine] == list(ss.BASIN_X0)
    fresh = {(r["geometry"], r["x0"]): r["settled"] for r in ss.basin_rows_at("true", [0.3])}
    committed = {(r["geometry"], r["x0"]): r["settled"] for r in basin}
    assert fresh[("true", 0.3)] == committed[("true", 0.3)] == 1


def test_vertical_overlap_against_a_dense_sampling() -> None:
    """R minus the distance of (x, x^2 + R) from y = s^2, sampled at 200,001 points; at small slopes
    the straight-line value R (1 - 1/sqrt(1 + m^2)), m = 2x."""
    s = np.linspace(-3.0, 3.0, 200_001)
    for x in (0.05, 0.2, 0.570088, 1.0):
        y = x * x + 0.1
        sampled = 0.1 - float(np.min(np.hypot(s - x, s * s - y)))
        assert vertical_overlap(x) == pytest.approx(sampled, abs=1e-8)
    assert vertical_overlap(0.0) == pytest.approx(0.0, abs=1e-15)  # the vertex: the foot point is below the centre


def test_coarse_search_through_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """impactgen reproduce paper1-fig6 --coarse: the default disk at kappa = 1, both geometries, 12
    releases each; its rows are the committed table's rows at those points."""
    from impactgen.cli import main

    assert (
        main(
            [
                "reproduce",
                "paper1-fig6",
                "--coarse",
                "--out",
                str(tmp_path),
                "--work",
                str(tmp_path / "w"),
                "--no-progress",
            ]
        )
        == 0
    )
    assert "paper1-fig6: 24 runs" in capsys.readouterr().out
    fresh = ss.read_table((tmp_path / "reproductions" / "paper1_fig6_spin.csv").read_bytes())
    _, committed = search()
    key = ("geometry", "kappa", "R", "I_ratio", "x0", "h0")
    table = {tuple(r[k] for k in key): r for r in committed}
    assert len(fresh) == 24
    for r in fresh:
        old = table[tuple(r[k] for k in key)]
        assert (r["completed"], r["steady"], r["opposite"], r["window_opposite"]) == (
            old["completed"],
            old["steady"],
            old["opposite"],
            old["window_opposite"],
        )

"""``impactgen stability`` scans run as sweeps (:mod:`impactgen.analysis.sweep`): the PI law's basin/gain scan of
paper 2 (``--law pi --scan-gains``) and parameter scans of the uncontrolled analysis (``--scan``).

The gain scan's fractions are recomputed here by calling :func:`verify.paper2.pi_control.simulate` directly with
the documented per-perturbation seeds (an independent path); the local-process executor gives the same
CSV byte for byte; at a parameter scan's default value the multipliers are those of the unscanned command.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from impactgen import cli
from impactgen.analysis.sweep import point_seed
from impactgen.cli import stability as stability_cmd
from verify.paper2.pi_control import Orbit, simulate

#: 2 x 3 gains: k_P in {0.4, 0.8}, k_I in {0.05, 0.25, 0.45}; (0.4, 0.05), (0.8, 0.05), (0.8, 0.25) lie in the
#: derived region (0 < k_I < k_P/2, k_P < 1), the others outside; (0.8, 0.25) is outside the paper's region.
GAINS = "0.4:0.8:2,0.05:0.45:3"
SIZE, PERTURBATIONS = 0.05, 4


def run_cli(*argv: str) -> tuple[int, str, str]:
    """main(argv) in-process: (exit status, stdout, stderr); argparse's SystemExit counts as a status."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(list(argv))
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def gain_scan(tmp: Path, out: str, *extra: str) -> tuple[str, Path]:
    rc, stdout, stderr = run_cli(
        "stability",
        "wedge_billiard",
        "--law",
        "pi",
        "--scan-gains",
        GAINS,
        "--size",
        str(SIZE),
        "--perturbations",
        str(PERTURBATIONS),
        "--work",
        str(tmp / "work"),
        "--scan-out",
        str(tmp / out),
        "--no-progress",
        *extra,
    )
    assert rc == 0, stderr
    return stdout, tmp / out / stability_cmd.PI_CSV


@pytest.fixture(scope="module")
def inprocess_scan(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, Path]:
    tmp = tmp_path_factory.mktemp("pi-scan")
    stdout, path = gain_scan(tmp, "inprocess", "--executor", "inprocess")
    return tmp, stdout, path


def test_pi_gain_scan_matches_direct_simulation(inprocess_scan: tuple[Path, str, Path]) -> None:
    _, stdout, path = inprocess_scan
    rows = list(csv.DictReader(path.open()))
    assert [(float(r["k_p"]), float(r["k_i"])) for r in rows] == [
        (kp, ki) for kp in (0.4, 0.8) for ki in (0.05, 0.25, 0.45)
    ]
    manifest = json.loads((path.parent / "manifest.json").read_text())
    assert manifest["generator"] == "impactgen" and set(manifest["files"]) == {stability_cmd.PI_CSV}
    for index, r in enumerate(rows):
        kp, ki = float(r["k_p"]), float(r["k_i"])
        # The documented seeds, drawn here without verify.paper2.pi_control's helpers.
        rng = np.random.default_rng(point_seed(stability_cmd.PI_SCAN_SEED, index))
        seeds = rng.integers(0, 2**63 - 1, size=PERTURBATIONS, dtype=np.int64)
        direct = [simulate(kp, ki, Orbit(), SIZE, seed=int(s)) for s in seeds]
        assert int(r["converged"]) == direct.count("converges")
        assert float(r["fraction"]) == direct.count("converges") / PERTURBATIONS
        derived = 0 < ki < kp / 2 and kp < 1
        paper = 0 < kp < 1 and 0 < ki < (1 - kp) / 2
        assert (r["inside_derived_region"], r["inside_paper_region"]) == (str(int(derived)), str(int(paper)))
        # At this small size the derived region decides: every run converges inside, none outside.
        assert float(r["fraction"]) == (1.0 if derived else 0.0), (kp, ki)
    assert "k_P" in stdout and "derived region" in stdout and "paper region" in stdout
    assert "       0.8        0.25      100.0%  in              out" in stdout


def test_pi_gain_scan_on_processes_gives_the_same_csv(inprocess_scan: tuple[Path, str, Path]) -> None:
    tmp, _, path = inprocess_scan
    _, other = gain_scan(tmp, "processes", "--executor", "processes", "--workers", "2")
    assert other.read_bytes() == path.read_bytes()
    # --resume keeps the finished chunks and gives the same table again.
    stdout, resumed = gain_scan(tmp, "resumed", "--executor", "inprocess", "--resume")
    assert resumed.read_bytes() == path.read_bytes()
    assert "pi-gains-kp0.4_0.8x2-ki0.05_0.45x3-size0.05-k4" in stdout


def _moduli_line(text: str) -> str:
    return next(line for line in text.splitlines() if line.startswith("  multipliers of P^"))


@pytest.mark.slow
def test_parameter_scan_agrees_with_the_unscanned_run(tmp_path: Path) -> None:
    rc, stdout, stderr = run_cli(
        "stability",
        "disk_on_parabola_vertical",
        "--scan",
        "kappa=0.5:1.5:3",
        "--executor",
        "inprocess",
        "--work",
        str(tmp_path / "work"),
        "--scan-out",
        str(tmp_path / "out"),
        "--no-progress",
    )
    assert rc == 0, stderr
    rows = list(csv.DictReader((tmp_path / "out" / stability_cmd.STABILITY_CSV).open()))
    assert [float(r["value"]) for r in rows] == [0.5, 1.0, 1.5]
    assert all(r["orbit_found"] == "1" and r["period"] == "2" for r in rows)
    assert [r["verdict"] for r in rows] == ["exponentially stable on its level set"] * 3
    assert len({r["spectral_radius_on_level"] for r in rows}) == 3  # kappa changes the orbit
    rc, plain, stderr = run_cli("stability", "disk_on_parabola_vertical")
    assert rc == 0, stderr
    moduli = [float(m) for m in rows[1]["multiplier_moduli"].split()]
    assert _moduli_line(plain) == "  multipliers of P^2: moduli " + ", ".join(f"{m:.6f}" for m in moduli)
    assert f"verdict: {rows[1]['verdict']} (spectral radius {float(rows[1]['spectral_radius_on_level']):.6f})" in plain
    table = stdout.splitlines()
    assert table[1].split() == ["kappa", "orbit", "period", "max", "|mult|", "radius", "verdict"]
    assert table[3].split()[:5] == ["1", "yes", "2", "1.000000", f"{float(rows[1]['spectral_radius_on_level']):.6f}"]


def test_parameter_scan_of_a_model_file(tmp_path: Path) -> None:
    """A TOML model is reloaded in the worker from its absolute path, the value at the parameter's position;
    a run that ends without an orbit is a row naming the ending, not a failed scan."""
    path = tmp_path / "pendulum.toml"
    path.write_text(
        'name = "pendulum_wall"\ncoordinates = ["th"]\nlagrangian = "th_dot**2/2 + g*cos(th)"\n\n'
        '[parameters]\ng = 1.0\nw = 0.3\n\n[[guards]]\nname = "wall"\nh = "th - w"\n'
    )
    model = stability_cmd.scanned_model(str(path), "w", 0.25)
    assert model.parameter_values == [1.0, 0.25]
    with contextlib.chdir(tmp_path):
        rc, stdout, stderr = run_cli(
            "stability",
            "pendulum.toml",
            "--start",
            "1.0",
            "--scan",
            "g=1:2:2",
            "--executor",
            "inprocess",
            "--work",
            "work",
            "--no-progress",
        )
    assert rc == 0, stderr
    points = json.loads((tmp_path / "work" / "stability-pendulum_wall-g1_2x2" / "points.json").read_text())
    assert [p["model"] for p in points] == [str(path.resolve())] * 2
    assert [p["value"] for p in points] == [1.0, 2.0]
    assert stdout.count("  no  ") == 2 and "it does not leave guard 'wall'" in stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["disk_on_parabola_vertical", "--scan", "kappa=1.5:0.5:3"], "START must not exceed STOP"),
        (["disk_on_parabola_vertical", "--scan", "kappa=0.5:1.5:0"], "N must be between 1 and"),
        (["disk_on_parabola_vertical", "--scan", "kappa=0.5:nan:3"], "START and STOP must be finite"),
        (["disk_on_parabola_vertical", "--scan", "kappa"], "expected NAME=START:STOP:N"),
        (
            ["disk_on_parabola_vertical", "--scan", "zeta=0:1:2"],
            "has no parameter 'zeta'; its parameters are m, R, I, g, kappa",
        ),
        (
            ["disk_on_parabola_vertical", "--scan", "kappa=0:1:2", "--law", "pi"],
            "--scan runs the uncontrolled analysis",
        ),
        (["bouncing_disk", "--law", "pi", "--scan-gains", "0:1:2,0:1:2"], "law 'pi' is paper 2's law"),
        (["wedge_billiard", "--law", "pi", "--scan-gains", "0.1:0.9:3"], "expected KP0:KP1:N,KI0:KI1:M"),
        (["wedge_billiard", "--law", "pi", "--scan-gains", "0.1:0.9:x,0:1:2"], "N must be an integer"),
        (["wedge_billiard", "--law", "pi", "--scan-gains", "0.1:inf:2,0:1:2"], "START and STOP must be finite"),
        (["wedge_billiard", "--law", "pi", "--scan-gains", "0.1:0.9:2,1:0:2"], "START must not exceed STOP"),
        (["wedge_billiard", "--law", "pi", "--scan-gains", "0:1:2,0:1:2", "--size", "-1"], "positive finite"),
        (["wedge_billiard", "--law", "pi", "--scan-gains", "0:1:2,0:1:2", "--perturbations", "0"], "between 1"),
        (["wedge_billiard", "--scan-gains", "0:1:2,0:1:2"], "use it with --law pi"),
        (["wedge_billiard", "--law", "pi", "--scan-gains", "0:1:2,0:1:2", "--gains", "0.5,0.1"], "not both"),
        (["wedge_billiard", "--law", "pi", "--size", "0.1"], "--size belongs to --scan-gains"),
        (["disk_on_parabola_vertical", "--scan-out", "x"], "--scan-out writes a scan's table"),
        (["disk_on_parabola_vertical", "--resume"], "--resume continues a scan's sweep"),
        (["disk_on_parabola_vertical", "--scan", "kappa=0:1:2", "--workers", "0"], "must be at least 1"),
    ],
)
def test_bad_scan_arguments_exit_2_with_one_line(args: list[str], message: str) -> None:
    rc, stdout, stderr = run_cli("stability", *args)
    assert rc == 2, stdout + stderr
    errors = [line for line in stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and message in errors[0], stderr
    assert "Traceback" not in stderr and not stdout
    if not stderr.startswith("usage:"):  # an analysis error: the one line is all of stderr
        assert stderr.count("\n") == 1

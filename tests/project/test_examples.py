"""The "Your first model" block of docs/getting-started.md and examples/ (issue 17 §3), run as a user would.

* the block, line by line, in a fresh directory (``impactgen`` from this interpreter);
* the C driver examples/ball_loop.c: its impact times against the closed form of a Newton ball
  (t_1 = sqrt(2 (y0 - r) / g), then gaps 2 v_k / g with v_(k+1) = e v_k) and against
  ``impactgen simulate`` (the same generated code through another driver);
* the Python script examples/simulate_table.py;
* the notebook examples/bouncing_disk.ipynb: every code cell in order in one namespace (the
  notebook's own asserts check its results).
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import derive
from impactgen.analysis.simulate import simulate
from impactgen.runtime.cbuild import compiler
from tests.paths import ROOT

EXAMPLES = ROOT / "examples"
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")


def _env(tmp: Path) -> dict[str, str]:
    """PATH with this interpreter's bin first (impactgen), a private cache, matplotlib off-screen."""
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"
    env["PYTHONPATH"] = str(ROOT)
    return env


def _readme_block() -> list[str]:
    text = (ROOT / "docs" / "getting-started.md").read_text()
    section = text.split("## Your first model", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```sh\n(.*?)```", section, re.S)
    assert block is not None
    return [line.split("  #", 1)[0].strip() for line in block.group(1).splitlines() if line.strip()]


def _cc() -> str:
    cc = compiler()
    assert cc is not None
    return cc


@pytest.mark.slow
@needs_cc
def test_your_first_model(tmp_path: Path) -> None:
    shutil.copytree(EXAMPLES, tmp_path / "examples")
    lines = _readme_block()
    assert lines[0] == "impactgen new ball" and lines[-1] == "./ball_loop"
    outputs = []
    for line in lines:
        argv = shlex.split(line)
        if argv[0] == "cc":
            argv[0] = _cc()  # the compiler impactgen found (cc, gcc, clang or $CC)
        r = subprocess.run(argv, cwd=tmp_path, env=_env(tmp_path), capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, (line, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr
        outputs.append(r.stdout)
    assert "ending: impact budget (20 impacts)" in outputs[2]
    assert (tmp_path / "run" / "events.csv").is_file() and (tmp_path / "run.png").is_file()
    assert (tmp_path / "run.svg").read_text().startswith("<?xml")
    assert (tmp_path / "ball_gen" / "libball.so").is_file()
    _check_bounces(outputs[-1], tmp_path / "ball.toml")


def _check_bounces(text: str, model_file: Path) -> None:
    rows = [line.split() for line in text.strip().splitlines()]
    assert [int(r[0]) for r in rows] == list(range(10))
    times = np.array([float(r[1]) for r in rows])
    model = derive.load(model_file)
    d = {s.name: v for s, v in model.defaults.items()}
    g, e, r = d["g"], d["e"], d["r"]
    t1 = math.sqrt(2 * (1.0 - r) / g)
    want, v, t = [t1], g * t1, t1
    for _ in range(9):
        v *= e
        t += 2 * v / g
        want.append(t)
    np.testing.assert_allclose(times, want, rtol=1e-13)
    run = simulate(model, release=[1.0], impacts=10, backend="c")
    np.testing.assert_allclose(times, run.impact_times(), rtol=1e-14)
    kinetic = np.array([float(r[3]) for r in rows]) - d["m"] * g * r  # E = m v^2 / 2 + m g r after each bounce
    np.testing.assert_allclose(kinetic[1:] / kinetic[:-1], e * e, rtol=1e-9)


def test_python_example(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / "simulate_table.py"), str(tmp_path)],
        cwd=tmp_path,
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "ending: persistent contact" in r.stdout
    assert "cycle 0.2 s through contact" in r.stdout
    assert (tmp_path / "run" / "events.csv").is_file() and (tmp_path / "table.png").is_file()


def test_notebook_runs(tmp_path: Path) -> None:
    nb = json.loads((EXAMPLES / "bouncing_disk.ipynb").read_text())
    assert nb["nbformat"] == 4
    code = [("".join(c["source"])) for c in nb["cells"] if c["cell_type"] == "code"]
    assert len(code) >= 6 and all(not c.get("outputs") for c in nb["cells"] if c["cell_type"] == "code")
    runner = (
        "import json, sys\n"
        "cells = json.load(open(sys.argv[1]))\n"
        "ns = {}\n"
        "for k, src in enumerate(cells):\n"
        "    exec(compile(src, f'<cell {k}>', 'exec'), ns)\n"
        "print('cells run:', len(cells))\n"
    )
    (tmp_path / "cells.json").write_text(json.dumps(code))
    r = subprocess.run(
        [sys.executable, "-c", runner, str(tmp_path / "cells.json")],
        cwd=tmp_path,
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert f"cells run: {len(code)}" in r.stdout


def test_rich_reprs() -> None:
    """The notebook's views: the model's table and the law's LaTeX (long laws summarised)."""
    from derive.impact import derive_reset

    table = derive.load_builtin("vibrating_table")
    md = table._repr_markdown_()
    assert md.startswith("**vibrating_table**") and "| guard `table` | $h = $ $A \\sin" in md and "newton law" in md
    assert derive_reset(table, "table")._repr_latex_().startswith("$\\text{table: moving, newton law}:\\ \\dot q^+ = ")
    gait = derive.load_builtin("compass_gait")
    assert "operations; impactgen show" in derive_reset(gait, "heel")._repr_latex_()


def test_new_writes_a_model_that_loads_and_never_overwrites(tmp_path: Path) -> None:
    from derive.errors import ModelError
    from impactgen.cli.new import write_template

    path = write_template("my_ball", tmp_path / "my_ball.toml")
    model = derive.load(path)
    assert model.name == "my_ball" and [g.name for g in model.guards] == ["floor"]
    before = path.read_text()
    with pytest.raises(ModelError, match="exists; impactgen does not overwrite it"):
        write_template("my_ball", path)
    assert path.read_text() == before
    for bad, why in (("1ball", "must start with a letter"), ("sin", "reserved")):
        with pytest.raises(ModelError, match=why):
            write_template(bad, tmp_path / "x.toml")
    with pytest.raises(ModelError, match="must end in .toml"):
        write_template("ok", tmp_path / "ok.txt")


def test_version_and_plot_errors(tmp_path: Path) -> None:
    import impactgen
    from impactgen.cli import main

    r = subprocess.run(
        [sys.executable, "-m", "impactgen", "--version"], capture_output=True, text=True, env=_env(tmp_path)
    )
    assert r.stdout.strip() == f"impactgen {impactgen.__version__}"
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "x.png")]) == 2  # no run.json
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "x.pdf")]) == 2
    run = simulate(derive.load_builtin("vibrating_table"), release=[0.05], impacts=3, backend="python")
    run.write(tmp_path / "r")
    (tmp_path / "r" / "samples.csv").write_text("t,flight\n1,2\n")
    assert main(["plot", str(tmp_path / "r"), "--out", str(tmp_path / "x.png")]) == 2  # malformed
    assert not (tmp_path / "x.png").exists()


def test_read_trajectory_round_trips(tmp_path: Path) -> None:
    from impactgen.analysis.simulate import read_trajectory

    run = simulate(derive.load_builtin("vibrating_table"), release=[0.05], impacts=5, backend="python")
    for fmt in ("csv", "npz"):
        out = tmp_path / fmt
        from impactgen.runtime.output import with_manifest, write_atomic

        write_atomic(with_manifest(run.files(fmt), content="impactgen simulate trajectory"), out)
        back = read_trajectory(out)
        np.testing.assert_allclose(back.t, run.t, rtol=0, atol=0)
        np.testing.assert_allclose(back.q, run.q, rtol=0, atol=0)
        assert [e["t"] for e in back.events] == [e["t"] for e in run.events]
        assert back.events[2]["qd_plus"] == run.events[2]["qd_plus"]
        assert back.period == pytest.approx(run.period) and back.ending == run.ending

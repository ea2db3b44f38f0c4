"""impactgen installs as a package (issue 30 §5): a wheel with the templates and the built-in models.

The wheel is built from a copy of the sources (nothing is written into the checkout), installed
without ``-e`` into a new virtual environment, and that environment's ``impactgen`` derives and
builds a built-in model from a directory outside the checkout.  The new environment sees the
third-party packages of the test environment through a ``.pth`` line (a path entry only: the
editable install's finder there is not activated), so the test needs no network.  The wheel
goes in with the new environment's own pip, which writes its ``impactgen`` console script.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

from tests.paths import ROOT

#: slow (make test only): builds and installs the wheel, about 15 s
pytestmark = pytest.mark.slow

SKIP_DIRS = {".git", ".venv", "build", "generated", "__pycache__", ".mypy_cache", ".pytest_cache", ".ruff_cache"}


def _copy_sources(dest: Path) -> None:
    def ignore(_: str, names: list[str]) -> set[str]:
        return {n for n in names if n in SKIP_DIRS or n.endswith(".egg-info")}

    shutil.copytree(ROOT, dest, ignore=ignore)


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = 300) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_wheel_installs_and_derives_outside_the_checkout(tmp_path: Path) -> None:
    src, dist, env_dir, work = tmp_path / "src", tmp_path / "dist", tmp_path / "env", tmp_path / "work"
    _copy_sources(src)
    env = {**os.environ, "IMPACTGEN_CACHE": str(tmp_path / "cache"), "PIP_DISABLE_PIP_VERSION_CHECK": "1"}
    env.pop("PYTHONPATH", None)
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-build-isolation", "--no-deps", str(src), "-w", str(dist)], tmp_path, env)
    (wheel,) = dist.glob("impactgen-*.whl")

    venv.EnvBuilder(with_pip=True).create(env_dir)  # (ensurepip: offline)
    py = env_dir / "bin" / "python"
    purelib = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True, text=True, check=True,
        ).stdout.strip()
    )
    # The environment's own pip installs the wheel, with its console script bin/impactgen; the
    # dependencies come from the test environment through a path entry.
    _run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)], tmp_path, env)
    (purelib / "test-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    assert (env_dir / "bin" / "impactgen").is_file()

    work.mkdir()
    where = _run([str(py), "-c", "import impactgen, impactgen.templates, derive; print(impactgen.__file__); print(impactgen.templates.__file__); print(derive.__file__)"], work, env)
    for line in where.stdout.split():
        assert Path(line).resolve().is_relative_to(purelib.resolve()), line
    assert not any(Path(line).resolve().is_relative_to(ROOT) for line in where.stdout.split())

    impactgen = str(env_dir / "bin" / "impactgen")
    _run([impactgen, "derive", "bouncing_disk", "--out", "D"], work, env)
    assert (work / "D" / "bouncing_disk.c").is_file() and (work / "D" / "bouncing_disk.h").is_file()
    _run([impactgen, "build", "D"], work, env)
    assert (work / "D" / "libbouncing_disk.so").is_file()
    # The emitted code is the checkout's own generated code: the same templates rendered it.
    assert (work / "D" / "bouncing_disk.c").read_bytes() == (ROOT / "generated" / "bouncing_disk" / "bouncing_disk.c").read_bytes()

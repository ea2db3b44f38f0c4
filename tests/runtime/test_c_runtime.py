"""impactgen's C runtime as C (issue 30 section 3): ``templates/c/runtime`` compiles on its own,
its test driver ``tests/c/test_runtime.c`` passes, its constants agree with the Python side, and
the C ABI version stops a driver written against another version at compile time.

The driver checks the integrator, the solves and the root finders against closed-form answers
(its docstring lists them); here, the runtime's DOP853 tableau is compared digit for digit with
SciPy's (scipy.integrate.DOP853, whose step control it follows), the status codes with
``impactgen.runtime.codegen.STATUS``, and the sampling constants with ``derive/specs.py``.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate._ivp import dop853_coefficients as dop

from derive import integrate, specs
from impactgen.runtime import codegen
from impactgen.runtime.cbuild import STRICT_FLAGS, compiler
from tests.paths import ROOT

RUNTIME = ROOT / "templates" / "c" / "runtime"
DRIVER = ROOT / "tests" / "c" / "test_runtime.c"
CC = compiler() or "cc"  # (the tests that compile are skipped without one: needs_cc)

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=120, check=False)


def test_runtime_files_are_plain_c():
    """The runtime is .c/.h files, none a Jinja template, and every .c has its header."""
    sources = sorted(RUNTIME.glob("*.c"))
    headers = sorted(RUNTIME.glob("*.h"))
    assert len(sources) >= 5 and len(headers) >= 7
    for f in [*sources, *headers]:
        text = f.read_text(encoding="utf-8")
        assert "{{" not in text and "{%" not in text, f"{f.name} holds Jinja syntax"
    for f in sources:
        assert f.with_suffix(".h").is_file(), f"{f.name} has no header"


@needs_cc
@pytest.mark.parametrize("name", sorted(p.name for p in RUNTIME.glob("*.[ch]")))
def test_each_runtime_file_compiles_alone(name, tmp_path):
    """Each runtime file is a translation unit of its own under the strict flags (a header alone too)."""
    source = RUNTIME / name
    if name.endswith(".h"):
        unit = tmp_path / "unit.c"
        unit.write_text(f'#include "{name}"\n#include "{name}"\nint impactgen_unit_(void) {{ return 0; }}\n')
        source = unit
    proc = _run([CC, *STRICT_FLAGS, "-O2", "-I", str(RUNTIME), "-c", str(source), "-o", str(tmp_path / "u.o")], tmp_path)
    assert proc.returncode == 0 and not proc.stderr.strip(), proc.stderr


@needs_cc
@pytest.mark.parametrize("opt", ["-O0", "-O2"])
def test_runtime_driver_passes(opt, tmp_path):
    """tests/c/test_runtime.c, compiled with every runtime source, passes all its checks."""
    exe = tmp_path / "test_runtime"
    cmd = [CC, *STRICT_FLAGS, opt, "-I", str(RUNTIME), str(DRIVER), *map(str, sorted(RUNTIME.glob("*.c"))), "-lm"]
    proc = _run([*cmd, "-o", str(exe)], tmp_path)
    assert proc.returncode == 0 and not proc.stderr.strip(), proc.stderr
    run = _run([str(exe)], tmp_path)
    assert run.returncode == 0, run.stdout
    m = re.search(r"(\d+) checks, 0 failed", run.stdout)
    assert m and int(m.group(1)) >= 50, run.stdout


def _c_array(text: str, name: str) -> np.ndarray:
    m = re.search(rf"{name}(?:\[\d+\])+ = \{{(.*?)\}};", text, flags=re.S)
    assert m, f"{name} not found"
    return np.array([float(x) for x in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", m.group(1))])


def test_dop853_tableau_is_scipys():
    """The C tableau is SciPy's DOP853 tableau, every coefficient equal as a double."""
    text = (RUNTIME / "impactgen_dop853.c").read_text(encoding="utf-8")
    assert np.array_equal(_c_array(text, "impactgen_dop_a_"), dop.A.ravel())
    assert np.array_equal(_c_array(text, "impactgen_dop_b_"), dop.B)
    assert np.array_equal(_c_array(text, "impactgen_dop_e5_"), dop.E5)
    assert np.array_equal(_c_array(text, "impactgen_dop_e3_"), dop.E3)
    assert np.array_equal(_c_array(text, "impactgen_dop_d_"), dop.D.ravel())


def test_status_codes_and_constants_agree_with_python():
    """impactgen_runtime.h's status codes are codegen.STATUS; RK_SAMPLES, RK_PROBE and the option
    defaults are derive/specs.py's."""
    header = (RUNTIME / "impactgen_runtime.h").read_text(encoding="utf-8")
    defined = {k: int(v) for k, v in re.findall(r"#define (IMPACTGEN_[A-Z_]+) (\d+)\b", header)}
    assert defined == codegen.STATUS
    dop_h = (RUNTIME / "impactgen_dop853.h").read_text(encoding="utf-8")
    assert int(re.search(r"#define IMPACTGEN_RK_SAMPLES (\d+)", dop_h).group(1)) == specs.RK_SAMPLES == integrate.SAMPLES
    assert float(re.search(r"#define IMPACTGEN_RK_PROBE (\S+)", dop_h).group(1)) == specs.RK_PROBE
    defaults = re.search(r"#define IMPACTGEN_FLIGHT_OPTIONS_DEFAULT \{(.*?)\}", header).group(1)
    values = [float(v.rstrip("L")) for v in defaults.split(",")]
    assert values[:4] == [specs.RK_RTOL, specs.RK_ATOL, specs.RK_T_MAX, specs.RK_MAX_STEPS]


def _header(model: str) -> Path:
    return ROOT / "generated" / model / f"{model}.h"


def test_every_generated_header_carries_the_abi_version():
    """Every committed NAME.h defines NAME_ABI_VERSION = codegen.ABI_VERSION, as its manifest says."""
    headers = sorted((ROOT / "generated").glob("*/*.h"))
    assert len(headers) >= 6
    for h in headers:
        upper = h.stem.upper()
        m = re.search(rf"#define {upper}_ABI_VERSION (\d+)", h.read_text(encoding="utf-8"))
        assert m and int(m.group(1)) == codegen.ABI_VERSION, h


@needs_cc
def test_a_driver_of_another_abi_version_fails_to_compile(tmp_path):
    """A driver that requires another ABI version stops at compile time with a message naming it;
    one that requires this version compiles."""
    header = _header("bouncing_disk")
    driver = tmp_path / "driver.c"

    def compile_with(version: int) -> subprocess.CompletedProcess[str]:
        driver.write_text(
            f"#define BOUNCING_DISK_EXPECTED_ABI_VERSION {version}\n"
            '#include "bouncing_disk.h"\n'
            "int main(void) { return BOUNCING_DISK_NQ > 0 ? 0 : 1; }\n"
        )
        return _run([CC, *STRICT_FLAGS, "-I", str(header.parent), "-c", str(driver), "-o", "d.o"], tmp_path)

    old = compile_with(codegen.ABI_VERSION - 1 if codegen.ABI_VERSION > 0 else 99)
    assert old.returncode != 0
    assert "ABI version" in old.stderr and "regenerate the model" in old.stderr
    assert compile_with(codegen.ABI_VERSION).returncode == 0

"""impactgen.runtime.cbuild's compile cache: an identical compile copies the earlier library; any change to
the compiler's inputs (source, a header beside it, the flags) compiles again; a changed entry is
recompiled and replaced; failures are never stored; IMPACTGEN_CC_CACHE=0 turns it off."""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

import pytest

from impactgen.runtime import cbuild

pytestmark = pytest.mark.skipif(cbuild.compiler() is None, reason="no C compiler (CI always has one)")


@pytest.fixture
def compiles(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> list[list[str]]:
    """The compiler runs (commands with -shared) in the test, with a cache of the test's own."""
    monkeypatch.setenv("IMPACTGEN_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("IMPACTGEN_CC_CACHE", raising=False)
    seen: list[list[str]] = []
    real = subprocess.run

    def run(cmd: list[str], *args: object, **kwargs: object) -> subprocess.CompletedProcess[str]:
        if "-shared" in cmd:
            seen.append(list(cmd))
        return real(cmd, *args, **kwargs)  # type: ignore[call-overload]

    monkeypatch.setattr(cbuild.subprocess, "run", run)
    return seen


def _source(d: Path, value: int, header: str = "#define OFFSET 0\n") -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "m.h").write_text(header)
    src = d / "m.c"
    src.write_text(f'#include "m.h"\nint answer(void);\nint answer(void) {{ return {value} + OFFSET; }}\n')
    return src


def _answer(lib: Path) -> int:
    return int(ctypes.CDLL(str(lib)).answer())


def test_identical_compile_is_copied_and_works(tmp_path: Path, compiles: list[list[str]]) -> None:
    a = cbuild.compile_source(_source(tmp_path / "a", 41), tmp_path / "a" / "liba.so")
    b = cbuild.compile_source(_source(tmp_path / "b", 41), tmp_path / "b" / "libb.so")
    assert len(compiles) == 1  # the second, same bytes in another directory, is a copy
    assert _answer(a) == _answer(b) == 41
    assert a.read_bytes() == b.read_bytes()


def test_any_changed_input_compiles_again(tmp_path: Path, compiles: list[list[str]]) -> None:
    cbuild.compile_source(_source(tmp_path / "a", 1), tmp_path / "a.so")
    cbuild.compile_source(_source(tmp_path / "b", 2), tmp_path / "b.so")  # the source
    cbuild.compile_source(_source(tmp_path / "c", 1, "#define OFFSET 10\n"), tmp_path / "c.so")  # the header
    cbuild.compile_source(_source(tmp_path / "d", 1), tmp_path / "d.so", extra_flags=("-O0",))  # the flags
    assert len(compiles) == 4
    assert [_answer(tmp_path / f"{x}.so") for x in "abcd"] == [1, 2, 11, 1]


def test_a_changed_entry_is_recompiled_and_replaced(tmp_path: Path, compiles: list[list[str]]) -> None:
    cbuild.compile_source(_source(tmp_path / "a", 5), tmp_path / "a.so")
    (entry,) = (tmp_path / "cache" / "cc").glob("*.so")
    entry.write_bytes(b"not a library")
    cbuild.compile_source(_source(tmp_path / "b", 5), tmp_path / "b.so")
    assert len(compiles) == 2 and _answer(tmp_path / "b.so") == 5
    assert entry.read_bytes() == (tmp_path / "b.so").read_bytes()


def test_failures_are_not_stored_and_the_switch_turns_it_off(
    tmp_path: Path, compiles: list[list[str]], monkeypatch: pytest.MonkeyPatch
) -> None:
    bad = tmp_path / "bad.c"
    bad.write_text("int broken(void) { return }\n")
    for _ in range(2):
        with pytest.raises(cbuild.BuildError, match="failed"):
            cbuild.compile_source(bad, tmp_path / "bad.so")
    assert len(compiles) == 2 and not list((tmp_path / "cache").rglob("*.so"))
    monkeypatch.setenv("IMPACTGEN_CC_CACHE", "0")
    for name in ("x", "y"):
        cbuild.compile_source(_source(tmp_path / name, 3), tmp_path / f"{name}.so")
    assert len(compiles) == 4 and not list((tmp_path / "cache").rglob("*.so"))

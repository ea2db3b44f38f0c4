"""The command line in-process, for the tests (issue 31 §1).

:func:`run_cli` calls ``impactgen.cli.main`` (what the console script calls) in the test's own
interpreter with stdout and stderr captured, and returns what a subprocess would: the exit code
(argparse's ``SystemExit`` included) and the two streams.  A subprocess per command paid the
import of SymPy, NumPy, SciPy and CasADi and a fresh derivation each time; in-process, a model
loaded by an earlier test of the same worker is derived already (derive.loader keeps models by
content).  What only a subprocess can show (the console script, a closed pipe, signals, the
environment at start-up) stays in subprocess tests: tests/cli/test_cli.py::test_closed_pipe_is_not_a_traceback,
tests/project/test_examples.py, tests/project/test_wheel.py, tests/runtime/test_output_dirs.py's concurrent writers.
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Result:
    """What a run of ``impactgen ARGS`` gave (the fields of subprocess.CompletedProcess the tests read)."""

    args: list[str]
    returncode: int
    stdout: str
    stderr: str


@contextlib.contextmanager
def _environment(cwd: str | os.PathLike[str] | None, env: Mapping[str, str] | None) -> Iterator[None]:
    old_cwd = os.getcwd()
    old_env = dict(os.environ)
    try:
        if cwd is not None:
            os.chdir(cwd)
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        yield
    finally:
        os.chdir(old_cwd)
        os.environ.clear()
        os.environ.update(old_env)


def run_cli(*args: str | Path, cwd: str | os.PathLike[str] | None = None, env: Mapping[str, str] | None = None) -> Result:
    """``impactgen ARGS`` in this process: exit code, stdout, stderr (``env``: the whole environment)."""
    from impactgen.cli import main

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    with _environment(cwd, env), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse: --help (0) and usage errors (2)
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return Result(argv, int(code), out.getvalue(), err.getvalue())

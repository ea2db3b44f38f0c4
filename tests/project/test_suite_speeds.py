"""The suite's two speeds (issue 31): ``make test-fast`` runs at least 80 % of the tests.

The count comes from pytest's own collection of the whole suite (a subprocess, ``--collect-only``)
with the ``-m "not slow"`` that ``make test-fast`` passes: pytest reports the tests it selected and
all that it collected, so that a test marked slow by ``pytestmark``, by a decorator or by
``tests/conftest.py``'s SLOW_CASES counts.
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from tests.paths import ROOT

#: collecting the whole suite takes about 10 s
pytestmark = pytest.mark.slow

#: The share of the tests that make test-fast must run (issue 31, acceptance).
FAST_SHARE = 0.80


def _collected(*args: str) -> tuple[int, int]:
    """(selected, collected) of a ``pytest --collect-only`` of the whole suite with ``args``."""
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    last = out.stdout.strip().splitlines()[-1]
    m = re.match(r"(\d+)/(\d+) tests collected \((\d+) deselected\)", last)
    assert m, last
    selected, total, deselected = (int(x) for x in m.groups())
    assert selected + deselected == total
    return selected, total


def test_test_fast_runs_at_least_80_percent_of_the_tests() -> None:
    fast, total = _collected("-m", "not slow")
    assert total > 1000
    assert fast < total  # the marker deselects something
    assert fast >= FAST_SHARE * total, f"make test-fast runs {fast} of {total} tests"

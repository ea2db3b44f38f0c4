"""How many examples a property test draws: ``examples(n)`` is n in ``make test``
and ``IMPACTGEN_HYPOTHESIS_SCALE`` times n in ``make fuzz`` (see tests/conftest.py)."""

from __future__ import annotations

import os


def examples(n: int) -> int:
    raw = os.environ.get("IMPACTGEN_HYPOTHESIS_SCALE", "1")
    scale = int(raw) if raw.isdigit() and int(raw) > 0 else 1
    return n * scale

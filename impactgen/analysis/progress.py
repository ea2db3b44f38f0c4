"""The one progress display of impactgen (issue 30 §4): a tqdm bar on stderr.

Every long command (sweeps, simulations, stability runs, the verification report) shows its
progress through :func:`progress`: a :class:`tqdm.tqdm` bar on stderr when stderr is a terminal
and the user did not pass ``--no-progress``; otherwise a :class:`Progress` that draws nothing,
so that logs, pipes and the test suite see no control characters.
"""

from __future__ import annotations

import math
import sys
from types import TracebackType
from typing import Any


def stderr_is_terminal() -> bool:
    """Whether stderr is a terminal (False when it is closed or replaced by an object without isatty)."""
    try:
        return sys.stderr is not None and sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class Progress:
    """A progress bar that may be shown (:attr:`bar` a tqdm bar) or not (``bar`` None: every
    method does nothing).  A context manager: the bar closes when the block ends or fails."""

    def __init__(self, bar: Any | None) -> None:
        self.bar = bar

    @property
    def shown(self) -> bool:
        return self.bar is not None

    def advance(self, n: int = 1) -> None:
        """n more steps done."""
        if self.bar is not None:
            self.bar.update(n)

    def to(self, done: int, t: float | None = None) -> None:
        """``done`` steps done in all; ``t``, when finite, is shown as the time reached."""
        if self.bar is not None:
            self.bar.update(done - self.bar.n)
            if t is not None and math.isfinite(t):
                self.bar.set_postfix_str(f"t = {t:.4g}")

    def say(self, text: str) -> None:
        """What is being done now (the bar's description)."""
        if self.bar is not None:
            self.bar.set_description_str(text[:60])

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


def progress(
    total: int | None,
    *,
    unit: str,
    desc: str | None = None,
    initial: int = 0,
    enabled: bool | None = None,
    leave: bool = False,
) -> Progress:
    """The progress of ``total`` steps (None: unknown), ``initial`` of them done already.

    ``enabled``: None shows the bar when stderr is a terminal (the default of every command),
    True always, False never (``--no-progress``)."""
    show = stderr_is_terminal() if enabled is None else enabled
    if not show:
        return Progress(None)
    from tqdm import tqdm

    return Progress(
        tqdm(total=total, initial=initial, unit=unit, desc=desc, file=sys.stderr, dynamic_ncols=True, leave=leave)
    )

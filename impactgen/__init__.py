"""impactgen: the command line and the text reports around ``derive`` and ``verify``."""

from __future__ import annotations

__version__ = "0.1.0"

"""The one description of the machine a measurement ran on (issue 30 §4).

Every report that states a time or a count measured here (``docs/benchmarks.md`` from
``make bench``, ``docs/reliability.md`` from ``make fuzz``, the reproductions of ``impactgen
reproduce``) names the machine with :func:`machine`: the CPU model, the cores, the operating
system, Python and the versions of the libraries whose speed the numbers depend on.
"""

from __future__ import annotations

import os
import platform
from importlib import metadata
from pathlib import Path

#: The libraries named by default: the symbolic engine and the numerics under every measurement.
LIBRARIES = ("sympy", "numpy", "scipy", "casadi")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else what :mod:`platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def machine(libraries: tuple[str, ...] = LIBRARIES) -> str:
    """``CPU, N cores (arch); OS release; Python x.y.z; lib v, ...`` (a library not installed is left out)."""
    versions = []
    for name in libraries:
        try:
            versions.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            continue
    parts = [
        f"{cpu_model()}, {os.cpu_count()} cores ({platform.machine()})",
        f"{platform.system()} {platform.release()}",
        f"Python {platform.python_version()}",
    ]
    if versions:
        parts.append(", ".join(versions))
    return "; ".join(parts)

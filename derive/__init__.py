"""impactgen's derivation package: pure SymPy, no printing, no file I/O but the loader.

The pipeline reads left to right::

    model file / Python API -> derive -> function specs -> templates -> generated/ -> verify

Public API:

* :class:`ImpactModel`, :class:`Guard`, :class:`Symmetry` — the model (paper 1 §I–IV);
* :func:`load`, :func:`loads`, :func:`load_builtin`, :func:`builtin_names` — TOML models;
* :func:`derivation`, :class:`Derivation` — a model's derived quantities, built once
  (:mod:`derive.derivation`);
* :mod:`derive.mechanics` — M(q), V(q), Euler–Lagrange equations, momentum maps;
* :mod:`derive.zoo` — test and benchmark models built in Python;
* :mod:`derive.errors` — the exception classes.
"""

from __future__ import annotations

from derive.derivation import Derivation, derivation
from derive.errors import ModelError
from derive.loader import load, load_builtin, loads
from derive.model import Guard, ImpactModel, ResolvedGuard, Symmetry
from derive.schema import builtin_names

__all__ = [
    "Derivation",
    "Guard",
    "ImpactModel",
    "ModelError",
    "ResolvedGuard",
    "Symmetry",
    "builtin_names",
    "derivation",
    "load",
    "load_builtin",
    "loads",
]

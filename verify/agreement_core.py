"""The shared vocabulary of the cross-backend checks: tolerances, error measures and the record.

:mod:`verify.agreement` (resets and Poincaré maps, closed form), :mod:`verify.agreement_numerical`
(numerically integrated flights and impact maps) and :mod:`verify.agreement_contact` (contact
mode) all compare the generated C, the generated CasADi and the SymPy derivation with independent
references; they share the tolerances below, :func:`rel_error` (the max relative error, non-finite
counted as infinite), :func:`bound` (the machine-independent power-of-ten bound the report prints)
and the :class:`Agreement` record of one function's check.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import casadi as ca
import numpy as np

from impactgen.runtime.cbuild import CLibrary

__all__ = [
    "DPS",
    "NO_STATES",
    "TOL",
    "TOL_CVODES",
    "TOL_FD",
    "TOL_ODE",
    "TOL_SCIPY",
    "Agreement",
    "bound",
    "casadi_call",
    "casadi_module",
    "compiled",
    "flat_outputs",
    "rel_error",
]

#: mpmath working precision (decimal digits) of the high-precision references.
DPS = 30


TOL = 1e-10


TOL_ODE = 1e-8


TOL_FD = 1e-6


TOL_SCIPY = 1e-9


TOL_CVODES = 1e-7


def bound(err: float) -> str:
    """An error as a machine-independent bound: the next power of ten."""
    if not math.isfinite(err):
        return "not finite"
    if err == 0.0:
        return "0"
    return f"<= 1e{math.ceil(math.log10(err)):d}"


def rel_error(a: Any, b: Any) -> float:
    """Max relative error; a non-finite value counts as an infinite error (never as 0)."""
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if not b.size:
        return 0.0
    if a.shape != b.shape or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return float("inf")
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


#: Why a row compared no state, where its check does not say (verify/rules.py rule 10: such a row is
#: reported as not run, with the reason, and fails).
NO_STATES = "no sampled state is valid for this function"


@dataclass
class Agreement:
    """One function's agreement record (report.json's ``agreement`` list).

    A row with ``states`` = 0 did not run (verify/rules.py, rule 10): it is not ``ok``, whatever its
    errors, and ``reason`` says why (:data:`NO_STATES` where the check gives none)."""

    model: str
    function: str
    backends: list[str]
    states: int
    errors: dict[str, float] = field(default_factory=dict)  # "a vs b" -> max relative error
    limits: dict[str, float] = field(default_factory=dict)
    reason: str = ""

    @property
    def run(self) -> bool:
        """Whether any state was compared."""
        return self.states > 0

    @property
    def not_run_reason(self) -> str:
        """Why nothing was compared ("" for a row that ran)."""
        return "" if self.run else (self.reason or NO_STATES)

    @property
    def rounded(self) -> dict[str, str]:
        """Per backend pair, the error as the next power of ten (for REPORT.md only)."""
        return {k: bound(v) for k, v in self.errors.items()}

    @property
    def max_rel_error(self) -> float | None:
        """The largest relative error over every backend pair of the row (None: not run, or
        a non-finite error, which fails the row)."""
        vals = list(self.errors.values())
        if self.states == 0 or not vals or not all(math.isfinite(v) for v in vals):
            return None
        return max(vals)

    @property
    def ok(self) -> bool:
        """Every backend pair within its limit on at least one state (a row that did not run fails)."""
        return self.run and bool(self.errors) and all(self.errors[k] <= self.limits[k] for k in self.errors)

    def as_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "function": self.function,
            "backends": self.backends,
            "states": self.states,
            "max_rel_error": self.max_rel_error,
            "pairs": {k: (v if math.isfinite(v) else None) for k, v in self.errors.items()} if self.states else {},
            "limits": dict(self.limits),
            "passed": self.ok,
            **({} if self.run else {"not_run": self.not_run_reason}),
        }


def casadi_module(directory: Path, name: str) -> ModuleType:
    """Import the generated NAME_casadi.py of a generated directory.

    No byte code is written: a ``__pycache__`` in the directory would make it no longer
    impactgen's unchanged output (impactgen.runtime.output), and the next derive would refuse it.
    """
    spec = importlib.util.spec_from_file_location(f"_verify_{name}", directory / f"{name}_casadi.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    before, sys.dont_write_bytecode = sys.dont_write_bytecode, True
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.dont_write_bytecode = before
    return mod


def flat_outputs(outputs: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([np.ravel(v) for v in outputs.values()])


def casadi_call(f: ca.Function, args: Sequence[Any]) -> np.ndarray:
    res = f(*args)
    res = res if isinstance(res, tuple | list) else [res]
    return np.concatenate([np.array(r, dtype=float).ravel() for r in res])


def compiled(directory: Path) -> CLibrary:
    """Build (if needed) and load the library of a generated directory."""
    from impactgen.runtime.cbuild import build

    return CLibrary(directory, build(directory))

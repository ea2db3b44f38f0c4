"""Compile generated C into a shared library and call it through ctypes.

Used by the tests, the benchmarks and ``impactgen build DIR``.  The library's
functions are described by the directory's ``manifest.json``, so a
:class:`CLibrary` can call any generated function by name with NumPy arrays.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from derive.stability import MapFailure, ReducedPoincare, Step
from impactgen.codegen import STATUS

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
SANITIZE_FLAGS = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all")


class BuildError(Exception):
    """The C compiler is missing or rejected the generated code."""


def compiler() -> str | None:
    """The C compiler: $CC, else cc, gcc or clang on PATH."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return name
    return None


def build(directory: Path, *, extra_flags: Sequence[str] = ("-O2",), output: Path | None = None) -> Path:
    """Compile ``directory/NAME.c`` into ``directory/libNAME.so`` (or ``output``).

    Raises:
        BuildError: no compiler, no generated C, or a compiler error (its message is included).
    """
    directory = Path(directory)
    manifest = directory / "manifest.json"
    if not manifest.is_file():
        raise BuildError(f"{directory} has no manifest.json; run 'impactgen derive MODEL --out {directory}' first")
    name = json.loads(manifest.read_text())["model"]
    source = directory / f"{name}.c"
    if not source.is_file():
        raise BuildError(f"{source} is missing")
    cc = compiler()
    if cc is None:
        raise BuildError("no C compiler found (set CC or install cc/gcc/clang)")
    out = output or directory / f"lib{name}.so"
    cmd = [cc, *STRICT_FLAGS, *extra_flags, "-fPIC", "-shared", str(source), "-o", str(out), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)} failed:\n{proc.stderr.strip()}")
    if proc.stderr.strip():
        raise BuildError(f"{' '.join(cmd)} printed warnings:\n{proc.stderr.strip()}")
    return out


@dataclass
class CResult:
    """A C call's status and outputs (outputs as NumPy arrays; untouched -> NaN-filled)."""

    status: int
    outputs: dict[str, np.ndarray]
    guard: int | None = None


class CLibrary:
    """A compiled generated library, callable by function name.

    Args:
        directory: the generated directory (with manifest.json).
        library: the shared library (default ``directory/libNAME.so``).
    """

    def __init__(self, directory: Path, library: Path | None = None) -> None:
        directory = Path(directory)
        self.manifest: dict[str, Any] = json.loads((directory / "manifest.json").read_text())
        self.model = self.manifest["model"]
        self.lib = ctypes.CDLL(str(library or directory / f"lib{self.model}.so"))
        self.functions = {f["name"]: f for f in self.manifest["functions"]}

    def call(self, name: str, *args: npt.ArrayLike) -> CResult:
        """Call ``name`` with one array per input; outputs start as NaN so untouched ones show."""
        spec = self.functions[name]
        fn = getattr(self.lib, name)
        fn.restype = ctypes.c_int
        buffers: list[Any] = []
        keep: list[np.ndarray] = []
        for inp, value in zip(spec["inputs"], args, strict=True):
            arr = np.ascontiguousarray(np.asarray(value, dtype=np.float64).reshape(-1))
            if arr.size != inp["size"]:
                raise ValueError(f"{name}: input {inp['name']} needs {inp['size']} values, got {arr.size}")
            keep.append(arr)
            buffers.append(arr.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) if arr.size else None)
        outs = {o["name"]: np.full(o["size"], np.nan) for o in spec["outputs"]}
        for arr in outs.values():
            buffers.append(arr.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        guard = ctypes.c_int(-1)
        multi = bool(spec.get("reports_guard"))
        if multi:
            buffers.append(ctypes.byref(guard))
        status = int(fn(*buffers))
        return CResult(status, outs, guard.value if multi else None)

    def call_batch(self, name: str, *args: npt.ArrayLike) -> tuple[int, dict[str, np.ndarray], np.ndarray]:
        """Call ``name_batch``: per-state inputs as (n, size) arrays, p as one vector."""
        spec = self.functions[name]
        if not spec["batch"]:
            raise ValueError(f"{name} has no batch variant")
        fn = getattr(self.lib, f"{name}_batch")
        fn.restype = ctypes.c_int
        n = None
        buffers: list[Any] = []
        keep: list[np.ndarray] = []
        for inp, value in zip(spec["inputs"], args, strict=True):
            arr = np.ascontiguousarray(np.asarray(value, dtype=np.float64))
            if inp["name"] != "p" and inp["size"]:
                arr = arr.reshape(-1, inp["size"])
                n = arr.shape[0] if n is None else n
                if arr.shape[0] != n:
                    raise ValueError(f"{name}: input {inp['name']} has {arr.shape[0]} rows, expected {n}")
            keep.append(arr)
            buffers.append(arr.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) if arr.size else None)
        assert n is not None
        outs = {o["name"]: np.full((n, o["size"]), np.nan) for o in spec["outputs"]}
        for arr in outs.values():
            buffers.append(arr.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        status = np.zeros(n, dtype=np.intc)
        buffers.append(status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
        first = int(fn(ctypes.c_size_t(n), *buffers))
        return first, outs, status


def poincare_step(lib: CLibrary, reduced: ReducedPoincare, parameters: Sequence[float]) -> Step:
    """The compiled ``<model>_<guard>_poincare`` and ``..._jac_x`` as a :data:`derive.stability.Step`
    on ``reduced``'s state (u = 0), for orbit analysis on the generated code.

    The ctypes signatures and buffers are set up once (a step is two C calls and two
    copies).  A nonzero C status raises :class:`derive.stability.MapFailure` naming it.
    """
    base = f"{lib.model}_{reduced.guard}_poincare"
    if base not in lib.functions:
        raise ValueError(f"the library has no {base} (single-guard section maps only)")
    spec = lib.functions[base]
    if [i["name"] for i in spec["inputs"]] != ["x", "u_prev", "u", "ud", "p"]:
        raise ValueError(f"{base}: unexpected inputs {[i['name'] for i in spec['inputs']]}")
    sizes = {i["name"]: i["size"] for i in spec["inputs"]}
    dptr = ctypes.POINTER(ctypes.c_double)
    fns = [getattr(lib.lib, base), getattr(lib.lib, f"{base}_jac_x")]
    for fn in fns:
        fn.restype = ctypes.c_int
        fn.argtypes = [dptr] * 6
    d = sizes["x"]
    x_in, x_out, j_out = np.zeros(d), np.zeros(d), np.zeros(d * d)
    zeros = [np.zeros(sizes[k]) for k in ("u_prev", "u", "ud")]
    params = np.ascontiguousarray(np.asarray(parameters, dtype=float))
    if params.size != sizes["p"]:
        raise ValueError(f"{base}: expected {sizes['p']} parameters, got {params.size}")

    def ptr(a: np.ndarray) -> Any:
        return a.ctypes.data_as(dptr) if a.size else None

    common = [ptr(x_in), *(ptr(z) for z in zeros), ptr(params)]
    out_value, out_jac = ptr(x_out), ptr(j_out)
    keep = reduced.keep
    idx = np.ix_(keep, keep)
    names = {v: k for k, v in STATUS.items()}

    def step(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x_in[:] = reduced.full(x)
        status = fns[0](*common, out_value)
        if status != 0:
            raise MapFailure(f"{base} returned {names.get(status, status)}")
        status = fns[1](*common, out_jac)
        if status != 0:
            raise MapFailure(f"{base}_jac_x returned {names.get(status, status)}")
        return x_out[keep], j_out.reshape(d, d)[idx]

    step.buffers = (x_in, x_out, j_out, zeros, params)  # type: ignore[attr-defined]  # keep them alive
    return step

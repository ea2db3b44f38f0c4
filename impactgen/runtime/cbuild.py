"""Compile generated C into a shared library and call it through ctypes.

Used by the tests, the benchmarks and ``impactgen build DIR``.  The library's
functions are described by the directory's ``manifest.json``, so a
:class:`CLibrary` can call any generated function by name with NumPy arrays.

**The compile cache.**  A compile whose inputs are identical to an earlier one (the compiler's
path and ``--version``, the flags, the source and every header beside it, by sha256) copies that
compile's library from ``cache_root()/cc/`` (impactgen.runtime.output.cache_root) instead of
running the compiler again: ``impactgen build``, ``impactgen verify`` and the tests compile the
same generated C many times.  Only successful compiles are stored (a failing or warning compile
always runs, and reports), each entry with its sha256, checked before use; an entry whose bytes
changed is compiled again and replaced.  ``IMPACTGEN_CC_CACHE=0`` turns the cache off.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import re
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from derive.stability import MapFailure, ReducedPoincare, Step
from impactgen.runtime.codegen import STATUS
from impactgen.runtime.output import (
    BUILD_MANIFEST,
    GENERATOR,
    OutputError,
    atomic_path,
    cache_root,
    foreign_files,
    locked,
    sha256,
    write_file_atomic,
)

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


#: A model name as the manifest may give it: an identifier, so that it cannot name a path outside DIR.
_MODEL_NAME = re.compile(r"\A[A-Za-z][A-Za-z0-9_]{0,63}\Z")


def manifest_model(directory: Path) -> str:
    """The model name of an ``impactgen derive`` directory, read from its manifest and validated.

    Raises:
        BuildError: no manifest, not JSON, not impactgen's, or a model name that is not an identifier
            (a manifest never makes impactgen read or write outside ``directory``).
    """
    manifest = directory / "manifest.json"
    if not manifest.is_file():
        raise BuildError(f"{directory} has no manifest.json; run 'impactgen derive MODEL --out {directory}' first")
    try:
        data = json.loads(manifest.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise BuildError(f"{manifest} is not a readable JSON manifest ({exc}); rerun 'impactgen derive'") from None
    if not isinstance(data, dict) or data.get("generator") != GENERATOR:
        raise BuildError(f"{manifest} was not written by impactgen derive (no generator 'impactgen')")
    name = data.get("model")
    files = data.get("files")
    if not isinstance(name, str) or not _MODEL_NAME.match(name):
        raise BuildError(f"{manifest}: 'model' must be an identifier naming NAME.c in the directory, got {name!r}")
    if not isinstance(files, dict) or f"{name}.c" not in files:
        raise BuildError(
            f"{manifest} is incomplete: its 'files' table does not list {name}.c; rerun 'impactgen derive'"
        )
    return name


def build(directory: Path, *, extra_flags: Sequence[str] = ("-O2",), output: Path | None = None) -> Path:
    """Compile ``directory/NAME.c`` into ``directory/libNAME.so`` (or ``output``).

    The library built into ``directory`` is recorded with its hash in ``directory/build.json``, so
    that the directory stays recognisably impactgen's output (``impactgen.runtime.output``).

    Raises:
        BuildError: no compiler, no or a bad manifest, no generated C, or a compiler error (its message is included).
    """
    directory = Path(directory)
    name = manifest_model(directory)
    source = directory / f"{name}.c"
    if not source.is_file():
        raise BuildError(f"{source} is missing")
    cc = compiler()
    if cc is None:
        raise BuildError("no C compiler found (set CC or install cc/gcc/clang)")
    if output is not None:
        _compile(cc, source, Path(output), extra_flags)
        return Path(output)
    out = directory / f"lib{name}.so"
    try:
        with locked(directory):
            problems = foreign_files(directory)
            if problems:
                raise BuildError(
                    f"{directory} is not impactgen's unchanged output ({'; '.join(problems[:4])}); "
                    "rerun 'impactgen derive'"
                )
            with atomic_path(out) as tmp:
                _compile(cc, source, tmp, extra_flags)
                record = {
                    "generator": GENERATOR,
                    "generated": "generated by impactgen build; do not edit",
                    "command": [Path(cc).name, *STRICT_FLAGS, *extra_flags, "-fPIC", "-shared", source.name],
                    "files": {out.name: sha256(tmp.read_bytes())},
                }
                write_file_atomic(directory / BUILD_MANIFEST, (json.dumps(record, indent=2) + "\n").encode())
    except OutputError as exc:
        raise BuildError(str(exc)) from None
    return out


def compile_source(source: Path, out: Path, extra_flags: Sequence[str] = ("-O2",)) -> Path:
    """Compile one C translation unit into the shared library ``out`` (strict flags, warnings are errors).

    Raises:
        BuildError: no compiler, or a compiler error or warning (its message is included).
    """
    cc = compiler()
    if cc is None:
        raise BuildError("no C compiler found (set CC or install cc/gcc/clang)")
    _compile(cc, Path(source), Path(out), extra_flags)
    return Path(out)


@functools.cache
def _compiler_identity(cc: str) -> str:
    """The compiler's resolved path and ``--version`` text (a compile-cache key part)."""
    path = shutil.which(cc) or cc
    try:
        version = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        version = ""
    return f"{os.path.realpath(path)}\n{version}"


def _cache_key(cc: str, source: Path, cmd: Sequence[str]) -> str:
    """sha256 over the compiler, the command (flags) and the bytes of the source and of every
    header beside it (a generated NAME.c includes its NAME.h only)."""
    h = hashlib.sha256()
    h.update(_compiler_identity(cc).encode())
    h.update("\0".join(cmd).encode())
    for f in [source, *sorted(source.parent.glob("*.h"))]:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _compile(cc: str, source: Path, out: Path, extra_flags: Sequence[str]) -> None:
    """Compile, or copy the library an identical compile made before (module docstring: the
    compile cache); the cache is best effort: any trouble with it compiles as usual."""
    flags = [*STRICT_FLAGS, *extra_flags, "-fPIC", "-shared"]
    entry: Path | None = None
    if os.environ.get("IMPACTGEN_CC_CACHE", "1") != "0":
        try:
            key = _cache_key(cc, source, [*flags, source.name, "-lm"])
            entry = cache_root() / "cc" / f"{key}.so"
            recorded = entry.with_suffix(".sha256")
            if entry.is_file() and recorded.is_file() and recorded.read_text().strip() == sha256(entry.read_bytes()):
                shutil.copyfile(entry, out)
                return
        except OSError:
            entry = None
    cmd = [cc, *flags, str(source), "-o", str(out), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)} failed:\n{proc.stderr.strip()}")
    if proc.stderr.strip():
        raise BuildError(f"{' '.join(cmd)} printed warnings:\n{proc.stderr.strip()}")
    if entry is not None:
        try:
            entry.parent.mkdir(parents=True, exist_ok=True)
            data = out.read_bytes()
            write_file_atomic(entry, data)
            write_file_atomic(entry.with_suffix(".sha256"), (sha256(data) + "\n").encode())
        except OSError:
            pass


class FlightOptions(ctypes.Structure):
    """``impactgen_flight_options`` of the generated header (the numerical flights' options)."""

    _fields_: ClassVar[list[tuple[str, Any]]] = [
        ("rtol", ctypes.c_double),
        ("atol", ctypes.c_double),
        ("t_max", ctypes.c_double),
        ("max_steps", ctypes.c_long),
        ("h0", ctypes.c_double),
        ("h_max", ctypes.c_double),
    ]

    @classmethod
    def defaults(cls, **changes: float) -> FlightOptions:
        """The header's IMPACTGEN_FLIGHT_OPTIONS_DEFAULT (derive.specs' RK_* constants), with ``changes``."""
        from derive.specs import RK_ATOL, RK_MAX_STEPS, RK_RTOL, RK_T_MAX

        values: dict[str, Any] = {
            "rtol": RK_RTOL,
            "atol": RK_ATOL,
            "t_max": RK_T_MAX,
            "max_steps": RK_MAX_STEPS,
            "h0": 0.0,
            "h_max": 0.0,
        }
        unknown = set(changes) - set(values)
        if unknown:
            raise ValueError(f"unknown flight options {sorted(unknown)}; known: {sorted(values)}")
        values.update(changes)
        return cls(**values)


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
        self.directory = directory
        self.manifest: dict[str, Any] = json.loads((directory / "manifest.json").read_text())
        self.model = self.manifest["model"]
        self.lib = ctypes.CDLL(str(library or directory / f"lib{self.model}.so"))
        self.functions = {f["name"]: f for f in self.manifest["functions"]}

    def call(self, name: str, *args: npt.ArrayLike, options: FlightOptions | None = None) -> CResult:
        """Call ``name`` with one array per input; outputs start as NaN so untouched ones show.
        A numerical flight takes ``options`` (``None``: NULL, the defaults)."""
        spec = self.functions[name]
        if options is not None and not spec.get("options"):
            raise ValueError(f"{name} takes no flight options")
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
        if spec.get("options"):
            buffers.append(ctypes.byref(options) if options is not None else None)
        outs = {o["name"]: np.full(o["size"], np.nan) for o in spec["outputs"]}
        for arr in outs.values():
            buffers.append(arr.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        guard = ctypes.c_int(-1)
        multi = bool(spec.get("reports_guard"))
        if multi:
            buffers.append(ctypes.byref(guard))
        status = int(fn(*buffers))
        return CResult(status, outs, guard.value if multi else None)

    def status_name(self, status: int) -> str:
        """The ABI name of a status (IMPACTGEN_OK, ...), from the library's manifest."""
        names = {int(v): k for k, v in self.manifest["abi"]["status"].items()}
        return names.get(int(status), f"status {status}")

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


class CompiledContact:
    """The generated contact mode of one guard (``NAME_GUARD_contact_force`` and
    ``NAME_GUARD_contact``, derive/specs.py contact_specs), with the interface of
    :class:`derive.contact.ContactMode`: ``force(q, qd, u, p, t)`` and a call that slides to
    lift-off and returns a :class:`derive.contact.ContactResult` whose status names the C status
    (``"liftoff"``, ``"no liftoff"``, ``"not in contact"``, ``"domain: ..."`` for
    IMPACTGEN_DOMAIN, else the ABI name in lower case).

    Args:
        lib: the model's library.
        guard: the guard held.
        t_max: the horizon (``opt.t_max``).
    """

    STATUSES: ClassVar[dict[str, str]] = {
        "IMPACTGEN_OK": "liftoff",
        "IMPACTGEN_NO_LIFTOFF": "no liftoff",
        "IMPACTGEN_NOT_IN_CONTACT": "not in contact",
        "IMPACTGEN_DOMAIN": "domain: off the guard, moving relative to it, or a non-finite flow",
    }

    def __init__(self, lib: CLibrary, guard: str, t_max: float = 50.0) -> None:
        self.lib, self.guard, self.t_max = lib, guard, t_max
        self.force_name = f"{lib.model}_{guard}_contact_force"
        self.flow_name = f"{lib.model}_{guard}_contact"
        if self.flow_name not in lib.functions:
            raise ValueError(f"the library of {lib.model} has no contact mode for guard {guard!r}")
        self.timed = any(a["name"] == "t0" for a in lib.functions[self.flow_name]["inputs"])

    def _time(self, t: float) -> list[list[float]]:
        return [[t]] if self.timed else []

    def force(self, q: npt.ArrayLike, qd: npt.ArrayLike, u: npt.ArrayLike, p: npt.ArrayLike, t: float = 0.0) -> float:
        """lambda at (q, q_dot) (NaN unless IMPACTGEN_OK)."""
        r = self.lib.call(self.force_name, q, qd, u, *self._time(t), p)
        return float(r.outputs["lambda"][0]) if r.status == 0 else float("nan")

    def __call__(
        self, q0: npt.ArrayLike, qd0: npt.ArrayLike, u: npt.ArrayLike, p: npt.ArrayLike, t0: float = 0.0
    ) -> Any:
        from derive.contact import ContactResult

        lam0 = self.force(q0, qd0, u, p, t0)
        opts = FlightOptions.defaults(t_max=self.t_max)
        r = self.lib.call(self.flow_name, q0, qd0, u, *self._time(t0), p, options=opts)
        name = self.lib.status_name(r.status)
        status = self.STATUSES.get(name, name.lower())
        q, qd = np.asarray(q0, dtype=float).reshape(-1), np.asarray(qd0, dtype=float).reshape(-1)
        if name == "IMPACTGEN_OK":
            return ContactResult(status, float(r.outputs["t_lift"][0]), r.outputs["q1"], r.outputs["qd1"], lam0)
        return ContactResult(status, self.t_max if name == "IMPACTGEN_NO_LIFTOFF" else 0.0, q.copy(), qd.copy(), lam0)


@dataclass
class ImpactResult:
    """One step of the compiled impact map (NaN-filled outputs unless status is OK)."""

    status: int
    z: np.ndarray
    t: float
    guard: int
    J_z: np.ndarray | None = None
    J_u: np.ndarray | None = None
    g_t: np.ndarray | None = None


class ImpactMap:
    """The compiled full-state impact map of a model with a numerical flight: ``NAME_impact``,
    ``_impact_jac`` and ``_impact_sequence`` of the generated header (ctypes set up once)."""

    def __init__(self, lib: CLibrary) -> None:
        kinds = {f["kind"] for f in lib.manifest["functions"]}
        if "rk_flight" not in kinds:
            raise ValueError(
                f"{lib.model} has closed-form flights: use its Poincaré maps, not the numerical impact map"
            )
        abi = lib.manifest["abi"]
        self.n, self.nu, self.np = int(abi["NQ"]), int(abi["NU"]), int(abi["NP"])
        #: the full state's size: (q, q_dot), and the time t for a model that reads it (NAME_NZ)
        self.nz = int(abi.get("NZ", 2 * self.n))
        self.lib = lib
        dptr, iptr = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
        opt = ctypes.POINTER(FlightOptions)
        self._value = getattr(lib.lib, f"{lib.model}_impact")
        self._value.restype = ctypes.c_int
        self._value.argtypes = [dptr, dptr, dptr, dptr, opt, ctypes.c_int, dptr, dptr, iptr]
        self._jac = getattr(lib.lib, f"{lib.model}_impact_jac")
        self._jac.restype = ctypes.c_int
        self._jac.argtypes = [dptr, dptr, dptr, dptr, opt, ctypes.c_int, dptr, dptr, dptr, dptr, dptr, iptr]
        self._seq = getattr(lib.lib, f"{lib.model}_impact_sequence")
        self._seq.restype = ctypes.c_int
        self._seq.argtypes = [ctypes.c_size_t, iptr, dptr, dptr, dptr, dptr, opt, dptr, dptr, dptr]

    def status_name(self, status: int) -> str:
        """The ABI name of a status (IMPACTGEN_OK, ...), from the library's manifest."""
        return self.lib.status_name(status)

    def _arrays(self, z: npt.ArrayLike, u: npt.ArrayLike, ud: npt.ArrayLike, p: npt.ArrayLike, rows: int = 1) -> list:
        sizes = {"z": self.nz, "u": rows * self.nu, "ud": rows * self.nu, "p": self.np}
        out = []
        for name, value in (("z", z), ("u", u), ("ud", ud), ("p", p)):
            arr = np.ascontiguousarray(np.asarray(value, dtype=np.float64).reshape(-1))
            if arr.size != sizes[name]:
                raise ValueError(f"{self.lib.model}_impact: {name} needs {sizes[name]} values, got {arr.size}")
            out.append(arr)
        return out

    @staticmethod
    def _ptr(a: np.ndarray) -> Any:
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) if a.size else None

    def __call__(
        self,
        z: npt.ArrayLike,
        u: npt.ArrayLike,
        ud: npt.ArrayLike,
        p: npt.ArrayLike,
        target: int = -1,
        options: FlightOptions | None = None,
        jacobian: bool = False,
    ) -> ImpactResult:
        """One impact: the flight from z to the first guard (``target``: that guard, -1 any), then its reset."""
        ins = self._arrays(z, u, ud, p)
        nz = self.nz
        z_next, t, guard = np.full(nz, np.nan), np.full(1, np.nan), ctypes.c_int(-1)
        opt = ctypes.byref(options) if options is not None else None
        if not jacobian:
            status = self._value(
                *(self._ptr(a) for a in ins), opt, target, self._ptr(z_next), self._ptr(t), ctypes.byref(guard)
            )
            return ImpactResult(int(status), z_next, float(t[0]), guard.value)
        jz, ju, gt = np.full(nz * nz, np.nan), np.full(nz * 2 * self.nu, np.nan), np.full(nz + self.nu, np.nan)
        status = self._jac(
            *(self._ptr(a) for a in ins),
            opt,
            target,
            self._ptr(z_next),
            self._ptr(jz),
            self._ptr(ju),
            self._ptr(t),
            self._ptr(gt),
            ctypes.byref(guard),
        )
        return ImpactResult(
            int(status), z_next, float(t[0]), guard.value, jz.reshape(nz, nz), ju.reshape(nz, 2 * self.nu), gt
        )

    def batch(
        self,
        z: npt.ArrayLike,
        u: npt.ArrayLike,
        ud: npt.ArrayLike,
        p: npt.ArrayLike,
        target: int = -1,
        options: FlightOptions | None = None,
        jacobian: bool = False,
    ) -> list[ImpactResult]:
        """``NAME_impact_batch`` (``jacobian``: ``NAME_impact_jac_batch``) on rows: z (k x NZ), u and
        ud (k x NU); one result per row, each with its own status."""
        nz, nu = self.nz, self.nu
        zs = np.ascontiguousarray(np.asarray(z, dtype=np.float64).reshape(-1, nz))
        k = zs.shape[0]
        us = np.ascontiguousarray(np.asarray(u, dtype=np.float64).reshape(k * nu))
        uds = np.ascontiguousarray(np.asarray(ud, dtype=np.float64).reshape(k * nu))
        ps = np.ascontiguousarray(np.asarray(p, dtype=np.float64).reshape(-1))
        if ps.size != self.np:
            raise ValueError(f"{self.lib.model}_impact_batch: p needs {self.np} values, got {ps.size}")
        dptr, iptr = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)
        opt = ctypes.byref(options) if options is not None else None
        z_next, t = np.full(k * nz, np.nan), np.full(k, np.nan)
        guard, status = np.full(k, -1, dtype=np.intc), np.zeros(k, dtype=np.intc)
        ins = [self._ptr(a) for a in (zs, us, uds, ps)]
        gptr, sptr = guard.ctypes.data_as(iptr), status.ctypes.data_as(iptr)
        if not jacobian:
            fn = getattr(self.lib.lib, f"{self.lib.model}_impact_batch")
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_size_t, dptr, dptr, dptr, dptr, ctypes.POINTER(FlightOptions), ctypes.c_int]
            fn.argtypes += [dptr, dptr, iptr, iptr]
            fn(ctypes.c_size_t(k), *ins, opt, target, self._ptr(z_next), self._ptr(t), gptr, sptr)
            return [
                ImpactResult(int(status[r]), z_next[r * nz : (r + 1) * nz], float(t[r]), int(guard[r]))
                for r in range(k)
            ]
        jz, ju, gt = np.full(k * nz * nz, np.nan), np.full(k * nz * 2 * nu, np.nan), np.full(k * (nz + nu), np.nan)
        fn = getattr(self.lib.lib, f"{self.lib.model}_impact_jac_batch")
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_size_t, dptr, dptr, dptr, dptr, ctypes.POINTER(FlightOptions), ctypes.c_int]
        fn.argtypes += [dptr, dptr, dptr, dptr, dptr, iptr, iptr]
        fn(
            ctypes.c_size_t(k),
            *ins,
            opt,
            target,
            self._ptr(z_next),
            self._ptr(jz),
            self._ptr(ju),
            self._ptr(t),
            self._ptr(gt),
            gptr,
            sptr,
        )
        return [
            ImpactResult(
                int(status[r]),
                z_next[r * nz : (r + 1) * nz],
                float(t[r]),
                int(guard[r]),
                jz[r * nz * nz : (r + 1) * nz * nz].reshape(nz, nz),
                ju[r * nz * 2 * nu : (r + 1) * nz * 2 * nu].reshape(nz, 2 * nu),
                gt[r * (nz + nu) : (r + 1) * (nz + nu)],
            )
            for r in range(k)
        ]

    def sequence(
        self,
        z: npt.ArrayLike,
        guards: Sequence[int],
        u: npt.ArrayLike,
        ud: npt.ArrayLike,
        p: npt.ArrayLike,
        options: FlightOptions | None = None,
        jacobian: bool = True,
    ) -> tuple[int, np.ndarray, np.ndarray | None, float]:
        """k impacts through ``guards`` (-1: any) with k rows of (u, ud): (status, z_final, J_z, total time)."""
        k = len(guards)
        ins = self._arrays(z, u, ud, p, rows=k)
        nz = self.nz
        g = np.ascontiguousarray(np.asarray(guards, dtype=np.intc))
        z_final, t = np.full(nz, np.nan), np.full(1, np.nan)
        jz = np.full(nz * nz, np.nan) if jacobian else np.zeros(0)
        status = self._seq(
            ctypes.c_size_t(k),
            g.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
            *(self._ptr(a) for a in ins),
            ctypes.byref(options) if options is not None else None,
            self._ptr(z_final),
            self._ptr(jz) if jacobian else None,
            self._ptr(t),
        )
        return int(status), z_final, jz.reshape(nz, nz) if jacobian else None, float(t[0])


class CompiledPoincare:
    """The compiled ``<model>_<guard>_poincare`` family on ``reduced``'s state (u = 0), for orbit
    analysis and simulation on the generated code.

    * :meth:`value`: the map alone (``_poincare``);
    * :meth:`step`: the map and its Jacobian, a :data:`derive.stability.Step` (``_poincare_step``,
      the fused value and Jacobians, when the library has it; else ``_poincare`` and ``_jac_x``);
    * :meth:`iterate`: k steps in one C call (``_poincare_n``), value only: a Python loop over
      :meth:`step` pays a ctypes round trip and a Jacobian per step (docs/benchmarks.md,
      "Python API over map steps").

    The ctypes signatures and buffers are set up once.  A nonzero C status raises
    :class:`derive.stability.MapFailure` naming it (:meth:`iterate` returns it instead).
    """

    def __init__(self, lib: CLibrary, reduced: ReducedPoincare, parameters: Sequence[float]) -> None:
        base = f"{lib.model}_{reduced.guard}_poincare"
        if base not in lib.functions:
            raise ValueError(f"the library has no {base} (single-guard section maps only)")
        spec = lib.functions[base]
        if [i["name"] for i in spec["inputs"]] != ["x", "u_prev", "u", "ud", "p"]:
            raise ValueError(f"{base}: unexpected inputs {[i['name'] for i in spec['inputs']]}")
        self.name = base
        self.lib = lib
        self.reduced = reduced
        sizes = {i["name"]: i["size"] for i in spec["inputs"]}
        self.nu = sizes["u"]
        dptr = ctypes.POINTER(ctypes.c_double)
        self._value = getattr(lib.lib, base)
        self._jac = getattr(lib.lib, f"{base}_jac_x")
        for fn in (self._value, self._jac):
            fn.restype = ctypes.c_int
            fn.argtypes = [dptr] * 6
        self._fused = None
        fused = lib.functions.get(f"{base}_step")
        if fused is not None and [o["name"] for o in fused["outputs"]] == ["x_next", "J_x", "J_u", "t_return", "g"]:
            self._fused = getattr(lib.lib, f"{base}_step")
            self._fused.restype = ctypes.c_int
            self._fused.argtypes = [dptr] * 10
            self._fused_out = [np.zeros(o["size"]) for o in fused["outputs"]]
        self._n = getattr(lib.lib, f"{base}_n") if spec.get("iterate") else None
        if self._n is not None:
            self._n.restype = ctypes.c_int
            self._n.argtypes = [
                ctypes.c_size_t,
                *([dptr] * 5),
                dptr,
                ctypes.POINTER(ctypes.c_size_t),
            ]
        d = sizes["x"]
        self.dim = d
        self._x_in, self._x_out, self._j_out = np.zeros(d), np.zeros(d), np.zeros(d * d)
        self._zeros = [np.zeros(sizes[k]) for k in ("u_prev", "u", "ud")]
        self._params = np.ascontiguousarray(np.asarray(parameters, dtype=float))
        if self._params.size != sizes["p"]:
            raise ValueError(f"{base}: expected {sizes['p']} parameters, got {self._params.size}")
        self._common = [self._ptr(self._x_in), *(self._ptr(z) for z in self._zeros), self._ptr(self._params)]
        self._x_out_p, self._j_out_p = self._ptr(self._x_out), self._ptr(self._j_out)
        self._fused_p = [self._ptr(o) for o in self._fused_out] if self._fused is not None else []
        self._keep = reduced.keep
        self._idx = np.ix_(reduced.keep, reduced.keep)
        self._names = {v: k for k, v in STATUS.items()}

    @staticmethod
    def _ptr(a: np.ndarray) -> Any:
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) if a.size else None

    def status_name(self, status: int) -> str:
        return self._names.get(status, str(status))

    def value(self, x: np.ndarray) -> np.ndarray:
        """P(x) on the reduced state."""
        self._x_in[:] = self.reduced.full(x)
        status = self._value(*self._common, self._x_out_p)
        if status != 0:
            raise MapFailure(f"{self.name} returned {self.status_name(status)}")
        return self._x_out[self._keep]

    def step(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P(x), DP(x)) on the reduced state."""
        self._x_in[:] = self.reduced.full(x)
        d = self.dim
        if self._fused is not None:
            outs = self._fused_out
            status = self._fused(*self._common, *self._fused_p)
            if status != 0:
                raise MapFailure(f"{self.name}_step returned {self.status_name(status)}")
            return outs[0][self._keep].copy(), outs[1].reshape(d, d)[self._idx]
        status = self._value(*self._common, self._x_out_p)
        if status != 0:
            raise MapFailure(f"{self.name} returned {self.status_name(status)}")
        status = self._jac(*self._common, self._j_out_p)
        if status != 0:
            raise MapFailure(f"{self.name}_jac_x returned {self.status_name(status)}")
        return self._x_out[self._keep].copy(), self._j_out.reshape(d, d)[self._idx]

    def iterate(self, x0: np.ndarray, k: int) -> tuple[np.ndarray, str | None]:
        """x0 and up to k further states (rows), and None or the failing step's message."""
        if k < 0:
            raise ValueError(f"the number of steps must be >= 0, got {k}")
        x_in = np.ascontiguousarray(self.reduced.full(np.asarray(x0, dtype=float)))
        if self._n is None or k == 0:
            rows = [np.asarray(x0, dtype=float)]
            for j in range(k):
                try:
                    rows.append(self.value(rows[-1]))
                except MapFailure as exc:
                    return np.array(rows), f"step {j + 1}: {exc}"
            return np.array(rows), None
        traj = np.zeros((k, self.dim))
        ctrl = np.zeros(k * self.nu)
        steps = ctypes.c_size_t(0)
        status = self._n(
            ctypes.c_size_t(k),
            self._ptr(x_in),
            self._ptr(self._zeros[0]),
            self._ptr(ctrl),
            self._ptr(ctrl),
            self._ptr(self._params),
            self._ptr(traj),
            ctypes.byref(steps),
        )
        m = int(steps.value)
        states = np.vstack([np.asarray(x0, dtype=float)[None, :], traj[:m][:, self._keep]])
        if status != 0:
            return states, f"step {m + 1}: {self.name} returned {self.status_name(status)}"
        return states, None


def poincare_step(lib: CLibrary, reduced: ReducedPoincare, parameters: Sequence[float]) -> Step:
    """The compiled map and its Jacobian as a :data:`derive.stability.Step` (:class:`CompiledPoincare`)."""
    return CompiledPoincare(lib, reduced, parameters).step

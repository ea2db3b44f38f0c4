"""The Python API on the compiled generated code: built once per model and cached.

:func:`poincare_step` is :func:`derive.orbits.poincare_step` (the uncontrolled Poincaré map
of paper 1 §VI and paper 2 eqs. (2)-(3) on a reduced section state) evaluated by the
model's generated C when a C compiler is present: the map and its Jacobian by
``NAME_GUARD_poincare_step`` (value and Jacobians fused), simulations by
``NAME_GUARD_poincare_n`` (k steps in one call, no Jacobian); for numerically integrated
flights, by the compiled full-state impact map ``NAME_impact_jac`` lifted from and reduced to
the section state; the symbolic/NumPy map otherwise (``backend="python"``, or no compiler,
or a model or section the generated code does not cover: guard sequences, numerically
integrated models above derive.specs.IMPACT_MAP_MAX_N coordinates).  The result says which
(``ReducedPoincare.backend``).

:func:`library` renders, compiles and caches a model's library.  The cache key is the
model's hash (``ImpactModel.hash``) and a fingerprint of the generator itself (the sources
of ``derive``, ``impactgen.runtime.codegen`` and ``templates``), so a changed model or a changed
impactgen never reuses stale code.  The cache lives in ``$IMPACTGEN_CACHE``, else
``$XDG_CACHE_HOME/impactgen``, else ``~/.cache/impactgen``; each entry is an ordinary
impactgen output directory (written atomically under its lock by
:func:`impactgen.runtime.output.write_atomic`, built by :func:`impactgen.runtime.cbuild.build`), so
concurrent users of one cache never see half a library, and a directory someone else
changed is refused, never overwritten.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from derive.errors import UnsupportedModelError
from derive.model import ImpactModel
from derive.orbits import ReducedPoincare
from derive.orbits import poincare_step as python_poincare_step
from derive.return_maps import FullSection
from impactgen.runtime.cache import cache_root, generator_fingerprint

if TYPE_CHECKING:
    from impactgen.runtime.cbuild import CLibrary, CompiledContact, ImpactMap

ROOT = Path(__file__).resolve().parents[2]
BACKENDS = ("auto", "c", "python")
#: How long :func:`library` waits for another process writing the same cache entry (seconds).
LOCK_WAIT = 600.0
#: impactgen.runtime.output's message for a directory another process holds.
BUSY = "is being written by another impactgen process"


class CompiledUnavailable(Exception):
    """``backend="c"`` was asked for and the compiled code cannot serve (one line: why)."""


def cache_dir(model: ImpactModel) -> Path:
    """The model's entry in the cache."""
    key = hashlib.sha256(f"{model.hash}:{generator_fingerprint()}".encode()).hexdigest()[:20]
    return cache_root() / f"{model.name}-{key}"


def _cached(directory: Path, model: ImpactModel) -> bool:
    from impactgen.runtime.output import foreign_files

    lib = directory / f"lib{model.name}.so"
    try:
        manifest = json.loads((directory / "manifest.json").read_text())
    except (OSError, ValueError):
        return False
    return manifest.get("model_hash") == model.hash and lib.is_file() and not foreign_files(directory)


def library(model: ImpactModel, directory: Path | None = None) -> CLibrary:
    """The model's compiled library (impactgen.runtime.cbuild.CLibrary), from the cache or built into it.

    Raises:
        CompiledUnavailable: no C compiler, impactgen generates no code for this model, the
            code does not compile, or the cache entry is not impactgen's unchanged output.
    """
    from impactgen.runtime import codegen
    from impactgen.runtime.cbuild import BuildError, CLibrary, build, compiler
    from impactgen.runtime.output import OutputError

    if compiler() is None:
        raise CompiledUnavailable("no C compiler (cc, gcc or clang on PATH, or $CC)")
    out = cache_dir(model) if directory is None else Path(directory)
    files = None
    deadline = time.monotonic() + LOCK_WAIT
    while not _cached(out, model):
        if files is None:
            try:
                files = codegen.render(model)
            except UnsupportedModelError as exc:
                raise CompiledUnavailable(f"impactgen generates no code for this model: {exc.message}") from None
        try:
            codegen.write_atomic(files, out)
            build(out)
        except (OutputError, BuildError, OSError) as exc:
            if BUSY in str(exc) and time.monotonic() < deadline:
                time.sleep(0.2)  # another process is writing this entry: wait for it, then look again
                continue
            raise CompiledUnavailable(f"cannot build the compiled model in {out}: {exc}") from None
    return CLibrary(out)


def poincare_step(
    model: ImpactModel,
    sequence: Sequence[str] | None = None,
    drop_cyclic: bool = True,
    parameters: Sequence[float] | None = None,
    eliminate: str | None = None,
    backend: str = "auto",
) -> ReducedPoincare:
    """:func:`derive.orbits.poincare_step` on the compiled code where it can (module docstring).

    ``backend``: ``"auto"`` (compiled when possible, else the Python map), ``"c"`` (compiled or
    :class:`CompiledUnavailable`), ``"python"`` (the symbolic/NumPy map).
    """
    _check_backend(backend)
    reduced = python_poincare_step(model, sequence, drop_cyclic, parameters, eliminate)
    if backend == "python":
        return reduced
    try:
        return compiled_section(model, reduced, parameters)
    except CompiledUnavailable:
        if backend == "c":
            raise
        return reduced


def compiled_section(
    model: ImpactModel, reduced: ReducedPoincare, parameters: Sequence[float] | None = None
) -> ReducedPoincare:
    """``reduced`` with its step, value and simulation on the compiled code.

    Raises:
        CompiledUnavailable: as :func:`library`, or the section is not one the generated code
            has (a sequence of guards; a numerically integrated flight without an impact map).
            Numerically integrated flights are served by the compiled full-state impact map
            (:func:`_impact_map_section`).
    """
    from impactgen.runtime.cbuild import CompiledPoincare

    if reduced.sequence != [reduced.guard]:
        raise CompiledUnavailable(
            f"the generated code has single-impact maps only, not the sequence {reduced.sequence}"
        )
    name = f"{model.name}_{reduced.guard}_poincare"
    lib = library(model)
    if lib.manifest.get("model_hash") != model.hash:
        raise CompiledUnavailable(f"{lib.directory} holds another model")
    if name not in lib.functions:
        # A numerically integrated flight: the section map is the compiled full-state impact map,
        # lifted from and reduced to the section state.
        return _impact_map_section(model, reduced, impact_map(model), parameters)
    cp = CompiledPoincare(lib, reduced, model.parameter_values if parameters is None else parameters)
    return replace(reduced, step=cp.step, value=cp.value, iterate=cp.iterate, backend="c")


def _impact_map_section(
    model: ImpactModel, reduced: ReducedPoincare, compiled: ImpactMap, parameters: Sequence[float] | None
) -> ReducedPoincare:
    """``reduced``'s step and value on the compiled impact map ``NAME_impact_jac`` of a numerically
    integrated model: x -> z = lift(x) (the section's eliminated coordinate solved from its guard)
    -> the flight to the section guard (another guard first: IMPACTGEN_OTHER_GUARD, a
    :class:`derive.stability.MapFailure`) and its reset -> the section components of z', with
    dx'/dx = S J_z dlift/dx (S selects the section state's components of z).  The flight's
    horizon is the Python map's (``t_max``)."""
    import numpy as np

    from derive.stability import MapFailure
    from impactgen.runtime.cbuild import FlightOptions

    pm = reduced.poincare
    target = [g.name for g in model.guards].index(reduced.guard)
    p = np.asarray(model.parameter_values if parameters is None else parameters, dtype=float)
    zero = np.zeros(len(model.controls))
    options = FlightOptions.defaults(t_max=pm.flight.t_max)
    rows = pm.section_components  # the section state's components of z
    keep = reduced.keep
    idx = np.ix_(keep, keep)

    relabeled = pm.section_relabeled
    n = len(model.coordinates)
    if relabeled:
        try:
            pm.unrelabel(np.zeros(n), p)
        except UnsupportedModelError as exc:  # a position map that is not affine
            raise CompiledUnavailable(str(exc)) from None

    def call(x: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        xs = reduced.full(np.asarray(x, dtype=float).reshape(-1))
        z = pm.lift(xs, zero, p)
        if relabeled:  # x holds the impact configuration on the guard: the flight starts from R(q)
            z, dr_on = pm.relabel_start(z, p)
        if pm.timed:  # the full state (q, q_dot, t): the section state ends with the impact's phase
            z = np.concatenate([z, xs[-1:]])
        res = compiled(z, zero, zero, p, target=target, options=options, jacobian=jacobian)
        if res.status != 0:
            raise MapFailure(f"{compiled.status_name(res.status)} (the compiled impact map, {model.name}_impact)")
        z_next = np.array(res.z, dtype=float)
        if relabeled:  # back to the impact configuration, q = R^-1(q+) (the velocities stay relabelled)
            z_next[:n], a_inv = pm.unrelabel(z_next[:n], p)
        nxt = z_next[rows]
        if pm.timed:
            nxt[-1] = pm.phase(float(nxt[-1]), p)
        x_next = nxt[keep]
        if not jacobian:
            return x_next, None
        assert res.J_z is not None
        dz_dx = pm.lift_jacobian(xs, zero, p)
        jz = np.array(res.J_z, dtype=float)
        if relabeled:
            dz_dx[:n] = dr_on @ dz_dx[:n]
            jz[:n] = a_inv @ jz[:n]
        if pm.timed:
            dz_dx = np.vstack([dz_dx, np.eye(1, pm.dim, pm.dim - 1)])
        jac = jz[rows, :] @ dz_dx
        return x_next, jac[idx]

    def step(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x_next, jac = call(x, True)
        assert jac is not None
        return x_next, jac

    def value(x: np.ndarray) -> np.ndarray:
        return call(x, False)[0]

    return replace(reduced, step=step, value=value, iterate=None, backend="c")


def full_section(
    model: ImpactModel,
    sequence: Sequence[str] | None = None,
    drop_cyclic: bool = True,
    parameters: Sequence[float] | None = None,
    t_max: float = 50.0,
    backend: str = "auto",
) -> FullSection:
    """:class:`derive.return_maps.FullSection` (the full-state impact map) on the compiled impact map
    ``NAME_impact_jac`` of a numerically integrated model where it can (``backend`` as in
    :func:`poincare_step`; ``section.compiled`` says which path serves).  Closed-form models have no
    compiled full-state map and keep the Python one."""
    from impactgen.runtime.cbuild import FlightOptions

    _check_backend(backend)
    section = FullSection(model, sequence, drop_cyclic, parameters, t_max)
    if backend == "python":
        return section
    try:
        compiled = impact_map(model)
    except CompiledUnavailable:
        if backend == "c":
            raise
        return section
    options = FlightOptions.defaults(t_max=t_max)  # the same horizon as the Python flight

    def on_horizon(z: Any, u: Any, ud: Any, p: Any, target: int = -1, jacobian: bool = False) -> Any:
        return compiled(z, u, ud, p, target=target, options=options, jacobian=jacobian)

    on_horizon.status_name = compiled.status_name  # type: ignore[attr-defined]
    section.use_compiled(on_horizon)
    return section


def impact_map(model: ImpactModel) -> ImpactMap:
    """The compiled full-state impact map (``NAME_impact``, ``_impact_jac``) of a numerically
    integrated model.

    Raises:
        CompiledUnavailable: as :func:`library`, or the generated code has no impact map
            (closed-form flights, or more coordinates than derive.specs.IMPACT_MAP_MAX_N).
    """
    from impactgen.runtime.cbuild import ImpactMap

    lib = library(model)
    if not any(f["kind"] == "rk_flight" and f.get("impact_map") for f in lib.manifest["functions"]):
        raise CompiledUnavailable(
            "the generated code has no full-state impact map for this model "
            "(closed-form flights, or more coordinates than derive.specs.IMPACT_MAP_MAX_N)"
        )
    return ImpactMap(lib)


def contact_mode(model: ImpactModel, guard: str, t_max: float = 50.0) -> CompiledContact:
    """The compiled contact mode of one guard (``NAME_GUARD_contact_force`` and ``_contact``:
    the guard held, the normal force lambda, the constrained flow to lift-off), with the interface
    of :class:`derive.contact.ContactMode`; pass ``lambda g: contact_mode(model, g)`` to
    :func:`derive.contact.simulate` to run its contact phases in C.

    Raises:
        CompiledUnavailable: as :func:`library`.
        ValueError: the model has no guard of that name.
    """
    from impactgen.runtime.cbuild import CompiledContact

    if guard not in [g.name for g in model.guards]:
        raise ValueError(f"{model.name} has no guard {guard!r} (guards: {', '.join(g.name for g in model.guards)})")
    return CompiledContact(library(model), guard, t_max)


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")

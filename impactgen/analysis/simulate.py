"""``impactgen simulate`` and its Python API (issue 17 §1): a hybrid run through flights and impacts.

:func:`simulate` flies and resets impact after impact with the model's generated, compiled code
(``NAME_flight``, the first guard reached, closed-form or DOP853; ``NAME_GUARD_reset``, paper 1
eqs. (4), (5)/(10), (9)-(10) and Newton's law), or with the Python maps (derive.poincare
FlightEvaluator, derive.evaluate ResetEvaluator) where no compiler is present or on request, and
records a :class:`Trajectory`:

* samples (t, q, q_dot) along every flight, ``samples_per_flight`` per flight from its start to
  the hit (the closed form q0 + q_dot0 t + a t^2 / 2 for ballistic flights, SciPy's DOP853 at
  rtol = atol = 1e-12 through the flight's known duration otherwise; the last sample is the hit
  state the flight returned), with the energy E = T + V at each;
* an event table: per impact its time, guard, status, the pre-impact state (q, q_dot^-), the
  post-impact state (q^+ = R(q) after a position map, q_dot^+) and the generalised impulse
  M(q) (q_dot^+ - q_dot^-) (before any relabelling); with ``through_contact``, also the Zeno
  accumulations (extrapolated, derive.return_maps.zeno_estimate) and the lift-offs of the
  contact mode (derive.contact, the generated ``NAME_GUARD_contact`` where compiled).

The run ends with a named reason (:data:`ENDINGS`): the impact budget, the time budget, a Zeno
accumulation (its time extrapolated from the geometric gaps; with ``through_contact`` the state
too, and the run goes on in the contact mode), persistent contact, no further impact, a grazing
contact, a simultaneous impact (the stacked law of derive_simultaneous_reset is not applied here
yet, in either backend), or a domain error (the flight's or the reset's message).
"""

from __future__ import annotations

import io
import json
import math
import os
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from derive.errors import ModelError
from derive.model import ImpactModel

#: The reasons a run ends.
ENDINGS = (
    "impact budget",
    "time budget",
    "zeno accumulation",
    "persistent contact",
    "no further impact",
    "grazing contact",
    "simultaneous impact",
    "domain error",
)
#: Bounds on the work one call can ask for.
MAX_IMPACTS = 1_000_000
MAX_SAMPLES = 10_000
MAX_TIME = 1e6
#: The samples a run may write, in bytes (impacts x samples per flight x the row of t, q, q_dot and E,
#: 8 bytes each), checked before the run starts (issue 33 §1).
MAX_OUTPUT_BYTES = 256 * 2**20
#: A gap between impacts below ZENO_GAP (1 + t) in a geometrically shrinking sequence is an accumulation.
ZENO_GAP = 1e-4
FORMATS = ("csv", "npz", "parquet")
#: An event's state columns, in the table's order.
_STATES = ("q_minus", "qd_minus", "q_plus", "qd_plus", "impulse")


class SimulationError(ModelError):
    """Bad arguments to :func:`simulate` (the message names the argument)."""


@dataclass
class Ending:
    """Why a run ended: ``kind`` one of :data:`ENDINGS`, a message, and the time."""

    kind: str
    message: str
    t: float


@dataclass
class Trajectory:
    """A simulated hybrid run (:func:`simulate`).

    Attributes:
        model: the model's name; coordinates: its coordinate names.
        t, q, qd, energy, flight: the samples: times (K), configurations and velocities (K x n),
            E = T + V (K), and the index of the flight each sample belongs to (K; -1 for the samples
            of a contact phase, ``through_contact``).
        events: one dict per event, in order: ``kind`` (impact, accumulation, liftoff), ``t``,
            ``guard``, ``status``, ``q_minus``, ``qd_minus``, ``q_plus``, ``qd_plus``, ``impulse``
            (lists; NaN-free: an accumulation or a lift-off has no impulse, and records zeros).
        ending: why the run ended.
        backend: ``"c"`` (the generated code, compiled) or ``"python"``.
        parameters: the parameter values by name; controls: the controls held.
    """

    model: str
    coordinates: list[str]
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    energy: np.ndarray
    flight: np.ndarray
    events: list[dict[str, Any]]
    ending: Ending
    backend: str
    parameters: dict[str, float]
    controls: list[float] = field(default_factory=list)
    period: float | None = None  # the declared period of the time dependence, if any

    def impact_times(self) -> np.ndarray:
        return np.array([e["t"] for e in self.events if e["kind"] == "impact"])

    # -- tables
    def sample_columns(self) -> list[str]:
        return ["t", "flight", *self.coordinates, *(f"{c}_dot" for c in self.coordinates), "energy"]

    def sample_table(self) -> np.ndarray:
        return np.column_stack([self.t, self.flight, self.q, self.qd, self.energy])

    def event_columns(self) -> list[str]:
        n = self.coordinates
        return [
            "index",
            "kind",
            "t",
            "guard",
            "status",
            *(f"{c}_minus" for c in n),
            *(f"{c}_dot_minus" for c in n),
            *(f"{c}_plus" for c in n),
            *(f"{c}_dot_plus" for c in n),
            *(f"impulse_{c}" for c in n),
        ]

    def event_rows(self) -> list[list[Any]]:
        return [
            [k, e["kind"], e["t"], e["guard"], e["status"], *(v for key in _STATES for v in e[key])]
            for k, e in enumerate(self.events)
        ]

    def metadata(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "backend": self.backend,
            "parameters": self.parameters,
            "controls": self.controls,
            "coordinates": self.coordinates,
            "period": self.period,
            "ending": {"kind": self.ending.kind, "message": self.ending.message, "t": self.ending.t},
            "samples": int(self.t.size),
            "impacts": int(sum(e["kind"] == "impact" for e in self.events)),
            "events": len(self.events),
        }

    # -- files
    def files(self, fmt: str = "csv") -> dict[str, bytes]:
        """The run as files (relative name -> content): ``samples`` and ``events`` tables in ``fmt``
        (csv, npz or parquet) and ``run.json`` (the metadata and the ending)."""
        if fmt not in FORMATS:
            raise SimulationError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        meta = (json.dumps(self.metadata(), indent=2) + "\n").encode()
        if fmt == "csv":
            return {
                "samples.csv": _csv(self.sample_columns(), self.sample_table().tolist()),
                "events.csv": _csv(self.event_columns(), self.event_rows()),
                "run.json": meta,
            }
        if fmt == "npz":
            buf = io.BytesIO()
            np.savez(
                buf,
                t=self.t,
                q=self.q,
                qd=self.qd,
                energy=self.energy,
                flight=self.flight,
                event_t=np.array([e["t"] for e in self.events], dtype=float),
                event_kind=np.array([e["kind"] for e in self.events], dtype=str),
                event_guard=np.array([e["guard"] for e in self.events], dtype=str),
                event_q_minus=np.array([e["q_minus"] for e in self.events], dtype=float).reshape(
                    -1, len(self.coordinates)
                ),
                event_qd_minus=np.array([e["qd_minus"] for e in self.events], dtype=float).reshape(
                    -1, len(self.coordinates)
                ),
                event_q_plus=np.array([e["q_plus"] for e in self.events], dtype=float).reshape(
                    -1, len(self.coordinates)
                ),
                event_qd_plus=np.array([e["qd_plus"] for e in self.events], dtype=float).reshape(
                    -1, len(self.coordinates)
                ),
                event_impulse=np.array([e["impulse"] for e in self.events], dtype=float).reshape(
                    -1, len(self.coordinates)
                ),
            )
            return {"trajectory.npz": buf.getvalue(), "run.json": meta}
        samples, events = self.to_dataframe()
        out = {"run.json": meta}
        for name, frame in (("samples", samples), ("events", events)):
            buf = io.BytesIO()
            try:
                frame.to_parquet(buf, index=False)
            except ImportError as exc:
                raise SimulationError(f"parquet output needs pyarrow (pip install pyarrow): {exc}") from None
            out[f"{name}.parquet"] = buf.getvalue()
        return out

    def write(self, out: str | Path, fmt: str = "csv") -> list[str]:
        """Write :meth:`files` as the directory ``out`` (impactgen's atomic output: a directory that
        is not impactgen's is refused, never changed)."""
        from impactgen.runtime.output import with_manifest, write_atomic

        return write_atomic(with_manifest(self.files(fmt), content="impactgen simulate trajectory"), out)

    def to_csv(self, out: str | Path) -> list[str]:
        """:meth:`write` in CSV: ``out/samples.csv``, ``out/events.csv`` and ``out/run.json``."""
        return self.write(out, "csv")

    def to_dataframe(self) -> tuple[Any, Any]:
        """(samples, events) as pandas DataFrames (pandas is optional)."""
        try:
            import pandas as pd
        except ImportError:
            raise SimulationError("to_dataframe needs pandas (pip install pandas)") from None
        samples = pd.DataFrame(self.sample_table(), columns=self.sample_columns())
        events = pd.DataFrame(self.event_rows(), columns=self.event_columns())
        return samples, events

    def plot(self, path: str | Path | None = None) -> Any:
        """The configuration and the energy against time and, with impacts, the post-impact states
        (a model with a declared period: the impact phase t mod T against the first velocity, the
        classic bouncing-ball section; else the first coordinate against the first velocity), drawn
        with matplotlib (the optional ``plot`` extra) in impactgen's deterministic style; saved to
        ``path`` (.png or .svg) when given; returns the figure."""
        try:
            from impactgen.analysis.figures import figure_style, save_figure

            with figure_style():
                import matplotlib.pyplot as plt

                fig = self._draw(plt)
                data = save_figure(fig, "svg" if str(path).endswith(".svg") else "png") if path is not None else None
        except (ImportError, RuntimeError) as exc:
            raise SimulationError(f"plot needs matplotlib (pip install 'impactgen[plot]'): {exc}") from None
        if path is not None and data is not None:
            from impactgen.runtime.output import write_file_atomic

            target = check_figure_path(path)
            write_file_atomic(target, data)
        return fig

    def _draw(self, plt: Any) -> Any:
        impacts = [e for e in self.events if e["kind"] == "impact"]
        rows = 3 if impacts else 2
        fig, axes = plt.subplots(rows, 1, figsize=(7.0, 2.4 * rows))
        ax_q, ax_e = axes[0], axes[1]
        for i, name in enumerate(self.coordinates):
            ax_q.plot(self.t, self.q[:, i], label=name, lw=1.0)
        for e in impacts:
            ax_q.axvline(e["t"], color="0.85", lw=0.5, zorder=0)
        ax_q.set_ylabel("q")
        ax_q.legend(loc="best", fontsize="small")
        ax_e.plot(self.t, self.energy, lw=1.0, color="k")
        ax_e.set_ylabel("E = T + V")
        ax_e.set_xlabel("t")
        ax_q.set_title(f"{self.model}: {self.ending.kind}")
        if impacts:
            ax_s = axes[2]
            v = [e["qd_plus"][0] for e in impacts]
            if self.period:
                x = [(e["t"] % self.period) / self.period for e in impacts]
                ax_s.set_xlabel("impact phase (t mod T) / T")
                ax_s.set_xlim(0.0, 1.0)
            else:
                x = [e["q_plus"][0] for e in impacts]
                ax_s.set_xlabel(f"{self.coordinates[0]} after the impact")
            ax_s.scatter(x, v, s=8, c=np.arange(len(v)), cmap="viridis")
            ax_s.set_ylabel(f"{self.coordinates[0]}_dot after the impact")
        fig.tight_layout()
        return fig


def check_figure_path(path: str | Path) -> Path:
    """``path`` as a Path, or a SimulationError when a file is there that impactgen did not write
    (impactgen never overwrites it)."""
    target = Path(path)
    if target.exists() and not _is_our_figure(target):
        raise SimulationError(
            f"{target} exists and is not a figure impactgen wrote; impactgen does not overwrite it (choose another file)"
        )
    # the directory must be able to take it, checked before anything is drawn (issue 33 §3)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        what = "does not exist" if not parent.exists() else "is not a directory"
        raise SimulationError(f"{target}: cannot write the figure there: {parent} {what}")
    resolved = parent.resolve()
    if (
        resolved == Path("/proc")
        or Path("/proc") in resolved.parents
        or resolved == Path("/sys")
        or Path("/sys") in resolved.parents
    ):
        raise SimulationError(f"{target}: cannot write the figure there: {parent} is a pseudo file system")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SimulationError(f"{target}: cannot write the figure there: {parent} is not writable")
    return target


def _is_our_figure(path: Path) -> bool:
    """Whether ``path`` is a figure impactgen saved (impactgen.analysis.figures.save_figure's metadata: a
    PNG whose Software text is impactgen, an SVG whose creator is), so that it may be replaced."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    if head.startswith(b"\x89PNG"):
        return b"Software\x00impactgen" in head
    return head.lstrip().startswith(b"<?xml") and b"<dc:title>impactgen</dc:title>" in head


def _csv(columns: Sequence[str], rows: Sequence[Sequence[Any]]) -> bytes:
    def cell(v: Any) -> str:
        if isinstance(v, float | np.floating):
            return repr(float(v))
        return str(v)

    lines = [",".join(columns)] + [",".join(cell(v) for v in row) for row in rows]
    return ("\n".join(lines) + "\n").encode()


# ------------------------------------------------------------------ the run


#: The Python maps' statuses by the ABI's names (derive.evaluate, derive.poincare).
_PY_STATUS = {0: "OK", 1: "NO_IMPACT", 2: "DOMAIN", 3: "GRAZING", 4: "OTHER_GUARD", 5: "CONTACT", 6: "SIMULTANEOUS"}


class _Python:
    """The Python maps (derive.poincare.FlightEvaluator, derive.evaluate.ResetEvaluator)."""

    name = "python"

    def __init__(self, model: ImpactModel, p: np.ndarray) -> None:
        from derive.evaluate import ResetEvaluator
        from derive.impact import derive_reset
        from derive.poincare import FlightEvaluator

        self.fe = FlightEvaluator(model)
        self.resets = {g.name: ResetEvaluator(derive_reset(model, g.name), p) for g in model.guards}

    def fly(
        self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, p: np.ndarray, t: float, horizon: float, leaving: bool
    ) -> tuple[str, str, float, np.ndarray | None, np.ndarray | None, str | None]:
        self.fe.t_max = horizon
        fl = self.fe(q, qd, u, p, t0=t, leaving=leaving)
        return _PY_STATUS.get(fl.status, str(fl.status)), fl.message, fl.t or 0.0, fl.q, fl.qd, fl.guard

    def reset(
        self, guard: str, q: np.ndarray, qd: np.ndarray, u: np.ndarray, p: np.ndarray, t: float
    ) -> tuple[str, str, np.ndarray | None]:
        r = self.resets[guard](q, qd, u, np.zeros_like(u), p, t=t)
        return _PY_STATUS.get(r.status, str(r.status)), r.message, r.qd_plus


class _Compiled:
    """The generated C (``NAME_flight``, ``NAME_GUARD_reset``), compiled and cached."""

    name = "c"

    def __init__(self, model: ImpactModel, lib: Any) -> None:
        self.lib, self.model = lib, model
        self.flight = f"{model.name}_flight"
        self.numeric = bool(lib.functions[self.flight].get("options"))
        self.timed = model.time is not None
        self.guards = [g.name for g in model.guards]

    def fly(
        self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, p: np.ndarray, t: float, horizon: float, leaving: bool
    ) -> tuple[str, str, float, np.ndarray | None, np.ndarray | None, str | None]:
        from impactgen.runtime.cbuild import FlightOptions

        del leaving  # (the caller flies a lift-off's first flight in Python)
        opts = FlightOptions.defaults(t_max=horizon) if self.numeric else None
        r = self.lib.call(self.flight, q, qd, u, *([[t]] if self.timed else []), p, options=opts)
        status = self.lib.status_name(r.status).removeprefix("IMPACTGEN_")
        if r.status != 0:
            return status, f"the compiled flight returned IMPACTGEN_{status}", 0.0, None, None, None
        guard = self.guards[r.guard] if r.guard is not None and 0 <= r.guard < len(self.guards) else None
        return "OK", "", float(r.outputs["t_hit"][0]), r.outputs["q1"], r.outputs["qd1"], guard

    def reset(
        self, guard: str, q: np.ndarray, qd: np.ndarray, u: np.ndarray, p: np.ndarray, t: float
    ) -> tuple[str, str, np.ndarray | None]:
        name = f"{self.model.name}_{guard}_reset"
        r = self.lib.call(name, q, qd, u, np.zeros_like(u), *([[t]] if self.timed else []), p)
        status = self.lib.status_name(r.status).removeprefix("IMPACTGEN_")
        if r.status != 0:
            return status, f"the compiled reset of guard '{guard}' returned IMPACTGEN_{status}", None
        return "OK", "", r.outputs["qd_plus"]


def _vector(text: Sequence[float] | np.ndarray | None, size: int, what: str) -> np.ndarray:
    if text is None:
        return np.zeros(size)
    v = np.asarray(text, dtype=float).reshape(-1)
    if v.size != size:
        raise SimulationError(f"{what}: expected {size} values, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise SimulationError(f"{what}: every value must be finite, got {v.tolist()}")
    return v


def _check_not_beyond(model: ImpactModel, q: np.ndarray, u: np.ndarray, t0: float, p: np.ndarray) -> None:
    """Refuse a start beyond a guard (h > 0 beyond the guard tolerance, where the guard's condition
    holds): the flight from there is undefined, and the generated code returns DOMAIN (issue 33 §3)."""
    from derive.tolerances import GUARD_TOL, config_scale

    clock = [model.time] if model.time is not None else []
    args = [*model.coordinates, *model.controls, *clock, *model.parameters]
    vals = [*q, *u, *([t0] if clock else []), *p]
    scale = config_scale(q)
    for g in model.guards:
        with np.errstate(all="ignore"):
            h = float(sp.lambdify(args, g.h, "numpy")(*vals))
            active = g.when is None or float(sp.lambdify(args, g.when, "numpy")(*vals)) > 0.0
        if active and math.isfinite(h) and h > GUARD_TOL * scale:
            raise SimulationError(
                f"the start state is beyond guard '{g.name}' (h = {h:.6g} > 0; the admissible side is h < 0): "
                f"q = {', '.join(f'{v:.6g}' for v in q)}"
            )


def simulate(
    model: ImpactModel,
    *,
    release: Sequence[float] | None = None,
    start: Sequence[float] | None = None,
    t0: float = 0.0,
    controls: Sequence[float] | None = None,
    params: dict[str, float] | None = None,
    impacts: int = 100,
    t_max: float = 10.0,
    samples_per_flight: int = 20,
    backend: str = "auto",
    through_contact: bool = False,
    progress: Callable[[int, float], None] | None = None,
    say: Callable[[str], object] = lambda s: None,
) -> Trajectory:
    """Run the hybrid system from rest at ``release`` (positions) or from ``start`` = (q, q_dot),
    at the time ``t0``, with the controls held, until ``impacts`` impacts or the time ``t0 + t_max``
    (module docstring).

    Args:
        params: parameter values by name (the rest at the model's defaults).
        backend: ``"auto"`` (the compiled code where a compiler is present, else Python, with a
            note to ``say``), ``"c"`` or ``"python"``.
        through_contact: continue through Zeno accumulations and contact phases (derive.contact)
            instead of ending there.
        progress: called as ``progress(impacts so far, t)`` after every event.

    Raises:
        SimulationError: a bad argument (named), or ``backend="c"`` without compiled code.
    """
    from derive.contact import ContactMode
    from derive.return_maps import zeno_estimate

    n, nu = len(model.coordinates), len(model.controls)
    if (release is None) == (start is None):
        raise SimulationError("give exactly one of release (positions at rest) and start (q, q_dot)")
    if release is not None:
        q = _vector(release, n, "release")
        qd = np.zeros(n)
    else:
        z = _vector(start, 2 * n, "start")
        q, qd = z[:n].copy(), z[n:].copy()
    u = _vector(controls, nu, "controls")
    pd = {s.name: float(v) for s, v in model.defaults.items()}
    for key, value in (params or {}).items():
        if key not in pd:
            raise SimulationError(f"unknown parameter {key!r}; parameters are {', '.join(pd)}")
        if not math.isfinite(float(value)):
            raise SimulationError(f"parameter {key}: must be finite, got {value}")
        pd[key] = float(value)
    p = np.array([pd[s.name] for s in model.parameters])
    if not (isinstance(impacts, int) and 1 <= impacts <= MAX_IMPACTS):
        raise SimulationError(f"impacts must be an integer in [1, {MAX_IMPACTS}], got {impacts}")
    if not (math.isfinite(t_max) and 0.0 < t_max <= MAX_TIME):
        raise SimulationError(f"t_max must be a number in (0, {MAX_TIME:g}], got {t_max}")
    if not (isinstance(samples_per_flight, int) and 2 <= samples_per_flight <= MAX_SAMPLES):
        raise SimulationError(f"samples_per_flight must be an integer in [2, {MAX_SAMPLES}], got {samples_per_flight}")
    if not math.isfinite(t0):
        raise SimulationError(f"t0 must be finite, got {t0}")
    if (float(t0) + float(t_max)) - float(t0) < 0.5 * float(t_max):
        raise SimulationError(
            f"t0 = {t0:.6g}: the time budget t_max = {t_max:.6g} is lost to rounding there (t0 + t_max = "
            f"{float(t0) + float(t_max):.17g}); give a t0 of at most about {t_max / 1e-15:.3g}"
        )
    row = 8 * (2 + 2 * len(model.coordinates))
    need = impacts * samples_per_flight * row
    if need > MAX_OUTPUT_BYTES:
        raise SimulationError(
            f"{impacts:,} impacts x {samples_per_flight:,} samples per flight could write {need / 2**20:,.0f} MiB of "
            f"samples ({row} bytes each), over the {MAX_OUTPUT_BYTES // 2**20} MiB cap; lower the impacts or the "
            "samples per flight"
        )
    if backend not in ("auto", "c", "python"):
        raise SimulationError(f"backend must be auto, c or python, got {backend!r}")

    python = _Python(model, p)
    engine: _Python | _Compiled = python
    if backend != "python":
        from impactgen.runtime.compiled import CompiledUnavailable, library

        try:
            engine = _Compiled(model, library(model))
        except CompiledUnavailable as exc:
            if backend == "c":
                raise SimulationError(f"backend c: {exc}") from None
            say(f"note: compiled code unavailable ({exc}); the run uses the Python maps")
    if params:
        from derive.errors import ModelError

        try:
            model.check_parameter_values(
                p.tolist(), q.tolist(), where="parameters " + ", ".join(f"{k}={v:g}" for k, v in params.items())
            )
        except ModelError as exc:
            raise SimulationError(exc.message) from None
    _check_not_beyond(model, q, u, float(t0), p)
    flow = _Sampler(model, p, u)
    with np.errstate(all="ignore"):
        e0 = float(flow._e(*q, *qd, *p))
    if not math.isfinite(e0):
        raise SimulationError(
            f"the start state's energy is not finite (E = {e0}): the state "
            f"{', '.join(f'{v:.6g}' for v in (*q, *qd))} overflows the model's expressions"
        )
    relabel = _relabelling(model)
    names = [c.name for c in model.coordinates]
    t_end = float(t0) + float(t_max)
    t = float(t0)
    ts: list[np.ndarray] = []
    qs: list[np.ndarray] = []
    vs: list[np.ndarray] = []
    fl_idx: list[np.ndarray] = []
    events: list[dict[str, Any]] = []
    gaps: list[float] = []
    last_guard = ""
    leaving = False
    n_impacts = 0
    flight_no = 0
    ending: Ending | None = None
    modes: dict[str, Any] = {}

    def record(
        tau: float, q0: np.ndarray, v0: np.ndarray, t_start: float, end: tuple[np.ndarray, np.ndarray] | None
    ) -> None:
        nonlocal flight_no
        tt, qq, vv = flow.samples(q0, v0, t_start, tau, samples_per_flight, python.fe.closed, end)
        ts.append(tt)
        qs.append(qq)
        vs.append(vv)
        fl_idx.append(np.full(tt.size, flight_no, dtype=float))
        flight_no += 1

    def event(
        kind: str,
        guard: str,
        status: str,
        qm: np.ndarray,
        vm: np.ndarray,
        qp: np.ndarray,
        vp: np.ndarray,
        imp: np.ndarray,
    ) -> None:
        events.append(
            {
                "kind": kind,
                "t": t,
                "guard": guard,
                "status": status,
                "q_minus": [float(x) for x in qm],
                "qd_minus": [float(x) for x in vm],
                "q_plus": [float(x) for x in qp],
                "qd_plus": [float(x) for x in vp],
                "impulse": [float(x) for x in imp],
            }
        )

    settlers: dict[str, ContactMode] = {}

    def settler(guard: str) -> ContactMode:
        if guard not in settlers:
            settlers[guard] = ContactMode(model, guard)
        return settlers[guard]

    def contact(guard: str) -> bool:
        """Slide on ``guard`` from (q, qd) at t; False when the run ends there."""
        nonlocal q, qd, t, ending, leaving, gaps
        if guard not in modes:
            if engine.name == "c":
                from impactgen.runtime.compiled import contact_mode

                modes[guard] = contact_mode(model, guard)
            else:
                modes[guard] = settler(guard)
        mode = modes[guard]
        mode.t_max = max(t_end - t, 1e-12)
        res = mode(q, qd, u, p, t0=t)
        if res.status == "no liftoff":
            ending = Ending(
                "persistent contact", f"in contact with guard '{guard}' from t = {t:.6g} to the time budget", t
            )
            return False
        if res.status not in ("liftoff", "not in contact"):
            ending = Ending("domain error", f"the contact with guard '{guard}' fails at t = {t:.6g}: {res.status}", t)
            return False
        t0c = t
        t += res.t
        # on the guard at relative rest, as the lift-off is (derive.contact.simulate does the same)
        q1, v1, _ = settler(guard).settle(np.concatenate([res.q, res.qd]), t, p)
        # the contact phase drawn: samples of the constrained flow (flight index -1), ending at the lift-off
        tc, qc, vc = settler(guard).samples(q, qd, u, p, t0c, res.t, samples_per_flight)
        qc[-1], vc[-1] = q1, v1
        ts.append(tc)
        qs.append(qc)
        vs.append(vc)
        fl_idx.append(np.full(tc.size, -1.0))
        q, qd = q1, v1
        event("liftoff", guard, "ok", q, qd, q, qd, np.zeros(n))
        leaving, gaps = True, []
        return True

    while ending is None:
        if n_impacts >= impacts:
            ending = Ending("impact budget", f"{impacts} impacts", t)
            break
        if t >= t_end:
            ending = Ending("time budget", f"t = {t:.6g} >= {t_end:g}", t)
            break
        horizon = t_end - t
        fly_engine = python if leaving else engine
        status, message, tau, q1, v1, guard = fly_engine.fly(q, qd, u, p, t, horizon, leaving)
        if status == "OK" and (guard is None or q1 is None or v1 is None):
            status, message = "DOMAIN", "the flight returned no hit state"
        past_budget = status == "OK" and tau > horizon  # a closed-form flight that hits after the budget
        if status == "NO_IMPACT" or past_budget:
            record(horizon, q, qd, t, None)
            t = t_end
            if python.fe.closed and not past_budget:  # (a closed-form NO_IMPACT: no root, ever)
                ending = Ending("no further impact", f"never reaches a guard (sampled to t = {t:g})", t)
            else:  # (a numerical flight's NO_IMPACT: none by the horizon, the time budget)
                ending = Ending("time budget", f"no impact by t = {t:g}", t)
            break
        if status == "CONTACT" and through_contact and guard is not None:
            if not contact(guard):
                break
            continue
        if status == "CONTACT":
            ending = Ending("persistent contact", message or f"a persistent contact at t = {t:.6g}", t)
            break
        if status == "GRAZING":
            ending = Ending("grazing contact", message or f"a grazing contact after t = {t:.6g}", t)
            break
        if status == "SIMULTANEOUS":
            ending = Ending("simultaneous impact", message or f"a simultaneous impact after t = {t:.6g}", t)
            break
        if status != "OK":
            ending = Ending("domain error", f"the flight fails at t = {t:.6g}: {message or status}", t)
            break
        assert q1 is not None and v1 is not None and guard is not None
        record(tau, q, qd, t, (q1, v1))
        t_hit = t + tau
        rs, rmsg, vp = engine.reset(guard, q1, v1, u, p, t_hit)
        if rs != "OK" or vp is None:
            t = t_hit
            if rs == "NO_IMPACT" and len(gaps) >= 3 and guard == last_guard:
                # arriving at relative rest after a chattering sequence: accumulated
                if through_contact:
                    q, qd, t = settler(guard).settle(np.concatenate([q1, v1]), t, p)
                    event("accumulation", guard, "ok", q, qd, q, qd, np.zeros(n))
                    if not contact(guard):
                        break
                    continue
                ending = Ending("zeno accumulation", f"the impacts on guard '{guard}' accumulate at t = {t:.9g}", t)
                break
            ending = Ending("domain error", f"the reset fails at t = {t:.6g}: {rmsg or rs}", t)
            break
        # the impulse before any relabelling; the post-impact state after it
        v_unrel = python.resets[guard](q1, v1, u, np.zeros_like(u), p, t=t_hit).qd_plus if guard in relabel else vp
        if v_unrel is None:
            v_unrel = vp
        impulse = flow.mass(q1, v1, t_hit) @ (np.asarray(v_unrel) - v1)
        qp, vpp = q1, np.asarray(vp, dtype=float)
        if guard in relabel:
            rq, rj = relabel[guard]
            qp = np.asarray(rq(*q1, *p), dtype=float).reshape(-1)
            if engine.name == "python":
                vpp = np.asarray(rj(*q1, *p), dtype=float).reshape(n, n) @ vpp
        t = t_hit
        n_impacts += 1
        event("impact", guard, "ok", q1, v1, qp, vpp, impulse)
        q, qd, leaving = qp, vpp, False
        gaps = [*gaps, tau] if guard == last_guard else [tau]
        last_guard = guard
        if progress is not None:
            progress(n_impacts, t)
        zeno = zeno_estimate(gaps) if len(gaps) >= 5 else None
        if zeno is not None and tau <= ZENO_GAP * (1.0 + abs(t)):
            ratio = zeno[0]
            t_inf = t + tau * ratio / (1.0 - ratio)
            if through_contact:
                from derive.contact import accumulation_state

                posts = [np.concatenate([np.array(e["q_plus"]), np.array(e["qd_plus"])]) for e in events[-2:]]
                z_inf = accumulation_state(posts, ratio)
                q, qd, t = settler(guard).settle(z_inf, t_inf, p)
                event("accumulation", guard, "ok", q, qd, q, qd, np.zeros(n))
                if not contact(guard):
                    break
                continue
            ending = Ending(
                "zeno accumulation",
                f"the impacts on guard '{guard}' accumulate: ratio {ratio:.6g} per impact, t_inf = {t_inf:.9g}",
                t_inf,
            )
            break
    assert ending is not None
    tt = np.concatenate(ts) if ts else np.array([float(t0)])
    qq = np.vstack(qs) if qs else q.reshape(1, n)
    vv = np.vstack(vs) if vs else qd.reshape(1, n)
    ff = np.concatenate(fl_idx) if fl_idx else np.zeros(1)
    energy = flow.energy(qq, vv)
    period = None
    if model.period is not None:
        period = float(model.period.subs(dict(zip(model.parameters, p, strict=True))))
    return Trajectory(
        model.name, names, tt, qq, vv, energy, ff, events, ending, engine.name, pd, [float(x) for x in u], period
    )


def _relabelling(model: ImpactModel) -> dict[str, tuple[Callable[..., Any], Callable[..., Any]]]:
    """Per guard with a position map: R(q) and dR/dq as NumPy functions of (q, p)."""
    out = {}
    args = [*model.coordinates, *model.parameters]
    for g in model.guards:
        if g.position_map is not None:
            rmap = sp.Matrix(g.position_map)
            out[g.name] = (
                sp.lambdify(args, list(rmap), "numpy"),
                sp.lambdify(args, rmap.jacobian(list(model.coordinates)), "numpy"),
            )
    return out


class _Sampler:
    """The flow between impacts, sampled: the closed form for ballistic flights, SciPy's DOP853 else."""

    def __init__(self, model: ImpactModel, p: np.ndarray, u: np.ndarray) -> None:
        mech = model.mechanics
        self.n = len(model.coordinates)
        self.timed = model.time is not None
        tt = [model.time] if model.time is not None else []
        args = [*model.coordinates, *model.velocities, *model.controls, *tt, *model.parameters]
        self._mf = sp.lambdify(args, [*mech.mass_matrix, *mech.forcing], "numpy")
        self._e = sp.lambdify([*model.coordinates, *model.velocities, *model.parameters], mech.energy, "numpy")
        self.p, self.u = p, u

    def _parts(self, z: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        v = np.asarray(self._mf(*z, *self.u, *([t] if self.timed else []), *self.p), dtype=float).reshape(-1)
        return v[: n * n].reshape(n, n), v[n * n :]

    def accel(self, z: np.ndarray, t: float) -> np.ndarray:
        m, f = self._parts(z, t)
        return np.linalg.solve(m, f)

    def mass(self, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        """M(q) (n x n)."""
        return self._parts(np.concatenate([q, qd]), t)[0]

    def samples(
        self,
        q0: np.ndarray,
        v0: np.ndarray,
        t0: float,
        tau: float,
        k: int,
        closed: bool,
        end: tuple[np.ndarray, np.ndarray] | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = self.n
        taus = np.linspace(0.0, tau, k)
        if closed:
            a = self.accel(np.concatenate([q0, v0]), t0)
            qq = q0[None, :] + taus[:, None] * v0[None, :] + 0.5 * taus[:, None] ** 2 * a[None, :]
            vv = v0[None, :] + taus[:, None] * a[None, :]
        elif tau > 0.0:
            from scipy.integrate import solve_ivp

            sol = solve_ivp(
                lambda s, z: np.concatenate([z[n:], self.accel(z, t0 + s)]),
                (0.0, tau),
                np.concatenate([q0, v0]),
                method="DOP853",
                rtol=1e-12,
                atol=1e-12,
                t_eval=taus,
            )
            y = sol.y.T if sol.success and sol.y.shape[1] == k else np.full((k, 2 * n), np.nan)
            qq, vv = y[:, :n], y[:, n:]
        else:
            qq, vv = np.repeat(q0[None, :], k, 0), np.repeat(v0[None, :], k, 0)
        if end is not None:  # the hit state the flight returned
            qq[-1], vv[-1] = end
        qq[0], vv[0] = q0, v0
        return t0 + taus, qq, vv

    def energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        vals = [self._e(*qi, *vi, *self.p) for qi, vi in zip(q, v, strict=True)]
        return np.asarray(vals, dtype=float).reshape(-1)


def _check_run_description(meta: Any, path: Path) -> None:
    """run.json as :meth:`Trajectory.metadata` writes it, key by key (issue 33 §3): a malformed one
    is named with the key and what was expected, never an AttributeError later."""

    def bad(key: str, want: str, got: Any) -> SimulationError:
        return SimulationError(f"{path}: key {key!r} must be {want}, got {shorten_json(got)}")

    def number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))

    if not isinstance(meta, dict):
        raise SimulationError(
            f"{path}: expected a JSON object (impactgen's run description), got {type(meta).__name__}"
        )
    for key in ("model", "backend", "parameters", "controls", "coordinates", "ending"):
        if key not in meta:
            raise SimulationError(f"{path}: missing key {key!r}; not impactgen's run description")
    if not isinstance(meta["model"], str):
        raise bad("model", "a string", meta["model"])
    if meta["backend"] not in ("c", "python"):
        raise bad("backend", "'c' or 'python'", meta["backend"])
    params = meta["parameters"]
    if not isinstance(params, dict) or not all(isinstance(k, str) and number(v) for k, v in params.items()):
        raise bad("parameters", "an object of name: finite number", params)
    if not isinstance(meta["controls"], list) or not all(number(v) for v in meta["controls"]):
        raise bad("controls", "a list of finite numbers", meta["controls"])
    coords = meta["coordinates"]
    if not isinstance(coords, list) or not coords or not all(isinstance(c, str) for c in coords):
        raise bad("coordinates", "a non-empty list of names", coords)
    if meta.get("period") is not None and not number(meta["period"]):
        raise bad("period", "null or a finite number", meta["period"])
    end = meta["ending"]
    if (
        not isinstance(end, dict)
        or not isinstance(end.get("kind"), str)
        or not isinstance(end.get("message"), str)
        or not number(end.get("t"))
    ):
        raise bad("ending", "an object with kind and message (strings) and t (a number)", end)


def shorten_json(value: Any, limit: int = 60) -> str:
    """``value`` as JSON, cut to ``limit`` characters (for messages)."""
    text = json.dumps(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_trajectory(directory: str | Path) -> Trajectory:
    """A trajectory directory written by :meth:`Trajectory.write` (csv or npz) read back.

    Raises:
        SimulationError: the directory is not such an output (the missing or malformed file named).
    """
    d = Path(directory)
    try:
        meta = json.loads((d / "run.json").read_text())
    except FileNotFoundError:
        raise SimulationError(f"{d}: no run.json; not a directory written by impactgen simulate --out") from None
    except (ValueError, UnicodeError) as exc:
        raise SimulationError(f"{d / 'run.json'}: not JSON ({exc})") from None
    _check_run_description(meta, d / "run.json")
    names = [str(c) for c in meta["coordinates"]]
    ending = Ending(str(meta["ending"]["kind"]), str(meta["ending"]["message"]), float(meta["ending"]["t"]))
    n = len(names)
    events: list[dict[str, Any]] = []
    try:
        if (d / "trajectory.npz").is_file():
            data = np.load(d / "trajectory.npz", allow_pickle=False)
            t, q, qd, energy, flight = (data[k] for k in ("t", "q", "qd", "energy", "flight"))
            rows = t.shape[0] if t.ndim == 1 else -1
            shapes = {"t": (rows,), "q": (rows, n), "qd": (rows, n), "energy": (rows,), "flight": (rows,)}
            for key, arr in zip(shapes, (t, q, qd, energy, flight), strict=True):
                if rows < 1 or arr.shape != shapes[key]:
                    raise ValueError(
                        f"trajectory.npz: array {key!r} has shape {arr.shape}, expected {shapes[key]} "
                        f"({n} coordinates in run.json, t of one dimension and at least one row)"
                    )
            for k in range(data["event_t"].size):
                ev: dict[str, Any] = {
                    "kind": str(data["event_kind"][k]),
                    "t": float(data["event_t"][k]),
                    "guard": str(data["event_guard"][k]),
                    "status": "ok",
                }
                for key in _STATES:
                    ev[key] = [float(x) for x in data[f"event_{key}"][k]]
                events.append(ev)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # (an empty table is named below, not warned about)
                samples = np.loadtxt(d / "samples.csv", delimiter=",", skiprows=1, ndmin=2)
            if samples.shape[0] == 0:
                raise ValueError("samples.csv has a header and no rows")
            if samples.shape[1] != 2 * n + 3:
                raise ValueError(f"samples.csv has {samples.shape[1]} columns, expected {2 * n + 3}")
            t, flight, energy = samples[:, 0], samples[:, 1], samples[:, -1]
            q, qd = samples[:, 2 : 2 + n], samples[:, 2 + n : 2 + 2 * n]
            for line in (d / "events.csv").read_text().splitlines()[1:]:
                cells = line.split(",")
                if len(cells) != 5 + 5 * n:
                    raise ValueError(f"an events.csv row has {len(cells)} cells, expected {5 + 5 * n}")
                vals = [float(c) for c in cells[5:]]
                ev = {"kind": cells[1], "t": float(cells[2]), "guard": cells[3], "status": cells[4]}
                for j, key in enumerate(_STATES):
                    ev[key] = vals[j * n : (j + 1) * n]
                events.append(ev)
    except FileNotFoundError as exc:
        raise SimulationError(
            f"{d}: {Path(str(exc.filename)).name} is missing; not a complete impactgen simulate output"
        ) from None
    except (ValueError, KeyError) as exc:
        raise SimulationError(f"{d}: a malformed table ({exc})") from None
    period = meta.get("period")
    return Trajectory(
        str(meta["model"]),
        names,
        t,
        q,
        qd,
        energy,
        flight,
        events,
        ending,
        str(meta["backend"]),
        {k: float(v) for k, v in meta["parameters"].items()},
        [float(x) for x in meta["controls"]],
        float(period) if period is not None else None,
    )

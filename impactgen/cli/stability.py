"""``impactgen stability MODEL [--law none|pi|energy]``: the stability analysis in readable form.

* ``--law none`` (any model with a closed-form Poincaré map): simulate the
  uncontrolled map from ``--start`` (a section state) or ``--release`` (positions,
  from rest; ``disk_on_parabola`` and ``disk_on_parabola_vertical`` default to paper 1 Fig. 5's (0.3, 1.0, 0)),
  detect the period, Newton, multipliers with conserved quantities split off,
  family dimension, the verdict on the level set and a perturbation run
  (:mod:`derive.stability`); ``--eliminate`` chooses the section's eliminated
  coordinate; the map runs on the generated, compiled C by default (``--backend auto``:
  where a C compiler is present and the generated code has the section's map, the
  ``NAME_GUARD_poincare`` family or, for numerically integrated flights, the full-state impact
  map; otherwise the symbolic map, with a note), ``--backend c`` insists on it (an exit-2 error
  where it cannot serve) and ``--backend python`` evaluates the symbolic map.  On ``wedge_billiard`` it first prints paper 2
  §III's symbolic families of B~ and B~^2.
* ``--section full`` (automatic when the section guard is linear in no coordinate, e.g. a
  pendulum's tip against a wall or a point mass in a curved container): the state is the
  whole post-impact (q, q_dot); h(q) = 0 is an equation of Newton's method, the trivial
  multiplier 0 of the direction off the guard is printed apart and the orbit's multipliers
  are those on the guard's tangent space (:mod:`derive.return_maps`).
* ``--sequence any`` (the default for models with several guards, except the wedge): one map
  step is the next impact, whatever guard; the orbit's guard sequence is printed.
* ``--tol``: Newton's relative residual tolerance; the default max(1e-11, 64 u kappa) follows
  the map's conditioning (:func:`derive.orbits.newton_tolerance`).
* A run that ends before ``--bounces`` steps is named by
  :func:`derive.return_maps.classify_ending` — Zeno (with the accumulation time), persistent
  contact, no further impact, grazing, divergence, a broken guard sequence, a failing map —
  and, without ``--period``, exits with status 2 and that one line.
* ``--law pi`` (``wedge_billiard``): paper 2 eqs. (12)-(13), the exact region, its
  cross-checks, the basin estimate and the (k_P, k_I) plot; ``--gains k_P,k_I``
  runs the exact billiard at those gains.
* ``--law energy`` (``wedge_billiard``): paper 2 eqs. (14)-(15); ``--epsilon`` runs
  both maps at that gain.

Scans run as sweeps (:mod:`impactgen.analysis.sweep`: chunks saved in ``--work DIR/NAME`` as they finish,
a fresh sweep unless ``--resume``, in-process, local processes or Dask; :func:`add_scan_arguments`):

* ``--law pi --scan-gains KP0:KP1:N,KI0:KI1:M [--size S] [--perturbations K]``: on the N x M grid of
  gains, the fraction of K random perturbations of scale S from which the exact billiard converges
  (:func:`verify.paper2.pi_control.basin_task`), with the derived and the paper's regions;
  ``--scan-out DIR`` writes ``DIR/pi_gain_scan.csv``.
* ``--law none --scan NAME=START:STOP:N``: the analysis above at N values of one model parameter
  (:func:`stability_scan_task`; the model is rebuilt from its TOML data with that default,
  :func:`scanned_model`); ``--scan-out DIR`` writes ``DIR/stability_scan.csv``.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from derive import ImpactModel
from derive.errors import ModelError
from derive.orbits import ConservedQuantity, PeriodicOrbit
from derive.return_maps import (
    BROKEN_SEQUENCE,
    COMPLETED,
    DIVERGES,
    FAILS,
    GRAZES,
    NO_FURTHER_IMPACT,
    PERSISTENT_CONTACT,
    ZENO,
    FullSection,
    Impacts,
    acceleration_function,
    full_section_needed,
    normal_acceleration,
    reduced_advance,
    release_full,
    simulate_impacts,
)
from derive.stability import AnalysisError, MapFailure, ReducedPoincare, Step
from impactgen.cli import control as control_cmd
from impactgen.cli.common import csv_num, int_between, parse_numbers, positive_float, run_scan, write_csv
from impactgen.runtime.output import check_output_dir, write_atomic

#: Built-in starts for ``--law none`` (positions released from rest).
DEFAULT_RELEASE = {"disk_on_parabola": [0.3, 1.0, 0.0], "disk_on_parabola_vertical": [0.3, 1.0, 0.0]}
#: Bounds on the work one command line can ask for (Newton on P^N costs N map steps per iteration).
MAX_PERIOD = 1000
MAX_BOUNCES = 1_000_000
#: The wedge's default start: a post-impact state on the right edge, off every orbit (r, V_r, V_n at 45 deg).
WEDGE_START = (1.3, 0.4, 1.1)


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v, dtype=float)) + "]"


def _moduli(m: np.ndarray) -> str:
    return ", ".join(f"{abs(x):.6f}" for x in sorted(m, key=abs))


@dataclass(frozen=True)
class OrbitAnalysis:
    """What ``--law none`` finds (:func:`orbit_analysis`): the orbit, its guards and the perturbation run."""

    model: str
    names: list[str]
    orbit: PeriodicOrbit
    guards: list[str]
    perturbation: str
    periods: int


def orbit_report(model: ImpactModel, args: argparse.Namespace) -> int:
    """--law none: the uncontrolled orbit analysis of any model (--backend c: on freshly generated, compiled C)."""
    orbit_analysis(model, args)
    return 0


def _with_bar(
    advance: Callable[[np.ndarray], tuple[Any, np.ndarray | None]], args: argparse.Namespace
) -> Callable[[np.ndarray], tuple[Any, np.ndarray | None]]:
    """``advance`` counting its map steps on a tqdm bar over --bounces (stderr a terminal, and not
    --no-progress); the bar closes when the run ends or fails."""
    from impactgen.analysis.progress import progress

    bar = progress(args.bounces, unit="step", enabled=False if getattr(args, "progress", None) is False else None)
    if not bar.shown:
        return advance
    count = [0]

    def counted(x: np.ndarray) -> tuple[Any, np.ndarray | None]:
        out = advance(x)
        count[0] += 1
        bar.advance()
        if count[0] >= args.bounces or out[1] is None:
            bar.close()
        return out

    return counted


#: Multipliers below this modulus are reported as 0 (the central differences' accuracy, step 1e-6).
SUPERSTABLE = 1e-5


def contact_report(model: ImpactModel, args: argparse.Namespace) -> int:
    """--through-contact: a periodic motion through contact phases and its return map's multipliers
    (derive.contact.contact_orbit), the contact phases in the generated C where it is available."""
    from derive.contact import NoContactCycle, contact_orbit

    if args.release is None or args.start is not None:
        raise AnalysisError("--through-contact starts from --release (positions at rest, at t = 0)")
    if not (math.isfinite(args.t_end) and 0.0 < args.t_end <= 1e4):
        raise AnalysisError(f"--t-end must be a number in (0, 10000], got {args.t_end}")
    q0 = parse_numbers(args.release, "--release", len(model.coordinates))
    mode = None
    where = "Python (derive.contact.ContactMode)"
    if args.backend != "python":
        from impactgen.runtime.compiled import CompiledUnavailable, contact_mode

        try:
            modes = {g.name: contact_mode(model, g.name) for g in model.guards}
            mode, where = modes.__getitem__, "the generated C (NAME_GUARD_contact), compiled"
        except CompiledUnavailable as exc:
            if args.backend == "c":
                raise AnalysisError(f"--backend c: {exc}") from None
            print(f"  compiled code unavailable ({exc}); the contact phases run in Python")
    try:
        orbit = contact_orbit(model, q0, [0.0] * len(q0), t_end=args.t_end, contact_mode=mode)
    except NoContactCycle as exc:
        raise AnalysisError(str(exc)) from None
    names = [c.name for c in model.coordinates] + [v.name for v in model.velocities]
    timed = model.time is not None
    print(
        f"periodic motion of '{model.name}' through contact with guard '{orbit.guard}' (u = 0), released from rest at "
        f"{q0}; contact phases integrated by {where}"
    )
    per = f" ({orbit.periods} period(s) of the time dependence)" if orbit.periods is not None else ""
    print(f"  lift-offs at t = {', '.join(f'{t:.6g}' for t in orbit.liftoffs[-3:])} (last 3 of {len(orbit.liftoffs)})")
    print(f"  cycle: one lift-off every {orbit.cycle:.9g}{per}")
    state = ", ".join(f"{n} = {v:.9g}" for n, v in zip(names, orbit.state, strict=True))
    print(
        f"  section: {orbit.delay:.6g} after the lift-off, in flight: {state}"
        + (f", t = {orbit.t:.9g}" if timed else "")
    )
    print(f"  return map residual |P(x) - x| / (1 + max|x|) = {orbit.residual:.1e}")
    print(
        f"  multipliers (central differences, {len(orbit.multipliers)} x {len(orbit.multipliers)}): |mu| = "
        + ", ".join(f"{abs(m):.1e}" for m in orbit.multipliers)
    )
    top = float(np.max(np.abs(orbit.multipliers)))
    if top <= SUPERSTABLE:
        verdict = (
            f"superstable: every multiplier is 0 to the differences' accuracy (|mu| <= {SUPERSTABLE:g}); the contact "
            "phase ends at a lift-off fixed by the flow, so a whole neighbourhood lifts off as one motion"
        )
    elif top < 1.0 - 1e-6:
        verdict = "exponentially stable (every |mu| < 1)"
    elif top > 1.0 + 1e-6:
        verdict = "unstable (a multiplier outside the unit circle)"
    else:
        verdict = "undecided (a multiplier on the unit circle to the differences' accuracy)"
    print(f"  verdict: {verdict}")
    return 0


def orbit_analysis(
    model: ImpactModel, args: argparse.Namespace, say: Callable[[str], object] = print, families: bool = True
) -> OrbitAnalysis:
    """The analysis behind :func:`orbit_report`, its report's lines passed to ``say``, and its numbers.

    ``args`` holds the options of ``--law none`` (start, release, sequence, section, eliminate,
    tol, period, bounces, backend).  Raises :class:`AnalysisError` (a one-line ModelError) where
    the report exits with status 2.
    """
    from impactgen.runtime.cbuild import compiler

    if args.backend == "c" or (args.backend == "auto" and compiler() is not None):
        import tempfile

        with tempfile.TemporaryDirectory(prefix="impactgen-stability-") as tmp:
            return _orbit_analysis(model, args, Path(tmp), say, families)
    return _orbit_analysis(model, args, None, say, families)


def _c_library(model: ImpactModel, out: Path, say: Callable[[str], object] = print, strict: bool = True) -> Any:
    """The model's compiled library (impactgen.runtime.cbuild.CLibrary), from impactgen's cache or built into it
    (impactgen.runtime.compiled), or None (with a note) when impactgen generates no code for it, or when it
    cannot be built and ``strict`` is False (--backend auto).  ``out`` is unused (kept for the
    callers' temporary directories)."""
    from impactgen.runtime.cbuild import compiler
    from impactgen.runtime.compiled import CompiledUnavailable, library

    label = "--backend c" if strict else "compiled code"
    if compiler() is None:
        raise AnalysisError("--backend c needs a C compiler (cc, gcc or clang on PATH, or $CC)")
    try:
        return library(model)
    except CompiledUnavailable as exc:
        if "generates no code" in str(exc) or not strict:
            say(f"  {label}: {exc}; using the symbolic map instead")
            return None
        raise AnalysisError(f"--backend c: {exc}") from None


def _c_step(
    model: ImpactModel, rp: ReducedPoincare, tmp: Path, say: Callable[[str], object] = print, strict: bool = True
) -> Step | None:
    """The compiled Poincaré step (impactgen.runtime.compiled.compiled_section), or None (with a note) when
    the generated C has none for this model (or, with ``strict`` False, cannot serve this section)."""
    from impactgen.runtime.cbuild import compiler
    from impactgen.runtime.compiled import CompiledUnavailable, compiled_section

    label = "--backend c" if strict else "compiled code"
    if compiler() is None:
        raise AnalysisError("--backend c needs a C compiler (cc, gcc or clang on PATH, or $CC)")
    if rp.sequence != [rp.guard]:
        why = f"the generated code has single-impact Poincaré maps only, not the sequence {rp.sequence}"
        if strict:
            raise AnalysisError(f"--backend c: {why}")
        say(f"  {label}: {why}; using the symbolic map instead")
        return None
    if _c_library(model, tmp / model.name, say, strict) is None:
        return None
    try:
        return compiled_section(model, rp).step
    except CompiledUnavailable as exc:
        say(f"  {label}: {exc}; using the symbolic map instead")
        return None


def _c_impact_map(model: ImpactModel, tmp: Path, say: Callable[[str], object] = print, strict: bool = True) -> Any:
    """The compiled full-state impact map (impactgen.runtime.compiled.impact_map) of a numerically integrated
    model, or None when the generated code has none (closed-form flights, or too many coordinates)."""
    from impactgen.runtime.compiled import CompiledUnavailable, impact_map

    if _c_library(model, tmp / f"{model.name}_impact", say, strict) is None:
        return None
    try:
        return impact_map(model)
    except CompiledUnavailable:
        return None


@dataclass
class _Map:
    """What the report needs of either section: the step, its state, and how to run it without Jacobians."""

    step: Step
    names: list[str]
    energy: ConservedQuantity
    roundoff: float
    advance: Callable[[np.ndarray], tuple[Impacts, np.ndarray | None]]
    normal_acceleration: Callable[[np.ndarray, str], float]
    constraints: Callable[[np.ndarray], list[ConservedQuantity]]
    guards_along: Callable[[np.ndarray, int], list[str]]
    release: Callable[[list[float]], np.ndarray]
    full: FullSection | None = None
    reduced: ReducedPoincare | None = None


def _choose_map(model: ImpactModel, args: argparse.Namespace) -> tuple[_Map, str]:
    """The section (reduced or full state) and the guard sequence from --section, --sequence and --eliminate."""
    from derive.stability import poincare_step, release

    text = args.sequence.strip() if args.sequence else None
    any_guard = text is not None and text.lower() == "any"
    seq = [s.strip() for s in text.split(",")] if text and not any_guard else None
    if model.name == "wedge_billiard" and text is None:
        seq = ["left", "right"]
    section = args.section
    if any_guard and section == "reduced":
        raise AnalysisError("--sequence any (the next impact, whatever guard) needs --section full or auto")
    if args.eliminate is not None and (section == "full" or any_guard):
        raise AnalysisError(
            "--eliminate chooses the reduced section's coordinate; the full-state section keeps them all"
        )
    last = (seq or [model.guards[0].name])[-1]
    why = ""
    full = section == "full" or any_guard
    if any_guard:
        why = "--sequence any"
    elif section == "full":
        why = "--section full"
    elif args.eliminate is None and last in [g.name for g in model.guards] and full_section_needed(model, last):
        if section == "reduced":
            raise AnalysisError(
                f"--section reduced: guard '{last}' is linear in no coordinate, so none can be eliminated; "
                "use --section full (or auto)"
            )
        full = True
        why = f"guard '{last}' is linear in no coordinate, so none can be eliminated"
    elif section == "auto" and seq is None and len(model.guards) > 1:
        full = True
        why = f"{len(model.guards)} guards and no --sequence: one step is the next impact, whatever guard"
    if full:
        fs = FullSection(model, seq)
        p = fs.p

        def guard_of(x: np.ndarray) -> list[ConservedQuantity]:
            return [fs.constraint(fs.section_guard(x))]

        m = _Map(
            fs.step,
            fs.names,
            fs.energy,
            fs.roundoff,
            fs.advance,
            fs.normal_acceleration,
            guard_of,
            fs.guards_along,
            lambda q0: release_full(model, fs, q0),
            full=fs,
        )
        return m, why
    rp = poincare_step(model, seq, eliminate=args.eliminate)
    p = np.asarray(model.parameter_values, dtype=float)
    acc = acceleration_function(model, p)
    return (
        _Map(
            rp.step,
            rp.names,
            rp.energy,
            rp.roundoff,
            reduced_advance(rp),
            lambda z, g: normal_acceleration(model, p, z, g, acc),
            lambda x: [],
            lambda x, n: rp.sequence * n,
            lambda q0: release(model, rp, q0),
            reduced=rp,
        ),
        why,
    )


#: The advice after each ending of a run that leaves no orbit to analyse.
ENDING_ADVICE = {
    ZENO: "no periodic orbit: the motion comes to rest on the guard",
    PERSISTENT_CONTACT: "no periodic orbit of the impact map",
    NO_FURTHER_IMPACT: "no periodic orbit of the impact map",
    GRAZES: "give --period N to run Newton anyway",
    DIVERGES: "give --period N to run Newton anyway",
    BROKEN_SEQUENCE: "use --sequence any for the next impact, whatever guard",
    FAILS: "give --period N to run Newton anyway",
}


def _orbit_analysis(
    model: ImpactModel,
    args: argparse.Namespace,
    tmp: Path | None,
    say: Callable[[str], object] = print,
    families: bool = True,
) -> OrbitAnalysis:
    """The analysis of --law none, its lines passed to ``say``; the orbit and the perturbation run's outcome.

    ``families``: print paper 2 §III's symbolic families first on ``wedge_billiard`` (the report does).
    """
    from derive.stability import (
        conserved_along,
        find_periodic_orbit,
        orbit_from_trajectory,
        perturbation_test,
        settle_index,
        simulate,
    )

    if args.start is not None and args.release is not None:
        raise AnalysisError("give either --start or --release, not both")
    if args.bounces < 1:
        raise AnalysisError(f"--bounces must be at least 1, got {args.bounces}")
    if args.period is not None and not 1 <= args.period <= MAX_PERIOD:
        raise AnalysisError(f"--period must be between 1 and {MAX_PERIOD} map steps, got {args.period}")
    if args.bounces > MAX_BOUNCES:
        raise AnalysisError(f"--bounces must be at most {MAX_BOUNCES}, got {args.bounces}")
    tol = getattr(args, "tol", None)
    if tol is not None and not (math.isfinite(tol) and 0.0 < tol < 1e-2):
        raise AnalysisError(f"--tol must be a number in (0, 0.01) (relative to 1 + max|x|), got {tol}")
    rmap, why = _choose_map(model, args)
    step = rmap.step
    python_step, python_advance = rmap.step, rmap.advance
    strict = args.backend == "c"
    label = "--backend c" if strict else "compiled code"
    if tmp is not None:
        if rmap.reduced is None:
            assert rmap.full is not None
            impact_map = _c_impact_map(model, tmp, say, strict)
            if impact_map is None:
                say(
                    f"  {label}: the generated code has full-state impact maps for numerically integrated "
                    "flows of at most 6 coordinates only; this model's full-state section uses the symbolic map"
                )
                tmp = None
            else:
                rmap.full.use_compiled(impact_map)
                step, rmap.step, rmap.advance = rmap.full.step, rmap.full.step, rmap.full.advance
        else:
            c_step = _c_step(model, rmap.reduced, tmp, say, strict)
            if c_step is None:
                tmp = None
            else:
                step = c_step
    if families and model.name == "wedge_billiard" and args.sequence is None:
        _square_families()
    backend = "the symbolic map (Python)" if tmp is None else "the generated C code, compiled"
    names = ", ".join(rmap.names)
    if rmap.full is not None:
        fs = rmap.full
        what = (
            "one step is the next impact, whatever guard"
            if fs.sequence is None
            else f"one step hits the guards {', '.join(fs.sequence)}"
        )
        say(
            f"uncontrolled impact map of '{model.name}' on the full post-impact state ({names}) (u = 0): {what}; "
            f"evaluated by {backend}"
        )
        say(f"  full-state section ({why}): the section guard's h(q) = 0 is kept as an equation of Newton's method")
        dropped = fs.dropped
    else:
        rp = rmap.reduced
        assert rp is not None
        say(
            f"uncontrolled Poincaré map of '{model.name}' on guard '{rp.guard}' (u = 0), state ({names}); "
            f"evaluated by {backend}"
        )
        dropped = rp.dropped
    if dropped:
        say(f"  cyclic coordinates dropped (absent from M, V, guards and constraints): {', '.join(dropped)}")
    guess = False  # Newton from the start itself (a user's guess) rather than from the run's end
    if args.start is not None:
        x0 = np.array(parse_numbers(args.start, "--start", len(rmap.names)))
        if rmap.full is not None:
            _check_on_guard(rmap.full, x0)
        origin = f"--start {_fmt(x0)}"
        guess = args.period is not None
    elif args.release is not None:
        q0 = parse_numbers(args.release, "--release")
        x0 = rmap.release(q0)
        origin = f"released from rest at {q0}"
    elif model.name in DEFAULT_RELEASE:
        q0 = DEFAULT_RELEASE[model.name]
        x0 = rmap.release(q0)
        origin = f"released from rest at {q0} (the built-in start)"
    elif model.name == "wedge_billiard" and rmap.reduced is not None:
        # The uncontrolled square billiard does not settle (its orbits come in neutral families),
        # so its built-in start is a guess for Newton on P (the two-impact map), not a run's start.
        r, vr, vn = WEDGE_START
        th = float(model.parameter_values[1])
        x0 = np.array([r * math.cos(th), vr * math.sin(th) - vn * math.cos(th), vr * math.cos(th) + vn * math.sin(th)])
        origin = f"the built-in guess r = {r}, V_r = {vr}, V_n = {vn} on the right edge (Newton on P^1)"
        guess, args.period = True, args.period or 1
    else:
        raise AnalysisError(f"give a start: --start with the section state ({names}) or --release with positions")
    run = simulate_impacts(
        _with_bar(rmap.advance, args),
        x0,
        args.bounces,
        normal_acceleration=rmap.normal_acceleration,
        energy=rmap.energy.value,
    )
    if "the compiled impact map returned" in run.ending.summary and rmap.advance is not python_advance:
        # The compiled impact map refused a step (a simultaneous impact, which the generated C does
        # not resolve, or a grazing or near-Zeno flight): the symbolic map's run names the ending.
        say(f"  {label}: the compiled run fails ({run.ending.summary}); the symbolic map's run names the ending")
        run = simulate_impacts(
            python_advance,
            x0,
            args.bounces,
            normal_acceleration=rmap.normal_acceleration,
            energy=rmap.energy.value,
        )
        if not strict:  # --backend auto: the rest of the analysis on the symbolic map as well
            say(f"  {label}: the analysis continues on the symbolic map")
            step, rmap.step, rmap.advance, tmp = python_step, python_step, python_advance, None
    if tmp is None:
        traj = run.trajectory
    else:  # the run on the compiled map; the Python walk only names a failure
        traj = simulate(step, x0, args.bounces)
        if traj.ok:
            run = replace(run, ending=replace(run.ending, kind=COMPLETED))
    say(f"  start: {origin}; section state {_fmt(x0)}")
    conserved, drift = conserved_along(rmap.energy, traj)
    cons = [rmap.energy] if conserved else []
    say(
        f"  energy along the run: {'conserved' if conserved else 'not conserved'} (max drift {drift:.2e}); "
        + ("the orbit is sought on the start's energy level" if conserved else "no conserved quantity is used")
        + ("" if model.mechanics.is_conservative else " (forces or damping act in flight: dE/dt = q_dot^T Q)")
        + (
            " (a guard moves in time: its impacts do work)"
            if any(g.dh_dt != 0 for g in model.guards) and not conserved
            else ""
        )
    )
    ending = run.ending
    say(f"  simulated {len(traj.states) - 1} map steps: {'ok' if traj.ok else ending.summary}")
    if args.period is not None:
        start = x0 if guess else traj.states[-1]
        say(f"  Newton on P^{args.period} from {'the start' if guess else 'the last state of the run'}")
        orbit = find_periodic_orbit(
            step, start, args.period, cons, tol, constraints=rmap.constraints(start), roundoff=rmap.roundoff
        )
    else:
        if not traj.ok:
            if ending.ok:  # the compiled map failed where the Python walk did not
                raise AnalysisError(f"the run from the start {traj.status}; give --period N to run Newton anyway")
            advice = ENDING_ADVICE[ending.kind]
            if "dying out" in ending.summary:
                advice = "no periodic orbit: the motion is dying out"
            raise AnalysisError(f"the run from the start ends: {ending.summary}; {advice}")
        orbit = orbit_from_trajectory(
            step, traj, cons, tol=tol, constraints=rmap.constraints(traj.states[-1]), roundoff=rmap.roundoff
        )
    guards = rmap.guards_along(orbit.points[0], orbit.period)
    say(
        f"periodic orbit: period {orbit.period} (map steps), Newton residual {orbit.residual:.2e} "
        f"(tolerance {orbit.tolerance:.2e}"
        + (f", conditioning kappa = {orbit.conditioning:.3g}" if orbit.conditioning else "")
        + ")"
    )
    if rmap.full is not None:
        say(f"  guards hit along one period: {', '.join(guards)}")
    for k, pt in enumerate(orbit.points):
        say(f"  point {k}: " + ", ".join(f"{n} = {v:.6f}" for n, v in zip(rmap.names, pt, strict=True)))
    if traj.ok and not guess:
        settled = settle_index(traj, orbit)
        if settled < len(traj.states):
            say(f"  the run is within 1e-6 of the orbit after {settled} map steps")
        else:
            say(f"  the run does not come within 1e-6 of the orbit in {len(traj.states) - 1} map steps")
    say(f"  det(zI - DP^{orbit.period}) coefficients (z^{orbit.points.shape[1]} first): {_fmt(orbit.charpoly)}")
    say(f"  multipliers of P^{orbit.period}: moduli {_moduli(orbit.multipliers)}")
    for name, quotient, cdrift in orbit.constraints:
        say(
            f"  trivial multiplier {abs(quotient):.6f}: the direction off the section ({name}: h = 0 is kept by "
            f"Newton, grad h is a left eigenvector to {cdrift:.1e}); it is no perturbation of the orbit"
        )
    if orbit.constraints:
        say(f"  multipliers on the section (the guard's tangent space): moduli {_moduli(orbit.tangent_multipliers)}")
    for name, quotient, gdrift in orbit.conserved:
        say(f"  {name} direction: multiplier {quotient.real:.12f} (grad {name} is a left eigenvector to {gdrift:.1e})")
    if orbit.conserved:
        on_level = _moduli(orbit.level_multipliers) if orbit.level_multipliers.size else "none (a 0-dimensional level)"
        say(f"  multipliers on the {', '.join(c[0] for c in orbit.conserved)} level: {on_level}")
    if orbit.family_dimension:
        say(
            f"  not isolated: a family of fixed points of P^{orbit.period} of dimension {orbit.family_dimension}"
            + (f" ({orbit.level_family_dimension} within the level set)" if orbit.conserved else "")
        )
    else:
        say(f"  isolated fixed point of P^{orbit.period}")
    radius = f" (spectral radius {orbit.spectral_radius_on_level:.6f})" if orbit.level_multipliers.size else ""
    say(f"verdict: {orbit.verdict}{radius}")
    # The perturbation run needs no Jacobians; it has at most --bounces periods, and numerical
    # flights (~0.1 s a step) get 200 periods at most, not 2000.
    value_step = step if tmp is not None else _values_only(rmap.advance)
    periods = min(2000 if rmap.roundoff <= 1e-15 else 200, args.bounces)
    ptest = perturbation_test(
        value_step, orbit, periods=periods, conserved=cons, constraints=rmap.constraints(orbit.points[0])
    )
    where = " along the level" if cons else ""
    say(f"exact map from a 1e-4 perturbation{where}: {ptest} (runs of at most {periods} periods)")
    return OrbitAnalysis(model.name, rmap.names, orbit, guards, ptest, periods)


def _values_only(advance: Callable[[np.ndarray], tuple[Impacts, np.ndarray | None]]) -> Step:
    """A Step without its Jacobian (for runs that only need the map's values)."""
    empty = np.zeros((0, 0))

    def step(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        imp, nxt = advance(x)
        if nxt is None:
            raise MapFailure(imp.message or f"status {imp.status}")
        return nxt, empty

    return step


def _check_on_guard(fs: FullSection, x: np.ndarray) -> None:
    """A full-section --start must lie on a guard (it is then projected onto it exactly)."""
    z = fs.full(x)
    guard = fs.section_guard(x)
    h = fs.guard_value(guard, z[: fs.n])
    if not abs(h) <= 1e-6 * (1.0 + float(np.max(np.abs(z[: fs.n])))):
        raise AnalysisError(
            f"--start: a full-section state is a post-impact state on a guard; this one is off guard '{guard}' "
            f"(h = {h:.3g})"
        )


def _square_families() -> None:
    import sympy as sp

    from derive.stability import fixed_points, linearise
    from verify.paper2.wedge_claims import derivation

    w = derivation()
    z = list(sp.symbols("V_r V_n V_n_prev", real=True))
    step = w.B_tilde * sp.Matrix(z)
    print("square wedge, alpha = 1 (paper 2 §III): Z[k+1] = B~ Z[k], Z = (V_r, |V_n[k]|, |V_n[k-1]|)")
    for n in (1, 2):
        fam = fixed_points(step, z, n)
        a, cp = linearise(w.B_tilde**n * sp.Matrix(z), z, fam.solutions[0])
        geo = {lam: len((a - lam * sp.eye(3)).nullspace()) for lam in a.eigenvals()}
        print(f"  period {n}: {fam.describe(z)}")
        print(f"    det(zI - B~^{n}) = {cp}; eigenvalues (algebraic) {a.eigenvals()}, eigenvectors (geometric) {geo}")
    print("  both families: a defective eigenvalue on |z| = 1 (Jordan block), so every orbit is unstable")


def pi_report(args: argparse.Namespace) -> int:
    import sympy as sp

    from verify.paper2.pi_control import simulate
    from verify.paper2.stability_claims import basin_table, pi_analysis

    if args.gains is not None:
        kp, ki = parse_numbers(args.gains, "--gains", 2)
        from verify.paper2.pi_control import Orbit
        from verify.paper2.wedge_control import PIControl

        pi = PIControl()
        inside = bool(sp.lambdify([pi.k_P, pi.k_I], pi.simple_region)(kp, ki))
        res = simulate(kp, ki, Orbit())
        print(
            f"PI law (13), k_P = {kp}, k_I = {ki}: {'inside' if inside else 'outside'} the derived region; "
            f"exact billiard from a 1e-3 perturbation: {res}"
        )
        return 0
    check_output_dir(args.figures)  # before the analysis, not after it
    a = pi_analysis()
    pi = a["pi"]
    print("PI law (13) on model (12), paper 2 §IV (state phi[k], V_n[k], V_n[k-1]):")
    print(f"  fixed point (derive.stability.fixed_points): {sp.sstr(pi.equilibrium)}, isolated")
    print(f"  A = {pi.A.tolist()}")
    print(f"  det(zI - A) = {sp.factor(pi.region.charpoly)}")
    print(f"  eigenvalues: {[sp.simplify(e) for e in pi.region.eigenvalues]}")
    print(f"  Jury conditions: {pi.region.text}")
    print(f"  simplified:      {sp.sstr(pi.simple_region)}   (i.e. 0 < k_I < k_P/2, k_P < 1)")
    print("  paper's region:  0 < k_P < 1 and 0 < k_I < (1 - k_P)/2")
    print(f"  grid cross-check (eigenvalue moduli): {a['checked'] - a['bad']}/{a['checked']} points agree")
    print("  exact moving-edge billiard from a perturbed orbit:")
    for (kp, ki), (inside, paper, res) in a["sims"].items():
        print(
            f"    k_P = {kp:<4} k_I = {ki:<5} derived {'in ' if inside else 'out'}  paper {'in ' if paper else 'out'}  -> {res}"
        )
    print("  basin estimate (fraction of 40 random perturbations of each scale that converge):")
    for line in basin_table(a["basins"]).split("; "):
        print(f"    {line}")
    out = Path(args.figures)
    write_atomic(figure_files(), out)
    print(f"wrote {out / 'pi_region.svg'} and {out / 'pi_region.png'}")
    return 0


def figure_files() -> dict[str, bytes]:
    """The figures directory (``--figures``): the (k_P, k_I) plot, the polar plots of paper 1's Figs. 3-4
    drawn from the committed reproduction (verify.reproduce), and the manifest."""
    from verify.reproduce import ROOT, figure_files

    return figure_files(ROOT / "generated" / "reproductions")


def energy_report(args: argparse.Namespace) -> int:
    import sympy as sp

    from verify.paper2.energy_control import approximate, exact
    from verify.paper2.stability_claims import E_ORBIT, VR_ORBIT, energy_analysis

    e_f, vr_f = float(E_ORBIT), float(VR_ORBIT)
    vnb = math.sqrt(2 * e_f)
    if args.epsilon is not None:
        (eps,) = parse_numbers(args.epsilon, "--epsilon", 1)
        if eps <= 0:
            raise AnalysisError(f"--epsilon: law (15) needs eps > 0, got {eps}")
        from verify.paper2.wedge_control import EnergyPreserving

        iv = EnergyPreserving().epsilon_interval(sp.sqrt(2 * E_ORBIT), VR_ORBIT)  # the interval only, not the grids
        inside = bool(iv.contains(sp.Float(eps)))
        ok = bool(approximate(np.array([vnb + 0.05]), np.array([vr_f + 0.05]), e_f, eps, vr_f)[0])
        print(
            f"law (15), eps = {eps}: {'inside' if inside else 'outside'} the stabilising interval "
            f"({float(iv.start):.6f}, {float(iv.end):.6f}); from a 0.05 "
            f"perturbation the map (14) {'converges' if ok else 'diverges'}, the exact billiard "
            f"{exact(vnb + 0.05, vr_f + 0.05, e_f, eps, vr_f)}"
        )
        return 0
    a = energy_analysis()
    print("energy-preserving law (15) on map (14), paper 2 §V (state V_n, V_r; one edge actuated by mu):")
    ep = a["ep"]
    print(f"  fixed points at mu = 0: {ep.equilibria.describe([ep.V_n, ep.V_r])}")
    print(f"  open loop at (V_n_bar, V_r_bar), mu = 0: A = {a['A'].tolist()}, B = {a['B'].tolist()}")
    print(f"  controllability: rank {a['rank']}; det[B, AB] = {a['drop'][0]} (rank drops at V_r_bar = 0)")
    print(f"  closed-loop eigenvalues (sign V_r_bar = -1): {a['eig']}")
    iv = a["interval"]
    print(
        f"  stabilising eps for |V_n_bar| = sqrt(11), V_r_bar = -1.7: {iv} = ({float(iv.start):.6f}, {float(iv.end):.6f})"
    )
    ex_lin = a["exact"]
    print(
        "  on the exact billiard (derive's Poincaré Jacobians, previous-mu memory): d/d mu_prev = "
        f"{_fmt(ex_lin['B_prev'].ravel())}, d/d mu_next = {_fmt(ex_lin['B_next'].ravel())}; stabilising eps: "
        + ", ".join(f"({lo:.6f}, {hi:.6f})" for lo, hi in ex_lin["intervals"])
        + f"; exact runs: eps = 0.19 {ex_lin['sims'][0.19]}, eps = 0.25 {ex_lin['sims'][0.25]}"
    )
    for eps, (approx_ok, ex) in a["sims"].items():
        print(f"    eps = {eps:<5} map (14) {'converges' if approx_ok else 'diverges '}  exact billiard {ex}")
    print("  basin on the energy level (fraction of a 50 x 50 grid of (V_n, V_r) that converges):")
    print("    " + ", ".join(f"eps = {e}: {100 * f:.1f}%" for e, f in a["basin"].items()))
    return 0


def run(model: ImpactModel, args: argparse.Namespace) -> int:
    """Dispatch on --law; errors become one message on stderr and exit status 2.

    Floating-point warnings are silenced: a run that overflows ends as "diverges", which is the answer.
    """
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        return _run(model, args)


def _run(model: ImpactModel, args: argparse.Namespace) -> int:
    try:
        control_cmd.check_options(args)
        if getattr(args, "controller", None) is not None:
            return control_cmd.report(model, args)
        _scan_options_check(args)
        if getattr(args, "scan", None) is not None:
            return stability_scan(model, args)
        if args.law == "none" and getattr(args, "through_contact", False):
            return contact_report(model, args)
        if args.law == "none":
            return orbit_report(model, args)
        if model.name != "wedge_billiard":
            raise AnalysisError(
                f"law '{args.law}' is paper 2's law for the square wedge billiard; for '{model.name}' use --law none "
                "(the uncontrolled orbit analysis)"
            )
        if args.law == "pi":
            return pi_gain_scan(args) if getattr(args, "scan_gains", None) is not None else pi_report(args)
        return energy_report(args)
    except ModelError as exc:
        print(f"impactgen: error: {exc}", file=sys.stderr)
        return 2


# ------------------------------------------------------------------ scans (sweeps)

#: The options of --law none that a parameter scan passes to every point's analysis.
SCAN_OPTIONS = ("start", "release", "sequence", "section", "eliminate", "tol", "period", "bounces", "backend")
#: Points per saved chunk: one orbit analysis takes seconds; one gain pair's perturbation runs take less.
STABILITY_CHUNK = 1
PI_CHUNK = 4
#: The sweep seeds (the perturbations of a gain pair derive from its point seed).
PI_SCAN_SEED = 20260213
STABILITY_SCAN_SEED = 0
DEFAULT_SIZE = 0.1
DEFAULT_PERTURBATIONS = 40
MAX_SCAN_POINTS = 100_000
MAX_PERTURBATIONS = 100_000
PI_CSV = "pi_gain_scan.csv"
STABILITY_CSV = "stability_scan.csv"


def _range_arg(text: str, what: str) -> tuple[float, float, int]:
    """START:STOP:N (finite START <= STOP, integer N >= 1) or an ArgumentTypeError naming ``what``."""
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{what} {text!r}: expected START:STOP:N")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} {text!r}: START and STOP must be numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise argparse.ArgumentTypeError(f"{what} {text!r}: START and STOP must be finite")
    if lo > hi:
        raise argparse.ArgumentTypeError(f"{what} {text!r}: START must not exceed STOP")
    try:
        n = int(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} {text!r}: N must be an integer") from None
    if not 1 <= n <= MAX_SCAN_POINTS:
        raise argparse.ArgumentTypeError(f"{what} {text!r}: N must be between 1 and {MAX_SCAN_POINTS}")
    return lo, hi, n


def scan_arg(text: str) -> tuple[str, float, float, int]:
    """argparse type of --scan: NAME=START:STOP:N."""
    name, eq, rng = text.partition("=")
    name = name.strip()
    if not eq or not name.isidentifier():
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=START:STOP:N with NAME a model parameter")
    return (name, *_range_arg(rng.strip(), name))


def gains_scan_arg(text: str) -> tuple[tuple[float, float, int], tuple[float, float, int]]:
    """argparse type of --scan-gains: KP0:KP1:N,KI0:KI1:M."""
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"{text!r}: expected KP0:KP1:N,KI0:KI1:M")
    kp, ki = _range_arg(parts[0].strip(), "k_P"), _range_arg(parts[1].strip(), "k_I")
    if kp[2] * ki[2] > MAX_SCAN_POINTS:
        raise argparse.ArgumentTypeError(f"{text!r}: at most {MAX_SCAN_POINTS} gain pairs")
    return kp, ki


def add_scan_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The scan options of ``impactgen stability`` and the sweep options (:func:`impactgen.cli.common.add_sweep_arguments`)."""
    from impactgen.cli.common import add_sweep_arguments

    group = p.add_argument_group("scans (run as sweeps: saved chunk by chunk, --resume after an interruption)")
    group.add_argument(
        "--scan",
        type=scan_arg,
        metavar="NAME=START:STOP:N",
        help="--law none: run the analysis at N values of the model parameter NAME from START to STOP (the other "
        "parameters at their defaults); prints value, orbit found, max |multiplier| and verdict per value",
    )
    group.add_argument(
        "--scan-gains",
        type=gains_scan_arg,
        metavar="KP0:KP1:N,KI0:KI1:M",
        help="--law pi: the fraction of --perturbations random perturbations of scale --size from which the exact "
        "billiard converges under law (13), on the N x M grid of gains, with the derived and the paper's regions",
    )
    group.add_argument(
        "--size",
        type=positive_float,
        metavar="S",
        help=f"--scan-gains: the perturbations' scale in (V_r, V_n, phi) (default {DEFAULT_SIZE})",
    )
    group.add_argument(
        "--perturbations",
        type=int_between(1, MAX_PERTURBATIONS),
        metavar="K",
        help=f"--scan-gains: random perturbations per gain pair (default {DEFAULT_PERTURBATIONS})",
    )
    group.add_argument(
        "--scan-out",
        metavar="DIR",
        help=f"write the scan's table as DIR/{PI_CSV} (--scan-gains) or DIR/{STABILITY_CSV} (--scan), with a manifest",
    )
    group.add_argument(
        "--work",
        default="build/sweeps",
        metavar="DIR",
        help="where the scan's sweep chunks go (default build/sweeps; a fresh sweep unless --resume)",
    )
    add_sweep_arguments(p)
    return p


def _scan_options_check(args: argparse.Namespace) -> None:
    """Scan options without the scan they belong to, and scans with options they contradict."""
    scan, gains = getattr(args, "scan", None), getattr(args, "scan_gains", None)
    if scan is not None and gains is not None:
        raise AnalysisError("give either --scan (a model parameter) or --scan-gains (law (13)'s gains), not both")
    if gains is None:
        for opt in ("size", "perturbations"):
            if getattr(args, opt, None) is not None:
                raise AnalysisError(f"--{opt} belongs to --scan-gains (the PI law's basin scan)")
    if scan is None and gains is None:
        if getattr(args, "scan_out", None) is not None:
            raise AnalysisError("--scan-out writes a scan's table; give --scan or --scan-gains")
        if getattr(args, "resume", False):
            raise AnalysisError("--resume continues a scan's sweep; give --scan or --scan-gains")
    if scan is not None and args.law != "none":
        raise AnalysisError(f"--scan runs the uncontrolled analysis (--law none), not --law {args.law}")
    if gains is not None:
        if args.law != "pi":
            raise AnalysisError("--scan-gains scans the PI law's gains: use it with --law pi")
        if args.gains is not None:
            raise AnalysisError("give either --gains (one gain pair) or --scan-gains (a grid), not both")


def pi_gain_scan(args: argparse.Namespace) -> int:
    """--law pi --scan-gains: the basin fraction on a grid of gains (a sweep of :func:`verify.paper2.pi_control.basin_task`)."""
    from impactgen.analysis.sweep import Sweep
    from verify.paper2.pi_control import basin_task

    (kp0, kp1, n), (ki0, ki1, m) = args.scan_gains
    size = args.size if args.size is not None else DEFAULT_SIZE
    count = args.perturbations if args.perturbations is not None else DEFAULT_PERTURBATIONS
    kps = np.linspace(kp0, kp1, n).tolist()
    kis = np.linspace(ki0, ki1, m).tolist()
    points = [{"k_p": kp, "k_i": ki, "size": size, "perturbations": count} for kp in kps for ki in kis]
    sweep = Sweep(basin_task, points, chunk_size=PI_CHUNK, seed=PI_SCAN_SEED)
    name = f"pi-gains-kp{kp0:g}_{kp1:g}x{n}-ki{ki0:g}_{ki1:g}x{m}-size{size:g}-k{count}"
    rows, wall, how = run_scan(sweep, name, args)
    print(
        f"PI law (13) on the exact billiard: {len(rows)} gain pairs, {count} random perturbations of scale {size:g} "
        f"each; {wall:.1f} s ({how})"
    )
    print(f"  {'k_P':>10}  {'k_I':>10}  {'converging':>10}  {'derived region':<14}  paper region")
    for r in rows:
        print(
            f"  {r['k_p']:>10.6g}  {r['k_i']:>10.6g}  {100 * r['fraction']:>9.1f}%  "
            f"{'in' if r['inside_derived_region'] else 'out':<14}  {'in' if r['inside_paper_region'] else 'out'}"
        )
    if args.scan_out is not None:
        header = ["k_p", "k_i", "size", "perturbations", "converged", "fraction", "inside_derived_region"]
        header.append("inside_paper_region")
        table = [
            [
                repr(r["k_p"]),
                repr(r["k_i"]),
                repr(r["size"]),
                r["perturbations"],
                r["converged"],
                repr(r["fraction"]),
                int(r["inside_derived_region"]),
                int(r["inside_paper_region"]),
            ]
            for r in rows
        ]
        path = write_csv(args.scan_out, PI_CSV, header, table, "PI gain scan (impactgen stability --scan-gains)")
        print(f"wrote {path}")
    return 0


def scanned_model(spec: str, parameter: str, value: float) -> ImpactModel:
    """The model ``spec`` (a built-in name or a TOML path) with ``parameter``'s default set to ``value``.

    The model file is read as data and rebuilt (:func:`derive.loader.from_dict`), so the parameter
    vector is the default one with ``value`` at ``parameter``'s position and every part of the
    analysis that reads ``parameter_values`` sees it.  Raises a ModelError (one line) for an unknown
    parameter or a value the model rejects.
    """
    from derive.loader import from_dict
    from derive.schema import read_model_data

    data, source = read_model_data(spec)
    params = data.get("parameters", {})
    if parameter not in params:
        raise AnalysisError(_unknown_parameter(str(data.get("name", spec)), parameter, list(params)))
    data["parameters"] = {**params, parameter: float(value)}
    return from_dict(data, source=source)


def _unknown_parameter(model: str, parameter: str, names: list[str]) -> str:
    have = ", ".join(names) if names else "none"
    return f"--scan: model '{model}' has no parameter {parameter!r}; its parameters are {have}"


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(float(x)) else None


def stability_scan_task(point: dict[str, Any], seed: int) -> dict[str, Any]:
    """One value of a ``--scan``: the --law none analysis of ``point["model"]`` (a built-in name or an absolute
    TOML path) with ``point["parameter"] = point["value"]``, under ``point["options"]`` (:data:`SCAN_OPTIONS`).

    Returns the value, ``orbit_found``, and for a found orbit its ``period``, ``residual``, ``points``,
    ``multipliers`` ([re, im] pairs by modulus), ``max_abs_multiplier``, ``level_multipliers`` (moduli),
    ``spectral_radius_on_level``, ``verdict`` and ``perturbation``; ``error``: the one-line reason
    the analysis stopped (the message of ``impactgen stability``'s exit status 2), else None.
    ``seed`` is unused (the analysis is deterministic).
    """
    del seed
    value = float(point["value"])
    res: dict[str, Any] = {"parameter": point["parameter"], "value": value, "orbit_found": False, "error": None}
    opts = argparse.Namespace(**{k: point["options"].get(k) for k in SCAN_OPTIONS})
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            model = scanned_model(point["model"], point["parameter"], value)
            a = orbit_analysis(model, opts, say=lambda line: None, families=False)
        except ModelError as exc:
            res["error"] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return res
    orbit = a.orbit
    mult = sorted(np.asarray(orbit.multipliers, dtype=complex), key=abs)
    level = sorted(np.abs(np.asarray(orbit.level_multipliers, dtype=complex)).tolist())
    res.update(
        orbit_found=True,
        period=int(orbit.period),
        residual=_finite(orbit.residual),
        points=[[_finite(x) for x in row] for row in np.asarray(orbit.points, dtype=float)],
        names=list(a.names),
        guards=list(a.guards),
        multipliers=[[_finite(z.real), _finite(z.imag)] for z in mult],
        max_abs_multiplier=_finite(max(abs(z) for z in mult)) if mult else None,
        level_multipliers=[_finite(x) for x in level],
        spectral_radius_on_level=_finite(orbit.spectral_radius_on_level) if orbit.level_multipliers.size else None,
        verdict=orbit.verdict,
        perturbation=a.perturbation,
    )
    return res


def stability_scan(model: ImpactModel, args: argparse.Namespace) -> int:
    """--law none --scan NAME=START:STOP:N: the orbit analysis at each value (a sweep of :func:`stability_scan_task`)."""
    from derive.schema import builtin_names
    from impactgen.analysis.sweep import Sweep

    name, lo, hi, n = args.scan
    names = [p.name for p in model.parameters]
    if name not in names:
        raise AnalysisError(_unknown_parameter(model.name, name, names))
    spec = str(args.model)
    if spec not in builtin_names():
        spec = str(Path(spec).resolve())
    options = {k: getattr(args, k, None) for k in SCAN_OPTIONS}
    values = np.linspace(lo, hi, n).tolist()
    points = [{"model": spec, "parameter": name, "value": v, "options": options} for v in values]
    sweep = Sweep(stability_scan_task, points, chunk_size=STABILITY_CHUNK, seed=STABILITY_SCAN_SEED)
    default = model.parameter_values[names.index(name)]
    work_name = f"stability-{model.name}-{name}{lo:g}_{hi:g}x{n}"
    rows, wall, how = run_scan(sweep, work_name, args)
    print(
        f"--law none on '{model.name}' at {n} values of {name} (default {default:g}), the other parameters at their "
        f"defaults; {wall:.1f} s ({how})"
    )
    print(f"  {name:>12}  orbit  period  {'max |mult|':>10}  {'radius':>10}  verdict")
    for r in rows:
        if not r["orbit_found"]:
            print(f"  {r['value']:>12.6g}  no     {'':>6}  {'':>10}  {'':>10}  {r['error']}")
            continue
        mx, rho = r["max_abs_multiplier"], r["spectral_radius_on_level"]
        print(
            f"  {r['value']:>12.6g}  yes    {r['period']:>6}  {'' if mx is None else f'{mx:.6f}':>10}  "
            f"{'' if rho is None else f'{rho:.6f}':>10}  {r['verdict']}"
        )
    print(
        "  (max |mult|: over all multipliers of P^period; radius: the spectral radius on the level set, the verdict's)"
    )
    if args.scan_out is not None:
        header = ["parameter", "value", "orbit_found", "period", "max_abs_multiplier", "spectral_radius_on_level"]
        header += ["multiplier_moduli", "verdict", "perturbation", "error"]
        table = [
            [
                r["parameter"],
                repr(r["value"]),
                int(r["orbit_found"]),
                r.get("period", ""),
                csv_num(r.get("max_abs_multiplier")),
                csv_num(r.get("spectral_radius_on_level")),
                " ".join(f"{math.hypot(*z):.12g}" for z in r.get("multipliers", []) if None not in z),
                r.get("verdict", ""),
                r.get("perturbation", ""),
                r["error"] or "",
            ]
            for r in rows
        ]
        path = write_csv(
            args.scan_out, STABILITY_CSV, header, table, "stability parameter scan (impactgen stability --scan)"
        )
        print(f"wrote {path}")
    return 0

"""``impactgen stability MODEL --controller NAME``: a declared feedback law's stability region (issue 18).

The analysis is :mod:`derive.control`'s: the closed loop of the Poincaré map and the law, its
linearisation at the target (symbolic in the gains), the Jury conditions and their simplified
region, per-gain intervals and the controllability of the open loop.  The report adds the
cross-checks: eigenvalue moduli on a grid of gains against the region, central differences of the
closed loop against its Jacobian, and exact closed-loop runs at gains inside and outside the
region.  ``--gains`` runs the closed loop at given gains; ``--basin N`` estimates the basin from N
random perturbations of each size, run as a sweep (:mod:`impactgen.analysis.sweep`: chunks under ``--work``,
``--resume``, the executors).
"""

from __future__ import annotations

import argparse
import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from derive.control import (
    GAIN_RANGE,
    ClosedLoop,
    ClosedLoopFailure,
    Controller,
    ControllerAnalysis,
    analyse,
    grid_check,
    load_controller_file,
    run,
)
from derive.model import ImpactModel
from derive.orbits import AnalysisError
from impactgen.cli.common import parse_numbers, run_scan

#: Relative perturbation sizes of --basin.
BASIN_SIZES = (1e-3, 1e-2, 0.05, 0.1)


def pick(model: ImpactModel, name: str, path: str | None) -> Controller:
    """The controller ``name`` of the model (or of the controller file ``path``)."""
    declared = load_controller_file(path, model) if path else model.controllers
    if not declared:
        raise AnalysisError(
            f"model '{model.name}' declares no controllers; add [[controllers]] tables to the model file or give "
            "--controllers FILE"
        )
    for c in declared:
        if c.name == name:
            return c
    names = ", ".join(c.name for c in declared)
    raise AnalysisError(
        f"--controller: no controller named {name!r}; {('the file' if path else model.name)} declares {names}"
    )


def parse_gains(text: str, c: Controller) -> list[float]:
    """--gains: values in declared order (``0.5,0.1``) or by name (``k_P=0.5,k_I=0.1``; others keep their defaults)."""

    names = [g.name for g in c.gains]
    if "=" not in text:
        return parse_numbers(text, "--gains", len(names))
    out = dict(zip(names, c.defaults, strict=True))
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in out:
            raise AnalysisError(
                f"--gains: expected NAME=VALUE with NAME one of {', '.join(names)}, got {part.strip()!r}"
            )
        (out[key],) = parse_numbers(value, f"--gains {key}", 1)
    return [out[n] for n in names]


def _fmt_interval(lo: float, hi: float) -> str:
    a = "-inf" if lo <= -GAIN_RANGE else f"{lo:.6g}"
    b = "inf" if hi >= GAIN_RANGE else f"{hi:.6g}"
    return f"({a}, {b})"


def _gains_text(c: Controller, gains: Sequence[float]) -> str:
    return ", ".join(f"{g.name} = {v:g}" for g, v in zip(c.gains, gains, strict=True))


def region_text(an: ControllerAnalysis) -> str:
    """The region for display: simplified where it could be (numbers that are not small rationals with 6
    digits); otherwise each Jury condition as a polynomial in the gains with 6-digit coefficients, > 0."""
    big = [r for r in an.simple.atoms(sp.Rational) if r.q > 1000] if isinstance(an.simple, sp.Basic) else []
    if not big:
        return sp.sstr(an.simple)
    if an.simple != an.region:  # simplified (linear pieces): its bounds with 6-digit numbers
        return sp.sstr(an.simple.xreplace({r: sp.Float(float(r), 6) for r in big})) + " (numeric coefficients)"
    parts = []
    for rel in an.conditions:
        form = sp.expand(rel.lhs - rel.rhs) if isinstance(rel, sp.StrictGreaterThan) else sp.expand(rel.rhs - rel.lhs)
        parts.append(f"{sp.sstr(sp.N(form, 6))} > 0")
    return " & ".join(parts) + " (numeric coefficients)"


def sample_gains(an: ControllerAnalysis) -> list[list[float]]:
    """Gains to run the exact closed loop at: the defaults, and for each gain (the others at their defaults)
    the middle of each stabilising interval and a point 20 % of its width beyond each finite end."""
    c = an.loop.c
    out = [list(c.defaults)]
    for i, g in enumerate(c.gains):
        for lo, hi in an.intervals.get(g.name, []):
            width = (hi - lo) if hi < GAIN_RANGE and lo > -GAIN_RANGE else 1.0
            pts = [0.5 * (lo + hi)] if hi < GAIN_RANGE and lo > -GAIN_RANGE else []
            if lo > -GAIN_RANGE:
                pts.append(lo - 0.2 * width)
            if hi < GAIN_RANGE:
                pts.append(hi + 0.2 * width)
            for v in pts:
                k = list(c.defaults)
                k[i] = v
                out.append(k)
    return out


def report(model: ImpactModel, args: argparse.Namespace, say: Callable[[str], Any] = print) -> int:
    """Print the controller's analysis (see the module docstring); 0 on success."""
    c = pick(model, args.controller, getattr(args, "controllers", None))
    gains_run = parse_gains(args.gains, c) if args.gains is not None else None
    loop = ClosedLoop(model, c)
    say(f"controller '{c.name}' of {model.name}" + (f": {c.description}" if c.description else ""))
    seq = ", ".join(c.sequence)
    say(
        f"  one step: the impacts {seq}; the section is post-impact on '{c.sequence[-1]}' ({', '.join(loop.pm.state_names)})"
    )
    origin = "given" if c.target is not None else "located from the guess (the uncontrolled map's fixed point)"
    say(
        f"  target ({origin}): "
        + ", ".join(f"{n} = {v + 0.0:.10g}" for n, v in zip(loop.names, loop.target, strict=True))
    )
    if gains_run is not None:
        return _run_at(loop, c, gains_run, say)
    an = analyse(loop)
    lin = an.lin
    say(
        f"  closed-loop state: {', '.join(lin.names)}"
        + (f" ({', '.join(lin.dropped)} dropped: cyclic, not read by the law, multiplier 1)" if lin.dropped else "")
    )
    how = (
        f"every coefficient recognised as a rational (largest change {lin.change:.1e})"
        if lin.exact
        else "coefficients shown as floats where they are not small rationals"
    )
    exact_f = [not [r for r in f.atoms(sp.Rational) if r.q > 1000] for f in lin.factors]
    cp = sp.Mul(*[sp.factor(f) if ok else sp.N(f, 6) for f, ok in zip(lin.factors, exact_f, strict=True)])
    say(f"  det(zI - J) = {sp.sstr(cp)}   ({how})")
    if lin.deflated:
        say(
            f"  {lin.deflated} factor z - 1 removed for the conserved {', '.join(c.conserved)} (the analysis is on its level set)"
        )
    say(f"  Jury conditions: {len(an.conditions)}")
    say(f"  region: {region_text(an)}")
    for g in c.gains:
        ivs = an.intervals[g.name]
        others = [f"{o.name} = {v:g}" for o, v in zip(c.gains, c.defaults, strict=True) if o != g]
        say(
            f"  {g.name} stabilises in "
            + (" and ".join(_fmt_interval(lo, hi) for lo, hi in ivs) if ivs else "no interval")
            + (f" (with {', '.join(others)})" if others else "")
        )
    say(
        f"  controllability of the open loop at the target: rank {an.rank} of {lin.a.shape[0]} "
        f"(inputs: {', '.join(lin.input_names)}); singular values of [B, AB, ...]: "
        + ", ".join(f"{v:.3g}" for v in an.singular)
        + (" (the conserved quantity is not controllable)" if c.conserved and an.rank < lin.a.shape[0] else "")
    )
    failed: list[str] = []  # cross-checks that disagree or compared nothing (issue 33 §2: never "0/0 agree")
    checked, bad, grids = grid_check(an)
    shape = " x ".join(str(len(g)) for g in grids)
    if checked == 0:
        say(f"  grid cross-check (eigenvalue moduli of J on {shape} gains): not run: no grid point could be evaluated")
        failed.append("the grid cross-check compared no point")
    else:
        say(
            f"  grid cross-check (eigenvalue moduli of J on {shape} gains): {checked - bad}/{checked} points agree with the region"
        )
        if bad:
            failed.append(f"the grid cross-check disagrees at {bad} of {checked} points")
    try:
        fd, one_sided = loop.numeric_jacobian(c.defaults)
        jd = np.asarray(lin.numeric(*c.defaults), dtype=float)
        if not lin.dropped:
            err = float(np.max(np.abs(fd - jd))) / (1.0 + float(np.max(np.abs(jd))))
            tol = 1e-4 if one_sided else 1e-6
            how = (
                f" (one-sided in {', '.join(one_sided)}: the other side moves a guard into the state)"
                if one_sided
                else ""
            )
            verdict = (
                f"agree (relative error below {tol:g}){how}" if err < tol else f"DISAGREE (relative error {err:.1e})"
            )
            say(f"  differences of the closed loop against J at the default gains: {verdict}")
            if err >= tol:
                failed.append(f"the closed loop's differences disagree with J (relative error {err:.1e})")
    except ClosedLoopFailure as exc:
        say(f"  differences of the closed loop: not taken ({exc})")
    compared = (
        "not compared (--backend python)" if getattr(args, "backend", "auto") == "python" else generated_check(loop)
    )
    say(f"  the generated C: {compared}")
    f_region = sp.lambdify(list(c.gains), an.region, "numpy")
    say(
        "  exact closed-loop runs from a 1e-3 perturbation (at most 600 steps; undecided: neither converged nor diverged):"
    )
    agree = total = undefined = 0
    for k in sample_gains(an):
        inside = bool(f_region(*k))
        res = run(loop, k)
        say(f"    {_gains_text(c, k)}: {'inside ' if inside else 'outside'} the region -> {res}")
        if res == "undefined":
            undefined += 1
            continue
        total += 1
        agree += (res == "converges") == inside
    if total == 0:
        failed.append("no exact closed-loop run was decided")
    elif agree < total:
        failed.append(f"{total - agree} of {total} exact runs contradict the region")
    say(
        f"  runs consistent with the region: {agree}/{total}"
        + (
            f"; {undefined} undefined (the law moves the guard the state starts on through it; controls are held "
            "over a flight)"
            if undefined
            else ""
        )
    )
    if getattr(args, "basin", None):
        fr, how = basin_sweep(args, c, list(c.defaults))
        say(
            f"  basin at the default gains (fraction of {args.basin} random perturbations of each relative size that "
            "converge): " + ", ".join(f"{s:g}: {100 * v:.0f}%" for s, v in fr.items()) + f" ({how})"
        )
    verdict = "stabilised" if an.stable_at_defaults else "not stabilised"
    say(
        f"verdict: at the default gains ({_gains_text(c, c.defaults)}) the target is {verdict} "
        f"(spectral radius {an.radius_at_defaults:.6f}" + (" on the level set" if lin.deflated else "") + ")"
    )
    if failed:
        say(f"cross-checks FAILED: {'; '.join(failed)}")
        return 1
    return 0


def generated_check(loop: ClosedLoop) -> str:
    """The generated C's section-map Jacobians (``NAME_GUARD_poincare_jac_x`` and ``_jac_u``) at the target
    against derive's, which the linearisation uses: a line for the report.  The generated code has
    single-impact maps of closed-form flights on the default section; other loops say why not."""
    from derive.flight import polynomial_guard_times
    from derive.poincare import make_section
    from impactgen.runtime.compiled import CompiledUnavailable, library

    c, model = loop.c, loop.model
    if len(c.sequence) != 1:
        return (
            f"not compared: the generated code has single-impact section maps, this step has {len(c.sequence)} impacts"
        )
    guard = c.sequence[0]
    assert loop.pm.section is not None
    if loop.pm.section.eliminate != make_section(model, guard).eliminate:
        return f"not compared: the generated map eliminates {make_section(model, guard).eliminate}, the law's section {c.eliminate}"
    base = f"{model.name}_{guard}_poincare"
    if not polynomial_guard_times(model):  # known before compiling anything
        return f"not compared: {base} is not generated (the flights are integrated numerically)"
    try:
        lib = library(model)
    except CompiledUnavailable as exc:
        return f"not compared: {exc}"
    if f"{base}_jac_x" not in lib.functions:
        return f"not compared: {base} is not generated (the flights are integrated numerically)"
    x, up = loop._split(loop.target)
    w, _ = loop.law(loop.target, loop.bar_values(loop.target), c.defaults)
    res = loop.pm(x, up, w, loop.p, jacobian=True)
    args = (x, up, w[0][0], w[0][1], loop.p)
    rx, ru = lib.call(f"{base}_jac_x", *args), lib.call(f"{base}_jac_u", *args) if loop.nu else None
    if rx.status != 0 or (ru is not None and ru.status != 0):
        return f"not compared: {base}_jac_x returns {lib.status_name(rx.status)}"
    assert res.jac_x is not None and res.jac_u_prev is not None
    d = loop.d
    mine = [res.jac_x] + ([np.hstack([res.jac_u_prev, res.jac_controls[0]])] if ru is not None else [])
    theirs = [rx.outputs["J"].reshape(d, d)] + ([ru.outputs["J"].reshape(d, -1)] if ru is not None else [])
    err = max(
        float(np.max(np.abs(a - b))) / (1.0 + float(np.max(np.abs(a)))) for a, b in zip(mine, theirs, strict=True)
    )
    names = f"{base}_jac_x" + (", _jac_u" if ru is not None else "")
    return f"{names} at the target {'agree' if err < 1e-9 else 'DISAGREE'} with derive's (relative {'< 1e-9' if err < 1e-9 else f'{err:.1e}'})"


#: The seed of the --basin sweep (each size's perturbations are drawn from its point seed).
BASIN_SEED = 20261224


@functools.cache
def _loop(model: str, controllers: str | None, name: str) -> ClosedLoop:
    """A worker's closed loop for :func:`basin_task` (built once per process)."""
    import derive

    m = derive.load(model)
    return ClosedLoop(m, pick(m, name, controllers))


def basin_task(point: dict[str, Any], seed: int) -> dict[str, Any]:
    """A sweep task (:mod:`impactgen.analysis.sweep`): from how many of ``point["perturbations"]`` random perturbations
    of relative size ``point["size"]`` the closed loop of controller ``point["controller"]`` of model
    ``point["model"]`` (or of the file ``point["controllers"]``) converges at ``point["gains"]``.  The
    perturbations are :func:`derive.control.run`'s, seeded by :func:`impactgen.analysis.sweep.perturbation_seeds`."""
    import warnings

    from impactgen.analysis.sweep import perturbation_seeds

    loop = _loop(point["model"], point.get("controllers"), point["controller"])
    count, size = int(point["perturbations"]), float(point["size"])
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        converged = sum(run(loop, point["gains"], size, seed=s) == "converges" for s in perturbation_seeds(seed, count))
    return {"size": size, "perturbations": count, "converged": int(converged), "fraction": converged / count}


def basin_sweep(args: argparse.Namespace, c: Controller, gains: list[float]) -> tuple[dict[float, float], str]:
    """--basin N: one sweep point per size in :data:`BASIN_SIZES` (chunks under --work, --resume, the executors)."""
    from impactgen.analysis.sweep import Sweep

    model = args.model
    controllers = str(Path(args.controllers).resolve()) if getattr(args, "controllers", None) else None
    if Path(model).exists():
        model = str(Path(model).resolve())
    points = [
        {
            "model": model,
            "controllers": controllers,
            "controller": c.name,
            "gains": gains,
            "size": s,
            "perturbations": args.basin,
        }
        for s in BASIN_SIZES
    ]
    sweep = Sweep(basin_task, points, chunk_size=1, seed=BASIN_SEED)
    tag = "-".join(f"{v:g}" for v in gains)
    rows, _, how = run_scan(sweep, f"controller-basin-{c.name}-{tag}-k{args.basin}", args)
    return {r["size"]: r["fraction"] for r in rows}, how


def _run_at(loop: ClosedLoop, c: Controller, gains: list[float], say: Callable[[str], Any]) -> int:
    an = analyse(loop)
    inside = bool(sp.lambdify(list(c.gains), an.region, "numpy")(*gains))
    from derive.stability import spectral_radius

    with np.errstate(all="ignore"):
        jac = np.asarray(an.lin.numeric(*gains), dtype=float)
    if not np.all(np.isfinite(jac)):
        raise AnalysisError(
            f"the closed loop's linearisation is not finite at {_gains_text(c, gains)} (the gains overflow the "
            f"law); give gains within [-{GAIN_RANGE:g}, {GAIN_RANGE:g}], where the region is sought"
        )
    rho = spectral_radius(jac, an.lin.deflated)
    res = run(loop, gains)
    say(
        f"  {_gains_text(c, gains)}: {'inside' if inside else 'outside'} the region (spectral radius {rho:.6f}); "
        f"the exact closed loop from a 1e-3 perturbation {res}"
    )
    return 0


def check_options(args: argparse.Namespace) -> None:
    """--controller excludes --law pi|energy and the uncontrolled analysis's scans."""
    if getattr(args, "controller", None) is None:
        if getattr(args, "controllers", None) is not None:
            raise AnalysisError("--controllers FILE needs --controller NAME")
        if getattr(args, "basin", None) is not None:
            raise AnalysisError("--basin needs --controller NAME")
        return
    if args.law != "none":
        raise AnalysisError(
            f"--controller and --law {args.law} exclude each other (--law {args.law} is paper 2's own derivation)"
        )
    for opt in ("scan", "scan_gains", "start", "release", "period"):
        if getattr(args, opt, None) is not None:
            raise AnalysisError(
                f"--{opt.replace('_', '-')} does not apply to --controller (the controller declares its target)"
            )
    if getattr(args, "through_contact", False):
        raise AnalysisError("--through-contact does not apply to --controller")

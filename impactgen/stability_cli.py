"""``impactgen stability MODEL [--law none|pi|energy]``: the stability analysis in readable form.

* ``--law none`` (any model with a closed-form Poincaré map): simulate the
  uncontrolled map from ``--start`` (a section state) or ``--release`` (positions,
  from rest; ``disk_on_parabola`` defaults to paper 1 Fig. 5's (0.3, 1.0, 0)),
  detect the period, Newton, multipliers with conserved quantities split off,
  family dimension, the verdict on the level set and a perturbation run
  (:mod:`derive.stability`); ``--eliminate`` chooses the section's eliminated
  coordinate and ``--backend c`` runs it all on freshly generated, compiled C (models whose
  generated code has no Poincaré function for the section, and full-state sections, fall
  back to the symbolic map, with a note).  On ``wedge_billiard`` it first prints paper 2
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
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from derive import ImpactModel
from derive.errors import ModelError
from derive.orbits import ConservedQuantity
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
from impactgen.output import check_output_dir, write_atomic

#: Built-in starts for ``--law none`` (positions released from rest).
DEFAULT_RELEASE = {"disk_on_parabola": [0.3, 1.0, 0.0]}
#: Bounds on the work one command line can ask for (Newton on P^N costs N map steps per iteration).
MAX_PERIOD = 1000
MAX_BOUNCES = 1_000_000
#: The wedge's default start: a post-impact state on the right edge, off every orbit (r, V_r, V_n at 45 deg).
WEDGE_START = (1.3, 0.4, 1.1)


def parse_numbers(text: str, what: str, count: int | None = None) -> list[float]:
    """Comma-separated finite numbers, or an AnalysisError naming the option."""
    parts = [t.strip() for t in text.split(",")]
    out = []
    for t in parts:
        try:
            v = float(t)
        except ValueError:
            raise AnalysisError(f"{what}: {t!r} is not a number (expected comma-separated numbers)") from None
        if not math.isfinite(v):
            raise AnalysisError(f"{what}: {t!r} is not finite")
        out.append(v)
    if count is not None and len(out) != count:
        raise AnalysisError(f"{what}: expected {count} numbers, got {len(out)}")
    return out


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:.6g}" for x in np.asarray(v, dtype=float)) + "]"


def _moduli(m: np.ndarray) -> str:
    return ", ".join(f"{abs(x):.6f}" for x in sorted(m, key=abs))


def orbit_report(model: ImpactModel, args: argparse.Namespace) -> int:
    """--law none: the uncontrolled orbit analysis of any model (--backend c: on freshly generated, compiled C)."""
    if args.backend == "c":
        import tempfile

        with tempfile.TemporaryDirectory(prefix="impactgen-stability-") as tmp:
            return _orbit_report(model, args, Path(tmp))
    return _orbit_report(model, args, None)


def _c_step(model: ImpactModel, rp: ReducedPoincare, tmp: Path) -> Step | None:
    """The compiled Poincaré step, or None (with a note) when the generated C has none for this model."""
    from derive.errors import UnsupportedModelError
    from impactgen import codegen
    from verify.cbuild import BuildError, CLibrary, build, compiler
    from verify.cbuild import poincare_step as c_poincare_step

    if compiler() is None:
        raise AnalysisError("--backend c needs a C compiler (cc, gcc or clang on PATH, or $CC)")
    if rp.sequence != [rp.guard]:
        raise AnalysisError(
            f"--backend c: the generated code has single-impact Poincaré maps only, not the sequence {rp.sequence}"
        )
    out = tmp / model.name
    try:
        files = codegen.render(model)
    except UnsupportedModelError as exc:
        print(f"  --backend c: no generated code for this model ({exc.message}); using the symbolic map instead")
        return None
    codegen.write_atomic(files, out)
    try:
        build(out)
    except BuildError as exc:
        raise AnalysisError(f"--backend c: the generated code does not compile: {exc}") from None
    lib = CLibrary(out)
    name = f"{model.name}_{rp.guard}_poincare"
    if name not in lib.functions:
        print(
            f"  --backend c: the generated code has no {name} (models without closed-form flights have none); "
            "using the symbolic map instead"
        )
        return None
    return c_poincare_step(lib, rp, model.parameter_values)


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


def _orbit_report(model: ImpactModel, args: argparse.Namespace, tmp: Path | None) -> int:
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
    if tmp is not None:
        if rmap.reduced is None:
            print(
                "  --backend c: the generated code has Poincaré maps on reduced sections only; "
                "the full-state section uses the symbolic map"
            )
            tmp = None
        else:
            c_step = _c_step(model, rmap.reduced, tmp)
            if c_step is None:
                tmp = None
            else:
                step = c_step
    if model.name == "wedge_billiard" and args.sequence is None:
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
        print(
            f"uncontrolled impact map of '{model.name}' on the full post-impact state ({names}) (u = 0): {what}; "
            f"evaluated by {backend}"
        )
        print(f"  full-state section ({why}): the section guard's h(q) = 0 is kept as an equation of Newton's method")
        dropped = fs.dropped
    else:
        rp = rmap.reduced
        assert rp is not None
        print(
            f"uncontrolled Poincaré map of '{model.name}' on guard '{rp.guard}' (u = 0), state ({names}); "
            f"evaluated by {backend}"
        )
        dropped = rp.dropped
    if dropped:
        print(f"  cyclic coordinates dropped (absent from M, V, guards and constraints): {', '.join(dropped)}")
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
        rmap.advance,
        x0,
        args.bounces,
        normal_acceleration=rmap.normal_acceleration,
        energy=rmap.energy.value,
    )
    if tmp is None:
        traj = run.trajectory
    else:  # the run on the compiled map; the Python walk only names a failure
        traj = simulate(step, x0, args.bounces)
        if traj.ok:
            run = replace(run, ending=replace(run.ending, kind=COMPLETED))
    print(f"  start: {origin}; section state {_fmt(x0)}")
    conserved, drift = conserved_along(rmap.energy, traj)
    cons = [rmap.energy] if conserved else []
    print(
        f"  energy along the run: {'conserved' if conserved else 'not conserved'} (max drift {drift:.2e}); "
        + ("the orbit is sought on the start's energy level" if conserved else "no conserved quantity is used")
    )
    ending = run.ending
    print(f"  simulated {len(traj.states) - 1} map steps: {'ok' if traj.ok else ending.summary}")
    if args.period is not None:
        start = x0 if guess else traj.states[-1]
        print(f"  Newton on P^{args.period} from {'the start' if guess else 'the last state of the run'}")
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
    print(
        f"periodic orbit: period {orbit.period} (map steps), Newton residual {orbit.residual:.2e} "
        f"(tolerance {orbit.tolerance:.2e}"
        + (f", conditioning kappa = {orbit.conditioning:.3g}" if orbit.conditioning else "")
        + ")"
    )
    if rmap.full is not None:
        print(f"  guards hit along one period: {', '.join(guards)}")
    for k, pt in enumerate(orbit.points):
        print(f"  point {k}: " + ", ".join(f"{n} = {v:.6f}" for n, v in zip(rmap.names, pt, strict=True)))
    if traj.ok and not guess:
        settled = settle_index(traj, orbit)
        if settled < len(traj.states):
            print(f"  the run is within 1e-6 of the orbit after {settled} map steps")
        else:
            print(f"  the run does not come within 1e-6 of the orbit in {len(traj.states) - 1} map steps")
    print(f"  det(zI - DP^{orbit.period}) coefficients (z^{orbit.points.shape[1]} first): {_fmt(orbit.charpoly)}")
    print(f"  multipliers of P^{orbit.period}: moduli {_moduli(orbit.multipliers)}")
    for name, quotient, cdrift in orbit.constraints:
        print(
            f"  trivial multiplier {abs(quotient):.6f}: the direction off the section ({name}: h = 0 is kept by "
            f"Newton, grad h is a left eigenvector to {cdrift:.1e}); it is no perturbation of the orbit"
        )
    if orbit.constraints:
        print(f"  multipliers on the section (the guard's tangent space): moduli {_moduli(orbit.tangent_multipliers)}")
    for name, quotient, gdrift in orbit.conserved:
        print(
            f"  {name} direction: multiplier {quotient.real:.12f} (grad {name} is a left eigenvector to {gdrift:.1e})"
        )
    if orbit.conserved:
        on_level = _moduli(orbit.level_multipliers) if orbit.level_multipliers.size else "none (a 0-dimensional level)"
        print(f"  multipliers on the {', '.join(c[0] for c in orbit.conserved)} level: {on_level}")
    if orbit.family_dimension:
        print(
            f"  not isolated: a family of fixed points of P^{orbit.period} of dimension {orbit.family_dimension}"
            + (f" ({orbit.level_family_dimension} within the level set)" if orbit.conserved else "")
        )
    else:
        print(f"  isolated fixed point of P^{orbit.period}")
    radius = f" (spectral radius {orbit.spectral_radius_on_level:.6f})" if orbit.level_multipliers.size else ""
    print(f"verdict: {orbit.verdict}{radius}")
    # The perturbation run needs no Jacobians; it has at most --bounces periods, and numerical
    # flights (~0.1 s a step) get 200 periods at most, not 2000.
    value_step = step if tmp is not None else _values_only(rmap.advance)
    periods = min(2000 if rmap.roundoff <= 1e-15 else 200, args.bounces)
    ptest = perturbation_test(
        value_step, orbit, periods=periods, conserved=cons, constraints=rmap.constraints(orbit.points[0])
    )
    print(f"exact map from a 1e-4 perturbation along the level: {ptest} (runs of at most {periods} periods)")
    return 0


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
    from verify.wedge_claims import derivation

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

    from verify.pi_control import simulate
    from verify.stability_claims import basin_table, pi_analysis

    if args.gains is not None:
        kp, ki = parse_numbers(args.gains, "--gains", 2)
        from derive.wedge_control import PIControl
        from verify.pi_control import Orbit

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
    print(f"wrote {out / 'pi_region.svg'}")
    return 0


def figure_files() -> dict[str, bytes]:
    """The figures directory (``--figures``): the (k_P, k_I) plot, the polar plots of paper 1's Figs. 3-4
    drawn from the committed reproduction (impactgen.reproduce), and the manifest."""
    from impactgen.reproduce import ROOT, figure_files

    return figure_files(ROOT / "generated" / "reproductions")


def energy_report(args: argparse.Namespace) -> int:
    import sympy as sp

    from verify.energy_control import approximate, exact
    from verify.stability_claims import E_ORBIT, VR_ORBIT, energy_analysis

    e_f, vr_f = float(E_ORBIT), float(VR_ORBIT)
    vnb = math.sqrt(2 * e_f)
    if args.epsilon is not None:
        (eps,) = parse_numbers(args.epsilon, "--epsilon", 1)
        if eps <= 0:
            raise AnalysisError(f"--epsilon: law (15) needs eps > 0, got {eps}")
        from derive.wedge_control import EnergyPreserving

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
        if args.law == "none":
            return orbit_report(model, args)
        if model.name != "wedge_billiard":
            raise AnalysisError(
                f"law '{args.law}' is paper 2's law for the square wedge billiard; for '{model.name}' use --law none "
                "(the uncontrolled orbit analysis)"
            )
        if args.law == "pi":
            return pi_report(args)
        return energy_report(args)
    except ModelError as exc:
        print(f"impactgen: error: {exc}", file=sys.stderr)
        return 2

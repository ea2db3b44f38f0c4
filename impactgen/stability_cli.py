"""``impactgen stability MODEL [--law none|pi|energy]``: the stability analysis in readable form.

* ``--law none`` (any model with a closed-form Poincaré map): simulate the
  uncontrolled map from ``--start`` (a section state) or ``--release`` (positions,
  from rest; ``disk_on_parabola`` defaults to paper 1 Fig. 5's (0.3, 1.0, 0)),
  detect the period, Newton, multipliers with conserved quantities split off,
  family dimension, the verdict on the level set and a perturbation run
  (:mod:`derive.stability`); ``--eliminate`` chooses the section's eliminated
  coordinate and ``--backend c`` runs it all on freshly generated, compiled C.  On ``wedge_billiard`` it first prints paper 2 §III's
  symbolic families of B~ and B~^2.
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
from pathlib import Path

import numpy as np

from derive import ImpactModel
from derive.errors import ModelError
from derive.stability import AnalysisError, ReducedPoincare, Step
from impactgen.output import check_output_dir, with_manifest, write_atomic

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


def _c_step(model: ImpactModel, rp: ReducedPoincare, tmp: Path) -> Step:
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
    codegen.write_atomic(codegen.render(model), out)
    try:
        build(out)
    except BuildError as exc:
        raise AnalysisError(f"--backend c: the generated code does not compile: {exc}") from None
    lib = CLibrary(out)
    name = f"{model.name}_{rp.guard}_poincare"
    if name not in lib.functions:
        raise AnalysisError(f"--backend c: no generated {name} (models without closed-form flights have none)")
    return c_poincare_step(lib, rp, model.parameter_values)


def _orbit_report(model: ImpactModel, args: argparse.Namespace, tmp: Path | None) -> int:
    from derive.stability import (
        conserved_along,
        find_periodic_orbit,
        orbit_from_trajectory,
        perturbation_test,
        poincare_step,
        release,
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
    seq = [s.strip() for s in args.sequence.split(",")] if args.sequence else None
    if model.name == "wedge_billiard" and seq is None:
        seq = ["left", "right"]
    rp = poincare_step(model, seq, eliminate=args.eliminate)
    step = rp.step if tmp is None else _c_step(model, rp, tmp)
    if model.name == "wedge_billiard" and args.sequence is None:
        _square_families()
    backend = "the symbolic map (Python)" if tmp is None else "the generated C code, compiled"
    print(
        f"uncontrolled Poincaré map of '{model.name}' on guard '{rp.guard}' (u = 0), state ({', '.join(rp.names)}); "
        f"evaluated by {backend}"
    )
    if rp.dropped:
        print(f"  cyclic coordinates dropped (absent from M, V, guards and constraints): {', '.join(rp.dropped)}")
    guess = False  # Newton from the start itself (a user's guess) rather than from the run's end
    if args.start is not None:
        x0 = np.array(parse_numbers(args.start, "--start", len(rp.names)))
        origin = f"--start {_fmt(x0)}"
        guess = args.period is not None
    elif args.release is not None:
        q0 = parse_numbers(args.release, "--release")
        x0 = release(model, rp, q0)
        origin = f"released from rest at {q0}"
    elif model.name in DEFAULT_RELEASE:
        q0 = DEFAULT_RELEASE[model.name]
        x0 = release(model, rp, q0)
        origin = f"released from rest at {q0} (the built-in start)"
    elif model.name == "wedge_billiard":
        # The uncontrolled square billiard does not settle (its orbits come in neutral families),
        # so its built-in start is a guess for Newton on P (the two-impact map), not a run's start.
        r, vr, vn = WEDGE_START
        th = float(model.parameter_values[1])
        x0 = np.array([r * math.cos(th), vr * math.sin(th) - vn * math.cos(th), vr * math.cos(th) + vn * math.sin(th)])
        origin = f"the built-in guess r = {r}, V_r = {vr}, V_n = {vn} on the right edge (Newton on P^1)"
        guess, args.period = True, args.period or 1
    else:
        names = ", ".join(rp.names)
        raise AnalysisError(f"give a start: --start with the section state ({names}) or --release with positions")
    traj = simulate(step, x0, args.bounces)
    print(f"  start: {origin}; section state {_fmt(x0)}")
    conserved, drift = conserved_along(rp.energy, traj)
    cons = [rp.energy] if conserved else []
    print(
        f"  energy along the run: {'conserved' if conserved else 'not conserved'} (max drift {drift:.2e}); "
        + ("the orbit is sought on the start's energy level" if conserved else "no conserved quantity is used")
    )
    print(f"  simulated {len(traj.states) - 1} map steps: {traj.status}")
    if args.period is not None:
        start = x0 if guess else traj.states[-1]
        print(f"  Newton on P^{args.period} from {'the start' if guess else 'the last state of the run'}")
        orbit = find_periodic_orbit(step, start, args.period, cons)
    else:
        if not traj.ok:
            raise AnalysisError(f"the run from the start {traj.status}; give --period N to run Newton anyway")
        orbit = orbit_from_trajectory(step, traj, cons)
    print(f"periodic orbit: period {orbit.period} (map steps), Newton residual {orbit.residual:.2e}")
    for k, p in enumerate(orbit.points):
        print(f"  point {k}: " + ", ".join(f"{n} = {v:.6f}" for n, v in zip(rp.names, p, strict=True)))
    if traj.ok and not guess:
        print(f"  the run is within 1e-6 of the orbit after {settle_index(traj, orbit)} map steps")
    print(f"  det(zI - DP^{orbit.period}) coefficients (z^{orbit.points.shape[1]} first): {_fmt(orbit.charpoly)}")
    print(f"  multipliers of P^{orbit.period}: moduli {_moduli(orbit.multipliers)}")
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
    print(f"exact map from a 1e-4 perturbation along the level: {perturbation_test(step, orbit, conserved=cons)}")
    return 0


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
    """The figures directory (``--figures``): the (k_P, k_I) plot and the manifest that marks it as impactgen's."""
    from verify.figures import pi_region_svg

    return with_manifest({"pi_region.svg": pi_region_svg().encode()}, content="figures (impactgen stability)")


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

"""Periodic orbits of discrete maps: simulation, damped Newton, multipliers, conserved quantities.

The numerical half of :mod:`derive.stability` (which re-exports everything here).
A map is a :data:`Step`: ``x -> (P(x), DP(x))``, for instance a Poincaré map of
:mod:`derive.poincare` with its symbolic IFT Jacobian (:func:`poincare_step`).

* :func:`simulate` iterates the map; a failed step or a blow-up ends the run with
  "diverges" and the reason, never a NaN.
* :func:`find_periodic_orbit` solves P^n(x) - x = 0 by damped Gauss–Newton with the
  map's Jacobian, from a user's guess or the end of a simulated trajectory
  (:func:`orbit_from_trajectory`, which also reads the period off the trajectory).
  With conserved quantities H_i the fixed points are never isolated (they come in
  families across the levels of H), so the levels of the guess are appended as
  equations H_i(x) = H_i(guess).  No convergence raises :class:`NoFixedPointError`
  with the residual reached.
* **Families.** Every direction v in ker(DP^n - I) is tested by re-solving with the
  extra equation v.(x - x*) = h: the fixed point is reported as a family of the
  dimension of the directions along which a nearby fixed point exists (one per
  conserved quantity at least; paper 2 §III's B~^2 family is two-dimensional).
* **Conserved quantities.** For H with H(P(x)) = H(x), grad H(x*) DP^n = grad H(x*),
  so ker grad H (the tangent space of the energy level) is invariant.  The
  multipliers on the level are the eigenvalues of DP^n restricted to it; the
  quotient multiplier (grad H DP^n u / grad H u, = 1) is the energy direction.
  Stability is judged on the level: paper 1 §VI, Fig. 5.
* **Constraints.** A map on the full state z = (q, q_dot) of a guard G (the section of
  :mod:`derive.return_maps`, for guards that are linear in no coordinate) keeps h_G(q) = 0
  as an equation of Newton's method (``constraints``).  Its image lies in the tangent space
  T of {h_G = 0}, so grad h_G is a left eigenvector of DP^n for the multiplier 0: that
  multiplier is trivial (it belongs to no perturbation of the orbit on the section) and is
  reported apart; the multipliers of the orbit are those of DP^n restricted to T (an
  invariant subspace), and the conserved quantities are split off within T.
* **Newton tolerance.** The default (``tol=None``, :func:`newton_tolerance`) is
  tol = max(1e-11, 64 u kappa), relative to 1 + max|x| (capped at 1e-6), where
  kappa = sum_{k=0..n} ||D(P^(n-k))(x_k)||_2 (>= 1 + ||DP^n||) is the amplification into
  P^n(x) - x of an error made in step k (k = 0: the rounding of x), and u is the relative accuracy of one map evaluation: the
  machine epsilon for closed-form flights, the Dormand–Prince tolerance 1e-12 for numerical
  ones.  The computed residual at the exact orbit is sum_k D(P^(n-k)) delta_k with
  |delta_k| <~ c u (1 + |x_k|), c the few dozen operations of a step: 64 u kappa is that
  floor with a margin, so Newton is not asked for digits the map does not have (a correct
  Jacobian on a numerical-flight map stalls near 1e-10, which a fixed 1e-11 refused), and
  well-conditioned closed-form maps keep the old 1e-11.
* :func:`perturbation_test` runs the exact nonlinear map from perturbed orbit points
  (perturbed along the level) and says "converges" or "diverges" (or "neutral").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import sympy as sp

from derive import integrate
from derive.errors import ModelError
from derive.model import ImpactModel

if TYPE_CHECKING:
    from derive.poincare import PoincareMap

#: A map with its Jacobian: x -> (P(x), dP/dx).  Raises :class:`MapFailure` where it is undefined.
Step = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

#: Relative accuracy of one closed-form map evaluation (machine epsilon).
EPS = float(np.finfo(float).eps)
#: The floor and the cap of the default Newton tolerance (relative to 1 + max|x|).
TOL_FLOOR = 1e-11
TOL_CAP = 1e-6


class MapFailure(Exception):
    """The map is undefined at the given state (no impact, grazing, off the section...)."""


class AnalysisError(ModelError):
    """A stability analysis cannot produce its result for this model and input."""


class NoFixedPointError(AnalysisError):
    """Newton found no fixed point of P^n; the message names the residual reached."""


@dataclass(frozen=True)
class ConservedQuantity:
    """A function H of the discrete state that the map preserves (e.g. the energy).

    Attributes:
        name: shown in reports (``"energy"``).
        value: H(x).
        gradient: dH/dx(x).
    """

    name: str
    value: Callable[[np.ndarray], float]
    gradient: Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Trajectory:
    """A simulated run: the states and how it ended ("ok" or "diverges: <reason>")."""

    states: np.ndarray
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass(frozen=True)
class PeriodicOrbit:
    """A periodic orbit of a map and its linear stability.

    Attributes:
        period: n, the number of map steps.
        points: the n orbit points, (n x d).
        monodromy: D(P^n) at points[0], (d x d).
        multipliers: its eigenvalues.
        residual: max |P^n(x) - x| at the solution.
        family_dimension: number of directions along which nearby fixed points of P^n
            exist (0: isolated).
        family_directions: those directions (rows, unit vectors).
        level_family_dimension: the family's dimension within the level set of the
            conserved quantities (family directions tangent to it).
        conserved: per conserved quantity, (name, quotient multiplier, max |grad H DP^n - grad H|).
        level_multipliers: the multipliers on the common level set of the conserved
            quantities (all multipliers when there are none), within the tangent space of the
            constraints when there are constraints.
        iterations: Newton iterations used.
        constraints: per constraint c(x) = 0 kept by Newton (the section guard of a full-state
            section), (name, quotient multiplier, max |grad c DP^n - m grad c|): the trivial
            multiplier of the direction across the constraint (0 for a section guard).
        tangent_multipliers: the multipliers of DP^n restricted to the tangent space of the
            constraints (all multipliers when there are none).
        tolerance: the residual tolerance Newton was held to (absolute).
        conditioning: kappa of :func:`newton_tolerance` at the guess (0 when not estimated).
        guards: the guards hit along one period, when the map reports them (else empty).
    """

    period: int
    points: np.ndarray
    monodromy: np.ndarray
    multipliers: np.ndarray
    residual: float
    family_dimension: int
    family_directions: np.ndarray
    level_family_dimension: int = 0
    conserved: list[tuple[str, complex, float]] = field(default_factory=list)
    level_multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0))
    iterations: int = 0
    constraints: list[tuple[str, complex, float]] = field(default_factory=list)
    tangent_multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tolerance: float = 0.0
    conditioning: float = 0.0
    guards: list[str] = field(default_factory=list)

    @property
    def charpoly(self) -> np.ndarray:
        """Coefficients of det(zI - DP^n), highest power first (real parts: the monodromy is real)."""
        return np.real(np.poly(self.monodromy))

    @property
    def spectral_radius_on_level(self) -> float:
        return float(np.max(np.abs(self.level_multipliers))) if self.level_multipliers.size else 0.0

    @property
    def verdict(self) -> str:
        """ "exponentially stable", "unstable" or "not exponentially stable (multiplier on |z| = 1)" on the level.

        Moduli within 1e-6 of 1 count as on the unit circle: repeated multipliers (Jordan
        blocks, as on the square billiard's families) are computed only to ~sqrt(machine eps).
        """
        if self.conserved and self.level_multipliers.size == 0:
            return "trivially stable on its level set (the level set within the section is the orbit itself)"
        rho = self.spectral_radius_on_level
        if rho < 1.0 - 1e-6:
            return "exponentially stable" + (" on its level set" if self.conserved else "")
        if rho > 1.0 + 1e-6:
            return "unstable"
        return "not exponentially stable (a multiplier on the unit circle)"


def _iterate(step: Step, x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """P^n(x), its Jacobian and the intermediate points x, P(x), ..., P^{n-1}(x)."""
    jac = np.eye(x.size)
    pts = []
    for _ in range(n):
        pts.append(x)
        x, j = step(x)
        jac = j @ jac
    return x, jac, pts


def simulate(step: Step | ReducedPoincare, x0: Sequence[float] | np.ndarray, n: int, blowup: float = 1e8) -> Trajectory:
    """Iterate the map n times from x0 (stops early with "diverges: <reason>").

    Given a :class:`ReducedPoincare`, the map's value-only path is used (no Jacobian per step):
    its ``iterate`` (the compiled ``_poincare_n``, one C call for the run) or its ``value``.
    """
    x = np.asarray(x0, dtype=float).reshape(-1)
    if isinstance(step, ReducedPoincare):
        if step.iterate is not None:
            states_a, failure = step.iterate(x, n)
            tail = states_a[1:]
            big = np.flatnonzero(
                ~np.all(np.isfinite(tail), axis=1) | (np.max(np.abs(tail), axis=1, initial=0.0) > blowup)
            )
            if big.size:
                k = int(big[0]) + 1
                return Trajectory(states_a[:k], f"diverges: step {k}: the state left every bound (|x| > {blowup:g})")
            return Trajectory(states_a, "ok" if failure is None else f"diverges: {failure}")
        value = step.value
        assert value is not None  # set by __post_init__

        def step_fn(y: np.ndarray) -> tuple[np.ndarray, None]:
            return value(y), None

        return _simulate(step_fn, x, n, blowup)
    return _simulate(step, x, n, blowup)


def _simulate(step: Callable[[np.ndarray], tuple[np.ndarray, Any]], x: np.ndarray, n: int, blowup: float) -> Trajectory:
    states = [x]
    status = "ok"
    for k in range(n):
        try:
            x, _ = step(x)
        except MapFailure as exc:
            status = f"diverges: step {k + 1}: {exc}"
            break
        if not np.all(np.isfinite(x)) or float(np.max(np.abs(x))) > blowup:
            status = f"diverges: step {k + 1}: the state left every bound (|x| > {blowup:g})"
            break
        states.append(x)
    return Trajectory(np.array(states), status)


def detect_period(states: np.ndarray, max_period: int = 12, tol: float = 1e-6) -> int | None:
    """The smallest n <= max_period with the trajectory's tail repeating after n steps."""
    if len(states) < 2 * max_period + 2:
        max_period = max(1, (len(states) - 2) // 2)
    last = states[-1]
    scale = 1.0 + float(np.max(np.abs(last)))
    for n in range(1, max_period + 1):
        if all(np.max(np.abs(states[-1 - j] - states[-1 - j - n])) < tol * scale for j in range(n)):
            return n
    return None


def _solve(
    step: Step,
    x0: np.ndarray,
    period: int,
    extra: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    tol: float,
    max_iter: int,
) -> tuple[np.ndarray, float, int]:
    """Damped Gauss–Newton on [P^n(x) - x; extra(x)] = 0.  Returns (x, residual, iterations).

    ``tol`` is relative to the size of the state: the residual must fall below tol (1 + max|x0|).
    """

    def system(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        fx, jac, _ = _iterate(step, x, period)
        e, de = extra(x)
        return np.concatenate([fx - x, e]), np.vstack([jac - np.eye(x.size), de])

    x = x0.copy()
    tol = tol * (1.0 + float(np.max(np.abs(x0))))
    try:
        r, jr = system(x)
    except MapFailure as exc:
        raise NoFixedPointError(f"no fixed point of P^{period} found: the map fails at the start ({exc})") from None
    norm = float(np.max(np.abs(r)))
    for it in range(1, max_iter + 1):
        if norm < tol:
            return x, norm, it - 1
        dx = np.linalg.lstsq(jr, -r, rcond=None)[0]
        t = 1.0
        while t > 1e-6:  # backtracking: accept the first step that reduces the residual
            try:
                xn = x + t * dx
                rn, jn = system(xn)
                nn = float(np.max(np.abs(rn)))
                if np.isfinite(nn) and nn < norm:
                    break
            except MapFailure:
                pass
            t /= 2
        else:
            break
        x, r, jr, norm = xn, rn, jn, nn
    if norm < tol:
        return x, norm, max_iter
    raise NoFixedPointError(
        f"no fixed point of P^{period} found: damped Newton stalled at residual {norm:.3g} "
        f"(tolerance {tol:.3g}) near x = {np.array2string(x, precision=6)}"
    )


def _levels(
    conserved: Sequence[ConservedQuantity], ref: np.ndarray, constraints: Sequence[ConservedQuantity] = ()
) -> Callable[[np.ndarray], tuple]:
    """Extra equations: c(x) = 0 per constraint, H(x) = H(ref) per conserved quantity."""
    targets = [0.0] * len(constraints) + [c.value(ref) for c in conserved]
    eqs = [*constraints, *conserved]

    def extra(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not eqs:
            return np.zeros(0), np.zeros((0, x.size))
        return (
            np.array([c.value(x) - t for c, t in zip(eqs, targets, strict=True)]),
            np.vstack([c.gradient(x) for c in eqs]),
        )

    return extra


def newton_tolerance(
    step: Step, x: Sequence[float] | np.ndarray, period: int = 1, roundoff: float = EPS
) -> tuple[float, float]:
    """The default Newton tolerance at ``x`` and the conditioning estimate behind it: (tol, kappa).

    tol = min(TOL_CAP, max(TOL_FLOOR, 64 roundoff kappa)), relative to 1 + max|x|, with
    kappa = sum_{k=0..n} ||D(P^(n-k))(x_k)||_2 (x_0 = x): an error delta_k in the k-th of the n
    steps (k = 0: the rounding of x itself) reaches P^n(x) - x multiplied by the Jacobian of the
    remaining steps, so the residual
    cannot be computed more accurately than about sum_k ||D(P^(n-k))|| |delta_k|, and
    |delta_k| <~ c roundoff (1 + |x_k|) for the few dozen operations c of one step (64 covers c
    with a margin).  ``roundoff`` is the relative accuracy of one evaluation: machine epsilon
    for closed-form maps, the integrator tolerance for numerical flights.  A map that fails at
    x gives (TOL_FLOOR, 0).
    """
    z = np.asarray(x, dtype=float).reshape(-1)
    jacs = []
    try:
        for _ in range(period):
            z, j = step(z)
            jacs.append(j)
    except MapFailure:
        return TOL_FLOOR, 0.0
    tail = np.eye(z.size)
    kappa = 0.0
    for j in reversed(jacs):  # tail = D(P^(n-k)) at x_k, for k = n, n-1, ..., 1
        kappa += float(np.linalg.norm(tail, 2))
        tail = tail @ j
    kappa += float(np.linalg.norm(tail, 2))  # k = 0: the rounding of x itself, through DP^n
    kappa = kappa if np.isfinite(kappa) else 1.0 / EPS
    return min(TOL_CAP, max(TOL_FLOOR, 64.0 * roundoff * kappa)), kappa


def find_periodic_orbit(
    step: Step,
    guess: Sequence[float] | np.ndarray,
    period: int = 1,
    conserved: Sequence[ConservedQuantity] = (),
    tol: float | None = None,
    max_iter: int = 50,
    family_step: float = 1e-4,
    *,
    constraints: Sequence[ConservedQuantity] = (),
    roundoff: float = EPS,
) -> PeriodicOrbit:
    """A periodic orbit of ``step`` near ``guess``, its multipliers and its family.

    Args:
        step: the map with its Jacobian.
        guess: a state near the orbit.
        period: n (P^n(x) = x).
        conserved: quantities the map preserves; the guess's levels are kept.
        tol: residual tolerance (max norm, relative to 1 + max|guess|); None: the default of
            :func:`newton_tolerance` (scaled to the map's conditioning).
        max_iter: Newton iterations.
        family_step: offset used to test each direction of ker(DP^n - I).
        constraints: functions c with c(x) = 0 on the section (the section guard of a
            full-state section); kept as equations, and the multipliers are reported on
            their tangent space (``value`` is c, ``gradient`` its gradient).
        roundoff: relative accuracy of one map evaluation, for the default tolerance.

    Raises:
        NoFixedPointError: Newton does not converge; the message has the residual.
    """
    if period < 1:
        raise AnalysisError(f"the period must be a positive number of map steps, got {period}")
    x0 = np.asarray(guess, dtype=float).reshape(-1)
    if not np.all(np.isfinite(x0)):
        raise AnalysisError(f"the initial guess has non-finite entries: {x0.tolist()}")
    kappa = 0.0
    if tol is None:
        tol, kappa = newton_tolerance(step, x0, period, roundoff)
    scale = 1.0 + float(np.max(np.abs(x0)))
    x, res, its = _solve(step, x0, period, _levels(conserved, x0, constraints), tol, max_iter)
    _, mono, pts = _iterate(step, x, period)
    mult = np.linalg.eigvals(mono)
    dirs = _family(step, x, period, mono, family_step, tol)
    grads = [c.gradient(x) for c in conserved]
    names = [c.name for c in conserved]
    trivial: list[tuple[str, complex, float]] = []
    if constraints:
        cgrads = [c.gradient(x) for c in constraints]
        trivial = _quotients(mono, cgrads, [c.name for c in constraints], None)
        basis = _kernel_basis(np.vstack(cgrads))  # the tangent space of the constraints: invariant
        restricted = basis.T @ mono @ basis
        tangent = np.linalg.eigvals(restricted) if basis.size else np.zeros(0)
        info, level = _split_conserved(restricted, [g @ basis for g in grads], names)
    else:
        tangent = mult
        info, level = _split_conserved(mono, grads, names)
    fam = np.array(dirs).reshape(len(dirs), x.size)
    on_level = len(dirs)
    if dirs and grads:
        g = np.vstack(grads)
        on_level -= int(np.linalg.matrix_rank(fam @ g.T, tol=1e-6 * max(1.0, float(np.max(np.abs(g))))))
    return PeriodicOrbit(
        period,
        np.array(pts),
        mono,
        mult,
        res,
        len(dirs),
        fam,
        on_level,
        info,
        level,
        its,
        trivial,
        tangent,
        tol * scale,
        kappa,
    )


def _kernel_basis(g: np.ndarray) -> np.ndarray:
    """An orthonormal basis (columns) of ker g."""
    _, s, vt = np.linalg.svd(g)
    rank = int(np.sum(s > 1e-12 * max(1.0, float(s[0])))) if s.size else 0
    return vt[rank:].T


def _quotients(
    mono: np.ndarray, grads: Sequence[np.ndarray], names: Sequence[str], expected: float | None
) -> list[tuple[str, complex, float]]:
    """Per left eigenvector candidate gr: (name, gr DP u / gr u, max |gr DP - m gr|), m = expected or the quotient."""
    out = []
    for name, gr in zip(names, grads, strict=True):
        u = gr / float(gr @ gr)  # any u with grad . u != 0
        quotient = complex(gr @ mono @ u / (gr @ u))
        m = quotient.real if expected is None else expected
        out.append((name, quotient, float(np.max(np.abs(gr @ mono - m * gr)))))
    return out


def _family(step: Step, x: np.ndarray, period: int, mono: np.ndarray, h: float, tol: float) -> list[np.ndarray]:
    """Directions of ker(DP^n - I) along which a fixed point exists at offset h (re-solved by Newton)."""
    d = x.size
    _, s, vt = np.linalg.svd(mono - np.eye(d))
    scale = max(1.0, float(s[0]) if s.size else 1.0)
    kernel = [vt[i] for i in range(d) if s[i] < 1e-7 * scale]
    found = []
    span = max(1.0, float(np.max(np.abs(x))))
    for v in kernel:
        target = x + h * span * v

        def pin(y: np.ndarray, v: np.ndarray = v, target: np.ndarray = target) -> tuple[np.ndarray, np.ndarray]:
            return np.array([v @ (y - target)]), v.reshape(1, -1)

        try:
            y, _, _ = _solve(step, target, period, pin, max(tol, 1e-10), 30)
        except NoFixedPointError:
            continue
        if abs(v @ (y - x)) > 0.5 * h * span:
            found.append(v)
    return found


def _split_conserved(
    mono: np.ndarray, grads: Sequence[np.ndarray], names: Sequence[str]
) -> tuple[list[tuple[str, complex, float]], np.ndarray]:
    """Quotient multipliers of the conserved directions and the multipliers on the level set."""
    if not grads:
        return [], np.linalg.eigvals(mono)
    basis = _kernel_basis(np.vstack(grads))  # orthonormal basis of ker grad H: the tangent space of the level set
    level = np.linalg.eigvals(basis.T @ mono @ basis) if basis.size else np.zeros(0)
    return _quotients(mono, grads, names, 1.0), level


def orbit_from_trajectory(
    step: Step,
    trajectory: Trajectory,
    conserved: Sequence[ConservedQuantity] = (),
    max_period: int = 12,
    tol: float | None = None,
    *,
    constraints: Sequence[ConservedQuantity] = (),
    roundoff: float = EPS,
) -> PeriodicOrbit:
    """The periodic orbit a simulated trajectory settles on: period from its tail, then Newton
    (``tol``, ``constraints``, ``roundoff``: as for :func:`find_periodic_orbit`)."""
    if not trajectory.ok:
        raise NoFixedPointError(f"the simulation did not settle: it {trajectory.status}")
    states = trajectory.states
    for coarse in (1e-6, 1e-4, 1e-2):
        period = detect_period(states, max_period, coarse)
        if period is not None:
            break
    else:
        step_sizes = np.max(np.abs(np.diff(states[-2 * max_period :], axis=0)), axis=1)
        raise NoFixedPointError(
            f"the simulated trajectory does not repeat with a period <= {max_period} (last step sizes "
            f"{step_sizes.min():.3g}..{step_sizes.max():.3g}); simulate longer or give a guess and a period"
        )
    return find_periodic_orbit(step, states[-1], period, conserved, tol, constraints=constraints, roundoff=roundoff)


def settle_index(trajectory: Trajectory, orbit: PeriodicOrbit, tol: float = 1e-6) -> int:
    """The first step at which the trajectory is within tol of the orbit (len(states) if never)."""
    for k, st in enumerate(trajectory.states):
        if min(float(np.max(np.abs(st - p))) for p in orbit.points) < tol:
            return k
    return len(trajectory.states)


def perturbation_test(
    step: Step,
    orbit: PeriodicOrbit,
    size: float = 1e-4,
    periods: int = 2000,
    seed: int = 0,
    conserved: Sequence[ConservedQuantity] = (),
    constraints: Sequence[ConservedQuantity] = (),
) -> str:
    """Run the exact map from a perturbed orbit point: "converges", "diverges" or "neutral".

    The perturbation lies in the tangent space of the level set of the conserved
    quantities and has no component along the family directions (moving along the
    family is not a perturbation off the orbit), and in the tangent space of the
    ``constraints`` (a full-state section's guard).  "converges": the residual
    |P^n(x) - x| falls below 1e-3 of its initial value; "diverges": the map fails,
    or the distance from the orbit grows past 1e3 times the perturbation.
    """
    rng = np.random.default_rng(seed)
    x0 = orbit.points[0]
    d = x0.size
    rows = [np.asarray(c.gradient(x0), dtype=float).reshape(-1) for c in (*constraints, *conserved)]
    rows += [np.asarray(f, dtype=float).reshape(-1) for f in orbit.family_directions]
    # No conserved quantity, constraint or family direction (a dissipative or forced flow): no rows.
    cons = np.vstack(rows).reshape(-1, d) if rows else np.zeros((0, d))
    v = rng.normal(size=d)
    if cons.size:
        q, _ = np.linalg.qr(cons.T)
        v = v - q @ (q.T @ v)
    if float(np.linalg.norm(v)) < 1e-12:
        return "no transverse direction"
    v *= size / float(np.linalg.norm(v))
    x = x0 + v

    try:
        prev, r0 = x, None
        for _ in range(periods + 1):
            for _ in range(orbit.period):
                x, _ = step(x)
            residual = float(np.max(np.abs(x - prev)))  # |P^n(prev) - prev|, from the run itself
            if r0 is None:
                r0 = residual
            elif residual < 1e-3 * r0:
                return "converges"
            dist = min(float(np.linalg.norm(x - p)) for p in orbit.points)
            if not np.isfinite(dist) or dist > 1e3 * size:
                return "diverges"
            prev = x
    except MapFailure:
        return "diverges"
    return "neutral"


# ----------------------------------------------------------------- Poincaré maps of models


def cyclic_coordinates(model: ImpactModel) -> list[str]:
    """Coordinates absent from M, V, every guard and every constraint form.

    The Poincaré map then commutes with translations of them (a symmetry of the
    whole hybrid system), so they can be dropped from the discrete state.
    """
    mech = model.mechanics
    used: set[sp.Symbol] = set(mech.mass_matrix.free_symbols) | set(mech.potential.free_symbols)
    for g in model.guards:
        used |= g.h.free_symbols | g.constraints.free_symbols
    return [c.name for c in model.coordinates if c not in used]


@dataclass(frozen=True)
class ReducedPoincare:
    """A model's Poincaré map as a :data:`Step` on a reduced state (cyclic coordinates dropped).

    Attributes:
        step: the map.
        names: the reduced state's components.
        keep: their indices in the section state.
        dropped: the cyclic coordinates left out (set to 0 when lifting).
        energy: the energy E = T + V as a function of the reduced state.
        full: the section state of a reduced state.
        guard: the section's guard (the last of the sequence).
        sequence: the guards of one map step.
        poincare: the underlying map (its flight evaluator, compiled resets and section).
        roundoff: relative accuracy of one evaluation (machine epsilon for closed-form
            flights, the integrator tolerance for numerical ones): see :func:`newton_tolerance`.
    """

    step: Step
    names: list[str]
    keep: list[int]
    dropped: list[str]
    energy: ConservedQuantity
    full: Callable[[np.ndarray], np.ndarray]
    guard: str
    sequence: list[str]
    poincare: PoincareMap
    roundoff: float = EPS
    value: Callable[[np.ndarray], np.ndarray] | None = None
    iterate: Callable[[np.ndarray, int], tuple[np.ndarray, str | None]] | None = None
    backend: str = "python"

    def __post_init__(self) -> None:
        if self.value is None:
            step = self.step
            object.__setattr__(self, "value", lambda x: step(x)[0])


def poincare_step(
    model: ImpactModel,
    sequence: Sequence[str] | None = None,
    drop_cyclic: bool = True,
    parameters: Sequence[float] | None = None,
    eliminate: str | None = None,
) -> ReducedPoincare:
    """The uncontrolled (u = u_dot = 0) Poincaré map of ``model`` over ``sequence``, as a Step.

    The default sequence is the model's first guard; ``eliminate`` chooses the
    coordinate solved from the section guard (:func:`derive.poincare.make_section`).
    Cyclic coordinates (:func:`cyclic_coordinates`) that are part of the section
    state are dropped.
    """
    from derive.poincare import PoincareMap

    seq = list(sequence) if sequence is not None else [model.guards[0].name]
    pm = PoincareMap(model, seq, eliminate=eliminate)
    names_all = pm.state_names
    dropped = [c for c in cyclic_coordinates(model) if c in names_all] if drop_cyclic else []
    keep = [i for i, nm in enumerate(names_all) if nm not in dropped]
    nu = len(model.controls)
    zero = np.zeros(nu)
    ctrl = [(zero, zero)] * len(seq)
    p = np.asarray(model.parameter_values if parameters is None else parameters, dtype=float)

    def full(x: np.ndarray) -> np.ndarray:
        out = np.zeros(len(names_all))
        out[keep] = x
        return out

    def step(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        res = pm(full(x), zero, ctrl, p, jacobian=True)
        if res.status != 0 or res.x is None or res.jac_x is None:
            raise MapFailure(res.message or f"status {res.status}")
        return res.x[keep], res.jac_x[np.ix_(keep, keep)]

    def value(x: np.ndarray) -> np.ndarray:
        res = pm(full(x), zero, ctrl, p, jacobian=False)
        if res.status != 0 or res.x is None:
            raise MapFailure(res.message or f"status {res.status}")
        return res.x[keep]

    f_e, f_g = section_energy(model, pm, p, zero)

    def e_val(x: np.ndarray) -> float:
        return f_e(full(x))

    def e_grad(x: np.ndarray) -> np.ndarray:
        return f_g(full(x))[keep]

    return ReducedPoincare(
        step,
        [names_all[i] for i in keep],
        keep,
        dropped,
        ConservedQuantity("energy", e_val, e_grad),
        full,
        seq[-1],
        seq,
        pm,
        EPS if pm.flight.closed else integrate.RTOL,
        value,
    )


def section_energy(
    model: ImpactModel, pm: PoincareMap, p: np.ndarray, u_prev: np.ndarray
) -> tuple[Callable[[np.ndarray], float], Callable[[np.ndarray], np.ndarray]]:
    """The energy E = T + V at the parameters ``p`` as a function of ``pm``'s section state (lifted with
    ``u_prev``), and its gradient there."""
    syms = [*model.coordinates, *model.velocities]
    n2 = len(syms)
    e_expr = model.mechanics.energy.xreplace(dict(zip(model.parameters, p, strict=True)))
    f_e = sp.lambdify(syms, e_expr, "numpy")
    f_g = sp.lambdify(syms, [sp.diff(e_expr, s) for s in syms], "numpy")

    def value(x: np.ndarray) -> float:
        return float(f_e(*pm.lift(x, u_prev, p)[:n2]))

    def grad(x: np.ndarray) -> np.ndarray:
        z = pm.lift(x, u_prev, p)[:n2]
        dz = pm.lift_jacobian(x, u_prev, p)[:n2]
        return (np.asarray(f_g(*z), dtype=float).reshape(1, -1) @ dz)[0]

    return value, grad


def conserved_along(q: ConservedQuantity, trajectory: Trajectory, rtol: float = 1e-7) -> tuple[bool, float]:
    """Whether q is constant along a simulated trajectory (relative drift below rtol), and the drift.

    The default admits the accumulated error of numerical flights (Dormand–Prince at
    rtol 1e-12 over thousands of steps); energy-changing impacts (moving guards,
    restitution < 1) change E by far more per step.
    """
    vals = np.array([q.value(x) for x in trajectory.states])
    drift = float(np.max(np.abs(vals - vals[0])))
    return drift <= rtol * max(1.0, abs(float(vals[0]))), drift


def release_point(model: ImpactModel, q0: Sequence[float]) -> np.ndarray:
    """q0 as a checked configuration of ``model``.

    Raises:
        AnalysisError: q0 has the wrong length or is non-finite.
    """
    names = [c.name for c in model.coordinates]
    q = np.asarray(q0, dtype=float).reshape(-1)
    if q.size != len(names):
        raise AnalysisError(f"a release point needs {len(names)} coordinates ({', '.join(names)}), got {q.size}")
    if not np.all(np.isfinite(q)):
        raise AnalysisError(f"the release point has non-finite coordinates: {q.tolist()}")
    return q


def release(model: ImpactModel, reduced: ReducedPoincare, q0: Sequence[float]) -> np.ndarray:
    """The reduced section state after the first impact of a release from rest at q0 (u = 0; a
    time-dependent model is released at t = 0).

    Raises:
        AnalysisError: q0 has the wrong length or is non-finite, or the released system
            never reaches the section's guard, or the first impact is on another guard.
    """
    names = [c.name for c in model.coordinates]
    q = release_point(model, q0)
    pm = reduced.poincare
    p = np.asarray(model.parameter_values, dtype=float)
    zero = np.zeros(len(model.controls))
    fl = pm.flight(q, np.zeros(len(names)), zero, p)
    if fl.status != 0 or fl.q is None or fl.qd is None:
        raise AnalysisError(f"released from rest at {dict(zip(names, q.tolist(), strict=True))}: {fl.message}")
    guard = reduced.guard
    if fl.guard != guard:
        raise AnalysisError(
            f"released from rest, the system first hits guard '{fl.guard}', not the section's '{guard}'"
        )
    assert fl.t is not None
    r = pm.resets[guard].evaluate(fl.q, fl.qd, zero, zero, p, t=fl.t)
    if r.qd_plus is None:
        raise AnalysisError(f"the first impact after the release fails: {r.message}")
    assert pm.section is not None
    z = dict(zip([*model.coordinates, *model.velocities], [*fl.q, *r.qd_plus], strict=True))
    # A time-dependent model is released at t = 0; its section state ends with the impact's phase.
    clock = [pm.phase(fl.t, p)] if pm.timed else []
    return np.concatenate([[z[s] for s in pm.section.state], clock])[reduced.keep]

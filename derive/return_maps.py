"""Full-state sections, the sequence-free map ("the next impact, whatever guard") and how a run ends.

**Full-state section.**  When a guard is linear in no coordinate (a pendulum's tip
against a wall, h = l1 sin q1 + l2 sin q2 - w; a point mass in a circle or an ellipse,
h = x^2/a^2 + y^2/b^2 - 1), :func:`derive.poincare.make_section` cannot eliminate a
coordinate.  :class:`FullSection` keeps the whole post-impact state z = (q, q_dot)
(cyclic coordinates dropped, as in :func:`derive.orbits.poincare_step`) and keeps the
guard's equation h_G(q) = 0 as an equation of Newton's method
(``constraints`` of :func:`derive.orbits.find_periodic_orbit`): unknowns z, equations
P^n(z) - z = 0, h_G(q) = 0 and, for the energy, E(z) = E(guess).

A Newton iterate is generally off the guard, where the impact map is not defined (a
state beyond a guard is DOMAIN).  A step therefore first projects q onto {h_G = 0}
along a = grad h_G(q): pi(q) = q + s a with h_G(q + s a) = 0 (scalar Newton), and
its Jacobian includes the projection's exact derivative (implicit function theorem:
ds/dq = -grad h(pi)^T (I + s Hess h(q)) / (grad h(pi) . a)).  On the guard the step is
the impact map itself.  At a point on the guard D(pi) = I - n n^T on the positions (n the
unit normal), so the monodromy has the multiplier 0 with right eigenvector (n, 0) and left
eigenvector (grad h_G, 0): a trivial multiplier, the direction off the section, which
says nothing about the orbit.  The tangent space T = ker (grad h_G, 0) is invariant; the
orbit's multipliers are those of DP^n restricted to T (2n - 1 of them, one of which is the
energy's 1 for a conservative system), and the verdict is read on T within the energy
level.  :func:`derive.orbits.find_periodic_orbit` reports the trivial multiplier in
``PeriodicOrbit.constraints`` and the others in ``tangent_multipliers`` and
``level_multipliers``.

**Sequence-free map.**  ``FullSection(model, None)`` steps to the next impact on
whichever guard is reached first (its start is on the guard nearest to it, the one it
is projected onto).  A model whose guards are not hit in a fixed order (a falling rod
with both ends able to strike the floor) is analysed with it; a periodic orbit of P^n is
then a sequence of n guards, found by simulation, and reported
(:meth:`FullSection.guards_along`).  A fixed ``sequence`` on the full state is also
possible: each step must hit those guards in that order (OTHER_GUARD otherwise).

**Newton tolerance.**  See :func:`derive.orbits.newton_tolerance`: relative
max(1e-11, 64 u kappa) with kappa the amplification of one step's error into P^n(x) - x and
u = machine epsilon (closed-form flights) or the Dormand–Prince tolerance 1e-12
(numerical flights, :data:`derive.integrate.RTOL`); :attr:`FullSection.roundoff` and
``ReducedPoincare.roundoff`` hold u.

**Endings of a simulated run** (:func:`simulate_impacts`, :func:`classify_ending`), each
its own word (:class:`Ending` ``kind``):

* ``completed`` — all requested steps ran.
* ``zeno`` — the impact times accumulate: the last gaps between impacts shrink
  geometrically (ratio r < 1, steady over several windows of 1-4 impacts); the
  accumulation time is estimated as t_inf = t_k + dt_k r / (1 - r) from the last gap
  dt_k and the last gaps' ratio (a bouncing ball with restitution e: r = e).
* ``persistent contact`` — a post-impact state with zero normal velocity (within the
  grazing tolerance, a GRAZING flight at t = 0, or a CONTACT status) that the flow
  pushes into the guard (d^2h/dt^2 > 0): after a plastic or near-plastic impact the
  system stays on the guard, which an impact map does not model.
* ``grazing`` — a tangential contact that is not persistent (a flight touching a guard,
  or a tangential start the flow leaves): the map is not smooth there.
* ``no impact`` — the flight never reaches a guard again (the motion dies out below
  the guards: its energy is too low, or it escapes).
* ``diverges`` — the state blows up (non-finite, or beyond ``blowup``).
* ``other guard`` — a fixed guard sequence is broken (another guard is hit first).
* ``fails`` — the map is undefined at the state (DOMAIN: a reset that fails, a state
  beyond a guard, two guards hit at once).

Times are measured from the run's first section state.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
import sympy as sp

from derive import integrate
from derive import poincare as _poincare
from derive.errors import ModelError, UnsupportedModelError
from derive.evaluate import NO_IMPACT, OK
from derive.model import ImpactModel
from derive.orbits import (
    EPS,
    AnalysisError,
    ConservedQuantity,
    MapFailure,
    ReducedPoincare,
    Step,
    Trajectory,
    cyclic_coordinates,
    release_point,
)
from derive.poincare import CONTACT, GRAZING, OTHER_GUARD, SIMULTANEOUS, PoincareMap, make_section

COMPLETED = "completed"
ZENO = "zeno"
PERSISTENT_CONTACT = "persistent contact"
GRAZES = "grazing"
NO_FURTHER_IMPACT = "no impact"
DIVERGES = "diverges"
BROKEN_SEQUENCE = "other guard"
FAILS = "fails"


# ----------------------------------------------------------------- one step, no Jacobian


@dataclass(frozen=True)
class Impacts:
    """One map step without Jacobian: the impacts it went through and where it stopped.

    Attributes:
        status: OK or the failing flight's / reset's status.
        message: why, when not OK.
        z: the full post-impact state (q, q_dot) after the step (None when it failed).
        guards, times: the completed impacts and their flight times.
        failed_guard, failed_time: the guard and time the failing flight reported (if any).
        start: the full state the failing flight started from.
        stage: where it failed: "flight", "reset" or "section" (refused before any flight).
    """

    status: int
    message: str = ""
    z: np.ndarray | None = None
    guards: list[str] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    failed_guard: str | None = None
    failed_time: float | None = None
    start: np.ndarray | None = None
    stage: str = "flight"


def _walk(
    pm: PoincareMap, z: np.ndarray, sequence: Sequence[str] | None, p: np.ndarray, jacobian: bool
) -> tuple[Impacts, np.ndarray | None]:
    """Flights and resets from the full state z: one impact (sequence None) or the sequence's."""
    n, nu = pm.n, pm.nu
    zero = np.zeros(nu)
    jac = np.eye(2 * n) if jacobian else None
    guards: list[str] = []
    times: list[float] = []
    for j in range(len(sequence) if sequence else 1):
        fl = pm.flight(z[:n], z[n:], zero, p, jacobian=jacobian)
        if fl.status == SIMULTANEOUS and not jacobian and (sequence is None or sequence[j] in fl.simultaneous):
            # Two or more guards at once: the stacked law (derive.impact.derive_simultaneous_reset)
            # where its normal impulses are all non-negative; never one guard after another.
            assert fl.q is not None and fl.qd is not None and fl.t is not None
            qd_plus, impulses = pm.simultaneous_law(fl.simultaneous)(fl.q, fl.qd, zero, zero, p)
            if not (np.all(np.isfinite(qd_plus)) and np.all(impulses >= 0.0)):
                msg = f"{fl.message}; the simultaneous law does not apply (normal impulses {impulses.tolist()})"
                return Impacts(SIMULTANEOUS, msg, None, guards, times, fl.guard, fl.t, z, "reset"), None
            guards.append("+".join(fl.simultaneous))
            times.append(fl.t)
            z = np.concatenate([fl.q, qd_plus])
            continue
        if fl.status != OK:
            if fl.status == SIMULTANEOUS:
                msg = f"{fl.message}; the map is not differentiable through a simultaneous impact"
                return Impacts(fl.status, msg, None, guards, times, fl.guard, fl.t, z), None
            return Impacts(fl.status, fl.message, None, guards, times, fl.guard, fl.t, z), None
        assert fl.guard is not None and fl.q is not None and fl.qd is not None and fl.t is not None
        if sequence is not None and fl.guard != sequence[j]:
            return (
                Impacts(
                    OTHER_GUARD,
                    f"impact {j + 1} of the step hits guard '{fl.guard}' before '{sequence[j]}'",
                    None,
                    guards,
                    times,
                    fl.guard,
                    fl.t,
                    z,
                ),
                None,
            )
        reset = pm.resets[fl.guard]
        rr = reset.evaluate(fl.q, fl.qd, zero, zero, p)
        if rr.status != OK or rr.qd_plus is None:
            msg = f"the reset on guard '{fl.guard}' fails: {rr.message}"
            return Impacts(rr.status, msg, None, guards, times, fl.guard, fl.t, z, "reset"), None
        if jac is not None:
            assert fl.jac_z is not None
            rj = reset.jacobian(*fl.q, *fl.qd, *zero, *zero, *p).reshape(n, 2 * n + 2 * nu)
            dr_dz = np.vstack([np.hstack([np.eye(n), np.zeros((n, n))]), rj[:, : 2 * n]])
            jac = dr_dz @ fl.jac_z @ jac
        guards.append(fl.guard)
        times.append(fl.t)
        z = np.concatenate([fl.q, rr.qd_plus])
    return Impacts(OK, "", z, guards, times), jac


# ----------------------------------------------------------------- the full-state section


class FullSection:
    """A model's uncontrolled (u = 0) impact map on the full post-impact state, as a :data:`Step`.

    Args:
        model: the model.
        sequence: the guards of one step, in order (the section is post-impact on the last);
            None: one impact on whichever guard is reached first.
        drop_cyclic: leave out cyclic coordinates (:func:`derive.orbits.cyclic_coordinates`).
        parameters: parameter values (default: the model's defaults).
        t_max: horizon of numerical flights.

    Attributes:
        step: the map with its Jacobian (projected onto the section guard first).
        names: the state's components (coordinates, then velocities, cyclic ones left out).
        keep: their indices in (q, q_dot).
        dropped: the cyclic coordinates left out (0 when lifting).
        energy: E = T + V on the state.
        sequence: as given (None: sequence-free).
        poincare: the first-guard-hit map whose flight evaluator and resets are used.
        roundoff: relative accuracy of one evaluation (for the default Newton tolerance).
    """

    section = "full"

    def __init__(
        self,
        model: ImpactModel,
        sequence: Sequence[str] | None = None,
        drop_cyclic: bool = True,
        parameters: Sequence[float] | None = None,
        t_max: float = 50.0,
    ) -> None:
        names = [g.name for g in model.guards]
        if sequence is not None:
            if not sequence:
                raise ModelError("a guard sequence needs at least one guard", model=model.name)
            for name in sequence:
                if name not in names:
                    raise ModelError(f"unknown guard {name!r} in the sequence; guards are {names}", model=model.name)
        if model.time is not None:
            raise UnsupportedModelError(
                "the full-state section of a time-dependent model (guards, forms or forces in t) is not supported "
                "yet; use the reduced section on a guard, whose state ends with the phase",
                model=model.name,
                part="the time t",
                source=model.source,
            )
        relabel = [g.name for g in model.guards if g.position_map is not None]
        if relabel:
            raise UnsupportedModelError(
                "the full-state section of a model with a position map (a walker) is not supported yet; use the "
                "reduced section on its guard (the impact configuration and the relabelled velocities)",
                model=model.name,
                part=f"guard '{relabel[0]}'",
                source=model.source,
            )
        self.model = model
        self.sequence = list(sequence) if sequence is not None else None
        self.poincare = PoincareMap(model, None, t_max=t_max)
        self.n = len(model.coordinates)
        self.nu = len(model.controls)
        self.p = np.asarray(model.parameter_values if parameters is None else parameters, dtype=float)
        all_names = [s.name for s in (*model.coordinates, *model.velocities)]
        self.dropped = list(cyclic_coordinates(model)) if drop_cyclic else []
        self.keep = [i for i, nm in enumerate(all_names) if nm not in self.dropped]
        self.names = [all_names[i] for i in self.keep]
        self.roundoff = EPS if self.poincare.flight.closed else integrate.RTOL
        q, u, p = model.coordinates, model.controls, model.parameters
        # h and dh in (q, u, p) are the flight evaluator's; the Hessian is for the projection.
        self._h, self._dh = self.poincare.flight._h, self.poincare.flight._dh
        self._hess = {g.name: _poincare.numeric_function([*q, *u, *p], sp.hessian(g.h, q)) for g in model.guards}
        subs = dict(zip(model.parameters, self.p, strict=True))
        e_expr = model.mechanics.energy.xreplace(subs)
        syms = [*model.coordinates, *model.velocities]
        f_e = sp.lambdify(syms, e_expr, "numpy")
        f_g = sp.lambdify(syms, [sp.diff(e_expr, s) for s in syms], "numpy")
        self.energy = ConservedQuantity(
            "energy",
            lambda x: float(f_e(*self.full(x))),
            lambda x: np.asarray(f_g(*self.full(x)), dtype=float).reshape(-1)[self.keep],
        )
        self.step: Step = self._step
        self.compiled = False

    # -- states and guards
    def full(self, x: np.ndarray) -> np.ndarray:
        """(q, q_dot) of a state (cyclic coordinates at 0)."""
        z = np.zeros(2 * self.n)
        z[self.keep] = np.asarray(x, dtype=float).reshape(-1)
        return z

    def reduce(self, z: np.ndarray) -> np.ndarray:
        """The state of a full (q, q_dot)."""
        return np.asarray(z, dtype=float).reshape(-1)[self.keep]

    def _args(self, q: np.ndarray) -> list[float]:
        return [*q, *np.zeros(self.nu), *self.p]

    def guard_value(self, guard: str, q: np.ndarray) -> float:
        return float(self._h[guard](*self._args(q)).reshape(-1)[0])

    def guard_gradient(self, guard: str, q: np.ndarray) -> np.ndarray:
        return self._dh[guard](*self._args(q)).reshape(-1)

    def nearest_guard(self, x: np.ndarray) -> str:
        """The guard nearest to the state's configuration (|h| / |grad h|)."""
        q = self.full(x)[: self.n]
        best, dist = self.model.guards[0].name, math.inf
        for g in self.model.guards:
            a = self.guard_gradient(g.name, q)
            norm = float(np.linalg.norm(a))
            d = abs(self.guard_value(g.name, q)) / norm if norm > 0 else math.inf
            if d < dist:
                best, dist = g.name, d
        return best

    def section_guard(self, x: np.ndarray) -> str:
        """The guard the state is (projected) on: the sequence's last, or the nearest."""
        return self.sequence[-1] if self.sequence else self.nearest_guard(x)

    def constraint(self, guard: str) -> ConservedQuantity:
        """h_guard(q) as a function of the state (an equation h = 0 for Newton)."""
        n, keep = self.n, self.keep

        def grad(x: np.ndarray) -> np.ndarray:
            out = np.zeros(2 * n)
            out[:n] = self.guard_gradient(guard, self.full(x)[:n])
            return out[keep]

        return ConservedQuantity(f"guard {guard}", lambda x: self.guard_value(guard, self.full(x)[:n]), grad)

    def project(self, z: np.ndarray, guard: str) -> tuple[np.ndarray, np.ndarray]:
        """(pi(z), D pi(z)): q moved along grad h(q) onto {h_guard = 0}; velocities unchanged."""
        n = self.n
        q = np.asarray(z[:n], dtype=float)
        a = self.guard_gradient(guard, q)
        aa = float(a @ a)
        if not np.isfinite(aa) or aa == 0.0:
            raise MapFailure(f"guard '{guard}' has no normal at q = {q.tolist()} (grad h = 0)")
        s = 0.0
        h = self.guard_value(guard, q)
        scale = 1.0 + float(np.max(np.abs(q)))
        for _ in range(30):
            if abs(h) <= 4.0 * EPS * scale:
                break
            slope = float(self.guard_gradient(guard, q + s * a) @ a)
            if not np.isfinite(slope) or slope == 0.0:
                raise MapFailure(f"cannot project the state onto guard '{guard}' (dh . grad h = 0)")
            s -= h / slope
            h = self.guard_value(guard, q + s * a)
        else:
            raise MapFailure(f"the state is too far from guard '{guard}' to be projected onto it (h = {h:.3g})")
        q1 = q + s * a
        a1 = self.guard_gradient(guard, q1)
        hess = self._hess[guard](*self._args(q)).reshape(n, n)
        inner = np.eye(n) + s * hess
        ds = -(a1 @ inner) / float(a1 @ a)
        dq = inner + np.outer(a, ds)
        jac = np.eye(2 * n)
        jac[:n, :n] = dq
        return np.concatenate([q1, z[n:]]), jac

    # -- the map
    def _step(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z, dpi = self.project(self.full(x), self.section_guard(x))
        imp, jac = _walk(self.poincare, z, self.sequence, self.p, True)
        if imp.status != OK or imp.z is None or jac is None:
            raise MapFailure(imp.message or f"status {imp.status}")
        total = jac @ dpi
        return imp.z[self.keep], total[np.ix_(self.keep, self.keep)]

    def advance(self, x: np.ndarray) -> tuple[Impacts, np.ndarray | None]:
        """One step without Jacobian: (impacts, next state or None)."""
        try:
            z, _ = self.project(self.full(x), self.section_guard(x))
        except MapFailure as exc:
            return Impacts(_poincare.DOMAIN, str(exc)), None
        imp, _ = _walk(self.poincare, z, self.sequence, self.p, False)
        return imp, (imp.z[self.keep] if imp.z is not None else None)

    def use_compiled(self, impact_map: Any) -> None:
        """Evaluate the step and the run on the generated C impact map of a numerically integrated
        model (``impactgen.runtime.cbuild.ImpactMap``: ``NAME_impact`` and ``NAME_impact_jac``, u = 0), with the
        same projection onto the section guard; the sequence's guards are the C ``target``s."""
        names = [g.name for g in self.model.guards]
        targets = [names.index(g) for g in self.sequence] if self.sequence else [-1]
        zero = np.zeros(self.nu)
        n = self.n

        def walk(z: np.ndarray, jacobian: bool) -> tuple[Impacts, np.ndarray | None]:
            jac = np.eye(2 * n) if jacobian else None
            guards: list[str] = []
            times: list[float] = []
            for target in targets:
                r = impact_map(z, zero, zero, self.p, target=target, jacobian=jacobian)
                if r.status != OK:
                    hit = names[r.guard] if 0 <= r.guard < len(names) else None
                    msg = f"the compiled impact map returned {impact_map.status_name(r.status)} after {len(guards)} impacts"
                    return Impacts(r.status, msg, None, guards, times, hit, None, z, "flight"), None
                guards.append(names[r.guard])
                times.append(r.t)
                if jac is not None:
                    jac = r.J_z @ jac
                z = r.z
            return Impacts(OK, "", z, guards, times), jac

        def step(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            z, dpi = self.project(self.full(x), self.section_guard(x))
            imp, jac = walk(z, True)
            if imp.status != OK or imp.z is None or jac is None:
                raise MapFailure(imp.message)
            total = jac @ dpi
            return imp.z[self.keep], total[np.ix_(self.keep, self.keep)]

        def advance(x: np.ndarray) -> tuple[Impacts, np.ndarray | None]:
            try:
                z, _ = self.project(self.full(x), self.section_guard(x))
            except MapFailure as exc:
                return Impacts(_poincare.DOMAIN, str(exc)), None
            imp, _ = walk(z, False)
            return imp, (imp.z[self.keep] if imp.z is not None else None)

        self.step = step
        self.advance = advance  # type: ignore[method-assign]
        self.compiled = True

    def guards_along(self, x: np.ndarray, steps: int) -> list[str]:
        """The guards hit in ``steps`` steps from x (as far as the map is defined)."""
        out: list[str] = []
        for _ in range(steps):
            imp, nxt = self.advance(x)
            out += imp.guards
            if nxt is None:
                break
            x = nxt
        return out

    @cached_property
    def _acceleration(self) -> Callable[[np.ndarray], np.ndarray]:
        return acceleration_function(self.model, self.p)

    def normal_acceleration(self, z: np.ndarray, guard: str) -> float:
        """d^2 h/dt^2 of the free flow at the full state z (> 0: the flow pushes into the guard)."""
        return normal_acceleration(self.model, self.p, z, guard, self._acceleration)


def acceleration_function(model: ImpactModel, p: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """q_ddot(q, q_dot) of the free flow (u = 0), by solving M q_ddot = F numerically."""
    mech = model.mechanics
    args = [*model.coordinates, *model.velocities, *model.parameters]
    free = {u: 0 for u in model.controls}  # the uncontrolled flow: actuator inputs at 0
    f_m = _poincare.numeric_function(args, mech.mass_matrix)
    f_f = _poincare.numeric_function(args, mech.forcing.xreplace(free))
    n = len(model.coordinates)

    def acc(z: np.ndarray) -> np.ndarray:
        vals = [*z, *p]
        return np.linalg.solve(f_m(*vals).reshape(n, n), f_f(*vals).reshape(n))

    return acc


def normal_acceleration(
    model: ImpactModel,
    p: np.ndarray,
    z: np.ndarray,
    guard: str,
    acc: Callable[[np.ndarray], np.ndarray] | None = None,
) -> float:
    """d^2 h_guard/dt^2 = q_dot^T Hess h q_dot + grad h . q_ddot at the full state z (u = 0)."""
    n = len(model.coordinates)
    g = model.guard(guard)
    q, qd = z[:n], z[n:]
    subs = {
        **dict(zip(model.coordinates, q, strict=True)),
        **{u: 0.0 for u in model.controls},
        **dict(zip(model.parameters, p, strict=True)),
    }
    grad = np.array([float(sp.diff(g.h, c).xreplace(subs)) for c in model.coordinates])
    hess = np.array([[float(e.xreplace(subs)) for e in row] for row in sp.hessian(g.h, model.coordinates).tolist()])
    a = (acc or acceleration_function(model, p))(np.asarray(z, dtype=float))
    return float(qd @ hess @ qd + grad @ a)


def full_section_needed(model: ImpactModel, guard: str) -> bool:
    """True when no coordinate can be eliminated from ``guard`` (h linear in none of them)."""
    try:
        make_section(model, guard)
    except ModelError:
        return True
    return False


def release_full(model: ImpactModel, fs: FullSection, q0: Sequence[float]) -> np.ndarray:
    """The full-section state after the first impact of a release from rest at q0.

    Raises:
        AnalysisError: q0 has the wrong length or is non-finite, the released system never
            reaches a guard, or (fixed sequence) its first impact is not on the section's guard.
    """
    names = [c.name for c in model.coordinates]
    q = release_point(model, q0)
    imp, _ = _walk(fs.poincare, np.concatenate([q, np.zeros(len(names))]), None, fs.p, False)
    if imp.status != OK or imp.z is None:
        raise AnalysisError(f"released from rest at {dict(zip(names, q.tolist(), strict=True))}: {imp.message}")
    if fs.sequence is not None and imp.guards[0] != fs.sequence[-1]:
        raise AnalysisError(
            f"released from rest, the system first hits guard '{imp.guards[0]}', not the section's "
            f"'{fs.sequence[-1]}' (use --sequence any for the next impact whatever guard)"
        )
    return fs.reduce(imp.z)


def reduced_advance(rp: ReducedPoincare) -> Callable[[np.ndarray], tuple[Impacts, np.ndarray | None]]:
    """One step of a reduced-section map without Jacobian, reporting its impacts."""
    pm = rp.poincare
    assert pm.section is not None
    model = pm.model
    p = np.asarray(model.parameter_values, dtype=float)
    zero = np.zeros(pm.nu)

    def advance(x: np.ndarray) -> tuple[Impacts, np.ndarray | None]:
        # The map itself first (its section checks and messages), the walk for a failure's details.
        res = pm(rp.full(x), zero, [(zero, zero)] * len(rp.sequence), p)
        if res.status == OK and res.x is not None:
            return Impacts(OK, "", None, res.guards, res.times), res.x[rp.keep]
        z = pm.lift(rp.full(x), zero, p)
        if not np.all(np.isfinite(z)):
            return Impacts(res.status, res.message, None, res.guards, res.times), None
        imp, _ = _walk(pm, z, rp.sequence, p, False)
        if imp.status == OK or imp.status != res.status:  # refused before any flight (off the section)
            return Impacts(res.status, res.message, None, res.guards, res.times, start=z, stage="section"), None
        # The map's own message; the walk's details of where the failing flight started.
        detail = Impacts(
            res.status, res.message, None, res.guards, res.times, imp.failed_guard, imp.failed_time, imp.start
        )
        return replace(detail, stage=imp.stage), None

    return advance


# ----------------------------------------------------------------- runs and their endings


@dataclass(frozen=True)
class Ending:
    """How a simulated run ended.

    Attributes:
        kind: one of ``completed``, ``zeno``, ``persistent contact``, ``grazing``,
            ``no impact``, ``diverges``, ``other guard``, ``fails``.
        summary: one line saying so, with the numbers behind it.
        impacts: impacts completed.
        time: time of the last impact (from the start).
        t_inf: Zeno: the estimated accumulation time.
        ratio: Zeno: the gap ratio per impact.
        guard: the guard concerned (contact, grazing, Zeno), if any.
    """

    kind: str
    summary: str
    impacts: int
    time: float
    t_inf: float | None = None
    ratio: float | None = None
    guard: str | None = None

    @property
    def ok(self) -> bool:
        return self.kind == COMPLETED


@dataclass(frozen=True)
class ImpactRun:
    """A simulated run of an impact map with its impacts.

    Attributes:
        states: the section states visited (steps + 1 rows at most).
        guards, times: every impact's guard and flight time, in order.
        steps: steps requested.
        last: the failing step (None when every step ran or the state blew up).
        blowup: the reason the state left every bound, if it did.
        ending: :func:`classify_ending` of the run.
    """

    states: np.ndarray
    guards: list[str]
    times: list[float]
    steps: int
    last: Impacts | None
    blowup: str | None
    ending: Ending

    @property
    def trajectory(self) -> Trajectory:
        """As :class:`derive.orbits.Trajectory`: "ok" when every step ran, else the ending."""
        return Trajectory(self.states, "ok" if self.ending.ok else f"ends: {self.ending.summary}")

    def tail_guards(self, period: int) -> list[str]:
        """The guards of the last ``period`` steps (all impacts, for multi-impact steps)."""
        per = len(self.guards) // max(1, len(self.states) - 1) if len(self.states) > 1 else 1
        return self.guards[-period * per :] if self.guards else []


def zeno_estimate(times: Sequence[float], windows: int = 5) -> tuple[float, float, int] | None:
    """(ratio per impact, t_inf, window) when the last gaps shrink geometrically, else None.

    The gaps are summed over windows of w = 1..4 impacts (a rocking body alternates guards);
    the last ``windows`` window sums W_j must shrink with steady ratios rho_j = W_{j+1}/W_j
    (all < 0.999, |log rho_j - mean| <= 0.25 |mean|).  Then r = mean ratio per window and
    t_inf = t_k + W_last r / (1 - r); the ratio returned is per impact (r^(1/w)).
    """
    dt = np.asarray(times, dtype=float)
    t_k = float(np.sum(dt))
    for w in (1, 2, 3, 4):
        if dt.size < w * windows:
            break
        tail = dt[dt.size - w * windows :].reshape(windows, w).sum(axis=1)
        if np.any(tail <= 0.0) or not np.all(np.isfinite(tail)):
            continue
        logs = np.log(tail[1:] / tail[:-1])
        mean = float(np.mean(logs))
        if np.all(logs < math.log(0.999)) and float(np.max(np.abs(logs - mean))) <= 0.25 * abs(mean):
            r = math.exp(mean)
            return r ** (1.0 / w), t_k + float(tail[-1]) * r / (1.0 - r), w
    return None


def classify_ending(
    run_states: np.ndarray,
    guards: Sequence[str],
    times: Sequence[float],
    steps: int,
    last: Impacts | None,
    blowup: str | None = None,
    normal_acceleration: Callable[[np.ndarray, str], float] | None = None,
    energy: Callable[[np.ndarray], float] | None = None,
) -> Ending:
    """Name how a run ended (see the module docstring for the words).

    Args:
        run_states: the section states visited.
        guards, times: every impact's guard and flight time.
        steps: the steps requested.
        last: the failing step (its status, message and where the failing flight started),
            or None when every step ran (or the state blew up).
        blowup: the reason the state left every bound, if it did.
        normal_acceleration: (full state, guard) -> d^2h/dt^2, to tell persistent contact
            from a grazing start (without it a tangential start counts as persistent contact).
        energy: E of a section state, for the "no impact" summary.
    """
    k = len(times)
    t_last = float(np.sum(times)) if k else 0.0
    at = f"after {k} impact{'s' if k != 1 else ''} (last at t = {t_last:.6g})" if k else "at the start"
    if blowup is not None:
        return Ending(DIVERGES, f"diverges: {blowup} {at}", k, t_last)
    zeno = zeno_estimate(times)
    status = OK if last is None else last.status
    tangential_start = False
    if last is not None and last.status in (GRAZING, CONTACT) and last.start is not None:
        tangential_start = last.status == CONTACT or (last.failed_time is not None and last.failed_time == 0.0)
    contact_guard = (last.failed_guard if last is not None else None) or (guards[-1] if guards else None)
    if zeno is not None and (last is not None or _shrunk(times)):
        r, t_inf, w = zeno
        then = ""
        if tangential_start:
            then = f"; then the rebound on guard '{contact_guard}' is below the grazing tolerance (resting contact)"
        elif last is not None:
            then = f"; the run stops: {last.message}"
        return Ending(
            ZENO,
            f"Zeno: the impacts accumulate, gaps shrinking geometrically (ratio r = {r:.6g} per impact over the "
            f"last {5 * w} impacts), at t_inf ~ {t_inf:.6g}, {at}{then}",
            k,
            t_last,
            t_inf,
            r,
            guards[-1] if guards else None,
        )
    if last is None:
        return Ending(
            COMPLETED, f"completed {len(run_states) - 1} map steps ({k} impacts, t = {t_last:.6g})", k, t_last
        )
    if status in (GRAZING, CONTACT):
        g = contact_guard
        if tangential_start and last.start is not None and g is not None:
            acc = normal_acceleration(last.start, g) if normal_acceleration is not None else math.inf
            if status == CONTACT or acc > 0.0:
                detail = "" if not np.isfinite(acc) else f" (d2h/dt2 = {acc:.3g} > 0)"
                return Ending(
                    PERSISTENT_CONTACT,
                    f"persistent contact: {at} the post-impact state on guard '{g}' has zero normal velocity and the "
                    f"flow pushes it into the guard{detail}; the system stays in contact, which an impact map does "
                    "not model",
                    k,
                    t_last,
                    guard=g,
                )
            return Ending(
                GRAZES,
                f"grazing: {at} the state is tangent to guard '{g}' (zero normal velocity, d2h/dt2 = {acc:.3g} <= 0): "
                "the impact map is not smooth there",
                k,
                t_last,
                guard=g,
            )
        when = f" at t = {t_last + (last.failed_time or 0.0):.6g}" if last.failed_time is not None else ""
        return Ending(
            GRAZES,
            f"grazing: {at} the flight touches guard '{g}' tangentially{when}: the impact map is not smooth there",
            k,
            t_last,
            guard=g,
        )
    if status == NO_IMPACT and last.stage == "flight":
        e = ""
        if energy is not None and len(run_states):
            e0, e1 = energy(run_states[0]), energy(run_states[-1])
            e = f"; energy {e1:.6g} (at the start {e0:.6g})"
        return Ending(
            NO_FURTHER_IMPACT,
            f"no further impact: {at} the flight never reaches a guard again ({last.message}){e}; the motion "
            "dies out below the guards or escapes",
            k,
            t_last,
        )
    if status == OTHER_GUARD:
        return Ending(BROKEN_SEQUENCE, f"other guard: {at} {last.message}", k, t_last, guard=last.failed_guard)
    dying = ""
    if energy is not None and len(run_states) > 1:
        e0, e1 = energy(run_states[0]), energy(run_states[-1])
        if abs(e1) < 1e-3 * abs(e0):
            dying = f"; the energy fell from {e0:.6g} to {e1:.3g} (the motion is dying out)"
    return Ending(FAILS, f"the map fails {at}: {last.message}{dying}", k, t_last)


def _shrunk(times: Sequence[float]) -> bool:
    """The gaps of a completed run have shrunk by 10x from their largest (Zeno needs gaps -> 0)."""
    dt = np.asarray(times, dtype=float)
    return bool(dt.size and float(np.max(dt)) > 0 and float(dt[-1]) <= 0.1 * float(np.max(dt)))


def simulate_impacts(
    advance: Callable[[np.ndarray], tuple[Impacts, np.ndarray | None]],
    x0: Sequence[float] | np.ndarray,
    steps: int,
    *,
    blowup: float = 1e8,
    normal_acceleration: Callable[[np.ndarray, str], float] | None = None,
    energy: Callable[[np.ndarray], float] | None = None,
) -> ImpactRun:
    """Iterate a map's ``advance`` (no Jacobians) up to ``steps`` times, recording every impact.

    The run stops at the first failed step or blow-up; :func:`classify_ending` names the ending.
    """
    x = np.asarray(x0, dtype=float).reshape(-1)
    states = [x]
    guards: list[str] = []
    times: list[float] = []
    last: Impacts | None = None
    blew: str | None = None
    for k in range(steps):
        imp, nxt = advance(x)
        guards += imp.guards
        times += imp.times
        if imp.status != OK or nxt is None:
            last = imp
            break
        if not np.all(np.isfinite(nxt)) or float(np.max(np.abs(nxt))) > blowup:
            blew = f"step {k + 1}: the state left every bound (|x| > {blowup:g})"
            break
        x = nxt
        states.append(x)
        if zeno_estimate(times) is not None and _shrunk(times) and times[-1] < 1e-9 * max(times):
            break  # the accumulation is evident; the rest would only add shrinking gaps
    arr = np.array(states)
    ending = classify_ending(arr, guards, times, steps, last, blew, normal_acceleration, energy)
    return ImpactRun(arr, guards, times, steps, last, blew, ending)

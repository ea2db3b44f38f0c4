"""Persistent contact (issue 16 §4): the guard held as a constraint, its force, and lift-off.

After a Zeno accumulation of impacts, or after a plastic impact that leaves the state on the
guard with zero normal velocity, the motion does not fly: it slides (or rides) on the guard.
This module gives that contact mode, and a hybrid simulation that crosses it.

**The contact mode.** With the guard h(q, u, t) = 0 held, the normal contact force lambda >= 0
pushes into the admissible side (along -dh^T):

    M(q) q_ddot = F(q, q_dot, u, t) - lambda dh^T,
    h_ddot = dh q_ddot + c(q, q_dot, t) = 0,   c = q_dot^T (d2h/dq2) q_dot + 2 (d dh/dt) q_dot + h_tt,

so lambda = (dh M^-1 F + c) / (dh M^-1 dh^T) (a scalar: one contact; the guard's constraint
forms are not held, the contact is frictionless).  The contact holds while lambda > 0; lift-off
is the first time lambda falls to 0 (located as an event on -lambda by
:func:`derive.integrate.integrate_to_event`).  For the ball on the vibrating table
lambda = m (g - A omega^2 sin(omega t)): it lifts off where the table's acceleration falls below
-g, sin(omega t) = 1 / Gamma (tests/derive/test_contact_mode.py checks both closed forms).

**Zeno accumulation.** :func:`derive.return_maps.zeno_estimate` recognises geometrically
shrinking gaps between impacts (ratio r) and extrapolates the accumulation time
t_inf = t_k + dt_k r / (1 - r); :func:`accumulation_state` extrapolates the post-impact states
the same way (Aitken's Delta^2 on the last three: x_inf = x_k + (x_k - x_{k-1}) r / (1 - r)),
then puts the configuration on the guard and the normal velocity to the guard's own rate.

**The hybrid run.** :func:`simulate` flies and resets (derive.poincare.FlightEvaluator,
derive.evaluate.ResetEvaluator) impact after impact; when the impacts accumulate (the gaps shrink
geometrically and the last is below ``zeno_gap``) or a flight ends in CONTACT, it extrapolates to
the accumulation point and continues in the contact mode until lift-off, then flies again. Every
event is recorded (impact, accumulation, lift-off) with its time and state; the run ends with a
named reason: the time budget, the event budget, persistent contact (no lift-off by t_max), no
further impact, or a failure (with the flight's or the reset's message).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from derive import integrate
from derive.evaluate import NO_IMPACT, OK, ResetEvaluator, ResetResult
from derive.impact import derive_reset
from derive.model import ImpactModel
from derive.poincare import CONTACT, GRAZING, FlightEvaluator, numeric_function
from derive.return_maps import zeno_estimate
from derive.tolerances import GRAZING_TOL, on_guard

#: The longest flight of a hybrid run (:func:`simulate`): a flight that reaches no guard by then is
#: "no further impact" (a shorter remaining time budget ends the run as "time budget").
FLIGHT_HORIZON = 50.0


@dataclass
class ContactResult:
    """A motion in contact with one guard, to lift-off.

    Attributes:
        status: ``"liftoff"`` (lambda reached 0), ``"no liftoff"`` (still in contact at t_max),
            ``"not in contact"`` (lambda <= 0 at the start: the state lifts off at once),
            ``"off the guard"`` (|h| / (1 + max|q|) >= GUARD_TOL at the start) or ``"moving"``
            (the normal rate |dh q_dot + h_t| > GRAZING_TOL (1 + max|q_dot|): an impact or a
            flight, not a contact); the generated ``NAME_GUARD_contact`` returns IMPACTGEN_OK,
            IMPACTGEN_NO_LIFTOFF, IMPACTGEN_NOT_IN_CONTACT and IMPACTGEN_DOMAIN (for both of the
            last two) in these cases.
        t: the time spent in contact.
        q, qd: the state at lift-off (or at t_max).
        force: the normal force lambda at the start.
    """

    status: str
    t: float
    q: np.ndarray
    qd: np.ndarray
    force: float


class ContactMode:
    """The contact mode of one guard (module docstring): lambda(q, q_dot, u, t) and the constrained
    flow, numerically (M solved by NumPy at each evaluation).

    Args:
        model: the model.
        guard: the guard held.
        t_max: a contact that has not lifted off by then ends as ``"no liftoff"``.
    """

    def __init__(self, model: ImpactModel, guard: str, t_max: float = 50.0) -> None:
        self.model, self.guard, self.t_max = model, guard, t_max
        g = model.guard(guard)
        q, qd, u, p = model.coordinates, model.velocities, model.controls, model.parameters
        self.timed = model.time is not None
        tt = [model.time] if model.time is not None else []
        self.n = len(q)
        mech = model.mechanics
        args = [*q, *qd, *u, *tt, *p]
        dh = sp.Matrix(g.dh)
        qdv = sp.Matrix(qd)
        c = (qdv.T * sp.hessian(g.h, q) * qdv)[0, 0]
        if model.time is not None:
            c += 2 * (sp.Matrix([[sp.diff(e, model.time) for e in g.dh]]) * qdv)[0, 0] + sp.diff(g.h, model.time, 2)
        self._parts = numeric_function(args, [*mech.mass_matrix, *mech.forcing, *dh, c])
        # h, dh and h_t, for putting an accumulation state on the guard (:meth:`settle`)
        self._guard = numeric_function([*q, *u, *tt, *p], [g.h, *g.dh, g.dh_dt])

    def settle(self, z: np.ndarray, t: float, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """The accumulation state put on the guard (three Newton steps on h along dh, from the
        extrapolated configuration) with the normal velocity equal to the guard's own rate
        (dh q_dot + h_t = 0: at rest relative to the guard); controls at 0."""
        n = self.n
        u0 = [0.0] * len(self.model.controls)
        targ = [t] if self.timed else []
        q, qd = z[:n].copy(), z[n : 2 * n].copy()
        for _ in range(3):
            v = np.asarray(self._guard(*q, *u0, *targ, *p), dtype=float).reshape(-1)
            a = v[1 : n + 1]
            q = q - float(v[0]) * a / float(a @ a)
        v = np.asarray(self._guard(*q, *u0, *targ, *p), dtype=float).reshape(-1)
        a = v[1 : n + 1]
        qd = qd - (float(a @ qd) + float(v[-1])) * a / float(a @ a)
        return q, qd, t

    def _accel(self, z: np.ndarray, u: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, float]:
        """(q_ddot in contact, lambda) at z = (q, q_dot[, t])."""
        n = self.n
        v = np.asarray(self._parts(*z[: 2 * n], *u, *z[2 * n :], *p), dtype=float).reshape(-1)
        mass = v[: n * n].reshape(n, n)
        force = v[n * n : n * n + n]
        a = v[n * n + n : n * n + 2 * n]
        c = float(v[-1])
        w = np.linalg.solve(mass, np.column_stack([force, a]))
        lam = (float(a @ w[:, 0]) + c) / float(a @ w[:, 1])
        return w[:, 0] - lam * w[:, 1], lam

    def samples(
        self, q0: np.ndarray, qd0: np.ndarray, u: np.ndarray, p: np.ndarray, t0: float, duration: float, k: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """k samples (t, q, q_dot) of the constrained flow over [t0, t0 + duration] (SciPy's DOP853
        at rtol = atol = 1e-12; for drawing a contact phase whose end the contact mode located)."""
        from scipy.integrate import solve_ivp

        n = self.n
        uv, pv = np.asarray(u, dtype=float), np.asarray(p, dtype=float)
        taus = np.linspace(0.0, duration, k)
        if duration <= 0.0:
            z = np.concatenate([q0, qd0])
            return t0 + taus, np.repeat(z[None, :n], k, 0), np.repeat(z[None, n:], k, 0)

        def f(s: float, z: np.ndarray) -> np.ndarray:
            w = np.concatenate([z, [t0 + s]]) if self.timed else z
            return np.concatenate([z[n:], self._accel(w, uv, pv)[0]])

        z0 = np.concatenate([np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float)])
        sol = solve_ivp(f, (0.0, duration), z0, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=taus)
        y = sol.y.T if sol.success and sol.y.shape[1] == k else np.full((k, 2 * n), np.nan)
        return t0 + taus, y[:, :n], y[:, n:]

    def force(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, p: np.ndarray, t: float = 0.0) -> float:
        """The normal contact force lambda (> 0: the guard pushes) at a state on the guard."""
        z = np.concatenate([q, qd, [t] if self.timed else []])
        return self._accel(z, np.asarray(u, dtype=float), np.asarray(p, dtype=float))[1]

    def __call__(
        self,
        q0: Sequence[float] | np.ndarray,
        qd0: Sequence[float] | np.ndarray,
        u: Sequence[float] | np.ndarray,
        p: Sequence[float] | np.ndarray,
        t0: float = 0.0,
    ) -> ContactResult:
        """Slide on the guard from (q0, q_dot0) at t0 (on the guard, zero normal rate) to lift-off."""
        n = self.n
        uv, pv = np.asarray(u, dtype=float), np.asarray(p, dtype=float)
        z0 = np.concatenate([np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float), [t0] if self.timed else []])
        targ = [t0] if self.timed else []
        v = np.asarray(self._guard(*z0[:n], *uv, *targ, *pv), dtype=float).reshape(-1)
        if not on_guard(float(v[0]), z0[:n]):
            return ContactResult("off the guard", 0.0, z0[:n].copy(), z0[n : 2 * n].copy(), float("nan"))
        rate = float(v[1 : n + 1] @ z0[n : 2 * n]) + float(v[-1])
        if not abs(rate) <= GRAZING_TOL * (1.0 + float(np.max(np.abs(z0[n : 2 * n]), initial=0.0))):
            return ContactResult("moving", 0.0, z0[:n].copy(), z0[n : 2 * n].copy(), float("nan"))
        _, lam0 = self._accel(z0, uv, pv)
        if not lam0 > 0.0:
            return ContactResult("not in contact", 0.0, z0[:n].copy(), z0[n : 2 * n].copy(), lam0)

        def f(z: np.ndarray) -> np.ndarray:
            acc, _ = self._accel(z, uv, pv)
            return np.concatenate([z[n : 2 * n], acc, [1.0] if self.timed else []])

        def lifting(z: np.ndarray) -> float:
            return -self._accel(z, uv, pv)[1]

        ev = integrate.integrate_to_event(f, z0, [lifting], n_state=z0.size, t_max=self.t_max)
        status = "liftoff" if ev.index == 0 else "no liftoff"
        return ContactResult(status, ev.t, ev.z[:n].copy(), ev.z[n : 2 * n].copy(), lam0)


def accumulation_state(posts: Sequence[np.ndarray], ratio: float) -> np.ndarray:
    """The limit of geometrically converging post-impact states (Aitken's extrapolation with the
    gaps' ratio r): x_inf = x_k + (x_k - x_{k-1}) r / (1 - r)."""
    last, prev = np.asarray(posts[-1], dtype=float), np.asarray(posts[-2], dtype=float)
    return last + (last - prev) * ratio / (1.0 - ratio)


@dataclass
class Event:
    """One event of a hybrid run: ``kind`` is ``"impact"``, ``"accumulation"`` (Zeno, extrapolated)
    or ``"liftoff"``; ``t`` the absolute time; ``q``, ``qd`` the state after the event."""

    kind: str
    t: float
    guard: str
    q: np.ndarray
    qd: np.ndarray


@dataclass
class HybridRun:
    """A hybrid run (:func:`simulate`): its events in order and how it ended."""

    events: list[Event] = field(default_factory=list)
    ending: str = ""
    t: float = 0.0

    def times(self, kind: str) -> list[float]:
        return [e.t for e in self.events if e.kind == kind]


def simulate(
    model: ImpactModel,
    q0: Sequence[float] | np.ndarray,
    qd0: Sequence[float] | np.ndarray,
    *,
    t0: float = 0.0,
    t_end: float = 10.0,
    max_events: int = 2000,
    zeno_gap: float = 1e-4,
    p: Sequence[float] | np.ndarray | None = None,
    contact_mode: Callable[[str], Any] | None = None,
    max_liftoffs: int | None = None,
) -> HybridRun:
    """Fly, impact, accumulate and slide from (q0, q_dot0) at t0 until t_end (controls at 0).

    A Zeno accumulation is entered when the gaps between impacts shrink geometrically
    (:func:`derive.return_maps.zeno_estimate`) and the last gap is below ``zeno_gap`` (relative to
    1 + t), or when a flight reports CONTACT (zero normal velocity pushed into the guard).

    ``contact_mode`` maps a guard's name to the contact integrator to use (an object with a
    ``t_max`` attribute, called as ``mode(q, q_dot, u, p, t0=t)`` and returning a
    :class:`ContactResult`): :class:`ContactMode` by default, or the generated C's
    (:func:`impactgen.runtime.compiled.contact_mode`). ``max_liftoffs``: end the run at that many lift-offs
    (the return map of :func:`contact_orbit`).
    """
    pv = np.asarray(model.parameter_values if p is None else p, dtype=float)
    u0 = np.zeros(len(model.controls))
    fe = FlightEvaluator(model, t_max=FLIGHT_HORIZON)
    resets = {g.name: ResetEvaluator(derive_reset(model, g.name), pv) for g in model.guards}
    modes: dict[str, ContactMode] = {}

    def mode_of(guard: str) -> ContactMode:
        if guard not in modes:
            modes[guard] = ContactMode(model, guard)
        return modes[guard]

    q, qd, t = np.asarray(q0, dtype=float), np.asarray(qd0, dtype=float), float(t0)
    run = HybridRun()
    gaps: list[float] = []
    posts: list[np.ndarray] = []
    last_guard = ""
    while len(run.events) < max_events:
        if t >= t_end:
            run.ending = f"time budget: t = {t:.6g} >= {t_end:g}"
            break
        fe.t_max = min(FLIGHT_HORIZON, t_end - t)
        fl = fe(q, qd, u0, pv, t0=t, leaving=bool(run.events) and run.events[-1].kind == "liftoff")
        accumulate = False
        r: ResetResult | None = None
        settled = len(gaps) >= 3 and fl.guard == last_guard  # a chattering sequence is under way
        if fl.status == CONTACT and fl.guard is not None:
            accumulate, last_guard = True, fl.guard
        elif settled and fl.status == GRAZING and fl.t is not None and fl.q is not None and fl.qd is not None:
            # the chattering's last flight only touches the guard: the impacts have accumulated there
            t += fl.t
            q, qd, t = mode_of(last_guard).settle(np.concatenate([fl.q, fl.qd]), t, pv)
            run.events.append(Event("accumulation", t, last_guard, q.copy(), qd.copy()))
            accumulate = True
        elif fl.status != OK or fl.t is None or fl.q is None or fl.qd is None or fl.guard is None:
            if fl.status == NO_IMPACT and not fe.closed and fe.t_max < FLIGHT_HORIZON:
                # (a closed-form flight's NO_IMPACT means never; a numerical one's, not by t_max)
                run.ending = f"time budget: no impact by t = {t_end:g}"
            elif fl.status == NO_IMPACT:
                run.ending = f"no further impact: {fl.message}"
            else:
                run.ending = f"the flight fails: {fl.message}"
            break
        else:
            r = resets[fl.guard](fl.q, fl.qd, u0, u0, t=t + fl.t)
            if settled and r.status == NO_IMPACT:
                # arriving at relative rest (the approach rate below rounding): accumulated
                t += fl.t
                q, qd, t = mode_of(last_guard).settle(np.concatenate([fl.q, fl.qd]), t, pv)
                run.events.append(Event("accumulation", t, last_guard, q.copy(), qd.copy()))
                r = None
            elif r.status != OK or r.qd_plus is None:
                run.ending = f"the reset fails at t = {t + fl.t:.6g}: {r.message}"
                break
        if not accumulate and r is not None and r.qd_plus is not None and fl.t is not None and fl.q is not None:
            assert fl.guard is not None
            t += fl.t
            q, qd = fl.q, r.qd_plus
            run.events.append(Event("impact", t, fl.guard, q.copy(), qd.copy()))
            post = np.concatenate([q, qd])
            same = fl.guard == last_guard
            gaps, posts = ([*gaps, fl.t], [*posts, post]) if same else ([fl.t], [post])
            last_guard = fl.guard
            zeno = zeno_estimate(gaps) if len(gaps) >= 5 else None
            accumulate = zeno is not None and fl.t <= zeno_gap * (1.0 + abs(t))
            if accumulate and zeno is not None:
                ratio = zeno[0]
                t_acc = t + fl.t * ratio / (1.0 - ratio)
                z_inf = accumulation_state(posts, ratio)
                q, qd, t = mode_of(last_guard).settle(z_inf, t_acc, pv)
                run.events.append(Event("accumulation", t, last_guard, q.copy(), qd.copy()))
        if accumulate:
            mode = mode_of(last_guard) if contact_mode is None else contact_mode(last_guard)
            mode.t_max = t_end - t
            res = mode(q, qd, u0, pv, t0=t)
            if res.status not in ("liftoff", "no liftoff", "not in contact"):
                run.ending = f"the contact fails at t = {t:.6g}: {res.status}"
                break
            if res.status == "no liftoff":  # in contact until the time budget
                run.ending = (
                    f"time budget: in persistent contact with guard '{last_guard}' from t = {t:.6g} to "
                    f"{t + res.t:.6g} (the contact force stays positive)"
                )
                t += res.t
                break
            t += res.t
            # on the guard at relative rest, as the lift-off is: the integration's drift in h and in
            # the normal rate (~1e-12) removed, so that the flight leaving it does not return at once
            # through that drift (a lift-off where lambda = 0 leaves the guard at third order)
            q, qd, _ = mode_of(last_guard).settle(np.concatenate([res.q, res.qd]), t, pv)
            run.events.append(Event("liftoff", t, last_guard, q.copy(), qd.copy()))
            gaps, posts = [], []  # the next flight leaves the guard at relative rest
            if max_liftoffs is not None and len(run.times("liftoff")) >= max_liftoffs:
                run.ending = f"lift-off budget: {max_liftoffs} lift-off(s)"
                break
            continue
    else:
        run.ending = f"event budget: {max_events} events"
    run.t = t
    return run


class FreeFlow:
    """The unconstrained flow z' = (q_dot, M^-1 F[, 1]) for a given time, no guard watched (the
    section of :func:`contact_orbit` lies a fixed delay after a lift-off, in flight)."""

    def __init__(self, model: ImpactModel) -> None:
        q, qd, u, p = model.coordinates, model.velocities, model.controls, model.parameters
        self.n, self.timed = len(q), model.time is not None
        tt = [model.time] if model.time is not None else []
        mech = model.mechanics
        self._mf = numeric_function([*q, *qd, *u, *tt, *p], [*mech.mass_matrix, *mech.forcing])

    def __call__(self, z: np.ndarray, t: float, tau: float, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(q, q_dot) after flying tau from z = (q, q_dot) at t."""
        n = self.n

        def f(w: np.ndarray) -> np.ndarray:
            v = np.asarray(self._mf(*w[: 2 * n], *u, *w[2 * n :], *p), dtype=float).reshape(-1)
            a = np.linalg.solve(v[: n * n].reshape(n, n), v[n * n :])
            return np.concatenate([w[n : 2 * n], a, [1.0] if self.timed else []])

        z0 = np.concatenate([np.asarray(z, dtype=float)[: 2 * n], [t] if self.timed else []])
        ev = integrate.integrate_to_event(f, z0, [], n_state=z0.size, t_max=tau)
        return ev.z[: 2 * n].copy()


@dataclass
class ContactOrbit:
    """A periodic motion through a contact phase and its return map (:func:`contact_orbit`).

    The section is the state ``delay`` after a lift-off from ``guard`` (in flight, where every
    neighbouring state is admissible); the return map P flies, impacts, accumulates, slides and
    lifts off (:func:`simulate`), then flies ``delay`` again. For a model with a declared period
    T the time is a state, taken modulo the ``periods`` T of one cycle.

    Attributes:
        guard: the guard lifted off.
        liftoffs: the lift-off times of the run that found the cycle.
        cycle: the time of one cycle (between the repeating lift-offs).
        periods: for a model with a declared period: the periods per cycle; else None.
        delay: the section's delay after the lift-off.
        state: (q, q_dot) on the section; t: its time.
        residual: max |P(x) - x| / (1 + max|x|) at the located state (x with t for a timed model).
        jacobian: DP by central differences (2n, or 2n + 1 with t, square).
        multipliers: its eigenvalues, largest modulus first.
    """

    guard: str
    liftoffs: list[float]
    cycle: float
    periods: int | None
    delay: float
    state: np.ndarray
    t: float
    residual: float
    jacobian: np.ndarray
    multipliers: np.ndarray


class NoContactCycle(ValueError):
    """The run has no repeating lift-off (the message says what it found)."""


def contact_orbit(
    model: ImpactModel,
    q0: Sequence[float] | np.ndarray,
    qd0: Sequence[float] | np.ndarray,
    *,
    t0: float = 0.0,
    t_end: float = 10.0,
    p: Sequence[float] | np.ndarray | None = None,
    contact_mode: Callable[[str], Any] | None = None,
    repeat_tol: float = 1e-8,
    fd_step: float = 1e-6,
    delay_fraction: float = 0.5,
) -> ContactOrbit:
    """A periodic motion through contact phases from a run of :func:`simulate`, and the multipliers
    of its return map (the class docstring's section).

    The cycle is found where the run's last lift-off repeats an earlier one from the same guard
    (the state within ``repeat_tol`` relative, and for a model with a declared period T the time
    apart a whole number of periods). A contact phase that ends at a lift-off fixed by the flow
    alone (the vibrating table's sin(omega t) = 1/Gamma, whatever the arrival) collapses a whole
    neighbourhood onto one motion: its multipliers are 0 (superstable).

    Raises:
        NoContactCycle: the run lifts off fewer than twice, or its lift-offs do not repeat.
    """
    pv = np.asarray(model.parameter_values if p is None else p, dtype=float)
    u0 = np.zeros(len(model.controls))
    run = simulate(model, q0, qd0, t0=t0, t_end=t_end, p=pv, contact_mode=contact_mode)
    lifts = [(k, e) for k, e in enumerate(run.events) if e.kind == "liftoff"]
    if len(lifts) < 2:
        raise NoContactCycle(
            f"the run lifts off {len(lifts)} time(s) by t = {run.t:.6g} ({run.ending}): no cycle through contact"
        )
    period = None
    if model.period is not None:
        period = float(model.period.subs(dict(zip(model.parameters, pv, strict=True))))
    last = lifts[-1][1]
    z_last = np.concatenate([last.q, last.qd])
    found = None
    for k, e in reversed(lifts[:-1]):
        if e.guard != last.guard:
            continue
        z = np.concatenate([e.q, e.qd])
        if float(np.max(np.abs(z - z_last))) > repeat_tol * (1.0 + float(np.max(np.abs(z_last)))):
            continue
        if period is not None:
            m = (last.t - e.t) / period
            if abs(m - round(m)) > repeat_tol * (1.0 + abs(m)) or round(m) < 1:
                continue
        found = (k, e)
        break
    if found is None:
        raise NoContactCycle(
            f"the run's {len(lifts)} lift-offs (to t = {run.t:.6g}) do not repeat within {repeat_tol:g}: "
            "no cycle through contact"
        )
    k_prev, prev = found
    cycle = last.t - prev.t
    periods = round(cycle / period) if period is not None else None
    after = run.events[k_prev + 1] if k_prev + 1 < len(run.events) else None
    if after is None:
        raise NoContactCycle("the run ends at the lift-off: no flight to put the section in")
    delay = delay_fraction * (after.t - prev.t)
    flow = FreeFlow(model)
    timed = model.time is not None
    x = flow(z_last, last.t, delay, u0, pv)
    t_x = last.t + delay

    def step(xv: np.ndarray) -> np.ndarray:
        n2 = 2 * len(model.coordinates)
        t_s = float(xv[n2]) if timed else t_x
        r = simulate(
            model,
            xv[: n2 // 2],
            xv[n2 // 2 : n2],
            t0=t_s,
            t_end=t_s + 3.0 * cycle,
            p=pv,
            contact_mode=contact_mode,
            max_liftoffs=1,
        )
        lift = next((e for e in r.events if e.kind == "liftoff" and e.guard == last.guard), None)
        if lift is None:
            raise NoContactCycle(f"a neighbouring start does not lift off within three cycles ({r.ending})")
        z1 = flow(np.concatenate([lift.q, lift.qd]), lift.t, delay, u0, pv)
        return np.concatenate([z1, [lift.t + delay - cycle]]) if timed else z1

    xs = np.concatenate([x, [t_x]]) if timed else x
    px = step(xs)
    residual = float(np.max(np.abs(px - xs))) / (1.0 + float(np.max(np.abs(xs))))

    def differences(rel: float) -> np.ndarray:
        jac = np.zeros((xs.size, xs.size))
        for i in range(xs.size):
            h = rel * (1.0 + abs(float(xs[i])))
            e_i = np.zeros(xs.size)
            e_i[i] = h
            jac[:, i] = (step(xs + e_i) - step(xs - e_i)) / (2.0 * h)
        return jac

    jac = differences(fd_step)
    if float(np.max(np.abs(jac))) > 1e-4:
        # Not collapsed to a point: the differences at a quarter of the step must agree, else a
        # neighbouring start takes another event sequence (a grazing impact, a missed accumulation)
        # and the map is not differentiable there.
        finer = differences(fd_step / 4.0)
        if float(np.max(np.abs(finer - jac))) > 1e-3 * (1.0 + float(np.max(np.abs(jac)))):
            raise NoContactCycle(
                "the return map through the contact phase is not differentiable at the cycle: central differences "
                f"at steps {fd_step:g} and {fd_step / 4:g} disagree (max |DP| = {float(np.max(np.abs(jac))):.3g} "
                f"and {float(np.max(np.abs(finer))):.3g}; neighbouring starts take other event sequences)"
            )
    mult = np.linalg.eigvals(jac)
    mult = mult[np.argsort(-np.abs(mult))]
    return ContactOrbit(last.guard, [e.t for _, e in lifts], cycle, periods, delay, x, t_x, residual, jac, mult)

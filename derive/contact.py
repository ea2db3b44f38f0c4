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
-g, sin(omega t) = 1 / Gamma (tests/test_contact_mode.py checks both closed forms).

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

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from derive import integrate
from derive.evaluate import NO_IMPACT, OK, ResetEvaluator, ResetResult
from derive.impact import derive_reset
from derive.model import ImpactModel
from derive.poincare import CONTACT, GRAZING, FlightEvaluator, _compile
from derive.return_maps import zeno_estimate


@dataclass
class ContactResult:
    """A motion in contact with one guard, to lift-off.

    Attributes:
        status: ``"liftoff"`` (lambda reached 0), ``"no liftoff"`` (still in contact at t_max),
            ``"not in contact"`` (lambda <= 0 at the start: the state lifts off at once).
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
        self._parts = _compile(args, [*mech.mass_matrix, *mech.forcing, *dh, c])
        # h, dh and h_t, for putting an accumulation state on the guard (:meth:`settle`)
        self._guard = _compile([*q, *u, *tt, *p], [g.h, *g.dh, g.dh_dt])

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
    q0: Sequence[float],
    qd0: Sequence[float],
    *,
    t0: float = 0.0,
    t_end: float = 10.0,
    max_events: int = 2000,
    zeno_gap: float = 1e-4,
    p: Sequence[float] | None = None,
) -> HybridRun:
    """Fly, impact, accumulate and slide from (q0, q_dot0) at t0 until t_end (controls at 0).

    A Zeno accumulation is entered when the gaps between impacts shrink geometrically
    (:func:`derive.return_maps.zeno_estimate`) and the last gap is below ``zeno_gap`` (relative to
    1 + t), or when a flight reports CONTACT (zero normal velocity pushed into the guard).
    """
    pv = np.asarray(model.parameter_values if p is None else p, dtype=float)
    u0 = np.zeros(len(model.controls))
    fe = FlightEvaluator(model)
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
        fe.t_max = t_end - t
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
            if fl.status == NO_IMPACT:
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
            mode = mode_of(last_guard)
            mode.t_max = t_end - t
            res = mode(q, qd, u0, pv, t0=t)
            if res.status == "no liftoff":  # in contact until the time budget
                run.ending = (
                    f"time budget: in persistent contact with guard '{last_guard}' from t = {t:.6g} to "
                    f"{t + res.t:.6g} (the contact force stays positive)"
                )
                t += res.t
                break
            t += res.t
            q, qd = res.q, res.qd
            run.events.append(Event("liftoff", t, last_guard, q.copy(), qd.copy()))
            gaps, posts = [], []  # the next flight leaves the guard at relative rest
            continue
    else:
        run.ending = f"event budget: {max_events} events"
    run.t = t
    return run

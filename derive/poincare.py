"""Poincaré maps: flights composed with resets, with Jacobians through the impact time.

**Section.**  By default the discrete state is the post-impact state on a guard
G, reduced by the guard equation: one coordinate c (chosen where h is linear in
it, or named by the user) is eliminated by solving h_G(q, u) = 0, so
x = (q without c, q_dot).  ``sequence=None`` instead uses the full state (q, q_dot)
on the union of the guards ("first guard hit").

**Controls per impact.**  The step to impact j uses that impact's controls
w_j = (u_j, u_dot_j): u_j places the guards during the flight (held constant,
:mod:`derive.flight`) and u_dot_j enters the reset (paper 1 eq. 10).  The
state x_k is lifted with the previous impact's controls u_k, so a step is
x_{k+1} = P(x_k, u_k, w_{k+1}), as in paper 2 eq. (2): F1(x[k-1], mu[k-1], mu[k]).

**Jacobians.**  For closed-form flights the flight Jacobian is symbolic, by the
chain rule through the impact time (implicit function theorem): with
H(z0, u) = h(q(t*; z0), u) = 0 and rate r = dh(q_dot(t*)),

    dt*/dz0 = -(dh(q(t*)) dq(t*)/dz0) / r,    dt*/du = -h_u(q(t*), u) / r,
    dz(t*)/dz0 = dz/dz0 |_{t*} + f(z(t*)) dt*/dz0,

then multiplied by the symbolic Jacobians of the reset and the section lift.
Other flows use the same formula with the state-transition matrix Phi of the
variational equations (:mod:`derive.integrate`) in place of dz/dz0, i.e. the
saltation form (I - f h_z / (h_z f)) Phi.

Statuses: OK, NO_IMPACT ("never reaches a guard"), DOMAIN (non-finite input,
a state beyond a guard, or a state off the section), GRAZING (the hit is
tangential) and OTHER_GUARD (a fixed guard sequence is broken: another guard is
hit first).  "On", "beyond" and "grazing" are defined once, in
:mod:`derive.tolerances`, for every backend: a start on a guard is exactly on it;
one moving into it is DOMAIN (the reset applies first), one tangent to it GRAZING.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt
import sympy as sp

from derive import integrate
from derive.derivation import derivation
from derive.errors import ModelError, UnsupportedModelError
from derive.evaluate import DOMAIN, NO_IMPACT, OK, ResetEvaluator
from derive.flight import flow_reads_controls, flow_reads_time
from derive.forward import lambdify_jacobian
from derive.impact import Kind, ResetLaw, derive_reset
from derive.linsolve import lambdify_solved, lambdify_solved_jacobian
from derive.model import ImpactModel
from derive.polyroots import poly_first_contact
from derive.size import lambdify_cse
from derive.tolerances import GRAZING_TOL, GUARD_TOL, beyond_guard, on_guard

GRAZING = 3
OTHER_GUARD = 4
#: A start on a guard with zero normal velocity whose acceleration pushes into it: persistent
#: contact, which is not a flight (the constrained motion that follows is not simulated yet).
CONTACT = 5
#: Two or more guards reached at the same instant (every guard the hit configuration is on,
#: |h| / (1 + max|q|) < GUARD_TOL, and approaches): the one-guard resets do not apply; the Python
#: maps apply derive.impact.derive_simultaneous_reset where it is defined.
SIMULTANEOUS = 6


def numeric_function(args: Sequence[sp.Symbol], exprs: sp.MatrixBase | Sequence[sp.Expr]) -> Callable[..., np.ndarray]:
    """``exprs`` as a NumPy function of ``args`` (lambdify with CSE), returning a float array and
    silent on floating-point warnings (the callers check finiteness themselves)."""
    f = sp.lambdify(
        list(args),
        sp.Matrix(exprs) if not isinstance(exprs, sp.MatrixBase) else exprs,
        modules="numpy",
        cse=lambdify_cse,
        dummify=True,
    )

    def call(*vals: float) -> np.ndarray:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.asarray(f(*vals), dtype=float)

    return call


# ---------------------------------------------------------------- sections


@dataclass(frozen=True)
class Section:
    """A Poincaré section: post-impact states on one guard, reduced by h = 0.

    Attributes:
        guard: the guard.
        eliminate: the coordinate solved from h = 0.
        solution: its value on the guard, in the other coordinates, controls and parameters.
        state: the reduced state symbols (other coordinates, then all velocities).
    """

    guard: str
    eliminate: sp.Symbol
    solution: sp.Expr
    state: tuple[sp.Symbol, ...]


def make_section(model: ImpactModel, guard: str, eliminate: str | None = None) -> Section:
    """The section on ``guard`` eliminating ``eliminate`` (default: where h is linear
    with the largest coefficient at q = 0, u = 0 and the default parameters)."""
    g = model.guard(guard)
    candidates = []
    for c in model.coordinates:
        coef = sp.diff(g.h, c)
        if coef == 0 or sp.diff(coef, c) != 0:
            continue
        # Values as SymPy numbers: xreplace of a bare symbol (h = k*x - y: coef = k) returns the value itself.
        point = {
            **{q: sp.Integer(0) for q in model.coordinates},
            **{u: sp.Integer(0) for u in model.controls},
            **{p: sp.Float(v) for p, v in model.defaults.items()},
        }
        at0 = sp.sympify(coef.xreplace(point))
        size = 0.0
        if not at0.free_symbols:
            # The coefficient at q = 0 may be infinite or complex there (h = x/y - 1): then it only ranks last.
            z = complex(sp.N(at0, 15)) if at0.is_number else complex("nan")
            size = abs(z.real) if np.isfinite(z.real) and abs(z.imag) <= 1e-12 * (1.0 + abs(z.real)) else 0.0
        candidates.append((c, coef, size))
    if eliminate is not None:
        match = [cand for cand in candidates if cand[0].name == eliminate]
        if not match:
            raise ModelError(
                f"cannot eliminate {eliminate!r} from guard '{guard}': h must be linear in it "
                f"(candidates: {[c[0].name for c in candidates]})",
                model=model.name,
            )
        c, coef, _ = match[0]
    else:
        usable = [cand for cand in candidates if cand[2] > 0]
        if not usable:
            raise ModelError(
                f"guard '{guard}' is not linear in any coordinate with a nonzero coefficient; "
                "use the full-state section (derive.return_maps.FullSection; impactgen stability --section full)",
                model=model.name,
            )
        c, coef, _ = max(usable, key=lambda cand: cand[2])
    rest = g.h.xreplace({c: 0})
    solution = sp.cancel(-rest / coef)
    state = tuple(q for q in model.coordinates if q != c) + model.velocities
    return Section(guard, c, solution, state)


# ----------------------------------------------------------------- flights


@dataclass
class FlightResult:
    """The first guard reached by a flight.

    Attributes:
        status: OK, NO_IMPACT, GRAZING, CONTACT, SIMULTANEOUS or DOMAIN.
        message: why, when not OK.
        guard: the guard reached (the first of ``simultaneous`` for SIMULTANEOUS).
        simultaneous: for SIMULTANEOUS, every guard reached at t (in model order); the hit
            state (t, q, qd) is filled in as for OK.
        t: the flight time.
        q, qd: (n) the pre-impact state.
        jac_z: (2n x 2n) d(q, q_dot)(t*)/d(q0, q_dot0), when requested.
        jac_u: (2n x n_u) d(q, q_dot)(t*)/du, when requested.
        jac_t0: time-dependent models (issue 16 §2), when requested: (2n) d(q, q_dot)(t*)/dt0,
            the effect of the start time t0 (through the forces and the guard's motion).
        dt_dz, dt_du: when requested, the flight time's gradient in (q0, q_dot0) and u (implicit
            function theorem through h(q(t*), u, t0 + t*) = 0; None for a closed-form flight whose
            forces read the controls); dt_dt0: time-dependent models, its derivative in t0.
    """

    status: int
    message: str = ""
    guard: str | None = None
    t: float | None = None
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    jac_z: np.ndarray | None = None
    jac_u: np.ndarray | None = None
    simultaneous: tuple[str, ...] = ()
    jac_t0: np.ndarray | None = None
    dt_dz: np.ndarray | None = None
    dt_du: np.ndarray | None = None
    dt_dt0: float | None = None


def first_crossing(coeffs: np.ndarray, on_guard: bool) -> tuple[float, float] | None:
    """First contact t >= 0 of c0 + c1 t + c2 t^2 (+ ...) = 0 from below; (t, rate) or None.

    Degrees <= 2 by the closed forms, higher degrees by exact root isolation; the rules
    (on the guard, grazing, touches) are those of :mod:`derive.polyroots`, mirrored by
    ``impactgen_first_crossing`` and ``impactgen_poly_crossing`` in the generated C.
    """
    hit = poly_first_contact(np.asarray(coeffs, dtype=float).reshape(-1).tolist(), on_guard)
    return None if hit is None else (hit[0], hit[1])


class FlightEvaluator:
    """First-guard-hit flight map of a model, with its Jacobian.

    Closed-form flows (:func:`derive.flight.is_ballistic`) use the guard-time
    polynomials and the symbolic IFT Jacobian; other flows integrate numerically
    (:mod:`derive.integrate`) with the variational equations.

    Args:
        model: the model.
        t_max: a numerical flight that has not hit a guard by then "never reaches a guard".
    """

    def __init__(self, model: ImpactModel, t_max: float = 50.0) -> None:
        self.model = model
        self.t_max = t_max
        self.n, self.nu = len(model.coordinates), len(model.controls)
        # (a time-dependent model's flights are numerical: their functions all read t)
        self.derivation = derivation(model)
        self.closed = self.derivation.closed_form  # (a guard condition: numerical event location)
        q, qd, u, p = model.coordinates, model.velocities, model.controls, model.parameters
        # A time-dependent model (issue 16 §2): guards, forms and forces read the time t, which
        # every compiled function below takes after the controls; flights start at t0.
        self.timed = model.time is not None
        tt: tuple[sp.Symbol, ...] = (model.time,) if model.time is not None else ()
        self._tt = tt
        self._h = {g.name: numeric_function([*q, *u, *tt, *p], [g.h]) for g in model.guards}
        self._dh = {g.name: numeric_function([*q, *u, *tt, *p], g.dh) for g in model.guards}
        self._hu = {g.name: numeric_function([*q, *u, *tt, *p], g.dh_du) for g in model.guards} if self.nu else {}
        self._ht = {g.name: numeric_function([*q, *u, *tt, *p], [g.dh_dt]) for g in model.guards} if tt else {}
        self._when = {g.name: numeric_function([*q, *u, *tt, *p], [g.when]) for g in model.guards if g.when is not None}
        self._hess: dict[str, Callable[..., np.ndarray]] = {}
        # Controls in the forces (actuator inputs, held over a flight): the flow depends on u, and
        # a numerical flight's d z / du gets the sensitivities S' = Df S + df/du; a force in t
        # likewise gets d z / dt0 (S_t' = Df S_t + df/dt).
        self._flow_u = flow_reads_controls(model)
        self._flow_t = flow_reads_time(model)
        self._extra = [*(u if self._flow_u else ()), *(tt if self._flow_t else ())]
        if self.closed:
            flow = self.derivation.flow
            assert flow is not None
            self.flow = flow
            self._coeffs = {
                name: numeric_function([*q, *qd, *u, *p], list(gt.coeffs)) for name, gt in self.flow.guard_times.items()
            }
            self._acc = numeric_function([*u, *p], self.flow.acceleration)
            t = self.flow.t
            self._jac: dict[str, Callable[..., np.ndarray]] = {}
            for g in model.guards:
                jz, ju = self.flow.flight_jacobian(g.name)
                self._jac[g.name] = numeric_function([*q, *qd, *u, *p, t], sp.Matrix.hstack(jz, ju))
        else:
            z = [*q, *qd]
            acc = model.mechanics.accelerations
            if acc is not None:
                rhs = sp.Matrix([*qd, *acc])
                self._f = numeric_function([*z, *u, *tt, *p], rhs)
                self._df = numeric_function([*z, *u, *tt, *p], rhs.jacobian(z))
                self._dfzu = (
                    numeric_function([*z, *u, *tt, *p], rhs.jacobian([*z, *self._extra])) if self._extra else None
                )
            else:
                self._f, self._df, self._dfzu = self._dense_flow(model)

    def _dense_flow(
        self, model: ImpactModel
    ) -> tuple[Callable[..., np.ndarray], Callable[..., np.ndarray], Callable[..., np.ndarray] | None]:
        """A dense M beyond the symbolic-solve size: q_ddot = M^{-1} F solved numerically, and the
        variational matrix from da/dz = M^{-1} (dF/dz - dM/dz a), d(M, F)/dz by forward
        differentiation (:mod:`derive.forward`), as the generated C does; with controls in the
        forces also [Df | df/du] in one evaluation (the third function, else None)."""
        n = self.n
        mech = model.mechanics
        z = [*model.coordinates, *model.velocities]
        wrt = [*z, *self._extra]
        args = [*z, *model.controls, *self._tt, *model.parameters]
        entries = [*mech.mass_matrix, *mech.forcing]
        values = numeric_function(args, entries)
        jac_cache: list[Callable[..., np.ndarray]] = []

        def jac(*vals: float) -> np.ndarray:  # formed on first use: flights without Jacobians never need it
            if not jac_cache:
                jac_cache.append(lambdify_jacobian(args, entries, wrt, "va"))
            return jac_cache[0](*vals)

        def acc(vals: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
            mf = values(*vals).reshape(-1)
            m = mf[: n * n].reshape(n, n)
            return m, np.linalg.solve(m, mf[n * n :])

        def f(*vals: float) -> np.ndarray:
            try:
                _, a = acc(vals)
            except np.linalg.LinAlgError:
                a = np.full(n, np.nan)
            return np.concatenate([np.asarray(vals[n : 2 * n], dtype=float), a])

        def d_all(*vals: float) -> np.ndarray:
            """d(z_dot)/d(z, extra) (2n x (2n + the controls and the time the forces read))."""
            m, a = acc(vals)
            d = jac(*vals)  # rows: M entries (row-major), then F; columns: z (and u)
            cols = len(wrt)
            dm = d[: n * n].reshape(n, n, cols)
            rhs = d[n * n :] - np.einsum("ikj,k->ij", dm, a)
            out = np.zeros((2 * n, cols))
            out[:n, n : 2 * n] = np.eye(n)
            out[n:] = np.linalg.solve(m, rhs)
            return out

        def df(*vals: float) -> np.ndarray:
            return d_all(*vals)[:, : 2 * n]

        return f, df, (d_all if self._extra else None)

    def _normal_acceleration(
        self, guard: str, q: np.ndarray, qd: np.ndarray, u: np.ndarray, p: np.ndarray, t: float = 0.0
    ) -> float:
        """d2h/dt2 along the flow at (q, q_dot): q_dot^T (d2h/dq2) q_dot + dh q_ddot (controls held),
        plus 2 (d dh/dt) q_dot + d2h/dt2 for a guard moving in time."""
        tt = self._t(t)
        qs = list(self.model.coordinates)
        if guard not in self._hess:
            g = self.model.guard(guard)
            args = [*qs, *self.model.controls, *self._tt, *self.model.parameters]
            parts = list(sp.hessian(g.h, qs))
            if self.model.time is not None:
                tm = self.model.time
                parts += [2 * sp.diff(g.h, c, tm) for c in qs] + [sp.diff(g.h, tm, 2)]
            self._hess[guard] = numeric_function(args, parts)
        n = self.n
        raw = np.asarray(self._hess[guard](*q, *u, *tt, *p), dtype=float).reshape(-1)
        qdd = self._f(*q, *qd, *u, *tt, *p).reshape(-1)[n:]
        out = float(qd @ raw[: n * n].reshape(n, n) @ qd + self._dh[guard](*q, *u, *tt, *p).reshape(-1) @ qdd)
        if self.timed:
            out += float(raw[n * n : n * n + n] @ qd) + float(raw[-1])
        return out

    def _t(self, t: float) -> tuple[float, ...]:
        """The time argument of the compiled functions: (t,) for a time-dependent model, else ()."""
        return (t,) if self.timed else ()

    def guard_value(self, guard: str, q: np.ndarray, u: np.ndarray, p: np.ndarray, t: float = 0.0) -> float:
        """h_guard(q, u, t)."""
        return float(self._h[guard](*q, *u, *self._t(t), *p).reshape(-1)[0])

    def guard_active(self, guard: str, q: np.ndarray, u: np.ndarray, p: np.ndarray, t: float = 0.0) -> bool:
        """Whether the guard's condition holds (no condition: always): where it does not, h >= 0 is
        not an impact and a state there is not beyond the guard."""
        if guard not in self._when:
            return True
        return float(self._when[guard](*q, *u, *self._t(t), *p).reshape(-1)[0]) > 0.0

    def guard_rate(
        self, guard: str, q: np.ndarray, qd: np.ndarray, u: np.ndarray, p: np.ndarray, t: float = 0.0
    ) -> float:
        """dh/dt along the motion with the controls held: dh(q_dot) (+ h_t for a guard moving in time)."""
        tt = self._t(t)
        rate = float(self._dh[guard](*q, *u, *tt, *p).reshape(-1) @ qd)
        if self.timed:
            rate += float(self._ht[guard](*q, *u, *tt, *p).reshape(-1)[0])
        return rate

    def __call__(
        self,
        q0: npt.ArrayLike,
        qd0: npt.ArrayLike,
        u: npt.ArrayLike,
        p: npt.ArrayLike,
        *,
        start_guard: str | None = None,
        jacobian: bool = False,
        t0: float = 0.0,
        leaving: bool = False,
    ) -> FlightResult:
        """Fly from (q0, q_dot0) with controls u until the first guard is reached.

        Every guard is tested with the rules of :mod:`derive.tolerances` (beyond: DOMAIN; on:
        treated as exactly on it; on it and moving into it: DOMAIN, the reset applies first;
        on it and tangent: GRAZING at t = 0).  ``start_guard``
        is accepted for compatibility and does not change the result: the generated C has no
        such input, and the backends must agree.  ``t0``: the start time, which a time-dependent
        model's guards and forces read (the flight then ends at t0 + t).  ``leaving``: the start
        is a lift-off from a guard it is on (derive.contact: zero relative normal velocity and zero
        contact force, the flow leaving it at higher order), so a tangent start is not GRAZING.
        """
        del start_guard
        q0, qd0, u, p = (np.asarray(a, dtype=float).reshape(-1) for a in (q0, qd0, u, p))
        for name, arr in (("q", q0), ("qd", qd0), ("u", u), ("p", p), ("t0", np.array([t0], dtype=float))):
            if not np.all(np.isfinite(arr)):
                return FlightResult(DOMAIN, f"non-finite input {name} = {arr.tolist()}")
        t0 = float(t0)
        on: set[str] = set()
        for g in self.model.guards:
            if not self.guard_active(g.name, q0, u, p, t0):
                continue  # its condition does not hold here: neither beyond it nor on it
            hv = self.guard_value(g.name, q0, u, p, t0)
            if not np.isfinite(hv) or beyond_guard(hv, q0):
                return FlightResult(
                    DOMAIN,
                    f"the state is beyond guard '{g.name}' (h = {hv:.6g} > 0): h / (1 + max|q|) >= {GUARD_TOL:.3g}",
                )
            if on_guard(hv, q0):
                on.add(g.name)
        if self.closed:
            return self._closed(q0, qd0, u, p, on, jacobian, leaving)
        return self._numeric(q0, qd0, u, p, set() if leaving else on, jacobian, t0)

    # closed form --------------------------------------------------------
    def _closed(
        self,
        q0: np.ndarray,
        qd0: np.ndarray,
        u: np.ndarray,
        p: np.ndarray,
        on: set[str],
        jacobian: bool,
        leaving: bool = False,
    ) -> FlightResult:
        best: tuple[float, float, float, str] | None = None
        contact: FlightResult | None = None
        for name, fn in self._coeffs.items():
            c = fn(*q0, *qd0, *u, *p).reshape(-1)
            if not np.all(np.isfinite(c)):
                return FlightResult(DOMAIN, f"the time to guard '{name}' is not finite")
            if leaving and name in on:
                # A lift-off (derive.contact): h = h' = h'' = 0 to rounding, the flight leaving at
                # higher order. Drop the vanishing leading coefficients of h(t) (p(t) / t^k has p's
                # sign for t > 0) and look for the return from there.
                k = 1
                while k < min(3, c.size - 1) and abs(float(c[k])) <= GRAZING_TOL * (1.0 + abs(float(c[k]))):
                    k += 1
                rest = [float(x) for x in c[k:]]
                if rest and rest[0] < 0.0:
                    hit = poly_first_contact(rest, on_guard=False)
                    if hit is not None:
                        t_h = hit[0]
                        rate = float(sum(j * float(c[j]) * t_h ** (j - 1) for j in range(1, c.size)))
                        if best is None or t_h < best[0]:
                            best = (t_h, rate, hit[2], name)
                    continue
            c1 = float(c[1]) if c.size > 1 else 0.0
            c2 = float(c[2]) if c.size > 2 else 0.0
            tol0 = GRAZING_TOL * (1.0 + abs(c1))
            if name in on and c1 > tol0:
                return FlightResult(
                    DOMAIN,
                    f"the state on guard '{name}' moves into it (dh(q_dot) = {c1:.3g}): apply the reset first",
                )
            if name in on and abs(c1) <= tol0 and c2 > tol0 and contact is None:
                contact = FlightResult(
                    CONTACT,
                    f"persistent contact with guard '{name}': zero normal velocity (dh(q_dot) = {c1:.3g}) and an "
                    f"acceleration into it (d2h/dt2 = {2 * c2:.3g}); this is not a flight",
                    name,
                    0.0,
                    q0.copy(),
                    qd0.copy(),
                )
            hit = poly_first_contact(c.tolist(), on_guard=name in on)
            if hit is not None and (best is None or hit[0] < best[0]):
                best = (hit[0], hit[1], hit[2], name)
        if contact is not None:  # after every guard's DOMAIN checks, as the generated C
            return contact
        if best is None:
            return FlightResult(NO_IMPACT, "never reaches a guard")
        t, rate, tol_r, name = best
        acc = self._acc(*u, *p).reshape(-1)
        q1 = q0 + qd0 * t + 0.5 * acc * t * t
        qd1 = qd0 + acc * t
        res = FlightResult(OK, "", name, t, q1, qd1)
        if rate <= tol_r:
            res.status, res.message = GRAZING, f"grazing contact with guard '{name}' (dh/dt = {rate:.3g} at the hit)"
            return res
        if self._simultaneous(res, u, p, tol_r):
            return res
        if jacobian:
            n = self.n
            jac = self._jac[name](*q0, *qd0, *u, *p, t).reshape(2 * n, 2 * n + self.nu)
            res.jac_z, res.jac_u = jac[:, : 2 * n], jac[:, 2 * n :]
            if not self._flow_u:
                # the flight time's gradient (ClosedFormFlow.flight_jacobian's dt*/dz0 and dt*/du):
                # h(q0 + qd0 t + a t^2/2, u) = 0 with rate r = dh(q1) qd1
                a = self._dh[name](*q1, *u, *p).reshape(-1)
                r = float(a @ qd1)
                res.dt_dz = -np.concatenate([a, a * t]) / r
                res.dt_du = -self._hu[name](*q1, *u, *p).reshape(-1) / r if self.nu else np.zeros(0)
        return res

    def _simultaneous(self, res: FlightResult, u: np.ndarray, p: np.ndarray, tol_r: float, t_end: float = 0.0) -> bool:
        """Mark ``res`` SIMULTANEOUS when the hit configuration is also on another guard that the
        state approaches (rate above the contact's grazing tolerance ``tol_r``); ``t_end``: the
        hit's time (a time-dependent model)."""
        assert res.q is not None and res.qd is not None and res.guard is not None
        others = []
        for g in self.model.guards:
            if g.name == res.guard:
                continue
            hv = self.guard_value(g.name, res.q, u, p, t_end)
            if on_guard(hv, res.q):
                rate = self.guard_rate(g.name, res.q, res.qd, u, p, t_end)
                if rate > tol_r:
                    others.append(g.name)
        if not others:
            return False
        names = [g.name for g in self.model.guards]
        together = tuple(sorted([res.guard, *others], key=names.index))
        res.status, res.simultaneous = SIMULTANEOUS, together
        res.message = (
            f"guards {', '.join(repr(g) for g in together)} are reached at the same instant t = {res.t:.6g} "
            "(each |h| / (1 + max|q|) < GUARD_TOL, each approached): a simultaneous impact"
        )
        return True

    def _through_impact(
        self,
        res: FlightResult,
        dz: np.ndarray,
        f1: np.ndarray,
        guard: str,
        u: np.ndarray,
        p: np.ndarray,
        du: np.ndarray | None = None,
        t_end: float = 0.0,
        dt0: np.ndarray | None = None,
    ) -> None:
        """Numerical flights: the Jacobian through the impact time with the STM ``dz``
        (the saltation form; the closed-form twin is ClosedFormFlow.flight_jacobian); ``du``:
        the flow's sensitivity to the controls at the hit time (controls in the forces); for a
        time-dependent model ``t_end`` is the hit's time and ``dt0`` the flow's sensitivity to the
        start time (forces in t; None: zero), and the guard's own rate h_t enters the impact time."""
        assert res.q is not None and res.qd is not None
        n = self.n
        tt = self._t(t_end)
        a = self._dh[guard](*res.q, *u, *tt, *p).reshape(-1)
        hz = np.concatenate([a, np.zeros(n)])
        h_t = float(self._ht[guard](*res.q, *u, *tt, *p).reshape(-1)[0]) if self.timed else 0.0
        rate = float(hz @ f1) + h_t
        dt_dz = -(hz @ dz) / rate
        res.jac_z = dz + np.outer(f1, dt_dz)
        dt_du = np.zeros(0)
        if self.nu:
            hu = self._hu[guard](*res.q, *u, *tt, *p).reshape(-1)
            if du is None:
                dt_du = -hu / rate
                res.jac_u = np.outer(f1, dt_du)
            else:  # dt*/du = -(h_u + h_z S) / rate, dz(t*)/du = S + f dt*/du
                dt_du = -(hu + hz @ du) / rate
                res.jac_u = du + np.outer(f1, dt_du)
        else:
            res.jac_u = np.zeros((2 * n, 0))
        res.dt_dz, res.dt_du = dt_dz, dt_du
        if self.timed:
            # h(q(t*; t0), u, t0 + t*) = 0: dt*/dt0 = -(h_t + h_z S_t) / rate, dz(t*)/dt0 = S_t + f dt*/dt0.
            s_t = np.zeros(2 * n) if dt0 is None else dt0
            dt_dt0 = -(h_t + float(hz @ s_t)) / rate
            res.jac_t0 = s_t + f1 * dt_dt0
            res.dt_dt0 = dt_dt0

    # numerical ----------------------------------------------------------
    def _numeric(
        self,
        q0: np.ndarray,
        qd0: np.ndarray,
        u: np.ndarray,
        p: np.ndarray,
        on: set[str],
        jacobian: bool,
        t0: float = 0.0,
    ) -> FlightResult:
        n = self.n
        names = [g.name for g in self.model.guards]
        # A start on a guard that does not leave it (derive.tolerances): moving into it is
        # DOMAIN, tangent is GRAZING at t = 0; the rate scale of a numerical flight is
        # S = 1 + |dh(q_dot)|.
        for name in names:
            if name not in on:
                continue
            rate0 = self.guard_rate(name, q0, qd0, u, p, t0)
            tol_r = GRAZING_TOL * (1.0 + abs(rate0))
            if rate0 > tol_r:
                return FlightResult(
                    DOMAIN,
                    f"the state on guard '{name}' moves into it (dh/dt = {rate0:.3g}): apply the reset first",
                )
            if rate0 > -tol_r:
                acc0 = self._normal_acceleration(name, q0, qd0, u, p, t0)
                if acc0 > tol_r:
                    return FlightResult(
                        CONTACT,
                        f"persistent contact with guard '{name}': zero normal velocity (dh/dt = {rate0:.3g}) "
                        f"and an acceleration into it (d2h/dt2 = {acc0:.3g}); this is not a flight",
                        name,
                        0.0,
                        q0.copy(),
                        qd0.copy(),
                    )
                return FlightResult(
                    GRAZING, f"grazing contact with guard '{name}' at the start", name, 0.0, q0.copy(), qd0.copy()
                )

        sens = jacobian and self._dfzu is not None
        cols = 2 * n + (len(self._extra) if sens else 0)
        # The integrated state: (q, q_dot), then for a time-dependent model the clock s = t0 + tau
        # (s' = 1), then the STM (Phi | S) when the Jacobian is requested.
        m = 2 * n + (1 if self.timed else 0)

        def f(z: np.ndarray) -> np.ndarray:
            tt = (z[2 * n],) if self.timed else ()
            base = self._f(*z[: 2 * n], *u, *tt, *p).reshape(-1)
            if self.timed:
                base = np.concatenate([base, [1.0]])
            if not jacobian:
                return base
            # (Phi | S): Phi' = Df Phi, and with controls or t in the forces S' = Df S + df/d(u, t).
            phi = z[m:].reshape(2 * n, cols)
            if sens:  # [Df | df/d(u, t)] in one evaluation
                assert self._dfzu is not None
                dd = self._dfzu(*z[: 2 * n], *u, *tt, *p).reshape(2 * n, cols)
                d = dd[:, : 2 * n] @ phi
                d[:, 2 * n :] += dd[:, 2 * n :]
            else:
                d = self._df(*z[: 2 * n], *u, *tt, *p) @ phi
            return np.concatenate([base, d.reshape(-1)])

        def guard_fn(name: str) -> Callable[[np.ndarray], float]:
            if self.timed:
                return lambda z: self.guard_value(name, z[:n], u, p, float(z[2 * n]))
            return lambda z: self.guard_value(name, z[:n], u, p)

        start = np.hstack([np.eye(2 * n), np.zeros((2 * n, cols - 2 * n))]) if jacobian else None
        parts: list[np.ndarray] = [q0, qd0, np.array([t0] if self.timed else [], dtype=float)]
        z0 = np.concatenate(parts + ([start.reshape(-1)] if start is not None else []))

        def condition(name: str) -> Callable[[np.ndarray], float] | None:
            if name not in self._when:
                return None
            fn = self._when[name]
            if self.timed:
                return lambda z: float(fn(*z[:n], *u, float(z[2 * n]), *p).reshape(-1)[0])
            return lambda z: float(fn(*z[:n], *u, *p).reshape(-1)[0])

        conds = [condition(nm) for nm in names] if self._when else None
        try:
            ev = integrate.integrate_to_event(
                f, z0, [guard_fn(nm) for nm in names], n_state=m, t_max=self.t_max, conditions=conds
            )
        except FloatingPointError:
            return FlightResult(DOMAIN, "the flow is not finite")
        if ev.index < 0:
            return FlightResult(NO_IMPACT, f"never reaches a guard (integrated to t = {self.t_max:g})")
        name = names[ev.index]
        q1, qd1 = ev.z[:n].copy(), ev.z[n : 2 * n].copy()
        t_end = t0 + ev.t
        tt1 = self._t(t_end)
        res = FlightResult(OK, "", name, ev.t, q1, qd1)
        f1 = self._f(*q1, *qd1, *u, *tt1, *p).reshape(-1)
        rate = self.guard_rate(name, q1, qd1, u, p, t_end)
        if abs(rate) <= GRAZING_TOL * (1.0 + abs(rate)):
            res.status, res.message = GRAZING, f"grazing contact with guard '{name}'"
            return res
        if self._simultaneous(res, u, p, GRAZING_TOL * (1.0 + abs(rate)), t_end):
            return res
        if jacobian:
            y = ev.z[m:].reshape(2 * n, cols)
            ext = y[:, 2 * n :]
            du = ext[:, : self.nu] if sens and self._flow_u else None
            dt0 = ext[:, -1] if sens and self._flow_t else None
            self._through_impact(res, y[:, : 2 * n], f1, name, u, p, du, t_end, dt0)
        return res


# --------------------------------------------------------------- resets


class _CompiledReset:
    """A reset law with its value and its Jacobian in (q, q_dot^-, u, u_dot)."""

    def __init__(self, law: ResetLaw, defaults: Sequence[float], guard_h: sp.Expr) -> None:
        self.law = law
        self.evaluate = ResetEvaluator(law, defaults, guard_h=guard_h)

    @cached_property
    def jacobian(self) -> Callable[..., np.ndarray]:
        """d q_dot^+ / d(q, q_dot^-, u, u_dot, and t for a time-dependent model), by forward differentiation of the law's CSE form
        (:mod:`derive.forward`; SymPy's tree-walking ``jacobian`` takes minutes on a 5-link LU reset, see
        benchmarks/forward_bench.py)."""
        law = self.law
        wrt = [*law.q, *law.qd_minus, *law.u, *law.u_dot, *law.time]
        if law.solves:
            return lambdify_solved_jacobian(law.args, list(law.qd_plus), wrt, law.solves)
        return lambdify_jacobian(law.args, list(law.qd_plus), wrt, "rj")


# -------------------------------------------------------------- Poincaré


@dataclass
class PoincareResult:
    """One Poincaré step (a whole guard sequence).

    Attributes:
        status, message: as for flights and resets.
        x: the next discrete state.
        guards: the guards hit, in order.
        times: the flight times.
        jac_x: d x_next / d x.
        jac_u_prev: d x_next / d u_prev (the controls the state was lifted with).
        jac_controls: per impact j, d x_next / d (u_j, u_dot_j).
        impact_states: per impact j, the post-impact state (q, q_dot) (after a position map), which
            a controller's law may read (:mod:`derive.control`).
        jac_impacts: with the Jacobians, per impact j, (d z_j / d x, d z_j / d u_prev, [d z_j / d w_i
            for every impact i of the step]; zero for i > j).
        jac_times: with the Jacobians, per impact j, the same for the flight time to impact j
            (:attr:`times`), each a vector; missing where the flight has no time gradient.
    """

    status: int
    message: str = ""
    x: np.ndarray | None = None
    guards: list[str] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    jac_x: np.ndarray | None = None
    jac_u_prev: np.ndarray | None = None
    jac_controls: list[np.ndarray] = field(default_factory=list)
    impact_states: list[np.ndarray] = field(default_factory=list)
    jac_impacts: list[tuple[np.ndarray, np.ndarray, list[np.ndarray]]] = field(default_factory=list)
    jac_times: list[tuple[np.ndarray, np.ndarray, list[np.ndarray]]] = field(default_factory=list)


class PoincareMap:
    """Poincaré map over a fixed cyclic guard sequence, or "first guard hit".

    Args:
        model: the model.
        sequence: guards hit in order; the section is post-impact on the last one.
            ``None``: one impact on whichever guard is hit first, full state (q, q_dot).
        eliminate: the coordinate solved from the section guard (see :func:`make_section`).
        kinds: per guard, the reset kind (default: :func:`derive.impact.default_kind`).
        t_max: limit for numerical flights.
    """

    def __init__(
        self,
        model: ImpactModel,
        sequence: Sequence[str] | None = None,
        *,
        eliminate: str | None = None,
        kinds: dict[str, Kind] | None = None,
        t_max: float = 50.0,
    ) -> None:
        self.model = model
        names = [g.name for g in model.guards]
        if sequence is not None:
            if not sequence:
                raise ModelError("a guard sequence needs at least one guard", model=model.name)
            for g in sequence:
                if g not in names:
                    raise ModelError(f"unknown guard {g!r} in the sequence; guards are {names}", model=model.name)
        self.sequence = list(sequence) if sequence is not None else None
        self.section = make_section(model, self.sequence[-1], eliminate) if self.sequence else None
        self.flight = FlightEvaluator(model, t_max)
        kinds = kinds or {}
        self.resets = {
            g: _CompiledReset(derive_reset(model, g, kinds.get(g)), model.parameter_values, model.guard(g).h)
            for g in names
        }
        self.n, self.nu = len(model.coordinates), len(model.controls)
        self._simultaneous: dict[tuple[str, ...], Callable[..., tuple[np.ndarray, np.ndarray]]] = {}
        q, u, p = model.coordinates, model.controls, model.parameters
        # A time-dependent model (issue 16 §2): the discrete state ends with the impact time t,
        # as the phase in [-T/2, T/2) when the model declares its period T.
        self.timed = model.time is not None
        tt = (model.time,) if model.time is not None else ()
        self._period = numeric_function(list(p), [model.period]) if model.period is not None else None
        # Position maps (issue 16 §3): per guard, (q, v) -> (R(q), dR/dq v) and its Jacobian.
        self._relabel: dict[str, tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]]] = {}
        zs = [*q, *model.velocities]
        for rg in model.guards:
            if rg.position_map is not None:
                jr = rg.position_map.jacobian(list(q))
                image = sp.Matrix([*rg.position_map, *(jr * sp.Matrix(model.velocities))])
                self._relabel[rg.name] = (
                    numeric_function([*zs, *p], image),
                    numeric_function([*zs, *p], image.jacobian(zs)),
                )
        if self.section is not None:
            sec = self.section
            full = [sec.solution if c == sec.eliminate else c for c in q] + list(model.velocities)
            self._lift = numeric_function([*sec.state, *u, *tt, *p], full)
            self._lift_jac = numeric_function(
                [*sec.state, *u, *tt, *p], sp.Matrix(full).jacobian([*sec.state, *u, *tt])
            )
            self._keep = [i for i, c in enumerate(q) if c != sec.eliminate] + list(range(self.n, 2 * self.n))
        # A section on a guard with a position map: x = (the impact configuration on the guard, reduced;
        # the relabelled post-impact velocities); its lift starts the flight from R(q).
        self._section_relabeled = self.section is not None and self.section.guard in self._relabel
        self._n_section_q = self.n - 1 if self.section is not None else 0
        # An affine position map R(q) = A q + c (a leg swap, a spoke's offset) has the inverse that a
        # full-state impact map needs to return to such a section (impactgen.runtime.compiled).
        self._affine: tuple[Callable[..., np.ndarray], Callable[..., np.ndarray]] | None = None
        if self._section_relabeled:
            assert self.section is not None
            rmap = model.guard(self.section.guard).position_map
            assert rmap is not None
            a_mat = rmap.jacobian(list(q))
            if not (a_mat.free_symbols & set(q)):
                c_vec = rmap - a_mat * sp.Matrix(q)
                self._affine = (numeric_function(list(p), a_mat), numeric_function(list(p), c_vec))

    @property
    def section_components(self) -> list[int]:
        """The indices in (q, q_dot) of the section state's components (all 2n without a section),
        and 2n, the clock, for a model in the time t (its full state is (q, q_dot, t))."""
        base = list(self._keep) if self.section is not None else list(range(2 * self.n))
        return base + ([2 * self.n] if self.timed else [])

    @property
    def state_names(self) -> list[str]:
        """Names of the discrete state's components (a time-dependent model's end with the
        impact time ``t``: the phase when the model declares a period)."""
        clock = ["t"] if self.timed else []
        if self.section is not None:
            return [s.name for s in self.section.state] + clock
        return [s.name for s in (*self.model.coordinates, *self.model.velocities)] + clock

    def period(self, p: np.ndarray | None = None) -> float | None:
        """The declared period T at the parameters ``p`` (default: the defaults), or None."""
        if self._period is None:
            return None
        pv = np.asarray(self.model.parameter_values if p is None else p, dtype=float).reshape(-1)
        return float(self._period(*pv).reshape(-1)[0])

    def phase(self, t: float, p: np.ndarray | None = None) -> float:
        """The time t as the discrete state carries it: t itself, or with a declared period T the
        phase t - T floor(t / T + 1/2) in [-T/2, T/2)."""
        period = self.period(p)
        if period is None:
            return float(t)
        return float(t - period * np.floor(t / period + 0.5))

    @property
    def dim(self) -> int:
        """Dimension of the discrete state."""
        return len(self.state_names)

    def lift(self, x: np.ndarray, u_prev: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The full state (q, q_dot) of a section state (a time-dependent model's x ends with t)."""
        xv = np.asarray(x, dtype=float).reshape(-1)
        if self.section is None:
            return xv[: 2 * self.n]
        ns = self.dim - (1 if self.timed else 0)
        return self._lift(*xv[:ns], *u_prev, *xv[ns:], *p).reshape(-1)

    @property
    def section_relabeled(self) -> bool:
        """The section is on a guard with a position map (its x holds the impact configuration on the
        guard, before the relabelling, and the relabelled velocities)."""
        return self._section_relabeled

    def relabel_start(self, z: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A relabelled section's lift (q on the guard, the relabelled velocities) as the flight's start
        (R(q), the velocities), and dR/dq at q (n x n)."""
        assert self.section is not None and self._section_relabeled
        n = self.n
        value, jac = self._relabel[self.section.guard]
        zv = np.asarray(z, dtype=float).reshape(-1)
        q_on = zv[:n]
        r = np.asarray(value(*q_on, *np.zeros(n), *p), dtype=float).reshape(-1)[:n]
        dr = np.asarray(jac(*q_on, *np.zeros(n), *p), dtype=float).reshape(2 * n, 2 * n)[:n, :n]
        return np.concatenate([r, zv[n:]]), dr

    def unrelabel(self, q_plus: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The impact configuration q = R^-1(q+) of a relabelled section with an affine position map
        R(q) = A q + c, and A^-1.

        Raises:
            UnsupportedModelError: the position map is not affine in q, or not invertible.
        """
        assert self.section is not None and self._section_relabeled
        if self._affine is None:
            raise UnsupportedModelError(
                f"the position map of guard '{self.section.guard}' is not affine in q: a full-state impact map "
                "cannot return to its section (the Python map can)",
                model=self.model.name,
                part=f"guard '{self.section.guard}'",
            )
        a_fn, c_fn = self._affine
        a_mat = np.asarray(a_fn(*p), dtype=float).reshape(self.n, self.n)
        c_vec = np.asarray(c_fn(*p), dtype=float).reshape(-1)
        if not (np.all(np.isfinite(a_mat)) and np.linalg.cond(a_mat) < 1e12):
            raise UnsupportedModelError(
                f"the position map of guard '{self.section.guard}' is not invertible (it forgets a coordinate): a "
                "full-state impact map cannot return to its section (the Python map can)",
                model=self.model.name,
                part=f"guard '{self.section.guard}'",
            )
        a_inv = np.linalg.inv(a_mat)
        return a_inv @ (np.asarray(q_plus, dtype=float).reshape(-1) - c_vec), a_inv

    def lift_jacobian(self, x: np.ndarray, u_prev: np.ndarray, p: np.ndarray) -> np.ndarray:
        """d(q, q_dot)/dx of :meth:`lift`, (2n x dim)."""
        if self.section is None:
            return np.eye(2 * self.n, self.dim)
        return self._lift_split(self._lift_jacobian_full(np.asarray(x, dtype=float).reshape(-1), u_prev, p))[0]

    def _lift_jacobian_full(self, xv: np.ndarray, u_prev: np.ndarray, p: np.ndarray) -> np.ndarray:
        ns = self.dim - (1 if self.timed else 0)
        lj = self._lift_jac(*xv[:ns], *u_prev, *xv[ns:], *p)
        return np.asarray(lj, dtype=float).reshape(2 * self.n, self.dim + self.nu)

    def _lift_split(self, lj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The lift's Jacobian (columns: section state, u_prev, t) as (d/dx, d/du_prev), x with t last."""
        ns = self.dim - (1 if self.timed else 0)
        dx = lj[:, :ns]
        if self.timed:
            dx = np.hstack([dx, lj[:, ns + self.nu :]])
        return dx, lj[:, ns : ns + self.nu]

    def __call__(
        self,
        x: Sequence[float] | np.ndarray,
        u_prev: Sequence[float] | np.ndarray | None,
        controls: Sequence[tuple[Sequence[float] | np.ndarray, Sequence[float] | np.ndarray]],
        p: Sequence[float] | np.ndarray | None = None,
        *,
        jacobian: bool = False,
    ) -> PoincareResult:
        """One pass through the guard sequence.

        Args:
            x: the discrete state (:attr:`state_names`).
            u_prev: the controls at the impact that produced x (length n_u).
            controls: per impact, (u, u_dot); as many as the sequence (one for "first guard hit").
            p: parameters (default: the model's defaults).
            jacobian: also return the Jacobians.
        """
        n, nu = self.n, self.nu
        steps = len(self.sequence) if self.sequence else 1
        xv = np.asarray(x, dtype=float).reshape(-1)
        if xv.size != self.dim:
            raise ValueError(f"x: expected {self.dim} values ({', '.join(self.state_names)}), got {xv.size}")
        up = np.zeros(nu) if u_prev is None and nu == 0 else np.asarray(u_prev, dtype=float).reshape(-1)
        if up.size != nu:
            raise ValueError(f"u_prev: expected {nu} values, got {up.size}")
        if len(controls) != steps:
            raise ValueError(f"controls: expected {steps} (u, u_dot) pairs, got {len(controls)}")
        pv = np.asarray(self.model.parameter_values if p is None else p, dtype=float).reshape(-1)
        ws = []
        for j, (u, ud) in enumerate(controls):
            uv, udv = np.asarray(u, dtype=float).reshape(-1), np.asarray(ud, dtype=float).reshape(-1)
            if uv.size != nu or udv.size != nu:
                raise ValueError(f"controls[{j}]: expected u and u_dot of length {nu}")
            ws.append((uv, udv))
        for name, arr in [("x", xv), ("u_prev", up), ("p", pv)] + [
            (f"controls[{j}]", np.concatenate(w)) for j, w in enumerate(ws)
        ]:
            if not np.all(np.isfinite(arr)):
                return PoincareResult(DOMAIN, f"non-finite input {name} = {arr.tolist()}")

        z = self.lift(xv, up, pv)
        if not np.all(np.isfinite(z)):
            return PoincareResult(DOMAIN, "the section state cannot be lifted (non-finite coordinate on the guard)")
        # The clock of a time-dependent model: the impact time (or phase) that x ends with.
        clock = float(xv[-1]) if self.timed else 0.0
        relabel_jac = None
        if self._section_relabeled:
            # x holds the impact configuration on the guard: the flight starts from R(q)
            assert self.section is not None
            value, jac = self._relabel[self.section.guard]
            q_on = z[:n].copy()
            z = np.concatenate([np.asarray(value(*q_on, *np.zeros(n), *pv), dtype=float).reshape(-1)[:n], z[n:]])
            relabel_jac = np.asarray(jac(*q_on, *np.zeros(n), *pv), dtype=float).reshape(2 * n, 2 * n)[:n, :n]
            start: str | PoincareResult = self.section.guard
        else:
            start = self._start_guard(z, up, pv, clock)
        if isinstance(start, PoincareResult):
            return start
        m = 2 * n + (1 if self.timed else 0)  # the full state (q, q_dot) and the clock
        if jacobian:
            if self.section is not None:
                dz_dx, dz_dup = self._lift_split(self._lift_jacobian_full(xv, up, pv))
                if relabel_jac is not None:
                    dz_dx[:n], dz_dup[:n] = relabel_jac @ dz_dx[:n], relabel_jac @ dz_dup[:n]
            else:
                dz_dx, dz_dup = np.eye(2 * n, self.dim), np.zeros((2 * n, nu))
            if self.timed:  # the clock's row: d t / dx = (0, ..., 1)
                dz_dx = np.vstack([dz_dx, np.eye(1, self.dim, self.dim - 1)])
                dz_dup = np.vstack([dz_dup, np.zeros((1, nu))])
            dz_dw: list[np.ndarray] = []
        out = PoincareResult(OK)
        z_pre = z  # the last impact's state before a position map (the section's coordinates)
        for j, (uv, udv) in enumerate(ws):
            fl = self.flight(z[:n], z[n:], uv, pv, start_guard=start, jacobian=jacobian, t0=clock)
            if fl.status == SIMULTANEOUS and not jacobian and (self.sequence is None or len(self.sequence) == 1):
                assert fl.q is not None and fl.qd is not None and fl.t is not None
                if self.sequence is not None and self.sequence[0] not in fl.simultaneous:
                    return PoincareResult(
                        OTHER_GUARD, fl.message, guards=[*out.guards, *fl.simultaneous], times=[*out.times, fl.t]
                    )
                law = self.simultaneous_law(fl.simultaneous)
                qd_plus, impulses = law(fl.q, fl.qd, uv, udv, pv, clock + fl.t)
                if not (np.all(np.isfinite(qd_plus)) and np.all(impulses >= 0.0)):
                    return PoincareResult(
                        SIMULTANEOUS,
                        fl.message + f"; the simultaneous law does not apply (normal impulses {impulses.tolist()}: "
                        "a negative one would pull)",
                        guards=[*out.guards, *fl.simultaneous],
                        times=[*out.times, fl.t],
                    )
                if any(g in self._relabel for g in fl.simultaneous):
                    return PoincareResult(
                        SIMULTANEOUS,
                        fl.message + "; a simultaneous impact on a guard with a position map is not supported",
                        guards=[*out.guards, *fl.simultaneous],
                        times=[*out.times, fl.t],
                    )
                out.guards.append("+".join(fl.simultaneous))
                out.times.append(fl.t)
                z = np.concatenate([fl.q, qd_plus])
                z_pre = z
                out.impact_states.append(z[: 2 * n].copy())
                clock += fl.t
                start = fl.simultaneous[0]
                continue
            if fl.status != OK:
                if fl.status == SIMULTANEOUS and jacobian:
                    fl.message += "; the map is not differentiable through a simultaneous impact"
                return PoincareResult(fl.status, fl.message, guards=out.guards, times=out.times)
            assert fl.guard is not None and fl.q is not None and fl.qd is not None and fl.t is not None
            if self.sequence is not None and fl.guard != self.sequence[j]:
                return PoincareResult(
                    OTHER_GUARD,
                    f"impact {j + 1} hits guard '{fl.guard}' before '{self.sequence[j]}'",
                    guards=[*out.guards, fl.guard],
                    times=[*out.times, fl.t],
                )
            t_hit = clock + fl.t
            reset = self.resets[fl.guard]
            rr = reset.evaluate(fl.q, fl.qd, uv, udv, pv, t=t_hit)
            if rr.status != OK or rr.qd_plus is None:
                return PoincareResult(rr.status, rr.message, guards=[*out.guards, fl.guard], times=[*out.times, fl.t])
            out.guards.append(fl.guard)
            out.times.append(fl.t)
            if jacobian:
                assert fl.jac_z is not None and fl.jac_u is not None
                if fl.dt_dz is not None and fl.dt_du is not None:
                    # t_j = t*(z_start, u_j): through the start state's Jacobians, and u_j's own column
                    g_start = np.concatenate([fl.dt_dz, [fl.dt_dt0 or 0.0] if self.timed else []])
                    own = np.concatenate([fl.dt_du, np.zeros(nu)])
                    out.jac_times.append(
                        (
                            g_start @ dz_dx,
                            g_start @ dz_dup,
                            [g_start @ mat for mat in dz_dw] + [own] + [np.zeros(2 * nu)] * (steps - len(dz_dw) - 1),
                        )
                    )
                tt = (t_hit,) if self.timed else ()
                rj = reset.jacobian(*fl.q, *fl.qd, *uv, *udv, *tt, *pv).reshape(n, 2 * n + 2 * nu + len(tt))
                # The flight on (z, t): [[dz1/dz0, dz1/dt0], [dt1/dz0, 1 + dt*/dt0]], and its u-columns.
                fz, fu = fl.jac_z, fl.jac_u
                if self.timed:
                    assert fl.jac_t0 is not None and fl.dt_dz is not None and fl.dt_du is not None
                    assert fl.dt_dt0 is not None
                    fz = np.block([[fl.jac_z, fl.jac_t0[:, None]], [fl.dt_dz[None, :], np.array([[1.0 + fl.dt_dt0]])]])
                    fu = np.vstack([fl.jac_u, fl.dt_du[None, :]])
                # d z+ / d(z-, t, u, u_dot): positions (and the clock) pass through, velocities reset.
                dr_dz = np.zeros((m, m))
                dr_dz[:n, :n] = np.eye(n)
                dr_dz[n : 2 * n, : 2 * n] = rj[:, : 2 * n]
                if self.timed:
                    dr_dz[n : 2 * n, 2 * n] = rj[:, 2 * n + 2 * nu]
                    dr_dz[2 * n, 2 * n] = 1.0
                dr_du = np.zeros((m, nu))
                dr_du[n : 2 * n] = rj[:, 2 * n : 2 * n + nu]
                dr_dud = np.zeros((m, nu))
                dr_dud[n : 2 * n] = rj[:, 2 * n + nu : 2 * n + 2 * nu]
                step_z = dr_dz @ fz
                step_u = dr_dz @ fu + dr_du
                dz_dx = step_z @ dz_dx
                dz_dup = step_z @ dz_dup
                dz_dw = [step_z @ mat for mat in dz_dw] + [np.hstack([step_u, dr_dud])]
            z = np.concatenate([fl.q, rr.qd_plus])
            z_pre = z
            if jacobian:
                pre = (dz_dx, dz_dup, list(dz_dw))
            if fl.guard in self._relabel:
                # the position map (issue 16 §3): (q, q_dot+) -> (R(q), dR/dq q_dot+)
                value, jac = self._relabel[fl.guard]
                z = np.asarray(value(*z, *pv), dtype=float).reshape(-1)
                if jacobian:
                    dmap = np.eye(m)
                    dmap[: 2 * n, : 2 * n] = np.asarray(jac(*z_pre, *pv), dtype=float).reshape(2 * n, 2 * n)
                    dz_dx, dz_dup = dmap @ dz_dx, dmap @ dz_dup
                    dz_dw = [dmap @ mat for mat in dz_dw]
            out.impact_states.append(z[: 2 * n].copy())
            if jacobian:
                later = [np.zeros((2 * n, 2 * nu))] * (steps - len(dz_dw))
                out.jac_impacts.append(
                    (dz_dx[: 2 * n].copy(), dz_dup[: 2 * n].copy(), [w[: 2 * n] for w in dz_dw] + later)
                )
            clock = t_hit
            start = fl.guard
        keep = self._keep if self.section is not None else list(range(2 * n))
        rows = keep + ([2 * n] if self.timed else [])
        out.x = np.concatenate([z[keep], [self.phase(clock, pv)] if self.timed else []])
        if self._section_relabeled and out.guards:
            # a section on a guard with a position map: its coordinates are the impact's (on the
            # guard, before the relabelling), its velocities the relabelled ones
            nq = self._n_section_q
            out.x[:nq] = z_pre[keep[:nq]]
            if jacobian:
                for mat, before in zip((dz_dx, dz_dup), pre[:2], strict=True):
                    mat[keep[:nq]] = before[keep[:nq]]
                for mat, before in zip(dz_dw, pre[2], strict=True):
                    mat[keep[:nq]] = before[keep[:nq]]
        if jacobian:
            out.jac_x = dz_dx[rows]
            out.jac_u_prev = dz_dup[rows]
            out.jac_controls = [mat[rows] for mat in dz_dw]
        return out

    def simultaneous_law(self, guards: tuple[str, ...]) -> Callable[..., tuple[np.ndarray, np.ndarray]]:
        """(q, q_dot^-, u, u_dot, p[, t]) -> (q_dot^+, normal impulses) of the stacked law of ``guards``
        (:func:`derive.impact.derive_simultaneous_reset`), derived once per set of guards (t: the
        impact time of a time-dependent model)."""
        if guards not in self._simultaneous:
            from derive.impact import derive_simultaneous_reset

            law = derive_simultaneous_reset(self.model, guards)
            fn = (
                lambdify_solved(law.args, [*law.qd_plus, *law.impulses], law.solves)
                if law.solves
                else numeric_function(law.args, [*law.qd_plus, *law.impulses])
            )
            n = self.n

            def evaluate(
                q: np.ndarray, qd: np.ndarray, u: np.ndarray, ud: np.ndarray, p: np.ndarray, t: float = 0.0
            ) -> tuple[np.ndarray, np.ndarray]:
                tt = (t,) if law.time else ()
                v = np.asarray(fn(*q, *qd, *u, *ud, *tt, *p), dtype=float).reshape(-1)
                return v[:n], v[n:]

            self._simultaneous[guards] = evaluate
        return self._simultaneous[guards]

    def _start_guard(self, z: np.ndarray, u_prev: np.ndarray, p: np.ndarray, t: float = 0.0) -> str | PoincareResult:
        n = self.n
        if self.section is not None:
            name = self.section.guard
        else:
            on = [
                g.name
                for g in self.model.guards
                if self.flight.guard_active(g.name, z[:n], u_prev, p, t)
                and on_guard(self.flight.guard_value(g.name, z[:n], u_prev, p, t), z[:n])
            ]
            if not on and self._relabel:
                # a walker's post-impact state lies where its position map put it, R(q), which need
                # not be on a guard it can strike (the flight checks that it is not beyond one)
                return next(iter(self._relabel))
            if not on:
                return PoincareResult(
                    DOMAIN,
                    f"the state is off the section: it lies on no guard (|h| / (1 + max|q|) >= {GUARD_TOL:.3g})",
                )
            name = on[0]
        rate = self.flight.guard_rate(name, z[:n], z[n:], u_prev, p, t)
        # Clearly entering the guard is off the section; a tangent state (|dh(q_dot)| within the
        # grazing tolerance, derive.tolerances) is on it and its flight is GRAZING.
        if not rate < GRAZING_TOL * (1.0 + abs(rate)):
            return PoincareResult(
                DOMAIN,
                f"the state is off the section: it does not leave guard '{name}' (dh(q_dot) = {rate:.3g} > 0)",
            )
        return name

"""Agreement of the generated contact mode (issue 16 §4; derive/specs.py contact_specs).

``NAME_GUARD_contact_force`` and ``NAME_GUARD_contact`` hold a guard as a frictionless constraint:
M q_ddot = F - lambda a^T with h_ddot = 0. The generated code eliminates lambda by a runtime solve
of M X = [F | dh^T] and the formula lambda = (dh X_F + c) / (dh X_dh) with
c = q_dot^T (d2h/dq2) q_dot + 2 (d dh/dt) q_dot + h_tt. The reference here derives neither: it
differentiates h(q(t), t) twice along the motion (h_ddot = a q_ddot + b, b the q_ddot-free part)
and solves the saddle-point (KKT) system

    [[M, a^T], [a, 0]] [q_ddot; lambda] = [F; -b]

with mpmath's LU at :data:`verify.agreement.DPS` digits (the force rows) or NumPy's (inside
SciPy's flights). States: random configurations and velocities put on the guard by Newton steps
on h along its gradient and at rest relative to it (the velocity's normal rate dh q_dot + h_t
removed), random times for a model in t, random controls.

* ``NAME_GUARD_contact_force``: lambda, q_ddot, h and the normal rate, C and CasADi against the
  mpmath KKT solve (``TOL``), at ``n_states`` states.
* ``NAME_GUARD_contact``: from min(n_states, :data:`CONTACT_STATES`) states with lambda > 0, the C lift-off time
  and state against ``scipy.integrate.solve_ivp`` (DOP853 at rtol = atol = 1e-13, a terminal
  event on lambda falling through 0) over the horizon :data:`HORIZON` (``TOL_SCIPY``), and the
  count of starts where one lifts off within the horizon and the other does not (limit 0).
"""

from __future__ import annotations

from typing import Any

import mpmath
import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from derive.model import ImpactModel
from derive.specs import FunctionSpec
from impactgen.runtime.cbuild import CLibrary, FlightOptions
from verify.agreement_core import (
    DPS,
    TOL,
    TOL_SCIPY,
    Agreement,
    casadi_call,
    rel_error,
)

#: Contact starts per guard for the lift-off row (each a SciPy flight at 1e-13).
CONTACT_STATES = 12
#: The horizon of the lift-off comparison (seconds of contact).
HORIZON = 2.0
SCIPY = "scipy-solve_ivp-events"
KKT = "kkt-mpmath"


class KKTContact:
    """The contact dynamics of one guard from the saddle-point system (module docstring)."""

    def __init__(self, model: ImpactModel, guard: str) -> None:
        q, qd, u, p = model.coordinates, model.velocities, model.controls, model.parameters
        self.n, self.n_u, self.timed = len(q), len(u), model.time is not None
        t = model.time if model.time is not None else sp.Symbol("t_unused")
        qdd = sp.symbols(f"kkt_qdd0:{self.n}")
        h = model.guard(guard).h

        def ddt(e: sp.Expr) -> sp.Expr:  # the total time derivative along (q_dot, q_ddot), controls held
            return sum((sp.diff(e, a) * b for a, b in zip((*q, *qd), (*qd, *qdd), strict=True)), sp.S.Zero) + sp.diff(
                e, t
            )

        h1 = ddt(h)
        h2 = sp.expand(ddt(h1))
        a = [sp.diff(h2, s) for s in qdd]
        b = h2.subs(dict.fromkeys(qdd, 0))
        mech = model.mechanics
        args = [*q, *qd, *u, t, *p]
        exprs = [*mech.mass_matrix, *mech.forcing, *a, b, h, h1]
        self._mp = sp.lambdify(args, exprs, modules="mpmath")
        self._np = sp.lambdify(args, exprs, modules="numpy")
        self._g = sp.lambdify([*q, *u, t, *p], [h, *(sp.diff(h, s) for s in q), sp.diff(h, t)], "numpy")

    def _solve(self, v: list[Any], lib: Any) -> tuple[list[Any], Any, Any, Any]:
        n = self.n
        kkt = lib.matrix(n + 1, n + 1)
        rhs = lib.matrix(n + 1, 1)
        for i in range(n):
            for j in range(n):
                kkt[i, j] = v[i * n + j]
            kkt[i, n] = kkt[n, i] = v[n * n + n + i]
            rhs[i] = v[n * n + i]
        rhs[n] = -v[n * n + 2 * n]
        x = lib.lu_solve(kkt, rhs)
        return [x[i] for i in range(n)], x[n], v[-2], v[-1]

    def exact(self, z: np.ndarray, u: np.ndarray, t: float, p: np.ndarray) -> np.ndarray:
        """(lambda, q_ddot, h, rate) at DPS digits, as floats (the generated function's output order)."""
        with mpmath.workdps(DPS):
            vals = [mpmath.mpf(float(x)) for x in (*z, *u, t, *p)]
            qdd, lam, h, rate = self._solve(list(self._mp(*vals)), mpmath.mp)
            return np.array([float(lam), *(float(x) for x in qdd), float(h), float(rate)])

    def parts(self, z: np.ndarray, u: np.ndarray, t: float, p: np.ndarray) -> tuple[np.ndarray, float]:
        """(q_ddot, lambda) in floating point (NumPy's solve of the same system)."""
        n = self.n
        v = np.array(self._np(*z[: 2 * n], *u, t, *p), dtype=float).reshape(-1)
        m, f = v[: n * n].reshape(n, n), v[n * n : n * n + n]
        a, b = v[n * n + n : n * n + 2 * n], v[n * n + 2 * n]
        x = np.linalg.solve(np.block([[m, a[:, None]], [a[None, :], np.zeros((1, 1))]]), np.concatenate([f, [-b]]))
        return x[:n], float(x[n])

    def settle(self, z: np.ndarray, u: np.ndarray, t: float, p: np.ndarray) -> np.ndarray | None:
        """z put on the guard (Newton steps on h along grad h) at rest relative to it; None when
        the steps do not converge."""
        n = self.n
        q, qd = z[:n].astype(float).copy(), z[n : 2 * n].astype(float).copy()
        with np.errstate(all="ignore"):
            for _ in range(40):
                v = np.array(self._g(*q, *u, t, *p), dtype=float).reshape(-1)
                grad = v[1 : n + 1]
                if not np.all(np.isfinite(v)) or not float(grad @ grad) > 0.0:
                    return None
                q = q - v[0] * grad / float(grad @ grad)
                if abs(v[0]) < 1e-15 * (1.0 + float(np.max(np.abs(q)))):
                    break
            v = np.array(self._g(*q, *u, t, *p), dtype=float).reshape(-1)
            grad = v[1 : n + 1]
            if not np.all(np.isfinite(v)) or not abs(v[0]) < 1e-12 * (1.0 + float(np.max(np.abs(q)))):
                return None
            qd = qd - (float(grad @ qd) + v[-1]) * grad / float(grad @ grad)
        out = np.concatenate([q, qd])
        return out if np.all(np.isfinite(out)) else None

    def liftoff(
        self, z0: np.ndarray, u: np.ndarray, t0: float, p: np.ndarray, horizon: float
    ) -> tuple[float, np.ndarray] | None:
        """The first time lambda falls through 0 (SciPy DOP853, a terminal event) and the state
        there, or None if the contact holds over the horizon."""
        n = self.n

        def rhs(t: float, z: np.ndarray) -> np.ndarray:
            return np.concatenate([z[n:], self.parts(z, u, t0 + t, p)[0]])

        def lam(t: float, z: np.ndarray) -> float:
            return self.parts(z, u, t0 + t, p)[1]

        lam.terminal, lam.direction = True, -1  # type: ignore[attr-defined]
        sol = solve_ivp(rhs, (0.0, horizon), z0, method="DOP853", rtol=1e-13, atol=1e-13, events=lam)
        if sol.status != 1:
            return None
        return float(sol.t_events[0][0]), np.asarray(sol.y_events[0][0], dtype=float)


def contact_states(
    ref: KKTContact, p: np.ndarray, k: int, rng: np.random.Generator, tries: int = 50
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Up to k states (z, u, t) on the guard at relative rest (random, then :meth:`KKTContact.settle`)."""
    out: list[tuple[np.ndarray, np.ndarray, float]] = []
    for _ in range(tries * k):
        if len(out) >= k:
            break
        z = np.concatenate([rng.uniform(-1.5, 1.5, ref.n), rng.uniform(-1.5, 1.5, ref.n)])
        u = rng.uniform(-0.5, 0.5, ref.n_u)
        t = float(rng.uniform(0.0, 1.0)) if ref.timed else 0.0
        settled = ref.settle(z, u, t, p)
        if settled is not None:
            out.append((settled, u, t))
    return out


def _guard_of(model: ImpactModel, name: str) -> str:
    return next(g.name for g in model.guards if name.startswith(f"{model.name}_{g.name}_contact"))


def check_contact_force(
    model: ImpactModel, spec: FunctionSpec, lib: CLibrary, cas: dict[str, Any], n_states: int, p: np.ndarray, rng: Any
) -> Agreement:
    """``NAME_GUARD_contact_force``: C and CasADi against the mpmath KKT solve."""
    ref = KKTContact(model, _guard_of(model, spec.name))
    e_c = e_ca = 0.0
    states = contact_states(ref, p, n_states, rng)
    for z, u, t in states:
        args: list[Any] = [z[: ref.n], z[ref.n :], u, *([[t]] if ref.timed else []), p]
        want = ref.exact(z, u, t, p)
        c = lib.call(spec.name, *args)
        got = np.concatenate([c.outputs[o.name] for o in spec.outputs]) if c.status == 0 else np.full(want.size, np.nan)
        e_c = max(e_c, rel_error(got, want))
        if spec.name in cas:
            e_ca = max(e_ca, rel_error(casadi_call(cas[spec.name], args), want))
    # (the contact force at a foot point on a curved surface has no CasADi twin: codegen.casadi_specs)
    ca = {f"casadi vs {KKT}": e_ca} if spec.name in cas else {}
    return Agreement(
        model.name,
        spec.name,
        ["c", *(["casadi"] if ca else []), KKT],
        len(states),
        {f"c vs {KKT}": e_c, **ca},
        {f"c vs {KKT}": TOL, **dict.fromkeys(ca, TOL)},
        reason="no sampled state settles on the guard at relative rest",
    )


def check_contact_flight(
    model: ImpactModel, spec: FunctionSpec, lib: CLibrary, p: np.ndarray, rng: Any, n_states: int = CONTACT_STATES
) -> Agreement:
    """``NAME_GUARD_contact``: the C lift-off against SciPy's event on the KKT lambda, from
    min(n_states, CONTACT_STATES) contact starts."""
    ref = KKTContact(model, _guard_of(model, spec.name))
    opts = FlightOptions.defaults(t_max=HORIZON)
    err, mismatches, count = 0.0, 0, 0
    want_count = min(n_states, CONTACT_STATES)
    for z, u, t in contact_states(ref, p, 4 * want_count, rng):
        if count >= want_count:
            break
        if not ref.parts(z, u, t, p)[1] > 0.0:
            continue
        count += 1
        c = lib.call(spec.name, z[: ref.n], z[ref.n :], u, *([[t]] if ref.timed else []), p, options=opts)
        want = ref.liftoff(z, u, t, p, HORIZON)
        if (c.status == 0) != (want is not None):
            mismatches += 1
            continue
        if want is not None:
            got = np.concatenate([c.outputs["t_lift"], c.outputs["q1"], c.outputs["qd1"]])
            err = max(err, rel_error(got, np.concatenate([[want[0]], want[1]])))
    k_v, k_s = f"c vs {SCIPY}", "lift-off status mismatches"
    return Agreement(
        model.name,
        spec.name,
        ["c", SCIPY],
        count,
        {k_v: err, k_s: float(mismatches)},
        {k_v: TOL_SCIPY, k_s: 0.0},
        reason="no sampled contact state presses on the guard (lambda > 0)",
    )

"""Agreement of the numerically integrated functions of a model (issue 15, section 5).

A model whose flight has no closed form (a guard that is not polynomial in t along the flow, or a
dense configuration-dependent M(q): kind ``rk_flight``) has, besides the closed-form functions that
:func:`verify.agreement.check_model` compares with mpmath (energy, guards, resets, and the
accelerations while M(q) is solved symbolically), functions that integrate or solve numerically.
:func:`verify.agreement.check_model` gives each a row of the agreement report from here:

* ``NAME_eom`` of kind ``solve`` (M(q) dense beyond ``derive.mechanics.SYMBOLIC_SOLVE_MAX_N``
  coordinates, solved by Cholesky in C and by ``ca.solve`` in CasADi): against M(q) and F(q, q_dot)
  evaluated with mpmath at 30 digits and solved by mpmath's LU, at n_states random states (``TOL``).
* ``NAME_flight`` (the C DOP853 flight at its default options, to the first guard reached; a
  numerical flow has no per-guard flight, its per-guard path is the impact map's ``target``): the
  guard, the time and the state at the hit against SciPy's ``solve_ivp`` DOP853 at rtol = atol =
  :data:`SCIPY_TOL` with a terminal upward event on every guard, its right-hand side the SymPy
  model's M(q) and F(q, q_dot) through NumPy's solve (no generated code): ``TOL_SCIPY`` = 1e-9,
  issue 15's target for C against solve_ivp (measured: about 2e-11 on the corpus' chains).
* ``NAME_impact`` and ``NAME_impact_batch`` (the full-state impact map, models with at most
  ``derive.specs.IMPACT_MAP_MAX_N`` coordinates): z_next = (q*, q_dot^+) and the time against that
  SciPy flight followed by the Python reset (:class:`derive.evaluate.ResetEvaluator` on
  :func:`derive.impact.derive_reset`), with target -1 (the first guard reached) and with target the
  guard the reference reaches (``TOL_SCIPY``).
* ``NAME_impact_jac`` and ``NAME_impact_jac_batch``: their values as NAME_impact's (``TOL_SCIPY``);
  J_z, J_u and g_t (flattened in that order) against central differences of the SciPy flight + Python
  reset and (not the batch) of the C value map ``NAME_impact`` (``TOL_FD`` = 1e-6; measured: 7e-9 on
  the double pendulum, 2e-8 at most on the corpus and the 4-link pendulum).
* ``NAME_impact_sequence`` over two impacts (the guards the reference reaches): z_final and the total
  time against two chained SciPy flights + Python resets (``TOL_SCIPY``), J_z against central
  differences of the C sequence's value (``TOL_FD``).
* CasADi's ``NAME_flow(T, z0, u, p)`` (CVODES on the time-scaled ODE): z(T) against SciPy's DOP853
  with no events, at T a seeded fraction (0.2 to 0.9) of the reference flight time: ``TOL_CVODES`` =
  1e-7.  CVODES at rtol = atol = 1e-12 is the least accurate of the integrators: measured up to
  7e-9 on the triple pendulum's flights of up to 3 s (and 1e-9 on the double pendulum).

Central differences are Richardson-extrapolated over the steps :data:`FD_STEP` = 1e-5 and FD_STEP / 2
((4 D(h/2) - D(h)) / 3).  An adaptive integrator's result is smooth in its start only up to its
tolerance (its steps change), noise that a difference divides by the step; the chaotic flows'
derivatives (|J| up to 1e3 over two impacts of the triple pendulum) leave an O(h^4) remainder of
1e-6 at h = 1e-4; 1e-5 measured best (1e-9).  A state whose plain difference is further than
:data:`FD_CURVATURE` from the extrapolated one is too curved for differences and not compared (a rod
bouncing a tenth of a millimetre on its end, whose impact time is nearly a square root of its
start; the reference's differences decide, or for the sequence the C's).

Starts: post-impact states (seeded approaching states on each guard in turn,
:func:`verify.reference.sample_impacts` with u_dot = 0, through the Python reset) that are not
beyond any other guard; a start is kept when the reference flight reaches a guard within
:data:`T_COMPARE` seconds (short flights: the chains' flows are chaotic, and an error in the start
grows along a long flight) and not near grazing (normal rate at the hit at least :data:`MIN_RATE`
(1 + max|q_dot|), where the hit time is ill-conditioned).  The functions whose derivatives are
checked by central differences (the Jacobians and the sequence) start in flight instead: the
post-impact state flown for a quarter of its flight, at least :data:`GUARD_MARGIN` inside every
guard, so that the neighbours of a start stay in the map's domain (a start on the guard, perturbed
beyond it, is IMPACTGEN_DOMAIN).  A C flight that ends GRAZING or SIMULTANEOUS is not compared (the
reference does not tell those apart); any other status, or another guard, where the reference hits
is an infinite error, which fails the row.

States: ``min(n_states, NUMERICAL_STATES)`` for the values and ``min(n_states, JACOBIAN_STATES)``
for the derivatives (each costs 4 (2 NQ + 2 NU) reference flights); every row states its count.  The
double pendulum's rows take about 10 s, the triple pendulum's 20 s.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import mpmath
import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from derive.evaluate import OK, ResetEvaluator
from derive.impact import derive_reset
from derive.model import ImpactModel
from derive.size import lambdify_cse
from derive.specs import FunctionSpec, flow_reads_time
from impactgen.runtime.cbuild import CLibrary, ImpactMap, ImpactResult
from impactgen.runtime.codegen import STATUS
from verify.agreement_core import (
    DPS,
    TOL,
    TOL_CVODES,
    TOL_FD,
    TOL_SCIPY,
    Agreement,
    casadi_call,
    flat_outputs,
    rel_error,
)
from verify.reference import RawModel, sample_impacts

#: Relative and absolute tolerance of the SciPy reference (solve_ivp's DOP853).
SCIPY_TOL = 1e-13
#: The reference's first step: SciPy looks for events between the ends of its steps only, and a start
#: on a guard (h = 0 up to rounding, perhaps +1e-17) that comes back to it within its first step (a
#: rod bouncing on its end) would otherwise show no upward crossing.  From there the steps grow by at
#: most a factor of 10 each, so a return is bracketed once the state is beyond the guard.
FIRST_STEP = 1e-6
#: Only flights that reach a guard within this time are compared.
T_COMPARE = 3.0
#: A hit whose normal rate dh(q) q_dot is below MIN_RATE (1 + max|q_dot|) is near grazing: not compared.
MIN_RATE = 1e-2
#: Reference flights tried per post-impact start wanted, at most: random starts of a walker seldom
#: take a step (they fall), and the rows then state the fewer states they compare.
MAX_TRIED_FLIGHTS = 8
#: States per value row, and per derivative row (at most; fewer when n_states is smaller).
NUMERICAL_STATES = 20
JACOBIAN_STATES = 10
#: The central-difference step (Richardson over FD_STEP and FD_STEP / 2).
FD_STEP = 1e-5
#: States where the plain central difference is further than this (relative) from the extrapolated
#: one are too curved for differences to check a Jacobian to TOL_FD: not compared (a rod bouncing
#: a tenth of a millimetre on its end, whose impact time is nearly a square root of its start).
FD_CURVATURE = 1e-6
#: The in-flight starts of the derivative checks are this far inside every guard (h <= -GUARD_MARGIN),
#: so that the C map's neighbours (FD_STEP away) are never beyond one (IMPACTGEN_DOMAIN).
GUARD_MARGIN = 1e-3

GRAZING, SIMULTANEOUS = STATUS["IMPACTGEN_GRAZING"], STATUS["IMPACTGEN_SIMULTANEOUS"]

Hit = tuple[float, np.ndarray, int]  # (time, z at the hit, guard index)
Impact = tuple[np.ndarray, float, int]  # (z_next, time, guard index)


class ScipyReference:
    """SciPy's DOP853 on M(q) q_ddot = F(q, q_dot) (NumPy's solve; M and F from the SymPy model), with a
    terminal upward event per guard, and the Python reset of each guard."""

    def __init__(self, model: ImpactModel, p: np.ndarray) -> None:
        mech = model.mechanics
        self.n = len(model.coordinates)
        self.p = p
        # A model in the time t: the state carries the clock, z = (q, q_dot, t), t' = 1.
        self.timed = model.time is not None
        tt = [model.time] if model.time is not None else []
        args = [*model.coordinates, *model.velocities, *tt, *model.controls, *model.parameters]
        self._mf = sp.lambdify(args, [*mech.mass_matrix, *mech.forcing], cse=lambdify_cse)
        self._h = [sp.lambdify(args, g.h) for g in model.guards]
        self._rate = [
            sp.lambdify(args, (sp.Matrix(g.dh) * sp.Matrix(model.velocities))[0, 0] + g.dh_dt) for g in model.guards
        ]
        self.resets = [ResetEvaluator(derive_reset(model, g.name), p) for g in model.guards]
        # walkers (issue 16 §3): guard conditions and position maps, from the raw model data
        self.raws = [RawModel(model, g.name) for g in model.guards]

    def active(self, k: int, z: np.ndarray, u: np.ndarray) -> bool:
        """Guard k's condition holds at z (always, for a guard without one)."""
        n = self.n
        return self.raws[k].active(z[:n], u, self.p, float(z[2 * n]) if self.timed else 0.0)

    def rhs(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        n = self.n
        v = np.asarray(self._mf(*z, *u, *self.p), dtype=float)
        acc = np.linalg.solve(v[: n * n].reshape(n, n), v[n * n :])
        return np.concatenate([z[n : 2 * n], acc, [1.0] if self.timed else []])

    def h(self, k: int, z: np.ndarray, u: np.ndarray) -> float:
        return float(self._h[k](*z, *u, *self.p))

    def rate(self, k: int, z: np.ndarray, u: np.ndarray) -> float:
        """The guard's rate along the motion, dh(q_dot) (+ h_t)."""
        return float(self._rate[k](*z, *u, *self.p))

    def flow(self, z0: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """z(t), no events."""
        sol = solve_ivp(lambda _t, z: self.rhs(z, u), (0.0, t), z0, method="DOP853", rtol=SCIPY_TOL, atol=SCIPY_TOL)
        return np.asarray(sol.y[:, -1], dtype=float)

    def flight(self, z0: np.ndarray, u: np.ndarray, t_max: float = T_COMPARE + 1.0) -> Hit | None:
        """The first upward crossing of a guard within t_max where its condition holds, or None: a
        crossing where it fails (a walker's scuff) is passed over by restarting from it."""
        t0, z = 0.0, np.asarray(z0, dtype=float)
        for _ in range(100):
            hit = self._first_crossing(z, u, t_max - t0)
            if hit is None:
                return None
            t, zh, k = hit
            if self.active(k, zh, u):
                return t0 + t, zh, k
            t0, z = t0 + t, zh
        return None

    def _first_crossing(self, z0: np.ndarray, u: np.ndarray, t_max: float) -> Hit | None:
        events = []
        for k in range(len(self._h)):

            def ev(_t: float, z: np.ndarray, k: int = k) -> float:
                return self.h(k, z, u)

            ev.terminal, ev.direction = True, 1  # type: ignore[attr-defined]
            events.append(ev)
        sol = solve_ivp(
            lambda _t, z: self.rhs(z, u),
            (0.0, t_max),
            z0,
            method="DOP853",
            rtol=SCIPY_TOL,
            atol=SCIPY_TOL,
            events=events,
            first_step=FIRST_STEP,
        )
        hits = [
            (float(te[0]), np.asarray(ze[0], dtype=float), k)
            for k, (te, ze) in enumerate(zip(sol.t_events, sol.y_events, strict=True))
            if te.size
        ]
        return min(hits, key=lambda h: h[0]) if hits else None

    def reset(self, hit: Hit, u: np.ndarray, ud: np.ndarray) -> Impact | None:
        t, z, k = hit
        n = self.n
        r = self.resets[k](z[:n], z[n : 2 * n], u, ud, t=float(z[2 * n]) if self.timed else 0.0)
        if r.status != OK or r.qd_plus is None:
            return None
        return np.concatenate([*self.relabel(k, z[:n], r.qd_plus), z[2 * n :]]), t, k

    def relabel(self, k: int, q: np.ndarray, qd_plus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R(q), dR/dq q_dot^+) of guard k's position map (the identity without one)."""
        r, jr = self.raws[k].position_map(q, self.p)
        return r, jr @ qd_plus

    def impact(self, z0: np.ndarray, u: np.ndarray, ud: np.ndarray) -> Impact | None:
        hit = self.flight(z0, u)
        return None if hit is None else self.reset(hit, u, ud)

    def well_conditioned(self, hit: Hit, u: np.ndarray) -> bool:
        """Within T_COMPARE and clearly crossing (the hit time is well conditioned)."""
        t, z, k = hit
        return t <= T_COMPARE and self.rate(k, z, u) >= MIN_RATE * (1.0 + float(np.max(np.abs(z[self.n : 2 * self.n]))))


@dataclass
class Start:
    """A post-impact start, the controls held in its flight, the rates at the next impact, and the
    reference's flight from it."""

    z: np.ndarray
    u: np.ndarray
    ud: np.ndarray
    hit: Hit


def post_impact_starts(
    model: ImpactModel, ref: ScipyReference, count: int, seed: int, rng: np.random.Generator
) -> list[Start]:
    """``count`` post-impact starts (at most), drawn on each guard in turn, whose reference flight is
    well conditioned (:meth:`ScipyReference.well_conditioned`)."""
    nu = len(model.controls)
    guards = [g.name for g in model.guards]
    out: list[Start] = []
    flights = 0  # reference flights tried: at most MAX_TRIED_FLIGHTS per start wanted
    for batch in range(20):
        if flights >= MAX_TRIED_FLIGHTS * count:
            break
        # u_dot = 0 at the start's impact: a moving guard's reset separates in (q_dot, u_dot), and
        # the flight holds u (u_dot = 0) from there.
        draws = [
            sample_impacts(
                model,
                g,
                max(count, 4),
                seed=seed + 7919 * batch + 104729 * gi,
                moving=False,
                with_time=model.time is not None,
                # later batches (a model whose random starts seldom reach a guard well, such as a
                # walker, which falls) alternate with slower impacts
                speed=2.0 if batch % 2 == 0 else 0.5,
            )
            for gi, g in enumerate(guards)
        ]
        for row in zip(*draws, strict=True):  # the guards in turn
            for gi, (q, vm, u, ud, *clock) in enumerate(row):
                r = ref.resets[gi](q, vm, u, ud, t=float(clock[0][0]) if clock else 0.0)
                if r.status != OK or r.qd_plus is None:
                    continue
                # (relabelled by the guard's position map; and the clock, a model in t)
                z = np.concatenate([*ref.relabel(gi, q, r.qd_plus), *clock])
                relabels = ref.raws[gi].relabels
                if any(
                    ref.h(k, z, u) >= 0.0 and ref.active(k, z, u) for k in range(len(guards)) if k != gi or relabels
                ):
                    continue  # beyond another guard (or, relabelled, beyond one where its condition holds)
                hit = ref.flight(z, u)
                flights += 1
                if hit is None or not ref.well_conditioned(hit, u):
                    continue
                out.append(Start(z, np.asarray(u, dtype=float), rng.normal(size=nu) * 0.3, hit))
                if len(out) >= count:
                    return out
    return out


@dataclass
class Differences:
    """Central differences of a map: the Richardson estimate and its curvature, the largest
    relative change from the plain central difference at the smaller step to the extrapolated one
    (the plain difference's O(h^2) error)."""

    value: np.ndarray
    curvature: float

    @property
    def converged(self) -> bool:
        """The plain difference is within FD_CURVATURE of the extrapolated one: Richardson's O(h^4)
        remainder is then far below TOL_FD."""
        return self.curvature <= FD_CURVATURE


def _central(f: Callable[[np.ndarray], np.ndarray | None], x: np.ndarray, step: float = FD_STEP) -> Differences | None:
    """Columns d f / d x by central differences, Richardson-extrapolated over step and step / 2
    (None if f fails at a neighbour)."""
    cols, plain = [], []
    for j in range(x.size):
        d = []
        for h in (step, step / 2):
            e = np.zeros(x.size)
            e[j] = h
            a, b = f(x + e), f(x - e)
            if a is None or b is None:
                return None
            d.append((a - b) / (2 * h))
        cols.append((4 * d[1] - d[0]) / 3)
        plain.append(d[1])
    value = np.column_stack(cols)
    return Differences(value, rel_error(np.column_stack(plain), value))


def _impact_derivatives(
    fn: Callable[[np.ndarray, np.ndarray, np.ndarray], Impact | None],
    z: np.ndarray,
    u: np.ndarray,
    ud: np.ndarray,
    guard: int,
) -> Differences | None:
    """(J_z, J_u, g_t) of an impact map ``fn`` by central differences, flattened as the C returns them:
    J_z = d z_next / d z, J_u = d z_next / d (u, ud), g_t = d t / d (z, u); None when a neighbour
    fails or reaches another guard."""
    nz, nu = z.size, u.size

    def f(x: np.ndarray) -> np.ndarray | None:
        r = fn(x[:nz], x[nz : nz + nu], x[nz + nu :])
        if r is None or r[2] != guard:
            return None
        return np.concatenate([r[0], [r[1]]])

    d = _central(f, np.concatenate([z, u, ud]))
    if d is None:
        return None
    v = d.value
    return Differences(np.concatenate([v[:nz, :nz].ravel(), v[:nz, nz:].ravel(), v[nz, : nz + nu]]), d.curvature)


def _c_impact(im: ImpactMap, p: np.ndarray) -> Callable[[np.ndarray, np.ndarray, np.ndarray], Impact | None]:
    def fn(z: np.ndarray, u: np.ndarray, ud: np.ndarray) -> Impact | None:
        r = im(z, u, ud, p)
        return (r.z, r.t, r.guard) if r.status == OK else None

    return fn


def _value(r: ImpactResult) -> np.ndarray:
    return np.concatenate([r.z, [r.t]])


def _jac(r: ImpactResult) -> np.ndarray:
    assert r.J_z is not None and r.J_u is not None and r.g_t is not None
    return np.concatenate([r.J_z.ravel(), r.J_u.ravel(), r.g_t])


def check_solve(
    model: ImpactModel,
    spec: FunctionSpec,
    lib: CLibrary,
    cas: dict[str, ca.Function],
    n_states: int,
    p: np.ndarray,
    rng: np.random.Generator,
) -> Agreement:
    """``NAME_eom`` of kind ``solve``: C (and CasADi) against mpmath's LU solve of M(q) q_ddot = F at
    30 digits."""
    n = len(model.coordinates)
    args = [*model.coordinates, *model.velocities, *model.parameters]
    mf = sp.lambdify(args, [*spec.mass, *spec.forcing], modules="mpmath", cse=lambdify_cse, dummify=True)
    e_c = e_ca = 0.0
    for _ in range(n_states):
        q, v = rng.uniform(-1.5, 1.5, n), rng.uniform(-1.5, 1.5, n)
        with mpmath.workdps(DPS):
            vals = mf(*[mpmath.mpf(float(x)) for x in (*q, *v, *p)])
            ref = mpmath.lu_solve(_mp_matrix(vals[: n * n], n), mpmath.matrix(vals[n * n :]))
            want = np.array([float(x) for x in ref])
        c = lib.call(spec.name, q, v, p)
        e_c = max(e_c, rel_error(flat_outputs(c.outputs), want) if c.status == OK else float("inf"))
        if spec.name in cas:
            e_ca = max(e_ca, rel_error(casadi_call(cas[spec.name], [q, v, p]), want))
    errs, tols = {"c vs mpmath": e_c}, {"c vs mpmath": TOL}
    if spec.name in cas:
        errs["casadi vs mpmath"], tols["casadi vs mpmath"] = e_ca, TOL
    backends = ["mpmath-lu", "c", *(["casadi"] if spec.name in cas else [])]
    return Agreement(model.name, spec.name, backends, n_states, errs, tols)


def _mp_matrix(entries: list[Any], n: int) -> Any:
    m = mpmath.matrix(n, n)
    for i in range(n):
        for j in range(n):
            m[i, j] = entries[i * n + j]
    return m


def _error(status: int, guard: int | None, got: np.ndarray, want: np.ndarray, want_guard: int) -> float | None:
    """The relative error of one C result against the reference; None (not compared) for a flight the
    C ends GRAZING or SIMULTANEOUS, infinite for another status or another guard."""
    if status in (GRAZING, SIMULTANEOUS):
        return None
    if status != OK or guard != want_guard:
        return float("inf")
    return rel_error(got, want)


class _Worst:
    """The largest error per backend pair, and the states compared."""

    def __init__(self, keys: list[str]) -> None:
        self.errors = dict.fromkeys(keys, 0.0)
        self.states = 0

    def add(self, errors: dict[str, float | None]) -> None:
        """One state's errors; a state with any None is not compared."""
        if any(e is None for e in errors.values()):
            return
        for k, e in errors.items():
            assert e is not None
            self.errors[k] = max(self.errors[k], e)
        self.states += 1

    def row(self, model: ImpactModel, name: str, backends: list[str], limits: dict[str, float]) -> Agreement:
        return Agreement(
            model.name, name, backends, self.states, dict(self.errors), {k: limits[k] for k in self.errors}
        )


SCIPY = "scipy-dop853-events"
SCIPY_RESET = "scipy-dop853-events+python-reset"
SCIPY_FLOW = "scipy-dop853"
FD = "finite-differences"


def capped(backends: list[str]) -> bool:
    """Whether a row (by its backends) compares with SciPy's flights, and so has at most
    NUMERICAL_STATES (JACOBIAN_STATES, or verify.agreement_contact.CONTACT_STATES for a contact to
    lift-off) states whatever n_states is."""
    from verify.agreement_contact import SCIPY as SCIPY_CONTACT

    return any(b in (SCIPY, SCIPY_RESET, SCIPY_FLOW, SCIPY_CONTACT) for b in backends)


def check_rk_flight(
    model: ImpactModel,
    spec: FunctionSpec,
    lib: CLibrary,
    cas: dict[str, ca.Function],
    n_states: int,
    p: np.ndarray,
    seed: int,
    progress: Callable[[str], None] | None = None,
) -> list[Agreement]:
    """The rows of a numerical flight ``NAME_flight`` and, where they are emitted, of the impact map
    (value, Jacobians, batches, sequence) and CasADi's ``NAME_flow`` (see the module docstring)."""

    def say(what: str) -> None:
        if progress is not None:
            progress(f"verify {model.name}: {what} (against SciPy)")

    rng = np.random.default_rng(seed + 1)
    ref = ScipyReference(model, p)
    n = len(model.coordinates)
    say("post-impact starts")
    starts = post_impact_starts(model, ref, min(n_states, NUMERICAL_STATES), seed, rng)
    say(spec.name)
    flight = _Worst([f"c vs {SCIPY}"])
    for s in starts:
        clock = [s.z[2 * n :]] if ref.timed else []  # the start time t0 of a model in t
        c = lib.call(spec.name, s.z[:n], s.z[n : 2 * n], s.u, *clock, p)
        t, zh, k = s.hit
        want = np.concatenate([[t], zh[: 2 * n]])
        flight.add({f"c vs {SCIPY}": _error(c.status, c.guard, flat_outputs(c.outputs), want, k)})
    rows = [flight.row(model, spec.name, ["c", SCIPY], {f"c vs {SCIPY}": TOL_SCIPY})]
    if lib.functions[spec.name].get("impact_map"):
        rows += _impact_rows(model, ImpactMap(lib), ref, starts, min(n_states, JACOBIAN_STATES), p, say)
    flow = f"{model.name}_flow"
    if flow in cas:
        say(flow)
        key = f"casadi vs {SCIPY_FLOW}"
        worst = _Worst([key])
        reads_t = flow_reads_time(model)
        for s in starts:
            t = float(rng.uniform(0.2, 0.9)) * s.hit[0]
            z0, t0 = s.z[: 2 * n], s.z[2 * n :]
            args = (t, z0, s.u, t0, p) if reads_t else (t, z0, s.u, p)
            got = np.array(cas[flow](*args), dtype=float).ravel()
            worst.add({key: rel_error(got, ref.flow(s.z, s.u, t)[: 2 * n])})
        rows.append(worst.row(model, flow, ["casadi-cvodes", SCIPY_FLOW], {key: TOL_CVODES}))
    return rows


def _impact_rows(
    model: ImpactModel,
    im: ImpactMap,
    ref: ScipyReference,
    starts: list[Start],
    n_jac: int,
    p: np.ndarray,
    say: Callable[[str], None],
) -> list[Agreement]:
    name = model.name
    rows = []
    # The value map and its batch, from the post-impact starts.
    say(f"{name}_impact")
    pairs = [(s, imp) for s in starts if (imp := ref.reset(s.hit, s.u, s.ud)) is not None]
    k_any, k_target, k_batch = (
        "c (target -1) vs scipy+reset",
        "c (target = guard reached) vs scipy+reset",
        "c vs scipy+reset",
    )
    value = _Worst([k_any, k_target])
    for s, (zn, t, k) in pairs:
        want = np.concatenate([zn, [t]])
        a = im(s.z, s.u, s.ud, p)
        b = im(s.z, s.u, s.ud, p, target=k)
        value.add(
            {
                k_any: _error(a.status, a.guard, _value(a), want, k),
                k_target: _error(b.status, b.guard, _value(b), want, k),
            }
        )
    rows.append(value.row(model, f"{name}_impact", ["c", SCIPY_RESET], {k_any: TOL_SCIPY, k_target: TOL_SCIPY}))
    batch = _Worst([k_batch])
    if pairs:
        results = im.batch(
            np.array([s.z for s, _ in pairs]), np.array([s.u for s, _ in pairs]), np.array([s.ud for s, _ in pairs]), p
        )
        for (_, (zn, t, k)), r in zip(pairs, results, strict=True):
            batch.add({k_batch: _error(r.status, r.guard, _value(r), np.concatenate([zn, [t]]), k)})
    rows.append(batch.row(model, f"{name}_impact_batch", ["c", SCIPY_RESET], {k_batch: TOL_SCIPY}))

    # The Jacobians, their batch and the sequence, from in-flight starts.
    say(f"{name}_impact_jac, _jac_batch and _sequence (central differences)")
    k_fd_ref, k_fd_c = "c vs central differences of scipy+reset", "c vs central differences of c"
    limits = {k_batch: TOL_SCIPY, k_fd_ref: TOL_FD, k_fd_c: TOL_FD}
    jac = _Worst([k_batch, k_fd_ref, k_fd_c])
    jac_batch = _Worst([k_batch, k_fd_ref])
    seq = _Worst(["c vs chained scipy+reset", k_fd_c])
    c_map = _c_impact(im, p)
    inflight: list[tuple[np.ndarray, Start, Impact, np.ndarray, np.ndarray]] = []
    for s in starts:
        if len(inflight) >= n_jac:
            break
        z = ref.flow(s.z, s.u, 0.25 * s.hit[0])
        if any(ref.h(k, z, s.u) > -GUARD_MARGIN for k in range(len(model.guards))):
            continue
        first = ref.impact(z, s.u, s.ud)
        if first is None or first[2] != s.hit[2]:
            continue
        fd = _impact_derivatives(ref.impact, z, s.u, s.ud, first[2])
        if fd is None or not fd.converged:
            continue  # a neighbour reaches another guard, or the map is too curved here for differences
        want = np.concatenate([first[0], [first[1]]])
        r = im(z, s.u, s.ud, p, jacobian=True)
        e_value = _error(r.status, r.guard, _value(r), want, first[2])
        if e_value is None:
            continue  # GRAZING or SIMULTANEOUS in C
        fd_c = _impact_derivatives(c_map, z, s.u, s.ud, first[2]) if r.status == OK else None
        ok = r.status == OK and r.guard == first[2]
        jac.add(
            {
                k_batch: e_value,
                k_fd_ref: rel_error(_jac(r), fd.value) if ok else float("inf"),
                k_fd_c: rel_error(_jac(r), fd_c.value) if ok and fd_c is not None else float("inf"),
            }
        )
        inflight.append((z, s, first, want, fd.value))
        _sequence_state(ref, im, z, s, first, p, seq)
    if inflight:
        results = im.batch(
            np.array([z for z, *_ in inflight]),
            np.array([s.u for _, s, *_ in inflight]),
            np.array([s.ud for _, s, *_ in inflight]),
            p,
            jacobian=True,
        )
        for (_, _, first, want, fd_ref), r in zip(inflight, results, strict=True):
            e_value = _error(r.status, r.guard, _value(r), want, first[2])
            ok = r.status == OK and r.guard == first[2]
            jac_batch.add({k_batch: e_value, k_fd_ref: rel_error(_jac(r), fd_ref) if ok else float("inf")})
    if seq.states == 0:
        # Random starts of a walker fall before a second impact: the sequence is checked from in-flight
        # starts about the model's periodic orbit instead (ORBIT_GUESSES).
        say(f"{name}_impact_sequence from starts about the periodic orbit")
        for z in orbit_starts(model, ref, p, n_jac, np.random.default_rng(len(starts))):
            if seq.states >= n_jac:
                break
            s = Start(z, np.zeros(len(model.controls)), np.zeros(len(model.controls)), (0.0, z, -1))
            first = ref.impact(z, s.u, s.ud)
            if first is not None:
                _sequence_state(ref, im, z, s, first, p, seq)
    rows.append(jac.row(model, f"{name}_impact_jac", ["c", SCIPY_RESET, FD], limits))
    rows.append(jac_batch.row(model, f"{name}_impact_jac_batch", ["c", SCIPY_RESET, FD], limits))
    rows.append(
        seq.row(
            model,
            f"{name}_impact_sequence",
            ["c", SCIPY_RESET, FD],
            {"c vs chained scipy+reset": TOL_SCIPY, k_fd_c: TOL_FD},
        )
    )
    if not rows[-1].run:
        rows[-1].reason = (
            "no in-flight start reaches two well-conditioned impacts through the guards the reference reaches"
            + ("" if model.name in ORBIT_GUESSES else " (and the model has no periodic orbit in ORBIT_GUESSES)")
        )
    return rows


#: Newton guesses of a periodic orbit (the section state of the model's default uncontrolled Poincaré map
#: on its first guard) for models whose random post-impact starts seldom take two impacts (a walker falls):
#: the impact sequence is then checked from starts about the orbit.  The compass gait's (its gait on the
#: default 3 degree slope) is also the start of verify/walkers/walker_claims.py's orbits.
ORBIT_GUESSES: dict[str, tuple[float, ...]] = {"compass_gait": (0.22, -1.1, -0.38)}
#: The spread of the starts about the orbit (normal, per component of the in-flight state).
ORBIT_SPREAD = 1e-3


def orbit_starts(
    model: ImpactModel, ref: ScipyReference, p: np.ndarray, count: int, rng: np.random.Generator
) -> list[np.ndarray]:
    """``count`` in-flight states about the periodic orbit of ORBIT_GUESSES (none for another model): the
    orbit found by Newton on the model's Poincaré map (compiled where a compiler is at hand), its
    post-impact state (relabelled) flown for a quarter of its step, perturbed by ORBIT_SPREAD."""
    guess = ORBIT_GUESSES.get(model.name)
    if guess is None:
        return []
    from derive.orbits import find_periodic_orbit, poincare_step
    from derive.poincare import PoincareMap
    from impactgen.runtime.compiled import CompiledUnavailable, compiled_section

    section = poincare_step(model)
    try:
        section = compiled_section(model, section, list(p))
    except CompiledUnavailable:
        pass  # the Python map (slower, the same orbit)
    orbit = find_periodic_orbit(section.step, np.array(guess), 1, roundoff=section.roundoff)
    nu = len(model.controls)
    zero = np.zeros(nu)
    pm = PoincareMap(model, [model.guards[0].name])
    step = pm(orbit.points[0], zero, [(zero, zero)], p)
    if step.status != OK or not len(step.times):
        return []
    z0 = pm.lift(orbit.points[0], zero, p)
    if pm.section_relabeled:
        z0, _ = pm.relabel_start(z0, p)
    # (the start itself is on the guard, where a walker's new swing foot scuffs: flown, not searched from)
    mid = ref.flow(z0, zero, 0.25 * float(step.times[0]))
    return [mid + ORBIT_SPREAD * rng.normal(size=mid.size) for _ in range(count)]


def _sequence_state(
    ref: ScipyReference, im: ImpactMap, z: np.ndarray, s: Start, first: Impact, p: np.ndarray, seq: _Worst
) -> None:
    """Two impacts from z through the guards the reference reaches: z_final and the total time against
    the chained reference, J_z against central differences of the C sequence's value."""
    hit = ref.flight(first[0], s.u)
    if hit is None or not ref.well_conditioned(hit, s.u):
        return
    second = ref.reset(hit, s.u, s.ud)
    if second is None:
        return
    guards = [first[2], second[2]]
    u2, ud2 = np.tile(s.u, 2), np.tile(s.ud, 2)
    status, z_final, j_seq, t_total = im.sequence(z, guards, u2, ud2, p)
    want = np.concatenate([second[0], [first[1] + second[1]]])

    def value(x: np.ndarray) -> np.ndarray | None:
        st, zf, _, _ = im.sequence(x, guards, u2, ud2, p, jacobian=False)
        return zf if st == OK else None

    if status in (GRAZING, SIMULTANEOUS):
        return
    if status != OK or j_seq is None:
        seq.add({k: float("inf") for k in seq.errors})
        return
    fd = _central(value, z)
    if fd is not None and not fd.converged:
        return  # too curved here for differences (see FD_CURVATURE)
    seq.add(
        {
            "c vs chained scipy+reset": rel_error(np.concatenate([z_final, [t_total]]), want),
            "c vs central differences of c": float("inf") if fd is None else rel_error(j_seq.ravel(), fd.value.ravel()),
        }
    )

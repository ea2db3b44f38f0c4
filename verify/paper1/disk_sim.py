"""An independent simulator of paper 1's bouncing disk on a tilting, lifting table (NumPy/SciPy only).

Clark & Kassabova, "Orientation Control of the Bouncing Ball", §V and §V.A (Table 1,
Figs. 3-4).  Written by hand from the paper's physics; nothing from ``derive``,
``impactgen`` or ``generated`` is used, so it can re-simulate and check every
solution the generated C code reports.

Physics (§V)
------------
* Lagrangian L = m(ẋ² + ẏ²)/2 + I θ̇²/2 − m g y: the flights are ballistic,
  ẍ = 0, ÿ = −g, θ̈ = 0 (closed form here; :func:`simulate_ode` integrates them).
* Guard (§V, "the disk strikes the surface of the table when"):
  h(x, y; u, v) = x sin u − y cos u + R + v.  The disk is above the table when
  h < 0 and strikes it when h rises through 0.  With the table stationary at the
  impact (u̇ = v̇ = 0, §V), dh = sin u dx − cos u dy, so dh/dt = ẋ sin u − ẏ cos u.
* Rolling constraint η̃ = R dθ + cos u dx + sin u dy and the impact law (paper
  eqs. (9)-(10) written out in §V):
  m Δẋ = ε sin u + λ cos u,  m Δẏ = −ε cos u + λ sin u,  I Δθ̇ = λ R,
  E_L⁺ = E_L⁻ (u̇ = v̇ = 0),  0 = R θ̇⁺ + ẋ⁺ cos u + ẏ⁺ sin u.
  In the table frame — tangential velocity a = ẋ cos u + ẏ sin u, normal
  velocity b = −ẋ sin u + ẏ cos u (b < 0 approaching) — the first three read
  m Δa = λ, I Δθ̇ = λ R, m Δb = −ε.  The constraint R θ̇⁺ + a⁺ = 0 fixes
  λ = −m I (R θ̇ + a)/(I + m R²); energy fixes
  b⁺ = +sqrt(b² + (m a² + I θ̇² − m a⁺² − I θ̇⁺²)/m) (leaving the table).
  At u = 0 this is the paper's closed form p_x⁺ = R m (R p_x − p_θ)/(I + m R²),
  p_θ⁺ = I (p_θ − R p_x)/(I + m R²), p_y⁺ = sqrt(p_x² + p_y² + (m/I) p_θ²
  − m (R p_x − p_θ)²/(I + m R²)) (u̇ = v̇ = 0).  The (a, θ̇) update is the kinetic-
  metric projection onto the constraint, so b⁺² ≥ b² always; the b⁺² < 0 branch
  ("impact_infeasible") is kept for completeness.

The problem (§V.A, Table 1)
---------------------------
Start (x, y, θ) = (0, 1, 0) at rest (an apex).  Bounce k starts at the k-th apex
with the table at pose c_k = (u_k, v_k); the disk must be strictly above it, flies
to the first rising crossing of h(·; c_k) = 0, the rolling law applies, and it
flies to the next apex ẏ⁺/g later.  Two readings of the final state
(``final_state``): ``"apex"`` — the apex after the n-th impact, residual
r = (x_f, y_f − 1, θ_f − θ_target, T_f − T); ``"time_T"`` — the state at time T,
r = (x(T), y(T) − 1, θ(T) − θ_target, 0), accepted only if the last flight
τ = T − t_n ≥ 0.  Error (§V.A): ``"quartic"`` E = ⟨q, A q⟩ with q = r² (the
paper's literal formula), ``"quadratic"`` E = Σ A_i r_i²; A = diag(1, 1, 50, 5);
solved iff E < 1e-2.  θ is not wrapped (§V.A: θ = 0 is not identified with 2π).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.integrate import solve_ivp

FinalState = Literal["apex", "time_T"]
ErrorForm = Literal["quartic", "quadratic"]

#: The weights of the error, A = diag(1, 1, 50, 5) (§V.A).
A_WEIGHTS = np.array([1.0, 1.0, 50.0, 5.0])
#: Table 1's acceptance threshold: solved iff E < 1e-2.
TOLERANCE = 1e-2
#: The start (and target position) of §V.A: x0 = 0, y0 = 1, θ0 = 0, at rest.
START_Q = (0.0, 1.0, 0.0)
#: The solver's bounds on the table poses: |u_k| ≤ 1.5, −5 ≤ v_k ≤ 1.
U_BOUND = 1.5
V_LOWER = -5.0
V_UPPER = 1.0
#: §V.A allows at most 5 bounces.
MAX_BOUNCES = 5


@dataclass(frozen=True)
class DiskParams:
    """The disk's parameters (defaults of the project's model)."""

    m: float = 1.0
    R: float = 0.1
    I: float = 0.005  # noqa: E741 - the paper's symbol
    g: float = 9.81


DEFAULT_PARAMS = DiskParams()


class InfeasibleImpact(ValueError):
    """The rolling law has no energy-conserving solution (b⁺² < 0)."""


def guard(q: np.ndarray, u: float, v: float, params: DiskParams = DEFAULT_PARAMS) -> float:
    """h(x, y; u, v) = x sin u − y cos u + R + v (§V); h < 0 is above the table."""
    return float(q[0] * math.sin(u) - q[1] * math.cos(u) + params.R + v)


def _reset_scalar(xd: float, yd: float, thd: float, u: float, p: DiskParams) -> tuple[float, float, float] | None:
    """The rolling reset on floats; None if b⁺² < 0."""
    m, R, I = p.m, p.R, p.I  # noqa: E741
    c, s = math.cos(u), math.sin(u)
    a = xd * c + yd * s
    b = -xd * s + yd * c
    lam = -(R * thd + a) * m * I / (I + m * R * R)
    a_p = a + lam / m
    th_p = thd + lam * R / I
    b2 = b * b + (m * a * a + I * thd * thd - m * a_p * a_p - I * th_p * th_p) / m
    if b2 < 0.0:
        return None
    b_p = math.sqrt(b2)
    return a_p * c - b_p * s, a_p * s + b_p * c, th_p


def rolling_reset(q: np.ndarray, qd: np.ndarray, u: float, params: DiskParams = DEFAULT_PARAMS) -> np.ndarray:
    """Post-impact velocities (ẋ⁺, ẏ⁺, θ̇⁺) of the rolling impact law of §V (u̇ = v̇ = 0).

    ``q`` is not needed with a stationary table (the ε ∂h/∂t term vanishes) and is
    kept for the signature of a general reset.  Raises :class:`InfeasibleImpact` if
    b⁺² < 0.
    """
    del q
    out = _reset_scalar(float(qd[0]), float(qd[1]), float(qd[2]), float(u), params)
    if out is None:
        raise InfeasibleImpact("rolling impact: b+^2 < 0")
    return np.array(out)


def _first_rising_root(A: float, B: float, C: float) -> float | None:
    """Smallest t > 0 with A t² + B t + C = 0 and 2 A t + B > 0 (cancellation-free)."""
    roots: list[float] = []
    if A == 0.0:
        if B != 0.0:
            roots.append(-C / B)
    else:
        disc = B * B - 4.0 * A * C
        if disc < 0.0:
            return None
        qq = -0.5 * (B + math.copysign(math.sqrt(disc), B))
        if qq == 0.0:  # B = 0 and C = 0: a double root at 0
            return None
        roots.extend((qq / A, C / qq))
    good = [t for t in roots if t > 0.0 and 2.0 * A * t + B > 0.0]
    return min(good) if good else None


def first_contact_time(
    q: np.ndarray, qd: np.ndarray, u: float, v: float, params: DiskParams = DEFAULT_PARAMS
) -> float | None:
    """First t > 0 at which h(q(t); u, v) = 0 with h rising on the ballistic flight, or None.

    h(t) = h0 + (ẋ sin u − ẏ cos u) t + (g cos u / 2) t², a quadratic in t.
    """
    s, c = math.sin(u), math.cos(u)
    C = float(q[0]) * s - float(q[1]) * c + params.R + v
    B = float(qd[0]) * s - float(qd[1]) * c
    A = 0.5 * params.g * c
    return _first_rising_root(A, B, C)


def flight(
    q: np.ndarray, qd: np.ndarray, t: float, params: DiskParams = DEFAULT_PARAMS
) -> tuple[np.ndarray, np.ndarray]:
    """The closed-form ballistic flight: the state after time t (t < 0 extrapolates back)."""
    q1 = np.array([q[0] + qd[0] * t, q[1] + qd[1] * t - 0.5 * params.g * t * t, q[2] + qd[2] * t])
    qd1 = np.array([qd[0], qd[1] - params.g * t, qd[2]])
    return q1, qd1


def error(r: np.ndarray, form: ErrorForm) -> float:
    """E = Σ A_i r_i⁴ (``"quartic"``, the paper's ⟨q, A q⟩ with q = r²) or Σ A_i r_i² (``"quadratic"``)."""
    r = np.asarray(r, dtype=float)
    if form == "quartic":
        return float(np.sum(A_WEIGHTS * r**4))
    if form == "quadratic":
        return float(np.sum(A_WEIGHTS * r**2))
    raise ValueError(f"unknown error form {form!r}")


def starts(seed: int, n: int, count: int = 10) -> np.ndarray:
    """The ``count`` random initial guesses for n bounces, shape (count, 2n).

    ``numpy.random.default_rng(seed)``; for start j = 0..count−1, for k = 1..n:
    u_k ~ U(−π/2, π/2) then v_k ~ U[0, 1] (the paper's "[0, π]" tilt range read as
    an interval of width π whose upper sides face up; "[0, 1]" heights, §V.A).
    """
    if not 0 <= n <= MAX_BOUNCES:
        raise ValueError(f"n must be in 0..{MAX_BOUNCES}")
    rng = np.random.default_rng(seed)
    # One vectorised draw in the same order as the scalar loop (start, bounce, u then v): NumPy's
    # uniform is low + (high - low) * next_double, elementwise in C order.
    low = np.broadcast_to([-math.pi / 2, 0.0], (count, n, 2))
    high = np.broadcast_to([math.pi / 2, 1.0], (count, n, 2))
    return rng.uniform(low, high).reshape(count, 2 * n)


def bounds(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The solver's box for z = (u_1, v_1, …, u_n, v_n): |u_k| ≤ 1.5, −5 ≤ v_k ≤ 1."""
    lb = np.tile([-U_BOUND, V_LOWER], n)
    ub = np.tile([U_BOUND, V_UPPER], n)
    return lb, ub


@dataclass(frozen=True)
class Bounce:
    """One bounce k: the apex it starts from, the impact, and the flights' times (absolute)."""

    u: float
    v: float
    t_apex: float
    q_apex: np.ndarray
    t_impact: float
    q_impact: np.ndarray
    qd_minus: np.ndarray
    qd_plus: np.ndarray
    #: Time after the impact at which the ballistic path would cross this table again
    #: (2 b⁺ / (g cos u)); a diagnostic only: the problem switches tables at apexes.
    dt_recontact: float


@dataclass
class SimResult:
    """One run: residual, errors, bounce records and feasibility."""

    final_state: FinalState
    feasible: bool
    reason: str | None
    r: np.ndarray
    E_quartic: float
    E_quadratic: float
    bounces: list[Bounce] = field(default_factory=list)
    #: Time of the final state (the final apex, or T).
    T_f: float = math.nan
    q_f: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    qd_f: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    #: "time_T": the last flight's duration T − t_n (acceptance needs τ ≥ 0).
    tau_final: float | None = None

    @property
    def impact_times(self) -> np.ndarray:
        return np.array([b.t_impact for b in self.bounces])

    @property
    def accepted_physics(self) -> bool:
        """Feasible and, for "time_T", τ ≥ 0."""
        return self.feasible and (self.tau_final is None or self.tau_final >= 0.0)

    @property
    def recontact_before_next_apex(self) -> bool:
        """Some post-impact path crosses its own table again before the next apex (diagnostic)."""
        for k, b in enumerate(self.bounces):
            if k + 1 < len(self.bounces):
                t_next = self.bounces[k + 1].t_apex
            elif self.final_state == "apex":
                t_next = self.T_f
            else:
                continue
            if b.dt_recontact < t_next - b.t_impact:
                return True
        return False

    def E(self, form: ErrorForm) -> float:
        if form == "quartic":
            return self.E_quartic
        if form == "quadratic":
            return self.E_quadratic
        raise ValueError(f"unknown error form {form!r}")

    def solved(self, form: ErrorForm, tol: float = TOLERANCE) -> bool:
        """Accepted: feasible, τ ≥ 0 ("time_T") and E < tol."""
        return self.accepted_physics and self.E(form) < tol


State = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class _Engine:
    """How the flights are computed: to the table, to the apex, for a given time."""

    contact: Callable[[np.ndarray, np.ndarray, float, float, DiskParams], tuple[float, np.ndarray, np.ndarray] | None]
    apex: Callable[[np.ndarray, np.ndarray, DiskParams], tuple[float, np.ndarray, np.ndarray] | None]
    fly: Callable[[np.ndarray, np.ndarray, float, DiskParams], State]


def _cf_contact(
    q: np.ndarray, qd: np.ndarray, u: float, v: float, p: DiskParams
) -> tuple[float, np.ndarray, np.ndarray] | None:
    t = first_contact_time(q, qd, u, v, p)
    if t is None:
        return None
    q1, qd1 = flight(q, qd, t, p)
    return t, q1, qd1


def _cf_apex(q: np.ndarray, qd: np.ndarray, p: DiskParams) -> tuple[float, np.ndarray, np.ndarray] | None:
    if qd[1] <= 0.0:
        return None
    t = float(qd[1]) / p.g
    q1, qd1 = flight(q, qd, t, p)
    qd1[1] = 0.0
    return t, q1, qd1


_CLOSED_FORM = _Engine(_cf_contact, _cf_apex, flight)

#: ODE settings of the independent re-simulation.
ODE_METHOD = "DOP853"
ODE_RTOL = 1e-10
ODE_ATOL = 1e-12
#: The longest flight searched for an event (s).
ODE_T_MAX = 100.0


def _rhs(g: float) -> Callable[[float, np.ndarray], np.ndarray]:
    def f(t: float, s: np.ndarray) -> np.ndarray:
        return np.array([s[3], s[4], s[5], 0.0, -g, 0.0])

    return f


def _ode_event_flight(
    q: np.ndarray, qd: np.ndarray, p: DiskParams, event: Callable[[float, np.ndarray], float]
) -> tuple[float, np.ndarray, np.ndarray] | None:
    sol = solve_ivp(
        _rhs(p.g),
        (0.0, ODE_T_MAX),
        np.concatenate([q, qd]),
        method=ODE_METHOD,
        rtol=ODE_RTOL,
        atol=ODE_ATOL,
        events=event,
    )
    if len(sol.t_events[0]) == 0:
        return None
    t = float(sol.t_events[0][0])
    y = np.asarray(sol.y_events[0][0], dtype=float)
    return t, y[:3].copy(), y[3:].copy()


def _ode_contact(
    q: np.ndarray, qd: np.ndarray, u: float, v: float, p: DiskParams
) -> tuple[float, np.ndarray, np.ndarray] | None:
    su, cu = math.sin(u), math.cos(u)

    def h(t: float, s: np.ndarray) -> float:
        return float(s[0] * su - s[1] * cu + p.R + v)

    h.terminal = True  # type: ignore[attr-defined]
    h.direction = 1.0  # type: ignore[attr-defined]
    return _ode_event_flight(q, qd, p, h)


def _ode_apex(q: np.ndarray, qd: np.ndarray, p: DiskParams) -> tuple[float, np.ndarray, np.ndarray] | None:
    if qd[1] <= 0.0:
        return None

    def yd(t: float, s: np.ndarray) -> float:
        return float(s[4])

    yd.terminal = True  # type: ignore[attr-defined]
    yd.direction = -1.0  # type: ignore[attr-defined]
    return _ode_event_flight(q, qd, p, yd)


def _ode_fly(q: np.ndarray, qd: np.ndarray, t: float, p: DiskParams) -> State:
    if t == 0.0:
        return q.copy(), qd.copy()
    sol = solve_ivp(_rhs(p.g), (0.0, t), np.concatenate([q, qd]), method=ODE_METHOD, rtol=ODE_RTOL, atol=ODE_ATOL)
    y = sol.y[:, -1]
    return y[:3].copy(), y[3:].copy()


_ODE = _Engine(_ode_contact, _ode_apex, _ode_fly)


def _infeasible(final_state: FinalState, reason: str, bounces: list[Bounce]) -> SimResult:
    return SimResult(final_state, False, reason, np.full(4, np.nan), math.inf, math.inf, bounces)


def _run(
    controls: np.ndarray | list[float] | tuple[float, ...],
    theta_target: float,
    T: float,
    final_state: FinalState,
    params: DiskParams,
    engine: _Engine,
) -> SimResult:
    if final_state not in ("apex", "time_T"):
        raise ValueError(f"unknown final state {final_state!r}")
    z = np.asarray(controls, dtype=float).reshape(-1)
    if z.size % 2 or z.size > 2 * MAX_BOUNCES:
        raise ValueError("controls must be (u_1, v_1, ..., u_n, v_n) with n <= 5")
    n = z.size // 2
    q = np.array(START_Q)
    qd = np.zeros(3)
    t = 0.0
    bounces: list[Bounce] = []
    for k in range(n):
        u, v = float(z[2 * k]), float(z[2 * k + 1])
        if k > 0:
            ap = engine.apex(q, qd, params)
            if ap is None:
                return _infeasible(final_state, "no_apex", bounces)
            t += ap[0]
            q, qd = ap[1], ap[2]
        t_apex, q_apex = t, q.copy()
        if guard(q, u, v, params) >= 0.0:
            return _infeasible(final_state, "table_above_apex", bounces)
        hit = engine.contact(q, qd, u, v, params)
        if hit is None:
            return _infeasible(final_state, "no_contact", bounces)
        t += hit[0]
        q, qd_minus = hit[1], hit[2]
        try:
            qd = rolling_reset(q, qd_minus, u, params)
        except InfeasibleImpact:
            return _infeasible(final_state, "impact_infeasible", bounces)
        b_plus = -float(qd[0]) * math.sin(u) + float(qd[1]) * math.cos(u)
        cu = math.cos(u)
        dt_re = 2.0 * b_plus / (params.g * cu) if cu > 0.0 else math.inf
        bounces.append(Bounce(u, v, t_apex, q_apex, t, q.copy(), qd_minus.copy(), qd.copy(), dt_re))
    tau: float | None = None
    if final_state == "apex":
        if n > 0:
            ap = engine.apex(q, qd, params)
            if ap is None:
                return _infeasible(final_state, "no_apex", bounces)
            t += ap[0]
            q, qd = ap[1], ap[2]
        T_f = t
        r = np.array([q[0] - START_Q[0], q[1] - START_Q[1], q[2] - theta_target, T_f - T])
    else:
        tau = T - t
        q, qd = engine.fly(q, qd, tau, params)
        T_f = T
        r = np.array([q[0] - START_Q[0], q[1] - START_Q[1], q[2] - theta_target, 0.0])
    return SimResult(final_state, True, None, r, error(r, "quartic"), error(r, "quadratic"), bounces, T_f, q, qd, tau)


def simulate(
    controls: np.ndarray | list[float] | tuple[float, ...],
    theta_target: float,
    T: float,
    final_state: FinalState = "apex",
    params: DiskParams = DEFAULT_PARAMS,
) -> SimResult:
    """Run the §V.A problem for z = (u_1, v_1, …, u_n, v_n) with closed-form flights.

    Infeasible runs (``reason``): ``"table_above_apex"`` (h(apex; c_k) ≥ 0),
    ``"no_contact"`` (no rising crossing of h = 0), ``"impact_infeasible"``
    (b⁺² < 0), ``"no_apex"`` (ẏ⁺ ≤ 0 where an apex is needed); their r is NaN and
    E = inf.
    """
    return _run(controls, theta_target, T, final_state, params, _CLOSED_FORM)


def simulate_ode(
    controls: np.ndarray | list[float] | tuple[float, ...],
    theta_target: float,
    T: float,
    final_state: FinalState = "apex",
    params: DiskParams = DEFAULT_PARAMS,
) -> SimResult:
    """:func:`simulate` with the flights integrated by ``solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12).

    Impacts are located by a terminal event on h (direction +1), apexes by a
    terminal event on ẏ (direction −1, started only when ẏ > 0); the "time_T"
    flight is integrated over [0, τ] (backwards if τ < 0).  The independent
    re-simulation used to confirm reported solutions.
    """
    return _run(controls, theta_target, T, final_state, params, _ODE)


def residual(
    controls: np.ndarray | list[float] | tuple[float, ...],
    theta_target: float,
    T: float,
    final_state: FinalState = "apex",
    params: DiskParams = DEFAULT_PARAMS,
) -> np.ndarray | None:
    """The residual r of :func:`simulate` on plain floats (fast, no records); None if infeasible.

    For "time_T" τ < 0 is extrapolated smoothly (acceptance needs τ ≥ 0, see
    :meth:`SimResult.accepted_physics`).
    """
    g, R = params.g, params.R
    n = len(controls) // 2
    x, y, th = START_Q
    xd = yd = thd = 0.0
    t = 0.0
    for k in range(n):
        u = float(controls[2 * k])
        v = float(controls[2 * k + 1])
        if k > 0:
            if yd <= 0.0:
                return None
            dt = yd / g
            x += xd * dt
            y += 0.5 * yd * dt
            th += thd * dt
            yd = 0.0
            t += dt
        s, c = math.sin(u), math.cos(u)
        C = x * s - y * c + R + v
        if C >= 0.0:
            return None
        dt_hit = _first_rising_root(0.5 * g * c, xd * s - yd * c, C)
        if dt_hit is None:
            return None
        x += xd * dt_hit
        y += yd * dt_hit - 0.5 * g * dt_hit * dt_hit
        th += thd * dt_hit
        yd -= g * dt_hit
        t += dt_hit
        out = _reset_scalar(xd, yd, thd, u, params)
        if out is None:
            return None
        xd, yd, thd = out
    if final_state == "apex":
        if n > 0:
            if yd <= 0.0:
                return None
            dt = yd / g
            x += xd * dt
            y += 0.5 * yd * dt
            th += thd * dt
            t += dt
        return np.array([x - START_Q[0], y - START_Q[1], th - theta_target, t - T])
    tau = T - t
    return np.array([x + xd * tau, y + yd * tau - 0.5 * g * tau * tau - START_Q[1], th + thd * tau - theta_target, 0.0])

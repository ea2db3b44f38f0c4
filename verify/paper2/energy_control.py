"""The energy-preserving law (15): its closed loop on the map (14) and on the exact billiard.

The approximate model is iterated in NumPy over many initial conditions at once;
the exact billiard rotates the actuated (right) edge by the law's mu before each
impact on it (paper's mu counter-clockwise, so the model's mu_r = -mu) and flies
and reflects exactly (verify.paper2.wedge_sim).  Convergence: |x - x_bar| < 1e-6;
divergence: leaving the map's domain (4E - V_n^2 < 0 or V_n <= 0), a broken impact
sequence, or no convergence within the step budget.
"""

from __future__ import annotations

import numpy as np

from verify.paper2 import wedge_sim

TH = np.pi / 4
E_R = np.array([np.sin(TH), np.cos(TH)])
E_N = np.array([-np.cos(TH), np.sin(TH)])


def law(vn: np.ndarray, vr: np.ndarray, eps: float, vn_bar: float, vr_bar: float) -> np.ndarray:
    """Eq. (15): mu[k+2] = -eps sign(V_r_bar)((V_n - V_n_bar) - eps sign(V_n_bar)(V_r - V_r_bar))."""
    return -eps * np.sign(vr_bar) * ((vn - vn_bar) - eps * np.sign(vn_bar) * (vr - vr_bar))


def saturated(
    vn: np.ndarray, vr: np.ndarray, eps: float, vn_bar: float, vr_bar: float, mu_bar: float = np.inf
) -> np.ndarray:
    """Law (15) saturated at |mu| <= mu_bar (mu_bar = inf: the law itself, unchanged bit for bit)."""
    return np.clip(law(vn, vr, eps, vn_bar, vr_bar), -mu_bar, mu_bar)


def approximate(
    vn0: np.ndarray,
    vr0: np.ndarray,
    energy: float,
    eps: float,
    vr_bar: float,
    steps: int = 20000,
    *,
    mu_bar: float = np.inf,
) -> np.ndarray:
    """Iterate (14) with (15) (saturated at mu_bar, if given); returns True where the state
    converged to (sqrt(2E), V_r_bar)."""
    vn_bar = np.sqrt(2 * energy)
    vn, vr = vn0.astype(float).copy(), vr0.astype(float).copy()
    alive = np.ones(vn.shape, dtype=bool)
    done = np.zeros(vn.shape, dtype=bool)
    for _ in range(steps):
        disc = 4 * energy - vn**2
        alive &= (disc >= 0) & (vn > 0) & np.isfinite(vn) & np.isfinite(vr)
        mu = saturated(vn, vr, eps, vn_bar, vr_bar, mu_bar)
        w = vr - 2 * vn + 2 * np.sqrt(np.where(alive, disc, 0.0))
        c, s = np.cos(2 * mu), np.sin(2 * mu)
        vn, vr = np.where(alive, c * vn + s * w, vn), np.where(alive, -s * vn + c * w, vr)
        done |= alive & (np.abs(vn - vn_bar) + np.abs(vr - vr_bar) < 1e-6)
        if np.all(done | ~alive):
            break
    return done & alive


def exact(
    vn0: float, vr0: float, energy: float, eps: float, vr_bar: float, pairs: int = 4000, *, mu_bar: float = np.inf
) -> str:
    """The exact billiard from a post-impact state on the actuated (right) edge, with law (15)
    (saturated at mu_bar, if given): converges/diverges."""
    vn_bar = np.sqrt(2 * energy)
    g = 1.0
    big_r = (2 * energy - 0.5 * (vr0**2 + vn0**2)) / g  # eq. (1) at alpha = 1 with N = 0
    if big_r <= 0:
        return "diverges"
    p = big_r * np.cos(TH) * E_R
    v = vr0 * np.cos(TH) * E_R + vn0 * np.sin(TH) * E_N
    vn, vr = vn0, vr0
    for _ in range(pairs):
        mu = float(saturated(np.array(vn), np.array(vr), eps, vn_bar, vr_bar, mu_bar))
        left = wedge_sim.step(p, v, g=g, theta=TH, mu_r=-mu, mu_l=0.0, start="right")
        if left is None or left.edge != "left":
            return "diverges"
        right = wedge_sim.step(left.p, left.v_plus, g=g, theta=TH, mu_r=-mu, mu_l=0.0, start="left")
        if right is None or right.edge != "right" or right.p[1] <= 0:
            return "diverges"
        p, v = right.p, right.v_plus
        vr, vn = float(v @ E_R) / np.cos(TH), float(v @ E_N) / np.sin(TH)
        if not np.isfinite(vn) or vn <= 0:
            return "diverges"
        if abs(vn - vn_bar) + abs(vr - vr_bar) < 1e-6:
            return "converges"
    return "diverges"


def _frames() -> tuple[np.ndarray, np.ndarray]:
    """d(x_dot, y_dot)/d(V_n, V_r) and d(V_n, V_r)/d(x_dot, y_dot) in the fixed frame (paper 2's scaling)."""
    to_v = np.column_stack([np.sin(TH) * E_N, np.cos(TH) * E_R])
    return to_v, np.linalg.inv(to_v)


def exact_linearisation(energy: float, vn_bar: float, vr_bar: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B_prev, B_next) of the exact billiard's pair map in (V_n, V_r) at the orbit, mu = 0.

    The pair map: post-impact (V_n, V_r) on the actuated edge, which the previous law
    value mu_prev has rotated, fly to the left edge and back with the edge at mu_next.
    Built from derive's two-impact Poincaré map of ``wedge_billiard`` and its symbolic
    IFT Jacobians (jac_x, jac_u_prev, jac_controls); the section state is
    (y, x_dot, y_dot) with y = (E - |v|^2/2)/g on the energy level.
    """
    import derive
    from derive.poincare import PoincareMap

    pm = PoincareMap(derive.load_builtin("wedge_billiard"), ["left", "right"])
    g = float(pm.model.parameter_values[0])
    to_v, to_s = _frames()
    v = to_v @ np.array([vn_bar, vr_bar])
    z = np.array([(energy - 0.5 * v @ v) / g, *v])
    zero = np.zeros(2)
    res = pm(z, zero, [(zero, zero), (zero, zero)], jacobian=True)
    if res.x is None or res.jac_x is None or res.jac_u_prev is None or np.max(np.abs(res.x - z)) > 1e-10:
        raise RuntimeError(f"({vn_bar}, {vr_bar}) is not a fixed point of the uncontrolled pair map: {res.message}")
    d_in = np.vstack([-(v @ to_v) / g, to_v])  # d z / d(V_n, V_r)
    a = to_s @ res.jac_x[1:] @ d_in
    # mu_r = -mu (the paper's mu is counter-clockwise); both impacts of the pair see mu_next.
    b_prev = to_s @ -res.jac_u_prev[1:, :1]
    b_next = to_s @ -(res.jac_controls[0][1:, :1] + res.jac_controls[1][1:, :1])
    return a, b_prev, b_next


def pair_map(s: np.ndarray, energy: float) -> np.ndarray:
    """The same pair map by the exact simulator: s = (V_n, V_r, mu_prev, mu_next) -> (V_n, V_r)."""
    vn, vr, mu_prev, mu_next = s
    to_v, to_s = _frames()
    v = to_v @ np.array([vn, vr])
    edge = np.array([np.sin(TH - mu_prev), np.cos(TH - mu_prev)])  # the right edge at mu_r = -mu_prev
    p = (energy - 0.5 * v @ v) / edge[1] * edge  # g = 1
    left = wedge_sim.step(p, v, g=1.0, theta=TH, mu_r=-mu_next, mu_l=0.0, start="right")
    if left is None:
        raise RuntimeError("the pair map is undefined here (no left impact)")
    right = wedge_sim.step(left.p, left.v_plus, g=1.0, theta=TH, mu_r=-mu_next, mu_l=0.0, start="left")
    if right is None:
        raise RuntimeError("the pair map is undefined here (no right impact)")
    return to_s @ right.v_plus


def fd_linearisation(energy: float, vn_bar: float, vr_bar: float, h: float = 1e-6) -> np.ndarray:
    """Central differences of :func:`pair_map` at the orbit: columns d/d(V_n, V_r, mu_prev, mu_next)."""
    s0 = np.array([vn_bar, vr_bar, 0.0, 0.0])
    return np.column_stack([(pair_map(s0 + h * e, energy) - pair_map(s0 - h * e, energy)) / (2 * h) for e in np.eye(4)])

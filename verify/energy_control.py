"""The energy-preserving law (15): its closed loop on the map (14) and on the exact billiard.

The approximate model is iterated in NumPy over many initial conditions at once;
the exact billiard rotates the actuated (right) edge by the law's mu before each
impact on it (paper's mu counter-clockwise, so the model's mu_r = -mu) and flies
and reflects exactly (verify.wedge_sim).  Convergence: |x - x_bar| < 1e-6;
divergence: leaving the map's domain (4E - V_n^2 < 0 or V_n <= 0), a broken impact
sequence, or no convergence within the step budget.
"""

from __future__ import annotations

import numpy as np

from verify import wedge_sim

TH = np.pi / 4
E_R = np.array([np.sin(TH), np.cos(TH)])
E_N = np.array([-np.cos(TH), np.sin(TH)])


def law(vn: np.ndarray, vr: np.ndarray, eps: float, vn_bar: float, vr_bar: float) -> np.ndarray:
    """Eq. (15): mu[k+2] = -eps sign(V_r_bar)((V_n - V_n_bar) - eps sign(V_n_bar)(V_r - V_r_bar))."""
    return -eps * np.sign(vr_bar) * ((vn - vn_bar) - eps * np.sign(vn_bar) * (vr - vr_bar))


def approximate(
    vn0: np.ndarray, vr0: np.ndarray, energy: float, eps: float, vr_bar: float, steps: int = 20000
) -> np.ndarray:
    """Iterate (14) with (15); returns True where the state converged to (sqrt(2E), V_r_bar)."""
    vn_bar = np.sqrt(2 * energy)
    vn, vr = vn0.astype(float).copy(), vr0.astype(float).copy()
    alive = np.ones(vn.shape, dtype=bool)
    done = np.zeros(vn.shape, dtype=bool)
    for _ in range(steps):
        disc = 4 * energy - vn**2
        alive &= (disc >= 0) & (vn > 0) & np.isfinite(vn) & np.isfinite(vr)
        mu = law(vn, vr, eps, vn_bar, vr_bar)
        w = vr - 2 * vn + 2 * np.sqrt(np.where(alive, disc, 0.0))
        c, s = np.cos(2 * mu), np.sin(2 * mu)
        vn, vr = np.where(alive, c * vn + s * w, vn), np.where(alive, -s * vn + c * w, vr)
        done |= alive & (np.abs(vn - vn_bar) + np.abs(vr - vr_bar) < 1e-6)
        if np.all(done | ~alive):
            break
    return done & alive


def exact(vn0: float, vr0: float, energy: float, eps: float, vr_bar: float, pairs: int = 4000) -> str:
    """The exact billiard from a post-impact state on the actuated (right) edge: converges/diverges."""
    vn_bar = np.sqrt(2 * energy)
    g = 1.0
    big_r = (2 * energy - 0.5 * (vr0**2 + vn0**2)) / g  # eq. (1) at alpha = 1 with N = 0
    if big_r <= 0:
        return "diverges"
    p = big_r * np.cos(TH) * E_R
    v = vr0 * np.cos(TH) * E_R + vn0 * np.sin(TH) * E_N
    vn, vr = vn0, vr0
    for _ in range(pairs):
        mu = float(law(np.array(vn), np.array(vr), eps, vn_bar, vr_bar))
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

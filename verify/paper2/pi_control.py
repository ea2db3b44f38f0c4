"""The PI law (13) on the exact square billiard (moving edges, mu = 0), simulated.

Independent of the linearisation: the exact simulator (:mod:`verify.paper2.wedge_sim`)
flies the ball between the real edges and reflects it at the edge turning with
the law's mu_dot at every impact.  A run converges when the orbit's deviation
falls below 1e-8 and "diverges" when it grows past 1e3 times the initial
perturbation, the impacts stop alternating, or a guard is no longer reached.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from impactgen.analysis.sweep import perturbation_seeds
from verify.paper2 import wedge_sim

TH = np.pi / 4
E_R = {"right": np.array([np.sin(TH), np.cos(TH)]), "left": np.array([-np.sin(TH), np.cos(TH)])}
E_N = {"right": np.array([-np.cos(TH), np.sin(TH)]), "left": np.array([-np.cos(TH), -np.sin(TH)])}


@dataclass(frozen=True)
class Orbit:
    """A period-two orbit of the square billiard (g, V_bar = |V_n|, phi_bar)."""

    g: float = 1.0
    V_bar: float = 2.0
    phi_bar: float = 1.5

    @property
    def V_r(self) -> float:
        return self.V_bar - self.g * self.phi_bar  # eq. (10) on the orbit (V_r alternates sign)

    @property
    def R_bar(self) -> float:
        return (self.V_bar**2 - self.V_r**2) / (2 * self.g)


def start(orbit: Orbit, perturbation: float, seed: int) -> tuple[np.ndarray, np.ndarray, dict, np.ndarray]:
    """A perturbed post-impact state on the right edge: (p, v, hist, d), hist[edge] = (V_n, phi) at the
    last impact on each edge, d the perturbation of (V_r, V_n, phi)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=3) * perturbation
    vr, vn = orbit.V_r + d[0], orbit.V_bar + d[1]
    p = orbit.R_bar * np.cos(TH) * E_R["right"]
    v = vr * np.cos(TH) * E_R["right"] + vn * np.sin(TH) * E_N["right"]
    hist = {"right": (vn, orbit.phi_bar + d[2]), "left": (-orbit.V_bar, orbit.phi_bar)}
    return p, v, hist, d


def controlled_impact(
    p: np.ndarray, v: np.ndarray, edge: str, hist: dict, k_p: float, k_i: float, orbit: Orbit
) -> tuple[Any, str, float]:
    """The next impact under law (13): (wedge_sim hit or None, target edge, mu_dot used)."""
    g, vb, rb, phib = orbit.g, orbit.V_bar, orbit.R_bar, orbit.phi_bar
    target = "left" if edge == "right" else "right"
    vn_old, phi_old = hist[target]
    if target == "right":  # the edge of impact k+2: PI
        mud = -(k_p / rb) * (vn_old - vb) - (g * k_i / rb) * (phi_old - phib)
    else:  # the other edge: P only, about -V_bar
        mud = -(k_p / rb) * (vn_old + vb)
    hit = wedge_sim.step(
        p,
        v,
        g=g,
        theta=TH,
        mu_r=0.0,
        mu_l=0.0,
        mu_r_dot=-mud if target == "right" else 0.0,
        mu_l_dot=mud if target == "left" else 0.0,
        start=edge,
    )
    return hit, target, mud


def simulate(
    k_p: float, k_i: float, orbit: Orbit, perturbation: float = 1e-3, impacts: int = 600, seed: int = 0
) -> str:
    """Run the exact controlled billiard from a perturbed orbit: 'converges' or 'diverges'."""
    vb, phib = orbit.V_bar, orbit.phi_bar
    p, v, hist, d = start(orbit, perturbation, seed)
    edge = "right"
    size0 = float(np.linalg.norm(d))
    for _ in range(impacts):
        hit, target, _ = controlled_impact(p, v, edge, hist, k_p, k_i, orbit)
        if hit is None or hit.edge != target or hit.p[1] <= 0:
            return "diverges"
        if float(hit.v_plus @ wedge_sim.normals(TH, 0.0, 0.0)[target]) >= 0:
            return "diverges"
        vn_new = float(hit.v_plus @ E_N[target]) / np.sin(TH)
        hist[target] = (vn_new, hit.t)
        p, v, edge = hit.p, hit.v_plus, target
        dev = abs(hist["right"][0] - vb) + abs(hist["left"][0] + vb) + abs(hist["right"][1] - phib)
        if not np.isfinite(dev) or dev > 1e3 * max(size0, 1e-12):
            return "diverges"
        if dev < 1e-8:
            return "converges"
    return "converges" if dev < 1e-2 * size0 else "diverges"


BASIN_SIZES = (0.05, 0.1, 0.2, 0.4, 0.8)
BASIN_GAINS = ((0.5, 0.1), (0.3, 0.05), (0.8, 0.3), (0.5, 0.2), (0.2, 0.3))


def basin(
    k_p: float, k_i: float, orbit: Orbit, sizes: tuple[float, ...] = BASIN_SIZES, seeds: int = 40
) -> dict[float, float]:
    """Fraction of random perturbations (normal, scale ``size`` in (V_r, V_n, phi)) the exact billiard recovers from."""
    return {
        size: sum(simulate(k_p, k_i, orbit, size, seed=s) == "converges" for s in range(seeds)) / seeds
        for size in sizes
    }


def in_derived_region(k_p: float, k_i: float) -> bool:
    """The stability region impactgen derives for law (13): 0 < k_I < k_P/2, k_P < 1."""
    return 0 < k_i < k_p / 2 and k_p < 1


def in_paper_region(k_p: float, k_i: float) -> bool:
    """The region paper 2 states: 0 < k_P < 1 and 0 < k_I < (1 - k_P)/2."""
    return 0 < k_p < 1 and 0 < k_i < (1 - k_p) / 2


def basin_task(point: dict[str, Any], seed: int) -> dict[str, Any]:
    """A sweep task (:mod:`impactgen.analysis.sweep`) of the PI basin/gain scan: the exact billiard under law (13)
    at ``point["k_p"], point["k_i"]`` from ``point["perturbations"]`` random perturbations of scale
    ``point["size"]`` about :class:`Orbit` (``simulate(..., seed=s)`` for s in :func:`perturbation_seeds`).

    Returns k_p, k_i, size, perturbations, ``converged`` (how many converge), ``fraction`` and whether the
    gains lie in the derived and in the paper's region.
    """
    import warnings

    k_p, k_i, size = float(point["k_p"]), float(point["k_i"]), float(point["size"])
    count = int(point["perturbations"])
    orbit = Orbit()
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        converged = sum(simulate(k_p, k_i, orbit, size, seed=s) == "converges" for s in perturbation_seeds(seed, count))
    return {
        "k_p": k_p,
        "k_i": k_i,
        "size": size,
        "perturbations": count,
        "converged": int(converged),
        "fraction": converged / count,
        "inside_derived_region": in_derived_region(k_p, k_i),
        "inside_paper_region": in_paper_region(k_p, k_i),
    }

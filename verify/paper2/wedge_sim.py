"""An exact geometric simulator of the wedge billiard, independent of ``derive``.

A unit point mass in gravity (0, -g) between two edges through O.  The edges
make the angle theta with the direction of gravity and are rotated by the
deviations mu_r, mu_l, both of which open the wedge (the model's convention).
Between impacts the path is the parabola p(t) = p + v t + a t^2 / 2; its first
intersection with each edge line is the smaller positive root of
n . p(t) = 0, computed with the cancellation-free quadratic formula.  At the
hit the velocity is reflected relative to the moving edge: the edge turns about
O with angular velocity omega (counter-clockwise positive; omega = -mu_r_dot on
the right edge, +mu_l_dot on the left), the contact point moves with
w = omega x p, and v+ = v- - 2 ((v- - w) . n) n.

Only NumPy is used: no model, no SymPy, no reset law from the library.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Hit:
    """One flight and impact: which edge, when, and the states around the impact."""

    edge: str
    t: float
    p: np.ndarray
    v_minus: np.ndarray
    v_plus: np.ndarray


def normals(theta: float, mu_r: float, mu_l: float) -> dict[str, np.ndarray]:
    """Outward unit normals of the two edges."""
    return {
        "right": np.array([np.cos(theta + mu_r), -np.sin(theta + mu_r)]),
        "left": np.array([-np.cos(theta + mu_l), -np.sin(theta + mu_l)]),
    }


def _first_root(c0: float, c1: float, c2: float, on_line: bool) -> float | None:
    """Smallest t > 0 with c0 + c1 t + c2 t^2 = 0 crossing upward (c0 <= 0)."""
    if on_line:
        c0 = 0.0
        return -c1 / c2 if c1 < 0 < c2 else None
    disc = c1 * c1 - 4 * c0 * c2
    if disc < 0:
        return None
    sq = np.sqrt(disc)
    q = -0.5 * (c1 + np.copysign(sq, c1))
    roots = [r for r in ([q / c2] if c2 != 0 else []) + ([c0 / q] if q != 0 else []) if r > 0]
    # The upward crossing is where the derivative c1 + 2 c2 t is positive.
    roots = [r for r in roots if c1 + 2 * c2 * r > 0]
    return min(roots) if roots else None


def fly(
    p: np.ndarray,
    v: np.ndarray,
    *,
    g: float,
    theta: float,
    mu_r: float,
    mu_l: float,
    start: str | None,
) -> tuple[str, float, np.ndarray, np.ndarray] | None:
    """The first edge reached from (p, v), or None."""
    acc = np.array([0.0, -g])
    best = None
    for edge, n in normals(theta, mu_r, mu_l).items():
        t = _first_root(float(n @ p), float(n @ v), float(0.5 * n @ acc), on_line=(edge == start))
        if t is not None and (best is None or t < best[1]):
            best = (edge, t)
    if best is None:
        return None
    edge, t = best
    return edge, t, p + v * t + 0.5 * acc * t * t, v + acc * t


def reflect(p: np.ndarray, v: np.ndarray, n: np.ndarray, omega: float) -> np.ndarray:
    """Reflection relative to an edge turning about O at angular velocity omega."""
    w = omega * np.array([-p[1], p[0]])
    return v - 2.0 * float((v - w) @ n) * n


def step(
    p: np.ndarray,
    v: np.ndarray,
    *,
    g: float,
    theta: float,
    mu_r: float,
    mu_l: float,
    mu_r_dot: float = 0.0,
    mu_l_dot: float = 0.0,
    start: str | None = None,
) -> Hit | None:
    """Fly to the first edge and reflect there."""
    hit = fly(p, v, g=g, theta=theta, mu_r=mu_r, mu_l=mu_l, start=start)
    if hit is None:
        return None
    edge, t, ph, vm = hit
    n = normals(theta, mu_r, mu_l)[edge]
    omega = -mu_r_dot if edge == "right" else mu_l_dot
    return Hit(edge, t, ph, vm, reflect(ph, vm, n, omega))

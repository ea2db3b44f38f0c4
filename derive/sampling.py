"""Numerical sampling used by model validation.

Validation facts that SymPy cannot decide cheaply are checked numerically at
seeded sample points with the default parameter values:

* M(q) positive definite at sampled configurations (Cholesky);
* zero is a regular value of h: points of the zero set are found by the
  Newton projection q <- q - h(q) grad h / |grad h|^2 from random starts, and
  |dh| there is compared with its typical size;
* independence of dh and the constraint forms at those zero-set points
  (singular values of the stacked rows);
* invariance of L and h under a declared symmetry (warnings only).

Sampling is deterministic: every generator is seeded from :data:`SEED`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np
import sympy as sp

SEED = 20261213
#: Sampled configurations per check.
N_SAMPLES = 24
#: Relative tolerance for rank and "vanishes" decisions.
RANK_TOL = 1e-9
#: |dh| on the zero set below this fraction of its typical size means "not regular".
REGULAR_TOL = 1e-6


def numeric(args: Sequence[sp.Symbol], expr: sp.Expr | sp.MatrixBase) -> Callable[..., np.ndarray]:
    """Compile ``expr`` to a NumPy function of ``args`` (floats in, array out).

    The expression comes from the whitelist parser or the Python API, never
    from a string, so lambdify's code generation sees only SymPy objects.
    """
    f = sp.lambdify(list(args), expr, modules="numpy", dummify=True, cse=True)

    def call(*vals: float) -> np.ndarray:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.asarray(f(*vals), dtype=float)

    return call


def rng(tag: str) -> np.random.Generator:
    """A generator seeded from :data:`SEED` and a tag, so each check is reproducible."""
    return np.random.default_rng([SEED, *tag.encode()])


def sample_configurations(
    n: int, count: int, gen: np.random.Generator, bounds: np.ndarray | None = None, scale: float = 1.5
) -> np.ndarray:
    """``count`` configurations: the box centre, then uniform in the box.

    Args:
        bounds: (n x 2) lower and upper bounds per coordinate (default [-scale, scale]).
    """
    box = np.array([[-scale, scale]] * n) if bounds is None else np.asarray(bounds, dtype=float)
    pts = gen.uniform(box[:, 0], box[:, 1], size=(count, n))
    pts[0] = box.mean(axis=1)
    return pts


def min_eigenvalue(mat: np.ndarray) -> float:
    """Smallest eigenvalue of a symmetric matrix (NaN if it is not finite)."""
    if not np.all(np.isfinite(mat)):
        return float("nan")
    return float(np.linalg.eigvalsh(0.5 * (mat + mat.T))[0])


def project_to_zero_set(
    h: Callable[[np.ndarray], float],
    grad: Callable[[np.ndarray], np.ndarray],
    start: np.ndarray,
    *,
    max_iter: int = 200,
) -> np.ndarray | None:
    """Newton projection of ``start`` onto {h = 0}; None if it does not converge."""
    q = start.astype(float).copy()
    for _ in range(max_iter):
        val = h(q)
        if not np.isfinite(val):
            return None
        g = grad(q)
        g2 = float(g @ g)
        if abs(val) <= 1e-15 * (1.0 + float(np.abs(q).max(initial=0.0))):
            return q
        if not np.isfinite(g2) or g2 == 0.0:
            return None
        step = val / g2 * g
        if not np.all(np.isfinite(step)) or float(np.abs(step).max()) > 1e6:
            return None
        q = q - step
    return q if abs(h(q)) <= 1e-12 else None


def rank_deficient(rows: np.ndarray) -> bool:
    """True when the rows are linearly dependent to relative tolerance :data:`RANK_TOL`."""
    if rows.shape[0] > rows.shape[1]:
        return True
    s = np.linalg.svd(rows, compute_uv=False)
    return bool(s[0] == 0.0 or s[-1] <= RANK_TOL * s[0])

"""Paper 2's Figs. 4 and 5 (verify/paper2/paper_figures.py; issue 17 §2) and the committed figures.

The tables are checked against independent recomputations: each approximate-map row against one
step of map (14) with law (15) written out here, the exact billiard's convergence against
verify.paper2.energy_control.exact (the claim paper2.fig4.simulation's run), and the trace against the
wedge (every sample inside it, every flight ending on an edge). The committed figures are the ones
drawn from the committed tables, byte for byte, and drawing twice gives the same bytes.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from tests.paths import ROOT
from verify.paper2 import energy_control as ec
from verify.paper2 import paper_figures as pf
from verify.reproduce import (
    PAPER1_FIG5,
    PAPER2_FIG3,
    PAPER2_FIG4,
    PAPER2_FIG5,
    compare_tables,
    figure_files,
    paper_tables,
)

REPRO = ROOT / "generated" / "reproductions"
FIGURES = ROOT / "generated" / "figures"


def _tables() -> tuple[np.ndarray, np.ndarray]:
    return (
        pf.read_table((REPRO / PAPER2_FIG4).read_bytes(), pf.FIG4_HEADER),
        pf.read_table((REPRO / PAPER2_FIG5).read_bytes(), pf.FIG5_HEADER),
    )


def test_committed_tables_match_a_recomputation() -> None:
    assert compare_tables(paper_tables(), REPRO) == []


def test_fig4_rows_follow_map_14_and_converge_on_both_models() -> None:
    fig4, _ = _tables()
    approx, exact = fig4[fig4[:, 1] == 0], fig4[fig4[:, 1] == 1]
    e, vn_bar, vr_bar, eps = pf.ENERGY, math.sqrt(2 * pf.ENERGY), pf.VR_BAR, pf.EPS
    assert tuple(approx[0, 2:]) == pf.START and tuple(exact[0, 2:]) == pf.START
    for (_, _, vn, vr), (_, _, vn1, vr1) in itertools.pairwise(approx):
        mu = -eps * math.copysign(1.0, vr_bar) * ((vn - vn_bar) - eps * math.copysign(1.0, vn_bar) * (vr - vr_bar))
        w = vr - 2 * vn + 2 * math.sqrt(4 * e - vn * vn)  # map (14): V_n, V_r after the pair, rotated by 2 mu
        assert math.isclose(vn1, math.cos(2 * mu) * vn + math.sin(2 * mu) * w, abs_tol=1e-12)
        assert math.isclose(vr1, -math.sin(2 * mu) * vn + math.cos(2 * mu) * w, abs_tol=1e-12)
    for rows in (approx, exact):
        assert abs(rows[-1, 2] - vn_bar) < 1e-3 and abs(rows[-1, 3] - vr_bar) < 1e-3
    assert ec.exact(pf.START[0], pf.START[1], e, eps, vr_bar) == "converges"
    # the two models agree to the small-angle approximation's order along the way
    assert float(np.max(np.abs(approx[:, 2:] - exact[:, 2:]))) < 0.1


def test_fig5_trace_stays_in_the_wedge() -> None:
    """Inside the wedge: above the fixed left edge y = -x, and above the right edge, which law (15)
    tilts by mu (|mu| < 0.02 rad along this run: y >= x tan(pi/4 - 0.02) there); each flight ends on
    an edge, every second one on the left edge exactly."""
    _, fig5 = _tables()
    x, y = fig5[:, 1], fig5[:, 2]
    assert np.all(y >= -x - 1e-9)
    assert np.all(y >= x * math.tan(math.pi / 4 - 0.02) - 1e-9)
    ends = fig5[pf.TRACE_SAMPLES - 1 :: pf.TRACE_SAMPLES]
    assert ends.shape[0] == 2 * pf.TRACE_PAIRS
    left = ends[0::2]  # the pairs start on the right edge: their first flight ends on the left one
    np.testing.assert_allclose(left[:, 2], -left[:, 1], atol=1e-9)
    right = ends[1::2]
    assert np.all(np.abs(right[:, 2] - right[:, 1]) < 0.02 * np.abs(right[:, 1]) + 1e-9)


def test_committed_figures_are_drawn_from_the_committed_tables() -> None:
    files = figure_files(REPRO)
    for name in (*pf.FILES, *pf.P1_FILES, *pf.FIG3_FILES):
        assert (FIGURES / name).read_bytes() == files[name], f"stale {name}: run 'make regen'"
    fig4, fig5 = _tables()
    assert pf.figures(fig4, fig5) == pf.figures(fig4, fig5)  # deterministic


def test_read_table_names_a_wrong_header() -> None:
    import pytest

    with pytest.raises(ValueError, match="header"):
        pf.read_table(b"a,b\n1,2\n", pf.FIG4_HEADER)


def test_paper1_fig5_table_is_the_run_from_rest_to_the_cycle() -> None:
    """The release at rest, the flights on the parabola's admissible side (the disk's centre at least R
    from the parabola, by a dense sampling of y = x^2), the last two flights the settled period-2
    cycle of the true geometry (verify/paper1/limit_cycle.py: x = +-0.541376 at the impacts), its spin ~0."""
    table = pf.read_table((REPRO / PAPER1_FIG5).read_bytes(), pf.P1_HEADER)
    first = table[table[:, 0] == 0]
    assert tuple(first[0, 1:3]) == pf.P1_START[:2] and first[0, 3] == 0.0
    kappa, radius = 1.0, 0.1  # disk_on_parabola's defaults
    s = np.linspace(-1.5, 1.5, 20001)
    for x, y in table[:, 1:3]:
        assert float(np.min(np.hypot(s - x, kappa * s * s - y))) >= radius - 1e-6, (x, y)
    cycle = table[table[:, 0] >= pf.P1_TRANSIENT]
    ends = [cycle[cycle[:, 0] == k][-1, 1] for k in np.unique(cycle[:, 0])]
    np.testing.assert_allclose(sorted(np.abs(ends)), [0.541376, 0.541376], atol=1e-6)
    assert float(np.max(np.abs(cycle[:, 3]))) < 1e-5


def test_paper2_fig3_orbits_are_periodic() -> None:
    """Each orbit's pair of flights returns to its start (the uncontrolled billiard, verify.paper2.wedge_sim
    independently of the table); both lie inside the wedge."""
    from verify.paper2 import wedge_sim

    table = pf.read_table((REPRO / PAPER2_FIG3).read_bytes(), pf.FIG3_HEADER)
    th, vn = ec.TH, math.sqrt(2 * pf.ENERGY)
    for j, (vr, _) in enumerate(pf.FIG3_ORBITS):
        rows = table[table[:, 0] == j]
        np.testing.assert_allclose(rows[0, 1:], rows[-1, 1:], atol=1e-12)  # back at the start
        assert np.all(rows[:, 2] >= np.abs(rows[:, 1]) - 1e-9)
        p = (2 * pf.ENERGY - 0.5 * (vr**2 + vn**2)) * math.cos(th) * ec.E_R
        v = vr * math.cos(th) * ec.E_R + vn * math.sin(th) * ec.E_N
        left = wedge_sim.step(p, v, g=1.0, theta=th, mu_r=0.0, mu_l=0.0, start="right")
        assert left is not None
        right = wedge_sim.step(left.p, left.v_plus, g=1.0, theta=th, mu_r=0.0, mu_l=0.0, start="left")
        assert right is not None
        np.testing.assert_allclose(right.p, p, atol=1e-12)
        np.testing.assert_allclose(right.v_plus, v, atol=1e-12)
        # the strikes mirror each other (x -> -x) on both orbits; V_r = 0 flies one arc there and
        # back (period one), V_r = -1.7 a high arc and a low one (period two)
        np.testing.assert_allclose(left.p, [-p[0], p[1]], atol=1e-12)
        half = rows.shape[0] // 2
        apexes = float(np.max(rows[:half, 2])), float(np.max(rows[half:, 2]))
        assert (abs(apexes[0] - apexes[1]) < 1e-9) == (vr == 0.0), apexes

"""Paper 1's Figs. 5 and 6 and paper 2's Figs. 4 and 5 reproduced from computed runs (issue 17 §2).

Paper 1 (Clark & Kassabova), Figs. 5 and 6: the disk on the parabola starts at rest and its
trajectory is eventually asymptotic to a periodic cycle (blue); Fig. 6 colours the same trajectory
by the angular velocity. Here: ``impactgen.analysis.simulate`` on ``disk_on_parabola`` (the true contact
geometry, issue 32) released at rest at (0.3, 1.0) (the claims' start, verify/paper1/limit_cycle.py),
:data:`P1_IMPACTS` impacts (the run settles within 1e-6 of its cycle after the number of bounces that
``paper1.fig5.stable_limit_cycle`` reports), the first :data:`P1_TRANSIENT` flights drawn and the last
two (the settled period-2 cycle) in blue. On this run the settled cycle does not spin
(theta_dot -> 0); ``paper1.fig6.spin_direction`` judges the figure's spin over its product search.

Paper 2 (Sepulchre & Gerard), "Simulation results": law (15) stabilises the orbit |V_n_bar| =
sqrt(11), V_r_bar = -1.7 from V_r[0] = -|V_n[0]| = -3.25 (energy E = 5.5, g = 1, the square wedge);
Fig. 4 shows V_n and V_r against the impact index on the approximate map (14) and on the exact
billiard, Fig. 5 the trace of the trajectory. The paper does not give eps; the claim
``paper2.fig4.simulation`` judges it at eps = 0.05 (inside the stabilising interval), and so do
these figures.

The runs are tables first (:func:`p1_fig5_rows`, :func:`fig4_rows`, :func:`fig5_rows`; committed as
``generated/reproductions/paper1_fig5.csv``, ``paper2_fig4.csv`` and ``paper2_fig5.csv``), and the
figures are drawn from the committed tables (:func:`p1_figures`, :func:`figures`), so that their
bytes do not depend on the last bits of a machine's libm or on the backend (C or Python) of the
run; ``impactgen regen --check`` recomputes the tables and compares them (to :data:`TABLE_TOL`, and
:data:`P1_TABLE_TOL` for the 2,700-impact run), and redraws the figures from the committed tables
byte for byte.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from verify.paper2 import energy_control as ec
from verify.paper2 import wedge_sim

ENERGY = 5.5
VR_BAR = -1.7
EPS = 0.05
START = (3.25, -3.25)  # (V_n[0], V_r[0]): V_r[0] = -|V_n[0]|, roughly a vertical drop
PAIRS = 120  # impact pairs (right, left) drawn
TRACE_PAIRS = 40  # pairs of the trajectory traced in Fig. 5
TRACE_SAMPLES = 24  # samples per flight in Fig. 5
#: Recomputed tables agree with the committed ones to this (absolute, on values of order 1-10).
TABLE_TOL = 1e-9
FIG4_HEADER = ("pair", "model", "V_n", "V_r")  # model 0: the approximate map (14), 1: the exact billiard
FIG5_HEADER = ("pair", "x", "y")
FILES = ("paper2_fig4.svg", "paper2_fig4.png", "paper2_fig5.svg", "paper2_fig5.png")
#: Paper 2 Fig. 3: the uncontrolled square wedge's period-one orbit (V_r = 0: perpendicular strikes,
#: the family (0, V_n, V_n) of the paper's B) and a period-two orbit (V_r != 0: the family
#: (V_r, V_n, V_n) of B^2; V_r = -1.7, the orbit law (15) stabilises), both at E = 5.5.
FIG3_ORBITS = ((0.0, "period one ($V_r = 0$)"), (-1.7, "period two ($V_r = -1.7$)"))
FIG3_HEADER = ("orbit", "x", "y")
FIG3_FILES = ("paper2_fig3.svg", "paper2_fig3.png")
P1_START = (0.3, 1.0, 0.0)
P1_IMPACTS = 2700
P1_TRANSIENT = 120  # flights drawn from the release
P1_SAMPLES = 12  # per transient flight (the cycle's two flights: 4 times as many)
P1_HEADER = ("flight", "x", "y", "theta_dot")
#: The paper 1 table is a run of 2,700 impacts; its recomputation (C or Python) agrees to this.
P1_TABLE_TOL = 1e-7
P1_FILES = ("paper1_fig5.svg", "paper1_fig5.png", "paper1_fig6.svg", "paper1_fig6.png")


def fig4_rows(pairs: int = PAIRS) -> list[list[float]]:
    """(pair, model, V_n, V_r) after each impact pair, from the start, on both models (law (15) at EPS)."""
    vn_bar = float(np.sqrt(2 * ENERGY))
    rows: list[list[float]] = []
    vn, vr = START
    for k in range(pairs + 1):
        rows.append([k, 0, vn, vr])
        mu = float(ec.law(np.array(vn), np.array(vr), EPS, vn_bar, VR_BAR))
        disc = 4 * ENERGY - vn * vn
        if disc < 0 or vn <= 0:
            break
        w = vr - 2 * vn + 2 * np.sqrt(disc)
        c, s = np.cos(2 * mu), np.sin(2 * mu)
        vn, vr = float(c * vn + s * w), float(-s * vn + c * w)
    for k, (vn_e, vr_e) in enumerate(_exact_states(pairs)):
        rows.append([k, 1, vn_e, vr_e])
    return rows


def _exact_run(pairs: int) -> tuple[list[tuple[float, float]], list[tuple[np.ndarray, np.ndarray, float]]]:
    """The exact billiard with law (15) (as verify.paper2.energy_control.exact): the (V_n, V_r) after each
    pair, and every flight (start, velocity, duration)."""
    vn_bar = float(np.sqrt(2 * ENERGY))
    th, g = ec.TH, 1.0
    vn, vr = START
    big_r = (2 * ENERGY - 0.5 * (vr**2 + vn**2)) / g
    p = big_r * np.cos(th) * ec.E_R
    v = vr * np.cos(th) * ec.E_R + vn * np.sin(th) * ec.E_N
    states, flights = [(vn, vr)], []
    for _ in range(pairs):
        mu = float(ec.law(np.array(vn), np.array(vr), EPS, vn_bar, VR_BAR))
        left = wedge_sim.step(p, v, g=g, theta=th, mu_r=-mu, mu_l=0.0, start="right")
        if left is None or left.edge != "left":
            break
        right = wedge_sim.step(left.p, left.v_plus, g=g, theta=th, mu_r=-mu, mu_l=0.0, start="left")
        if right is None or right.edge != "right":
            break
        flights += [(p, v, left.t), (left.p, left.v_plus, right.t)]
        p, v = right.p, right.v_plus
        vr, vn = float(v @ ec.E_R) / np.cos(th), float(v @ ec.E_N) / np.sin(th)
        states.append((vn, vr))
    return states, flights


def _exact_states(pairs: int) -> list[tuple[float, float]]:
    return _exact_run(pairs)[0]


def fig5_rows(pairs: int = TRACE_PAIRS, samples: int = TRACE_SAMPLES) -> list[list[float]]:
    """(pair, x, y) along the first ``pairs`` pairs of the exact trajectory, ``samples`` per flight."""
    _, flights = _exact_run(pairs)
    acc = np.array([0.0, -1.0])
    rows: list[list[float]] = []
    for j, (p, v, t) in enumerate(flights):
        for tau in np.linspace(0.0, t, samples):
            x = p + v * tau + 0.5 * acc * tau * tau
            rows.append([j // 2, float(x[0]), float(x[1])])
    return rows


def table_csv(header: Sequence[str], rows: Sequence[Sequence[float]]) -> bytes:
    lines = [",".join(header)] + [
        ",".join(repr(float(v)) if not float(v).is_integer() or abs(v) > 1e15 else str(int(v)) for v in r) for r in rows
    ]
    return ("\n".join(lines) + "\n").encode()


def read_table(data: bytes, header: Sequence[str]) -> np.ndarray:
    """A table written by :func:`table_csv` (ValueError if its header is not ``header``)."""
    text = data.decode()
    first, _, rest = text.partition("\n")
    if first.split(",") != list(header):
        raise ValueError(f"the table's header is {first!r}, expected {','.join(header)!r}")
    return np.loadtxt(io.StringIO(rest), delimiter=",", ndmin=2)


def figures(fig4: np.ndarray, fig5: np.ndarray) -> dict[str, bytes]:
    """Figs. 4 and 5 drawn from their tables (svg and png each)."""
    from impactgen.analysis.figures import figure_style, save_figure

    out: dict[str, bytes] = {}
    vn_bar = float(np.sqrt(2 * ENERGY))
    with figure_style():
        import matplotlib.pyplot as plt

        fig, (ax_n, ax_r) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 5.0))
        for model, style, label in ((0, "o", "approximate map (14)"), (1, "x", "exact billiard")):
            rows = fig4[fig4[:, 1] == model]
            ax_n.plot(rows[:, 0], rows[:, 2], style, ms=3, label=label)
            ax_r.plot(rows[:, 0], rows[:, 3], style, ms=3, label=label)
        ax_n.axhline(vn_bar, color="0.6", lw=0.8)
        ax_r.axhline(VR_BAR, color="0.6", lw=0.8)
        ax_n.set_ylabel("$V_n$")
        ax_r.set_ylabel("$V_r$")
        ax_r.set_xlabel("impact pair $n$")
        ax_n.legend(loc="best", fontsize="small")
        ax_n.set_title(f"Paper 2 Fig. 4: law (15), eps = {EPS}, from $V_r[0] = -|V_n[0]| = -3.25$")
        fig.tight_layout()
        out["paper2_fig4.svg"], out["paper2_fig4.png"] = save_figure(fig, "svg"), save_figure(fig, "png")
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(6.0, 5.0))
        th = ec.TH
        reach = float(np.max(np.abs(fig5[:, 1:]))) * 1.1
        ax.plot([0.0, reach * np.sin(th)], [0.0, reach * np.cos(th)], "k-", lw=1.5)
        ax.plot([0.0, -reach * np.sin(th)], [0.0, reach * np.cos(th)], "k-", lw=1.5)
        ax.plot(fig5[:, 1], fig5[:, 2], lw=0.6, color="#1f77b4")
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_title(f"Paper 2 Fig. 5: trace of the exact billiard ({int(fig5[-1, 0]) + 1} impact pairs)")
        fig.tight_layout()
        out["paper2_fig5.svg"], out["paper2_fig5.png"] = save_figure(fig, "svg"), save_figure(fig, "png")
        plt.close(fig)
    return out


def p1_fig5_rows() -> list[list[float]]:
    """(flight, x, y, theta_dot) along the first P1_TRANSIENT flights from the release and along the
    last two flights of a P1_IMPACTS-impact run (the settled cycle, flight indices kept)."""
    import derive
    from impactgen.analysis.simulate import simulate

    model = derive.load_builtin("disk_on_parabola")
    run = simulate(model, release=list(P1_START), impacts=P1_IMPACTS, t_max=1e5, samples_per_flight=4 * P1_SAMPLES)
    rows: list[list[float]] = []
    last = int(run.flight.max())
    for k in [*range(P1_TRANSIENT), last - 1, last]:
        sel = run.flight == k
        found = np.flatnonzero(sel)
        # (P1_SAMPLES of a transient flight's 4x samples, its hit state last)
        picked = [*found[::4][: P1_SAMPLES - 1].tolist(), int(found[-1])] if k < P1_TRANSIENT else found.tolist()
        for i in picked:
            rows.append([k, float(run.q[i, 0]), float(run.q[i, 1]), float(run.qd[i, 2])])
    return rows


def p1_figures(table: np.ndarray) -> dict[str, bytes]:
    """Paper 1 Figs. 5 and 6 drawn from the table of :func:`p1_fig5_rows` (svg and png each)."""
    import derive
    from impactgen.analysis.figures import figure_style, save_figure

    model = derive.load_builtin("disk_on_parabola")
    kappa = next(v for s, v in model.defaults.items() if s.name == "kappa")
    flights = table[:, 0]
    cycle = flights >= P1_TRANSIENT
    out: dict[str, bytes] = {}
    xs = np.linspace(-1.0, 1.0, 201)
    with figure_style():
        import matplotlib.pyplot as plt
        from matplotlib.collections import LineCollection
        from matplotlib.colors import TwoSlopeNorm

        for name, coloured in (("paper1_fig5", False), ("paper1_fig6", True)):
            fig, ax = plt.subplots(figsize=(6.4, 5.0))
            ax.plot(xs, kappa * xs * xs, "k-", lw=1.2, label="the parabola $y = \\kappa x^2$")
            segs, spins = [], []
            for k in range(P1_TRANSIENT):
                rows = table[flights == k]
                segs.append(rows[:, 1:3])
                spins.append(float(rows[0, 3]))
            if coloured:
                top = max(abs(min(spins)), abs(max(spins)), 1e-12)
                lc = LineCollection(segs, cmap="coolwarm", norm=TwoSlopeNorm(0.0, -top, top), lw=0.8)
                lc.set_array(np.array(spins))
                ax.add_collection(lc)
                fig.colorbar(lc, ax=ax, label="$\\dot\\theta$ (rad/s) after the impact")
                title = "Paper 1 Fig. 6: the same trajectory by angular velocity"
            else:
                ax.add_collection(LineCollection(segs, colors="0.6", lw=0.6, label=f"first {P1_TRANSIENT} flights"))
                title = "Paper 1 Fig. 5: from rest at (0.3, 1.0) to the period-2 cycle"
            cyc = table[cycle]
            for k in np.unique(cyc[:, 0]):
                rows = cyc[cyc[:, 0] == k]
                ax.plot(
                    rows[:, 1], rows[:, 2], color="#1f77b4", lw=2.0, label="settled cycle" if k == cyc[0, 0] else None
                )
            ax.set_xlim(-1.0, 1.0)
            ax.set_ylim(-0.05, 1.2)
            ax.set_xlabel("x")
            ax.set_ylabel("y")
            ax.set_title(title)
            ax.legend(loc="upper center", fontsize="small")
            fig.tight_layout()
            out[f"{name}.svg"], out[f"{name}.png"] = save_figure(fig, "svg"), save_figure(fig, "png")
            plt.close(fig)
    return out


def fig3_rows(samples: int = 60) -> list[list[float]]:
    """(orbit, x, y) along one pair of flights (right edge -> left edge -> right edge) of each
    orbit of :data:`FIG3_ORBITS`, uncontrolled (mu = 0); the pair returns to its start."""
    th = ec.TH
    acc = np.array([0.0, -1.0])
    rows: list[list[float]] = []
    vn = float(np.sqrt(2 * ENERGY))
    for j, (vr, _) in enumerate(FIG3_ORBITS):
        big_r = 2 * ENERGY - 0.5 * (vr**2 + vn**2)
        p = big_r * np.cos(th) * ec.E_R
        v = vr * np.cos(th) * ec.E_R + vn * np.sin(th) * ec.E_N
        start: str = "right"
        for _ in range(2):
            hit = wedge_sim.step(p, v, g=1.0, theta=th, mu_r=0.0, mu_l=0.0, start=start)
            assert hit is not None
            for tau in np.linspace(0.0, hit.t, samples):
                x = p + v * tau + 0.5 * acc * tau * tau
                rows.append([j, float(x[0]), float(x[1])])
            p, v, start = hit.p, hit.v_plus, hit.edge
    return rows


def fig3_figures(table: np.ndarray) -> dict[str, bytes]:
    """Paper 2 Fig. 3 drawn from the table of :func:`fig3_rows` (svg and png)."""
    from impactgen.analysis.figures import figure_style, save_figure

    th = ec.TH
    with figure_style():
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.0, 5.0))
        reach = float(np.max(np.abs(table[:, 1:]))) * 1.15
        for sign in (1.0, -1.0):
            ax.plot([0.0, sign * reach * np.sin(th)], [0.0, reach * np.cos(th)], "k-", lw=1.5)
        for j, (_, label) in enumerate(FIG3_ORBITS):
            rows = table[table[:, 0] == j]
            ax.plot(rows[:, 1], rows[:, 2], lw=1.5, label=label)
        ax.set_aspect("equal")
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.legend(loc="lower center", fontsize="small")
        ax.set_title("Paper 2 Fig. 3: periodic orbits of the square wedge ($E = 5.5$, $g = 1$)")
        fig.tight_layout()
        out = {"paper2_fig3.svg": save_figure(fig, "svg"), "paper2_fig3.png": save_figure(fig, "png")}
        plt.close(fig)
    return out

"""Paper 1's controllability map drawn as its Figs. 3 and 4 (Clark & Kassabova, §V.A).

Paper 1 (§V.A, Figs. 3 and 4, Table 1) shows the result of the controllability sweep as a polar
plot: "The radial coordinate indicated total time and the polar coordinate is the desired change
in angle", and "the color ... represents the minimum number of bounces found".  Fig. 4 is "A
modified version of Figure 3.  Only points where a solution was not found are shown."

:func:`controllability_figures` draws both from the rows of the sweep (``theta_f`` in radians,
``T`` in seconds, ``bounces`` = the least number of bounces found, −1 when none was found; the
rows of :class:`verify.paper1.controllability.PointResult`) and returns the bytes of
``paper1_fig3.svg``, ``paper1_fig3.png``, ``paper1_fig4.svg`` and ``paper1_fig4.png``:

* Fig. 3: angle θ_f, radius T (radial axis from 0 to max T, "T (s)"), one marker per grid point,
  one qualitative colour (tab10) per bounce count, failures in light grey ("no solution"), with
  the number of points of each class in the legend;
* Fig. 4: the same axes with only the failures (black), their count in the legend.

The marker area adapts to the number of points (the full 100 x 40 grid of Table 1 as well as a
coarse grid of ~160 points stay legible).

The output is deterministic (byte-identical across runs in the same environment): the figures are
:class:`matplotlib.figure.Figure` objects on an Agg canvas (pyplot's global state is not used), the
rcParams are matplotlib's defaults plus a fixed SVG hash salt and text kept as text
(``svg.fonttype = "none"``) inside an ``rc_context``, the figure size (6.4 x 6.4 in) and the PNG
resolution (100 dpi, 640 x 640 pixels) are fixed, and the metadata that would carry a date or a
version is replaced (SVG: ``Date`` removed, ``Creator`` = impactgen; PNG: ``Software`` =
impactgen).

matplotlib is the optional extra ``impactgen[plot]``; it is imported only when a figure is drawn.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from impactgen.analysis.figures import PNG_DPI, figure_style, import_matplotlib, save_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: The files :func:`controllability_figures` returns, in this order.
FILE_NAMES = ("paper1_fig3.svg", "paper1_fig3.png", "paper1_fig4.svg", "paper1_fig4.png")

FIGSIZE_IN = (6.4, 6.4)
#: PNG size in pixels (width, height).
PNG_SIZE = (round(FIGSIZE_IN[0] * PNG_DPI), round(FIGSIZE_IN[1] * PNG_DPI))

#: Bounce counts that have a colour (tab10 has ten); −1 is "no solution".
MAX_COLOURED_BOUNCES = 9
NO_SOLUTION = -1

TITLE_FIG3 = "Paper 1 Fig. 3: least number of bounces"
TITLE_FIG4 = "Paper 1 Fig. 4: no solution found"
LABEL_NO_SOLUTION = "no solution"
#: SVG ids of the scatter groups: ``points_<b>`` per bounce count, ``points_none`` for failures.
GID_PREFIX = "points_"
GID_NO_SOLUTION = GID_PREFIX + "none"

_FAIL_COLOUR_FIG3 = "#c8c8c8"  # light grey
_FAIL_COLOUR_FIG4 = "black"

_KEYS = ("theta_f", "T", "bounces")


@dataclass(frozen=True)
class _Point:
    theta_f: float
    T: float
    bounces: int


def _validate(rows: Sequence[Mapping[str, Any]]) -> list[_Point]:
    """The rows as points; ValueError naming the row index and key of the first bad value."""
    if isinstance(rows, Mapping | str | bytes):
        raise ValueError("rows must be a sequence of mappings, not a single mapping or string")
    points: list[_Point] = []
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping):
            raise ValueError(f"row {i}: expected a mapping with keys {', '.join(_KEYS)}, got {type(row).__name__}")
        for key in _KEYS:
            if key not in row:
                raise ValueError(f"row {i}: missing key {key!r}")
        values: dict[str, float] = {}
        for key in ("theta_f", "T"):
            raw = row[key]
            try:
                if isinstance(raw, bool):
                    raise TypeError
                value = float(raw)
            except (TypeError, ValueError):
                raise ValueError(f"row {i}: key {key!r} is not a number: {raw!r}") from None
            if not math.isfinite(value):
                raise ValueError(f"row {i}: key {key!r} is not finite: {raw!r}")
            values[key] = value
        if values["T"] <= 0.0:
            raise ValueError(f"row {i}: key 'T' must be > 0 (the radius), got {values['T']!r}")
        raw_b = row["bounces"]
        try:
            if isinstance(raw_b, bool):
                raise TypeError
            if isinstance(raw_b, float):
                if not math.isfinite(raw_b) or not raw_b.is_integer():
                    raise ValueError(f"row {i}: key 'bounces' is not a finite integer: {raw_b!r}")
                bounces = int(raw_b)
            else:
                bounces = operator.index(raw_b)
        except TypeError:
            raise ValueError(f"row {i}: key 'bounces' is not an integer: {raw_b!r}") from None
        if not NO_SOLUTION <= bounces <= MAX_COLOURED_BOUNCES:
            raise ValueError(
                f"row {i}: key 'bounces' must be {NO_SOLUTION} (no solution) or 0..{MAX_COLOURED_BOUNCES}, got {bounces}"
            )
        points.append(_Point(values["theta_f"], values["T"], bounces))
    if not points:
        raise ValueError("rows is empty: nothing to plot")
    return points


def marker_size(n_points: int) -> float:
    """Scatter marker area (points²) for n_points markers on the polar axes.

    About 40 % of the axes' disc area (~9e4 pt² at 6.4 x 6.4 in) per marker, clipped to [1.5, 60]:
    ~9 pt² (3 pt across) for the 4000 points of Table 1's grid, 60 pt² for a coarse grid of 160.
    """
    return min(60.0, max(1.5, 0.4 * 9.0e4 / max(n_points, 1)))


def _figures(rows: Sequence[Mapping[str, Any]], *, title_suffix: str = "") -> tuple[Figure, Figure]:
    """The Figure objects of Figs. 3 and 4, each on an Agg canvas (for tests and interactive use)."""
    points = _validate(rows)
    with figure_style():
        return _draw(points, title_suffix)


def _draw(points: list[_Point], title_suffix: str) -> tuple[Figure, Figure]:
    """Figs. 3 and 4 of validated points; call inside :func:`impactgen.analysis.figures.figure_style`."""
    mpl = import_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.projections.polar import PolarAxes

    size = marker_size(len(points))
    t_max = max(p.T for p in points)
    colours = mpl.colormaps["tab10"].colors
    legend_marker = 7.0

    def by_class(b: int) -> tuple[list[float], list[float]]:
        sel = [p for p in points if p.bounces == b]
        return [p.theta_f for p in sel], [p.T for p in sel]

    def new_axes(title: str) -> tuple[Figure, PolarAxes]:
        fig = Figure(figsize=FIGSIZE_IN, dpi=PNG_DPI)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0.1, 0.2, 0.8, 0.7), projection="polar")
        assert isinstance(ax, PolarAxes)
        ax.set_ylim(0.0, t_max)
        ax.set_xticks([k * math.pi / 4 for k in range(8)])
        ax.set_xticklabels(["0", "π/4", "π/2", "3π/4", "π", "5π/4", "3π/2", "7π/4"])
        ax.set_rlabel_position(67.5)
        ax.text(
            math.radians(67.5),
            t_max * 1.18,
            "T (s)",
            ha="center",
            va="center",
            fontsize="medium",
        )
        ax.set_title(title + title_suffix, pad=24)
        ax.grid(True, linewidth=0.5, alpha=0.6)
        return fig, ax

    def proxy(colour: Any, label: str) -> Line2D:
        return Line2D([], [], linestyle="none", marker="o", markersize=legend_marker, color=colour, label=label)

    # Fig. 3: failures first (under), then one colour per bounce count.
    fig3, ax3 = new_axes(TITLE_FIG3)
    handles3: list[Line2D] = []
    classes = sorted({p.bounces for p in points})
    th, tt = by_class(NO_SOLUTION)
    if th:
        ax3.scatter(
            th,
            tt,
            s=size,
            c=_FAIL_COLOUR_FIG3,
            marker="o",
            linewidths=0,
            clip_on=False,
            label=LABEL_NO_SOLUTION,
            gid=GID_NO_SOLUTION,
        )
    for b in classes:
        if b == NO_SOLUTION:
            continue
        th_b, tt_b = by_class(b)
        ax3.scatter(
            th_b,
            tt_b,
            s=size,
            color=colours[b],
            marker="o",
            linewidths=0,
            clip_on=False,
            label=str(b),
            gid=f"{GID_PREFIX}{b}",
        )
        handles3.append(proxy(colours[b], f"{b} (n={len(th_b)})"))
    if th:
        handles3.append(proxy(_FAIL_COLOUR_FIG3, f"{LABEL_NO_SOLUTION} (n={len(th)})"))
    fig3.legend(handles=handles3, title="bounces", loc="lower center", ncol=min(4, len(handles3)), frameon=False)

    # Fig. 4: only the failures.
    fig4, ax4 = new_axes(TITLE_FIG4)
    if th:
        ax4.scatter(
            th,
            tt,
            s=size,
            c=_FAIL_COLOUR_FIG4,
            marker="o",
            linewidths=0,
            clip_on=False,
            label=LABEL_NO_SOLUTION,
            gid=GID_NO_SOLUTION,
        )
    fig4.legend(
        handles=[proxy(_FAIL_COLOUR_FIG4, f"{LABEL_NO_SOLUTION} (n={len(th)} of {len(points)})")],
        loc="lower center",
        frameon=False,
    )
    return fig3, fig4


def controllability_figures(rows: Sequence[Mapping[str, Any]], *, title_suffix: str = "") -> dict[str, bytes]:
    """Paper 1 Figs. 3 and 4 (§V.A) from the controllability rows, as file name -> bytes.

    ``rows``: mappings with ``theta_f`` (rad), ``T`` (s, > 0) and ``bounces`` (−1 = no solution,
    else 0..9; the paper's are 0..5); extra keys are ignored.  ``title_suffix`` is appended to
    both titles.  Returns ``paper1_fig3.svg``, ``paper1_fig3.png``, ``paper1_fig4.svg``,
    ``paper1_fig4.png`` (PNG: 640 x 640 pixels).

    Raises ValueError for empty rows or a row with a missing key or a non-finite / invalid value
    (the message names the row index and the key), RuntimeError if matplotlib is not installed.
    """
    points = _validate(rows)
    with figure_style():
        fig3, fig4 = _draw(points, title_suffix)
        return {
            "paper1_fig3.svg": save_figure(fig3, "svg"),
            "paper1_fig3.png": save_figure(fig3, "png"),
            "paper1_fig4.svg": save_figure(fig4, "svg"),
            "paper1_fig4.png": save_figure(fig4, "png"),
        }

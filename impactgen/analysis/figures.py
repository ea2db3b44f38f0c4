"""The deterministic figure style every impactgen figure is drawn and saved in.

A figure is a :class:`matplotlib.figure.Figure` on an Agg canvas (pyplot's global state is not
used), built inside :func:`figure_style`: matplotlib's defaults (whatever the user's matplotlibrc
says), a fixed SVG hash salt and text kept as text (``svg.fonttype = "none"``).  :func:`save_figure`
writes SVG or PNG bytes whose metadata carries no date or version (SVG: ``Date`` removed,
``Creator`` = impactgen; PNG: ``Software`` = impactgen), so that the same figure gives the same
bytes and ``make check-generated`` can keep committed figures current.  Paper 1's Figs. 3 and 4,
paper 2's Figs. 3-5, the PI region and ``impactgen simulate --plot`` all use it.

matplotlib is the optional extra ``impactgen[plot]``; it is imported only when a figure is drawn.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["PNG_DPI", "PNG_METADATA", "SVG_METADATA", "figure_style", "import_matplotlib", "save_figure"]

#: PNG resolution of every saved figure.
PNG_DPI = 100

_RC: dict[str, Any] = {
    "svg.hashsalt": "impactgen",
    "svg.fonttype": "none",
    "path.simplify": True,
}
#: The metadata written into every SVG (no date) and PNG (no version).
SVG_METADATA: dict[str, Any] = {"Date": None, "Creator": "impactgen"}
PNG_METADATA: dict[str, Any] = {"Software": "impactgen"}


def import_matplotlib() -> Any:
    """matplotlib, or a RuntimeError naming the optional extra that installs it."""
    try:
        import matplotlib
    except ImportError as exc:
        raise RuntimeError("the figures need matplotlib, an optional dependency: pip install impactgen[plot]") from exc
    return matplotlib


@contextlib.contextmanager
def _style() -> Iterator[None]:
    mpl = import_matplotlib()
    import matplotlib.style

    with matplotlib.style.context("default"), mpl.rc_context(_RC):
        yield


def figure_style() -> contextlib.AbstractContextManager[None]:
    """The rc context figures are built and saved in (the previous rcParams are restored on exit)."""
    return _style()


def save_figure(fig: Figure, fmt: str) -> bytes:
    """``fig`` as ``"svg"`` or ``"png"`` bytes with fixed metadata (PNG at :data:`PNG_DPI`)."""
    buf = io.BytesIO()
    if fmt == "svg":
        fig.savefig(buf, format="svg", metadata=SVG_METADATA)
    else:
        fig.savefig(buf, format="png", dpi=PNG_DPI, metadata=PNG_METADATA)
    return buf.getvalue()

"""Paper 1 Figs. 3 and 4 (§V.A) as polar plots: verify.paper1.polar_figures.controllability_figures."""

from __future__ import annotations

import io
import math
import struct
import xml.etree.ElementTree as ET
import zlib
from collections import Counter
from typing import Any

import pytest

pytest.importorskip("matplotlib")

from verify.paper1.polar_figures import (
    FILE_NAMES,
    GID_NO_SOLUTION,
    GID_PREFIX,
    PNG_SIZE,
    TITLE_FIG3,
    TITLE_FIG4,
    _figures,
    controllability_figures,
    marker_size,
)

SVG_NS = "{http://www.w3.org/2000/svg}"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SUFFIX = " (synthetic)"


def synthetic_rows(n_theta: int = 20, n_t: int = 8) -> list[dict[str, Any]]:
    """A Table-1-like grid (θ_f in [0, 2π], T in [0.1, 1.5]) with every bounce count and failures."""
    rows: list[dict[str, Any]] = []
    for j in range(n_t):
        t = 0.1 + 1.4 * j / (n_t - 1)
        for i in range(n_theta):
            theta = 2 * math.pi * i / (n_theta - 1)
            bounces = -1 if (7 * i + 3 * j) % 11 == 0 else min(5, int(theta / (t + 0.3)))
            rows.append({"theta_f": theta, "T": t, "bounces": bounces})
    return rows


ROWS = synthetic_rows()
COUNTS = Counter(r["bounces"] for r in ROWS)
N_FAIL = COUNTS[-1]


@pytest.fixture(scope="module")
def files() -> dict[str, bytes]:
    return controllability_figures(ROWS, title_suffix=SUFFIX)


def test_the_grid_has_every_class() -> None:
    assert set(COUNTS) == {-1, 0, 1, 2, 3, 4, 5}
    assert 0 < N_FAIL < len(ROWS)


def test_four_files_byte_identical_across_runs(files: dict[str, bytes]) -> None:
    assert tuple(files) == FILE_NAMES
    assert all(files[name] for name in FILE_NAMES)
    again = controllability_figures(ROWS, title_suffix=SUFFIX)
    for name in FILE_NAMES:
        assert again[name] == files[name], name


def _svg_scatter_counts(svg: bytes) -> dict[str, int]:
    """Markers (<use> elements) per scatter group id (points_*) of a matplotlib SVG."""
    root = ET.fromstring(svg)
    counts: dict[str, int] = {}
    for g in root.iter(f"{SVG_NS}g"):
        gid = g.get("id", "")
        if gid.startswith(GID_PREFIX):
            counts[gid] = counts.get(gid, 0) + sum(1 for _ in g.iter(f"{SVG_NS}use"))
    return counts


def _svg_text(svg: bytes) -> str:
    root = ET.fromstring(svg)
    return "\n".join("".join(t.itertext()) for t in root.iter(f"{SVG_NS}text"))


def test_svgs_parse_and_carry_the_titles(files: dict[str, bytes]) -> None:
    text3 = _svg_text(files["paper1_fig3.svg"])
    text4 = _svg_text(files["paper1_fig4.svg"])
    assert TITLE_FIG3 + SUFFIX in text3
    assert TITLE_FIG4 + SUFFIX in text4
    assert "T (s)" in text3 and "T (s)" in text4
    assert "bounces" in text3
    assert f"no solution (n={N_FAIL})" in text3
    assert f"no solution (n={N_FAIL} of {len(ROWS)})" in text4
    for name in ("paper1_fig3.svg", "paper1_fig4.svg"):
        svg = files[name]
        assert b"impactgen" in svg  # Creator metadata
        assert b"<dc:date>" not in svg  # Date removed
        assert b"Matplotlib v" not in svg


def test_svg_markers_fig4_only_failures(files: dict[str, bytes]) -> None:
    fig3 = _svg_scatter_counts(files["paper1_fig3.svg"])
    fig4 = _svg_scatter_counts(files["paper1_fig4.svg"])
    assert fig3 == {GID_NO_SOLUTION: N_FAIL, **{f"{GID_PREFIX}{b}": COUNTS[b] for b in range(6)}}
    assert fig4 == {GID_NO_SOLUTION: N_FAIL}
    assert sum(fig4.values()) < sum(fig3.values())


def _png_chunks(png: bytes) -> list[tuple[bytes, bytes]]:
    assert png.startswith(PNG_SIGNATURE)
    pos, chunks = len(PNG_SIGNATURE), []
    while pos < len(png):
        (length,) = struct.unpack(">I", png[pos : pos + 4])
        kind = png[pos + 4 : pos + 8]
        data = png[pos + 8 : pos + 8 + length]
        (crc,) = struct.unpack(">I", png[pos + 8 + length : pos + 12 + length])
        assert zlib.crc32(kind + data) == crc
        chunks.append((kind, data))
        pos += 12 + length
    return chunks


@pytest.mark.parametrize("name", ["paper1_fig3.png", "paper1_fig4.png"])
def test_pngs_signature_size_and_metadata(files: dict[str, bytes], name: str) -> None:
    chunks = _png_chunks(files[name])
    assert chunks[0][0] == b"IHDR"
    width, height = struct.unpack(">II", chunks[0][1][:8])
    assert (width, height) == PNG_SIZE == (640, 640)
    assert chunks[-1][0] == b"IEND"
    texts = dict(data.split(b"\0", 1) for kind, data in chunks if kind == b"tEXt")
    assert texts.get(b"Software") == b"impactgen"
    import matplotlib.image

    img = matplotlib.image.imread(io.BytesIO(files[name]), format="png")
    assert img.shape[:2] == (640, 640)


def _n_offsets(collection: Any) -> int:
    import numpy as np

    return int(np.asarray(collection.get_offsets()).shape[0])


def test_figure_objects_plot_every_point_once() -> None:
    fig3, fig4 = _figures(ROWS, title_suffix=SUFFIX)
    (ax3,) = fig3.axes
    (ax4,) = fig4.axes
    assert ax3.name == ax4.name == "polar"
    n3 = {c.get_gid(): _n_offsets(c) for c in ax3.collections}
    n4 = {c.get_gid(): _n_offsets(c) for c in ax4.collections}
    assert sum(n3.values()) == len(ROWS)
    assert n4 == {GID_NO_SOLUTION: N_FAIL}
    # radial axis from 0 to max T
    for ax in (ax3, ax4):
        assert ax.get_ylim() == pytest.approx((0.0, 1.5))
    assert ax3.get_title() == TITLE_FIG3 + SUFFIX
    assert ax4.get_title() == TITLE_FIG4 + SUFFIX
    # distinct colours per bounce count, light grey failures
    import numpy as np

    colours = {c.get_gid(): tuple(np.asarray(c.get_facecolor())[0]) for c in ax3.collections}
    assert len(set(colours.values())) == 7


def test_no_failures_gives_an_empty_fig4() -> None:
    rows = [r for r in ROWS if r["bounces"] >= 0]
    fig3, fig4 = _figures(rows)
    assert sum(_n_offsets(c) for c in fig3.axes[0].collections) == len(rows)
    assert len(fig4.axes[0].collections) == 0
    out = controllability_figures(rows[:5])
    assert "no solution (n=0 of 5)" in _svg_text(out["paper1_fig4.svg"])


def test_marker_size_adapts_to_density() -> None:
    full, coarse = marker_size(4000), marker_size(160)
    assert 3.0 <= full < coarse <= 60.0
    assert marker_size(1) == 60.0
    assert marker_size(10**6) >= 1.0


def test_global_rcparams_untouched() -> None:
    import matplotlib

    before = dict(matplotlib.rcParams)
    controllability_figures(ROWS[:10])
    assert dict(matplotlib.rcParams) == before


@pytest.mark.parametrize(
    ("row", "key"),
    [
        ({"T": 1.0, "bounces": 1}, "theta_f"),
        ({"theta_f": 1.0, "bounces": 1}, "'T'"),
        ({"theta_f": 1.0, "T": 1.0}, "bounces"),
        ({"theta_f": math.nan, "T": 1.0, "bounces": 1}, "theta_f"),
        ({"theta_f": 1.0, "T": math.inf, "bounces": 1}, "'T'"),
        ({"theta_f": "x", "T": 1.0, "bounces": 1}, "theta_f"),
        ({"theta_f": 1.0, "T": 0.0, "bounces": 1}, "'T'"),
        ({"theta_f": 1.0, "T": 1.0, "bounces": 1.5}, "bounces"),
        ({"theta_f": 1.0, "T": 1.0, "bounces": math.nan}, "bounces"),
        ({"theta_f": 1.0, "T": 1.0, "bounces": -2}, "bounces"),
        ({"theta_f": 1.0, "T": 1.0, "bounces": None}, "bounces"),
    ],
)
def test_bad_rows_name_index_and_key(row: dict[str, Any], key: str) -> None:
    rows = [*ROWS[:3], row, *ROWS[3:5]]
    with pytest.raises(ValueError, match=r"row 3\b") as info:
        controllability_figures(rows)
    assert key in str(info.value)


def test_bad_containers() -> None:
    with pytest.raises(ValueError, match="empty"):
        controllability_figures([])
    with pytest.raises(ValueError, match="row 1"):
        controllability_figures([ROWS[0], 3.0])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="sequence"):
        controllability_figures(ROWS[0])  # type: ignore[arg-type]


def test_extra_keys_and_numpy_values_accepted() -> None:
    np = pytest.importorskip("numpy")
    rows = [
        {"theta_f": np.float64(r["theta_f"]), "T": np.float32(r["T"]), "bounces": np.int64(r["bounces"]), "E": None}
        for r in ROWS[:12]
    ]
    out = controllability_figures(rows)
    assert set(out) == set(FILE_NAMES)


def test_missing_matplotlib_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    with pytest.raises(RuntimeError, match=r"pip install impactgen\[plot\]"):
        controllability_figures(ROWS[:3])

"""Sphinx configuration of impactgen's documentation.

``make docs`` builds it into build/docs with warnings as errors
(``sphinx-build -W --keep-going -b html docs build/docs``); tests/project/test_docs.py runs the same build.

Why Sphinx with MyST Markdown and the PyData theme rather than MkDocs: it is the convention of the
scientific Python projects impactgen is built on (NumPy, SciPy, SymPy), whose readers know its
layout; autodoc and napoleon read the docstrings as they are written (Google and NumPy sections,
``:func:`` roles), autosummary generates one reference page per module, sphinx-argparse generates
the command-line reference from the parser itself (``impactgen.cli.build_parser``), and
sphinx-gallery runs the example scripts and shows their figures, so none of these can drift from
the code. MyST keeps the pages Markdown, readable on GitHub as they are.

The autosummary stubs (docs/api/) and the gallery's pages (docs/gallery/) are written into the
source tree at every build; they are build products, not sources.
"""

from __future__ import annotations

import logging
import re
import shutil
from pathlib import Path
from typing import Any

import impactgen

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

# The build products in the source tree start afresh at every build, so that a stub of a module
# that no longer exists, or the page of a removed gallery script, cannot linger.
for _product in ("api", "gallery"):
    shutil.rmtree(HERE / _product, ignore_errors=True)

project = "impactgen"
author = "impactgen"
copyright = "impactgen"
release = version = impactgen.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.autosummary",
    "sphinxarg.ext",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
smartquotes = False  # --full stays --full, 'quoted' stays as typed (the CLI reference, the code names)
templates_path = ["_templates"]
exclude_patterns = ["_build", "gallery/*.ipynb", "gallery/*.py", "gallery/*.zip"]

# --- MyST: headings get anchors for links between pages (page.md#a-heading).
myst_heading_anchors = 3

# --- The API reference: one page per module of derive, impactgen and verify (api.md), generated
# by autosummary from the packages (templates/ installs as impactgen.templates but is not a
# subdirectory of impactgen/, so the recursion does not reach it). impactgen.__main__ runs the
# command line when imported: it is mocked, so autosummary skips it.
autosummary_generate = True
autosummary_mock_imports = ["impactgen.__main__"]
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "description"
autodoc_typehints_format = "short"
napoleon_google_docstring = True
napoleon_numpy_docstring = True
napoleon_use_rtype = False

# --- The gallery: examples/gallery/plot_*.py, run at every build (each in a few seconds).
sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples" / "gallery"),
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",
    "run_stale_examples": True,  # run every script at every build, not only the changed ones
    "write_computation_times": False,  # no sg_execution_times page in the source tree
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
}

html_theme = "pydata_sphinx_theme"
html_title = f"impactgen {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
html_static_path: list[str] = []

# --- Docstrings written as plain text for the terminal (help(), IDEs) rather than as
# reStructuredText. Two transformations, both before the text reaches docutils:
#
# * |x| is an absolute value or a norm in impactgen's docstrings, never a substitution: every "|"
#   outside ``literals``, `roles` and literal blocks is escaped;
# * a data or attribute docstring's first line is prose ("|h| / (1 + max|q|) below this: the
#   state is on the guard"), not napoleon's "type: description": napoleon is kept from reading
#   the text before the first colon as a type.
_LITERAL = re.compile(r"(``.*?``|`[^`]*`)")


def _escape_bars(lines: list[str]) -> None:
    literal_base: int | None = None  # indentation of the paragraph that opened a literal block
    pending: int | None = None  # a line ended in "::": the next indented lines are literal
    for i, line in enumerate(lines):
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if literal_base is not None:
            if not stripped or indent > literal_base:
                continue
            literal_base = None
        if pending is not None and stripped:
            if indent > pending:
                literal_base = pending
                pending = None
                continue
            pending = None
        if stripped.endswith("::"):
            pending = indent
        if "|" not in line or stripped.startswith((">>>", "...")):
            continue
        parts = _LITERAL.split(line)
        lines[i] = "".join(p if k % 2 else re.sub(r"(?<!\\)\|", r"\\|", p) for k, p in enumerate(parts))


_COLON = "\x00colon\x00"  # a colon hidden from napoleon, restored after it


def _before_napoleon(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    if what in ("data", "attribute", "property"):
        first = next((i for i, line in enumerate(lines) if line.strip()), None)
        if first is not None:
            lines[first] = lines[first].replace(":", _COLON)


def _after_napoleon(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    lines[:] = [line.replace(_COLON, ":") for line in lines]
    _escape_bars(lines)


# --- Warnings suppressed, each one by the object whose docstring raises it and the start of its
# message (the docstrings are other modules' text, left as their authors wrote them; any other
# warning, in a docstring or in a page, fails the build). They concern layout only: docutils
# renders each of these docstrings readably as it is.
SUPPRESSED_DOCSTRING_WARNINGS = (
    ("derive.specs", "Unexpected indentation."),
    ("derive.specs", "Block quote ends without a blank line"),
    ("derive.impact", "Unexpected indentation."),
    ("derive.impact", "Block quote ends without a blank line"),
    ("derive.mechanics", "Definition list ends without a blank line"),
    ("derive.return_maps.FullSection.use_compiled", "Inline literal start-string without end-string."),
    ("verify.paper1.controllability", "Title underline too short."),
)


class _DocstringWarningFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        location = str(getattr(record, "location", "") or "")
        message = record.getMessage()
        for obj, start in SUPPRESSED_DOCSTRING_WARNINGS:
            if f"docstring of {obj}:" in location and message.startswith(start):
                return False
        return True


def setup(app: Any) -> None:
    app.connect("autodoc-process-docstring", _before_napoleon, priority=400)
    app.connect("autodoc-process-docstring", _after_napoleon, priority=600)
    # Before Sphinx's own filters on its warning stream, which count the warnings that fail -W.
    for handler in logging.getLogger("sphinx").handlers:
        handler.filters.insert(0, _DocstringWarningFilter())

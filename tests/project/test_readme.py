"""The README: at most 200 lines, its two commands first, its example true, its links alive.

Everything else the README used to hold lives in the documentation site (docs/); tests/project/test_docs.py
checks those pages.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from impactgen.runtime.cbuild import compiler
from tests.paths import ROOT

README = (ROOT / "README.md").read_text()


def test_at_most_200_lines() -> None:
    assert 50 < len(README.splitlines()) <= 200


def test_two_commands_first() -> None:
    first_block = re.search(r"```sh\n(.*?)```", README, flags=re.S)
    assert first_block is not None
    assert README.index("```") == first_block.start()  # no other block before it
    lines = [line.split("#")[0].strip() for line in first_block.group(1).splitlines()]
    assert lines[:2] == ["make run", "make test"]
    assert (ROOT / ".ci" / "run").read_text().strip().endswith("exec make test")


def test_the_model_file_is_the_builtin_file() -> None:
    toml = re.findall(r"```toml\n(.*?)```", README, flags=re.S)
    assert len(toml) == 1
    assert toml[0] == (ROOT / "derive" / "models" / "vibrating_table.toml").read_text()
    assert "`derive/models/vibrating_table.toml`" in README


def _example() -> tuple[list[str], list[str]]:
    """The README's console block: (argv of its one command, the output lines it shows)."""
    blocks = re.findall(r"```console\n(.*?)```", README, flags=re.S)
    assert len(blocks) == 1
    lines = blocks[0].splitlines()
    assert lines[0].startswith("$ impactgen ") and not any(line.startswith("$ ") for line in lines[1:])
    shown = [line for line in lines[1:] if line.strip() != "..."]
    return shlex.split(lines[0][2:]), shown


@pytest.mark.skipif(compiler() is None, reason="no C compiler (the shown run evaluates the compiled map)")
def test_the_example_runs() -> None:
    """The README's example, from the model file to the stability verdict: each line it shows is a
    line the command prints."""
    argv, shown = _example()
    assert argv[:3] == ["impactgen", "stability", "derive/models/vibrating_table.toml"]
    r = subprocess.run(
        [sys.executable, "-m", "impactgen", *argv[1:]], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert len(shown) >= 5 and shown[-2].startswith("verdict: exponentially stable")
    printed = r.stdout.splitlines()
    for line in shown:
        assert line in printed, line
    # in order
    assert [printed.index(line) for line in shown] == sorted(printed.index(line) for line in shown)


def _anchors(page: Path) -> set[str]:
    from myst_parser.slugs import github_slugify

    text = re.sub(r"^```.*?^```", "", page.read_text(), flags=re.S | re.M)
    return {github_slugify(h) for h in re.findall(r"^#{1,6} +(.+?) *$", text, flags=re.M)}


def test_links_lead_somewhere() -> None:
    """Every relative link of the README names a file of the repository, and an anchor a heading of
    that page (as MyST and GitHub slug it)."""
    links = re.findall(r"\]\(([^)\s]+)\)", README)
    docs = [link for link in links if link.startswith("docs/")]
    assert len(docs) >= 15  # the README points into the documentation
    for link in links:
        assert not link.startswith(("http:", "https:")), link
        path, _, anchor = link.partition("#")
        target = ROOT / path
        assert target.is_file(), link
        if anchor:
            assert anchor in _anchors(target), link
    pages = {p.name for p in (ROOT / "docs").glob("*.md")}
    linked = {Path(link.partition("#")[0]).name for link in docs}
    assert pages - linked == {"index.md", "api.md"}  # every page but the site's own two

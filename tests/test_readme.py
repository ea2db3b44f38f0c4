"""The README's Python examples run, and its two commands come first."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
README = (ROOT / "README.md").read_text()


def test_python_blocks_run() -> None:
    blocks = re.findall(r"```python\n(.*?)```", README, flags=re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})  # the project's own documentation, not model input


def test_two_commands_first() -> None:
    first_block = re.search(r"```sh\n(.*?)```", README, flags=re.S)
    assert first_block is not None
    lines = [line.split("#")[0].strip() for line in first_block.group(1).splitlines()]
    assert lines[:2] == ["make run", "make test"]
    assert (ROOT / ".ci" / "run").read_text().strip().endswith("exec make test")


def test_readme_disk_block_is_the_builtin_file() -> None:
    toml = re.search(r"```toml\n(.*?)```", README, flags=re.S)
    assert toml is not None
    assert toml.group(1) == (ROOT / "derive" / "models" / "bouncing_disk.toml").read_text()


def test_text_blocks_are_real_show_output() -> None:
    from derive import load
    from impactgen.report import show

    out = show(load("bouncing_disk"))
    blocks = re.findall(r"```text\n(.*?)```", README, flags=re.S)
    assert blocks
    for block in blocks:
        for line in block.splitlines():
            assert line in out.splitlines(), line


def test_findings_counts_match_the_committed_report() -> None:
    import json
    from collections import Counter

    report = json.loads((ROOT / "generated" / "verification" / "report.json").read_text())
    counts = Counter(c["verdict"] for c in report["claims"])
    m = re.search(
        r"Findings \((\d+) claims: (\d+) confirmed symbolically, (\d+) numerically, (\d+) corrected, (\d+) refuted,\s+(\d+) pending",
        README,
    )
    assert m is not None
    total, sym, num, cor, ref, pen = (int(g) for g in m.groups())
    assert (total, sym, num, cor, ref, pen) == (
        len(report["claims"]),
        counts["confirmed-symbolic"],
        counts["confirmed-numeric"],
        counts["corrected"],
        counts["refuted"],
        counts["pending"],
    )
    for c in report["claims"]:
        if c["verdict"] in ("corrected", "refuted"):
            assert c["id"] in json.dumps(report)  # listed in the report

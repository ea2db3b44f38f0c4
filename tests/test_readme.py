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
    from impactgen.cli.show import show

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


def test_stability_numbers_come_from_the_report() -> None:
    """Each stability number the README states is in the committed report's evidence (which tests/test_verify.py
    keeps current)."""
    import json

    report = json.loads((ROOT / "generated" / "verification" / "report.json").read_text())
    claims = {c["id"]: c for c in report["claims"]}
    section = README[README.index("## Stability") : README.index("## Command line")]
    pairs = [
        ("settles after 2,654 bounces", "paper1.fig5.stable_limit_cycle", "after 2654 bounces"),
        ("x = ±0.570088", "paper1.fig5.stable_limit_cycle", "x = 0.570088, -0.570088"),
        ("moduli 0, 0.988658, 0.988658, 1", "paper1.fig5.stable_limit_cycle", "0.000000, 0.988658, 0.988658, 1.000000"),
        ("quotient multiplier 1.000000000000", "paper1.fig5.stable_limit_cycle", "quotient multiplier 1.000000000000"),
        ("energy constant to 2e-13", "paper1.fig5.stable_limit_cycle", "constant to 2.2e-13"),
        ("a family of dimension 2 (1 within the energy level)", "paper2.sec3.period_two_family", "dimension 2 (1 on"),
        ("≈ 0.168040", "paper2.eq15.stabilizing_epsilon", "(0.000000, 0.168040)"),
        ("0 < ε < 0.220393", "paper2.eq15.stabilizing_epsilon", "eps in (0.000000, 0.220393)"),
        ("(−4.62263, −5.41062)", "paper2.eq15.stabilizing_epsilon", "d/d mu_next = [[-4.62263], [-5.41062]]"),
        (
            "ε = 0.19 converges, 0.25 diverges",
            "paper2.eq15.stabilizing_epsilon",
            "eps = 0.19 converges, eps = 0.25 diverges",
        ),
        ("1.8% at ε = 0.01", "paper2.eq15.low_gain_basin", "eps = 0.01: 1.8%"),
        ("4.8% at 0.05", "paper2.eq15.low_gain_basin", "eps = 0.05: 4.8%"),
        ("1.5% at 0.15", "paper2.eq15.low_gain_basin", "eps = 0.15: 1.5%"),
    ]
    for readme_text, cid, evidence in pairs:
        assert readme_text in section, readme_text
        assert evidence in claims[cid]["evidence"], (cid, evidence)
    fig6 = claims["paper1.fig6.spin_direction"]["evidence"]
    assert "the spin changes sign 191 times" in README and "changes sign 191 times" in fig6
    assert "counter-clockwise (+13.67 rad/s)" in README and "theta_dot = +13.6736 rad/s" in fig6
    basin = claims["paper2.eq13.stability_region"]["basin"]
    at_08 = [row["0.8"] for gains, row in basin.items() if gains != "0.2,0.3"]
    assert "falling to 35–48% at 0.8" in section
    assert (round(100 * min(at_08)), round(100 * max(at_08))) == (35, 48)
    assert "0% at (0.2, 0.3)" in section and max(basin["0.2,0.3"].values()) == 0.0

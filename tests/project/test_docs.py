"""The documentation site (docs/, issue 30 §6): it builds with warnings as errors, and what its pages
show is true.

* The strict build: ``sphinx-build -W --keep-going -b html docs OUT``, the command of ``make docs``
  (there into build/docs); it runs the gallery scripts (examples/gallery/plot_*.py).
* Every shell command shown in a ```sh or ```console block of a page (docs/*.md and README.md) is
  run by a test, here or elsewhere (:data:`RUN_BY`, naming the test), or listed with the reason
  it cannot run in a test (:data:`NOT_RUNNABLE`); a page that gains a command in neither fails
  here. Commands in a ```sh block followed by the ```text block of its output (the scripts of
  docs/impact_laws.md) are run by :func:`test_scripts_print_what_the_page_shows`.
* The pages' Python blocks run; their TOML block is the built-in file; their output blocks are
  the commands' output; their numbers are those of the committed verification report; the status
  codes are the C runtime's; every repository path and module they name exists.
"""

from __future__ import annotations

import ast
import importlib
import json
import re
import shlex
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from impactgen.runtime.cbuild import compiler
from tests.paths import ROOT

DOCS = ROOT / "docs"
PAGES = [*sorted(DOCS.glob("*.md")), ROOT / "README.md"]
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")

#: The command of `make docs` (Makefile), and of the strict build here with OUT for build/docs.
BUILD = ["sphinx-build", "-W", "--keep-going", "-b", "html", "docs"]

#: Commands shown in the pages and run by a test: the command -> the test that runs it.
RUN_BY = {
    # docs/getting-started.md, "Your first model": line by line, in a fresh directory
    "impactgen new ball": "tests/project/test_examples.py::test_your_first_model",
    "impactgen show ball.toml": "tests/project/test_examples.py::test_your_first_model",
    "impactgen simulate ball.toml --release 1 --impacts 20 --out run --plot run.png": "tests/project/test_examples.py::test_your_first_model",
    "impactgen plot run --out run.svg": "tests/project/test_examples.py::test_your_first_model",
    "impactgen derive ball.toml --out ball_gen": "tests/project/test_examples.py::test_your_first_model",
    "impactgen build ball_gen": "tests/project/test_examples.py::test_your_first_model",
    "cc -std=c99 -O2 -I ball_gen examples/ball_loop.c ball_gen/ball.c -lm -o ball_loop": "tests/project/test_examples.py::test_your_first_model",
    "./ball_loop": "tests/project/test_examples.py::test_your_first_model",
    # README.md: from the model file to the stability verdict
    "impactgen stability derive/models/vibrating_table.toml --start 0.9,0.015 --bounces 300": "tests/project/test_readme.py::test_the_example_runs",
    # docs/stability.md and docs/controllers.md: each shown output line is checked
    "impactgen stability vibrating_table --through-contact --release 0.05 --t-end 3": "tests/derive/test_contact_orbit.py::test_cli_through_contact",
    "impactgen stability wedge_billiard --controller pi": "tests/derive/test_control.py::test_cli_controller_report",
    "impactgen stability examples/table_feedback.toml --controller kick": "tests/derive/test_control.py::test_cli_controller_report",
    # here
    "impactgen models": "tests/project/test_docs.py::test_models_command",
    "impactgen simulate vibrating_table --release 0.05 --impacts 30 --out run --plot run.png": "tests/project/test_docs.py::test_simulate_command",
    "impactgen derive bouncing_disk --out build/disk": "tests/project/test_docs.py::test_generated_code_commands",
    "impactgen build build/disk": "tests/project/test_docs.py::test_generated_code_commands",
    "make docs": "tests/project/test_docs.py::test_strict_build",  # its sphinx-build, into a temporary directory
}

#: Commands shown in the pages that no test runs as shown: the command -> why.
NOT_RUNNABLE = {
    "make run": "the main job (the verification and the controllability map at Table 1's resolution, minutes); "
    "make test checks its parts",
    "make test": "the test suite itself, which runs this file",
    "make unit": "the test suite itself, which runs this file",
    "make lint": "a part of make test (ruff and lint-imports), run before the suite",
    "make typecheck": "a part of make test (mypy), run before the suite",
    "make check-generated": "impactgen regen --check on its own; in make test the same check is "
    "tests/runtime/test_codegen.py::test_committed_generated_is_current (one regeneration check per run)",
    "make test-fast": "the test suite without the tests marked slow, which runs this file",
    "make coverage": "the whole test suite under coverage.py (docs/contributing.md), which runs this file",
    "make regen": "rewrites the repository's generated/; make check-generated (in make test) compares it",
    "make bench": "the benchmarks (many minutes), which rewrite docs/benchmarks.md",
    "impactgen reproduce paper1-fig3": "Table 1's full grid, written into the repository's generated/; "
    "tests/verify/test_reproduce.py::test_committed_reproduction_is_current checks the committed result",
    "impactgen reproduce paper1-fig3 --coarse": "writes into the repository's generated/; "
    "tests/verify/test_reproduce.py::test_coarse_reproduction_through_cli runs it with --out and --work in a temporary directory",
    "impactgen reproduce paper1-fig6": "1,872 runs (about 11 minutes on 2 cores), written into the repository's "
    "generated/; tests/verify/test_fig56.py checks that the committed table covers the product and recomputes rows",
    "impactgen reproduce paper1-fig6 --coarse": "writes into the repository's generated/; "
    "tests/verify/test_fig56.py::test_coarse_search_through_cli runs it with --out and --work in a temporary directory",
    "impactgen reproduce all --out DIR": "DIR is a placeholder; make run runs it with --out build/run (the map and the Fig. 6 search: minutes)",
    "impactgen stability disk_on_parabola_vertical --scan kappa=0.5:1.5:11 [--scan-out DIR]": "a synopsis (brackets: optional); "
    "11 orbit analyses; tests/cli/test_stability_scans.py::test_parameter_scan_agrees_with_the_unscanned_run runs the "
    "scan at 3 points",
    "impactgen stability wedge_billiard --law pi --scan-gains 0.1:0.9:9,0.05:0.45:9 [--size 0.1] [--perturbations 40] "
    "[--scan-out DIR]": "a synopsis (brackets: optional); 81 gain pairs of exact runs; "
    "tests/cli/test_stability_scans.py::test_pi_gain_scan_matches_direct_simulation runs a smaller grid",
    "python -m verify.fuzz --cases N --seed S --timeout SEC [--jobs J] [--render-every K] [--report docs/reliability.md]": (
        "a synopsis with placeholders (docs/reliability.md); make fuzz runs 6,000 cases, "
        "tests/verify/test_fuzz.py::test_short_fuzz_run_has_no_crash_and_no_hang a short run"
    ),
}

FENCE = re.compile(r"^```(\S*)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)
#: The languages a fenced block of a page may have; a shell command must be in ```sh or ```console.
LANGUAGES = {"sh", "console", "text", "toml", "python", "c", "{toctree}", "{eval-rst}", "{argparse}"}


@dataclass(frozen=True)
class Block:
    page: Path
    lang: str
    body: str
    after: str  # the page's text after the block


def blocks(page: Path) -> list[Block]:
    text = page.read_text(encoding="utf-8")
    return [Block(page, m.group(1), m.group(2), text[m.end() :]) for m in FENCE.finditer(text)]


def all_blocks() -> list[Block]:
    return [b for page in PAGES for b in blocks(page)]


def output_of(block: Block) -> str | None:
    """The ```text block right after ``block`` (its output, as the page shows it), if any."""
    m = re.match(r"\s*```text\n(.*?)^```", block.after, flags=re.S | re.M)
    return m.group(1) if m else None


def shell_commands(body: str) -> Iterator[str]:
    """The commands of a ```sh block: one per line, or over several lines inside quotes or a
    here-document; comments (a ``#`` starting a word outside quotes) removed."""
    lines = body.splitlines()
    i = 0
    while i < len(lines):
        cmd, quote, heredoc = "", None, None
        while i < len(lines):
            line = lines[i]
            i += 1
            out = []
            for k, ch in enumerate(line):
                if quote:
                    quote = None if ch == quote else quote
                elif ch in "'\"":
                    quote = ch
                elif ch == "#" and (k == 0 or line[k - 1].isspace()):
                    break
                out.append(ch)
            cmd += ("\n" if cmd else "") + "".join(out).rstrip()
            m = re.search(r"<<-?\s*'?(\w+)'?", line)
            if m and quote is None:
                heredoc = m.group(1)
                while i < len(lines) and lines[i] != heredoc:
                    cmd += "\n" + lines[i]
                    i += 1
                cmd += "\n" + heredoc
                i += 1
            if quote is None:
                break
        if cmd.strip():
            yield cmd.strip()


@dataclass(frozen=True)
class Command:
    text: str
    block: Block


def commands() -> list[Command]:
    found = []
    for b in all_blocks():
        if b.lang == "sh":
            found += [Command(c, b) for c in shell_commands(b.body)]
        elif b.lang == "console":
            found += [Command(line[2:].strip(), b) for line in b.body.splitlines() if line.startswith("$ ")]
    return found


def page(name: str) -> str:
    return (DOCS / name).read_text(encoding="utf-8")


# --------------------------------------------------------------------------- the strict build


@pytest.mark.slow
def test_strict_build(tmp_path: Path) -> None:
    """`make docs`'s build, warnings as errors, into a temporary directory: every page, the API
    reference of the three packages, the CLI reference and the gallery with its figures."""
    out = tmp_path / "html"
    start = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "sphinx", *BUILD[1:], str(out), "-d", str(tmp_path / "doctrees"), "-q"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=540,
    )
    seconds = time.perf_counter() - start
    assert r.returncode == 0, r.stderr[-6000:]
    assert "WARNING" not in r.stderr and "ERROR" not in r.stderr, r.stderr[-6000:]
    print(f"strict build: {seconds:.1f} s")
    for md in DOCS.glob("*.md"):
        assert (out / f"{md.stem}.html").is_file(), md.name
    for module in (
        "derive.stability",
        "impactgen.runtime.codegen",
        "impactgen.cli.stability",
        "verify.paper2.wedge_maps",
    ):
        assert (out / "api" / f"{module}.html").is_file(), module
    assert not list((out / "api").glob("impactgen.templates*")) and not list((out / "api").glob("*__main__*"))
    cli_page = (out / "cli.html").read_text()
    for command in ("simulate", "stability", "reproduce", "--through-contact", "--scan-gains"):
        assert command in cli_page, command
    scripts = sorted((ROOT / "examples" / "gallery").glob("plot_*.py"))
    assert scripts
    for script in scripts:
        html = (out / "gallery" / f"{script.stem}.html").read_text()
        assert "sphx-glr-single-img" in html or "sphx-glr-multi-img" in html, script.name  # it ran and drew
        run = re.search(r"Total running time of the script:.*?\((\d+) minutes ([\d.]+) seconds\)", html, flags=re.S)
        assert run is not None, script.name
        assert 60 * int(run.group(1)) + float(run.group(2)) < 20, (script.name, run.groups())
    assert (out / "_images" / "paper1_fig5.png").is_file()  # the committed figures, shown in the pages


def test_makefile_docs_target_is_the_strict_build() -> None:
    makefile = (ROOT / "Makefile").read_text()
    m = re.search(r"^docs: \$\(STAMP\)\n\t(.+)$", makefile, flags=re.M)
    assert m is not None
    assert m.group(1).split() == ["$(BIN)/sphinx-build", *BUILD[1:], "build/docs"]
    phony = re.search(r"^\.PHONY:(.*)$", makefile, flags=re.M)
    assert phony is not None and "docs" in phony.group(1).split()


# --------------------------------------------------------------------------- the commands


def test_every_fence_has_a_known_language() -> None:
    """So that no command hides in an unlabelled block."""
    found = all_blocks()
    assert len(found) > 30
    for b in found:
        assert b.lang in LANGUAGES, (b.page.name, b.lang, b.body[:80])


def test_the_command_parser() -> None:
    body = "a x  # one\nb 'q # not a comment\nstill q' z\npython - <<'EOF'\nprint(1)  # kept\nEOF\n\n#only\nc\n"
    assert list(shell_commands(body)) == [
        "a x",
        "b 'q # not a comment\nstill q' z",
        "python - <<'EOF'\nprint(1)  # kept\nEOF",
        "c",
    ]


def _test_exists(ref: str) -> bool:
    path, _, name = ref.partition("::")
    tree = ast.parse((ROOT / path).read_text())
    return any(isinstance(n, ast.FunctionDef) and n.name == name for n in tree.body)


def test_every_command_is_run_or_listed() -> None:
    shown = commands()
    assert len(shown) > 30
    scripts = [c for c in shown if output_of(c.block) is not None]
    assert len(scripts) >= 4  # docs/impact_laws.md's scripts, run with their outputs below
    unaccounted = [
        f"{c.block.page.name}: {c.text}"
        for c in shown
        if c.text not in RUN_BY and c.text not in NOT_RUNNABLE and output_of(c.block) is None
    ]
    assert not unaccounted, "commands neither run by a test nor listed in NOT_RUNNABLE: " + "; ".join(unaccounted)
    texts = {c.text for c in shown}
    stale = sorted(set(RUN_BY) - texts) + sorted(set(NOT_RUNNABLE) - texts)
    assert not stale, f"listed but no longer in any page: {stale}"


def test_the_listed_tests_exist() -> None:
    refs = set(RUN_BY.values()) | {r for why in NOT_RUNNABLE.values() for r in re.findall(r"tests/\S+?::\w+", why)}
    assert len(refs) >= 10
    for ref in refs:
        assert _test_exists(ref), ref


def _matches(shown: str, printed: str) -> bool:
    """The same text, but where both sides print a number below 1e-12 in magnitude (rounding noise,
    which varies with the machine)."""
    a, b = shown.split(), printed.split()
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if x == y:
            continue
        try:
            fx, fy = float(x.rstrip(",")), float(y.rstrip(","))
        except ValueError:
            return False
        if not (abs(fx) < 1e-12 and abs(fy) < 1e-12):
            return False
    return True


@pytest.mark.slow
def test_scripts_print_what_the_page_shows() -> None:
    """Each ```sh block followed by a ```text block (docs/impact_laws.md) prints that text."""
    runs = [b for b in all_blocks() if b.lang == "sh" and output_of(b) is not None]
    assert len(runs) >= 4
    for b in runs:
        script = re.sub(r"(?m)^\.venv/bin/python\b", shlex.quote(sys.executable), b.body)
        r = subprocess.run(["bash", "-e", "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, (b.page.name, r.stderr[-3000:])
        shown, printed = output_of(b).strip().splitlines(), r.stdout.strip().splitlines()  # type: ignore[union-attr]
        assert len(shown) == len(printed), (b.page.name, printed)
        for want, got in zip(shown, printed, strict=True):
            assert _matches(want, got), (b.page.name, want, got)


def _cli(args: list[str], cwd: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> str:
    from impactgen.cli import main

    monkeypatch.chdir(cwd)
    assert main(args) == 0
    return capsys.readouterr().out


def test_models_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """docs/model-files.md's `impactgen models` lists exactly the built-in models the page describes."""
    from derive import builtin_names

    text = page("model-files.md")
    section = text.split("## Built-in models", 1)[1].split("\n## ", 1)[0]
    (block,) = [b for b in blocks(DOCS / "model-files.md") if b.lang == "sh" and b.body.strip() == "impactgen models"]
    out = _cli(shlex.split(block.body)[1:], tmp_path, monkeypatch, capsys)
    described = re.findall(r"^- `(\w+)`:", section, flags=re.M)
    assert sorted(described) == sorted(builtin_names()) and len(described) >= 6
    for name in described:
        assert name in out, name


def test_simulate_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """docs/simulation.md's run writes what the page says it writes, and ends with a named reason."""
    from impactgen.analysis.simulate import ENDINGS

    monkeypatch.setenv("MPLBACKEND", "Agg")
    (block,) = [b for b in blocks(DOCS / "simulation.md") if b.lang == "sh"]
    (cmd,) = list(shell_commands(block.body))
    out = _cli(shlex.split(cmd)[1:], tmp_path, monkeypatch, capsys)
    ending = re.search(r"^ending: (.+?) \(", out, flags=re.M)
    assert ending is not None and ending.group(1) in ENDINGS, out
    text = page("simulation.md")
    for name in ("samples.csv", "events.csv", "run.json"):
        assert f"`run/{name}`" in text
        assert (tmp_path / "run" / name).is_file(), name
    header = (tmp_path / "run" / "samples.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "flight", "y"] and header[-1] == "energy"
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@needs_cc
def test_generated_code_commands(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """docs/c-abi.md's derive and build: the files the page names, the library its comment names."""
    (block,) = [b for b in blocks(DOCS / "c-abi.md") if b.lang == "sh"]
    cmds = [c for c in shell_commands(block.body) if c.startswith("impactgen ")]
    assert len(cmds) == 2
    for cmd in cmds:
        _cli(shlex.split(cmd)[1:], tmp_path, monkeypatch, capsys)
    out = tmp_path / "build" / "disk"
    assert (out / "libbouncing_disk.so").is_file()  # "-> build/disk/libbouncing_disk.so"
    for name in ("bouncing_disk.h", "bouncing_disk.c", "bouncing_disk_casadi.py", "manifest.json"):
        assert (out / name).is_file(), name
    assert list((out / "casadi").glob("*.casadi"))
    assert re.search(r"^#define BOUNCING_DISK_ABI_VERSION \d+$", (out / "bouncing_disk.h").read_text(), flags=re.M)


# --------------------------------------------------------------------------- what the pages state


def test_python_blocks_run() -> None:
    found = [b for b in all_blocks() if b.lang == "python"]
    assert len(found) >= 4
    for b in found:
        exec(compile(b.body, b.page.name, "exec"), {})  # the project's own documentation, not model input


def test_the_disk_block_is_the_builtin_file() -> None:
    toml = re.search(r"```toml\n(.*?)```", page("model-files.md"), flags=re.S)
    assert toml is not None
    assert toml.group(1) == (ROOT / "derive" / "models" / "bouncing_disk.toml").read_text()


def test_text_blocks_are_real_show_output() -> None:
    from derive import load
    from impactgen.cli.show import show

    out = show(load("bouncing_disk")).splitlines()
    found = [b for b in blocks(DOCS / "derivation.md") if b.lang == "text"]
    assert found
    for b in found:
        for line in b.body.splitlines():
            assert line in out, line


def _report() -> dict:
    return json.loads((ROOT / "generated" / "verification" / "report.json").read_text())


def test_findings_counts_match_the_committed_report() -> None:
    report = _report()
    counts = Counter(c["verdict"] for c in report["claims"])
    m = re.search(
        r"Findings \((\d+) claims: (\d+) confirmed symbolically, (\d+) numerically, (\d+) corrected, (\d+) refuted,\s+(\d+) pending",
        page("verification.md"),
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
    """Each stability number the pages state is in the committed report's evidence (which
    tests/verify/test_verify.py keeps current)."""
    claims = {c["id"]: c for c in _report()["claims"]}
    section = page("stability.md")
    pairs = [
        ("settles after 2,654 bounces", "paper1.fig5.stable_limit_cycle", "after 2654 bounces"),
        ("settles\n  after 839 bounces", "paper1.fig5.stable_limit_cycle", "after 839 bounces"),
        ("x = ±0.570088", "paper1.fig5.stable_limit_cycle", "x = 0.570088, -0.570088"),
        ("x = ±0.541376", "paper1.fig5.stable_limit_cycle", "x = 0.541376, -0.541376"),
        ("moduli 0, 0.988658, 0.988658, 1", "paper1.fig5.stable_limit_cycle", "0.000000, 0.988658, 0.988658, 1.000000"),
        ("of modulus 0.966002", "paper1.fig5.stable_limit_cycle", "on the energy level 0.000000, 0.966002, 0.966002"),
        ("quotient multiplier 1.000000000000", "paper1.fig5.stable_limit_cycle", "quotient multiplier 1.000000000000"),
        ("constant to 2e-13", "paper1.fig5.stable_limit_cycle", "constant to 2.2e-13"),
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
    for text, cid, evidence in pairs:
        assert text in section, text
        assert evidence in claims[cid]["evidence"], (cid, evidence)
    fig6 = claims["paper1.fig6.spin_direction"]["evidence"]
    verification = page("verification.md")
    assert "the spin changes sign 162 times" in verification and "changes sign 162 times" in fig6
    assert "191 times with the\n  vertical offset" in verification and "changes sign 191 times" in fig6
    assert "(+15.29 rad/s true, +13.67 rad/s vertical)" in verification
    assert "theta_dot = +15.2901 rad/s" in fig6 and "theta_dot = +13.6736 rad/s" in fig6
    assert "impacts 51–100, 14 runs" in verification and "14 runs of vertical" in fig6
    assert "1,872 runs" in verification and "1872 runs" in fig6
    basin = claims["paper2.eq13.stability_region"]["basin"]
    at_08 = [row["0.8"] for gains, row in basin.items() if gains != "0.2,0.3"]
    assert "falling to 35–48% at 0.8" in section
    assert (round(100 * min(at_08)), round(100 * max(at_08))) == (35, 48)
    assert "0% at (0.2, 0.3)" in section and max(basin["0.2,0.3"].values()) == 0.0


def test_status_codes_are_the_runtime_s() -> None:
    """docs/c-abi.md's table of status codes is the C runtime's, name for name and value for value."""
    header = (ROOT / "templates" / "c" / "runtime" / "impactgen_runtime.h").read_text()
    defined = {name: int(v) for name, v in re.findall(r"^#define (IMPACTGEN_\w+) (\d+)\b", header, flags=re.M)}
    table = {name: int(v) for name, v in re.findall(r"^\| `(IMPACTGEN_\w+)` \| (\d+) \|", page("c-abi.md"), flags=re.M)}
    assert len(defined) >= 12
    assert table == defined


def test_the_cli_reference_lists_every_command() -> None:
    import argparse

    from impactgen.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    listed = set(re.findall(r"^\| `impactgen (\w+)", page("cli.md"), flags=re.M))
    assert listed == set(sub.choices) and len(listed) >= 12


PATH = re.compile(
    r"(?<![\w/.$-])((?:derive|impactgen|verify|templates|tests|examples|benchmarks|generated|docs)/[\w./*-]*[\w/*])"
)
MODULE = re.compile(r"(?<![\w/.])((?:derive|impactgen|verify)(?:\.[A-Za-z_]\w*)+)")
#: Pages left out of the path check (none: the benchmark and fuzzing pages name real modules too).
OTHERS: set[str] = set()


def _resolves(name: str) -> bool:
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_cited_paths_and_modules_exist() -> None:
    """Every repository path (derive/..., tests/..., a glob included) and every module or object
    (derive.x.y) a page names exists."""
    paths = modules = 0
    for p in PAGES:
        if p.name in OTHERS:
            continue
        text = p.read_text(encoding="utf-8")
        for path in set(PATH.findall(text)):
            paths += 1
            assert list(ROOT.glob(path)) if "*" in path else (ROOT / path).exists(), f"{p.name}: {path}"
        for name in set(MODULE.findall(text)):
            modules += 1
            assert _resolves(name), f"{p.name}: {name}"
    assert paths > 50 and modules > 50


def test_gallery_scripts_use_agg() -> None:
    """The gallery runs at every build (test_strict_build, which times each script): short scripts, on
    matplotlib's Agg."""
    scripts = sorted((ROOT / "examples" / "gallery").glob("plot_*.py"))
    assert 1 <= len(scripts) <= 4
    for script in scripts:
        text = script.read_text()
        assert 'matplotlib.use("Agg")' in text, script.name
        assert len(text.splitlines()) < 120, script.name

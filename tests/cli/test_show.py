"""``impactgen show``: bounded by default on large models (sizes and truncated forms), everything with --full."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import sympy as sp

from derive import builtin_names, load
from derive.impact import derive_reset
from impactgen import cli
from impactgen.cli import show as show_cmd
from impactgen.cli.show import SHOW_MAX_CHARS, SHOW_MAX_TREE, SHOW_PREFIX_CHARS, ShowFormat

MARKER = re.compile(r" … \[truncated: [^\]]*a DAG of [\d,]+ nodes[^\]]*; impactgen show --full\]")


def chain_toml(n: int, *, restitution: str | None = None) -> str:
    """An n-link planar pendulum (absolute angles q_i, point masses m_i) whose tip strikes the wall x = w."""
    terms = []
    for i in range(1, n + 1):
        xd = " + ".join(f"l{j}*cos(q{j})*q{j}_dot" for j in range(1, i + 1))
        yd = " + ".join(f"l{j}*sin(q{j})*q{j}_dot" for j in range(1, i + 1))
        y = " + ".join(f"l{j}*cos(q{j})" for j in range(1, i + 1))
        terms.append(f"m{i}/2*(({xd})**2 + ({yd})**2) + g*m{i}*({y})")
    params = "".join(f"m{i} = {1.0 + 0.1 * i}\nl{i} = {1.0 - 0.05 * i}\n" for i in range(1, n + 1))
    h = " + ".join(f"l{j}*sin(q{j})" for j in range(1, n + 1)) + " - w"
    coords = ", ".join(f'"q{i}"' for i in range(1, n + 1))
    law = "" if restitution is None else f'law = "newton"\nrestitution = {restitution}\n'
    return (
        f'name = "chain{n}"\ncoordinates = [{coords}]\nlagrangian = "{" + ".join(terms)}"\n\n'
        f'[parameters]\n{params}g = 9.81\nw = 0.5\ne = 0.7\n\n[[guards]]\nname = "wall"\nh = "{h}"\n{law}'
    )


def show(capsys: pytest.CaptureFixture[str], *args: str) -> str:
    assert cli.main(["show", *args]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return captured.out


@pytest.fixture(scope="module")
def chain4(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 4-link chain against a wall with Newton's law, e a parameter.  With its reset in closed form (the
    symbolic LU solve, forced in the tests below by raising derive.linsolve.RUNTIME_SOLVE_MIN_N) q_dot^+ prints
    as ~50,000 characters per component (about 320 KB of show output in all), and derives in a few seconds;
    with the runtime solve impactgen uses from 4 coordinates on it is short (test_runtime_solve_prints_short)."""
    path = tmp_path_factory.mktemp("chain") / "chain4.toml"
    path.write_text(chain_toml(4, restitution='"e"'))
    return path


@pytest.fixture
def closed_form(monkeypatch: pytest.MonkeyPatch) -> None:
    """Reset laws in closed form at every size (no runtime solve)."""
    import derive.linsolve

    monkeypatch.setattr(derive.linsolve, "RUNTIME_SOLVE_MIN_N", 100)


def test_runtime_solve_prints_short(capsys: pytest.CaptureFixture[str], chain4: Path) -> None:
    """The same chain with its M^-1 solved at run time: the whole --full output is under 20 KB, and the
    law names its solve."""
    full = show(capsys, str(chain4), "--full")
    assert len(full.encode()) < 20_000 and "[truncated" not in full
    assert "runtime solve     X = M(q)^-1 [dh^T] (4 x 1)" in full


@pytest.mark.usefixtures("closed_form")
def test_large_model_default_output_is_bounded(capsys: pytest.CaptureFixture[str], chain4: Path) -> None:
    out = show(capsys, str(chain4))
    assert len(out.encode()) < 20_000, len(out.encode())
    assert MARKER.search(out), out
    assert "reset (Newton's restitution law, fixed guard" in out and "e = e;" in out
    for line in out.splitlines():
        if line.lstrip().startswith(("q1_dot^+ =", "eps =")):
            assert MARKER.search(line) and len(line) < SHOW_PREFIX_CHARS + 150, line
    assert re.search(
        r"\(q_dot\^\+ has [\d,]+ operations, each distinct subexpression once; a DAG of [\d,]+ nodes, [\d,]+ as a "
        r"tree\)",
        out,
    )


@pytest.mark.usefixtures("closed_form")
def test_large_model_full_output_is_complete(capsys: pytest.CaptureFixture[str], chain4: Path) -> None:
    default = show(capsys, str(chain4))
    full = show(capsys, str(chain4), "--full")
    assert len(full) > 200_000 and "[truncated" not in full
    assert re.search(r"\(q_dot\^\+ has [\d,]+ operations, each distinct subexpression once", full)
    full_lines = {line.split(" = ", 1)[0]: line for line in full.splitlines() if " = " in line}
    # A cut expression whose text was formed is cut to a prefix of the --full text.
    lag = next(line for line in default.splitlines() if line.startswith("Lagrangian  L = "))
    assert MARKER.search(lag)
    assert full_lines["Lagrangian  L"].startswith(lag[: lag.index(" … [truncated")])
    # The full q1_dot^+ is the derived law, as text.
    model = load(str(chain4))
    law = derive_reset(model, "wall")
    text = full_lines["    q1_dot^+"].split(" = ", 1)[1]
    assert len(text) > 10 * SHOW_MAX_CHARS
    names = {str(s): s for s in law.args}
    parsed = sp.sympify(text, locals=names)
    point = {s: sp.Float(0.3 + 0.1 * i) for i, s in enumerate(law.args)}
    assert sp.N(parsed.xreplace(point)) == pytest.approx(float(sp.N(law.qd_plus[0].xreplace(point))), rel=1e-12)


def test_newton_law_is_named(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "chain2.toml"
    path.write_text(chain_toml(2, restitution="0.5"))
    out = show(capsys, str(path))
    assert "  reset (Newton's restitution law, fixed guard: dh(q_dot^+) + b = -e (dh(q_dot^-) + b), e = 1/2;" in out
    assert MARKER.search(out)  # its accelerations are long
    assert show(capsys, str(path), "--full") == show_cmd.show(load(str(path)), full=True)


#: built-ins with long expressions (the compass gait's extended-law reset and accelerations, the true-geometry
#: disk's reset at its foot point)
LONG_BUILTINS = {"compass_gait", "disk_on_parabola"}


@pytest.mark.parametrize("name", builtin_names())
def test_builtin_models_print_unchanged(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    """No expression of a built-in model but LONG_BUILTINS' is long: the default and --full outputs are both report.show's full text
    (every expression through sympy.sstr). Paper 2's maps and verdicts (fixed text whose claims take ~20 s to
    check) are stubbed: the stub in both texts shows that wedge_billiard still gets them."""
    monkeypatch.setattr(show_cmd, "wedge_maps", lambda: ["paper 2's maps (stub)"])
    model = load(name)
    expected = show_cmd.show(model, full=True)
    assert "[truncated" not in expected
    if name in LONG_BUILTINS:  # its default output truncates the long expressions, --full does not
        assert MARKER.search(show_cmd.show(model))
        assert show(capsys, name, "--full") == expected
        return
    assert show_cmd.show(model) == expected
    assert ("paper 2's maps (stub)" in expected) == (name == "wedge_billiard")
    assert show(capsys, name) == expected
    assert show(capsys, name, "--full") == expected


def test_help_documents_the_threshold(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["show", "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for needle in [f"longer than {SHOW_MAX_CHARS} characters", "SHOW_MAX_CHARS", "--full", f"{SHOW_MAX_TREE:,}"]:
        assert needle in text, needle


def shared(depth: int) -> sp.Expr:
    """A DAG of about 3 depth nodes whose tree has about 2**depth: each level uses the one below twice (unevaluated,
    so that SymPy neither flattens nor queries assumptions of the huge tree)."""
    f = sp.Function("f")
    a, b = sp.symbols("a b", real=True)
    x: sp.Expr = a + b
    for _ in range(depth):
        x = sp.Mul(f(x), sp.Add(x, b, evaluate=False), evaluate=False)
    return x


def test_sizes_are_dag_and_tree_counts() -> None:
    e = shared(6)
    nodes = list(sp.preorder_traversal(e))
    fmt = ShowFormat()
    assert fmt.tree_size(e) == len(nodes)
    assert ShowFormat.dag_size(e) == len(set(nodes))


def test_huge_dag_is_not_printed() -> None:
    """A tree of ~2**60 nodes (no printer would finish): a bounded prefix and the sizes, at once."""
    e = shared(60)
    fmt = ShowFormat()
    assert fmt.tree_size(e) > 10**18
    text = fmt(e)
    m = MARKER.search(text)
    assert m and "as a tree" in m.group(0)
    assert len(text[: m.start()]) == SHOW_PREFIX_CHARS
    assert len(text) < SHOW_MAX_CHARS
    assert ShowFormat(full=True)(shared(2)) == sp.sstr(shared(2))
    assert fmt(sp.Symbol("x")) == "x" and fmt([[sp.Integer(1)], [sp.Symbol("y")]]) == "[[1], [y]]"


def test_bounded_printer_text_is_the_expression(monkeypatch: pytest.MonkeyPatch) -> None:
    """Unbounded, the prefix printer's text (used for expressions too large to print) parses back to the
    expression: signs, coefficients, powers, roots and functions come out right."""
    monkeypatch.setattr(show_cmd, "_PREFIX_LEAF_TREE", 3)  # walk down to tiny subexpressions
    a, b, x, y = sp.symbols("a b x y")
    e = (
        sp.expand((a + b - x) ** 4 * (x - 2 * y) ** 3)
        - sp.Rational(1, 2) * sp.sin(x + y) * (a - b) ** 5
        - 3 * a * x**2 * (b + y) ** 4 / (a + b) ** 2
        + sp.sqrt(a + x**2) * sp.cos(b) ** 3
        - 2.5 * y / sp.sqrt(x + b)
    )
    text = ShowFormat().prefix(e, limit=10**6)
    assert sp.expand(sp.sympify(text) - e) == 0, text
    assert ShowFormat().prefix(e) == text[:SHOW_PREFIX_CHARS]

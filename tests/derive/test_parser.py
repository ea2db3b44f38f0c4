"""The whitelist expression parser (derive.expr): grammar, symbols, hostile input."""

from __future__ import annotations

import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from derive.errors import (
    ExpressionError,
    ExpressionLimitError,
    NumericRangeError,
    UnknownNameError,
    UnsafeExpressionError,
)
from derive.expr import FUNCTIONS, MAX_CHARS, MAX_DEPTH, parse_expression, real_symbol
from tests.examples import examples

NAMES = {n: real_symbol(n) for n in ["x", "y", "theta", "I", "E", "N", "S", "beta", "gamma", "Q", "O", "x_dot"]}


def parse(text: str) -> sp.Expr:
    return parse_expression(text, NAMES, key="test", source="test.toml", model="m")


def test_arithmetic_and_functions() -> None:
    x, y = NAMES["x"], NAMES["y"]
    assert parse("x*sin(y) - y**2/2 + -x") == x * sp.sin(y) - y**2 / 2 - x
    assert parse("atan2(y, x) + Abs(x) + sqrt(x) + exp(log(y))") == sp.atan2(y, x) + sp.Abs(x) + sp.sqrt(x) + y
    assert parse("+x") == x
    for fname, (ctor, arity) in FUNCTIONS.items():
        args = ", ".join(["x", "y"][:arity])
        assert parse(f"{fname}({args})") == ctor(*[x, y][:arity])


def test_decimals_are_exact_rationals() -> None:
    assert parse("0.1") == sp.Rational(1, 10)
    assert parse("9.81*x") == sp.Rational(981, 100) * NAMES["x"]
    assert parse("1e-3") == sp.Rational(1, 1000)
    assert parse("pi/4") == sp.pi / 4


@pytest.mark.parametrize("name", ["I", "E", "N", "S", "beta", "gamma", "Q", "O"])
def test_sympy_names_are_plain_real_symbols(name: str) -> None:
    e = parse(name)
    assert isinstance(e, sp.Symbol)
    assert e == sp.Symbol(name, real=True)
    assert e.is_real
    assert e != sp.I and e != sp.E and not e.is_imaginary
    # I**2 stays I**2: it is a moment of inertia, not the imaginary unit.
    assert parse(f"{name}**2") == e**2 and parse(f"{name}**2") != -1


@pytest.mark.parametrize(
    "text, phrase",
    [
        ("x.real", "attribute access 'x.real'"),
        ("x[0]", "subscript 'x[0]'"),
        ("lambda: x", "lambda"),
        ("(lambda: 1)()", "call of 'lambda: 1' is not allowed"),
        ("'abc'", "string literal"),
        ("foo(x)", "call of undeclared function 'foo'"),
        ("eval('1')", "call of undeclared function 'eval'"),
        ("__import__('os').system('touch /tmp/x')", "attribute access \"__import__('os').system\""),
        ("__import__('os')", "call of undeclared function '__import__'"),
        ("sin(x=1)", "keyword arguments"),
        ("x if y else 1", "conditional expression"),
        ("x < y", "comparison"),
        ("x and y", "boolean operator"),
        ("[x for x in y]", "comprehension"),
        ("x % y", "operator in 'x % y' is not allowed"),
        ("x // y", "operator in 'x // y' is not allowed"),
        ("~x", "operator in '~x' is not allowed"),
        ("(x, y)", "tuple"),
        ("f'{x}'", "string"),
        ("1j*x", "complex literal"),
        ("True*x", "bool literal"),
        ("(y := 2)", "assignment expression"),
    ],
)
def test_forbidden_constructs(text: str, phrase: str) -> None:
    with pytest.raises(UnsafeExpressionError) as info:
        parse(text)
    msg = str(info.value)
    assert phrase in msg
    assert "test.toml" in msg and "key 'test'" in msg


def test_unknown_name_names_token_and_hint() -> None:
    with pytest.raises(UnknownNameError, match=r"unknown name 'thetaa'; did you mean 'theta'\?; use x"):
        parse_expression("x + thetaa", NAMES, key="k", hint="use x")
    with pytest.raises(UnknownNameError, match=r"unknown name 'omega'; use x$"):
        parse_expression("x + omega", NAMES, key="k", hint="use x")


def test_a_mistyped_table_is_named_with_a_suggestion() -> None:
    from derive import loads
    from derive.errors import SchemaError

    text = 'name = "a"\ncoordinates = ["y"]\nlagrangian = "y_dot**2/2 - y"\n[[guard]]\nname = "f"\nh = "-y"\n'
    with pytest.raises(SchemaError, match=r"unknown key 'guard'; did you mean 'guards'\?"):
        loads(text)
    with pytest.raises(SchemaError, match=r"unknown key 'colour'; allowed keys"):
        loads(text.replace("[[guard]]", "colour = 1\n[[guards]]"))


@pytest.mark.parametrize(
    "text, phrase",
    [
        ("sin(x, y)", "sin takes 1 argument, got 2"),
        ("atan2(x)", "atan2 takes 2 arguments, got 1"),
        ("sin", "used without arguments"),
        ("x +", "syntax error"),
        ("", "empty"),
        ("x/0", "division by zero"),
        ("log(0)", "infinite or undefined"),
    ],
)
def test_malformed(text: str, phrase: str) -> None:
    with pytest.raises(ExpressionError, match=phrase):
        parse(text)


def test_non_string_rejected() -> None:
    with pytest.raises(ExpressionError, match="expected an expression string, got list"):
        parse_expression(["x"], NAMES, key="k")


@pytest.mark.parametrize(
    "text, phrase",
    [
        ("x**10**10**10", "exceeds the limit"),
        ("9**9**9**9", "exceeds the limit"),
        ("x**100000", "exceeds the limit"),
        ("x**-1000", "exceeds the limit"),
        ("(10**40)**60", "too many digits"),
        ("1" * 60, "more than 40 digits"),
        ("1e999*x", "not finite"),
        ("(" * (MAX_DEPTH + 1) + "x" + ")" * (MAX_DEPTH + 1), "nests deeper"),
        ("-" * 500 + "x", "nests deeper"),
        ("-" * (MAX_CHARS - 1) + "x", "too deeply nested"),
        ("x**" * 300 + "x", "nests deeper"),
        ("x+" * (MAX_CHARS // 2) + "x", "characters; the limit is"),
        ("x+" * (MAX_CHARS // 2 - 1) + "x", "more than 2000 syntax nodes"),
        ("sin(" * 1000 + "x" + ")" * 1000, "characters; the limit is"),
        ("(" * 100000 + "x" + ")" * 100000, "characters; the limit is"),
    ],
)
def test_resource_limits(text: str, phrase: str) -> None:
    with pytest.raises(ExpressionLimitError, match=phrase):
        parse(text)


def test_wide_expressions_within_limits_parse() -> None:
    text = " + ".join(f"{k}*x**{k % 7}" for k in range(300))
    assert parse(text).has(NAMES["x"])
    nested = "(" * MAX_DEPTH + "x" + ")" * MAX_DEPTH
    assert parse(nested) == NAMES["x"]


def test_injection_creates_nothing(tmp_path: object) -> None:
    import pathlib

    target = pathlib.Path(str(tmp_path)) / "pwned"
    for payload in [
        f"__import__('os').system('touch {target}')",
        f"open('{target}', 'w')",
        f"exec(\"open('{target}','w')\")",
        "().__class__.__bases__[0].__subclasses__()",
    ]:
        with pytest.raises(UnsafeExpressionError):
            parse(payload)
    assert not target.exists()


# Round trip: printing a random whitelisted expression and parsing it back gives
# the same SymPy expression (the parser builds exactly what the text says).
_atoms = st.sampled_from(["x", "y", "theta", "I", "2", "3", "pi"])


@st.composite
def _exprs(draw: st.DrawFn, depth: int = 0) -> str:
    if depth > 3 or draw(st.booleans()):
        return draw(_atoms)
    kind = draw(st.sampled_from(["+", "-", "*", "/", "f", "neg", "pow"]))
    a = draw(_exprs(depth + 1))
    if kind == "f":
        fn = draw(st.sampled_from(["sin", "cos", "exp", "sqrt", "atan"]))
        return f"{fn}({a})"
    if kind == "neg":
        return f"-({a})"
    if kind == "pow":
        return f"({a})**{draw(st.integers(-3, 4))}"
    b = draw(_exprs(depth + 1))
    if kind == "/" and b in ("0",):
        b = "2"
    return f"({a}) {kind} ({b})"


@settings(max_examples=examples(150), deadline=None)
@given(_exprs())
def test_matches_sympy_on_trusted_text(text: str) -> None:
    # sympify is used here only on text the test generated itself, to check
    # that the whitelist parser builds the same expression SymPy would.
    local = {n: s for n, s in NAMES.items()}
    try:
        expected = sp.sympify(text, locals=local)
    except (ZeroDivisionError, ValueError):
        return
    if expected.has(sp.zoo, sp.nan, sp.oo):
        return
    try:
        got = parse(text)
    except ExpressionError as exc:
        assert "division by zero" in str(exc) or "undefined" in str(exc)
        return
    except NumericRangeError as exc:
        # The parser refuses a constant subexpression that is not a finite real
        # number (sqrt of a negative constant, for example); SymPy's own
        # evaluation of the same text must then contain one.
        assert "not a finite real" in str(exc) or "magnitude" in str(exc)
        assert _has_nonreal_constant(expected) or "magnitude" in str(exc), (text, expected)
        return
    assert sp.simplify(got - expected) == 0


def _has_nonreal_constant(expr: sp.Expr) -> bool:
    for sub in sp.preorder_traversal(expr):
        if isinstance(sub, sp.Expr) and sub.is_number:
            value = complex(sub.evalf(30))
            if value.imag != 0 or value != value or abs(value) == float("inf"):
                return True
    return False

"""Whitelist parser from model-file strings to SymPy expressions.

Model files are data, never code: this module does not call ``eval``,
``exec``, ``sympify`` or ``parse_expr`` on file content.  A string is parsed
by Python's ``ast`` module (which builds a syntax tree and runs nothing), and
the tree is walked iteratively; every node must be one of

* a number literal (``int`` or finite ``float``; decimals become exact
  rationals, ``0.1 -> 1/10``),
* a declared name, each of which becomes a plain real ``sympy.Symbol`` even
  where SymPy gives the name a meaning (``I``, ``E``, ``N``, ``S``, ``beta``,
  ``gamma`` ...), or the constant ``pi``,
* ``+ - * / **``, unary ``-``/``+`` and parentheses,
* a call of one of the whitelisted functions in :data:`FUNCTIONS` with its
  fixed number of positional arguments.

Everything else (attribute access, subscripts, lambdas, strings, keyword
arguments, comprehensions, comparisons, unknown names or functions) is
rejected with an error naming the file, the key and the offending token.

Resource limits keep a hostile file from exhausting memory or time:
:data:`MAX_CHARS` characters, :data:`MAX_DEPTH` levels of nesting,
:data:`MAX_NODES` syntax nodes, numeric exponents of magnitude at most
:data:`MAX_EXPONENT`, and literals of at most :data:`MAX_LITERAL_DIGITS`
digits.

Numeric limits keep SymPy's exact arithmetic and double-precision code
generation well defined: a non-zero literal must have magnitude in
[:data:`MIN_LITERAL`, :data:`MAX_LITERAL`] (1e-30 to 1e30; every SI-unit model
we know fits, e.g. a micro-scale inertia of 1e-13 kg m^2), and every numeric
constant of the parsed expression, after exact arithmetic on literals (``10**40``),
must be zero or of magnitude in [1e-100, 1e100] (:data:`MAX_CONSTANT`).  Constant
exponents are checked numerically (mpmath via ``evalf`` at bounded precision),
never through SymPy's assumption system.  Function calls nest at most
:data:`MAX_CALL_DEPTH` deep, hyperbolic functions within each other at most
:data:`MAX_HYPERBOLIC_DEPTH` deep.  Declared names are at most
:data:`MAX_NAME_LENGTH` characters.
"""

from __future__ import annotations

import ast
import difflib
import keyword
import math
import re
from collections.abc import Callable, Mapping

import sympy as sp

from derive import budget as budget_mod
from derive.budget import boundary, shorten, step_error
from derive.errors import (
    ExpressionError,
    ExpressionLimitError,
    ModelError,
    NumericRangeError,
    UnknownNameError,
    UnsafeExpressionError,
)

MAX_CHARS = 4000
MAX_DEPTH = 40
MAX_NODES = 2000
MAX_EXPONENT = 64
MAX_LITERAL_DIGITS = 40
#: Smallest and largest magnitude of a non-zero number literal.
MIN_LITERAL = 1e-30
MAX_LITERAL = 1e30
#: Largest magnitude (and reciprocal of the smallest) of a numeric constant after exact arithmetic.
MAX_CONSTANT = 1e100
#: Deepest nesting of function calls (``tanh(tanh(...))``): SymPy's derivatives and
#: assumption queries grow steeply with it.
MAX_CALL_DEPTH = 10
#: Deepest nesting of sinh, cosh and tanh within each other: SymPy's ``tanh._eval_is_real``
#: is exponential in it (five nested tanh of a square root took minutes to substitute into).
MAX_HYPERBOLIC_DEPTH = 4
HYPERBOLIC = frozenset({"sinh", "cosh", "tanh"})
#: Longest declared name (model, guard, symmetry, coordinate, control, parameter).
MAX_NAME_LENGTH = 64
#: Decimal digits used to evaluate constant subexpressions numerically.
EVAL_DIGITS = 30

#: Whitelisted functions: name -> (SymPy constructor, number of arguments).
FUNCTIONS: dict[str, tuple[Callable[..., sp.Expr], int]] = {
    "sin": (sp.sin, 1),
    "cos": (sp.cos, 1),
    "tan": (sp.tan, 1),
    "asin": (sp.asin, 1),
    "acos": (sp.acos, 1),
    "atan": (sp.atan, 1),
    "atan2": (sp.atan2, 2),
    "sinh": (sp.sinh, 1),
    "cosh": (sp.cosh, 1),
    "tanh": (sp.tanh, 1),
    "exp": (sp.exp, 1),
    "log": (sp.log, 1),
    "sqrt": (sp.sqrt, 1),
    "Abs": (sp.Abs, 1),
}

#: The functions a controller's law may call as well (:mod:`derive.control`): saturations and
#: switches, which a Lagrangian or a guard may not use (they are not smooth).
LAW_FUNCTIONS: dict[str, tuple[Callable[..., sp.Expr], int]] = {
    **FUNCTIONS,
    "min": (sp.Min, 2),
    "max": (sp.Max, 2),
    "sign": (sp.sign, 1),
}

#: Names that are not available for coordinates, controls or parameters.
RESERVED = frozenset(LAW_FUNCTIONS) | {"pi"}

_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def check_identifier(name: str) -> str | None:
    """Return why ``name`` cannot be a declared name, or None if it can.

    The whole string must match (``re.fullmatch``: a trailing newline is not
    accepted) and it is at most :data:`MAX_NAME_LENGTH` characters long.
    """
    if len(name) > MAX_NAME_LENGTH:
        return f"is {len(name)} characters long; names are limited to {MAX_NAME_LENGTH} characters"
    if not _IDENTIFIER.fullmatch(name):
        return "must start with a letter and contain only letters, digits and '_'"
    if keyword.iskeyword(name) or keyword.issoftkeyword(name):
        return "is a Python keyword, which the expression syntax cannot use as a name"
    if name in RESERVED:
        return "is reserved for a function or constant of the expression syntax"
    return None


def real_symbol(name: str) -> sp.Symbol:
    """The canonical SymPy symbol impactgen uses for a declared name."""
    return sp.Symbol(name, real=True)


_BINOPS: dict[type[ast.operator], str] = {
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.Pow: "**",
}


def _describe(node: ast.AST, text: str) -> str:
    """A short token for an error message: the source segment or the node type."""
    seg = ast.get_source_segment(text, node)
    if seg is None:
        seg = type(node).__name__
    if len(seg) > 60:
        seg = seg[:57] + "..."
    return seg


def _forbidden(node: ast.AST) -> str:
    kinds: dict[type[ast.AST], str] = {
        ast.Attribute: "attribute access",
        ast.Subscript: "subscript",
        ast.Lambda: "lambda",
        ast.ListComp: "comprehension",
        ast.GeneratorExp: "comprehension",
        ast.SetComp: "comprehension",
        ast.DictComp: "comprehension",
        ast.Compare: "comparison",
        ast.BoolOp: "boolean operator",
        ast.IfExp: "conditional expression",
        ast.NamedExpr: "assignment expression",
        ast.Starred: "starred argument",
        ast.JoinedStr: "string",
        ast.List: "list",
        ast.Tuple: "tuple",
        ast.Dict: "dict",
        ast.Set: "set",
        ast.Await: "await",
        ast.Yield: "yield",
        ast.YieldFrom: "yield",
    }
    for cls, label in kinds.items():
        if isinstance(node, cls):
            return label
    return type(node).__name__


def _literal(value: object, token: str, fail: Callable[[type[ExpressionError], str], ExpressionError]) -> sp.Expr:
    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "string" if isinstance(value, str | bytes) else type(value).__name__
        raise fail(UnsafeExpressionError, f"{kind} literal {token!r} is not allowed")
    if isinstance(value, int):
        if len(str(abs(value))) > MAX_LITERAL_DIGITS:
            raise fail(
                ExpressionLimitError, f"integer literal {token[:20]}... has more than {MAX_LITERAL_DIGITS} digits"
            )
        if value != 0 and abs(value) > MAX_LITERAL:
            raise fail(
                ExpressionLimitError,
                f"integer literal {token[:24]!r} has magnitude above the limit {MAX_LITERAL:g}; "
                "rescale the model's units",
            )
        return sp.Integer(value)
    if not math.isfinite(value):
        raise fail(ExpressionLimitError, f"number literal {token!r} is not finite")
    if value == 0.0 and any(ch in "123456789" for ch in token.lower().split("e")[0]):
        raise fail(
            ExpressionLimitError,
            f"number literal {token!r} underflows to 0 in double precision; it is outside the range "
            f"{MIN_LITERAL:g} <= |x| <= {MAX_LITERAL:g} (or exactly 0); rescale the model's units",
        )
    if value != 0.0 and not (MIN_LITERAL <= abs(value) <= MAX_LITERAL):
        raise fail(
            ExpressionLimitError,
            f"number literal {token!r} is outside the range {MIN_LITERAL:g} <= |x| <= {MAX_LITERAL:g} "
            "(or exactly 0); rescale the model's units",
        )
    # repr() of a float is the shortest string that round-trips, i.e. the
    # literal as written for ordinary decimals; Rational makes it exact.
    return sp.Rational(repr(value))


def constant_value(expr: sp.Expr, digits: int = EVAL_DIGITS) -> complex | None:
    """The numerical value of a constant expression (no free symbols), or None.

    Evaluated by mpmath through ``evalf`` at ``digits`` decimal digits (bounded
    precision, no assumption queries).  None means "could not be evaluated to a
    number".  Overflow gives an infinite component.
    """
    try:
        v = expr.evalf(digits)
        re_, im_ = v.as_real_imag()
        return complex(float(re_), float(im_))
    except (TypeError, ValueError, ArithmeticError, AttributeError):
        return None


def is_finite_real(value: complex | None, rel: float = 1e-12) -> bool:
    """True for a finite value whose imaginary part is rounding noise."""
    if value is None or not (math.isfinite(value.real) and math.isfinite(value.imag)):
        return False
    return abs(value.imag) <= rel * max(1.0, abs(value.real))


def _digits(x: sp.Expr) -> float:
    """log10 of the magnitude of a rational number (0 for zero)."""
    r = sp.Rational(x)
    if r == 0:
        return 0.0
    return max(len(str(abs(r.p))), len(str(r.q)))


def parse_expression(
    text: object,
    names: Mapping[str, sp.Symbol],
    *,
    key: str,
    source: str | None = None,
    model: str | None = None,
    hint: str | None = None,
    functions: Mapping[str, tuple[Callable[..., sp.Expr], int]] | None = None,
) -> sp.Expr:
    """Parse one expression string with the whitelist grammar.

    Runs within a :data:`derive.budget.STEP_SECONDS` budget; an unexpected
    failure while building the SymPy expression becomes an ExpressionError
    naming the key (never a bare SymPy or arithmetic exception).

    Args:
        text: the string from the model file (anything else is a type error).
        names: the names allowed here, mapped to their symbols.
        key: where the string sits in the file, e.g. ``"guards[0].h"``.
        source: the file, for error messages.
        model: the model name, for error messages.
        hint: appended to unknown-name errors (e.g. which names are allowed).
        functions: the callable functions (default :data:`FUNCTIONS`; controller laws use
            :data:`LAW_FUNCTIONS`).

    Returns:
        The SymPy expression.

    Raises:
        UnsafeExpressionError, UnknownNameError, ExpressionLimitError, ExpressionError,
        BudgetExceededError.
    """
    part = f"key '{key}'"
    shown = shorten(text) if isinstance(text, str) else ""

    def overrun(seconds: float) -> ModelError:
        return step_error(seconds, model=model, part=part, what=f"parsing {shown!r}", source=source)

    def wrap(exc: BaseException) -> ModelError:
        msg = f"cannot build {shown!r}: {type(exc).__name__}: {shorten(str(exc), 160)}"
        return ExpressionError(msg, model=model, part=part, source=source)

    with boundary(wrap, seconds=budget_mod.STEP_SECONDS, overrun=overrun):
        return _parse(text, names, key=key, source=source, model=model, hint=hint, functions=functions)


def _parse(
    text: object,
    names: Mapping[str, sp.Symbol],
    *,
    key: str,
    source: str | None = None,
    model: str | None = None,
    hint: str | None = None,
    functions: Mapping[str, tuple[Callable[..., sp.Expr], int]] | None = None,
) -> sp.Expr:
    """The body of :func:`parse_expression` (same arguments; no budget, no boundary)."""
    part = f"key '{key}'"
    funcs = FUNCTIONS if functions is None else functions

    def fail(cls: type[ExpressionError], msg: str) -> ExpressionError:
        return cls(msg, model=model, part=part, source=source)

    if not isinstance(text, str):
        raise fail(ExpressionError, f"expected an expression string, got {type(text).__name__}")
    if len(text) > MAX_CHARS:
        raise fail(ExpressionLimitError, f"expression has {len(text)} characters; the limit is {MAX_CHARS}")
    if not text.strip():
        raise fail(ExpressionError, "expression is empty")
    # Nesting is bounded before the parser sees the text, so that neither
    # CPython's parser nor SymPy recurses deeply on hostile input.
    depth = 0
    for ch in text:
        if ch in "([{":
            depth += 1
            if depth > MAX_DEPTH:
                raise fail(ExpressionLimitError, f"expression nests deeper than {MAX_DEPTH} levels")
        elif ch in ")]}":
            depth -= 1
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        msg = exc.msg if exc.msg else "invalid syntax"
        col = f" at column {exc.offset}" if exc.offset else ""
        raise fail(ExpressionError, f"syntax error{col}: {msg}") from None
    except (RecursionError, MemoryError, ValueError):
        raise fail(ExpressionLimitError, "expression is too deeply nested or too large") from None
    src = text.strip()

    # Iterative post-order walk with an explicit depth bound.
    count = 0
    stack: list[tuple[ast.AST, int, bool, int, int]] = [(tree.body, 1, False, 0, 0)]
    values: dict[int, sp.Expr] = {}
    while stack:
        node, level, expanded, calls, hyper = stack.pop()
        if level > MAX_DEPTH:
            raise fail(ExpressionLimitError, f"expression nests deeper than {MAX_DEPTH} levels")
        if not expanded:
            count += 1
            if count > MAX_NODES:
                raise fail(ExpressionLimitError, f"expression has more than {MAX_NODES} syntax nodes")
            children: list[ast.AST]
            if isinstance(node, ast.BinOp):
                if type(node.op) not in _BINOPS:
                    raise fail(
                        UnsafeExpressionError, f"operator in {_describe(node, src)!r} is not allowed; use + - * / **"
                    )
                children = [node.left, node.right]
            elif isinstance(node, ast.UnaryOp):
                if not isinstance(node.op, ast.USub | ast.UAdd):
                    raise fail(UnsafeExpressionError, f"operator in {_describe(node, src)!r} is not allowed")
                children = [node.operand]
            elif isinstance(node, ast.Call):
                if not isinstance(node.func, ast.Name):
                    what = _forbidden(node.func) if isinstance(node.func, ast.Attribute | ast.Subscript) else "call of"
                    raise fail(
                        UnsafeExpressionError,
                        f"{what} {_describe(node.func, src)!r} is not allowed; only {', '.join(funcs)} may be called",
                    )
                fname = node.func.id
                if fname not in funcs:
                    raise fail(
                        UnsafeExpressionError,
                        f"call of undeclared function {fname!r}; allowed functions are {', '.join(funcs)}",
                    )
                if node.keywords:
                    raise fail(UnsafeExpressionError, f"keyword arguments in {_describe(node, src)!r} are not allowed")
                arity = funcs[fname][1]
                if len(node.args) != arity:
                    raise fail(
                        ExpressionError,
                        f"{fname} takes {arity} argument{'s' if arity > 1 else ''}, got {len(node.args)}",
                    )
                children = list(node.args)
            elif isinstance(node, ast.Constant):
                values[id(node)] = _literal(node.value, _describe(node, src), fail)
                continue
            elif isinstance(node, ast.Name):
                name = node.id
                if name in names:
                    values[id(node)] = names[name]
                elif name == "pi":
                    values[id(node)] = sp.pi
                elif name in funcs:
                    raise fail(ExpressionError, f"function {name!r} used without arguments")
                else:
                    close = difflib.get_close_matches(name, [*names, "pi", *funcs], n=1, cutoff=0.75)
                    extra = (f"; did you mean '{close[0]}'?" if close else "") + (f"; {hint}" if hint else "")
                    raise fail(UnknownNameError, f"unknown name {name!r}{extra}")
                continue
            else:
                raise fail(UnsafeExpressionError, f"{_forbidden(node)} {_describe(node, src)!r} is not allowed")
            stack.append((node, level, True, calls, hyper))
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in HYPERBOLIC:
                hyper += 1
                if hyper > MAX_HYPERBOLIC_DEPTH:
                    raise fail(
                        ExpressionLimitError,
                        f"hyperbolic functions ({', '.join(sorted(HYPERBOLIC))}) nest deeper than "
                        f"{MAX_HYPERBOLIC_DEPTH} levels (in {_describe(node, src)!r}); SymPy's realness checks "
                        "of nested tanh grow exponentially",
                    )
            if isinstance(node, ast.Call):
                calls += 1
                if calls > MAX_CALL_DEPTH:
                    raise fail(
                        ExpressionLimitError,
                        f"function calls nest deeper than {MAX_CALL_DEPTH} levels "
                        f"(in {_describe(node, src)!r}); SymPy's cost grows steeply with function nesting",
                    )
            # Chains of + - * / build flat SymPy sums and products, so only
            # calls, unary operators and powers count as nesting.
            flat = isinstance(node, ast.BinOp) and not isinstance(node.op, ast.Pow)
            for child in reversed(children):
                stack.append((child, level if flat else level + 1, False, calls, hyper))
            continue

        # Children are done: build this node.
        if isinstance(node, ast.BinOp):
            a, b = values.pop(id(node.left)), values.pop(id(node.right))
            op = type(node.op)
            if op is ast.Add:
                values[id(node)] = a + b
            elif op is ast.Sub:
                values[id(node)] = a - b
            elif op is ast.Mult:
                values[id(node)] = a * b
            elif op is ast.Div:
                if b == 0:
                    raise fail(ExpressionError, f"division by zero in {_describe(node, src)!r}")
                values[id(node)] = a / b
            else:
                if not b.free_symbols:
                    bval = complex(int(b.p) / int(b.q)) if b.is_Rational else constant_value(b)
                    if bval is None or not is_finite_real(bval):
                        raise fail(ExpressionError, f"exponent in {_describe(node, src)!r} is not a finite real number")
                    bnum = bval.real
                    if abs(bnum) > MAX_EXPONENT:
                        raise fail(
                            ExpressionLimitError,
                            f"exponent in {_describe(node, src)!r} exceeds the limit |p| <= {MAX_EXPONENT}",
                        )
                    if a.is_Rational and b.is_Integer and _digits(a) * abs(int(b)) > 4 * MAX_LITERAL_DIGITS:
                        raise fail(ExpressionLimitError, f"power {_describe(node, src)!r} has too many digits")
                values[id(node)] = a**b
        elif isinstance(node, ast.UnaryOp):
            v = values.pop(id(node.operand))
            values[id(node)] = -v if isinstance(node.op, ast.USub) else v
        else:
            assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            args = [values.pop(id(a)) for a in node.args]
            value = funcs[node.func.id][0](*args)
            infinite = value.has(sp.zoo, sp.nan, sp.oo, -sp.oo)  # reported below as infinite or undefined
            if not value.free_symbols and not value.is_Rational and not infinite:
                # A constant call that is not a finite real (acos(2), sqrt(atan(-pi/2))) is rejected
                # here, before SymPy's evaluation of the calls around it works on complex constants
                # (which can take minutes when they nest). derive.model checks parameter constants.
                if not is_finite_real(constant_value(value)):
                    raise NumericRangeError(
                        f"the constant subexpression {shorten(str(value), 60)} is not a finite real number "
                        "at the default parameters (nor at any: it depends on none)",
                        model=model,
                        part=part,
                        source=source,
                    )
            values[id(node)] = value
    result = values[id(tree.body)]
    if result.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
        raise fail(ExpressionError, "expression evaluates to an infinite or undefined value")
    for num in result.atoms(sp.Rational):
        if num != 0 and not (1 / MAX_CONSTANT <= abs(num) <= MAX_CONSTANT):
            raise fail(
                ExpressionLimitError,
                f"the constant {_short_number(num)} (after exact arithmetic on the literals) is outside "
                f"{1 / MAX_CONSTANT:g} <= |c| <= {MAX_CONSTANT:g}; rescale the model's units",
            )
    return result


def _short_number(num: sp.Rational) -> str:
    """A bounded rendering of a possibly huge rational for messages."""
    text = str(num)
    return text if len(text) <= 30 else f"~{float(sp.Float(num, 5)):.3g}"

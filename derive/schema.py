"""Reading model and controller files as data: the size limit, the TOML parse, the key checks.

A model file is data, never code: it is read as bytes (at most :data:`MAX_FILE_BYTES`), decoded as
UTF-8 and parsed by :mod:`tomllib`; :func:`check_keys` then holds every table to its allowed keys.
The model loader (:mod:`derive.loader`), the controller files (:mod:`derive.control`) and the
parameter scans of ``impactgen stability`` read their files through :func:`read_model_data` and
:func:`read_toml_file`, so the limits and the messages are the same everywhere.
"""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from derive.errors import ModelFileError, SchemaError
from derive.model import FileContext

__all__ = [
    "MAX_FILE_BYTES",
    "builtin_names",
    "builtin_path",
    "builtin_text",
    "check_keys",
    "did_you_mean",
    "parse_toml",
    "read_model_data",
    "read_toml_file",
]

#: Largest model or controller file accepted, in bytes.
MAX_FILE_BYTES = 256 * 1024


def builtin_names() -> list[str]:
    """Names of the built-in models shipped in ``derive/models``."""
    root = resources.files("derive.models")
    return sorted(p.name[: -len(".toml")] for p in root.iterdir() if p.name.endswith(".toml"))


def builtin_path(name: str) -> str:
    """The packaged TOML text's location for a built-in model (for messages)."""
    return f"derive/models/{name}.toml"


def builtin_text(name: str) -> str:
    """The TOML text of the built-in model ``name`` (a ModelFileError naming the built-ins if unknown)."""
    if name not in builtin_names():
        raise ModelFileError(f"unknown built-in model {name!r}; built-in models are {', '.join(builtin_names())}")
    return resources.files("derive.models").joinpath(f"{name}.toml").read_text(encoding="utf-8")


def parse_toml(text: str, source: str | None) -> dict[str, Any]:
    """``text`` parsed as TOML, or a ModelFileError naming ``source`` and the parser's message."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(f"invalid TOML: {exc}", source=source) from None


def read_toml_file(path: Path, source: str) -> dict[str, Any]:
    """The TOML file at ``path`` as data: at most :data:`MAX_FILE_BYTES`, UTF-8, valid TOML.

    Raises:
        ModelFileError: the file is too large, unreadable, not UTF-8 or not TOML (``source`` named).
    """
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ModelFileError(f"file is {size} bytes; the limit is {MAX_FILE_BYTES}", source=source)
        raw = path.read_bytes()
    except OSError as exc:
        raise ModelFileError(f"cannot read file: {exc.strerror}", source=source) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ModelFileError("file is not UTF-8 text", source=source) from None
    return parse_toml(text, source)


def read_model_data(spec: str | Path) -> tuple[dict[str, Any], str]:
    """A built-in model's name or a model file's path -> (its TOML data, its source for messages)."""
    s = str(spec)
    if isinstance(spec, str) and s in builtin_names():
        return parse_toml(builtin_text(s), builtin_path(s)), builtin_path(s)
    path = Path(s)
    if not path.exists():
        hint = "" if s.endswith(".toml") else f"; built-in models are {', '.join(builtin_names())}"
        raise ModelFileError(f"no built-in model or file named {s!r}{hint}")
    if not path.is_file():
        raise ModelFileError(f"{s!r} is not a file")
    return read_toml_file(path, s), s


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest choice within a small edit distance, else ``""``."""
    options = list(choices)
    close = difflib.get_close_matches(word, options, n=1, cutoff=0.75)
    if not close and "_" in word:
        # the same first word (position_reset for position_map): the one key that starts like it
        head = word.split("_", 1)[0] + "_"
        close = [c for c in options if c.startswith(head)]
        close = close if len(close) == 1 else []
    return f"; did you mean '{close[0]}'?" if close else ""


def check_keys(table: Mapping[str, Any], spec: Mapping[str, bool], where: str, ctx: FileContext) -> None:
    """Every key of ``table`` is in ``spec`` (name -> required) and every required key is present."""
    # Unknown keys first: a mistyped table ([[guard]]) is named as such, not as a missing [[guards]].
    for key in table:
        if key not in spec:
            raise ctx.err(
                SchemaError,
                f"unknown key '{key}'{did_you_mean(key, spec)}; allowed keys are {', '.join(spec)}",
                where,
            )
    for key, required in spec.items():
        if required and key not in table:
            raise ctx.err(SchemaError, f"missing required key '{key}'", where)

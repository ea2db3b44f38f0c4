"""The parser the command-line reference (cli.md) documents: ``impactgen.cli.build_parser()``.

sphinx-argparse reads every help and description string as reStructuredText, but impactgen's are
plain text for ``--help`` on a terminal (``max |multiplier|``, ``casadi/*.casadi``); this escapes
the characters reStructuredText would read as markup, and changes nothing else.
"""

from __future__ import annotations

import argparse
import re

from impactgen.cli import build_parser

_MARKUP = re.compile(r"([*|`\\])")


def _escape(text: str | None) -> str | None:
    return None if text is None else _MARKUP.sub(r"\\\1", text)


def _escape_parser(parser: argparse.ArgumentParser) -> None:
    parser.description = _escape(parser.description)
    parser.epilog = _escape(parser.epilog)
    for action in parser._actions:
        if action.help not in (None, argparse.SUPPRESS):
            action.help = _escape(action.help)
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                choice.help = _escape(choice.help)
            for sub in action.choices.values():
                _escape_parser(sub)


def parser() -> argparse.ArgumentParser:
    """``impactgen.cli.build_parser()``, its help texts escaped for reStructuredText."""
    p = build_parser()
    _escape_parser(p)
    return p

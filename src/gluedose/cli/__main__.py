"""``gluedose`` command line: user errors print one line and exit 2; bugs keep tracebacks."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from gluedose import __version__
from gluedose.cli import (
    _audit,
    _commands,
    _health,
    _identify,
    _reproduce,
    _runtime,
    _sweep,
    _tune,
    _users,
    _whatif,
)
from gluedose.errors import GluedoseError

_MODULES = [_commands, _sweep, _reproduce, _identify, _tune, _runtime, _users, _audit,
            _health, _whatif]
try:  # the dosing-line and report commands live in their own modules
    from gluedose.cli import _line

    _MODULES.append(_line)
except ImportError:  # pragma: no cover - only while a module is not yet part of the tree
    pass


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as GluedoseError-style exit status 2 and one line."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full parser with every subcommand."""
    parser = _Parser(
        prog="gluedose",
        description="Glue dosing control: the paper's improved ADRC, baselines, honest benchmarks.",
    )
    parser.add_argument("--version", action="version", version=f"gluedose {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in _MODULES:
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script and ``python -m gluedose``."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except GluedoseError as exc:
        msg = " ".join(str(exc).split())
        print(f"gluedose {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

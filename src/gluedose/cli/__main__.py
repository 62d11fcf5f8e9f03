"""``gluedose`` command line: user errors print one line and exit 2; bugs keep tracebacks."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from types import ModuleType

from gluedose import __version__
from gluedose.errors import GluedoseError

#: The command modules, in the order of ``gluedose --help``; each has ``add_parser(sub)``.
_MODULES = ["_commands", "_sweep", "_reproduce", "_identify", "_tune", "_floor", "_runtime",
            "_history", "_users", "_audit", "_line", "_health", "_whatif"]
#: Commands whose module is light to import (no numba, scipy or matplotlib): parsed alone, so
#: ``gluedose history`` answers in well under a second.
_LIGHT = {"history": "_history", "audit": "_audit", "users": "_users"}


def _module(name: str) -> ModuleType:
    return importlib.import_module(f"gluedose.cli.{name}")


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as GluedoseError-style exit status 2 and one line."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The full parser with every subcommand (``only``: that command module alone)."""
    parser = _Parser(
        prog="gluedose",
        description="Glue dosing control: the paper's improved ADRC, baselines, honest benchmarks.",
    )
    parser.add_argument("--version", action="version", version=f"gluedose {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in [only] if only is not None else _MODULES:
        _module(name).add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script and ``python -m gluedose``."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    light = _LIGHT.get(args_list[0]) if args_list else None
    args = build_parser(light).parse_args(args_list)
    try:
        return int(args.func(args))
    except GluedoseError as exc:
        msg = " ".join(str(exc).split())
        print(f"gluedose {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

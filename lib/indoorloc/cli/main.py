"""Entry point: ``indoorloc`` and ``python -m indoorloc``."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from .. import __version__
from ..logs import LogFormatError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="indoorloc",
        description="Indoor localization of a mobile robot by sensor fusion "
        "(companion to Zhou 2011): run the book's experiments, simulate, localize logs.",
    )
    parser.add_argument("--version", action="version", version=f"indoorloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from .. import cli as pkg

    for mod in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{pkg.__name__}.{mod.name}")
        if hasattr(module, "add_command"):
            module.add_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except LogFormatError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        return 2
    except (KeyError, ValueError, FileNotFoundError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"indoorloc {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

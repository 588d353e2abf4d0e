"""``pendulum-companion``: the command line (a stable contract; subcommands live in
:mod:`companion.commands`)."""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__

#: Subcommand modules, in the order ``--help`` lists them.
COMMAND_MODULES = [
    "companion.commands.design",
    "companion.commands.analyze",
    "companion.commands.reproduce",
    "companion.commands.demo",
    "companion.commands.run",
    "companion.commands.params",
    "companion.commands.tune",
    "companion.commands.compare_optimizers",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pendulum-companion",
        description="Damp the pendulum swing of a hovering rotorcraft over MAVLink (ABC-tuned LQR).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

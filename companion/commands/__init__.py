"""Subcommands of ``pendulum-companion``: one module each, with ``register(subparsers)``.

A module's ``register`` adds its parser and sets ``func`` to a callable taking
the parsed ``argparse.Namespace`` and returning the process exit code.
"""

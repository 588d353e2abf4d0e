"""``pendulum-companion demo``: what ``make demo`` runs.

For now the offline reproduction of the paper's scenario (``reproduce``:
design, simulate, summary table, Figures 4/11/12 in ``out/``).  It will be
replaced by the live SITL + companion demo once those exist.
"""

from __future__ import annotations

from . import reproduce


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="run the demo (currently: the offline paper reproduction)")
    p.add_argument("--out", default="out", metavar="DIR", help="folder for the figures (default: out/)")
    p.set_defaults(func=run, no_plots=False)


def run(args) -> int:
    return reproduce.run(args)

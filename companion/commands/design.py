"""``pendulum-companion design``: one LQR design, its poles and margins.

    pendulum-companion design --q 7.4158 20.2363 0 0 --r 0.1 [--model FILE] [--json]

prints the gain row ``K`` (``u = -K x``, state ``[pos, phi, vel, phi_dot]``),
the closed-loop poles, the gain margin (range of loop-gain factor that keeps
the loop stable) and the delay margin.  Bad weights or an unusable model give
a clear message and exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys

from ..analysis import jsonable
from ..design import DesignError, delay_margin, gain_margin, lqr
from ..model import ModelError, load_model


def register(subparsers) -> None:
    p = subparsers.add_parser("design", help="LQR design for Q = diag(q11..q44), R",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--q", nargs=4, type=float, required=True, metavar=("Q11", "Q22", "Q33", "Q44"),
                   help="diagonal of Q for [pos, phi, vel, phi_dot]")
    p.add_argument("--r", type=float, required=True, metavar="R", help="input weight (> 0)")
    p.add_argument("--model", metavar="FILE", help="model YAML (default: params/model/ur_paper.yaml)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


def design_report(model, q, r) -> dict:
    """The design as a JSON-ready dict: K, poles ([re, im] pairs), margins, weights, model."""
    d = lqr(model, q, r)
    low, high = gain_margin(model, d.K)
    return jsonable({
        "K": d.K.tolist(),
        "poles": [[float(p.real), float(p.imag)] for p in d.poles],
        "gain_margin": [low, high],
        "delay_margin": delay_margin(model, d.K),
        "Q": [float(v) for v in q],
        "R": float(r),
        "model": model.source or model.name,
    })


def run(args) -> int:
    try:
        model = load_model(args.model)
        rep = design_report(model, args.q, args.r)
    except (ModelError, DesignError) as exc:
        print(f"design: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rep))
        return 0
    hi = "inf" if rep["gain_margin"][1] is None else f"{rep['gain_margin'][1]:.4g}"
    dm = "inf" if rep["delay_margin"] is None else f"{rep['delay_margin']:.4f} s"
    print(f"model  {rep['model']}")
    print(f"Q      diag({', '.join(f'{v:g}' for v in rep['Q'])}), R = {rep['R']:g}")
    print(f"K      [{', '.join(f'{v:.4f}' for v in rep['K'])}]   (u = -K [pos, phi, vel, phi_dot])")
    print(f"poles  {', '.join(f'{re:.4f}{im:+.4f}j' for re, im in rep['poles'])}")
    print(f"gain margin  loop gain x in ({rep['gain_margin'][0]:.4g}, {hi})   delay margin  {dm}")
    return 0

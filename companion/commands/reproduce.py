"""``pendulum-companion reproduce``: the paper's scenario, offline, claim by claim.

Designs the LQR from Table IV's Q (with R = 0.1, the value that reproduces the
printed K, and with the text's R = 1 for comparison), simulates the linear
(eq. 9) and nonlinear models from phi_x = 0.05 rad with and without Figure
12's 0.2 m/s^2 disturbance, prints each checkable claim of the paper beside
our figure, and writes Figures 4, 11 and 12 as PNG files.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..analysis import (PAPER_DISTURBANCE, PAPER_STEADY_STATE_X, PAPER_X0, agree_to_significant_digits, analyze,
                        steady_state)
from ..design import lqr
from ..gains import GainSetError, load_gainset, resolve_gainset_path
from ..model import ModelError, load_model

#: The weight the paper's text gives (its Table IV needs 0.1).
R_TEXT = 1.0
PAPER_GAINSET = "paper_table_iv"


def register(subparsers) -> None:
    p = subparsers.add_parser("reproduce", help="reproduce the paper's results offline (table + Figures 4, 11, 12)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out", metavar="DIR", help="folder for the PNG figures (default: out/)")
    p.add_argument("--no-plots", action="store_true", help="print the table only")
    p.set_defaults(func=run)


def _fmt_k(K) -> str:
    return "[" + ", ".join(f"{v:.4f}" for v in np.asarray(K).reshape(-1)) + "]"


def _s(value: float) -> str:
    return "never" if not np.isfinite(value) else f"{value:.2f} s"


def paper_claims(model=None, gainset=None) -> list[dict]:
    """Each checkable claim of the paper with our figure.

    Returns
    -------
    list of dict
        ``claim``, ``paper``, ``ours`` (text), ``holds`` (bool) and ``values``
        (the raw numbers).
    """
    model = load_model() if model is None else model
    gs = load_gainset(resolve_gainset_path(PAPER_GAINSET), model) if gainset is None else gainset
    K_printed, Q, R = gs.K[0], gs.Q[0], float(gs.R[0])
    ours = lqr(model, Q, R)
    text_r = lqr(model, Q, R_TEXT)
    rows = []

    def add(claim, paper, text, holds, **values):
        rows.append({"claim": claim, "paper": paper, "ours": text, "holds": bool(holds), "values": values})

    add("Table IV K from Q = diag(7.4158, 20.2363, 0, 0)", _fmt_k(K_printed),
        f"{_fmt_k(ours.K)} with R = {R:g}", agree_to_significant_digits(ours.K, K_printed, 4),
        K=ours.K.tolist(), R=R)
    add("Text: R = 1", "R = 1 (same Q)", f"{_fmt_k(text_r.K)}: not Table IV",
        not agree_to_significant_digits(text_r.K, K_printed, 4), K=text_r.K.tolist(), R=R_TEXT)

    settle = {}
    for nl in (False, True):
        kind = "nonlinear" if nl else "linear"
        settle[("open", kind)] = analyze(model, np.zeros(4), PAPER_X0, duration=40.0, nonlinear=nl)
        settle[("closed", kind)] = analyze(model, K_printed, PAPER_X0, duration=20.0, nonlinear=nl)
        settle[("dist", kind)] = analyze(model, K_printed, PAPER_X0, duration=20.0, nonlinear=nl,
                                         disturbance=PAPER_DISTURBANCE)

    ol = [settle[("open", k)]["settling_time_phi"] for k in ("linear", "nonlinear")]
    add("Fig. 4: open-loop swing takes > 20 s to die away", "> 20 s",
        f"phi into 2% band: {_s(ol[0])} (linear), {_s(ol[1])} (nonlinear)", min(ol) > 20.0,
        settling_time_phi=ol)
    cl = settle[("closed", "nonlinear")]
    cl_lin = settle[("closed", "linear")]
    add("Fig. 11: converges in an average time of 6 s", "~6 s",
        f"phi 2%: {_s(cl['settling_time_phi'])}, x 0.01 m: {_s(cl['settling_time_x'])}, "
        f"x 2% of peak: {_s(cl['settling_time_x_rel'])} (nonlinear)",
        max(cl["settling_time_phi"], cl["settling_time_x_rel"]) <= 6.0,
        settling_time_phi=cl["settling_time_phi"], settling_time_x=cl["settling_time_x"],
        settling_time_x_rel=cl["settling_time_x_rel"], linear_settling_time_phi=cl_lin["settling_time_phi"])
    add("Abstract: swing stabilised in less than 4 s", "< 4 s",
        f"phi 2%: {_s(cl['settling_time_phi'])} (nonlinear), {_s(cl_lin['settling_time_phi'])} (linear)",
        cl["settling_time_phi"] < 4.0 and cl_lin["settling_time_phi"] < 4.0,
        settling_time_phi=cl["settling_time_phi"])
    d = settle[("dist", "nonlinear")]
    x_ss = float(steady_state(model, K_printed, PAPER_DISTURBANCE)[0])
    add("Fig. 12: 0.2 m/s^2 gives x = 0.024 m", f"{PAPER_STEADY_STATE_X} m",
        f"analytic d/k_pos = {x_ss:.4f} m, simulated {d['steady_state_x']:.4f} m "
        f"({100 * (x_ss / PAPER_STEADY_STATE_X - 1):+.1f}% vs paper)",
        abs(x_ss / PAPER_STEADY_STATE_X - 1) < 0.05, analytic=x_ss, simulated=d["steady_state_x"])
    add("Fig. 12: disturbance held back in 6 s", "6 s",
        f"phi 2%: {_s(d['settling_time_phi'])}, x 0.01 m: {_s(d['settling_time_x'])}, "
        f"x 2%: {_s(d['settling_time_x_rel'])} (nonlinear)",
        max(d["settling_time_phi"], d["settling_time_x_rel"]) <= 6.0,
        settling_time_phi=d["settling_time_phi"], settling_time_x=d["settling_time_x"],
        settling_time_x_rel=d["settling_time_x_rel"])
    add("Closed loop (Table IV K)", "stable",
        f"poles {', '.join(f'{p[0]:.3f}{p[1]:+.3f}j' for p in cl['poles'])}; "
        f"delay margin {cl['delay_margin']:.3f} s; peak |u| {cl['peak_u']:.3f} m/s^2",
        cl["stable"], delay_margin=cl["delay_margin"], peak_u=cl["peak_u"])
    return rows


def format_table(rows) -> str:
    w0 = max(len(r["claim"]) for r in rows)
    w1 = max(len(r["paper"]) for r in rows)
    body = [f"{r['claim']:<{w0}}  {r['paper']:<{w1}}  {'yes' if r['holds'] else 'NO ':<3}  {r['ours']}"
            for r in rows]
    head = f"{'claim':<{w0}}  {'paper':<{w1}}  ok   ours"
    return "\n".join([head, "-" * min(110, max(len(line) for line in [head] + body))] + body)


def write_figures(model, K, out_dir) -> list[Path]:
    from ..plotting import figure4, figure11, figure12  # matplotlib only when plotting

    out = Path(out_dir)
    return [
        figure4(model, out / "figure4_open_loop.png"),
        figure11(model, K, out / "figure11_closed_loop.png"),
        figure12(model, K, out / "figure12_disturbance.png"),
    ]


def run(args) -> int:
    try:
        model = load_model()
        gs = load_gainset(resolve_gainset_path(PAPER_GAINSET), model)
        rows = paper_claims(model, gs)
    except (ModelError, GainSetError) as exc:
        print(f"reproduce: {exc}", file=sys.stderr)
        return 2
    print(f"Sun & Duan reproduction on model '{model.name}' ({model.source}), gains {PAPER_GAINSET}")
    print(format_table(rows))
    if not args.no_plots:
        try:
            files = write_figures(model, gs.K[0], args.out)
        except OSError as exc:
            print(f"reproduce: cannot write figures to {args.out}: {exc}", file=sys.stderr)
            return 1
        for f in files:
            print(f"wrote {f}")
    return 0

"""``pendulum-companion analyze``: closed-loop metrics of a gain set.

    pendulum-companion analyze GAINSET [--x0 X PHI V PHIDOT] [--disturbance A]
                               [--nonlinear] [--duration S] [--plot FILE] [--json]

GAINSET is a file or a name in ``params/gains/`` (e.g. ``paper_table_iv``).
The x axis (the paper's X subsystem) is simulated from ``--x0`` under the gain
set's x-axis gains; times are seconds from the start, ``never`` (JSON
``null``) when a signal has not settled by the end of the run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from ..analysis import PAPER_X0, analyze, jsonable
from ..gains import GainSetError, load_gainset, resolve_gainset_path
from ..model import ModelError


def register(subparsers) -> None:
    p = subparsers.add_parser("analyze", help="simulate a gain set and print its metrics",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("gainset", metavar="GAINSET", help="gain-set file or name in params/gains/")
    p.add_argument("--x0", nargs=4, type=float, default=list(PAPER_X0), metavar=("X", "PHI", "V", "PHIDOT"),
                   help="initial x-axis state [m, rad, m/s, rad/s] (default: 0 0.05 0 0)")
    p.add_argument("--disturbance", type=float, default=0.0, metavar="A",
                   help="constant x-axis disturbance acceleration [m/s^2]")
    p.add_argument("--nonlinear", action="store_true", help="simulate the nonlinear model (default: eq. 9)")
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="simulated time [s] (default 20)")
    p.add_argument("--dt", type=float, default=0.01, metavar="S", help="step [s] (default 0.01)")
    p.add_argument("--accel-max", type=float, default=None, metavar="A", help="command clamp [m/s^2]")
    p.add_argument("--plot", metavar="FILE", help="write a PNG of the response")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


def _check_args(args) -> str | None:
    for name in ("duration", "dt", "disturbance"):
        if not math.isfinite(getattr(args, name)):
            return f"--{name} must be finite"
    if not all(math.isfinite(v) for v in args.x0):
        return "--x0 must be finite"
    if args.dt <= 0 or args.duration <= 0:
        return "--duration and --dt must be positive"
    if args.duration / args.dt > 1e6:
        return "--duration / --dt exceeds 1e6 steps"
    if args.accel_max is not None and not (math.isfinite(args.accel_max) and args.accel_max > 0):
        return "--accel-max must be a finite positive number"
    if abs(args.x0[1]) >= math.pi / 2:
        return "--x0 PHI must be within (-pi/2, pi/2) rad"
    # Beyond these the run is not a swing-damping question any more (and floats overflow).
    for value, limit, what in ((args.x0[0], 1e3, "--x0 X [m]"), (args.x0[2], 100.0, "--x0 V [m/s]"),
                               (args.x0[3], 100.0, "--x0 PHIDOT [rad/s]"),
                               (args.disturbance, 100.0, "--disturbance [m/s^2]")):
        if abs(value) > limit:
            return f"{what} must be within +/-{limit:g}; got {value:g}"
    return None


def _t(v) -> str:
    return "never" if v is None else f"{v:.3f} s"


def _n(v, fmt: str) -> str:
    """A number for the text report; ``n/a`` for a non-finite one (``None`` after :func:`jsonable`)."""
    return "n/a" if v is None else format(v + 0.0, fmt)  # + 0.0: no "-0.00000"


def run(args) -> int:
    problem = _check_args(args)
    if problem:
        print(f"analyze: {problem}", file=sys.stderr)
        return 2
    try:
        path = resolve_gainset_path(args.gainset)
        gs = load_gainset(path)
        model = gs.model()
    except (GainSetError, ModelError) as exc:
        print(f"analyze: {exc}", file=sys.stderr)
        return 2
    res, traj = analyze(model, gs.K, args.x0, duration=args.duration, dt=args.dt,
                        disturbance=args.disturbance, nonlinear=args.nonlinear, accel_max=args.accel_max,
                        return_trajectory=True)
    res = jsonable(res)
    res["gainset"] = gs.name
    res["gainset_file"] = str(path)
    if args.plot:
        from ..plotting import plot_response  # matplotlib only when asked

        try:
            res["plot"] = str(plot_response(traj, args.plot, show_u=True, title=(
                f"{gs.name}: {'nonlinear' if args.nonlinear else 'eq. 9'}, x0 = {args.x0}, "
                f"d = {args.disturbance} m/s^2")))
        except OSError as exc:
            print(f"analyze: cannot write plot {args.plot}: {exc}", file=sys.stderr)
            return 1
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"gain set   {gs.name} ({path}), model {model.name}")
    print(f"run        {'nonlinear' if args.nonlinear else 'linear (eq. 9)'}, x0 = {args.x0}, "
          f"disturbance {args.disturbance} m/s^2, {args.duration} s at dt {args.dt} s")
    print(f"settling   phi 2%: {_t(res['settling_time_phi'])}, phi abs 0.001 rad: "
          f"{_t(res['settling_time_phi_abs'])}, x 0.01 m: {_t(res['settling_time_x'])}, "
          f"x 2%: {_t(res['settling_time_x_rel'])}")
    print(f"peaks      |u| {_n(res['peak_u'], '.4f')} m/s^2, overshoot x {_n(res['overshoot_x'], '.4f')} m, "
          f"|x| {_n(res['peak_x'], '.4f')} m, energy {_n(res['energy'], '.4f')} (m/s^2)^2 s")
    print(f"steady     x {_n(res['steady_state_x'], '.5f')} m (analytic {_n(res['analytic_steady_state_x'], '.5f')} m), "
          f"phi {_n(res['steady_state_phi'], '.2e')} rad")
    if res["stable"]:
        hi = res["gain_margin"][1]
        dm = res["delay_margin"]
        print(f"margins    loop gain x in ({res['gain_margin'][0]:.4g}, {'inf' if hi is None else f'{hi:.4g}'}), "
              f"delay {'inf' if dm is None else f'{dm:.4f} s'}")
    else:
        print("margins    n/a: the closed loop is not asymptotically stable")
    print(f"poles      {', '.join(f'{re:.4f}{im:+.4f}j' for re, im in res['poles'])}")
    if args.plot:
        print(f"wrote {res['plot']}")
    return 0

"""``pendulum-companion run``: the damper on the companion computer.

    pendulum-companion run --connect CONN [--baud N] [--gains FILE] [--rate HZ]
                           [--source attitude|payload] [--target-system N]
                           [--params-file FILE] [--tlog FILE] [--gcs CONN] [--duration S] [--status]

CONN is spelled as pymavlink spells it: ``/dev/ttyUSB0`` (with ``--baud
921600``), ``udpin:0.0.0.0:14550``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``.
Exit codes: 0 done (``--duration`` elapsed or SIGTERM/SIGINT), 2 bad
arguments or files, 3 no autopilot.
"""

from __future__ import annotations

import argparse
import signal
import sys

__all__ = ["register", "run"]


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number > 0")
    return v


def _sysid(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= v <= 255:
        raise argparse.ArgumentTypeError(f"system id {v} must be 1..255")
    return v


def register(subparsers) -> None:
    p = subparsers.add_parser("run", help="attach to an autopilot and damp the swing",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", required=True, metavar="CONN", help="autopilot link (pymavlink spelling)")
    p.add_argument("--baud", type=int, default=921600, help="serial baud rate (default 921600)")
    p.add_argument("--gains", metavar="FILE", help="gain set YAML or name in params/gains (sets PND_K*)")
    p.add_argument("--model", metavar="FILE", help="model YAML (default: the gain set's model)")
    p.add_argument("--rate", type=_positive, metavar="HZ", help="control rate (sets PND_RATE_HZ; default 50)")
    p.add_argument("--source", choices=("attitude", "payload"), help="swing from vehicle attitude or payload position")
    p.add_argument("--target-system", type=_sysid, metavar="N", help="autopilot system id (default: first heard)")
    p.add_argument("--source-system", type=_sysid, metavar="N", help="our system id (default: the autopilot's)")
    p.add_argument("--params-file", metavar="FILE",
                   help="where PND_* values persist (default ~/.local/state/pendulum-companion/params.json)")
    p.add_argument("--tlog", metavar="FILE", help="write a .tlog of everything received and sent")
    p.add_argument("--gcs", action="append", default=[], metavar="CONN",
                   help="also serve a ground station here and route it to the autopilot (repeatable)")
    p.add_argument("--heartbeat-timeout", type=_positive, default=10.0, metavar="S",
                   help="how long to wait for the autopilot at start (default 10)")
    p.add_argument("--duration", type=_positive, metavar="S", help="stop after S seconds")
    p.add_argument("--status", action="store_true", help="print the status line even when not on a terminal")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..runtime import Runtime, RuntimeConfig, RuntimeError_

    cfg = RuntimeConfig(connect=args.connect, baud=args.baud, gains=args.gains, model=args.model, rate=args.rate,
                        source=args.source, target_system=args.target_system, source_system=args.source_system,
                        params_file=args.params_file, tlog=args.tlog, duration=args.duration, status=args.status,
                        gcs=list(args.gcs), heartbeat_timeout=args.heartbeat_timeout)
    rt = Runtime(cfg)
    try:
        rt.start()
    except RuntimeError_ as exc:
        print(f"pendulum-companion run: error: {exc}", file=sys.stderr)
        rt.shutdown()
        return exc.code
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: rt.stop())
    return rt.run()

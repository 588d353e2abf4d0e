"""``pendulum-sitl``: the nonlinear pendulum vehicle as a MAVLink peer.

See ``docs/sitl.md``.  Prints one ``READY ...`` line on stdout when every
endpoint is open; SIGTERM / SIGINT stop it cleanly with exit status 0.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys

from companion.mavlink import params as _params  # noqa: F401  (MAVLINK20 before pymavlink)
from companion.model import ModelError, load_model
from companion.paths import MODEL_DIR

__all__ = ["build_parser", "main", "config_from_args"]

SLUNG_MODEL = MODEL_DIR / "slung_1kg_3m.yaml"


def _hostport(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer in {text!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port {p} outside 0..65535 in {text!r}")
    return host, p


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT (degrees, degrees, metres), got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise argparse.ArgumentTypeError(f"home {text!r} outside lat [-90, 90], lon [-180, 180]")
    return lat, lon, alt


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"value of {name} must be a number, got {value!r}") from None


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"must be positive and finite, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="pendulum-sitl",
                                 description="MAVLink SITL stub: the nonlinear pendulum vehicle (see docs/sitl.md).")
    ap.add_argument("--tcp", type=_hostport, default=("127.0.0.1", 5760), metavar="HOST:PORT",
                    help="TCP server address (default 127.0.0.1:5760; port 0 picks a free one)")
    ap.add_argument("--no-tcp", action="store_true", help="no TCP server")
    ap.add_argument("--udpout", type=_hostport, action="append", metavar="HOST:PORT",
                    help="stream to this UDP address (repeatable; default 127.0.0.1:14550)")
    ap.add_argument("--no-udpout", action="store_true", help="no default UDP stream")
    ap.add_argument("--udpin", type=_hostport, metavar="HOST:PORT", help="listen on UDP, answer the last sender")
    ap.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot")
    ap.add_argument("--vehicle", choices=("rotorcraft", "slung"), default="rotorcraft")
    ap.add_argument("--model", metavar="FILE", help="model YAML (default ur_paper.yaml, slung: slung_1kg_3m.yaml)")
    speed = ap.add_mutually_exclusive_group()
    speed.add_argument("--speedup", type=_positive, default=1.0, metavar="N", help="simulated seconds per wall second")
    speed.add_argument("--afap", action="store_true", help="as fast as possible (no pacing)")
    ap.add_argument("--rate-hz", type=_positive, default=400.0, help="physics rate [Hz] (default 400)")
    ap.add_argument("--home", type=_home, default=(-35.363261, 149.165230, 584.0), metavar="LAT,LON,ALT")
    ap.add_argument("--swing", type=float, nargs=2, default=(0.0, 0.0), metavar=("PHI_X", "PHI_Y"),
                    help="initial swing [rad], zero rate")
    ap.add_argument("--param", type=_param, action="append", default=[], metavar="NAME=VALUE",
                    help="set a parameter at start (repeatable)")
    ap.add_argument("--duration", type=_positive, metavar="S", help="stop after S simulated seconds")
    ap.add_argument("--log", metavar="FILE", action="append", default=[],
                    help="ground-truth log: FILE.csv (true state) and/or FILE.tlog (MAVLink); repeatable")
    ap.add_argument("--log-rate-hz", type=_positive, default=50.0, help="log rate [Hz] (default 50)")
    ap.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    ap.add_argument("--seed", type=int, help="seed for noise, loss and jitter")
    return ap


def config_from_args(args):
    from .server import SitlConfig

    default = SLUNG_MODEL if args.vehicle == "slung" else None
    model = load_model(args.model if args.model else default)
    for i, phi in enumerate(args.swing):
        if not (math.isfinite(phi) and abs(phi) <= 1.4):
            raise ValueError(f"--swing: angle {i + 1} = {phi!r} rad must be finite and within +-1.4 rad")
    udpout = [] if args.no_udpout else (args.udpout or [("127.0.0.1", 14550)])
    return SitlConfig(
        tcp=None if args.no_tcp else args.tcp, udpout=udpout, udpin=args.udpin,
        autopilot=args.autopilot, vehicle=args.vehicle, model=model,
        speedup=None if args.afap else args.speedup, rate_hz=args.rate_hz, home=args.home,
        swing=tuple(args.swing), params=list(args.param), duration=args.duration, logs=list(args.log),
        log_rate_hz=min(args.log_rate_hz, args.rate_hz), sysid=args.sysid, seed=args.seed,
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from .server import SitlServer

    try:
        server = SitlServer(config_from_args(args))
    except (ModelError, ValueError) as exc:
        print(f"pendulum-sitl: {exc}", file=sys.stderr)
        return 2
    try:
        ready = server.open()
    except (OSError, ValueError) as exc:
        print(f"pendulum-sitl: cannot start: {exc}", file=sys.stderr)
        server.close(discard_logs=True)
        return 2
    signal.signal(signal.SIGTERM, server.request_stop)
    signal.signal(signal.SIGINT, server.request_stop)
    print(ready, flush=True)
    try:
        server.run()
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``pendulum-companion demo``: what ``make demo`` runs.

The live demo: starts the SITL stub (``python -m sitl``) and the companion
(``pendulum-companion run``) as two separate processes talking MAVLink over
loopback TCP, and drives the vehicle from a third MAVLink client the way a
pilot would:

1. arms in LOITER (the stub's rotorcraft then commands nothing: the open
   pendulum of the paper) and kicks a 0.05 rad swing: the uncontrolled case;
2. switches to GUIDED, the companion engages, and the same kick again: the
   controlled case;
3. prints a live status line (mode, engaged, phi, x, u), then a summary
   (settling time, peak acceleration, final offset) and writes a plot of the
   controlled swing beside the uncontrolled one (``out/demo_swing.png``).

``--offline`` runs the earlier offline paper reproduction instead.
"""

from __future__ import annotations

import argparse
import os
import re
import selectors
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ..process import stop_process

__all__ = ["register", "run"]

KICK = 0.05  # rad
COPTER_LOITER, COPTER_GUIDED = 5, 4


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="live demo: SITL stub + companion over loopback MAVLink",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out", metavar="DIR", help="folder for the plot (default: out/)")
    p.add_argument("--gains", default="paper_table_iv", metavar="FILE", help="gain set (default: Table IV)")
    p.add_argument("--seconds", type=float, default=6.0, metavar="S", help="length of each phase (default 6)")
    p.add_argument("--offline", action="store_true", help="run the offline paper reproduction instead")
    p.set_defaults(func=run, no_plots=False)


def _start_sitl(repo: Path):
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--tcp", "127.0.0.1:0", "--no-udpout"], cwd=repo,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            env={**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"})
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + 20
    try:
        while time.monotonic() < deadline:
            if sel.select(0.5):
                line = proc.stdout.readline().decode()
                if not line:
                    break
                m = re.search(r"tcp=([\d.]+):(\d+)", line)
                if line.startswith("READY") and m:
                    return proc, f"tcp:{m.group(1)}:{m.group(2)}"
    finally:
        sel.close()
    proc.kill()
    raise RuntimeError("the SITL stub did not start (no READY line within 20 s)")


class _Client:
    """The demo's own ground-station link to the stub."""

    def __init__(self, url: str):
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.M = mavutil.mavlink
        self.mav = mavutil.mavlink_connection(url, source_system=255, source_component=190, dialect="ardupilotmega")
        self.mode, self.armed = "?", False
        self.phi = (0.0, 0.0)
        self.pos = (0.0, 0.0)
        self.u = (0.0, 0.0)
        self.samples: list[tuple[float, float, float, float, float, float, float]] = []

    def wait(self, kind, cond=lambda m: True, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = self.pump(0.1, want=kind)
            if m is not None and cond(m):
                return m
        return None

    def pump(self, timeout: float, want=None):
        """Read telemetry for up to ``timeout`` s; returns the first ``want`` message seen."""
        from pymavlink import mavutil

        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            m = self.mav.recv_match(blocking=True, timeout=min(left, 0.05))
            if m is None or m.get_srcSystem() != 1:
                continue
            kind = m.get_type()
            if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.mode = mavutil.mode_string_v10(m)
                self.armed = bool(m.base_mode & self.M.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "ATTITUDE":
                self.phi = (m.pitch, -m.roll)  # conventions: pitch = phi_x, roll = -phi_y
                self.samples.append((m.time_boot_ms * 1e-3, *self.phi, *self.pos, *self.u))
            elif kind == "LOCAL_POSITION_NED":
                self.pos = (m.x, m.y)
            elif kind == "POSITION_TARGET_LOCAL_NED":
                self.u = (m.afx, m.afy)
            if want is not None and kind == want:
                return m

    def command(self, cmd, *params):
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.mav.command_long_send(1, 1, cmd, 0, *p)
        return self.wait("COMMAND_ACK", lambda m: m.command == cmd)

    def set_mode(self, custom):
        self.mav.mav.set_mode_send(1, self.M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom)
        return self.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1 and m.custom_mode == custom)

    def kick(self, phi_x: float):
        self.mav.mav.param_set_send(1, 1, b"SIM_SWING_X", phi_x, self.M.MAV_PARAM_TYPE_REAL32)
        return self.wait("PARAM_VALUE", lambda m: m.param_id == "SIM_SWING_X")

    def streams(self, rates):
        for name, hz in rates.items():
            self.command(self.M.MAV_CMD_SET_MESSAGE_INTERVAL, getattr(self.M, "MAVLINK_MSG_ID_" + name), 1e6 / hz)


def _record(client, seconds: float, engaged, tty: bool):
    start = len(client.samples)
    end = time.monotonic() + seconds
    next_line = 0.0
    while time.monotonic() < end:
        client.pump(0.05)
        if time.monotonic() >= next_line:
            next_line = time.monotonic() + 0.1
            line = (f"{client.mode:>8} {'armed' if client.armed else 'disarmed':8} "
                    f"{'ENGAGED' if engaged() else 'idle   '} phi=({client.phi[0]:+.4f},{client.phi[1]:+.4f}) rad "
                    f"pos_ned=({client.pos[0]:+.3f},{client.pos[1]:+.3f}) m u=({client.u[0]:+.2f},{client.u[1]:+.2f}) m/s^2")
            print(line, end="\r" if tty else "\n", flush=True)
    if tty:
        print()
    return client.samples[start:]


def _live(args) -> int:
    import numpy as np

    from ..gains import load_gainset, resolve_gainset_path
    from ..metrics import settling_time
    from ..paths import PARAMS_DIR
    from ..simulate import simulate

    repo = PARAMS_DIR.parent
    tty = sys.stdout.isatty()
    sitl = comp = None
    lines: list[str] = []
    try:
        gs = load_gainset(resolve_gainset_path(args.gains))
        sitl, url = _start_sitl(repo)
        print(f"SITL stub running (pid {sitl.pid}) on {url}")
        with tempfile.TemporaryDirectory() as tmp:
            comp = subprocess.Popen([sys.executable, "-m", "companion", "run", "--connect", url, "--gains",
                                     str(resolve_gainset_path(args.gains)), "--params-file",
                                     os.path.join(tmp, "params.json")],
                                    cwd=repo, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                    env={**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"})

            def read():
                for raw in comp.stderr:
                    lines.append(raw.decode(errors="replace").rstrip())

            threading.Thread(target=read, daemon=True).start()
            print(f"companion running (pid {comp.pid}) with gain set {gs.name}")
            client = _Client(url)
            if client.wait("HEARTBEAT", timeout=10) is None:
                raise RuntimeError("no heartbeat from the SITL stub")
            client.streams({"ATTITUDE": 50, "LOCAL_POSITION_NED": 50, "POSITION_TARGET_LOCAL_NED": 50})
            deadline = time.monotonic() + 20
            while not any("autopilot system" in ln for ln in lines):
                if time.monotonic() > deadline or comp.poll() is not None:
                    raise RuntimeError("the companion did not attach:\n" + "\n".join(lines))
                client.pump(0.1)

            def engaged():
                ons = sum("PND: engaged" in ln for ln in lines)
                offs = sum("PND: off" in ln for ln in lines)
                return ons > offs

            ack = client.command(client.M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if ack is None or ack.result != 0:
                raise RuntimeError(f"arming refused: {ack}")
            client.set_mode(COPTER_LOITER)
            print(f"-- uncontrolled: LOITER (the open pendulum), kick {KICK} rad")
            client.kick(KICK)
            open_loop = _record(client, args.seconds, engaged, tty)
            client.kick(0.0)
            client.pump(0.3)
            print("-- controlled: GUIDED, the companion engages")
            client.set_mode(COPTER_GUIDED)
            deadline = time.monotonic() + 5
            while not engaged():
                if time.monotonic() > deadline:
                    raise RuntimeError("the companion did not engage:\n" + "\n".join(lines))
                client.pump(0.05)
            client.pump(0.5)
            x_engage = client.pos
            print(f"   kick {KICK} rad")
            client.kick(KICK)
            closed = _record(client, args.seconds, engaged, tty)
    except (RuntimeError, OSError) as exc:
        print(f"pendulum-companion demo: error: {exc}", file=sys.stderr)
        return 1
    finally:
        stop_process(comp)
        stop_process(sitl)

    ol, cl = np.array(open_loop), np.array(closed)
    i_ol = int(np.nonzero(np.abs(ol[:, 1]) > 0.8 * KICK)[0][0])
    i_cl = int(np.nonzero(np.abs(cl[:, 1]) > 0.8 * KICK)[0][0])
    ol, cl = ol[i_ol:], cl[i_cl:]
    t_ol, t_cl = ol[:, 0] - ol[0, 0], cl[:, 0] - cl[0, 0]
    settle = settling_time(t_cl, cl[:, 1], 1e-3)
    peak_u = float(np.abs(cl[:, 5:7]).max())
    offset = (cl[-1, 3] - x_engage[0], cl[-1, 4] - x_engage[1])
    x0 = np.zeros(8)
    x0[1] = KICK
    model = gs.model()
    lin = simulate(model, x0, gs.K, duration=args.seconds, dt=0.002, linear=True)
    predicted = settling_time(lin.t, lin.x[:, 0, 1], 1e-3)
    print("summary (from the stub's telemetry):")
    print(f"  settling time into 1 mrad: {settle:.2f} s (linear model: {predicted:.2f} s); "
          f"uncontrolled swing after {t_ol[-1]:.1f} s: {abs(ol[-20:, 1]).max():.4f} rad")
    print(f"  peak commanded acceleration: {peak_u:.2f} m/s^2")
    print(f"  final offset from the hover point: ({offset[0] * 100:+.1f}, {offset[1] * 100:+.1f}) cm")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    ax[0].plot(t_ol, ol[:, 1], lw=1)
    ax[0].set_title("uncontrolled (LOITER, open pendulum)")
    ax[1].plot(t_cl, cl[:, 1], lw=1, label="SITL telemetry")
    ax[1].plot(lin.t, lin.x[:, 0, 1], "--", lw=0.8, label="linear model")
    ax[1].axhspan(-1e-3, 1e-3, color="0.9", label="1 mrad")
    ax[1].set_title(f"controlled by the companion ({gs.name})")
    ax[1].legend()
    for a in ax:
        a.set_xlabel("time since kick [s]")
    ax[0].set_ylabel("phi_x [rad]")
    fig.tight_layout()
    path = out / "demo_swing.png"
    fig.savefig(path, dpi=120)
    print(f"  plot: {path}")
    return 0


def run(args) -> int:
    if args.offline:
        from . import reproduce

        return reproduce.run(args)
    return _live(args)

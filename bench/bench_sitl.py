"""Speed and timing of the SITL stub, measured from a MAVLink client.

* real-time factor at full speed (``--afap``) with ATTITUDE and
  LOCAL_POSITION_NED at 50 Hz (simulated) streamed to a TCP client that reads
  everything: simulated seconds per wall second, from the client's arrival
  times and the messages' ``time_boot_ms``.  Target (issue 4): >= 100x.
* an uncontrolled 0.05 rad swing (Figure 4's case) from telemetry against the
  model's open loop, plotted with the timing histogram.
* the same machine's plain ``time.sleep`` wake-up jitter, for scale: on a
  shared, loaded machine it bounds what any user-space pacing can achieve.
* telemetry period jitter at ``--speedup 1``: ATTITUDE at 50 Hz, the arrival
  interval at the client minus 20 ms (includes loopback and the client's own
  scheduling, so it is an upper bound on the stub's send jitter).  Target:
  p99 < 2 ms.

Both run the stub as a separate process on free loopback ports.

    .venv/bin/python bench/bench_sitl.py [--rates 400,200,100] [--sim-s 40] [--jitter-s 20] [--plot FILE]
"""

from __future__ import annotations

import argparse
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402

from companion.process import stop_process  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
TARGET_RTF = 100.0
TARGET_P99_MS = 2.0


class Client:
    """A minimal TCP MAVLink reader (raw socket + pymavlink parser): low overhead, sees EOF."""

    def __init__(self, port: int):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.mav = M.MAVLink(self, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.eof = False

    def write(self, buf):               # pymavlink's file hook for sending
        self.sock.sendall(buf)

    def set_rate(self, msg_id, hz):
        self.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz, 0, 0, 0, 0, 0)

    def read(self, timeout: float):
        """[(arrival monotonic time, message)] from one recv; [] on timeout or EOF."""
        self.sock.settimeout(timeout)
        try:
            data = self.sock.recv(65536)
        except socket.timeout:
            return []
        except OSError:
            data = b""
        if not data:
            self.eof = True
            return []
        now = time.monotonic()
        return [(now, m) for m in (self.mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]

    def close(self):
        self.sock.close()


def start_stub(*args):
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--tcp", "127.0.0.1:0", "--no-udpout", *args],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith("READY"):
            return proc, Client(int(line.split()[1].split(":")[-1]))
        if not line and proc.poll() is not None:
            break
    proc.kill()
    proc.wait(10)
    raise RuntimeError("pendulum-sitl did not start")


def real_time_factor(rate_hz: float, sim_s: float) -> tuple[float, int]:
    proc, client = start_stub("--afap", "--rate-hz", str(rate_hz), "--duration", str(sim_s))
    samples = []
    try:
        client.set_rate(M.MAVLINK_MSG_ID_ATTITUDE, 50)
        client.set_rate(M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50)
        deadline = time.monotonic() + 300
        while not client.eof and time.monotonic() < deadline:
            samples += [(t, m.time_boot_ms / 1000.0) for t, m in client.read(1.0) if m.get_type() == "ATTITUDE"]
    finally:
        client.close()
        stop_process(proc, 10.0)
    s = np.array(samples[len(samples) // 10:])     # skip the start-up transient
    return (s[-1, 1] - s[0, 1]) / (s[-1, 0] - s[0, 0]), len(samples)


PROBE = """
import sys, time
period, n = 0.020, int(float(sys.argv[1]) / 0.020)
t0 = time.monotonic(); due = t0; last = None; dev = []
for _ in range(n):
    due += period
    while True:
        left = due - time.monotonic()
        if left <= 0:
            break
        time.sleep(left)
    now = time.monotonic()
    if last is not None:
        dev.append(abs(now - last - period) * 1e3)
    last = now
dev.sort()
print(dev[len(dev) // 2], dev[int(0.99 * (len(dev) - 1))], dev[-1])
"""


def jitter(wall_s: float):
    """ATTITUDE arrival intervals at 1x, and a concurrent probe process's own 20 ms period deviations.

    The probe is the machine's floor measured at the same time: a process that
    does nothing but keep a 20 ms period on absolute deadlines.
    """
    proc, client = start_stub("--speedup", "1")
    probe = subprocess.Popen([sys.executable, "-c", PROBE, str(wall_s + 1.0)], stdout=subprocess.PIPE, text=True)
    arrivals, stamps = [], []
    try:
        client.set_rate(M.MAVLINK_MSG_ID_ATTITUDE, 50)
        end = time.monotonic() + wall_s + 1.0
        while time.monotonic() < end and not client.eof:
            for t, m in client.read(0.5):
                if m.get_type() == "ATTITUDE":
                    arrivals.append(t)
                    stamps.append(m.time_boot_ms)
    finally:
        client.close()
        stop_process(proc, 10.0)
        try:
            probe_out, _ = probe.communicate(timeout=wall_s + 10.0)
        except subprocess.TimeoutExpired:
            probe.kill()
            probe_out = ""
    a = np.array(arrivals)
    keep = a > a[0] + 1.0                                    # the first second carries the 4 Hz default
    floor = [float(v) for v in probe_out.split()] if probe_out.strip() else [math.nan] * 3
    return np.diff(a[keep]), np.diff(np.array(stamps)[keep]), floor


def open_loop_swing(sim_s: float = 25.0):
    """Telemetry pitch of an uncontrolled 0.05 rad swing at 10x, and the model's open loop."""
    from companion.model import load_model
    from companion.simulate import simulate

    proc, client = start_stub("--speedup", "10", "--swing", "0.05", "0", "--duration", str(sim_s))
    t, pitch = [], []
    try:
        client.set_rate(M.MAVLINK_MSG_ID_ATTITUDE, 50)
        deadline = time.monotonic() + sim_s / 10 + 20
        while not client.eof and time.monotonic() < deadline:
            for _, m in client.read(1.0):
                if m.get_type() == "ATTITUDE":
                    t.append(m.time_boot_ms / 1000.0)
                    pitch.append(m.pitch)
    finally:
        client.close()
        stop_process(proc, 10.0)
    x0 = np.zeros(8)
    x0[1] = 0.05
    traj = simulate(load_model(), x0[None], duration=sim_s, dt=0.0025)
    return np.array(t), np.array(pitch), traj.t, traj.x[:, 0, 1]


def machine_wakeup_jitter(n: int = 500) -> np.ndarray:
    """Oversleep [ms] of a plain 20 ms sleep in this process: what the machine itself
    allows (other processes share the cores), independent of the stub."""
    over = []
    for _ in range(n):
        t = time.monotonic()
        time.sleep(0.020)
        over.append(time.monotonic() - t - 0.020)
    return np.array(over) * 1e3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rates", default="400,200,100", help="physics rates [Hz] for the speed test")
    ap.add_argument("--sim-s", type=float, default=40.0, help="simulated seconds per speed run")
    ap.add_argument("--jitter-s", type=float, default=20.0, help="wall seconds of the 1x jitter run")
    ap.add_argument("--plot", default="out/bench_sitl.png", help="PNG of the interval histogram ('' for none)")
    args = ap.parse_args(argv)

    print(f"cpus available                 {os.cpu_count()}, load average {os.getloadavg()[0]:.2f} at start")
    for r in [float(v) for v in args.rates.split(",")]:
        rtf, n = real_time_factor(r, args.sim_s)
        verdict = "meets" if rtf >= TARGET_RTF else "MISSES"
        print(f"real-time factor, afap, {r:5.0f} Hz physics, telemetry 50 Hz  {rtf:7.1f}x  "
              f"({n} ATTITUDE received; {verdict} the {TARGET_RTF:.0f}x target)")

    gaps, stamp_gaps, floor = jitter(args.jitter_s)
    dev_ms = np.abs(gaps - 0.020) * 1e3
    p50, p99, worst = np.percentile(dev_ms, 50), np.percentile(dev_ms, 99), dev_ms.max()
    print(f"1x ATTITUDE 50 Hz: {len(gaps)} intervals, mean {gaps.mean() * 1e3:.3f} ms, "
          f"time_boot_ms spacing {np.unique(stamp_gaps).tolist()} ms")
    print(f"1x period jitter |interval - 20 ms|: p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {worst:.3f} ms  "
          f"({'meets' if p99 < TARGET_P99_MS else 'MISSES'} p99 < {TARGET_P99_MS} ms)")
    print(f"machine floor at the same time, a 20 ms periodic probe process: p50 {floor[0]:.3f} ms, "
          f"p99 {floor[1]:.3f} ms, max {floor[2]:.3f} ms  (stub p99 / probe p99 = {p99 / floor[1]:.2f})")
    base = machine_wakeup_jitter(int(min(args.jitter_s, 10.0) / 0.02))
    print(f"machine baseline, plain sleep(20 ms) oversleep: p50 {np.percentile(base, 50):.3f} ms, "
          f"p99 {np.percentile(base, 99):.3f} ms, max {base.max():.3f} ms  (load average {os.getloadavg()[0]:.2f})")
    t, pitch, tm, phim = open_loop_swing()
    err = np.abs(pitch - np.interp(t, tm, phim))[t > 0.5].max()
    print(f"open-loop 0.05 rad swing, telemetry vs companion.simulate: max |error| {err:.2e} rad over {t[-1]:.1f} s; "
          f"|pitch| in the last 2 s {np.abs(pitch[t > t[-1] - 2]).max():.4f} rad")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 6))
        ax.hist(gaps * 1e3, bins=80)
        ax.axvline(20.0, color="k", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("ATTITUDE arrival interval at the client [ms] (50 Hz requested, 1x)")
        ax.set_ylabel("count")
        ax.set_title(f"pendulum-sitl telemetry timing: p99 |dev| {p99:.2f} ms")
        ax2.plot(tm, phim, "k-", lw=1.0, label="companion.simulate, open loop")
        ax2.plot(t, pitch, ".", ms=2, label="stub telemetry (ATTITUDE pitch)")
        ax2.set_xlabel("t [s] (simulated)")
        ax2.set_ylabel("phi_x [rad]")
        ax2.set_title("uncontrolled swing from 0.05 rad (Figure 4 case)")
        ax2.legend(loc="upper right")
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"plot                           {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

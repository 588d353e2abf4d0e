"""Companion runtime latency and CPU use.

A small ArduPilot-like peer in this script (pymavlink over loopback UDP)
streams LOCAL_POSITION_NED then ATTITUDE at the control rate, with a swing
that keeps the damper busy, to ``pendulum-companion run`` started as a
separate process.  For every ATTITUDE the peer times the arrival of the first
SET_POSITION_TARGET_LOCAL_NED after it: ATTITUDE out -> setpoint back, which
is the companion's arrival-to-send latency plus two loopback hops and the
peer's own scheduling.  The companion measures arrival (parse of the
ATTITUDE) to send itself and prints p50/p99 when it exits; that is the
figure the target is about, and both are printed.  CPU use is the
companion's utime + stime from /proc over the measured window.

Targets on this machine: arrival -> send p99 <= 2 ms; CPU <= 15 % of one core at 50 Hz.

    .venv/bin/python bench/bench_runtime.py [--seconds S] [--plot FILE]
"""

from __future__ import annotations

import argparse
import math
import os
import re
import select
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.process import stop_process  # noqa: E402

M = mavutil.mavlink
REPO = Path(__file__).resolve().parent.parent
CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime, stime


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Peer:
    """Just enough ArduPilot Copter for the companion: heartbeat (armed, GUIDED), ACKs, parameters, telemetry."""

    def __init__(self, port: int):
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1,
                                              dialect="ardupilotmega")
        self.fd = self.mav.port.fileno()
        self.t0 = time.monotonic()

    def boot_ms(self) -> int:
        return int((time.monotonic() - self.t0) * 1000)

    def heartbeat(self):
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED
        self.mav.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 4, M.MAV_STATE_ACTIVE)

    def answer(self, m):
        kind = m.get_type()
        if kind == "COMMAND_LONG":
            self.mav.mav.command_ack_send(m.command, M.MAV_RESULT_ACCEPTED)
        elif kind == "PARAM_REQUEST_READ":
            values = {"GUID_OPTIONS": 48.0, "GUID_TIMEOUT": 1.0, "ANGLE_MAX": 3000.0}
            if m.param_id in values:
                self.mav.mav.param_value_send(m.param_id.encode(), values[m.param_id], M.MAV_PARAM_TYPE_REAL32, 3, 0)

    def drain(self, until: float):
        """Read until ``until`` (monotonic); returns arrival times of setpoints."""
        arrivals = []
        while True:
            left = until - time.monotonic()
            if left <= 0:
                return arrivals
            r, _, _ = select.select([self.fd], [], [], left)
            if not r:
                continue
            while True:
                m = self.mav.recv_msg()
                if m is None:
                    break
                if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                    arrivals.append(time.monotonic())
                else:
                    self.answer(m)


def measure(rate: float, seconds: float, warmup: float = 3.0) -> dict:
    port = free_udp_port()
    peer = Peer(port)
    with tempfile.TemporaryDirectory() as tmp:
        prof = os.environ.get("BENCH_PROFILE")
        pre = ["-m", "cProfile", "-o", prof] if prof else []
        proc = subprocess.Popen([sys.executable, *pre, "-m", "companion", "run",
                                 "--connect", f"udpout:127.0.0.1:{port}",
                                 "--rate", str(rate), "--params-file", os.path.join(tmp, "p.json"),
                                 "--duration", str(warmup + seconds + 10)],
                                cwd=REPO, stdout=subprocess.DEVNULL, stderr=open(os.path.join(tmp, "err"), "w"),
                                env={**os.environ, "MAVLINK20": "1"})
        try:
            # Wait for the companion's first heartbeat so the peer knows where to send.
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                m = peer.mav.recv_match(blocking=True, timeout=0.2)
                if m is not None and m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 191:
                    break
            else:
                raise RuntimeError("the companion never sent a heartbeat")
            period = 1.0 / rate
            latencies, next_hb = [], 0.0
            t_start = time.monotonic()
            t_measure = t_start + warmup
            t_end = t_measure + seconds
            cpu0 = None
            k = 0
            next_send = time.monotonic()
            while True:
                now = time.monotonic()
                if now >= t_end:
                    break
                if now >= next_hb:
                    peer.heartbeat()
                    next_hb = now + 1.0
                if cpu0 is None and now >= t_measure:
                    cpu0, wall0 = cpu_seconds(proc.pid), now
                t = k * period
                phi = 0.05 * math.sin(2.0 * t)  # keeps the controller's output non-trivial
                peer.mav.mav.local_position_ned_send(peer.boot_ms(), 0.01 * math.sin(t), 0.0, -10.0, 0.0, 0.0, 0.0)
                sent = time.monotonic()
                peer.mav.mav.attitude_send(peer.boot_ms(), 0.0, phi, 0.0, 0.0, 0.1 * math.cos(2.0 * t), 0.0)
                k += 1
                next_send += period
                arrivals = peer.drain(next_send)
                if arrivals and sent >= t_measure:
                    latencies.append(arrivals[0] - sent)
            cpu = (cpu_seconds(proc.pid) - cpu0) / (time.monotonic() - wall0)
        finally:
            stop_process(proc)
            peer.mav.close()
        inside = next((ln.split("companion: ", 1)[1].strip() for ln in Path(tmp, "err").read_text().splitlines()
                       if "telemetry-to-setpoint inside" in ln), "not reported")
    m = re.search(r"p50 ([\d.]+) ms, p99 ([\d.]+) ms, max ([\d.]+) ms over (\d+) steps", inside)
    if m is None:
        raise RuntimeError(f"the companion did not report its latency: {inside}")
    in_p50, in_p99, in_max, in_n = float(m.group(1)), float(m.group(2)), float(m.group(3)), int(m.group(4))
    lat = np.array(latencies) * 1e3
    sent_n = int(round(seconds * rate))
    return {"rate": rate, "n": lat.size, "sent": sent_n, "p50": float(np.percentile(lat, 50)),
            "p99": float(np.percentile(lat, 99)), "max": float(lat.max()), "cpu_pct": 100.0 * cpu, "lat": lat,
            "in_p50": in_p50, "in_p99": in_p99, "in_max": in_max, "in_n": in_n}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="measured window per rate (default 10)")
    ap.add_argument("--plot", default=str(REPO / "out" / "bench_runtime.png"), help="latency histogram file")
    args = ap.parse_args(argv)
    results = [measure(rate, args.seconds) for rate in (50.0, 100.0)]
    print("companion runtime: ATTITUDE out -> setpoint back over loopback UDP (companion as a separate process); "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    for r in results:
        print(f"  {r['rate']:5.0f} Hz: ATTITUDE arrival -> setpoint send, measured by the companion over the whole "
              f"run: p50 {r['in_p50']:.3f} ms  p99 {r['in_p99']:.3f} ms  max {r['in_max']:.3f} ms ({r['in_n']} steps)")
        print(f"         round trip seen by the autopilot peer (adds two loopback hops and the peer's own "
              f"scheduling): p50 {r['p50']:.2f} ms  p99 {r['p99']:.2f} ms  max {r['max']:.2f} ms "
              f"({r['n']} of ~{r['sent']} ATTITUDE answered)")
        print(f"         CPU {r['cpu_pct']:.1f} % of one core")
    r50 = results[0]
    ok = all(r["in_p99"] <= 2.0 for r in results) and r50["cpu_pct"] <= 15.0
    print(f"  targets (arrival -> send p99 <= 2 ms; CPU <= 15 % at 50 Hz): {'met' if ok else 'NOT met'}; "
          f"round-trip p99 <= 2 ms: {'met' if all(r['p99'] <= 2.0 for r in results) else 'not met'}")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        for r in results:
            ax.hist(r["lat"], bins=60, histtype="step", label=f"{r['rate']:.0f} Hz (round-trip p99 {r['p99']:.2f} ms)")
        ax.axvline(2.0, color="k", ls="--", lw=0.8, label="2 ms")
        ax.set_xlabel("ATTITUDE out -> setpoint back at the peer [ms]")
        ax.set_ylabel("count")
        ax.set_yscale("log")
        ax.legend()
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"  plot: {args.plot}")
    except Exception as exc:  # the figures above are the result; a plot failure must not hide them
        print(f"  (no plot: {exc})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

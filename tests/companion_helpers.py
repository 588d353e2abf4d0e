"""Start ``pendulum-companion run`` as a separate process next to a SITL stub.

The companion is killed by PID in the fixture teardown; its stderr is read by
a thread into a list so the pipe never fills.  What it sent and received is
read back from its ``.tlog`` after it stops.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

import pytest  # noqa: E402

from companion.process import stop_process  # noqa: E402

from sitl_helpers import REPO, command, recv  # noqa: E402

COMPANION_CMD = [sys.executable, "-m", "companion", "run"]
COPTER_GUIDED = 4
COPTER_LOITER = 5


class CompanionProcess:
    """A running companion: ``proc``, ``lines`` (its stderr so far), ``tlog`` path."""

    def __init__(self, connect: str, tmp: Path, *args, tlog: bool = True, params_file: Path | None = None):
        self.tlog = tmp / f"companion_{time.monotonic_ns()}.tlog" if tlog else None
        self.params_file = params_file or tmp / "pnd_params.json"
        cmd = COMPANION_CMD + ["--connect", connect, "--params-file", str(self.params_file)]
        if self.tlog:
            cmd += ["--tlog", str(self.tlog)]
        cmd += [str(a) for a in args]
        self.cmd = cmd
        self.lines: list[str] = []
        self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     env={**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"})
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for raw in self.proc.stderr:
            self.lines.append(raw.decode(errors="replace").rstrip("\n"))

    def wait_line(self, pattern: str, timeout: float = 15.0) -> str:
        """The first stderr line matching ``pattern`` (regex); fails the test after ``timeout``."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if rx.search(line):
                    return line
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.02)
        pytest.fail(f"companion never printed /{pattern}/ (exit {self.proc.poll()}):\n" + "\n".join(self.lines))

    def wait_exit(self, timeout: float = 20.0) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            pytest.fail("companion did not exit in time:\n" + "\n".join(self.lines))

    def stop(self, timeout: float = 5.0) -> None:
        stop_process(self.proc, timeout)
        self._reader.join(2.0)

    def sent(self, kinds=None) -> list:
        """Messages in the tlog that the companion itself sent (component 191), with ``_timestamp``."""
        return [m for m in read_tlog(self.tlog, kinds) if m.get_srcComponent() == 191]


def read_tlog(path, kinds=None) -> list:
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    for _ in range(2_000_000):
        m = log.recv_match(type=kinds)
        if m is None:
            break
        out.append(m)
    log.close()
    return out


@pytest.fixture
def companion(tmp_path):
    """Factory fixture: ``companion(connect, *args)`` starts one; all are stopped at teardown."""
    procs: list[CompanionProcess] = []

    def start(connect: str, *args, **kw) -> CompanionProcess:
        p = CompanionProcess(connect, tmp_path, *args, **kw)
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.stop()


def wait_heartbeat(conn, cond, timeout: float = 5.0):
    return recv(conn, "HEARTBEAT", timeout, cond=lambda m: m.get_srcComponent() == 1 and cond(m))


def arm_guided(conn, mode: int = COPTER_GUIDED) -> None:
    """Arm and switch to GUIDED (Copter custom mode 4) and wait until the heartbeat says so."""
    ack = command(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == 0, ack
    set_mode(conn, mode)


def set_mode(conn, custom_mode: int, timeout: float = 5.0) -> None:
    conn.mav.set_mode_send(1, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)
    hb = wait_heartbeat(conn, lambda m: m.custom_mode == custom_mode, timeout)
    assert hb is not None, f"mode {custom_mode} not reached"


def sim_param(conn, name: str, value: float, timeout: float = 3.0, tries: int = 3):
    """PARAM_SET to the SITL's autopilot (1/1), waiting for the echo (resent: the stub may drop packets)."""
    ptype = mavutil.mavlink.MAV_PARAM_TYPE_INT32 if name in ("SIM_NAN", "SIM_REBOOT", "SIM_GARBAGE") \
        else mavutil.mavlink.MAV_PARAM_TYPE_REAL32
    for _ in range(tries):
        conn.mav.param_set_send(1, 1, name.encode(), float(value), ptype)
        m = recv(conn, "PARAM_VALUE", timeout / tries,
                 cond=lambda m: m.param_id == name and m.get_srcComponent() == 1)
        if m is not None:
            return m
    raise AssertionError(f"no echo for {name}")


def read_truth(path):
    """The stub's ground-truth CSV (written when it stops) as a numpy record array."""
    import numpy as np

    return np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="ascii")


def swing_series(conn, duration: float):
    """(t_boot [s], phi_x, phi_y, x, y) arrays from ATTITUDE and LOCAL_POSITION_NED for ``duration`` s."""
    import numpy as np

    att, pos = [], []
    deadline = time.monotonic() + duration
    while time.monotonic() < deadline:
        m = conn.recv_match(type=["ATTITUDE", "LOCAL_POSITION_NED"], blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != 1:
            continue
        if m.get_type() == "ATTITUDE":
            att.append((m.time_boot_ms * 1e-3, m.pitch, -m.roll))  # conventions: pitch = phi_x, roll = -phi_y
        else:
            pos.append((m.time_boot_ms * 1e-3, m.x, m.y))
    return np.array(att), np.array(pos)

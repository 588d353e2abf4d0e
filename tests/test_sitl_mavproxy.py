"""A standard ground station (MAVProxy from PyPI) attaches to the stub (separate processes).

MAVProxy runs with its console on a pipe: the test types commands into its
stdin and reads its stdout; what it changed is checked from the stub's side by
a second, plain pymavlink client.
"""

import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl_helpers import connect, recv, sitl  # noqa: F401

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
pytestmark = [pytest.mark.e2e, pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed")]


def _reader(stream, q):
    for line in iter(stream.readline, ""):
        q.put(line.rstrip())
    q.put(None)


def _wait_line(q, needle, timeout, seen):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = q.get(timeout=0.2)
        except queue.Empty:
            continue
        if line is None:
            return False
        seen.append(line)
        if needle in line:
            return True
    return False


def test_mavproxy_attaches_sees_mode_and_changes_things(sitl, tmp_path):
    stub = sitl("--speedup", "1")
    watcher = connect(stub)
    assert recv(watcher, "HEARTBEAT") is not None
    watcher.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 2e4, 0, 0, 0, 0, 0)
    proc = subprocess.Popen([sys.executable, str(MAVPROXY), "--master", stub.tcp_url, "--nodtr"],
                            cwd=tmp_path, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, bufsize=1)
    q: queue.Queue = queue.Queue()
    threading.Thread(target=_reader, args=(proc.stdout, q), daemon=True).start()
    seen: list = []
    try:
        assert _wait_line(q, "Mode STABILIZE", 20, seen), seen            # it sees the mode
        assert _wait_line(q, "parameters", 20, seen), seen                 # fetched the parameter list
        proc.stdin.write("mode GUIDED\n")
        proc.stdin.flush()
        hb = recv(watcher, "HEARTBEAT", 5, cond=lambda m: m.custom_mode == 4)
        assert hb is not None
        assert _wait_line(q, "GUIDED", 5, seen), seen
        proc.stdin.write("param set SIM_SWING_X 0.1\n")
        proc.stdin.flush()
        pv = recv(watcher, "PARAM_VALUE", 5, cond=lambda m: m.param_id == "SIM_SWING_X")
        assert pv is not None and pv.param_value == pytest.approx(0.1)
        att = recv(watcher, "ATTITUDE", 3, cond=lambda m: m.pitch > 0.09)   # the kick happened
        assert att is not None
        proc.stdin.write("arm throttle\n")
        proc.stdin.flush()
        assert recv(watcher, "HEARTBEAT", 5, cond=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
        assert _wait_line(q, "ARMED", 5, seen), seen                       # and it sees arming
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
        watcher.close()

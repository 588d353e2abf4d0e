"""PX4 personality, the slung-payload vehicle and the ground-truth logs (separate processes)."""

import csv
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from sitl_helpers import REPO, collect, command, connect, recv, sitl  # noqa: F401

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.conventions import phi_from_rod_direction  # noqa: E402

M = mavutil.mavlink
pytestmark = pytest.mark.e2e
POSCTL, OFFBOARD, AUTO_LOITER = 3 << 16, 6 << 16, (4 << 16) | (3 << 24)
LOCATION_SCALING = 0.011131884502145034     # ArduPilot: m per 1e-7 deg latitude


def _setpoints(c, wall_s, afx=1.0):
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 3135, 0, 0, 0, 0, 0, 0,
                                                 afx, 0, 0, 0, 0)
        c.recv_match(blocking=True, timeout=0.05)


def test_px4_offboard_needs_a_stream_and_falls_back_on_loss(sitl):
    stub = sitl("--autopilot", "px4", "--speedup", "2")
    c = connect(stub)
    hb = recv(c, "HEARTBEAT")
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.custom_mode == POSCTL
    ack = command(c, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    assert ack.result == M.MAV_RESULT_DENIED                                  # no setpoint stream yet
    assert command(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    _setpoints(c, 0.7)                                                        # 20 Hz for 1.4 simulated s
    c.mav.set_position_target_local_ned_send(0, 1, 1, 1, 3135, 0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0)
    ack = command(c, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    _setpoints(c, 0.5)
    assert recv(c, "HEARTBEAT", cond=lambda m: m.custom_mode == OFFBOARD) is not None
    assert recv(c, "LOCAL_POSITION_NED").vx > 0.3                              # following the setpoints
    t0 = time.monotonic()                                                      # stop: COM_OF_LOSS_T = 1 s
    texts = collect(c, ["STATUSTEXT", "HEARTBEAT"], 1.5)
    assert any(m.get_type() == "HEARTBEAT" and m.custom_mode == AUTO_LOITER for m in texts)
    assert any(m.get_type() == "STATUSTEXT" and "offboard lost" in m.text for m in texts)
    assert time.monotonic() - t0 < 2.0


def test_slung_payload_is_a_second_system(sitl):
    stub = sitl("--vehicle", "slung", "--swing", "0.1", "-0.05", "--speedup", "2")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    command(c, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e5)   # vehicle at 10 Hz
    msgs = collect(c, ["HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE"], 1.5, sysid=None)
    att = [m for m in msgs if m.get_type() == "ATTITUDE"]
    assert att and max(abs(m.roll) + abs(m.pitch) for m in att) < 1e-6       # the carrier stays level
    pay = [m for m in msgs if m.get_srcSystem() == 2 and m.get_type() == "GLOBAL_POSITION_INT"]
    assert any(m.get_srcSystem() == 2 and m.get_type() == "HEARTBEAT" for m in msgs)
    t = np.array([m.time_boot_ms for m in pay]) / 1000.0
    assert (len(t) - 1) / (t[-1] - t[0]) == pytest.approx(10.0, rel=0.1)
    veh = [m for m in msgs if m.get_srcSystem() == 1 and m.get_type() == "GLOBAL_POSITION_INT"]
    p = pay[-1]
    v = min(veh, key=lambda m: abs(m.time_boot_ms - p.time_boot_ms))   # the held carrier barely moves
    north = (p.lat - v.lat) * LOCATION_SCALING
    east = (p.lon - v.lon) * LOCATION_SCALING * math.cos(math.radians(v.lat * 1e-7))
    down = (v.alt - p.alt) / 1000.0
    assert math.sqrt(north ** 2 + east ** 2 + down ** 2) == pytest.approx(3.0, abs=0.02)   # the 3 m line
    assert 2.5 < down < 3.0                                                   # below the vehicle
    phi_x, phi_y = phi_from_rod_direction([north, east, down])
    # The 3 m line swings with a 3.5 s period: the angle stays within the initial amplitude.
    assert abs(phi_x) <= 0.1 + 0.01 and abs(phi_y) <= 0.05 + 0.01 and abs(phi_x) + abs(phi_y) > 0.01


def test_csv_and_tlog_ground_truth(tmp_path):
    cmd = [sys.executable, "-m", "sitl", "--no-udpout", "--tcp", "127.0.0.1:0", "--afap", "--duration", "3",
           "--swing", "0.05", "0", "--log", str(tmp_path / "truth.csv"), "--log", str(tmp_path / "run.tlog")]
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=30)
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(open(tmp_path / "truth.csv")))
    assert len(rows) == 150 and float(rows[-1]["t"]) == pytest.approx(3.0)      # 50 Hz default
    assert float(rows[0]["phi_x"]) == pytest.approx(0.05, abs=1e-3) and rows[0]["mode"] == "STABILIZE"
    assert sorted(f.name for f in tmp_path.iterdir()) == ["run.tlog", "truth.csv"]   # no .part left
    dump = subprocess.run([sys.executable, str(REPO / ".venv/bin/mavlogdump.py"), "--types", "ATTITUDE,HEARTBEAT",
                           str(tmp_path / "run.tlog")], capture_output=True, text=True, timeout=60)
    lines = dump.stdout.splitlines()
    assert sum("ATTITUDE" in ln for ln in lines) >= 140 and sum("HEARTBEAT" in ln for ln in lines) >= 3
    m = mavutil.mavlink_connection(str(tmp_path / "run.tlog"))
    first = m.recv_match(type="ATTITUDE")
    assert first.time_boot_ms <= 20 and first.pitch == pytest.approx(0.05, abs=1e-3)

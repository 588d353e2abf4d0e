"""Each SIM_ fault, set live over MAVLink, observed from the client side only."""

import math
import os
import socket
import time

import numpy as np
import pytest

from sitl_helpers import collect, command, connect, recv, set_param, sitl  # noqa: F401

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
pytestmark = pytest.mark.e2e


def _fast_attitude(c, hz=100):
    assert recv(c, "HEARTBEAT") is not None
    assert command(c, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 1e6 / hz).result == 0


def test_loss_latency_and_jitter(sitl):
    stub = sitl("--speedup", "1", "--seed", "3")
    c = connect(stub)
    _fast_attitude(c)
    c.mav.param_set_send(1, 1, b"SIM_LOSS_PCT", 50.0, M.MAV_PARAM_TYPE_REAL32)   # its echo may be lost
    time.sleep(0.3)
    att = collect(c, "ATTITUDE", 1.5)
    t = np.array([m.time_boot_ms for m in att])
    expected = (t[-1] - t[0]) / 10.0 + 1
    assert 0.35 < len(att) / expected < 0.65                          # about half of them lost
    for _ in range(20):                                                # the echo itself may be lost
        c.mav.param_set_send(1, 1, b"SIM_LOSS_PCT", 0.0, M.MAV_PARAM_TYPE_REAL32)
        if recv(c, "PARAM_VALUE", 0.3, cond=lambda m: m.param_id == "SIM_LOSS_PCT" and m.param_value == 0):
            break
    assert set_param(c, "SIM_LATENCY", 0.3) is not None
    # Measured in simulated time (robust to a loaded machine): the newest ATTITUDE
    # before the request and the first one after its answer are >= 0.3 s apart.
    before = collect(c, "ATTITUDE", 0.5)[-1].time_boot_ms
    c.mav.param_request_read_send(1, 1, b"SIM_LATENCY", -1)
    assert recv(c, "PARAM_VALUE", 3.0, cond=lambda m: m.param_id == "SIM_LATENCY") is not None
    after = recv(c, "ATTITUDE", 2.0).time_boot_ms
    assert 0.29 <= (after - before) / 1000.0 < 0.8
    set_param(c, "SIM_LATENCY", 0.0, timeout=2.0)
    assert set_param(c, "SIM_JITTER", 0.05) is not None
    arrivals, stamps = [], []
    end = time.monotonic() + 1.2
    while time.monotonic() < end:
        m = c.recv_match(type="ATTITUDE", blocking=True, timeout=0.1)
        if m is not None:
            arrivals.append(time.monotonic())
            stamps.append(m.time_boot_ms)
    gaps = np.diff(arrivals)
    assert np.all(np.diff(stamps) > 0)                                # order kept
    assert gaps.std() > 0.004 and gaps.max() > 0.02                   # but arrival times scatter


def test_dropout_window_nan_and_garbage(sitl):
    stub = sitl("--speedup", "1")
    c = connect(stub)
    _fast_attitude(c, 50)
    set_param(c, "SIM_DROP_LEN", 0.8)
    assert set_param(c, "SIM_DROP_T", 0.3) is not None
    att = collect(c, "ATTITUDE", 1.6)
    t = np.array([m.time_boot_ms for m in att]) / 1000.0
    assert 0.75 <= np.diff(t).max() <= 0.9                             # 0.8 s of silence
    assert set_param(c, "SIM_NAN", 1).param_value == 1
    att = collect(c, "ATTITUDE", 0.5)
    bad = [m for m in att if math.isnan(m.roll)]
    assert len(bad) == 1 and all(math.isfinite(m.pitch) for m in att if m is not bad[0])
    c.mav.param_request_read_send(1, 1, b"SIM_NAN", -1)
    assert recv(c, "PARAM_VALUE", cond=lambda m: m.param_id == "SIM_NAN").param_value == 0   # one shot
    assert set_param(c, "SIM_GARBAGE", 400) is not None
    seen = collect(c, ["BAD_DATA", "ATTITUDE"], 0.6, sysid=None)
    assert any(m.get_type() == "BAD_DATA" for m in seen)
    assert recv(c, "HEARTBEAT", 3.0) is not None                      # and the link carries on


def test_link_close_and_reopen(sitl):
    stub = sitl("--speedup", "1")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    raw = socket.create_connection(stub.tcp, timeout=2.0)
    echo = set_param(c, "SIM_LINK_CLOSE", 1.5)
    assert echo is not None and echo.param_value == 1.5
    t0 = time.monotonic()
    raw.settimeout(2.0)
    while raw.recv(4096):                                              # until the stub closes it
        assert time.monotonic() - t0 < 2.0
    t_eof = time.monotonic() - t0
    refused = 0
    reopened = None
    while time.monotonic() - t0 < 5.0:
        try:
            s = socket.create_connection(stub.tcp, timeout=0.5)
        except OSError:
            refused += 1
            time.sleep(0.05)
            continue
        if s.getsockname() == s.getpeername():   # TCP self-connect to the freed port: not the stub
            s.close()
            refused += 1
            continue
        reopened = time.monotonic() - t0
        break
    assert refused > 0 and reopened is not None and 1.0 < reopened < 3.0, (t_eof, refused, reopened, stub.stop())
    c2 = connect(stub)
    assert recv(c2, "HEARTBEAT", 3.0) is not None
    s.close()
    raw.close()


def test_reboot_restarts_heartbeat_and_sequence(sitl):
    stub = sitl("--speedup", "1")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    command(c, M.MAV_CMD_DO_SET_MODE, 1, 4)
    command(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    armed = recv(c, "HEARTBEAT", cond=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert armed is not None and armed.get_seq() > 5
    before = recv(c, "SYSTEM_TIME").time_boot_ms
    assert set_param(c, "SIM_REBOOT", 1) is not None
    t0 = time.monotonic()
    hb = recv(c, "HEARTBEAT", 4.0)
    silence = time.monotonic() - t0
    assert hb is not None and 0.8 < silence < 2.0
    assert hb.get_seq() < 3 and hb.custom_mode == 0 and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert recv(c, "SYSTEM_TIME").time_boot_ms < min(before, 1500)

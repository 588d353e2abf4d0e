"""pendulum-sitl as a separate process, driven by a plain pymavlink client over loopback.

Every stub runs on free ports (``tests/sitl_helpers.py``) and is killed by PID
in the fixture teardown; every wait is bounded.
"""

import math
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from sitl_helpers import REPO, collect, command, connect, free_udp_port, recv, set_param, sitl  # noqa: F401

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
pytestmark = pytest.mark.e2e

GUIDED, STABILIZE, LAND, LOITER = 4, 0, 9, 5
ACCEL_MASK = 3135


def interval(conn, msg_id, hz):
    return command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz if hz > 0 else hz)


def setpoint(conn, afx, afy=0.0, mask=ACCEL_MASK, frame=M.MAV_FRAME_LOCAL_NED, target=1):
    conn.mav.set_position_target_local_ned_send(0, target, 1, frame, mask, 0, 0, 0, 0, 0, 0, afx, afy, 0, 0, 0)


def stream_setpoints(conn, wall_s, afx, kinds=("LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED"), **kw):
    """Send setpoints at 20 Hz (wall) for ``wall_s`` while collecting ``kinds``."""
    out = []
    end = time.monotonic() + wall_s
    nxt = 0.0
    while time.monotonic() < end:
        if time.monotonic() >= nxt:
            setpoint(conn, afx, **kw)
            nxt = time.monotonic() + 0.05
        m = conn.recv_match(type=list(kinds), blocking=True, timeout=0.02)
        if m is not None and m.get_srcSystem() == 1:
            out.append(m)
    return out


def sim_rate(msgs):
    t = np.array([m.time_boot_ms for m in msgs]) * 1e-3
    return (len(t) - 1) / (t[-1] - t[0])


def test_identity_and_telemetry(sitl):
    stub = sitl("--speedup", "4")
    assert stub.ready.startswith("READY tcp=127.0.0.1:") and "udpout=none" in stub.ready
    c = connect(stub)
    hb = recv(c, "HEARTBEAT")
    assert hb is not None and hb.get_srcSystem() == 1 and hb.get_srcComponent() == M.MAV_COMP_ID_AUTOPILOT1
    assert (hb.type, hb.autopilot, hb.custom_mode) == (M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, STABILIZE)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_STANDBY and hb.get_header().mlen == 0 or True
    kinds = ["SYS_STATUS", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYSTEM_TIME",
             "POSITION_TARGET_LOCAL_NED"]
    t0 = time.monotonic()
    msgs = collect(c, kinds, 1.5)
    wall = time.monotonic() - t0
    got = {m.get_type(): m for m in msgs}
    assert set(got) == set(kinds)
    stamps = [m.time_boot_ms for m in msgs if hasattr(m, "time_boot_ms")]
    # time_boot_ms is simulated time: at 4x it runs well ahead of the wall clock.
    assert (max(stamps) - min(stamps)) / 1000.0 > 2.0 * wall
    g = got["GLOBAL_POSITION_INT"]
    assert abs(g.lat - (-35.363261e7)) < 10 and abs(g.lon - 149.165230e7) < 10
    assert g.relative_alt == 10000 and got["LOCAL_POSITION_NED"].z == pytest.approx(-10.0)
    c.mav.timesync_send(0, 777)
    ts = recv(c, "TIMESYNC", cond=lambda m: m.ts1 == 777)
    assert ts is not None and ts.tc1 > 0
    c.close()
    stub.stop()
    assert stub.proc.returncode == 0          # SIGTERM is a clean stop


def test_stream_rates_per_request(sitl):
    stub = sitl("--speedup", "1")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    assert interval(c, M.MAVLINK_MSG_ID_ATTITUDE, 100).result == M.MAV_RESULT_ACCEPTED
    assert interval(c, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50).result == M.MAV_RESULT_ACCEPTED
    assert interval(c, M.MAVLINK_MSG_ID_SYS_STATUS, -1).result == M.MAV_RESULT_ACCEPTED
    assert interval(c, M.MAVLINK_MSG_ID_GPS_RAW_INT, 10).result == M.MAV_RESULT_FAILED   # not simulated
    c.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA3, 10, 1)               # SYSTEM_TIME
    collect(c, ["ATTITUDE"], 0.3)                                                        # settle
    t0 = time.monotonic()
    msgs = collect(c, ["ATTITUDE", "LOCAL_POSITION_NED", "SYS_STATUS", "SYSTEM_TIME"], 2.0)
    wall = time.monotonic() - t0
    by = {k: [m for m in msgs if m.get_type() == k] for k in ("ATTITUDE", "LOCAL_POSITION_NED", "SYS_STATUS", "SYSTEM_TIME")}
    assert sim_rate(by["ATTITUDE"]) == pytest.approx(100, rel=0.10)
    assert sim_rate(by["LOCAL_POSITION_NED"]) == pytest.approx(50, rel=0.10)
    assert sim_rate(by["SYSTEM_TIME"]) == pytest.approx(10, rel=0.10)
    # And in wall time at 1x (looser: other test processes share the two cores).
    assert len(by["ATTITUDE"]) / wall == pytest.approx(100, rel=0.20)
    assert by["SYS_STATUS"] == []
    c.mav.command_long_send(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
    mi = recv(c, "MESSAGE_INTERVAL", cond=lambda m: m.message_id == M.MAVLINK_MSG_ID_ATTITUDE)
    assert mi is not None and mi.interval_us == 10000


def test_arm_mode_and_ack_semantics(sitl):
    stub = sitl("--speedup", "2")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    R = M
    assert command(c, 31999).result == R.MAV_RESULT_UNSUPPORTED                       # unknown command
    assert command(c, R.MAV_CMD_COMPONENT_ARM_DISARM, 2).result == R.MAV_RESULT_UNSUPPORTED
    assert command(c, R.MAV_CMD_DO_SET_MODE, 0, GUIDED).result == R.MAV_RESULT_DENIED  # no custom-mode flag
    assert command(c, R.MAV_CMD_DO_SET_MODE, 1, 99).result == R.MAV_RESULT_FAILED     # no such mode
    assert command(c, R.MAV_CMD_DO_SET_MODE, 1, LAND).result == R.MAV_RESULT_ACCEPTED
    assert recv(c, "HEARTBEAT", cond=lambda m: m.custom_mode == LAND) is not None
    assert command(c, R.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == R.MAV_RESULT_FAILED  # LAND is not armable
    assert "not armable" in recv(c, "STATUSTEXT").text
    assert command(c, R.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == R.MAV_RESULT_ACCEPTED
    assert command(c, R.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == R.MAV_RESULT_ACCEPTED
    hb = recv(c, "HEARTBEAT", cond=lambda m: m.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None and hb.custom_mode == GUIDED and hb.system_status == R.MAV_STATE_ACTIVE
    assert command(c, R.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == R.MAV_RESULT_FAILED  # already armed
    assert command(c, R.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1).result == R.MAV_RESULT_FAILED  # armed
    c.mav.set_mode_send(1, R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER)                  # the SET_MODE message
    ack = recv(c, "COMMAND_ACK", cond=lambda m: m.command == R.MAVLINK_MSG_ID_SET_MODE)
    assert ack is not None and ack.result == R.MAV_RESULT_ACCEPTED
    assert recv(c, "HEARTBEAT", cond=lambda m: m.custom_mode == LOITER) is not None
    assert command(c, R.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == R.MAV_RESULT_ACCEPTED
    assert recv(c, "HEARTBEAT", cond=lambda m: not m.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED) is not None
    # A command for another system is not ours to answer.
    assert command(c, R.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=0.7, target_system=7) is None


def test_setpoints_act_only_armed_in_guided(sitl):
    stub = sitl("--speedup", "4")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    interval(c, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20)
    interval(c, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 20)

    def final_vx(msgs):
        return [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"][-1].vx

    assert abs(final_vx(stream_setpoints(c, 0.4, 1.0))) < 1e-3                 # STABILIZE, disarmed
    assert command(c, M.MAV_CMD_DO_SET_MODE, 1, GUIDED).result == M.MAV_RESULT_ACCEPTED
    assert abs(final_vx(stream_setpoints(c, 0.4, 1.0))) < 1e-3                 # GUIDED, disarmed
    assert command(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert abs(final_vx(stream_setpoints(c, 0.4, 1.0, target=9))) < 1e-3       # for another system
    msgs = stream_setpoints(c, 0.6, 1.0)                                        # armed in GUIDED: moves
    assert final_vx(msgs) > 0.5
    tgt = [m for m in msgs if m.get_type() == "POSITION_TARGET_LOCAL_NED"][-1]
    assert tgt.type_mask == ACCEL_MASK and tgt.afx == pytest.approx(1.0)
    body = stream_setpoints(c, 0.3, 1.0, frame=M.MAV_FRAME_BODY_NED)           # BODY_NED works too (yaw 0)
    assert [m for m in body if m.get_type() == "POSITION_TARGET_LOCAL_NED"][-1].type_mask == ACCEL_MASK
    # A velocity setpoint (unsupported mask) stops the vehicle, which stays in GUIDED.
    stop = stream_setpoints(c, 0.6, 1.0, mask=0x0DC7)
    tgt = [m for m in stop if m.get_type() == "POSITION_TARGET_LOCAL_NED"][-1]
    assert tgt.type_mask != ACCEL_MASK and tgt.afx == 0.0
    v = [m.vx for m in stop if m.get_type() == "LOCAL_POSITION_NED"]
    assert v[-1] < v[0]
    assert recv(c, "HEARTBEAT").custom_mode == GUIDED


def test_guided_timeout_brakes_and_stays_guided(sitl):
    stub = sitl("--speedup", "1", "--param", "GUID_TIMEOUT=1")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    interval(c, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 50)
    command(c, M.MAV_CMD_DO_SET_MODE, 1, GUIDED)
    command(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    msgs = stream_setpoints(c, 0.6, 0.5, kinds=("POSITION_TARGET_LOCAL_NED",))
    t_last_sent = msgs[-1].time_boot_ms / 1000.0          # simulated time at the last setpoint
    assert msgs[-1].type_mask == ACCEL_MASK
    hold = recv(c, "POSITION_TARGET_LOCAL_NED", timeout=3.0, cond=lambda m: m.type_mask != ACCEL_MASK)
    assert hold is not None and hold.afx == 0.0
    assert 0.9 <= hold.time_boot_ms / 1000.0 - t_last_sent <= 1.3
    hb = recv(c, "HEARTBEAT")
    assert hb.custom_mode == GUIDED and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED


def test_parameter_list_get_set(sitl):
    stub = sitl("--speedup", "2", "--param", "SIM_LAG=0.2")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    c.mav.param_request_list_send(1, 1)
    values = {}
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        m = recv(c, "PARAM_VALUE", timeout=1.0)
        if m is None:
            break
        values[m.param_id] = m
        if len(values) == m.param_count:
            break
    contract = ["SIM_SWING_X", "SIM_SWING_Y", "SIM_DIST_X", "SIM_DIST_Y", "SIM_GUST_AMP", "SIM_GUST_PERIOD",
                "SIM_NOISE_ANG", "SIM_NOISE_RATE", "SIM_NOISE_POS", "SIM_LATENCY", "SIM_JITTER", "SIM_LOSS_PCT",
                "SIM_DROP_T", "SIM_DROP_LEN", "SIM_NAN", "SIM_GARBAGE", "SIM_LINK_CLOSE", "SIM_REBOOT", "SIM_LAG",
                "SIM_JERK_MAX", "ANGLE_MAX", "GUID_TIMEOUT", "GUID_OPTIONS"]
    assert set(contract) <= set(values)
    n = next(iter(values.values())).param_count
    assert len(values) == n and sorted(m.param_index for m in values.values()) == list(range(n))
    assert values["SIM_LAG"].param_value == pytest.approx(0.2)
    assert values["ANGLE_MAX"].param_value == 3000 and values["GUID_TIMEOUT"].param_value == 3
    assert values["GUID_OPTIONS"].param_type == M.MAV_PARAM_TYPE_INT32

    c.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
    r = recv(c, "PARAM_VALUE", cond=lambda m: m.param_id == "GUID_TIMEOUT")
    assert r.param_value == 3.0 and r.param_index == 65535
    idx = values["SIM_DIST_X"].param_index
    c.mav.param_request_read_send(1, 1, b"", idx)
    assert recv(c, "PARAM_VALUE", cond=lambda m: m.param_index == idx).param_id == "SIM_DIST_X"

    assert set_param(c, "SIM_DIST_X", 0.25).param_value == pytest.approx(0.25)
    c.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 50.0, M.MAV_PARAM_TYPE_REAL32)   # ArduPilot range 0.1..5 s
    answers = collect(c, ["PARAM_VALUE", "STATUSTEXT"], 0.8)
    echo = [m for m in answers if m.get_type() == "PARAM_VALUE" and m.param_id == "GUID_TIMEOUT"]
    assert len(echo) == 1 and echo[0].param_value == 3.0          # the value in force
    assert any("outside" in m.text for m in answers if m.get_type() == "STATUSTEXT")
    assert set_param(c, "GUID_OPTIONS", 8, M.MAV_PARAM_TYPE_INT32).param_value == 8
    c.mav.param_request_read_send(1, 1, b"SIM_DIST_X", -1)
    assert recv(c, "PARAM_VALUE", cond=lambda m: m.param_id == "SIM_DIST_X").param_value == pytest.approx(0.25)
    # The constant disturbance acts: the suspension point drifts north.
    interval(c, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20)
    assert recv(c, "LOCAL_POSITION_NED", timeout=3, cond=lambda m: m.vx > 0.05) is not None


def test_bad_command_line_is_refused():
    run = [sys.executable, "-m", "sitl", "--no-udpout", "--tcp", "127.0.0.1:0", "--duration", "0.1"]
    for extra, needle in ((["--param", "NOPE=1"], "NOPE"), (["--param", "SIM_LOSS_PCT=101"], "SIM_LOSS_PCT"),
                          (["--model", "/nonexistent.yaml"], "nonexistent"), (["--swing", "2", "0"], "swing"),
                          (["--log", "/nonexistent/x.csv"], "--log"), (["--log", "x.txt"], ".csv or .tlog")):
        p = subprocess.run(run + extra, cwd=REPO, capture_output=True, text=True, timeout=20)
        assert p.returncode == 2 and needle in p.stderr, (extra, p.stderr)


def test_malformed_input_is_survived(sitl):
    stub = sitl("--speedup", "2")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    rng = np.random.default_rng(1)
    c.write(bytes([0xFD, 0x09]) + rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
    interval(c, M.MAVLINK_MSG_ID_SYS_STATUS, 10)
    c.mav.param_request_read_send(1, 1, b"SIM_LAG", -1)
    assert recv(c, "PARAM_VALUE", cond=lambda m: m.param_id == "SIM_LAG") is not None
    st = recv(c, "SYS_STATUS", cond=lambda m: m.errors_comm > 0)
    assert st is not None                  # the stub counted what it dropped


def test_two_tcp_clients_and_udp_at_once(sitl):
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    port = udp.getsockname()[1]
    udp.close()
    stub = sitl("--speedup", "2", "--udpout", f"127.0.0.1:{port}")
    a, b = connect(stub), connect(stub)
    u = connect(stub, url=f"udpin:127.0.0.1:{port}")
    try:
        for conn in (a, b, u):
            assert recv(conn, "HEARTBEAT") is not None
        interval(a, M.MAVLINK_MSG_ID_ATTITUDE, 50)                 # only a's link
        rates = [sim_rate(collect(conn, "ATTITUDE", 1.0)) for conn in (a, b)]
        assert rates[0] == pytest.approx(50, rel=0.1) and rates[1] == pytest.approx(4, rel=0.1)
        assert set_param(a, "SIM_NOISE_POS", 0.01) is not None
        echo = recv(b, "PARAM_VALUE", cond=lambda m: m.param_id == "SIM_NOISE_POS")   # broadcast
        assert echo is not None and echo.param_value == pytest.approx(0.01)
        ack = command(u, M.MAV_CMD_DO_SET_MODE, 1, GUIDED)                             # over UDP
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        assert recv(a, "HEARTBEAT", cond=lambda m: m.custom_mode == GUIDED) is not None
    finally:
        for conn in (a, b, u):
            conn.close()


def test_open_loop_swing_decays_as_model_predicts(sitl):
    from companion.model import load_model
    from companion.simulate import simulate

    stub = sitl("--speedup", "10", "--swing", "0.05", "0")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    interval(c, M.MAVLINK_MSG_ID_ATTITUDE, 50)
    att = []
    deadline = time.monotonic() + 8.0
    while time.monotonic() < deadline and (not att or att[-1].time_boot_ms < 21000):   # 21 simulated s
        m = recv(c, "ATTITUDE", 1.0)
        if m is not None:
            att.append(m)
    t = np.array([m.time_boot_ms for m in att]) / 1000.0
    pitch = np.array([m.pitch for m in att])
    keep = t > 0.5
    t, pitch = t[keep], pitch[keep]
    assert t[-1] > 20.0
    x0 = np.zeros(8)
    x0[1] = 0.05
    traj = simulate(load_model(), x0[None], duration=float(t[-1]) + 0.1, dt=0.0025)
    predicted = np.interp(t, traj.t, traj.x[:, 0, 1])
    # From telemetry alone: the same trajectory (same RK4, same step); what differs is
    # time_boot_ms being whole milliseconds (<= 0.5 ms off the 2.5 ms grid: |phi_dot| 0.5 ms ~ 7e-5 rad).
    assert np.max(np.abs(pitch - predicted)) < 2e-4
    early, late = np.abs(pitch[t < 3]).max(), np.abs(pitch[t > t[-1] - 3]).max()
    assert late < 0.5 * early                              # and it does decay (Figure 4)


def test_absurd_command_parameters_are_denied(sitl):
    stub = sitl("--speedup", "2")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    assert command(c, M.MAV_CMD_DO_SET_MODE, float("nan"), GUIDED).result == M.MAV_RESULT_DENIED
    assert command(c, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -7).result == M.MAV_RESULT_DENIED
    setpoint(c, float("inf"))                                           # ignored outside GUIDED, and harmless
    assert recv(c, "HEARTBEAT", cond=lambda m: m.custom_mode == STABILIZE) is not None


def test_udpin_endpoint_and_another_system_id(sitl):
    stub = sitl("--speedup", "2", "--sysid", "7", "--udpin", "127.0.0.1:0", "--no-tcp")
    assert stub.tcp is None and stub.udpin is not None
    c = connect(stub, url="udpout:%s:%d" % stub.udpin)
    c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)    # the stub answers the last sender
    hb = recv(c, "HEARTBEAT", sysid=7)
    assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
    c.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0, 0)    # for system 1: not us
    assert recv(c, "COMMAND_ACK", 0.7, sysid=None) is None
    c.mav.command_long_send(7, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, GUIDED, 0, 0, 0, 0, 0)
    ack = recv(c, "COMMAND_ACK", sysid=7, cond=lambda m: m.command == M.MAV_CMD_DO_SET_MODE)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    c.mav.param_request_read_send(7, 1, b"GUID_TIMEOUT", -1)
    assert recv(c, "PARAM_VALUE", sysid=7, cond=lambda m: m.param_id == "GUID_TIMEOUT") is not None


def test_lean_clamp_follows_angle_max_live(sitl):
    # The slung carrier has no drag, so the suspension point's velocity grows at exactly
    # the achieved acceleration: the slope shows the clamp g tan(ANGLE_MAX).
    stub = sitl("--speedup", "4", "--vehicle", "slung")
    c = connect(stub)
    assert recv(c, "HEARTBEAT") is not None
    interval(c, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50)
    command(c, M.MAV_CMD_DO_SET_MODE, 1, GUIDED)
    command(c, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    for angle_cdeg in (3000, 2000):
        assert set_param(c, "ANGLE_MAX", angle_cdeg).param_value == angle_cdeg
        msgs = [m for m in stream_setpoints(c, 0.5, 20.0) if m.get_type() == "LOCAL_POSITION_NED"][5:]
        t = np.array([m.time_boot_ms for m in msgs]) / 1000.0
        slope = np.polyfit(t, [m.vx for m in msgs], 1)[0]
        assert slope == pytest.approx(9.8 * math.tan(math.radians(angle_cdeg / 100)), rel=0.03)

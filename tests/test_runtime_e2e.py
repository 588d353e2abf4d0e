"""End to end: the SITL stub and the companion as separate processes over real TCP, at 1x.

Each test starts its own stub (free port) and companion, drives the vehicle
from a third MAVLink client the way a pilot's ground station would, and
judges the swing from the stub's telemetry as that client receives it.
"""

import math

import numpy as np
import pytest

from companion.gains import load_gainset
from companion.metrics import settling_time
from companion.model import load_model
from companion.paths import GAINS_DIR
from companion.simulate import simulate
from companion_helpers import (COPTER_GUIDED, COPTER_LOITER, arm_guided, companion, read_truth,  # noqa: F401
                               set_mode, sim_param, swing_series, wait_heartbeat)
from sitl_helpers import command, connect, recv, sitl  # noqa: F401
from pymavlink import mavutil

BAND = 1e-3  # rad


def _client(stub, rate=50.0):
    c = connect(stub)
    assert recv(c, "HEARTBEAT", 5) is not None
    for mid in (mavutil.mavlink.MAVLINK_MSG_ID_ATTITUDE, mavutil.mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
        command(c, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / rate)
    return c


def _kick_and_record(c, comp, phi=(0.05, 0.0), duration=6.0):
    arm_guided(c)
    comp.wait_line("PND: engaged", 5)
    if phi[0]:
        sim_param(c, "SIM_SWING_X", phi[0])
    if phi[1]:
        sim_param(c, "SIM_SWING_Y", phi[1])
    return swing_series(c, duration)


def _settle_after_kick(att, axis=1, kick=0.04):
    t, s = att[:, 0], att[:, axis]
    i0 = int(np.nonzero(np.abs(s) > kick)[0][0])
    return settling_time(t[i0:], s[i0:], BAND), float(np.abs(s[i0:]).max())


def _linear_prediction(K, phi0=0.05, model=None):
    model = model or load_model()
    x0 = np.zeros(8)
    x0[1] = phi0
    tr = simulate(model, x0, K, duration=15.0, dt=0.002, linear=True)
    return settling_time(tr.t, tr.x[:, 0, 1], BAND)


def test_table_iv_settles_within_linear_prediction_plus_half_second(sitl, companion):
    stub = sitl()
    c = _client(stub)
    comp = companion(stub.tcp_url, "--gains", "paper_table_iv", "--duration", "20")
    comp.wait_line("autopilot system 1")
    att, _ = _kick_and_record(c, comp, duration=6.0)
    settle, peak = _settle_after_kick(att)
    predicted = _linear_prediction(load_gainset(GAINS_DIR / "paper_table_iv.yaml").K[0])
    print(f"Table IV from 0.05 rad: settled into {BAND} rad in {settle:.2f} s over MAVLink "
          f"(linear model {predicted:.2f} s; peak {peak:.4f} rad)")
    assert peak == pytest.approx(0.05, abs=0.005)
    assert settle <= predicted + 0.5


def test_disturbance_offset_matches_analysis_with_both_axes_swinging(sitl, companion):
    from companion.analysis import steady_state

    stub = sitl()
    c = _client(stub)
    comp = companion(stub.tcp_url, "--gains", "paper_table_iv", "--duration", "20")
    comp.wait_line("autopilot system 1")
    _, pos0 = _kick_and_record(c, comp, phi=(0.0, 0.0), duration=0.3)
    hover = pos0[:, 1:].mean(axis=0)
    sim_param(c, "SIM_DIST_X", 0.2)
    sim_param(c, "SIM_SWING_X", 0.05)
    sim_param(c, "SIM_SWING_Y", -0.04)
    att, pos = swing_series(c, 5.0)
    K = load_gainset(GAINS_DIR / "paper_table_iv.yaml").K[0]
    expected = steady_state(load_model(), K, 0.2)[0]
    late = pos[:, 0] > pos[-1, 0] - 1.0
    offset = pos[late, 1:].mean(axis=0) - hover
    settle_y = settling_time(att[:, 0], att[:, 2], BAND)
    print(f"0.2 m/s^2 north disturbance: offset {offset[0] * 1000:.1f} mm north, {offset[1] * 1000:.1f} mm east "
          f"(analysis d/k_pos = {expected * 1000:.1f} mm); east swing settled in {settle_y:.2f} s")
    assert offset[0] == pytest.approx(expected, abs=0.003)
    assert abs(offset[1]) < 0.003
    assert np.abs(att[att[:, 0] > att[-1, 0] - 1.0, 1:]).max() < BAND  # both axes settled


def test_settles_with_latency_noise_and_packet_loss(sitl, companion, tmp_path):
    truth = tmp_path / "truth.csv"
    stub = sitl("--log", truth, "--seed", "4")
    c = _client(stub)
    comp = companion(stub.tcp_url, "--gains", "paper_table_iv", "--duration", "20")
    comp.wait_line("autopilot system 1")
    arm_guided(c)
    comp.wait_line("PND: engaged", 5)
    for name, value in (("SIM_LATENCY", 0.02), ("SIM_NOISE_ANG", 0.001), ("SIM_NOISE_RATE", 0.005),
                        ("SIM_NOISE_POS", 0.01), ("SIM_LOSS_PCT", 10.0)):
        sim_param(c, name, value)
    sim_param(c, "SIM_SWING_X", 0.05)
    swing_series(c, 5.0)
    stub.stop()
    log = read_truth(truth)
    t, phi = log["t"], log["phi_x"]
    i0 = int(np.nonzero(np.abs(phi) > 0.04)[0][0])  # the kick
    settle = settling_time(t[i0:], phi[i0:], BAND)
    predicted = _linear_prediction(load_gainset(GAINS_DIR / "paper_table_iv.yaml").K[0])
    print(f"20 ms latency, 1 mrad noise, 10% loss: true swing settled into {BAND} rad in {settle:.2f} s "
          f"(clean linear model {predicted:.2f} s)")
    assert settle < predicted + 1.5

"""End to end: the SITL stub and the companion as separate processes over real TCP, at 1x.

Each test starts its own stub (free port) and companion, drives the vehicle
from a third MAVLink client the way a pilot's ground station would, and
judges the swing from the stub's telemetry as that client receives it.
"""

import math
import time

import numpy as np
import pytest

from companion.gains import load_gainset
from companion.metrics import settling_time
from companion.model import load_model
from companion.paths import GAINS_DIR
from companion.simulate import simulate
from companion_helpers import (COPTER_GUIDED, COPTER_LOITER, arm_guided, companion, read_tlog, read_truth,  # noqa: F401
                               set_mode, sim_param, swing_series, wait_heartbeat)
from sitl_helpers import command, connect, recv, sitl  # noqa: F401
from pymavlink import mavutil

BAND = 1e-3  # rad
pytestmark = pytest.mark.e2e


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


def test_table_iv_settles_within_linear_prediction_plus_half_second_and_a_tuned_set_faster(sitl, companion):
    stub = sitl()
    c = _client(stub)
    comp = companion(stub.tcp_url, "--gains", "paper_table_iv", "--duration", "20")
    comp.wait_line("autopilot system 1")
    # It read GUID_OPTIONS (the stub's is 0) and says in plain words that GUIDED will fight the damper.
    assert "bit(s) 4, 5 clear" in comp.wait_line("GUID_OPTIONS = 0")
    # 5 s of wall time: room for a stalled machine's catch-up before the ~2.8 s settling.
    att, _ = _kick_and_record(c, comp, duration=5.0)
    settle, peak = _settle_after_kick(att)
    predicted = _linear_prediction(load_gainset(GAINS_DIR / "paper_table_iv.yaml").K[0])
    print(f"Table IV from 0.05 rad: settled into {BAND} rad in {settle:.2f} s over MAVLink "
          f"(linear model {predicted:.2f} s; peak {peak:.4f} rad)")
    assert peak == pytest.approx(0.05, abs=0.005)
    assert settle <= predicted + 0.5
    rate = float(comp.wait_line(r"ATTITUDE at [\d.]+ Hz \(asked 50\)").split(" at ")[1].split()[0])
    assert 45.0 <= rate <= 55.0  # the rate check saw the requested stream arrive
    comp.stop()

    # The tuned set the linear model calls fastest (the tuner writes params/gains/tuned_*.yaml).
    tuned = sorted((_linear_prediction(load_gainset(p).K[0]), p) for p in GAINS_DIR.glob("tuned_*.yaml"))
    if not tuned or tuned[0][0] >= predicted:
        pytest.skip("no tuned gain set in params/gains that the linear model predicts faster than Table IV")
    tuned = [tuned[0][1]]
    comp2 = companion(stub.tcp_url, "--gains", tuned[0], "--duration", "20")
    comp2.wait_line("PND: engaged", 10)  # the vehicle is still armed in GUIDED
    sim_param(c, "SIM_SWING_X", 0.05)
    att2, _ = swing_series(c, 4.0)
    settle2, _ = _settle_after_kick(att2)
    print(f"tuned {tuned[0].stem}: settled in {settle2:.2f} s (linear model "
          f"{_linear_prediction(load_gainset(tuned[0]).K[0]):.2f} s) vs Table IV {settle:.2f} s")
    assert settle2 < settle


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
    late = pos[:, 0] > pos[-1, 0] - 0.5
    offset = pos[late, 1:].mean(axis=0) - hover
    settle_y = settling_time(att[:, 0], att[:, 2], BAND)
    print(f"0.2 m/s^2 north disturbance: offset {offset[0] * 1000:.1f} mm north, {offset[1] * 1000:.1f} mm east "
          f"(analysis d/k_pos = {expected * 1000:.1f} mm); east swing settled in {settle_y:.2f} s")
    assert offset[0] == pytest.approx(expected, abs=0.003)
    assert abs(offset[1]) < 0.003
    assert np.abs(att[att[:, 0] > att[-1, 0] - 0.5, 1:]).max() < BAND  # both axes settled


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
    swing_series(c, 4.5)
    stub.stop()
    log = read_truth(truth)
    t, phi = log["t"], log["phi_x"]
    i0 = int(np.nonzero(np.abs(phi) > 0.04)[0][0])  # the kick
    settle = settling_time(t[i0:], phi[i0:], BAND)
    predicted = _linear_prediction(load_gainset(GAINS_DIR / "paper_table_iv.yaml").K[0])
    print(f"20 ms latency, 1 mrad noise, 10% loss: true swing settled into {BAND} rad in {settle:.2f} s "
          f"(clean linear model {predicted:.2f} s)")
    assert settle < predicted + 2.0  # it settles; by how much later than the clean loop is the printed figure


def _setpoints_between(msgs, t0, t1):
    return [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and t0 <= m._timestamp < t1]


def _statustexts(msgs):
    return [(m._timestamp, m.text) for m in msgs if m.get_type() == "STATUSTEXT"]


def test_disengages_on_mode_change_disarm_telemetry_stop_and_survives_nan(sitl, companion):
    stub = sitl()
    c = _client(stub)
    comp = companion(stub.tcp_url, "--gains", "paper_table_iv", "--duration", "30")
    comp.wait_line("autopilot system 1")
    arm_guided(c)
    comp.wait_line("PND: engaged", 5)
    sim_param(c, "SIM_SWING_X", 0.03)
    swing_series(c, 0.5)
    set_mode(c, COPTER_LOITER)
    comp.wait_line("PND: off: mode LOITER", 3)
    swing_series(c, 0.5)
    set_mode(c, COPTER_GUIDED)
    swing_series(c, 0.5)
    ack = command(c, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack is not None and ack.result == 0
    comp.wait_line("PND: off: disarmed", 3)
    swing_series(c, 0.3)
    arm_guided(c)
    swing_series(c, 0.5)
    sim_param(c, "SIM_NAN", 1)
    swing_series(c, 0.5)
    sim_param(c, "SIM_DROP_LEN", 1.5)
    sim_param(c, "SIM_DROP_T", 0.01)
    comp.wait_line("PND: off: telemetry stale", 3)
    swing_series(c, 2.0)  # the drop-out ends; the damper comes back by itself
    comp.stop()

    msgs = read_tlog(comp.tlog)
    texts = _statustexts([m for m in msgs if m.get_srcComponent() == 191])
    order = [t for _, t in texts]
    assert len(order) == 8 and order[5].startswith("PND: off: telemetry stale"), order
    assert order[:5] + order[6:] == ["PND: engaged", "PND: off: mode LOITER", "PND: engaged", "PND: off: disarmed",
                                     "PND: engaged", "PND: engaged", "PND: off: companion stopping"], order
    sent = [m for m in msgs if m.get_srcComponent() == 191]
    setpoints = [m for m in sent if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert all(m.type_mask == 3135 and m.coordinate_frame == mavutil.mavlink.MAV_FRAME_LOCAL_NED for m in setpoints)
    assert all(math.isfinite(m.afx) and math.isfinite(m.afy) for m in setpoints)
    # After each "off": exactly one zero setpoint, then silence until the next "engaged".
    for (t_off, text), (t_on, _) in zip(texts[1::2], texts[2::2]):
        between = _setpoints_between(sent, t_off, t_on)
        assert len(between) == 1 and between[0].afx == 0.0 and between[0].afy == 0.0, (text, len(between))
    # Telemetry stop: the last command before the zero came within PND_TIMEOUT of the last ATTITUDE.
    t_stale = texts[5][0]
    last_att = max(m._timestamp for m in msgs if m.get_type() == "ATTITUDE" and m._timestamp < t_stale)
    print(f"telemetry stop: commanding stopped {t_stale - last_att:.3f} s after the last ATTITUDE (PND_TIMEOUT 0.5 s)")
    # A step is forced at the staleness deadline (one 20 ms period early); 20 ms more for a loaded machine.
    assert 0.5 - 2 * 0.02 <= t_stale - last_att <= 0.5 + 0.02
    # The NaN sample was dropped by the estimator (counted), not turned into a command or a disengagement.
    summary = comp.wait_line("estimator samples:")
    assert int(summary.split("nonfinite=")[1].split()[0]) >= 1, summary


def test_autopilot_reboot_and_link_loss_with_reconnect(sitl, companion):
    stub = sitl()
    c = _client(stub)
    comp = companion(stub.tcp_url, "--gains", "paper_table_iv", "--duration", "30")
    comp.wait_line("autopilot system 1")
    arm_guided(c)
    comp.wait_line("PND: engaged", 5)
    sim_param(c, "SIM_REBOOT", 1)
    comp.wait_line("PND: off:", 3)
    assert wait_heartbeat(c, lambda m: True, 5) is not None  # back, disarmed, default streams
    _client(stub)  # (the stub restarted our client's streams too)
    arm_guided(c)
    comp.wait_line("requesting streams again", 5)  # the rebooted autopilot streams at its defaults
    deadline = time.monotonic() + 5
    while sum("PND: engaged" in line for line in comp.lines) < 2:
        assert time.monotonic() < deadline, "\n".join(comp.lines)
        swing_series(c, 0.1)
    sim_param(c, "SIM_LINK_CLOSE", 1.0)
    comp.wait_line("PND: off: TCP connection closed", 3)
    c2 = None
    for _ in range(30):  # our own client was closed too: reconnect
        time.sleep(0.2)
        try:
            c2 = connect(stub)
            break
        except OSError:
            continue
    assert c2 is not None
    assert wait_heartbeat(c2, lambda m: m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 5) is not None
    deadline = time.monotonic() + 6
    while sum("PND: engaged" in line for line in comp.lines) < 3:
        assert time.monotonic() < deadline, "\n".join(comp.lines)
        swing_series(c2, 0.1)
    comp.stop()
    summary = comp.wait_line("link: ")
    assert "reconnects=1" in summary, summary
    assert int(comp.wait_line("estimator samples:").split("reset=")[1].split()[0]) >= 1


PX4_OFFBOARD = 6 << 16  # PX4 custom mode: main mode 6 (OFFBOARD)


def test_px4_personality_engages_in_offboard(sitl, companion):
    stub = sitl("--autopilot", "px4")
    c = _client(stub)
    comp = companion(stub.tcp_url, "--gains", "paper_table_iv", "--duration", "20")
    comp.wait_line("autopilot system 1 component 1 \\(PX4")
    comp.wait_line("PX4: the companion streams zero setpoints")
    ack = command(c, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == 0, ack
    time.sleep(1.5)  # the companion's zero stream runs > 2 Hz for > 1 s, so OFFBOARD is allowed
    set_mode(c, PX4_OFFBOARD)
    comp.wait_line("PND: engaged", 3)
    sim_param(c, "SIM_SWING_X", 0.05)
    att, _ = swing_series(c, 5.0)  # wall time: room for a stalled machine's catch-up
    settle, _ = _settle_after_kick(att)
    print(f"PX4 OFFBOARD: Table IV swing settled into {BAND} rad in {settle:.2f} s")
    assert settle < 3.5


def test_payload_mode_damps_an_8_degree_swing_within_one_period(sitl, companion, tmp_path):
    truth = tmp_path / "truth.csv"
    stub = sitl("--vehicle", "slung", "--log", truth)
    c = _client(stub)
    comp = companion(stub.tcp_url, "--source", "payload", "--gains", "slung_1kg_3m", "--duration", "20")
    comp.wait_line("source payload")
    ack = command(c, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == 0
    set_mode(c, COPTER_LOITER)
    phi0 = math.radians(8.0)
    sim_param(c, "SIM_SWING_X", phi0)  # the swing a stop leaves behind, while the autopilot holds position
    swing_series(c, 0.5)
    set_mode(c, COPTER_GUIDED)  # the pilot hands over to the damper
    comp.wait_line("PND: engaged", 3)
    swing_series(c, 4.5)
    stub.stop()
    log = read_truth(truth)
    t, phi, x = log["t"], log["phi_x"], log["x"]
    i0 = int(np.nonzero(log["mode"] == "GUIDED")[0][0])
    period = load_model(GAINS_DIR.parent / "model" / "slung_1kg_3m.yaml").period
    peak = np.abs(phi).max()  # the swing the stop left behind
    t10 = settling_time(t[i0:], phi[i0:], 0.1 * peak)
    travel = np.abs(x[i0:] - x[i0]).max()
    print(f"payload mode, ~8 deg under 3 m: below 10% of the {math.degrees(peak):.1f} deg peak {t10:.2f} s after "
          f"GUIDED (one period {period:.2f} s), vehicle moved {travel:.2f} m")
    assert math.degrees(peak) == pytest.approx(8.0, abs=0.2)
    assert t10 <= 3.7
    assert travel <= 0.65

"""Vehicle state machine (pure logic, in-process: no sockets, times are simulated seconds)."""

import numpy as np
import pytest

from pymavlink.dialects.v20 import ardupilotmega as mav
from sitl.parameters import build_params
from sitl.vehicle import ACCEL_ONLY_MASK, HOLD_TARGET_MASK, accel_only, make_vehicle


def sp(afx, mask=ACCEL_ONLY_MASK, frame=mav.MAV_FRAME_LOCAL_NED):
    return mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, 0, 0, 0, 0, 0, 0, afx, 0.0, 0, 0, 0)


def test_accel_only_masks():
    assert accel_only(3135) and accel_only(3135 | 0x100)      # az ignored too is fine
    assert not accel_only(0x0DC7) and not accel_only(3135 & ~0x1)   # velocity / position used
    assert not accel_only(3135 | 0x40) and not accel_only(3135 | 0x200)   # ax ignored / force


def test_ardupilot_guided_timeout_and_bad_input():
    v = make_vehicle("ardupilot", build_params("ardupilot", "rotorcraft"))
    assert v.set_mode("GUIDED", 0.0)[0] == mav.MAV_RESULT_ACCEPTED
    v.on_setpoint(sp(1.0), 0.0)                      # disarmed: ignored
    assert v.arm(True, 0.0)[0] == mav.MAV_RESULT_ACCEPTED
    assert v.update(0.1, [0, 0])[0].source == "hold"
    v.on_setpoint(sp(1.0), 0.2)
    tgt, _ = v.update(0.3, [0, 0])
    assert tgt.source == "setpoint" and tgt.accel[0] == 1.0
    assert v.update(3.2, [0, 0])[0].source == "setpoint"
    tgt, _ = v.update(3.21, [2.0, 1.0])                # GUID_TIMEOUT = 3 s after 0.2
    assert tgt.source == "hold" and tgt.type_mask == HOLD_TARGET_MASK and np.allclose(tgt.hold_pos, [2, 1])
    assert v.mode == "GUIDED" and v.armed
    v.on_setpoint(sp(1.0), 4.0)
    v.on_setpoint(sp(1.0, frame=mav.MAV_FRAME_GLOBAL_INT), 4.1)   # unsupported frame: stop
    assert v.update(4.2, [0, 0])[0].source == "hold"
    v.on_setpoint(sp(float("nan")), 4.3)
    assert v.update(4.4, [0, 0])[0].source == "hold"


def test_px4_offboard_stream_rules():
    v = make_vehicle("px4", build_params("px4", "rotorcraft"))
    assert v.custom_mode() == 3 << 16
    assert v.set_mode("OFFBOARD", 0.0)[0] == mav.MAV_RESULT_DENIED
    for k in range(5):                               # 1 Hz: too slow
        v.on_setpoint(sp(0.5), float(k))
    assert v.set_mode("OFFBOARD", 4.1)[0] == mav.MAV_RESULT_DENIED
    for k in range(11):                              # 10 Hz for 1 s
        v.on_setpoint(sp(0.5), 10.0 + 0.1 * k)
    assert v.set_mode("OFFBOARD", 11.05)[0] == mav.MAV_RESULT_ACCEPTED
    assert v.arm(True, 11.1)[0] == mav.MAV_RESULT_ACCEPTED
    assert v.update(11.2, [0, 0])[0].source == "setpoint"
    tgt, events = v.update(12.2, [0, 0])             # COM_OF_LOSS_T = 1 s after 11.0
    assert v.mode == "AUTO_LOITER" and tgt.source == "hold" and "offboard lost" in events[0]
    assert v.custom_mode() == (4 << 16) | (3 << 24)


@pytest.mark.parametrize("ap,mode", [("ardupilot", "LAND"), ("px4", "AUTO_LAND")])
def test_arming_refused_in_landing_modes(ap, mode):
    v = make_vehicle(ap, build_params(ap, "rotorcraft"))
    v.set_mode(mode, 0.0)
    result, text = v.arm(True, 0.0)
    assert result in (mav.MAV_RESULT_FAILED, mav.MAV_RESULT_DENIED) and "not armable" in text and not v.armed

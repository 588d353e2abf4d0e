"""Flight-controller behaviour the companion sees: modes, arming, setpoints.

Two personalities share one state machine:

ArduPilot Copter
    HEARTBEAT autopilot ARDUPILOTMEGA, type QUADROTOR, ``custom_mode`` = Copter
    mode number.  Acceleration setpoints act only armed in GUIDED; a setpoint
    with an unsupported type_mask or frame stops the vehicle (brake to hover,
    still GUIDED); setpoints outside GUIDED are ignored; when setpoints stop
    for GUID_TIMEOUT seconds the vehicle brakes to a hover and stays in GUIDED.
PX4
    HEARTBEAT autopilot PX4, ``custom_mode = main << 16 | sub << 24``.
    Setpoints are accepted in every mode (they feed the offboard-stream
    check) and act only armed in OFFBOARD; OFFBOARD is refused (DENIED) unless
    a stream faster than 2 Hz has run for about a second; losing the stream
    for COM_OF_LOSS_T seconds falls back to AUTO_LOITER (Hold).

"Hold" everywhere else means the inner loop's hold law of
:func:`sitl.plant.hold_command` around the point where the hold began.
Pure logic: no sockets; times are simulated seconds.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from companion.mavlink import params as _p  # noqa: F401  (sets MAVLINK20 before pymavlink)
from pymavlink.dialects.v20 import ardupilotmega as mav

__all__ = [
    "COPTER_MODES",
    "PX4_MODES",
    "ACCEL_ONLY_MASK",
    "accel_only",
    "Setpoint",
    "Vehicle",
    "ArduPilotVehicle",
    "PX4Vehicle",
    "make_vehicle",
]


#: ArduCopter mode numbers (``custom_mode``), the ones this stub flies.
COPTER_MODES = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5,
    "RTL": 6, "CIRCLE": 7, "LAND": 9, "POSHOLD": 16, "BRAKE": 17,
}
_COPTER_ARMABLE = {"STABILIZE", "ACRO", "ALT_HOLD", "GUIDED", "LOITER", "POSHOLD"}
_COPTER_SELECTABLE = set(COPTER_MODES) - {"AUTO"}  # AUTO needs a mission: refused
_COPTER_MANUAL = {"STABILIZE", "ACRO", "ALT_HOLD"}

#: PX4 (main_mode, sub_mode).
PX4_MODES = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "AUTO_TAKEOFF": (4, 2),
    "AUTO_LOITER": (4, 3), "AUTO_MISSION": (4, 4), "AUTO_RTL": (4, 5), "AUTO_LAND": (4, 6),
    "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
}
_PX4_ARMABLE = {"MANUAL", "ALTCTL", "POSCTL", "AUTO_LOITER", "ACRO", "OFFBOARD", "STABILIZED"}
_PX4_SELECTABLE = set(PX4_MODES) - {"AUTO_MISSION", "AUTO_TAKEOFF"}

#: type_mask 0x0C3F as the companion sends it: position, velocity, yaw and yaw rate
#: ignored, acceleration used.
ACCEL_ONLY_MASK = 3135
_POS_VEL_BITS = 0x3F
_ACCEL_XY_BITS = 0xC0
_FORCE_BIT = 0x200
_FRAMES_OK = {mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED, mav.MAV_FRAME_BODY_NED,
              mav.MAV_FRAME_BODY_OFFSET_NED}
#: POSITION_TARGET_LOCAL_NED type_mask for a position+velocity hold target.
HOLD_TARGET_MASK = 0x0DC0
OFFBOARD_MIN_RATE_GAP = 0.5   # s: "faster than 2 Hz"
OFFBOARD_MIN_STREAM = 0.95    # s: "for about a second"


def accel_only(type_mask: int) -> bool:
    """Position and velocity ignored, x/y acceleration used, not a force setpoint."""
    return (type_mask & _POS_VEL_BITS) == _POS_VEL_BITS and not (type_mask & _ACCEL_XY_BITS) \
        and not (type_mask & _FORCE_BIT)


@dataclasses.dataclass
class Setpoint:
    accel: np.ndarray           # (2,) m/s^2, NED (yaw is 0: body == local)
    time: float                 # simulated s of arrival
    type_mask: int
    frame: int


@dataclasses.dataclass
class Target:
    """What POSITION_TARGET_LOCAL_NED reports and what the plant is asked to do."""

    source: str                 # "setpoint" | "hold"
    accel: np.ndarray           # commanded acceleration (2,)
    hold_pos: np.ndarray | None  # (2,) when holding, None when following setpoints
    type_mask: int


class Vehicle:
    """Shared state machine; subclasses fill in the personality."""

    autopilot: int
    setpoint_mode: str
    default_mode: str
    modes: dict

    def __init__(self, params):
        self.params = params            # a companion.mavlink.params.ParamTable
        self.reset()

    # -- lifecycle ---------------------------------------------------------------
    def reset(self) -> None:
        """Power-on state (also after a reboot)."""
        self.mode = self.default_mode
        self.armed = False
        self.setpoint: Setpoint | None = None
        self.stream_start: float | None = None   # first setpoint of the current stream
        self.last_setpoint_time: float | None = None
        self.hold_pos: np.ndarray | None = None
        self.source = "hold"
        self.counters = {"setpoints": 0, "ignored": 0, "rejected": 0}

    # -- hooks ------------------------------------------------------------------------
    def setpoint_timeout(self) -> float:
        """Seconds after the last setpoint during which it still acts."""
        raise NotImplementedError

    # -- queries -----------------------------------------------------------------------
    @property
    def system_status(self) -> int:
        return mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY

    def setpoint_fresh(self, now: float) -> bool:
        return self.setpoint is not None and now - self.setpoint.time <= self.setpoint_timeout()

    # -- commands -----------------------------------------------------------------------
    def arm(self, arm: bool, now: float) -> tuple[int, str | None]:
        """MAV_CMD_COMPONENT_ARM_DISARM; returns (MAV_RESULT, statustext or None)."""
        if arm:
            if self.armed:
                return self.refuse_result, "Arm: already armed"
            if self.mode not in self.armable:
                return self.refuse_result, f"Arm: mode {self.mode} not armable"
            self.armed = True
            self._on_arming_change()
            return mav.MAV_RESULT_ACCEPTED, None
        if not self.armed:
            return self.refuse_result, "Disarm: already disarmed"
        self.armed = False
        self._on_arming_change()
        return mav.MAV_RESULT_ACCEPTED, None

    def _on_arming_change(self) -> None:
        # ArduPilot: a vehicle on the ground keeps no guided target across arming.
        if self.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA:
            self.setpoint = None

    def set_mode(self, name: str, now: float) -> tuple[int, str | None]:
        if name not in self.selectable:
            return self.refuse_result, f"Mode change to {name} refused"
        if name == self.mode:
            return mav.MAV_RESULT_ACCEPTED, None
        self._enter(name)
        return mav.MAV_RESULT_ACCEPTED, None

    def _enter(self, name: str) -> None:
        self.mode = name
        if name == self.setpoint_mode and self.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA:
            self.setpoint = None  # ArduPilot starts GUIDED at the stopping point

    def on_setpoint(self, msg, now: float) -> None:
        raise NotImplementedError

    # -- per physics step ---------------------------------------------------------------
    def update(self, now: float, pos) -> tuple[Target, list[str]]:
        """Decide the command for this step; returns the target and any events (text)."""
        events = self._failsafes(now)
        if self.armed and self.mode == self.setpoint_mode and self.setpoint_fresh(now):
            self.source = "setpoint"
            return Target("setpoint", self.setpoint.accel, None, ACCEL_ONLY_MASK), events
        if self.source != "hold" or self.hold_pos is None:
            self.hold_pos = np.array(pos, dtype=float)
        self.source = "hold"
        return Target("hold", np.zeros(2), self.hold_pos, HOLD_TARGET_MASK), events

    def _failsafes(self, now: float) -> list[str]:
        return []


class ArduPilotVehicle(Vehicle):
    autopilot = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    setpoint_mode = "GUIDED"
    default_mode = "STABILIZE"
    modes = COPTER_MODES
    armable = _COPTER_ARMABLE
    selectable = _COPTER_SELECTABLE
    refuse_result = mav.MAV_RESULT_FAILED   # ArduPilot answers failed arming / mode changes so

    def setpoint_timeout(self) -> float:
        return self.params["GUID_TIMEOUT"]

    def custom_mode(self) -> int:
        return COPTER_MODES[self.mode]

    def mode_from_custom(self, custom_mode: int, sub_mode: int = 0) -> str | None:
        for name, number in COPTER_MODES.items():
            if number == int(custom_mode):
                return name
        return None

    def base_mode(self) -> int:
        b = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.mode in _COPTER_MANUAL:
            b |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        else:
            b |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            b |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def on_setpoint(self, msg, now: float) -> None:
        if self.mode != "GUIDED" or not self.armed:
            self.counters["ignored"] += 1
            return
        if msg.coordinate_frame not in _FRAMES_OK or not accel_only(msg.type_mask):
            # As ArduPilot: an input it cannot follow stops the vehicle.
            self.counters["rejected"] += 1
            self.setpoint = None
            return
        self.counters["setpoints"] += 1
        self.setpoint = Setpoint(np.array([msg.afx, msg.afy], dtype=float), now, msg.type_mask,
                                 msg.coordinate_frame)
        if not np.all(np.isfinite(self.setpoint.accel)):
            self.counters["rejected"] += 1
            self.setpoint = None


class PX4Vehicle(Vehicle):
    autopilot = mav.MAV_AUTOPILOT_PX4
    setpoint_mode = "OFFBOARD"
    default_mode = "POSCTL"
    modes = PX4_MODES
    armable = _PX4_ARMABLE
    selectable = _PX4_SELECTABLE
    refuse_result = mav.MAV_RESULT_DENIED
    fallback_mode = "AUTO_LOITER"

    def setpoint_timeout(self) -> float:
        return self.params["COM_OF_LOSS_T"]

    def custom_mode(self) -> int:
        main, sub = PX4_MODES[self.mode]
        return (main << 16) | (sub << 24)

    def mode_from_custom(self, main_mode: int, sub_mode: int = 0) -> str | None:
        for name, (m, s) in PX4_MODES.items():
            if m == int(main_mode) and (s == int(sub_mode) or (m != 4 and int(sub_mode) == 0)):
                return name
        return None

    @staticmethod
    def split_custom(custom_mode: int) -> tuple[int, int]:
        return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF

    def base_mode(self) -> int:
        b = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.mode in ("MANUAL", "ACRO", "STABILIZED", "ALTCTL", "POSCTL"):
            b |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode != "MANUAL":
            b |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode in ("POSCTL", "OFFBOARD") or self.mode.startswith("AUTO"):
            b |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.mode == "OFFBOARD" or self.mode.startswith("AUTO"):
            b |= mav.MAV_MODE_FLAG_AUTO_ENABLED
        if self.armed:
            b |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return b

    def offboard_stream_ok(self, now: float) -> bool:
        return (self.last_setpoint_time is not None and self.stream_start is not None
                and now - self.last_setpoint_time <= OFFBOARD_MIN_RATE_GAP
                and self.last_setpoint_time - self.stream_start >= OFFBOARD_MIN_STREAM)

    def set_mode(self, name: str, now: float) -> tuple[int, str | None]:
        if name == "OFFBOARD" and self.mode != "OFFBOARD" and not self.offboard_stream_ok(now):
            return mav.MAV_RESULT_DENIED, "Offboard refused: no setpoint stream > 2 Hz for 1 s"
        return super().set_mode(name, now)

    def on_setpoint(self, msg, now: float) -> None:
        if msg.coordinate_frame not in _FRAMES_OK or not accel_only(msg.type_mask):
            self.counters["rejected"] += 1   # PX4 ignores setpoints it cannot follow
            return
        accel = np.array([msg.afx, msg.afy], dtype=float)
        if not np.all(np.isfinite(accel)):
            self.counters["rejected"] += 1
            return
        if self.last_setpoint_time is None or now - self.last_setpoint_time > OFFBOARD_MIN_RATE_GAP:
            self.stream_start = now
        self.last_setpoint_time = now
        self.counters["setpoints"] += 1
        self.setpoint = Setpoint(accel, now, msg.type_mask, msg.coordinate_frame)

    def _failsafes(self, now: float) -> list[str]:
        if self.mode == "OFFBOARD" and not self.setpoint_fresh(now):
            self.mode = self.fallback_mode
            return [f"Failsafe: offboard lost, switching to {self.fallback_mode} (Hold)"]
        return []


def make_vehicle(autopilot: str, params) -> Vehicle:
    if autopilot == "ardupilot":
        return ArduPilotVehicle(params)
    if autopilot == "px4":
        return PX4Vehicle(params)
    raise ValueError(f"unknown autopilot personality {autopilot!r} (ardupilot or px4)")

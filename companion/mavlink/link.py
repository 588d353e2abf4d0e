"""The companion's MAVLink link to its autopilot (pymavlink ``mavutil``).

One :class:`CompanionLink` owns the connection: it opens it the way
pymavlink spells endpoints (``/dev/ttyUSB0`` with a baud rate,
``udpin:0.0.0.0:14550``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``), identifies
itself as an onboard controller (MAV_TYPE_ONBOARD_CONTROLLER from
MAV_COMP_ID_ONBOARD_COMPUTER = 191), waits for the autopilot, requests the
telemetry it needs, hands out typed samples, and sends setpoints,
STATUSTEXT and whatever the parameter server answers.  Every packet it
receives or sends can go to a :class:`TlogWriter`.

Trust: telemetry, heartbeats, acknowledgements and parameter values are
accepted only from the target system's autopilot component (and, in
payload mode, from the payload's system id); everything else is dropped
and counted.  Parameter-protocol requests addressed to the companion
(``PARAM_REQUEST_LIST``/``_READ``/``PARAM_SET``) are accepted from any
system, because that is how a ground station routed through the autopilot
reaches it.

A TCP link that closes is reopened (:meth:`CompanionLink.service`), without
blocking the caller for more than one connection attempt.
"""

from __future__ import annotations

import dataclasses
import math
import os
import struct
import time
from collections import deque
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

__all__ = [
    "LinkError",
    "COMPANION_COMPONENT",
    "TYPE_MASK_ACCEL_ONLY",
    "Heartbeat",
    "Attitude",
    "LocalPosition",
    "GlobalPosition",
    "Incoming",
    "TlogWriter",
    "CompanionLink",
    "mode_name",
]

COMPANION_COMPONENT = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
#: SET_POSITION_TARGET_LOCAL_NED: ignore position, velocity, yaw and yaw rate; use acceleration.
TYPE_MASK_ACCEL_ONLY = 3135  # 0x0C3F
_PARAM_REQUESTS = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET")
_NOT_AUTOPILOTS = (mavlink2.MAV_TYPE_GCS, mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_TYPE_GIMBAL,
                   mavlink2.MAV_TYPE_ADSB, mavlink2.MAV_TYPE_CAMERA)


class LinkError(RuntimeError):
    """The link cannot be opened, or the autopilot does not answer."""


# -- typed samples -------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Heartbeat:
    """An autopilot (or payload) HEARTBEAT. ``t_local`` [s] is the companion's monotonic clock."""

    t_local: float
    system: int
    component: int
    autopilot: int
    vehicle_type: int
    base_mode: int
    custom_mode: int
    system_status: int
    mode: str

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def is_px4(self) -> bool:
        return self.autopilot == mavlink2.MAV_AUTOPILOT_PX4


@dataclasses.dataclass(frozen=True)
class Attitude:
    """ATTITUDE: angles [rad], body rates [rad/s]; ``t_boot`` [s] on the autopilot clock."""

    t_local: float
    t_boot: float
    roll: float
    pitch: float
    yaw: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float


@dataclasses.dataclass(frozen=True)
class LocalPosition:
    """LOCAL_POSITION_NED: position [m] and velocity [m/s] in NED."""

    t_local: float
    t_boot: float
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float


@dataclasses.dataclass(frozen=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT in SI: lat/lon [deg], alt and relative_alt [m], velocity NED [m/s]."""

    t_local: float
    t_boot: float
    system: int
    lat: float
    lon: float
    alt: float
    relative_alt: float
    vx: float
    vy: float
    vz: float


@dataclasses.dataclass(frozen=True)
class Incoming:
    """Any other accepted message (parameter requests, PARAM_VALUE, COMMAND_ACK, STATUSTEXT...)."""

    t_local: float
    msg: object

    @property
    def type(self) -> str:
        return self.msg.get_type()


def mode_name(msg) -> str:
    """Flight mode name of a HEARTBEAT (ArduPilot or PX4 naming, e.g. GUIDED, OFFBOARD)."""
    try:
        return mavutil.mode_string_v10(msg)
    except Exception:  # unknown vehicle types: pymavlink raises several kinds
        return f"Mode({msg.custom_mode})"


# -- telemetry log ------------------------------------------------------------------------

class TlogWriter:
    """A ``.tlog``: per packet an 8-byte big-endian microsecond Unix timestamp, then the raw packet.

    This is what MAVProxy writes and what pymavlink's ``mavlogdump.py`` reads.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")
        self.packets = 0

    def write(self, buf: bytes, t_unix: float | None = None) -> None:
        if self._f is None or not buf:
            return
        t = time.time() if t_unix is None else t_unix
        self._f.write(struct.pack(">Q", int(t * 1e6)) + bytes(buf))
        self.packets += 1

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


# -- the link -------------------------------------------------------------------------------

class CompanionLink:
    """The companion's connection to its autopilot.

    Parameters
    ----------
    conn : str
        pymavlink endpoint (see the module docstring).
    baud : int
        Serial baud rate (ignored for network links).
    source_system : int, optional
        Our system id; default: the autopilot's, once its heartbeat is seen
        (a companion is a component of the vehicle's system).
    target_system : int, optional
        The autopilot's system id; default: the first autopilot heard.
    payload_system : int, optional
        Accept GLOBAL_POSITION_INT and HEARTBEAT from this system too.
    tlog : TlogWriter, optional
        Receives every packet received (accepted or not) and sent.
    """

    def __init__(self, conn: str, *, baud: int = 921600, source_system: int | None = None,
                 target_system: int | None = None, payload_system: int | None = None,
                 tlog: TlogWriter | None = None):
        self.conn_str = conn
        self.baud = int(baud)
        self._fixed_source = source_system
        self.source_system = source_system or 1
        self.target_system = target_system
        self.target_component: int | None = None
        self.payload_system = payload_system
        self.tlog = tlog
        self.counts = {"received": 0, "sent": 0, "untrusted": 0, "bad_data": 0, "reconnects": 0}
        self.lost_reason: str | None = None
        self._pending: deque = deque()
        self._arrivals: dict[str, deque] = {}
        self._t0 = time.monotonic()
        self._next_reconnect = 0.0
        self.mav = None
        #: Called with every received packet (before the trust filter): ground-station routing.
        self.on_raw = None
        self.open()

    # -- connection ---------------------------------------------------------------------
    def open(self) -> None:
        """Open (or reopen) the connection; raises :class:`LinkError` with the endpoint named."""
        try:
            self.mav = mavutil.mavlink_connection(
                self.conn_str, baud=self.baud, source_system=self.source_system,
                source_component=COMPANION_COMPONENT, dialect="ardupilotmega", autoreconnect=False,
                retries=0)
        except Exception as exc:  # OSError, serial errors, ValueError for a bad spelling
            raise LinkError(f"cannot open MAVLink connection '{self.conn_str}': {exc}") from None
        if isinstance(self.mav, mavutil.mavtcp):
            # pymavlink prints and retries on its own; we notice and reopen instead.
            self.mav.handle_eof = lambda: self._mark_lost("TCP connection closed by the autopilot")
            self.mav.handle_disconnect = lambda: self._mark_lost("TCP connection reset")
        self.mav.mav.robust_parsing = True
        self.lost_reason = None

    def _mark_lost(self, reason: str) -> None:
        self.lost_reason = reason

    def close(self) -> None:
        if self.mav is not None:
            try:
                self.mav.close()
            except Exception:
                pass
            self.mav = None

    def service(self, now: float | None = None) -> None:
        """Reopen a lost stream connection (at most one attempt every 0.5 s)."""
        now = time.monotonic() if now is None else now
        if self.lost_reason is None or now < self._next_reconnect:
            return
        self._next_reconnect = now + 0.5
        self.close()
        try:
            self.open()
            self.counts["reconnects"] += 1
        except LinkError:
            self.lost_reason = self.lost_reason or "reconnect failed"

    # -- receiving ---------------------------------------------------------------------------
    def _read_one(self):
        if self.mav is None:
            return None
        try:
            return self.mav.recv_msg()
        except (OSError, struct.error) as exc:
            self._mark_lost(f"link error: {exc}")
            return None

    def _trusted(self, msg) -> bool:
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        kind = msg.get_type()
        if kind in _PARAM_REQUESTS:
            return True
        if self.payload_system is not None and src == self.payload_system:
            return kind in ("HEARTBEAT", "GLOBAL_POSITION_INT")
        if self.target_system is None:
            return kind == "HEARTBEAT"
        if src != self.target_system:
            return False
        return self.target_component is None or comp == self.target_component

    def _is_autopilot_heartbeat(self, msg) -> bool:
        return (msg.get_type() == "HEARTBEAT" and msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID
                and msg.type not in _NOT_AUTOPILOTS)

    def _convert(self, msg, now: float):
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            return Heartbeat(now, msg.get_srcSystem(), msg.get_srcComponent(), msg.autopilot, msg.type,
                             msg.base_mode, msg.custom_mode, msg.system_status, mode_name(msg))
        if kind == "ATTITUDE":
            return Attitude(now, msg.time_boot_ms * 1e-3, msg.roll, msg.pitch, msg.yaw,
                            msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        if kind == "LOCAL_POSITION_NED":
            return LocalPosition(now, msg.time_boot_ms * 1e-3, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if kind == "GLOBAL_POSITION_INT":
            return GlobalPosition(now, msg.time_boot_ms * 1e-3, msg.get_srcSystem(), msg.lat * 1e-7,
                                  msg.lon * 1e-7, msg.alt * 1e-3, msg.relative_alt * 1e-3,
                                  msg.vx * 1e-2, msg.vy * 1e-2, msg.vz * 1e-2)
        return Incoming(now, msg)

    def _accept(self, msg, now: float):
        """Filter, log and convert one received message; None when dropped."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.counts["bad_data"] += 1
            return None
        self.counts["received"] += 1
        if self.tlog is not None:
            self.tlog.write(msg.get_msgbuf())
        if self.on_raw is not None:
            self.on_raw(msg)
        if self.target_system is None and self._is_autopilot_heartbeat(msg):
            self.target_system = msg.get_srcSystem()
        if (self.target_component is None and self._is_autopilot_heartbeat(msg)
                and msg.get_srcSystem() == self.target_system):
            self.target_component = msg.get_srcComponent()
            if self._fixed_source is None and self.source_system != self.target_system:
                self.source_system = self.target_system
                self.mav.mav.srcSystem = self.target_system
        if not self._trusted(msg):
            self.counts["untrusted"] += 1
            return None
        if kind == "HEARTBEAT" and msg.get_srcSystem() == self.target_system and not self._is_autopilot_heartbeat(msg):
            return None  # another component of the vehicle (a camera, another companion)
        key = kind if kind != "GLOBAL_POSITION_INT" or msg.get_srcSystem() == self.target_system \
            else "PAYLOAD_POSITION"
        arr = self._arrivals.setdefault(key, deque(maxlen=512))
        arr.append(now)
        return self._convert(msg, now)

    def poll(self, max_messages: int = 500) -> list:
        """Everything accepted since the last call (typed samples and :class:`Incoming`); non-blocking."""
        out = list(self._pending)
        self._pending.clear()
        for _ in range(max_messages):
            msg = self._read_one()
            if msg is None:
                break
            s = self._accept(msg, time.monotonic())
            if s is not None:
                out.append(s)
        return out

    def _wait_for(self, predicate, timeout: float):
        """Read until ``predicate(sample)`` is true or ``timeout`` [s]; other samples are kept for poll()."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self._read_one()
            if msg is None:
                if self.mav is not None:
                    try:
                        self.mav.select(min(0.02, max(0.0, deadline - time.monotonic())))
                    except Exception:
                        time.sleep(0.01)
                else:
                    time.sleep(0.01)
                continue
            s = self._accept(msg, time.monotonic())
            if s is None:
                continue
            if predicate(s):
                return s
            self._pending.append(s)
        return None

    def wait_heartbeat(self, timeout: float = 10.0) -> Heartbeat:
        """Block until the autopilot's heartbeat, sending ours every second.

        Raises
        ------
        LinkError
            Saying what was waited for, on which endpoint, for how long.
        """
        deadline = time.monotonic() + timeout
        while True:
            self.send_heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                break
            hb = self._wait_for(lambda s: isinstance(s, Heartbeat) and s.system == self.target_system
                                and s.component == self.target_component, min(1.0, left))
            if hb is not None:
                return hb
        who = f"system {self.target_system}" if self.target_system is not None else "any autopilot"
        raise LinkError(f"no autopilot heartbeat from {who} on '{self.conn_str}' within {timeout:g} s "
                        f"(check the connection string, baud rate, and that the autopilot sends MAVLink there)")

    # -- sending -------------------------------------------------------------------------------
    def send(self, msg) -> None:
        """Pack and send one pymavlink message from our system/component (logged to the tlog)."""
        if self.mav is None:
            return
        try:
            self.mav.mav.send(msg)
        except OSError as exc:
            self._mark_lost(f"send failed: {exc}")
            return
        self.counts["sent"] += 1
        if self.tlog is not None:
            self.tlog.write(msg.get_msgbuf())

    def write_raw(self, buf: bytes) -> None:
        """Forward an already packed packet (routing for a ground station)."""
        if self.mav is None:
            return
        try:
            self.mav.write(buf)
        except OSError as exc:
            self._mark_lost(f"send failed: {exc}")

    def uptime_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    def send_heartbeat(self) -> None:
        self.send(mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink2.MAV_STATE_ACTIVE, 3))

    def send_accel_setpoint(self, ax: float, ay: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED, acceleration only (type_mask 3135), MAV_FRAME_LOCAL_NED.

        Raises
        ------
        ValueError
            For a non-finite acceleration: it never goes on the wire.
        """
        if not (math.isfinite(ax) and math.isfinite(ay)):
            raise ValueError(f"refusing to send a non-finite acceleration ({ax}, {ay})")
        self.send(mavlink2.MAVLink_set_position_target_local_ned_message(
            self.uptime_ms(), self.target_system or 0, self.target_component or 0,
            mavlink2.MAV_FRAME_LOCAL_NED, TYPE_MASK_ACCEL_ONLY,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, float(ax), float(ay), 0.0, 0.0, 0.0))

    def send_statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_INFO) -> None:
        self.send(mavlink2.MAVLink_statustext_message(severity, text[:50].encode("ascii", errors="replace")))

    def command_long(self, command: int, params, target_system=None, target_component=None,
                     timeout: float = 0.5):
        """Send COMMAND_LONG and wait for its COMMAND_ACK; returns the result code or None."""
        p = list(params) + [0.0] * (7 - len(params))
        ts = self.target_system if target_system is None else target_system
        tc = self.target_component if target_component is None else target_component
        self.send(mavlink2.MAVLink_command_long_message(ts or 0, tc or 0, command, 0, *p))
        ack = self._wait_for(lambda s: isinstance(s, Incoming) and s.type == "COMMAND_ACK"
                             and s.msg.command == command, timeout)
        return None if ack is None else ack.msg.result

    def request_message_interval(self, msg_id: int, rate_hz: float, target_system=None,
                                 target_component=None) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL; True when the autopilot accepted it."""
        result = self.command_long(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, [msg_id, 1e6 / rate_hz],
                                   target_system, target_component)
        return result == mavlink2.MAV_RESULT_ACCEPTED

    def request_data_stream(self, stream_id: int, rate_hz: float) -> None:
        """The legacy REQUEST_DATA_STREAM (no acknowledgement exists for it)."""
        self.send(mavlink2.MAVLink_request_data_stream_message(
            self.target_system or 0, self.target_component or 0, stream_id, int(round(rate_hz)), 1))

    def read_param(self, name: str, timeout: float = 1.0, target_system=None, target_component=None):
        """PARAM_REQUEST_READ by name from the autopilot; the value, or None without an answer."""
        ts = self.target_system if target_system is None else target_system
        tc = self.target_component if target_component is None else target_component
        self.send(mavlink2.MAVLink_param_request_read_message(ts or 0, tc or 0, name.encode("ascii"), -1))

        def match(s):
            if not (isinstance(s, Incoming) and s.type == "PARAM_VALUE"):
                return False
            pid = s.msg.param_id
            pid = pid.decode("ascii", "replace") if isinstance(pid, bytes) else pid
            return pid.split("\x00", 1)[0] == name

        reply = self._wait_for(match, timeout)
        return None if reply is None else float(reply.msg.param_value)

    # -- rates -----------------------------------------------------------------------------------
    def measured_rate(self, key: str, window: float = 2.0, now: float | None = None) -> float:
        """Arrival rate [Hz] of ``key`` (message type, or PAYLOAD_POSITION) over the last ``window`` s."""
        now = time.monotonic() if now is None else now
        arr = self._arrivals.get(key)
        if not arr:
            return 0.0
        n = sum(1 for t in arr if now - t <= window)
        return n / window

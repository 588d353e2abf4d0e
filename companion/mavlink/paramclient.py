"""A ground-station side client of the MAVLink parameter protocol (pymavlink).

Used by ``pendulum-companion params upload/download`` to talk to the
companion's component (191) the way MAVProxy or QGroundControl do:
PARAM_REQUEST_LIST, PARAM_REQUEST_READ by name, PARAM_SET with a check of
the PARAM_VALUE echo, and the STATUSTEXT that explains a refusal.
"""

from __future__ import annotations

import os
import time

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from .link import COMPANION_COMPONENT, LinkError  # noqa: E402

__all__ = ["ParamClient", "same_real32"]

GCS_SYSTEM = 255
GCS_COMPONENT = mavlink2.MAV_COMP_ID_MISSIONPLANNER  # 190


def same_real32(a: float, b: float) -> bool:
    """True when ``a`` and ``b`` are the same value once stored as float32 (MAVLink's param_value)."""
    return bool(np.float32(a) == np.float32(b))


def _name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamClient:
    """Parameter protocol against one component.

    Parameters
    ----------
    conn : str
        pymavlink endpoint.
    target_system : int, optional
        Default: the system of the first heartbeat from ``target_component``.
    target_component : int
        Default 191, the companion.
    """

    def __init__(self, conn: str, *, target_system: int | None = None, target_component: int = COMPANION_COMPONENT,
                 baud: int = 921600):
        try:
            self.mav = mavutil.mavlink_connection(conn, baud=baud, source_system=GCS_SYSTEM,
                                                  source_component=GCS_COMPONENT, dialect="ardupilotmega")
        except Exception as exc:
            raise LinkError(f"cannot open MAVLink connection '{conn}': {exc}") from None
        self.conn = conn
        self.target_system = target_system
        self.target_component = target_component
        self.statustexts: list[str] = []

    def close(self) -> None:
        self.mav.close()

    def _heartbeat(self):
        self.mav.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def _recv(self, timeout: float):
        m = self.mav.recv_match(blocking=True, timeout=timeout)
        if m is None or m.get_type() == "BAD_DATA":
            return None
        if m.get_type() == "STATUSTEXT" and m.get_srcComponent() == self.target_component:
            self.statustexts.append(_name(m.text))
        return m

    def connect(self, timeout: float = 10.0) -> int:
        """Find the target component: its heartbeat, or its answer to a read of PND_ENABLE.

        We send a heartbeat first (a ``udpout`` peer of a ``udpin`` listener needs a packet to learn
        where to answer) and a broadcast read, so a live component answers without waiting for its
        1 Hz heartbeat.
        """
        deadline = time.monotonic() + timeout
        next_hb = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_hb:
                self._heartbeat()
                self.mav.mav.param_request_read_send(self.target_system or 0, self.target_component,
                                                     b"PND_ENABLE", -1)
                next_hb = time.monotonic() + 0.5
            m = self._recv(0.05)
            if (m is not None and m.get_type() in ("HEARTBEAT", "PARAM_VALUE")
                    and m.get_srcComponent() == self.target_component
                    and (self.target_system is None or m.get_srcSystem() == self.target_system)):
                self.target_system = m.get_srcSystem()
                return self.target_system
        raise LinkError(f"no heartbeat from component {self.target_component} on '{self.conn}' within {timeout:g} s")

    def _from_target(self, m) -> bool:
        return m.get_srcSystem() == self.target_system and m.get_srcComponent() == self.target_component

    def read(self, name: str, timeout: float = 1.0, tries: int = 3) -> float | None:
        """PARAM_REQUEST_READ by name; the value or None."""
        for _ in range(tries):
            self.mav.mav.param_request_read_send(self.target_system, self.target_component, name.encode(), -1)
            deadline = time.monotonic() + timeout / tries
            while time.monotonic() < deadline:
                m = self._recv(0.05)
                if m is not None and m.get_type() == "PARAM_VALUE" and self._from_target(m) \
                        and _name(m.param_id) == name:
                    return float(m.param_value)
        return None

    def set(self, name: str, value: float, timeout: float = 1.5, tries: int = 3):
        """PARAM_SET and its echo.

        Returns
        -------
        (bool, float or None, str)
            Accepted (echo equals ``value`` as float32), the echoed value (None
            when nothing came back), and the companion's STATUSTEXT if it said why.
        """
        self.statustexts.clear()
        echo = None
        for _ in range(tries):
            self.mav.mav.param_set_send(self.target_system, self.target_component, name.encode(), float(value),
                                        mavlink2.MAV_PARAM_TYPE_REAL32)
            deadline = time.monotonic() + timeout / tries
            while time.monotonic() < deadline:
                m = self._recv(0.05)
                if m is not None and m.get_type() == "PARAM_VALUE" and self._from_target(m) \
                        and _name(m.param_id) == name:
                    echo = float(m.param_value)
                    break
            if echo is not None:
                break
        if echo is not None and not same_real32(echo, value):
            end = time.monotonic() + 0.2  # the STATUSTEXT that says why follows the echo
            while time.monotonic() < end and not self.statustexts:
                self._recv(0.05)
        why = "; ".join(self.statustexts)
        return echo is not None and same_real32(echo, value), echo, why

    def fetch_all(self, timeout: float = 5.0) -> dict[str, float]:
        """PARAM_REQUEST_LIST, then by-index reads for whatever got lost; ``{name: value}`` in index order."""
        self.mav.mav.param_request_list_send(self.target_system, self.target_component)
        by_index: dict[int, tuple[str, float]] = {}
        count = None
        deadline = time.monotonic() + timeout
        quiet_since = time.monotonic()
        while time.monotonic() < deadline:
            m = self._recv(0.05)
            if m is not None and m.get_type() == "PARAM_VALUE" and self._from_target(m):
                count = m.param_count
                if m.param_index < 65535:
                    by_index[m.param_index] = (_name(m.param_id), float(m.param_value))
                quiet_since = time.monotonic()
            if count is not None and len(by_index) >= count:
                break
            if count is not None and time.monotonic() - quiet_since > 0.3:
                for i in range(count):
                    if i not in by_index:
                        self.mav.mav.param_request_read_send(self.target_system, self.target_component, b"", i)
                quiet_since = time.monotonic()
        if count is None:
            raise LinkError(f"component {self.target_component} of system {self.target_system} "
                            f"sent no parameters within {timeout:g} s")
        if len(by_index) < count:
            raise LinkError(f"got {len(by_index)} of {count} parameters within {timeout:g} s")
        return {name: value for _, (name, value) in sorted(by_index.items())}

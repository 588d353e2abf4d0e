"""What the stub says about itself: the MAVLink telemetry messages, built per step.

Pure message building (pymavlink message objects, no sockets): the server
packs them per link.  Noise is added here, at send time, never to the truth;
the noise-free variant feeds the ground-truth .tlog.
"""

from __future__ import annotations

import math

import numpy as np

from companion.conventions import body_rates_from_phi, phi_to_attitude, rod_direction_from_phi
from companion.mavlink import params as _params  # noqa: F401  (MAVLINK20 before pymavlink)
from pymavlink.dialects.v20 import ardupilotmega as mav

__all__ = ["Telemetry", "LOCATION_SCALING", "SYS_SENSORS"]

# ArduPilot's Location scaling: metres per 1e-7 degree of latitude.
LOCATION_SCALING = 0.011131884502145034
SYS_SENSORS = (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
               | mav.MAV_SYS_STATUS_SENSOR_3D_MAG | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
               | mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
               | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
               | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
               | mav.MAV_SYS_STATUS_AHRS)


class Telemetry:
    """Builds each message once per physics step (cached), from the truth.

    Parameters
    ----------
    plant : sitl.plant.Plant
    vehicle : sitl.vehicle.Vehicle
    params : ParamTable
        Noise and hover-height parameters are read live.
    home : (lat [deg], lon [deg], alt [m AMSL])
    slung : bool
        The carrier stays level and the payload hangs ``line_length`` below it.
    line_length : float
        [m], the model's length (payload line).
    rng : numpy.random.Generator
    unix0 : float
        Wall time [s since epoch] of simulated time 0.
    """

    def __init__(self, plant, vehicle, params, home, slung: bool, line_length: float, rng, unix0: float):
        self.plant, self.vehicle, self.params = plant, vehicle, params
        self.home, self.slung, self.line_length = home, slung, line_length
        self.rng, self.unix0 = rng, unix0
        self.now = 0.0
        self.boot_t = 0.0
        self.target = None
        self.bad_packets = 0
        self._cache: dict = {}

    def begin(self, now: float, boot_t: float, target, bad_packets: int) -> None:
        """A new physics step: what the messages describe from now on."""
        self.now, self.boot_t, self.target, self.bad_packets = now, boot_t, target, bad_packets
        self._cache.clear()

    def time_boot_ms(self) -> int:
        # Floor, like millis(); the epsilon keeps float error on the 2.5 ms grid from
        # flipping a stamp by 1 ms.
        return int(max(0.0, self.now - self.boot_t) * 1000.0 + 1e-6) & 0xFFFFFFFF

    def build(self, name: str, noisy: bool = True, nan: bool = False):
        """The message ``name`` (a stream name or ``PAYLOAD_POSITION``) for this step."""
        key = (name, noisy, nan)
        msg = self._cache.get(key)
        if msg is None:
            msg = getattr(self, "_msg_" + name.lower())(noisy, nan)
            self._cache[key] = msg
        return msg

    def _noise(self, std: float, n: int = 1):
        return self.rng.normal(0.0, std, n) if std > 0 else np.zeros(n)

    def _msg_heartbeat(self, noisy, nan):
        v = self.vehicle
        return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, v.autopilot, v.base_mode(), v.custom_mode(),
                                             v.system_status, 3)

    def _msg_sys_status(self, noisy, nan):
        # The GEOFENCE health bit says "not breached" (ArduPilot sets it with no fence);
        # errors_comm counts the malformed packets the stub dropped.
        return mav.MAVLink_sys_status_message(SYS_SENSORS, SYS_SENSORS, SYS_SENSORS | mav.MAV_SYS_STATUS_GEOFENCE,
                                              100, 12600, 1000, 100, 0, min(self.bad_packets, 65535), 0, 0, 0, 0)

    def _msg_attitude(self, noisy, nan):
        p = self.params
        if self.slung:
            roll = pitch = p_ = q = r = 0.0      # the carrier stays level
        else:
            s = self.plant.state
            roll, pitch = (float(a) for a in phi_to_attitude(s[1], s[5]))
            p_, q, r = (float(a) for a in body_rates_from_phi(s[1], s[5], s[3], s[7]))
        if noisy:
            na, nr = self._noise(p["SIM_NOISE_ANG"], 2), self._noise(p["SIM_NOISE_RATE"], 3)
            roll, pitch = roll + na[0], pitch + na[1]
            p_, q, r = p_ + nr[0], q + nr[1], r + nr[2]
        if nan:
            roll = pitch = p_ = q = float("nan")
        return mav.MAVLink_attitude_message(self.time_boot_ms(), roll, pitch, 0.0, p_, q, r)

    def _position(self, noisy):
        pos = self.plant.pos.copy()
        if noisy:
            pos += self._noise(self.params["SIM_NOISE_POS"], 2)
        return pos

    def _msg_local_position_ned(self, noisy, nan):
        pos, vel = self._position(noisy), self.plant.vel
        return mav.MAVLink_local_position_ned_message(self.time_boot_ms(), pos[0], pos[1],
                                                      -self.params["SIM_HOVER_ALT"], vel[0], vel[1], 0.0)

    def latlon(self, north: float, east: float) -> tuple[int, int]:
        """Home plus a NED offset [m] as 1e-7 degrees (flat earth, ArduPilot's scaling)."""
        lat0, lon0, _ = self.home
        lat = lat0 * 1e7 + north / LOCATION_SCALING
        lon = lon0 * 1e7 + east / (LOCATION_SCALING * math.cos(math.radians(lat0)))
        return int(round(lat)), int(round(lon))

    def _msg_global_position_int(self, noisy, nan):
        pos, vel = self._position(noisy), self.plant.vel
        lat, lon = self.latlon(pos[0], pos[1])
        h = self.params["SIM_HOVER_ALT"]
        return mav.MAVLink_global_position_int_message(
            self.time_boot_ms(), lat, lon, int(round((self.home[2] + h) * 1000)), int(round(h * 1000)),
            int(round(vel[0] * 100)), int(round(vel[1] * 100)), 0, 0)

    def _msg_system_time(self, noisy, nan):
        return mav.MAVLink_system_time_message(int((self.unix0 + self.now) * 1e6), self.time_boot_ms())

    def _msg_position_target_local_ned(self, noisy, nan):
        tg = self.target
        z = -self.params["SIM_HOVER_ALT"]
        if tg is None or tg.source == "hold":
            hp = tg.hold_pos if tg is not None else self.plant.pos
            return mav.MAVLink_position_target_local_ned_message(
                self.time_boot_ms(), mav.MAV_FRAME_LOCAL_NED, tg.type_mask if tg else 0x0DC0,
                hp[0], hp[1], z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        return mav.MAVLink_position_target_local_ned_message(
            self.time_boot_ms(), mav.MAV_FRAME_LOCAL_NED, tg.type_mask, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            float(tg.accel[0]), float(tg.accel[1]), 0.0, 0.0, 0.0)

    def payload_ned(self) -> tuple[np.ndarray, np.ndarray]:
        """Payload position and velocity in local NED [m, m/s] (slung variant)."""
        s, L = self.plant.state, self.line_length
        px, py, wx, wy = s[1], s[5], s[3], s[7]
        e = rod_direction_from_phi(px, py)
        # d e / dt from the rod direction's partial derivatives (geometry only).
        de_dx = np.array([math.cos(py) * math.cos(px), 0.0, -math.cos(py) * math.sin(px)])
        de_dy = np.array([-math.sin(py) * math.sin(px), math.cos(py), -math.sin(py) * math.cos(px)])
        pos = np.array([s[0], s[4], -self.params["SIM_HOVER_ALT"]]) + L * e
        vel = np.array([s[2], s[6], 0.0]) + L * (de_dx * wx + de_dy * wy)
        return pos, vel

    def _msg_payload_position(self, noisy, nan):
        pos, vel = self.payload_ned()
        if noisy:
            pos[:2] += self._noise(self.params["SIM_NOISE_POS"], 2)
        lat, lon = self.latlon(pos[0], pos[1])
        return mav.MAVLink_global_position_int_message(
            self.time_boot_ms(), lat, lon, int(round((self.home[2] - pos[2]) * 1000)), int(round(-pos[2] * 1000)),
            int(round(vel[0] * 100)), int(round(vel[1] * 100)), int(round(vel[2] * 100)), 0)

"""The stub's parameter table: SIM_* knobs plus the autopilot parameters it honours.

Every entry is documented in ``docs/sitl.md``.  Live changes are dispatched
to one ``on_set(name, value)`` callback (the server), so effects such as a
swing kick happen at the moment the PARAM_SET is accepted.
"""

from __future__ import annotations

import math

from companion.mavlink.params import INT32, REAL32, ParamSpec, ParamTable

__all__ = ["build_params"]

_INF = math.inf


def _common(hold_kp: float, hold_kd: float):
    R, I = REAL32, INT32
    return [
        # name, default, type, min, max, units, description
        ("SIM_SWING_X", 0.0, R, -1.4, 1.4, "rad", "kick phi_x (north swing) to this angle, zero rate"),
        ("SIM_SWING_Y", 0.0, R, -1.4, 1.4, "rad", "kick phi_y (east swing) to this angle, zero rate"),
        ("SIM_DIST_X", 0.0, R, -20.0, 20.0, "m/s^2", "constant disturbance acceleration, north"),
        ("SIM_DIST_Y", 0.0, R, -20.0, 20.0, "m/s^2", "constant disturbance acceleration, east"),
        ("SIM_GUST_AMP", 0.0, R, 0.0, 20.0, "m/s^2", "sinusoidal gust amplitude"),
        ("SIM_GUST_PERIOD", 5.0, R, 0.1, 600.0, "s", "gust period"),
        ("SIM_GUST_DIR", 0.0, R, -2 * math.pi, 2 * math.pi, "rad", "gust direction from north toward east"),
        ("SIM_NOISE_ANG", 0.0, R, 0.0, 0.5, "rad", "attitude noise (std) on roll/pitch"),
        ("SIM_NOISE_RATE", 0.0, R, 0.0, 5.0, "rad/s", "body-rate noise (std)"),
        ("SIM_NOISE_POS", 0.0, R, 0.0, 50.0, "m", "position noise (std), LOCAL_POSITION_NED and GLOBAL_POSITION_INT"),
        ("SIM_LATENCY", 0.0, R, 0.0, 10.0, "s", "added latency on every outgoing message"),
        ("SIM_JITTER", 0.0, R, 0.0, 5.0, "s", "extra random delay, uniform in [0, SIM_JITTER], order kept"),
        ("SIM_LOSS_PCT", 0.0, R, 0.0, 100.0, "%", "outgoing message loss probability"),
        ("SIM_DROP_T", 0.0, R, 0.0, 3600.0, "s", "setting it starts a drop-out this many s from now"),
        ("SIM_DROP_LEN", 0.0, R, 0.0, 3600.0, "s", "drop-out length (nothing is sent)"),
        ("SIM_NAN", 0, I, 0, 1, "", "1: the next ATTITUDE on every link carries NaN (then 0)"),
        ("SIM_GARBAGE", 0, I, 0, 65535, "bytes", "N: send N random bytes on every link (then 0)"),
        ("SIM_LINK_CLOSE", 0.0, R, 0.0, 600.0, "s", "close every link for this long, then reopen (then 0)"),
        ("SIM_REBOOT", 0, I, 0, 1, "", "1: reboot (1 s silence, time, sequence, mode and arming reset)"),
        ("SIM_LAG", 0.0, R, 0.0, 5.0, "s", "inner-loop first-order lag time constant (0 off)"),
        ("SIM_JERK_MAX", 0.0, R, 0.0, 1000.0, "m/s^3", "inner-loop jerk limit (0 off)"),
        ("SIM_HOLD_KP", hold_kp, R, 0.0, 100.0, "1/s^2", "hold/brake position gain"),
        ("SIM_HOLD_KD", hold_kd, R, 0.0, 100.0, "1/s", "hold/brake velocity gain"),
        ("SIM_HOVER_ALT", 10.0, R, 0.0, 10000.0, "m", "hover height of the suspension point above home"),
    ]


def _ardupilot():
    return [
        ("ANGLE_MAX", 3000.0, REAL32, 1000.0, 8000.0, "cdeg", "lean limit: |a| <= g tan(ANGLE_MAX)"),
        ("GUID_TIMEOUT", 3.0, REAL32, 0.1, 5.0, "s", "guided setpoint timeout, then brake to hover"),
        ("GUID_OPTIONS", 0, INT32, 0, 2**16 - 1, "", "bitmask, stored and reported only"),
    ]


def _px4():
    return [
        ("MPC_TILTMAX_AIR", 45.0, REAL32, 20.0, 89.0, "deg", "lean limit: |a| <= g tan(MPC_TILTMAX_AIR)"),
        ("COM_OF_LOSS_T", 1.0, REAL32, 0.0, 60.0, "s", "offboard loss timeout, then AUTO_LOITER"),
    ]


def build_params(autopilot: str, vehicle: str, on_set=None, persist_path=None) -> ParamTable:
    """The table for a personality (``ardupilot``/``px4``) and vehicle (``rotorcraft``/``slung``).

    The rotorcraft's hold commands nothing (kp = kd = 0: the paper's open-loop
    hover, so a swing decays as in Figure 4); the slung payload's carrier has
    no aerodynamic drag and so holds actively (kp 1, kd 2).
    """
    hold = (0.0, 0.0) if vehicle == "rotorcraft" else (1.0, 2.0)
    rows = _common(*hold) + (_ardupilot() if autopilot == "ardupilot" else _px4())
    specs = [ParamSpec(name, default, type=t, minimum=lo, maximum=hi, units=u, description=d, on_set=on_set)
             for name, default, t, lo, hi, u, d in rows]
    return ParamTable(specs, persist_path=persist_path)

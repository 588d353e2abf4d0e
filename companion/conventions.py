"""Sign and axis conventions between the pendulum state and MAVLink telemetry.

Written down once in ``docs/conventions.md``; this module is its executable
form and is what both the SITL stub and the companion use.

* Frame: MAVLink local NED (x north, y east, z down), SI units, radians.
* ``phi_x`` is the swing in the north axis, positive when the pendulum mass
  is north of the suspension point; ``phi_y`` likewise toward east.
* The paper's angles are ``theta_x = -phi_y`` and ``theta_y = phi_x``;
  its rotation ``T = R_y(theta_y) R_x(theta_x)`` is exactly the aerospace
  ZYX attitude with yaw 0, so for a vehicle whose body *is* the pendulum and
  that faces north: ``roll = theta_x = -phi_y`` and ``pitch = theta_y = phi_x``.
* For any yaw the rod direction (suspension point to mass, unit vector in
  NED) is the body z axis, the third column of the ZYX rotation matrix, and
  ``phi_x = atan2(e_n, e_d)``, ``phi_y = asin(e_e)``.

All functions are pure and accept scalars or numpy arrays.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "phi_to_attitude",
    "attitude_to_phi",
    "body_rates_from_phi",
    "rod_direction_from_attitude",
    "phi_from_rod_direction",
    "phi_rates_from_attitude",
    "rod_direction_from_phi",
]


def phi_to_attitude(phi_x, phi_y):
    """Roll and pitch [rad] of a north-facing pendulum body with swing ``phi_x, phi_y``."""
    return -np.asarray(phi_y, dtype=float), np.asarray(phi_x, dtype=float)


def attitude_to_phi(roll, pitch, yaw=0.0):
    """Swing angles ``(phi_x, phi_y)`` [rad] from an attitude, any yaw."""
    return phi_from_rod_direction(rod_direction_from_attitude(roll, pitch, yaw))


def body_rates_from_phi(phi_x, phi_y, phi_x_dot, phi_y_dot):
    """MAVLink ATTITUDE ``(rollspeed, pitchspeed, yawspeed)`` of a north-facing pendulum body.

    Body rates are not Euler rates: ``p = theta_x_dot``,
    ``q = cos(theta_x) theta_y_dot``, ``r = -sin(theta_x) theta_y_dot``.
    """
    tx = -np.asarray(phi_y, dtype=float)
    txd = -np.asarray(phi_y_dot, dtype=float)
    tyd = np.asarray(phi_x_dot, dtype=float)
    return txd, np.cos(tx) * tyd, -np.sin(tx) * tyd


def rod_direction_from_attitude(roll, pitch, yaw=0.0):
    """Unit vector along body z (down through the pendulum) in NED, shape (..., 3)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cyaw, syaw = np.cos(yaw), np.sin(yaw)
    return np.stack([
        cyaw * sp * cr + syaw * sr,
        syaw * sp * cr - cyaw * sr,
        cp * cr,
    ], axis=-1)


def rod_direction_from_phi(phi_x, phi_y):
    """Unit vector from suspension point to mass in NED for swing ``phi_x, phi_y``."""
    phi_x = np.asarray(phi_x, dtype=float)
    phi_y = np.asarray(phi_y, dtype=float)
    return np.stack([np.cos(phi_y) * np.sin(phi_x), np.sin(phi_y), np.cos(phi_y) * np.cos(phi_x)], axis=-1)


def phi_from_rod_direction(e):
    """``(phi_x, phi_y)`` from a rod direction in NED (need not be unit length).

    Used for the attitude source and for the slung-payload source, where ``e``
    is the payload position minus the vehicle position.
    """
    e = np.asarray(e, dtype=float)
    n = np.linalg.norm(e, axis=-1)
    en, ee, ed = e[..., 0] / n, e[..., 1] / n, e[..., 2] / n
    return np.arctan2(en, ed), np.arcsin(np.clip(ee, -1.0, 1.0))


def phi_rates_from_attitude(roll, pitch, yaw, rollspeed, pitchspeed, yawspeed):
    """``(phi_x_dot, phi_y_dot)`` [rad/s] from attitude and body rates (ATTITUDE message).

    The rod direction ``e`` moves as ``e_dot = omega_ned x e`` with
    ``omega_ned = R omega_body``; differentiating the angle formulas of
    :func:`phi_from_rod_direction` gives the rates.
    """
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cyaw, syaw = np.cos(yaw), np.sin(yaw)
    # ZYX rotation matrix body -> NED, row by row.
    R = np.array([
        [cyaw * cp, cyaw * sp * sr - syaw * cr, cyaw * sp * cr + syaw * sr],
        [syaw * cp, syaw * sp * sr + cyaw * cr, syaw * sp * cr - cyaw * sr],
        [-sp, cp * sr, cp * cr],
    ], dtype=float)
    w_body = np.array([rollspeed, pitchspeed, yawspeed], dtype=float)
    R = np.moveaxis(R, (0, 1), (-2, -1)) if R.ndim > 2 else R
    w = np.einsum("...ij,...j->...i", R, np.moveaxis(w_body, 0, -1) if w_body.ndim > 1 else w_body)
    e = R[..., :, 2]
    e_dot = np.cross(w, e)
    en, ee, ed = e[..., 0], e[..., 1], e[..., 2]
    phi_x_dot = (ed * e_dot[..., 0] - en * e_dot[..., 2]) / (en * en + ed * ed)
    phi_y_dot = e_dot[..., 1] / np.sqrt(np.maximum(1.0 - ee * ee, 1e-12))
    return phi_x_dot, phi_y_dot

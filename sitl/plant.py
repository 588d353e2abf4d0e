"""The simulated vehicle's physics: the one pendulum model plus an inner loop.

The pendulum itself is ``companion.model`` (``rk4_step_scalar``; no equations here).
This module adds what sits between a MAVLink acceleration setpoint and the
model's input ``u``:

* the lean-angle clamp ``|a| <= g tan(ANGLE_MAX)`` (on the horizontal vector),
* an optional jerk limit ``|da/dt| <= SIM_JERK_MAX`` (ArduPilot's PSC_JERK_XY),
* an optional first-order lag ``tau da/dt = a_cmd - a`` (``SIM_LAG``),

and the external disturbance acceleration (constant + sinusoidal gust) fed
to the model's ``disturbance`` input.  Sensor noise is applied on
measurement, never to the truth.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from companion.model import PendulumModel, rk4_step_scalar

__all__ = ["InnerLoopConfig", "InnerLoop", "Disturbance", "Plant", "hold_command"]


@dataclasses.dataclass
class InnerLoopConfig:
    """Inner-loop shaping, all off (0) = the paper's ideal acceleration input.

    ``lag`` [s], ``jerk_max`` [m/s^3], ``angle_max`` [rad] (lean limit; the
    clamp is ``g tan(angle_max)``).
    """

    lag: float = 0.0
    jerk_max: float = 0.0
    angle_max: float = math.radians(30.0)


class InnerLoop:
    """Turns a commanded horizontal acceleration into the achieved one, per step."""

    def __init__(self, config: InnerLoopConfig, gravity: float):
        self.config = config
        self.gravity = gravity
        self.accel = np.zeros(2)

    def accel_limit(self) -> float:
        return self.gravity * math.tan(self.config.angle_max)

    def clamp(self, a_cmd) -> np.ndarray:
        a = np.asarray(a_cmd, dtype=float)
        n = math.hypot(a[0], a[1])
        lim = self.accel_limit()
        return a * (lim / n) if n > lim else a

    def step(self, a_cmd, dt: float) -> np.ndarray:
        """Advance by ``dt`` toward ``a_cmd`` [m/s^2, (2,)]; return the achieved (2,)."""
        target = self.clamp(a_cmd)
        c = self.config
        if c.lag > 0.0:
            # Exact discretisation of the first-order lag over the step.
            target = self.accel + (1.0 - math.exp(-dt / c.lag)) * (target - self.accel)
        if c.jerk_max > 0.0:
            d = target - self.accel
            n = math.hypot(d[0], d[1])
            max_step = c.jerk_max * dt
            if n > max_step:
                target = self.accel + d * (max_step / n)
        self.accel = np.asarray(target, dtype=float)
        return self.accel

    def reset(self) -> None:
        self.accel = np.zeros(2)


@dataclasses.dataclass
class Disturbance:
    """External acceleration of the suspension point [m/s^2].

    ``constant`` (2,) plus a gust ``amp sin(2 pi t / period)`` along the
    horizontal direction ``direction`` [rad from north toward east].
    """

    constant: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    gust_amp: float = 0.0
    gust_period: float = 5.0
    gust_direction: float = 0.0

    def at(self, t: float) -> np.ndarray:
        """The disturbance at simulated time ``t`` [s] (2,); do not modify the array returned."""
        if not self.gust_amp:
            return self.constant  # every physics step: no copy when there is no gust
        d = np.array(self.constant, dtype=float)
        if self.gust_period > 0.0:
            g = self.gust_amp * math.sin(2.0 * math.pi * t / self.gust_period)
            d += g * np.array([math.cos(self.gust_direction), math.sin(self.gust_direction)])
        return d


def hold_command(pos, vel, hold_pos, kp: float, kd: float) -> np.ndarray:
    """The inner loop's position hold / brake: ``a = -kp (p - p_hold) - kd v`` (2,).

    With ``kp = kd = 0`` (the rotorcraft default) the hold commands nothing:
    the paper's hover-and-stare, where only the model's own drag acts.
    """
    if kp == 0.0 and kd == 0.0:
        return np.zeros(2)  # the rotorcraft default, every physics step: skip the arithmetic
    return -kp * (np.asarray(pos) - np.asarray(hold_pos)) - kd * np.asarray(vel)


class Plant:
    """Truth state of the two-axis pendulum and its suspension point.

    Parameters
    ----------
    model : PendulumModel
    dt : float
        Physics step [s] (1 / ``--rate-hz``).
    inner : InnerLoopConfig
    """

    def __init__(self, model: PendulumModel, dt: float, inner: InnerLoopConfig | None = None):
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"physics step must be a positive finite number of seconds, got {dt!r}")
        self.model = model
        self.coeffs = model.coefficients()
        self.dt = float(dt)
        self.inner = InnerLoop(inner or InnerLoopConfig(), model.gravity)
        self.disturbance = Disturbance()
        self.state = np.zeros(8)
        self.t = 0.0
        self.a_cmd = np.zeros(2)
        self.steps = 0

    # -- state access (NED, suspension point) -------------------------------------
    # Slices + copy, read every physics step: a fraction of fancy indexing's cost.
    @property
    def pos(self) -> np.ndarray:
        return self.state[0::4].copy()

    @property
    def vel(self) -> np.ndarray:
        return self.state[2::4].copy()

    @property
    def phi(self) -> np.ndarray:
        return self.state[1::4].copy()

    @property
    def phi_dot(self) -> np.ndarray:
        return self.state[3::4].copy()

    @property
    def accel_actual(self) -> np.ndarray:
        return self.inner.accel

    def kick(self, phi_x: float | None = None, phi_y: float | None = None) -> None:
        """Set a swing angle [rad] with zero rate (``SIM_SWING_X/Y``, ``--swing``)."""
        if phi_x is not None:
            self.state[1], self.state[3] = float(phi_x), 0.0
        if phi_y is not None:
            self.state[5], self.state[7] = float(phi_y), 0.0

    def step(self, a_cmd) -> np.ndarray:
        """Advance one physics step with the commanded acceleration (2,); return the state."""
        self.a_cmd = np.asarray(a_cmd, dtype=float)
        u = self.inner.step(self.a_cmd, self.dt)
        d = self.disturbance.at(self.t)
        self.state = np.array(rk4_step_scalar(self.state, u, self.dt, self.coeffs, d))
        self.steps += 1
        self.t = self.steps * self.dt  # no drift from repeated addition
        return self.state

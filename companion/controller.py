"""The swing damper's control law and its engage/disengage state machine.

Every control period the runtime hands :meth:`Controller.step` what it
knows about the vehicle (:class:`VehicleStatus`) and the estimator; the
controller answers with a :class:`Command`: whether to send a setpoint, the
acceleration in it, and a message for the ground station when something
changed.

* Engaged: ``u = -K x_hat`` per axis (python-control's sign), ``x_hat`` the
  estimate ``[pos - hover, phi, vel, phi_dot]`` of :mod:`companion.estimator`,
  the horizontal vector clamped to ``acc_max`` (direction kept), never a
  non-finite number.
* Engages only when enabled, armed, in the guided/offboard mode, with
  telemetry no older than ``timeout``, a ready finite estimate and a swing
  within ``ang_max``.  At engagement the hover point is captured.
* Disengages when any of those stops holding: one zero-acceleration
  setpoint, then silence, and a message saying why.  Re-engages when all
  hold again (after a swing trip, only once the swing is back under 90% of
  ``ang_max``, so it does not chatter on the edge).
* PX4 refuses OFFBOARD unless setpoints already stream; with
  ``prime_offboard`` the controller streams zero setpoints while enabled,
  with fresh telemetry and *outside* the offboard mode (PX4 ignores them
  there).  Inside the offboard mode a disengaged damper stays silent, so
  PX4's offboard-loss failsafe (COM_OF_LOSS_T) takes over.

Pure computation: no I/O.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

__all__ = ["ControllerSettings", "VehicleStatus", "Command", "Controller", "clamp_acceleration"]

#: Re-engagement after a swing trip waits for the swing to fall below this fraction of ang_max.
REENGAGE_FRACTION = 0.9


@dataclasses.dataclass(frozen=True)
class ControllerSettings:
    """What the controller flies with (the PND_* parameters).

    Attributes
    ----------
    K : ndarray, shape (2, 4)
        Gain rows x and y, ``u = -K x``.
    enabled : bool
        PND_ENABLE.
    acc_max : float
        PND_ACC_MAX [m/s^2], > 0: clamp on the horizontal acceleration norm.
    timeout : float
        PND_TIMEOUT [s], > 0: telemetry older than this disengages.
    ang_max : float
        PND_ANG_MAX [rad], > 0: a swing beyond this disengages.
    """

    K: np.ndarray
    enabled: bool = True
    acc_max: float = 3.0
    timeout: float = 0.5
    ang_max: float = 0.5

    def __post_init__(self):
        K = np.array(self.K, dtype=float)
        if K.shape == (4,):
            K = np.vstack([K, K])
        if K.shape != (2, 4) or not np.all(np.isfinite(K)):
            raise ValueError(f"K must be a finite (2, 4) array; got {K.tolist()}")
        K.setflags(write=False)
        object.__setattr__(self, "K", K)
        for f in ("acc_max", "timeout", "ang_max"):
            v = float(getattr(self, f))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{f} must be a finite positive number; got {getattr(self, f)!r}")
            object.__setattr__(self, f, v)
        object.__setattr__(self, "enabled", bool(self.enabled))


@dataclasses.dataclass(frozen=True)
class VehicleStatus:
    """What the runtime knows about the autopilot at this step.

    Attributes
    ----------
    armed : bool
    mode : str
        Mode name for messages, e.g. ``"GUIDED"``.
    mode_ok : bool
        True in the mode that takes acceleration setpoints (GUIDED / OFFBOARD).
    telemetry_age : float
        Age [s] of the oldest of the telemetry streams the estimate needs
        (inf when one never arrived).
    link_ok : bool
        False when the autopilot's heartbeat is lost or it rebooted.
    link_note : str
        Why the link is not ok (for the message).
    """

    armed: bool
    mode: str
    mode_ok: bool
    telemetry_age: float
    link_ok: bool = True
    link_note: str = "autopilot link lost"


class Command(NamedTuple):
    """The controller's answer for one step.

    Attributes
    ----------
    send : bool
        Send a setpoint now.
    accel : ndarray, shape (2,)
        North and east acceleration [m/s^2] of that setpoint (zeros when
        ``send`` is False).
    engaged : bool
        State after this step.
    message : str or None
        Text for a STATUSTEXT (engaged / disengaged and why), at most 50 characters.
    saturated : bool
        The law asked for more than ``acc_max``.
    """

    send: bool
    accel: np.ndarray
    engaged: bool
    message: str | None = None
    saturated: bool = False


def clamp_acceleration(u, acc_max: float) -> tuple[np.ndarray, bool]:
    """Clamp the horizontal vector ``u`` (2,) to norm ``acc_max``, keeping its direction.

    Non-finite entries give zeros (never a non-finite command).

    Returns
    -------
    (ndarray (2,), bool)
        The clamped vector and whether it was clamped.
    """
    u = np.asarray(u, dtype=float).reshape(2)
    if not np.all(np.isfinite(u)):
        return np.zeros(2), True
    n = math.hypot(u[0], u[1])
    if n > acc_max:
        return u * (acc_max / n), True
    return u, False


_ZERO = np.zeros(2)
_ZERO.setflags(write=False)


class Controller:
    """Engage state machine plus ``u = -K x_hat``.

    Parameters
    ----------
    settings : ControllerSettings
    prime_offboard : bool
        Stream zero setpoints outside the offboard mode (PX4).
    """

    def __init__(self, settings: ControllerSettings, prime_offboard: bool = False):
        self.settings = settings
        self.prime_offboard = bool(prime_offboard)
        self.engaged = False
        self.last_reason = "not engaged yet"
        self._swing_tripped = False

    def update_settings(self, settings: ControllerSettings) -> None:
        """Swap gains and limits; takes effect at the next step, whole."""
        self.settings = settings

    def blocking_reason(self, status: VehicleStatus, x_hat) -> str | None:
        """Why the damper may not act now (None when it may)."""
        s = self.settings
        if not s.enabled:
            return "disabled (PND_ENABLE=0)"
        if not status.link_ok:
            return status.link_note[:40]
        if not status.armed:
            return "disarmed"
        if not status.mode_ok:
            return f"mode {status.mode}"[:40]
        if not (status.telemetry_age <= s.timeout):
            age = "none" if not math.isfinite(status.telemetry_age) else f"{status.telemetry_age:.2f}s"
            return f"telemetry stale ({age}>{s.timeout:.2f}s)"
        if x_hat is None:
            return "no estimate yet"
        x_hat = np.asarray(x_hat, dtype=float)
        if not np.all(np.isfinite(x_hat)):
            return "estimate not finite"
        swing = float(np.max(np.abs(x_hat[:, 1])))
        limit = s.ang_max * (REENGAGE_FRACTION if (self._swing_tripped and not self.engaged) else 1.0)
        if swing > limit:
            return f"swing {swing:.2f}>{limit:.2f}rad"
        return None

    def step(self, status: VehicleStatus, estimator, t: float | None = None) -> Command:
        """One control period.

        Parameters
        ----------
        status : VehicleStatus
        estimator : companion.estimator.SwingEstimator
            Read with ``predict(t)``; told the command with ``set_input``;
            its hover point is captured at engagement.
        t : float, optional
            Time [s] on the estimator's clock to predict the state to.

        Returns
        -------
        Command
        """
        x_hat = estimator.predict(t) if estimator.ready else None
        reason = self.blocking_reason(status, x_hat)
        if reason is None and not self.engaged:
            estimator.capture_hover_point()
            x_hat = estimator.predict(t)
            self.engaged = True
            self._swing_tripped = False
            u, sat = self._law(x_hat)
            estimator.set_input(u)
            return Command(True, u, True, "PND: engaged", sat)
        if reason is None:
            u, sat = self._law(x_hat)
            estimator.set_input(u)
            return Command(True, u, True, None, sat)
        estimator.set_input(_ZERO)
        if self.engaged:
            self.engaged = False
            self.last_reason = reason
            self._swing_tripped = reason.startswith("swing")
            return Command(True, _ZERO, False, f"PND: off: {reason}"[:50])
        self.last_reason = reason
        if self.prime_offboard and self.settings.enabled and status.link_ok and not status.mode_ok \
                and status.telemetry_age <= self.settings.timeout:
            return Command(True, _ZERO, False)
        return Command(False, _ZERO, False)

    def _law(self, x_hat) -> tuple[np.ndarray, bool]:
        K = self.settings.K
        u = -np.einsum("ij,ij->i", K, np.asarray(x_hat, dtype=float))
        return clamp_acceleration(u, self.settings.acc_max)

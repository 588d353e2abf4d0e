"""The damper's control law and engage state machine, with the real estimator."""

import math

import numpy as np
import pytest

from companion.controller import (Controller, ControllerSettings, VehicleStatus,
                                  clamp_acceleration)
from companion.estimator import SwingEstimator
from companion.model import load_model, rk4_step

K_TABLE_IV = np.array([8.6115, -15.6418, 6.0683, 0.5931])
GOOD = VehicleStatus(armed=True, mode="GUIDED", mode_ok=True, telemetry_age=0.02)


@pytest.fixture(scope="module")
def model():
    return load_model()


def _estimator(model, phi=(0.05, 0.0), pos=(3.0, -2.0), t=1.0):
    est = SwingEstimator(model)
    est.update_attitude(t, phi[0], phi[1], 0.0, 0.0)
    est.update_position(t, pos[0], pos[1], 0.0, 0.0)
    return est


def _settings(**kw):
    return ControllerSettings(K=K_TABLE_IV, **kw)


def test_engages_when_all_conditions_hold_and_captures_hover_point(model):
    est = _estimator(model)
    ctl = Controller(_settings())
    cmd = ctl.step(GOOD, est, 1.0)
    assert cmd.send and cmd.engaged and cmd.message == "PND: engaged"
    np.testing.assert_allclose(est.hover_point, [3.0, -2.0])
    # u = -K x with x = [0, 0.05, 0, 0] on the x axis.
    np.testing.assert_allclose(cmd.accel, [-K_TABLE_IV[1] * 0.05, 0.0], atol=1e-9)


@pytest.mark.parametrize("status, settings, reason", [
    (GOOD, dict(enabled=False), "disabled"),
    (VehicleStatus(False, "GUIDED", True, 0.02), {}, "disarmed"),
    (VehicleStatus(True, "LOITER", False, 0.02), {}, "mode LOITER"),
    (VehicleStatus(True, "GUIDED", True, 0.8), dict(timeout=0.5), "telemetry stale"),
    (VehicleStatus(True, "GUIDED", True, math.inf), {}, "telemetry stale (none"),
    (VehicleStatus(True, "GUIDED", True, 0.02, link_ok=False), {}, "link lost"),
    (GOOD, dict(ang_max=0.04), "swing 0.05>0.04"),
])
def test_does_not_engage_unless_everything_holds(model, status, settings, reason):
    ctl = Controller(_settings(**settings))
    cmd = ctl.step(status, _estimator(model), 1.0)
    assert not cmd.send and not cmd.engaged and cmd.message is None
    assert reason in ctl.last_reason


def test_no_estimate_yet_blocks(model):
    ctl = Controller(_settings())
    est = SwingEstimator(model)
    est.update_attitude(1.0, 0.0, 0.0, 0.0, 0.0)  # no position yet
    assert not ctl.step(GOOD, est, 1.0).send
    assert ctl.last_reason == "no estimate yet"


@pytest.mark.parametrize("bad, reason", [
    (VehicleStatus(True, "LOITER", False, 0.02), "PND: off: mode LOITER"),
    (VehicleStatus(False, "GUIDED", True, 0.02), "PND: off: disarmed"),
    (VehicleStatus(True, "GUIDED", True, 0.7), "PND: off: telemetry stale (0.70s>0.50s)"),
])
def test_disengage_sends_one_zero_then_silence_then_reengages(model, bad, reason):
    est = _estimator(model)
    ctl = Controller(_settings(timeout=0.5))
    assert ctl.step(GOOD, est, 1.0).engaged
    off = ctl.step(bad, est, 1.0)
    assert off.send and not off.engaged and off.message == reason
    np.testing.assert_array_equal(off.accel, [0.0, 0.0])
    for _ in range(5):
        quiet = ctl.step(bad, est, 1.0)
        assert not quiet.send and quiet.message is None
    back = ctl.step(GOOD, est, 1.0)
    assert back.send and back.engaged and back.message == "PND: engaged"


def test_swing_trip_reengages_only_below_hysteresis(model):
    ctl = Controller(_settings(ang_max=0.1))
    est = _estimator(model, phi=(0.05, 0.0))
    assert ctl.step(GOOD, est, 1.0).engaged
    est.update_attitude(1.02, 0.0, 0.12, 0.0, 0.0)
    est.update_attitude(1.04, 0.0, 0.12, 0.0, 0.0)
    # The filter gates a jump at first; keep feeding until it believes it.
    t = 1.04
    while abs(est.predict()[1, 1]) < 0.105:
        t += 0.02
        est.update_attitude(t, 0.0, 0.12, 0.0, 0.0)
        assert t < 2.0
    off = ctl.step(GOOD, est, t)
    assert off.send and not off.engaged and off.message.startswith("PND: off: swing 0.1")
    for phi in (0.095, 0.092):  # below ang_max but above 90% of it: stays off
        for _ in range(10):
            t += 0.02
            est.update_attitude(t, 0.0, phi, 0.0, 0.0)
        assert not ctl.step(GOOD, est, t).send
    for _ in range(10):
        t += 0.02
        est.update_attitude(t, 0.0, 0.05, 0.0, 0.0)
    assert ctl.step(GOOD, est, t).engaged


class _BrokenEstimator:
    """Stands in for an estimator gone non-finite, which the real one never lets happen."""

    ready = True
    hover_point = np.zeros(2)

    def predict(self, t=None):
        return np.array([[0.0, np.nan, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])

    def capture_hover_point(self):
        return self.hover_point

    def set_input(self, u):
        self.u = u


def test_non_finite_estimate_never_reaches_a_setpoint(model):
    ctl = Controller(_settings())
    est = _estimator(model)
    assert ctl.step(GOOD, est, 1.0).engaged
    off = ctl.step(GOOD, _BrokenEstimator(), 1.0)
    assert off.message == "PND: off: estimate not finite"
    assert np.all(np.isfinite(off.accel))


def test_clamp_keeps_direction_and_refuses_non_finite():
    u, sat = clamp_acceleration([3.0, 4.0], 2.5)
    np.testing.assert_allclose(u, [1.5, 2.0])
    assert sat
    u, sat = clamp_acceleration([0.3, -0.4], 2.5)
    np.testing.assert_allclose(u, [0.3, -0.4])
    assert not sat
    u, sat = clamp_acceleration([np.inf, 1.0], 2.5)
    np.testing.assert_array_equal(u, [0.0, 0.0])


def test_engaged_command_is_clamped(model):
    ctl = Controller(_settings(acc_max=0.5))
    cmd = ctl.step(GOOD, _estimator(model, phi=(0.2, 0.1)), 1.0)
    assert cmd.saturated
    assert math.hypot(*cmd.accel) == pytest.approx(0.5)


def test_px4_priming_streams_zeros_outside_offboard_only(model):
    ctl = Controller(_settings(), prime_offboard=True)
    est = _estimator(model)
    hold = VehicleStatus(True, "POSCTL", False, 0.02)
    cmd = ctl.step(hold, est, 1.0)
    assert cmd.send and not cmd.engaged and not np.any(cmd.accel)
    stale = VehicleStatus(True, "POSCTL", False, 2.0)
    assert not ctl.step(stale, est, 1.0).send
    assert ctl.step(VehicleStatus(True, "OFFBOARD", True, 0.02), est, 1.0).engaged
    # Disengaged inside OFFBOARD (swing trip or stale): silence, so PX4's failsafe acts.
    ctl.step(VehicleStatus(True, "OFFBOARD", True, 2.0), est, 1.0)
    assert not ctl.step(VehicleStatus(True, "OFFBOARD", True, 2.0), est, 1.0).send


def test_settings_are_validated():
    with pytest.raises(ValueError, match="K must"):
        ControllerSettings(K=[1.0, np.nan, 0, 0])
    with pytest.raises(ValueError, match="acc_max"):
        ControllerSettings(K=K_TABLE_IV, acc_max=0.0)
    with pytest.raises(ValueError, match="timeout"):
        ControllerSettings(K=K_TABLE_IV, timeout=math.inf)


def test_closed_loop_with_estimator_damps_the_nonlinear_pendulum(model):
    """The whole pure chain at 50 Hz on the nonlinear model (no sockets: the
    e2e tests do that; here the signs and the estimator/controller contract)."""
    rng = np.random.default_rng(0)
    coeffs = model.coefficients()
    x = np.zeros(8)
    x[1], x[5] = 0.05, -0.03
    est = SwingEstimator(model)
    ctl = Controller(_settings())
    dt, u, t = 0.02, np.zeros(2), 0.0
    peak_late = 0.0
    for k in range(400):  # 8 s
        est.update_attitude(t, x[1] + 1e-3 * rng.standard_normal(), x[5] + 1e-3 * rng.standard_normal(),
                            x[3], x[7])
        est.update_position(t, x[0], x[4], x[2], x[6])
        cmd = ctl.step(GOOD, est, t)
        u = cmd.accel if cmd.send else np.zeros(2)
        for _ in range(4):
            x = rk4_step(x, u, dt / 4, coeffs)
        t = round(t + dt, 3)
        if t > 6.0:
            peak_late = max(peak_late, abs(x[1]), abs(x[5]))
    assert ctl.engaged
    assert peak_late < 2e-3

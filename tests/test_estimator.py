"""The swing Kalman filter against the nonlinear model and against bad telemetry."""

import math

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm

from companion.conventions import rod_direction_from_phi
from companion.estimator import EstimatorConfig, SwingEstimator, discretize
from companion.model import load_model, linearize
from companion.simulate import simulate

K_TABLE_IV = np.array([8.6115, -15.6418, 6.0683, 0.5931])


@pytest.fixture(scope="module")
def model():
    return load_model()


def _closed_loop_truth(model, duration=6.0, dt=0.002, phi0=(0.05, -0.03), disturbance=0.0):
    x0 = np.zeros(8)
    x0[1], x0[5] = phi0
    traj = simulate(model, x0, K_TABLE_IV, duration=duration, dt=dt, disturbance=disturbance)
    return traj.t, traj.x[:, 0], traj.u[:, 0]


def _feed(est, t, x, u, rng, jitter_ms=(15, 25), noise=True, dt=0.002):
    """Feed attitude and position samples at irregular ms-quantised times."""
    c = est.config
    errs = []
    tk = 0.0
    while True:
        tk = round(tk + rng.uniform(*jitter_ms) / 1000.0, 3)
        i = int(round(tk / dt))
        if i >= len(t):
            break
        s = x[i]
        n = rng.standard_normal(8) if noise else np.zeros(8)
        est.set_input(u[i])
        est.update_attitude(tk, s[1] + c.sigma_phi * n[0], s[5] + c.sigma_phi * n[1],
                            s[3] + c.sigma_rate * n[2], s[7] + c.sigma_rate * n[3])
        est.update_position(tk, s[0] + c.sigma_pos * n[4], s[4] + c.sigma_pos * n[5],
                            s[2] + c.sigma_vel * n[6], s[6] + c.sigma_vel * n[7])
        xh = est.predict()
        errs.append(xh - s.reshape(2, 4))
    return np.array(errs)


def test_discretisation_is_exact(model):
    A, B = linearize(model)
    Qc = np.diag([0, 0, 0.3, 0.7])
    dt = 0.0173
    F, G, Qd = discretize(A, B, Qc, dt)
    np.testing.assert_allclose(F, expm(A * dt), atol=1e-12)
    G_ref, _ = quad_vec(lambda s: expm(A * s) @ B, 0, dt)
    np.testing.assert_allclose(G, G_ref, atol=1e-10)
    Q_ref, _ = quad_vec(lambda s: expm(A * s) @ Qc @ expm(A * s).T, 0, dt)
    np.testing.assert_allclose(Qd, Q_ref, atol=1e-10)


def test_tracks_nonlinear_closed_loop_with_noise_and_irregular_intervals(model):
    t, x, u = _closed_loop_truth(model)
    est = SwingEstimator(model)
    errs = _feed(est, t, x, u, np.random.default_rng(1))
    settled = errs[20:]  # after the first 0.4 s
    rms = np.sqrt((settled ** 2).mean(axis=0))
    c = est.config
    # Filtering must beat the raw sensor noise on the angle and track the rest.
    assert np.all(rms[:, 1] < c.sigma_phi), rms
    assert np.all(rms[:, 3] < c.sigma_rate), rms
    assert np.all(rms[:, 0] < c.sigma_pos), rms
    assert est.counts["accepted"] == 2 * len(errs)


def test_estimates_rate_from_angle_alone(model):
    """Payload mode measures only the angle (10 Hz); the rate comes from the model."""
    t, x, u = _closed_loop_truth(model, dt=0.002)
    est = SwingEstimator(model, EstimatorConfig(q_swing=0.1))  # the runtime's payload setting
    rng = np.random.default_rng(2)
    errs = []
    for i in range(0, len(t), 50):  # 10 Hz
        tk = t[i]
        s = x[i]
        est.set_input(u[i])
        e = rod_direction_from_phi(s[1] + 0.002 * rng.standard_normal(), s[5] + 0.002 * rng.standard_normal()) * 3.0
        assert est.update_payload(tk, e, line_length=3.0)
        est.update_position(tk, s[0], s[4], s[2], s[6])
        errs.append(est.predict() - s.reshape(2, 4))
    rms = np.sqrt((np.array(errs[5:]) ** 2).mean(axis=0))
    assert np.all(rms[:, 3] < 0.02), rms  # rad/s, the rate is never measured (swing up to 0.15 rad/s)
    assert np.all(rms[:, 1] < 0.002), rms


def test_predict_extrapolates_missing_samples_on_the_model(model):
    est = SwingEstimator(model)
    est.update_attitude(1.0, 0.05, 0.0, 0.0, 0.0)
    est.update_position(1.0, 2.0, -1.0, 0.0, 0.0)
    before = est.predict()
    later = est.predict(1.3)
    assert est.time == 1.0
    np.testing.assert_array_equal(est.predict(), before)  # predict does not mutate
    # Open loop, no input: the linear model's own answer.
    A, B = linearize(model)
    ref = expm(A * 0.3) @ before[0]
    np.testing.assert_allclose(later[0], ref, atol=1e-9)


def test_duplicates_out_of_order_and_nonfinite_are_dropped_and_counted(model):
    est = SwingEstimator(model)
    assert est.update_attitude(1.00, 0.01, 0.0, 0.0, 0.0)
    est.update_position(1.00, 0.0, 0.0, 0.0, 0.0)
    x_before = est.predict()
    assert not est.update_attitude(1.00, 0.02, 0.0, 0.0, 0.0)
    assert not est.update_attitude(0.98, 0.02, 0.0, 0.0, 0.0)
    assert not est.update_attitude(1.02, math.nan, 0.0, 0.0, 0.0)
    assert not est.update_position(1.02, 0.0, math.inf, 0.0, 0.0)
    assert not est.update_attitude(1.03, "bad", 0.0, 0.0, 0.0)
    np.testing.assert_array_equal(est.predict(), x_before)
    assert est.counts["duplicate"] == 1
    assert est.counts["out_of_order"] == 1
    assert est.counts["nonfinite"] == 3


def test_late_sample_of_another_stream_is_fused_and_too_old_dropped(model):
    est = SwingEstimator(model)
    est.update_attitude(1.000, 0.0, 0.0, 0.0, 0.0)
    est.update_position(1.000, 0.0, 0.0, 0.0, 0.0)
    est.update_attitude(1.050, 0.0, 0.0, 0.0, 0.0)
    assert est.update_position(1.030, 0.01, 0.0, 0.0, 0.0)
    assert est.counts["late"] == 1
    est.update_attitude(1.500, 0.0, 0.0, 0.0, 0.0)
    assert not est.update_position(1.200, 0.0, 0.0, 0.0, 0.0)
    assert est.counts["stale"] == 1


def test_outlier_is_gated_then_a_persistent_change_is_believed(model):
    est = SwingEstimator(model)
    t = 0.0
    for _ in range(50):
        t += 0.02
        est.update_attitude(t, 0.0, 0.0, 0.0, 0.0)
        est.update_position(t, 0.0, 0.0, 0.0, 0.0)
    t += 0.02
    est.update_attitude(t, 0.5, 0.0, 0.0, 0.0)  # a single wild sample
    assert abs(est.predict()[0, 1]) < 1e-3
    assert est.counts["outlier"] == 1
    # A real kick: the new angle persists, the filter follows after gate_reset samples.
    for _ in range(est.config.gate_reset + 3):
        t += 0.02
        est.update_attitude(t, 0.1, 0.0, 0.0, 0.0)
        est.update_position(t, 0.0, 0.0, 0.0, 0.0)
    assert est.counts["regate"] >= 1
    assert abs(est.predict()[0, 1] - 0.1) < 0.02


def test_reboot_resets_and_long_gap_restarts(model):
    est = SwingEstimator(model)
    est.update_attitude(100.0, 0.03, 0.0, 0.0, 0.0)
    est.update_position(100.0, 5.0, 0.0, 0.0, 0.0)
    assert est.ready
    assert est.update_attitude(0.5, 0.01, 0.0, 0.0, 0.0)  # source rebooted
    assert est.counts["reset"] == 1
    assert not est.ready  # position must be measured again
    assert abs(est.predict()[0, 1] - 0.01) < 1e-9
    est.update_position(0.5, 1.0, 0.0, 0.0, 0.0)
    est.update_attitude(10.0, 0.02, 0.0, 0.0, 0.0)  # 9.5 s of silence
    assert est.counts["reset"] == 2
    assert not est.ready


def test_position_is_relative_to_hover_point(model):
    est = SwingEstimator(model)
    est.update_attitude(1.0, 0.0, 0.0, 0.0, 0.0)
    est.update_position(1.0, 12.0, -3.0, 0.0, 0.0)
    np.testing.assert_allclose(est.capture_hover_point(), [12.0, -3.0])
    for i in range(1, 40):  # the vehicle drifted 0.1 m north and stays there
        est.update_attitude(1.0 + 0.02 * i, 0.0, 0.0, 0.0, 0.0)
        est.update_position(1.0 + 0.02 * i, 12.1, -3.0, 0.0, 0.0)
    assert abs(est.predict()[0, 0] - 0.1) < 0.02
    assert abs(est.predict()[1, 0]) < 1e-3


def test_constant_disturbance_is_estimated_without_biasing_the_state(model):
    t, x, u = _closed_loop_truth(model, duration=12.0, disturbance=np.array([0.2, -0.1]))
    est = SwingEstimator(model)
    errs = _feed(est, t, x, u, np.random.default_rng(3), noise=False)
    np.testing.assert_allclose(est.disturbance, [0.2, -0.1], atol=0.02)
    assert np.abs(errs[-50:, :, 1]).max() < 2e-4
    # The steady state offset of the plant is d / K_pos; the estimate agrees.
    assert abs(est.predict()[0, 0] - 0.2 / K_TABLE_IV[0]) < 5e-3


def test_payload_geometry_is_checked(model):
    est = SwingEstimator(model)
    assert not est.update_payload(1.0, [0.0, 0.0, 0.5], line_length=3.0)
    assert not est.update_payload(1.0, [0.0, 0.0, -3.0], line_length=3.0)  # above the vehicle
    assert not est.update_payload(1.0, [np.nan, 0.0, 3.0])
    assert est.counts["geometry"] == 2
    e = rod_direction_from_phi(0.1, -0.05) * 3.0
    assert est.update_payload(1.0, e, line_length=3.0)
    np.testing.assert_allclose(est.predict()[:, 1], [0.1, -0.05], atol=1e-9)


def test_config_rejects_nonsense():
    with pytest.raises(ValueError, match="sigma_phi"):
        EstimatorConfig(sigma_phi=0.0)
    with pytest.raises(ValueError, match="gate"):
        EstimatorConfig(gate=math.nan)

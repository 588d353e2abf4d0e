"""Every sign convention of docs/conventions.md, checked."""

import numpy as np
import pytest

from companion import conventions as C
from companion.model import load_model, rhs


def paper_T(tx, ty):
    """Eq. 1 of the paper."""
    return np.array([
        [np.cos(ty), np.sin(tx) * np.sin(ty), np.cos(tx) * np.sin(ty)],
        [0.0, np.cos(tx), -np.sin(tx)],
        [-np.sin(ty), np.sin(tx) * np.cos(ty), np.cos(tx) * np.cos(ty)],
    ])


def zyx(roll, pitch, yaw):
    """Aerospace body-to-NED rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


rng = np.random.default_rng(11)
ANGLES = rng.uniform(-1.2, 1.2, size=(20, 2))


@pytest.mark.parametrize("phi_x, phi_y", ANGLES)
def test_paper_rotation_is_zyx_attitude_with_roll_minus_phi_y(phi_x, phi_y):
    tx, ty = -phi_y, phi_x
    roll, pitch = C.phi_to_attitude(phi_x, phi_y)
    assert roll == pytest.approx(tx) and pitch == pytest.approx(ty)
    np.testing.assert_allclose(paper_T(tx, ty), zyx(roll, pitch, 0.0), atol=1e-12)
    # Rod direction is the third column of T (eq. 2 / l).
    np.testing.assert_allclose(C.rod_direction_from_phi(phi_x, phi_y), paper_T(tx, ty)[:, 2], atol=1e-12)
    back = C.attitude_to_phi(roll, pitch)
    assert back[0] == pytest.approx(phi_x) and back[1] == pytest.approx(phi_y)


def test_positive_swing_means_mass_north_and_east():
    e = C.rod_direction_from_phi(0.1, 0.0)
    assert e[0] > 0 and abs(e[1]) < 1e-15 and e[2] > 0
    e = C.rod_direction_from_phi(0.0, 0.1)
    assert e[1] > 0 and abs(e[0]) < 1e-15
    # Positive pitch: mass (body bottom) north; positive roll: mass west.
    assert C.rod_direction_from_attitude(0.0, 0.1)[0] > 0
    assert C.rod_direction_from_attitude(0.1, 0.0)[1] < 0


def test_attitude_to_phi_any_yaw_keeps_rod_direction():
    for roll, pitch, yaw in rng.uniform(-1.0, 1.0, size=(30, 3)) * [1, 1, 3]:
        e = C.rod_direction_from_attitude(roll, pitch, yaw)
        np.testing.assert_allclose(e, zyx(roll, pitch, yaw)[:, 2], atol=1e-12)
        phi = C.attitude_to_phi(roll, pitch, yaw)
        np.testing.assert_allclose(C.rod_direction_from_phi(*phi), e, atol=1e-12)


def test_body_rates_are_not_euler_rates_and_invert():
    dt = 1e-6
    for phi_x, phi_y, wx, wy in rng.uniform(-0.8, 0.8, size=(20, 4)):
        p, q, r = C.body_rates_from_phi(phi_x, phi_y, wx, wy)
        # omega_body from R^T dR/dt by finite differences of the attitude.
        R0 = zyx(*C.phi_to_attitude(phi_x, phi_y), 0.0)
        R1 = zyx(*C.phi_to_attitude(phi_x + wx * dt, phi_y + wy * dt), 0.0)
        W = R0.T @ (R1 - R0) / dt
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], [p, q, r], atol=1e-5)
        roll, pitch = C.phi_to_attitude(phi_x, phi_y)
        got = C.phi_rates_from_attitude(roll, pitch, 0.0, p, q, r)
        np.testing.assert_allclose(got, [wx, wy], atol=1e-10)


def test_phi_rates_with_yaw():
    """A yawed vehicle: rates from ATTITUDE equal the finite-difference swing rates."""
    dt = 1e-6
    for roll, pitch, yaw, pd, qd, rd in rng.uniform(-0.7, 0.7, size=(20, 6)):
        w_body = np.array([pd, qd, rd])
        R0 = zyx(roll, pitch, yaw)
        # Propagate the attitude by the body rate: R1 = R0 (I + [w]x dt).
        Wx = np.array([[0, -rd, qd], [rd, 0, -pd], [-qd, pd, 0]])
        e0 = R0[:, 2]
        e1 = (R0 @ (np.eye(3) + Wx * dt))[:, 2]
        fd = (np.array(C.phi_from_rod_direction(e1)) - np.array(C.phi_from_rod_direction(e0))) / dt
        got = C.phi_rates_from_attitude(roll, pitch, yaw, *w_body)
        np.testing.assert_allclose(got, fd, atol=1e-5)


def test_slung_payload_angle_from_relative_position():
    line = 3.0
    for phi_x, phi_y in ANGLES[:5] * 0.5:
        rel = line * C.rod_direction_from_phi(phi_x, phi_y)
        got = C.phi_from_rod_direction(rel * 1.7)  # any length
        np.testing.assert_allclose(got, [phi_x, phi_y], atol=1e-12)


def test_model_signs_accelerating_north_swings_mass_south():
    coeffs = load_model().coefficients()
    d = rhs(np.zeros(8), [1.0, 0.0], coeffs)
    assert d[3] < 0 and d[2] == pytest.approx(1.0)
    d = rhs(np.zeros(8), [0.0, 1.0], coeffs)
    assert d[7] < 0 and d[6] == pytest.approx(1.0)
    # Gravity restores: a swing north accelerates back south.
    s = np.zeros(8)
    s[1] = 0.1
    assert rhs(s, [0.0, 0.0], coeffs)[3] < 0


def test_table_iv_gain_sign_moves_suspension_under_the_mass():
    K = np.array([8.6115, -15.6414, 6.0681, 0.5931])
    x = np.array([0.0, 0.05, 0.0, 0.0])  # swing north
    assert -K @ x > 0  # accelerate north

"""LQR design: Table IV reproduction, which R, weight errors, stabilisability, margins."""

import math

import numpy as np
import pytest

from companion.analysis import agree_to_significant_digits
from companion.design import (DesignError, check_weights, closed_loop_poles, delay_margin, gain_margin,
                              is_stable, lqr)
from companion.model import linearize, load_model

TABLE_IV_Q = [7.4158, 20.2363, 0, 0]
TABLE_IV_K = [8.6115, -15.6414, 6.0681, 0.5931]


@pytest.fixture(scope="module")
def model():
    return load_model()


def test_table_iv_reproduced_with_r_0_1(model):
    d = lqr(model, TABLE_IV_Q, 0.1)
    assert agree_to_significant_digits(d.K, TABLE_IV_K, 4), d.K
    assert not agree_to_significant_digits(d.K, TABLE_IV_K, 6)  # honest: not to 6 digits
    np.testing.assert_allclose(d.K, TABLE_IV_K, rtol=5e-5)
    assert np.all(d.poles.real < 0)
    # The Riccati solution satisfies eq. 17 and K = R^-1 B^T P (python-control's sign).
    A, B = linearize(model)
    P = d.P
    res = A.T @ P + P @ A - P @ B @ B.T @ P / 0.1 + np.diag(TABLE_IV_Q)
    assert np.abs(res).max() < 1e-8
    np.testing.assert_allclose(d.K, (B.T @ P / 0.1).ravel(), rtol=1e-10)


def test_text_r_1_does_not_give_table_iv(model):
    K1 = lqr(model, TABLE_IV_Q, 1.0).K
    assert not agree_to_significant_digits(K1, TABLE_IV_K, 2)
    np.testing.assert_allclose(K1, [2.7232, -4.3538, 2.2290, -0.4383], atol=1e-4)


def test_r_0_1_is_the_only_decade_that_fits(model):
    # Scanning R shows the fit is specific, not a coincidence of rounding.
    fits = [r for r in np.geomspace(0.01, 10, 31) if agree_to_significant_digits(lqr(model, TABLE_IV_Q, r).K,
                                                                                  TABLE_IV_K, 3)]
    assert fits and all(0.09 < r < 0.11 for r in fits)


def test_printed_eq9_entries_give_printed_k_even_closer(model):
    # The paper rounded 3g/(4l) and 3/(4l) to -8.547 and -0.872; with those, K
    # matches Table IV within 1e-4 on every entry (docs/reproduction.md).
    A, B = linearize(model)
    A[3, 1], B[3, 0] = -8.547, -0.872
    np.testing.assert_allclose(lqr((A, B), TABLE_IV_Q, 0.1).K, TABLE_IV_K, atol=1e-4)


@pytest.mark.parametrize("Q, R, match", [
    ([1, -1, 0, 0], 0.1, "positive semi-definite"),
    ([1, 1, 0], 0.1, "shape"),
    ([1, np.nan, 0, 0], 0.1, "non-finite"),
    (np.array([[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), 0.1, "symmetric"),
    ([1, 1, 0, 0], 0.0, "positive definite"),
    ([1, 1, 0, 0], -1.0, "positive definite"),
    ([1, 1, 0, 0], math.inf, "positive definite"),
    ([1, 1, 0, 0], [0.1, 0.2], "scalar"),
])
def test_bad_weights_are_clear_errors(model, Q, R, match):
    with pytest.raises(DesignError, match=match):
        lqr(model, Q, R)


def test_unstabilisable_pair_refused():
    A = np.diag([1.0, -1.0, -2.0, -3.0])    # unstable first mode...
    B = np.array([[0.0], [1.0], [1.0], [1.0]])  # ...that the input cannot reach
    with pytest.raises(DesignError, match="not stabilisable"):
        lqr((A, B), [1, 1, 1, 1], 1.0)


def test_zero_q_on_undamped_pendulum_has_no_stabilising_solution(model):
    # Marginal modes with no weight: the Riccati equation has no stabilising solution.
    with pytest.raises(DesignError):
        lqr(model.without_damping(), [0, 0, 0, 0], 1.0)


def test_margins_are_sane(model):
    d = lqr(model, TABLE_IV_Q, 0.1)
    low, high = gain_margin(model, d.K)
    assert low <= 0.5 and high == math.inf  # LQR guarantees [1/2, inf)
    tau = delay_margin(model, d.K)
    assert 0.0 < tau < math.inf
    # The loop really does go unstable just past the delay margin: a Pade(3)
    # delay model of the input delay is stable below it and unstable above.
    import control as ct
    A, B = linearize(model)
    plant = ct.ss(A, B, np.eye(4), np.zeros((4, 1)))
    def stable_with_delay(t):
        num, den = ct.pade(t, 5)
        loop = ct.series(ct.tf(num, den), ct.ss(plant.A, plant.B, d.K.reshape(1, 4), 0))
        return np.all(np.real(ct.poles(ct.feedback(loop, 1))) < 0)
    assert stable_with_delay(0.9 * tau)
    assert not stable_with_delay(1.1 * tau)
    assert is_stable(model, d.K) and not is_stable(model, -d.K)
    assert closed_loop_poles(model, d.K).shape == (4,)
    with pytest.raises(DesignError):
        gain_margin(model, -d.K)

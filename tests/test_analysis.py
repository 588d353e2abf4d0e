"""Closed-loop analysis: the paper's scenario (Figures 4, 11, 12) and the disturbance steady state."""

import math

import numpy as np
import pytest

from companion.analysis import (PAPER_DISTURBANCE, PAPER_STEADY_STATE_X, PAPER_X0, analyze, initial_state,
                                jsonable, steady_state)
from companion.design import lqr
from companion.gains import load_gainset, resolve_gainset_path
from companion.model import load_model


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def K(model):
    return load_gainset(resolve_gainset_path("paper_table_iv"), model).K[0]


def test_analytic_steady_state_is_d_over_k_pos(model, K):
    x_ss = steady_state(model, K, PAPER_DISTURBANCE)
    np.testing.assert_allclose(x_ss, [PAPER_DISTURBANCE / K[0], 0, 0, 0], atol=1e-12)
    # Independent of the damping terms and of the other gains.
    other = lqr(model.without_damping(), [3.0, 1.0, 0.5, 0.0], 0.7).K
    np.testing.assert_allclose(steady_state(model.without_damping(), other, 0.3)[0], 0.3 / other[0], rtol=1e-12)
    with pytest.raises(ValueError, match="singular"):
        steady_state(model, [0.0, 1.0, 1.0, 1.0], 0.2)


@pytest.mark.parametrize("nonlinear", [False, True])
def test_disturbance_steady_state_matches_analytic_and_paper(model, K, nonlinear):
    res = analyze(model, K, PAPER_X0, duration=15.0, disturbance=PAPER_DISTURBANCE, nonlinear=nonlinear)
    analytic = res["analytic_steady_state_x"]
    assert res["steady_state_x"] == pytest.approx(analytic, rel=0.05)
    assert res["steady_state_x"] == pytest.approx(analytic, rel=1e-4)  # in fact much closer
    # The paper reports 0.024 m; d / k_pos = 0.2 / 8.6115 = 0.0232 m, 3.2 % below.
    assert res["steady_state_x"] == pytest.approx(PAPER_STEADY_STATE_X, rel=0.05)
    assert abs(res["steady_state_phi"]) < 1e-6


def test_open_loop_takes_more_than_20_s(model):
    res = analyze(model, np.zeros(4), PAPER_X0, duration=30.0)
    assert res["settling_time_phi"] > 20.0
    assert res["peak_u"] == 0.0 and res["energy"] == 0.0
    assert not res["stable"] and res["delay_margin"] is None  # the position integrator is marginal


@pytest.mark.parametrize("nonlinear", [False, True])
def test_table_iv_closed_loop_settles(model, K, nonlinear):
    res = analyze(model, K, PAPER_X0, duration=10.0, nonlinear=nonlinear)
    assert res["stable"]
    assert res["settling_time_phi"] < 4.0             # abstract: "less than 4 s"
    assert res["settling_time_x"] < 6.0               # Figure 11: "average time of 6 s"
    assert res["settling_time_phi_abs"] <= res["settling_time_phi"] + 1e-9  # 0.001 rad = 2% of 0.05 here
    # Initial command is -K x0 = -k_phi * 0.05.
    assert res["peak_u"] == pytest.approx(abs(K[1]) * 0.05, rel=1e-9)
    assert 0 < res["energy"] < 1.0
    assert abs(res["steady_state_x"]) < 1e-4
    assert len(res["poles"]) == 4 and all(re < 0 for re, _ in res["poles"])
    assert 0 < res["delay_margin"] < 1.0
    assert res["axes"]["y"]["energy"] == 0.0


def test_linear_and_nonlinear_agree_for_small_swing(model, K):
    a = analyze(model, K, PAPER_X0, duration=10.0)
    b = analyze(model, K, PAPER_X0, duration=10.0, nonlinear=True)
    assert a["settling_time_phi"] == pytest.approx(b["settling_time_phi"], abs=0.02)
    assert a["peak_x"] == pytest.approx(b["peak_x"], rel=0.01)


def test_clamp_limits_peak_and_slows_settling(model, K):
    free = analyze(model, K, PAPER_X0, duration=10.0, nonlinear=True)
    clamped = analyze(model, K, PAPER_X0, duration=10.0, nonlinear=True, accel_max=0.3)
    assert clamped["peak_u"] == pytest.approx(0.3)
    assert clamped["settling_time_phi"] > free["settling_time_phi"]


def test_inputs_and_json():
    assert initial_state([1, 2, 3, 4]).tolist() == [1, 2, 3, 4, 0, 0, 0, 0]
    with pytest.raises(ValueError, match="4 .* or 8"):
        initial_state([1, 2])
    assert jsonable({"a": [math.inf, np.float64(1.5)], "b": np.arange(2)}) == {"a": [None, 1.5], "b": [0, 1]}

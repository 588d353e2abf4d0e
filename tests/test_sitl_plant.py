"""The stub's plant: inner loop shaping and the model it integrates (in-process: pure computation)."""

import math

import numpy as np
import pytest

from companion.model import load_model
from companion.simulate import simulate
from sitl.plant import Disturbance, InnerLoop, InnerLoopConfig, Plant, hold_command


def test_lean_clamp_limits_vector_norm():
    loop = InnerLoop(InnerLoopConfig(angle_max=math.radians(30)), 9.8)
    a = loop.step([20.0, 20.0], 0.01)
    assert math.hypot(*a) == pytest.approx(9.8 * math.tan(math.radians(30)))
    assert a[0] == pytest.approx(a[1])


def test_jerk_limit_and_lag():
    loop = InnerLoop(InnerLoopConfig(jerk_max=5.0), 9.8)
    seq = [loop.step([2.0, 0.0], 0.01)[0] for _ in range(50)]
    assert np.allclose(np.diff([0.0] + seq[:39]), 0.05)          # 5 m/s^3 * 10 ms
    assert seq[-1] == pytest.approx(2.0)
    lag = InnerLoop(InnerLoopConfig(lag=0.5), 9.8)
    for _ in range(50):                                          # 0.5 s = one time constant
        a = lag.step([1.0, 0.0], 0.01)
    assert a[0] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)


def test_plant_matches_simulate_open_loop():
    model = load_model()
    plant = Plant(model, 0.0025)
    plant.kick(0.05, -0.02)
    for _ in range(800):
        plant.step(np.zeros(2))
    x0 = np.zeros(8)
    x0[1], x0[5] = 0.05, -0.02
    traj = simulate(model, x0[None], duration=2.0, dt=0.0025)
    assert np.allclose(plant.state, traj.x[-1, 0], atol=1e-9)


def test_disturbance_and_hold():
    d = Disturbance(np.array([0.1, 0.0]), gust_amp=1.0, gust_period=4.0, gust_direction=math.pi / 2)
    assert np.allclose(d.at(1.0), [0.1, 1.0])
    assert np.allclose(hold_command([1.0, 0.0], [0.0, 2.0], [0.0, 0.0], 2.0, 0.5), [-2.0, -1.0])
    with pytest.raises(ValueError, match="positive"):
        Plant(load_model(), 0.0)

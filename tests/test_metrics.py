"""Metrics on synthetic signals whose answers are known analytically."""

import math

import numpy as np
import pytest

from companion import metrics as M
from companion.simulate import Trajectory

T = np.linspace(0.0, 10.0, 10001)  # 1 ms samples


def test_settling_of_decaying_exponential_is_analytic():
    # e^(-t/tau) enters the band b at t = tau ln(1/b).
    tau, band = 0.8, 0.02
    s = np.exp(-T / tau)
    assert M.settling_time(T, s, band) == pytest.approx(tau * math.log(1 / band), abs=1e-6)


def test_settling_of_decaying_cosine_uses_last_exit():
    # The envelope e^(-t/tau) crosses the band first; the cosine keeps
    # touching it until the last peak above the band, which is later than a
    # "first entry" rule would report and no later than the envelope time.
    tau, w, band = 1.0, 2 * math.pi, 0.04  # not at a peak height: no borderline peaks
    s = np.exp(-T / tau) * np.cos(w * T)
    ts = M.settling_time(T, s, band)
    env = tau * math.log(1 / band)
    assert ts <= env + 1e-3
    peaks = np.arange(0, 10, 0.5)  # |cos| = 1 every half period
    last_peak_outside = peaks[np.exp(-peaks / tau) > band].max()
    assert last_peak_outside < ts < last_peak_outside + 0.25
    # Stays inside afterwards, and was outside just before.
    i = np.searchsorted(T, ts)
    assert np.all(np.abs(s[i + 1:]) <= band)
    assert np.abs(s[i - 2]) > band


def test_settling_edge_cases():
    assert M.settling_time(T, np.zeros_like(T), 0.01) == 0.0
    assert M.settling_time(T, np.ones_like(T), 0.01) == math.inf
    growing = np.exp(T / 5)
    assert M.settling_time(T, growing, 0.5) == math.inf
    nan_at_end = np.zeros_like(T)
    nan_at_end[-1] = np.nan
    assert M.settling_time(T, nan_at_end, 0.01) == math.inf
    # Reference shifts the band; time counted from t[0].
    assert M.settling_time(T + 5.0, 3.0 + np.exp(-T), 0.01, reference=3.0) == pytest.approx(math.log(100), abs=1e-6)
    with pytest.raises(ValueError, match="band"):
        M.settling_time(T, T, -1.0)
    with pytest.raises(ValueError, match="same length"):
        M.settling_time(T, T[:-1], 0.1)
    with pytest.raises(ValueError, match="increasing"):
        M.settling_time(T[::-1], T, 0.1)


def test_relative_band_falls_back_to_peak():
    assert M.relative_band(np.array([0.05, 0.01, 0.0])) == pytest.approx(0.001)
    assert M.relative_band(np.array([0.0, -0.2, 0.1])) == pytest.approx(0.004)


def test_overshoot_final_value_energy_peak():
    # Second-order step response 1 - e^(-zeta wn t)(cos wd t + ...): overshoot exp(-pi zeta / sqrt(1-zeta^2)).
    zeta, wn = 0.3, 4.0
    wd = wn * math.sqrt(1 - zeta**2)
    s = 1 - np.exp(-zeta * wn * T) * (np.cos(wd * T) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * T))
    assert M.overshoot(s, 1.0) == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-4)
    assert M.overshoot(np.linspace(1, 0, 5), 0.0) == 0.0  # monotone: none
    assert M.overshoot(np.array([0.0, 0.3, -0.5, 0.0]), 0.0) == pytest.approx(0.5)  # starts at final: peak dev
    assert M.final_value(T, np.where(T > 9.0, 2.0, 0.0), window=0.5) == pytest.approx(2.0)
    # Zero-order hold: constant 3 for 10 s -> 90; the last sample has no duration.
    u = np.full_like(T, 3.0)
    u[-1] = 1e9
    assert M.control_energy(T, u) == pytest.approx(90.0)
    assert M.peak_abs(np.array([0.1, -2.5, 1.0])) == 2.5


def test_axis_and_trajectory_metrics():
    t = T[:5001]
    x = np.zeros((t.size, 1, 8))
    x[:, 0, 1] = 0.05 * np.exp(-t)           # phi_x
    x[:, 0, 0] = 0.1 * (1 - np.exp(-2 * t))  # x -> 0.1
    u = np.zeros((t.size, 1, 2))
    u[:, 0, 0] = 1.0
    traj = Trajectory(t, x, u, u)
    per = M.trajectory_metrics(traj)
    mx, my = per["x"], per["y"]
    assert mx.settling_time_phi == pytest.approx(math.log(50), abs=1e-3)     # 2% of 0.05
    assert mx.settling_time_phi_abs == pytest.approx(math.log(50), abs=1e-3)  # 0.001 rad
    assert mx.settling_time_x == pytest.approx(0.5 * math.log(10), abs=2e-3)  # 0.01 m around 0.1
    assert mx.steady_state_x == pytest.approx(0.1, abs=1e-4)
    assert mx.energy == pytest.approx(5.0, abs=1e-3)
    assert mx.peak_u == 1.0
    assert my.settling_time_phi == 0.0 and my.energy == 0.0
    both = M.worst_case(per)
    assert both["settling_time_phi"] == mx.settling_time_phi
    assert both["energy"] == pytest.approx(mx.energy)
    with pytest.raises(ValueError, match="shape"):
        M.axis_metrics(t, np.zeros((t.size, 3)), np.zeros(t.size))

"""Closed-loop analysis of a gain row on the pendulum: simulation metrics and margins.

Pure computation (no files): :func:`analyze` simulates the linear (eq. 9) or
nonlinear model under ``u = -K x`` and returns the metrics of
:mod:`companion.metrics` for the x axis (the paper's X subsystem) beside the
closed-loop poles, gain and delay margins and the analytic steady state under
a constant disturbance.

Steady state under a constant disturbance ``d`` (eq. 9 with ``u_a = u + d``):
``0 = A x + B (u + d)`` with ``u = -K x``.  Rows 1-2 give ``v = phi_dot = 0``;
row 3 gives ``u = -d``; row 4 then ``-k g phi = 0``, so ``phi = 0`` and
``u = -k_pos x = -d``:  **x_ss = d / k_pos**, whatever the damping terms.  The
controller must lean against the wind by ``d`` with position error alone.
"""

from __future__ import annotations

import math

import numpy as np

from .design import closed_loop_poles, delay_margin, gain_margin, is_stable
from .metrics import trajectory_metrics, worst_case
from .model import PendulumModel, linearize
from .simulate import Trajectory, simulate

__all__ = ["PAPER_X0", "PAPER_DISTURBANCE", "PAPER_STEADY_STATE_X", "steady_state", "initial_state",
           "analyze", "analyze_trajectory", "jsonable", "agree_to_significant_digits"]

#: The paper's initial state ``[x, phi_x, x_dot, phi_x_dot]`` (Simulation results).
PAPER_X0 = (0.0, 0.05, 0.0, 0.0)
#: Figure 12's constant disturbance acceleration [m/s^2].
PAPER_DISTURBANCE = 0.2
#: Figure 12's reported steady state x [m].
PAPER_STEADY_STATE_X = 0.024


def steady_state(model: PendulumModel, K, disturbance: float) -> np.ndarray:
    """Equilibrium ``[pos, phi, vel, phi_dot]`` of one axis under a constant disturbance.

    Solves ``(A - B K) x = -B d`` on the model's eq. 9 linearisation; equals
    ``[d / k_pos, 0, 0, 0]`` (see the module docstring).

    Raises
    ------
    ValueError
        If ``A - B K`` is singular (``k_pos = 0``: no position hold).
    """
    A, B = linearize(model)
    K = np.asarray(K, dtype=float).reshape(1, 4)
    Acl = A - B @ K
    if abs(np.linalg.det(Acl)) < 1e-12:
        raise ValueError("A - B K is singular (k_pos = 0?): no steady state under a constant disturbance")
    return np.linalg.solve(Acl, -B[:, 0] * float(disturbance))


def initial_state(x0) -> np.ndarray:
    """An (8,) state from a per-axis x-axis state (4,) (y at rest) or a full (8,) one."""
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape == (4,):
        return np.concatenate([x0, np.zeros(4)])
    if x0.shape == (8,):
        return x0
    raise ValueError(f"x0 must have 4 (x axis) or 8 entries; got {x0.size}")


def _disturbance_2(d) -> np.ndarray:
    d = np.asarray(d, dtype=float).reshape(-1)
    if d.shape == (1,):
        return np.array([d[0], 0.0])
    if d.shape == (2,):
        return d
    raise ValueError(f"disturbance must be a scalar (x axis) or [d_x, d_y]; got {d.size} entries")


def _poles_list(poles) -> list[list[float]]:
    return [[float(p.real), float(p.imag)] for p in sorted(poles, key=lambda p: (p.real, p.imag))]


def analyze_trajectory(traj: Trajectory, index: int = 0, **bands) -> dict:
    """Metrics of a simulated run: x-axis metrics at the top level, both axes under ``axes``."""
    per_axis = trajectory_metrics(traj, index, **bands)
    out = dict(per_axis["x"].as_dict())
    out["axes"] = {axis: m.as_dict() for axis, m in per_axis.items()}
    out["both_axes"] = worst_case(per_axis)
    return out


def analyze(model: PendulumModel, K, x0=PAPER_X0, *, duration: float = 20.0, dt: float = 0.01,
            disturbance=0.0, nonlinear: bool = False, accel_max=None, return_trajectory: bool = False,
            **bands):
    """Simulate ``u = -K x`` from ``x0`` and measure it.

    Parameters
    ----------
    model : PendulumModel
    K : array_like, shape (4,) or (2, 4)
        Gain row(s), ``u = -K x``; one row is used on both axes.
    x0 : array_like, shape (4,) or (8,)
        Initial state: the x axis ``[x, phi_x, x_dot, phi_x_dot]`` or all 8 states.
    duration, dt : float
        [s].
    disturbance : float or array_like (2,)
        Constant suspension-point acceleration [m/s^2]; a scalar acts on the x axis.
    nonlinear : bool
        Simulate the nonlinear model (default: eq. 9).
    accel_max : float, optional
        Command clamp [m/s^2].
    return_trajectory : bool
        Also return the :class:`~companion.simulate.Trajectory`.
    **bands
        Passed to :func:`companion.metrics.axis_metrics`.

    Returns
    -------
    dict
        Keys of :class:`companion.metrics.AxisMetrics` for the x axis, plus
        ``axes`` (both axes), ``both_axes`` (worst case), ``poles`` (x axis,
        ``[re, im]`` pairs), ``stable``, ``gain_margin`` (``[low, high]`` of
        the loop-gain factor), ``delay_margin`` [s], ``analytic_steady_state_x``
        [m], ``disturbance``, ``nonlinear``, ``duration``, ``dt``, ``x0``.
        With ``return_trajectory``: ``(dict, Trajectory)``.
    """
    K2 = np.asarray(K, dtype=float)
    if K2.shape == (4,):
        K2 = np.vstack([K2, K2])
    if K2.shape != (2, 4):
        raise ValueError(f"K must have shape (4,) or (2, 4); got {K2.shape}")
    d = _disturbance_2(disturbance)
    x0_8 = initial_state(x0)
    traj = simulate(model, x0_8, K2, duration=duration, dt=dt, accel_max=accel_max,
                    disturbance=d, linear=not nonlinear)
    out = analyze_trajectory(traj, **bands)
    Kx = K2[0]
    stable = is_stable(model, Kx)
    out["poles"] = _poles_list(closed_loop_poles(model, Kx))
    out["stable"] = stable
    out["gain_margin"] = list(gain_margin(model, Kx)) if stable else None
    out["delay_margin"] = delay_margin(model, Kx) if stable else None
    try:
        out["analytic_steady_state_x"] = float(steady_state(model, Kx, d[0])[0])
    except ValueError:
        out["analytic_steady_state_x"] = None
    out.update(disturbance=d.tolist(), nonlinear=bool(nonlinear), duration=float(duration), dt=float(dt),
               x0=x0_8.tolist(), accel_max=None if accel_max is None else float(accel_max))
    return (out, traj) if return_trajectory else out


def jsonable(value):
    """Replace non-finite floats by ``None`` (strict JSON) and numpy types by Python ones."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def agree_to_significant_digits(ours, printed, digits: int = 4) -> bool:
    """True when every ``ours`` is within half a unit of ``printed``'s ``digits``-th significant digit.

    ``printed`` is the reference (a table's value); zero entries must match to 1e-12.
    """
    ours = np.asarray(ours, dtype=float).reshape(-1)
    printed = np.asarray(printed, dtype=float).reshape(-1)
    if ours.shape != printed.shape:
        return False
    for a, b in zip(ours, printed):
        if b == 0.0:
            if abs(a) > 1e-12:
                return False
            continue
        half_unit = 0.5 * 10.0 ** (math.floor(math.log10(abs(b))) - (digits - 1))
        if not abs(a - b) <= half_unit * (1 + 1e-9):
            return False
    return True

"""Fixed-step closed-loop simulation, one trajectory or a batch.

The closed loop is ``u = sat(-K x(t - tau))`` per axis, where ``K`` is the
per-axis gain row ``[k_pos, k_phi, k_vel, k_phi_dot]`` (python-control's sign:
``u = -K x``), ``tau`` a telemetry delay and ``sat`` a clamp at
``accel_max``; an optional first-order actuator lag sits between command and
suspension acceleration.  Integration is classical RK4 at step ``dt`` with the
command held over each step (the companion's zero-order hold).

Everything here is pure numpy: no I/O.  Batches broadcast: ``x0`` of shape
(N, 8), gains (N, 4) or (N, 2, 4), and per-trajectory ``accel_max``,
``delay``, ``actuator_lag``, ``disturbance`` and model coefficients.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from .model import Coefficients, PendulumModel, linearize_2axis, rhs

__all__ = ["Trajectory", "stack_coefficients", "simulate", "as_gain_array"]


@dataclasses.dataclass
class Trajectory:
    """Result of :func:`simulate`.

    Attributes
    ----------
    t : ndarray, shape (T+1,)
        Time [s].
    x : ndarray, shape (T+1, N, 8)
        States (see :mod:`companion.model`); ``x[k]`` is at ``t[k]``.
    u : ndarray, shape (T+1, N, 2)
        Command applied from ``t[k]`` to ``t[k+1]`` [m/s^2] (last row repeats).
    a : ndarray, shape (T+1, N, 2)
        Actual acceleration input to the plant, after the actuator lag.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    a: np.ndarray

    @property
    def batch_size(self) -> int:
        return self.x.shape[1]

    def single(self, i: int = 0) -> "Trajectory":
        """Trajectory ``i`` of the batch, keeping a batch axis of 1."""
        return Trajectory(self.t, self.x[:, i:i + 1], self.u[:, i:i + 1], self.a[:, i:i + 1])


def stack_coefficients(models: Sequence[PendulumModel]) -> Coefficients:
    """Coefficients of several models as arrays of shape (N,), one per trajectory."""
    cs = [m.coefficients() for m in models]
    return Coefficients(*(np.array(v, dtype=float) for v in zip(*cs)))


def as_gain_array(gains, n: int | None = None) -> np.ndarray:
    """Normalise gains to shape (N, 2, 4).

    Accepts (4,) (same gains on both axes), (2, 4), (N, 4) or (N, 2, 4).
    A (2, 4) array is read as per-axis gains of one trajectory.
    """
    K = np.asarray(gains, dtype=float)
    if K.shape == (4,):
        K = np.broadcast_to(K, (1, 2, 4))
    elif K.shape == (2, 4):
        K = K[None]
    elif K.ndim == 2 and K.shape[1] == 4:
        K = np.repeat(K[:, None, :], 2, axis=1)
    elif not (K.ndim == 3 and K.shape[1:] == (2, 4)):
        raise ValueError(f"gains must have shape (4,), (2, 4), (N, 4) or (N, 2, 4); got {K.shape}")
    if n is not None and K.shape[0] not in (1, n):
        raise ValueError(f"gains batch of {K.shape[0]} does not match {n} initial states")
    return K


def _per_traj(value, n: int, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.ndim == 0:
        return np.full(n, float(v))
    if v.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},); got {v.shape}")
    return v


def simulate(
    model: PendulumModel | Coefficients,
    x0,
    gains=None,
    *,
    duration: float = 10.0,
    dt: float = 0.01,
    accel_max=None,
    delay=0.0,
    actuator_lag=0.0,
    disturbance=0.0,
    linear: bool = False,
) -> Trajectory:
    """Simulate the pendulum, open loop (``gains=None``) or under ``u = -K x``.

    Parameters
    ----------
    model : PendulumModel or Coefficients
        A model, or coefficients from :func:`stack_coefficients` for a batch
        of model variations (nonlinear only).
    x0 : array_like, shape (8,) or (N, 8)
        Initial states.
    gains : array_like, optional
        See :func:`as_gain_array`.  ``None`` runs open loop (``u = 0``).
    duration, dt : float
        [s].  ``round(duration / dt)`` steps are taken.
    accel_max : float or array (N,), optional
        Per-axis command clamp [m/s^2]; ``None`` for no clamp.
    delay : float or array (N,)
        Telemetry delay [s], rounded to whole steps: the controller sees the
        state of ``round(delay / dt)`` steps ago (the initial state before t=0).
    actuator_lag : float or array (N,)
        First-order lag time constant [s] from command to acceleration; 0 = none.
    disturbance : array_like, shape (2,) or (N, 2)
        Constant external acceleration of the suspension point [m/s^2].
    linear : bool
        Integrate the linear model (eq. 9 / eq. 8) instead of the nonlinear one.

    Returns
    -------
    Trajectory
    """
    if dt <= 0 or duration < 0:
        raise ValueError("dt must be positive and duration non-negative")
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    if x0.shape[-1] != 8:
        raise ValueError(f"x0 must have 8 states per trajectory; got shape {x0.shape}")
    K = None if gains is None else as_gain_array(gains, x0.shape[0])
    n = max(x0.shape[0], 1 if K is None else K.shape[0])
    x = np.array(np.broadcast_to(x0, (n, 8)))
    if K is not None:
        K = np.broadcast_to(K, (n, 2, 4))
    steps = int(round(duration / dt))
    dist = np.broadcast_to(np.asarray(disturbance, dtype=float), (n, 2))
    umax = None if accel_max is None else _per_traj(accel_max, n, "accel_max")[:, None]
    lag = _per_traj(actuator_lag, n, "actuator_lag")
    has_lag = bool(np.any(lag > 0))
    inv_lag = np.where(lag > 0, 1.0 / np.where(lag > 0, lag, 1.0), 0.0)[:, None]
    delay_steps = np.rint(_per_traj(delay, n, "delay") / dt).astype(int)
    if np.any(delay_steps < 0):
        raise ValueError("delay must be non-negative")
    max_delay = int(delay_steps.max(initial=0))

    if linear:
        if isinstance(model, Coefficients):
            raise ValueError("linear simulation needs a PendulumModel, not a batch of coefficients")
        A8, B8 = linearize_2axis(model)

        def f(s, a):
            return s @ A8.T + (a + dist) @ B8.T
    else:
        coeffs = model.coefficients() if isinstance(model, PendulumModel) else model

        def f(s, a):
            return rhs(s, a, coeffs, dist)

    # State history for the delayed controller: a ring of max_delay + 1 states.
    ring = np.repeat(x[None], max_delay + 1, axis=0)
    rows = np.arange(n)
    X = np.empty((steps + 1, n, 8))
    U = np.zeros((steps + 1, n, 2))
    Aact = np.zeros((steps + 1, n, 2))
    a_act = np.zeros((n, 2))
    X[0] = x

    def command(k):
        if K is None:
            return np.zeros((n, 2))
        seen = ring[(k - delay_steps) % (max_delay + 1), rows] if max_delay else x
        u = -np.einsum("nij,nij->ni", K, seen.reshape(n, 2, 4))
        return u if umax is None else np.clip(u, -umax, umax)

    for k in range(steps):
        u = command(k)
        U[k] = u
        Aact[k] = a_act if has_lag else u
        if has_lag:
            # Augmented RK4 over (pendulum state, lagged acceleration).
            def g(s, a):
                da = (u - a) * inv_lag
                a_eff = np.where(inv_lag > 0, a, u)
                return f(s, a_eff), da
            k1x, k1a = g(x, a_act)
            k2x, k2a = g(x + 0.5 * dt * k1x, a_act + 0.5 * dt * k1a)
            k3x, k3a = g(x + 0.5 * dt * k2x, a_act + 0.5 * dt * k2a)
            k4x, k4a = g(x + dt * k3x, a_act + dt * k3a)
            x = x + (dt / 6.0) * (k1x + 2.0 * (k2x + k3x) + k4x)
            a_act = a_act + (dt / 6.0) * (k1a + 2.0 * (k2a + k3a) + k4a)
        else:
            k1 = f(x, u)
            k2 = f(x + 0.5 * dt * k1, u)
            k3 = f(x + 0.5 * dt * k2, u)
            k4 = f(x + dt * k3, u)
            x = x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        X[k + 1] = x
        if max_delay:
            ring[(k + 1) % (max_delay + 1)] = x
    U[steps] = command(steps)
    Aact[steps] = a_act if has_lag else U[steps]
    return Trajectory(np.arange(steps + 1) * dt, X, U, Aact)

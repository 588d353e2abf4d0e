"""Swing state estimation: a Kalman filter per axis on the linear model (eq. 9).

The filter tracks, per axis, ``[pos, phi, vel, phi_dot, d]``: the pendulum
state of :mod:`companion.model` plus ``d``, an unknown constant (random-walk)
acceleration of the suspension point, so that a steady wind does not bias
the swing estimate.  The commanded acceleration ``u`` is a known input held
between commands.  The continuous model ``A``, ``B`` comes from
:func:`companion.model.linearize` and is discretised exactly (matrix
exponential, Van Loan for the process noise) for the *actual* interval
between samples, so irregular telemetry is handled without approximation.

Both axes live in one 10-state vector ``[x, phi_x, vx, wx, dx, y, phi_y, vy,
wy, dy]``; their dynamics are decoupled, the joint form only saves numpy
calls.  Measurements are fused one scalar at a time, each through an
innovation gate.

Telemetry quirks and what the filter does with them
----------------------------------------------------
* non-finite value: the sample is dropped (``counts['nonfinite']``).
* duplicate timestamp within a stream: dropped (``'duplicate'``).
* timestamp going backwards within a stream by less than ``reboot_jump``:
  dropped (``'out_of_order'``); by more: the source rebooted, the filter
  resets (``'reset'``).
* a sample older than the filter's time (another stream is ahead) by at
  most ``max_lag``: fused at the filter's time (``'late'``); older: dropped
  (``'stale'``).
* no sample for a while: :meth:`SwingEstimator.predict` extrapolates on the
  model; after ``max_gap`` without any sample the filter starts over.
* an innovation beyond ``gate`` standard deviations: rejected
  (``'outlier'``); after ``gate_reset`` consecutive rejections on one
  channel the filter believes the sensor again (the swing really changed,
  e.g. a kick) and re-opens its covariance (``'regate'``).

Positions are absolute in the filter (the model does not depend on them);
the estimate handed out is relative to the hover point captured by
:meth:`SwingEstimator.capture_hover_point` at engagement.

Units SI and radians; time in seconds on the telemetry source's clock.
Pure computation: no I/O, no pymavlink.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict

import numpy as np
from scipy.linalg import expm

from .conventions import phi_from_rod_direction
from .model import PendulumModel, linearize

__all__ = ["EstimatorConfig", "SwingEstimator", "discretize", "NX"]

#: States per axis in the filter: pos, phi, vel, phi_dot, disturbance.
NX = 5
_POS, _PHI, _VEL, _RATE, _DIST = range(NX)


@dataclasses.dataclass(frozen=True)
class EstimatorConfig:
    """Noise levels and robustness limits of :class:`SwingEstimator`.

    Attributes
    ----------
    sigma_phi : float
        Angle measurement noise, 1 sigma [rad].
    sigma_rate : float
        Angle-rate measurement noise [rad/s].
    sigma_pos, sigma_vel : float
        Position [m] and velocity [m/s] measurement noise.
    q_accel : float
        White acceleration noise density on the suspension point
        [m/s^2/sqrt(Hz)]: unmodelled inner-loop behaviour.
    q_swing : float
        White angular acceleration noise density on the swing
        [rad/s^2/sqrt(Hz)]: nonlinearity and model error.
    q_dist : float
        Random-walk density of the disturbance acceleration [m/s^3/sqrt(Hz)].
    gate : float
        Innovation gate in standard deviations.
    gate_reset : int
        Consecutive gated samples on one channel after which the sensor is
        believed again.
    max_lag : float
        Oldest sample [s] behind the filter time that is still fused.
    max_gap : float
        Longest silence [s] after which the filter starts over.
    reboot_jump : float
        A backward timestamp jump [s] larger than this is a source reboot.
    """

    sigma_phi: float = 2e-3
    sigma_rate: float = 5e-3
    sigma_pos: float = 0.02
    sigma_vel: float = 0.02
    q_accel: float = 0.5
    q_swing: float = 0.5
    q_dist: float = 0.05
    gate: float = 6.0
    gate_reset: int = 2
    max_lag: float = 0.1
    max_gap: float = 2.0
    reboot_jump: float = 1.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"EstimatorConfig.{f.name} must be a finite positive number, got {v!r}")


def _axis_matrices(model: PendulumModel) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis augmented model: ``A5`` (5, 5), ``B5`` (5, 1); ``d`` enters like ``u``."""
    A, B = linearize(model)
    A5 = np.zeros((NX, NX))
    A5[:4, :4] = A
    A5[:4, _DIST] = B[:, 0]
    B5 = np.zeros((NX, 1))
    B5[:4, 0] = B[:, 0]
    return A5, B5


def discretize(A: np.ndarray, B: np.ndarray, Qc: np.ndarray, dt: float):
    """Exact zero-order-hold discretisation with Van Loan's process noise.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    Qc : ndarray, shape (n, n)
        Continuous white-noise spectral density.
    dt : float
        Interval [s], > 0.

    Returns
    -------
    F : ndarray, shape (n, n)
        ``expm(A dt)``.
    G : ndarray, shape (n, m)
        ``int_0^dt expm(A s) ds B``.
    Qd : ndarray, shape (n, n)
        ``int_0^dt expm(A s) Qc expm(A s)^T ds``.
    """
    n, m = B.shape
    M = np.zeros((2 * n + m, 2 * n + m))
    M[:n, :n] = -A
    M[:n, n:2 * n] = Qc
    M[n:2 * n, n:2 * n] = A.T
    M[n:2 * n, 2 * n:] = 0.0
    E = expm(M * dt)
    F = E[n:2 * n, n:2 * n].T
    Qd = F @ E[:n, n:2 * n]
    # The input integral from a second, smaller exponential.
    N = np.zeros((n + m, n + m))
    N[:n, :n] = A
    N[:n, n:] = B
    G = expm(N * dt)[:n, n:]
    return F, G, 0.5 * (Qd + Qd.T)


class SwingEstimator:
    """Kalman filter for both swing axes from MAVLink-style telemetry.

    Parameters
    ----------
    model : PendulumModel
        Its eq. 9 linearisation is the filter's model.
    config : EstimatorConfig, optional

    Notes
    -----
    Feed samples with :meth:`update_attitude` (swing angles and rates, e.g.
    from ATTITUDE through :mod:`companion.conventions`),
    :meth:`update_position` (LOCAL_POSITION_NED) and, in payload mode,
    :meth:`update_payload` (payload position relative to the vehicle).
    Tell it every command with :meth:`set_input`.  Read the state with
    :meth:`predict`.
    """

    _STREAMS = ("attitude", "position", "payload")

    def __init__(self, model: PendulumModel, config: EstimatorConfig | None = None):
        self.model = model
        self.config = config or EstimatorConfig()
        A5, B5 = _axis_matrices(model)
        z = np.zeros((NX, NX))
        self._A = np.block([[A5, z], [z, A5]])
        self._B = np.zeros((2 * NX, 2))
        self._B[:NX, 0:1] = B5
        self._B[NX:, 1:2] = B5
        c = self.config
        qa = np.array([0, 0, c.q_accel ** 2, c.q_swing ** 2, c.q_dist ** 2])
        self._Qc = np.diag(np.concatenate([qa, qa]))
        self._cache: OrderedDict[int, tuple] = OrderedDict()
        self.counts = {k: 0 for k in (
            "accepted", "nonfinite", "duplicate", "out_of_order", "late", "stale",
            "outlier", "regate", "reset", "geometry")}
        self.hover_point = np.zeros(2)
        self.reset()

    # -- state ------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything measured (keeps the counters)."""
        self._x = np.zeros(2 * NX)
        self._P = np.diag(np.tile([100.0, 1.0, 25.0, 4.0, 1.0], 2))
        self._t: float | None = None
        self._last = {s: None for s in self._STREAMS}
        self._have = {"angle": False, "position": False}
        self._reject_run: dict[int, int] = {}
        self._u = np.zeros(2)

    @property
    def ready(self) -> bool:
        """True once both the swing angle and the position have been measured."""
        return self._have["angle"] and self._have["position"]

    @property
    def time(self) -> float | None:
        """Time [s] of the filter state (latest fused sample)."""
        return self._t

    def last_sample_time(self, stream: str) -> float | None:
        """Timestamp [s] of the latest accepted sample of ``stream``."""
        return self._last[stream]

    def set_input(self, u) -> None:
        """The commanded acceleration ``[u_x, u_y]`` [m/s^2] from now on (non-finite -> 0)."""
        u = np.asarray(u, dtype=float).reshape(2)
        self._u = np.where(np.isfinite(u), u, 0.0)

    def capture_hover_point(self) -> np.ndarray:
        """Make the current position estimate the origin of :meth:`predict`; returns it (2,) [m]."""
        self.hover_point = self._x[[_POS, NX + _POS]].copy()
        return self.hover_point.copy()

    def predict(self, t: float | None = None) -> np.ndarray:
        """The swing state at time ``t`` without changing the filter.

        Parameters
        ----------
        t : float, optional
            Time [s] on the source clock; default the filter time.  Earlier
            than the filter time means the filter time.

        Returns
        -------
        ndarray, shape (2, 4)
            Rows x and y, columns ``[pos - hover, phi, vel, phi_dot]``.
        """
        x = self._x
        if t is not None and self._t is not None and t - self._t >= 5e-4:
            F, G, _ = self._discrete(t - self._t)
            x = F @ x + G @ self._u
        out = x.reshape(2, NX)[:, :4].copy()
        out[:, 0] -= self.hover_point
        return out

    @property
    def disturbance(self) -> np.ndarray:
        """Estimated constant disturbance acceleration ``[d_x, d_y]`` [m/s^2]."""
        return self._x[[_DIST, NX + _DIST]].copy()

    @property
    def covariance(self) -> np.ndarray:
        """Filter covariance (10, 10) in the order of the module docstring."""
        return self._P.copy()

    # -- measurements -------------------------------------------------------------
    def update_attitude(self, t, phi_x, phi_y, phi_x_dot, phi_y_dot) -> bool:
        """Fuse swing angles [rad] and rates [rad/s] measured at time ``t`` [s]."""
        z = (phi_x, phi_y, phi_x_dot, phi_y_dot)
        idx = (_PHI, NX + _PHI, _RATE, NX + _RATE)
        c = self.config
        r = (c.sigma_phi ** 2,) * 2 + (c.sigma_rate ** 2,) * 2
        ok = self._fuse("attitude", t, z, idx, r)
        if ok:
            self._have["angle"] = True
        return ok

    def update_position(self, t, x, y, vx, vy) -> bool:
        """Fuse the suspension point's north/east position [m] and velocity [m/s]."""
        z = (x, y, vx, vy)
        idx = (_POS, NX + _POS, _VEL, NX + _VEL)
        c = self.config
        r = (c.sigma_pos ** 2,) * 2 + (c.sigma_vel ** 2,) * 2
        ok = self._fuse("position", t, z, idx, r)
        if ok:
            self._have["position"] = True
        return ok

    def update_payload(self, t, rel_ned, line_length: float | None = None, sigma_phi: float | None = None) -> bool:
        """Fuse a payload position relative to the suspension point.

        Parameters
        ----------
        t : float
            Sample time [s].
        rel_ned : array_like, shape (3,)
            Payload minus vehicle position in NED [m].
        line_length : float, optional
            Expected distance [m]; a sample off by more than half of it is
            dropped as impossible geometry (``counts['geometry']``).
        sigma_phi : float, optional
            Angle noise [rad] of this sample (default: ``config.sigma_phi``).
        """
        e = np.asarray(rel_ned, dtype=float).reshape(3)
        if not np.all(np.isfinite(e)):
            self.counts["nonfinite"] += 1
            return False
        dist = float(np.linalg.norm(e))
        if dist <= 0.0 or e[2] <= 0.0 or (line_length is not None and abs(dist - line_length) > 0.5 * line_length):
            self.counts["geometry"] += 1
            return False
        phi_x, phi_y = phi_from_rod_direction(e)
        s = self.config.sigma_phi if sigma_phi is None else sigma_phi
        ok = self._fuse("payload", t, (float(phi_x), float(phi_y)), (_PHI, NX + _PHI), (s * s, s * s))
        if ok:
            self._have["angle"] = True
        return ok

    def warm_up(self, max_interval: float = 0.1) -> None:
        """Compute the discretisations for every interval up to ``max_interval`` [s] now (1 ms grid),
        so the first occurrence of an interval in flight costs no matrix exponential."""
        for key in range(1, int(round(max_interval * 1e3)) + 1):
            self._discrete(key * 1e-3)

    # -- internals ----------------------------------------------------------------
    def _discrete(self, dt: float):
        # 1 ms bins: telemetry clocks are ms, and a prediction horizon off by < 0.5 ms moves the swing by
        # ~1e-4 rad at most; the matrix exponentials are then computed once per interval length, not per step.
        key = int(round(dt * 1e3))
        hit = self._cache.get(key)
        if hit is None:
            hit = discretize(self._A, self._B, self._Qc, max(key, 1) * 1e-3)
            self._cache[key] = hit
            if len(self._cache) > 2048:
                self._cache.popitem(last=False)
        return hit

    def _advance(self, t: float) -> None:
        if self._t is not None and t > self._t:
            F, G, Qd = self._discrete(t - self._t)
            self._x = F @ self._x + G @ self._u
            self._P = F @ self._P @ F.T + Qd
        self._t = t

    def _check_time(self, stream: str, t: float) -> bool:
        c = self.config
        last = self._last[stream]
        if last is not None:
            if t == last:
                self.counts["duplicate"] += 1
                return False
            if t < last:
                if last - t > c.reboot_jump:
                    self.counts["reset"] += 1
                    self.reset()
                    return True
                self.counts["out_of_order"] += 1
                return False
        if self._t is not None:
            if t - self._t > c.max_gap:
                self.counts["reset"] += 1
                hover = self.hover_point
                self.reset()
                self.hover_point = hover
            elif self._t - t > c.max_lag:
                self.counts["stale"] += 1
                return False
            elif t < self._t:
                self.counts["late"] += 1
        return True

    def _fuse(self, stream, t, z, idx, r) -> bool:
        try:
            t = float(t)
            z = [float(v) for v in z]
        except (TypeError, ValueError):
            self.counts["nonfinite"] += 1
            return False
        if not (math.isfinite(t) and all(math.isfinite(v) for v in z)):
            self.counts["nonfinite"] += 1
            return False
        if not self._check_time(stream, t):
            return False
        self._advance(max(t, self._t if self._t is not None else t))
        self._last[stream] = t
        first = not (self._have["angle"] if stream != "position" else self._have["position"])
        for zi, i, ri in zip(z, idx, r):
            if first:
                self._initialise(i, zi, ri)
            else:
                self._scalar_update(i, zi, ri)
        self.counts["accepted"] += 1
        return True

    def _initialise(self, i: int, z: float, r: float) -> None:
        self._P[i, :] = 0.0
        self._P[:, i] = 0.0
        self._P[i, i] = r
        self._x[i] = z

    def _scalar_update(self, i: int, z: float, r: float) -> None:
        P = self._P
        y = z - self._x[i]
        s = P[i, i] + r
        if y * y > self.config.gate ** 2 * s:
            run = self._reject_run.get(i, 0) + 1
            if run < self.config.gate_reset:
                self._reject_run[i] = run
                self.counts["outlier"] += 1
                return
            # The sensor keeps disagreeing: believe it, reopen the covariance.
            self.counts["regate"] += 1
            self._P = P = P + np.diag(np.tile([1.0, 0.1, 1.0, 1.0, 0.1], 2))
            s = P[i, i] + r
        self._reject_run[i] = 0
        k = P[:, i] / s
        self._x = self._x + k * y
        self._P = P - np.outer(k, P[i, :])

"""Step-response metrics of a swing-damping run: settling, overshoot, effort.

Pure numpy on sampled signals.  Settling uses "settles and stays" semantics:
the settling time is when the signal last *enters* the band and never leaves
it again before the end of the record (linearly interpolated between the last
sample outside and the first inside).  A signal still outside its band at the
last sample never settled: ``inf``.

Axis helpers take the per-axis state ``[pos, phi, vel, phi_dot]`` of
:mod:`companion.model` and the per-axis command ``u`` [m/s^2].
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = [
    "settling_time",
    "relative_band",
    "final_value",
    "overshoot",
    "peak_abs",
    "control_energy",
    "AxisMetrics",
    "axis_metrics",
    "trajectory_metrics",
    "worst_case",
]


def _as_series(t, signal):
    t = np.asarray(t, dtype=float).reshape(-1)
    s = np.asarray(signal, dtype=float).reshape(-1)
    if t.shape != s.shape:
        raise ValueError(f"t and signal must have the same length; got {t.size} and {s.size}")
    if t.size == 0:
        raise ValueError("empty signal")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    return t, s


def settling_time(t, signal, band: float, *, reference: float = 0.0) -> float:
    """Time after which ``|signal - reference| <= band`` for the rest of the record.

    Parameters
    ----------
    t : array_like, shape (T,)
        Strictly increasing times [s].
    signal : array_like, shape (T,)
    band : float
        Half-width of the band, in the signal's units (>= 0).
    reference : float
        Centre of the band (the final value, usually).

    Returns
    -------
    float
        Seconds from ``t[0]``: 0 if always inside, ``inf`` if outside at the
        last sample; otherwise the interpolated time of the last entry.
    """
    t, s = _as_series(t, signal)
    if not band >= 0 or not math.isfinite(band):
        raise ValueError(f"band must be a finite number >= 0; got {band!r}")
    err = np.abs(s - reference)
    outside = np.nonzero(~(err <= band))[0]  # NaN counts as outside
    if outside.size == 0:
        return 0.0
    i = int(outside[-1])
    if i == t.size - 1:
        return math.inf
    e0, e1 = err[i], err[i + 1]
    frac = (e0 - band) / (e0 - e1) if math.isfinite(e0) and e0 > e1 else 1.0
    return float(t[i] + frac * (t[i + 1] - t[i]) - t[0])


def relative_band(signal, fraction: float = 0.02, *, reference: float = 0.0) -> float:
    """``fraction`` of the initial amplitude ``|signal[0] - reference|``.

    Falls back to the peak ``max |signal - reference|`` when the signal starts
    at the reference (e.g. a swing excited by a disturbance, not an initial angle).
    """
    s = np.asarray(signal, dtype=float).reshape(-1)
    amp = abs(s[0] - reference)
    if amp == 0.0:
        amp = float(np.nanmax(np.abs(s - reference)))
    return fraction * amp


def final_value(t, signal, window: float = 1.0) -> float:
    """Mean of the signal over the last ``window`` seconds (the steady-state offset)."""
    t, s = _as_series(t, signal)
    if not window > 0:
        raise ValueError(f"window must be positive; got {window!r}")
    tail = t >= t[-1] - window
    return float(np.mean(s[tail]))


def overshoot(signal, final: float) -> float:
    """Largest excursion beyond ``final`` on the far side from the start [signal units].

    For a signal starting at its final value (e.g. the position when only the
    swing is disturbed) there is no "far side": the largest deviation
    ``max |signal - final|`` is returned instead.  Never negative.
    """
    s = np.asarray(signal, dtype=float).reshape(-1)
    start = s[0] - final
    if start == 0.0:
        return float(np.max(np.abs(s - final)))
    beyond = -np.sign(start) * (s - final)
    return float(max(0.0, np.max(beyond)))


def peak_abs(signal) -> float:
    """``max |signal|``."""
    return float(np.max(np.abs(np.asarray(signal, dtype=float))))


def control_energy(t, u) -> float:
    """``integral u^2 dt`` [(m/s^2)^2 s] of a zero-order-held command.

    ``u[k]`` is held from ``t[k]`` to ``t[k+1]`` (as :func:`companion.simulate.simulate`
    applies it); the last sample carries no duration.
    """
    t, u = _as_series(t, u)
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run: inf, reported as such
        return float(np.sum(u[:-1] ** 2 * np.diff(t)))


@dataclasses.dataclass(frozen=True)
class AxisMetrics:
    """Metrics of one axis of one run.  Times in s from the start; ``inf`` = never settled.

    Attributes
    ----------
    settling_time_phi : float
        Swing angle into ``phi_band_rel`` x its initial amplitude (2 %).
    settling_time_phi_abs : float
        Swing angle into the absolute band ``phi_band_abs`` [rad].
    settling_time_x : float
        Position into ``x_band_abs`` [m] around its final value.
    settling_time_x_rel : float
        Position into ``x_band_rel`` x its peak deviation around its final value.
    overshoot_x, peak_x : float
        [m], see :func:`overshoot`; ``peak_x`` = ``max |x|``.
    peak_phi : float
        [rad].
    peak_u : float
        ``max |u|`` [m/s^2].
    energy : float
        ``integral u^2 dt``.
    steady_state_x, steady_state_phi : float
        Means over the final window [m], [rad].
    """

    settling_time_phi: float
    settling_time_phi_abs: float
    settling_time_x: float
    settling_time_x_rel: float
    overshoot_x: float
    peak_x: float
    peak_phi: float
    peak_u: float
    energy: float
    steady_state_x: float
    steady_state_phi: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def axis_metrics(t, x_axis, u_axis, *, phi_band_rel: float = 0.02, phi_band_abs: float = 1e-3,
                 x_band_abs: float = 0.01, x_band_rel: float = 0.02, window: float = 1.0) -> AxisMetrics:
    """Metrics of one axis.

    Parameters
    ----------
    t : array_like, shape (T,)
    x_axis : array_like, shape (T, 4)
        ``[pos, phi, vel, phi_dot]`` per sample.
    u_axis : array_like, shape (T,)
        Command [m/s^2], zero-order held.
    phi_band_rel, phi_band_abs : float
        Swing bands: fraction of the initial amplitude, and [rad].  The angle
        settles around 0, its equilibrium under any constant disturbance.
    x_band_abs, x_band_rel : float
        Position bands around the final value: [m], and fraction of the peak
        deviation from it.
    window : float
        Final window for the steady-state values [s].
    """
    t = np.asarray(t, dtype=float)
    X = np.asarray(x_axis, dtype=float)
    if X.ndim != 2 or X.shape[1] != 4 or X.shape[0] != t.size:
        raise ValueError(f"x_axis must have shape ({t.size}, 4); got {X.shape}")
    pos, phi = X[:, 0], X[:, 1]
    x_final = final_value(t, pos, window)
    x_peak_dev = float(np.max(np.abs(pos - x_final)))
    return AxisMetrics(
        settling_time_phi=settling_time(t, phi, relative_band(phi, phi_band_rel)),
        settling_time_phi_abs=settling_time(t, phi, phi_band_abs),
        settling_time_x=settling_time(t, pos, x_band_abs, reference=x_final),
        settling_time_x_rel=settling_time(t, pos, x_band_rel * x_peak_dev, reference=x_final),
        overshoot_x=overshoot(pos, x_final),
        peak_x=peak_abs(pos),
        peak_phi=peak_abs(phi),
        peak_u=peak_abs(u_axis),
        energy=control_energy(t, u_axis),
        steady_state_x=x_final,
        steady_state_phi=final_value(t, phi, window),
    )


def trajectory_metrics(traj, index: int = 0, **bands) -> dict[str, AxisMetrics]:
    """Per-axis metrics of trajectory ``index`` of a :class:`companion.simulate.Trajectory`.

    Returns ``{"x": AxisMetrics, "y": AxisMetrics}``; ``bands`` go to :func:`axis_metrics`.
    """
    t = traj.t
    x = traj.x[:, index]
    u = traj.u[:, index]
    return {axis: axis_metrics(t, x[:, 4 * i:4 * i + 4], u[:, i], **bands) for i, axis in enumerate(("x", "y"))}


def worst_case(per_axis: dict[str, AxisMetrics]) -> dict:
    """Both axes in one: the later settling, larger peaks, summed energy.

    Steady-state values are per axis and are left out.
    """
    ms = list(per_axis.values())
    out = {}
    for f in dataclasses.fields(AxisMetrics):
        if f.name.startswith("steady_state"):
            continue
        vals = [getattr(m, f.name) for m in ms]
        out[f.name] = float(sum(vals)) if f.name == "energy" else float(max(vals))
    return out

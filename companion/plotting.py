"""Plots of pendulum responses: the paper's Figures 4, 11, 12 and a generic one.

The only module of the analysis side that writes files.  Matplotlib runs on
the Agg backend (no display needed); each PNG is written to a temporary file
beside its target and moved into place, so a plot is never half-written.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (backend first)
import numpy as np  # noqa: E402

from .analysis import PAPER_DISTURBANCE, PAPER_X0, initial_state  # noqa: E402
from .model import PendulumModel  # noqa: E402
from .simulate import Trajectory, simulate  # noqa: E402

__all__ = ["save_figure", "plot_response", "figure4", "figure11", "figure12"]


def save_figure(fig, path: str | os.PathLike, dpi: int = 120) -> Path:
    """Save ``fig`` as PNG atomically and close it; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    finally:
        plt.close(fig)
    return path


def _axis_panels(traj: Trajectory, axis: int, index: int, show_u: bool):
    """(label, unit, series) for position, angle and (optionally) command of one axis."""
    x = traj.x[:, index, 4 * axis:4 * axis + 4]
    name = "xy"[axis]
    panels = [(f"{name} [m]", x[:, 0]), (f"phi_{name} [rad]", x[:, 1])]
    if show_u:
        panels.append((f"u_{name} [m/s^2]", traj.u[:, index, axis]))
    return panels


def plot_response(traj: Trajectory, path, *, title: str = "", index: int = 0, axes=("x",),
                  show_u: bool | None = None, labels: dict | None = None, overlays=()) -> Path:
    """Position, swing angle (and command) against time; one column per axis.

    Parameters
    ----------
    traj : Trajectory
        Trajectory ``index`` of the batch is drawn.
    path : path-like
        PNG file to write.
    axes : sequence of "x", "y"
    show_u : bool, optional
        Draw the command panel; default: when the command is not all zero.
    labels : dict, optional
        ``{"main": legend label}`` for the trajectory.
    overlays : sequence of (Trajectory, label)
        Other runs drawn on the same panels (e.g. linear vs nonlinear).
    """
    if show_u is None:
        show_u = bool(np.any(traj.u[:, index] != 0))
    cols = [("xy".index(a)) for a in axes]
    nrows = 3 if show_u else 2
    fig, grid = plt.subplots(nrows, len(cols), figsize=(6.4 * len(cols), 2.3 * nrows + 0.8),
                             sharex=True, squeeze=False)
    main_label = (labels or {}).get("main")
    for c, axis in enumerate(cols):
        runs = [(traj, main_label)] + list(overlays)
        for k, (tr, lab) in enumerate(runs):
            for r, (ylabel, series) in enumerate(_axis_panels(tr, axis, index if tr is traj else 0, show_u)):
                ax = grid[r, c]
                ax.plot(tr.t, series, lw=1.4 if k == 0 else 1.0, ls="-" if k == 0 else "--", label=lab)
                ax.set_ylabel(ylabel)
                ax.grid(True, alpha=0.3)
                ax.axhline(0.0, color="k", lw=0.5)
        grid[-1, c].set_xlabel("t [s]")
        if main_label or overlays:
            grid[0, c].legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def figure4(model: PendulumModel, path, *, duration: float = 30.0, dt: float = 0.01,
            x0=PAPER_X0, nonlinear: bool = False) -> Path:
    """Figure 4: zero-input (open-loop) response from ``phi_x = 0.05`` rad."""
    traj = simulate(model, initial_state(x0), None, duration=duration, dt=dt, linear=not nonlinear)
    kind = "nonlinear" if nonlinear else "eq. 9"
    return plot_response(traj, path, show_u=False,
                         title=f"Figure 4: zero-input response without control ({kind}, phi0 = {x0[1]} rad)")


def _closed_loop_figure(model, K, path, title, *, duration, dt, x0, disturbance):
    x0_8 = initial_state(x0)
    d = np.array([disturbance, 0.0])
    lin = simulate(model, x0_8, K, duration=duration, dt=dt, disturbance=d, linear=True)
    nl = simulate(model, x0_8, K, duration=duration, dt=dt, disturbance=d, linear=False)
    return plot_response(lin, path, title=title, show_u=True, labels={"main": "eq. 9 (linear)"},
                         overlays=[(nl, "nonlinear")])


def figure11(model: PendulumModel, K, path, *, duration: float = 10.0, dt: float = 0.01, x0=PAPER_X0) -> Path:
    """Figure 11: closed-loop response under ``u = -K x`` from ``phi_x = 0.05`` rad."""
    return _closed_loop_figure(model, K, path, "Figure 11: response with the ABC-LQR controller (Table IV K)",
                               duration=duration, dt=dt, x0=x0, disturbance=0.0)


def figure12(model: PendulumModel, K, path, *, duration: float = 10.0, dt: float = 0.01, x0=PAPER_X0,
             disturbance: float = PAPER_DISTURBANCE) -> Path:
    """Figure 12: as Figure 11 with a constant disturbance acceleration [m/s^2] on x."""
    return _closed_loop_figure(model, K, path,
                               f"Figure 12: response with a constant {disturbance} m/s^2 disturbance",
                               duration=duration, dt=dt, x0=x0, disturbance=disturbance)

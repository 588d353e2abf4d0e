"""Particle swarm minimization with Table III's settings (the paper's baseline).

Update, for each particle and dimension (``r1, r2 ~ U(0, 1)`` fresh each time)::

    v <- chi * (v + c1 r1 (p_best - x) + c2 r2 (g_best - x))
    x <- x + v

How Table III's "constriction factor k = 0.45" is applied: as Clerc and
Kennedy's constriction coefficient ``chi``, multiplying the *whole* velocity
update (inertia and both attraction terms), not as an inertia weight on ``v``
alone.  Clerc's formula ``chi = 2 / |2 - c - sqrt(c^2 - 4c)|`` needs
``c = c1 + c2 > 4`` and is undefined for Table III's 3.1, so 0.45 must be a
chosen number; read as an inertia weight ``w = 0.45`` with ``c = 3.1`` the
swarm would sit outside the first-order stability region ``c < 2 (1 + w)``,
whereas the constriction reading (effective inertia 0.45, effective
``c = 1.395 < 2.9``) converges.  That is the reading used here.

Boundaries: a particle that leaves the box is put back on the violated face
and that velocity component is zeroed (an absorbing wall), so every evaluated
point is inside the bounds.  Velocities are also clamped to one box width per
dimension.  Initial positions are uniform in the box; initial velocities
uniform in +-10 % of the box width.

Evaluations: ``n_particles`` at initialisation and ``n_particles`` per
iteration, ``nfev = n_particles * (1 + maxiter)`` without a budget cap.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .result import Evaluator, TuneResult, call_callback, check_bounds, check_positive_int, make_rng

__all__ = ["pso_minimize"]


def pso_minimize(
    fun: Callable,
    bounds,
    *,
    n_particles: int = 20,
    c1: float = 1.8,
    c2: float = 1.3,
    constriction: float = 0.45,
    maxiter: int = 20,
    seed=None,
    vectorized: bool = False,
    callback: Callable | None = None,
    workers=1,
    maxfev: int | None = None,
) -> TuneResult:
    """Minimize ``fun`` over a box with a constricted particle swarm.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> float`` with ``x`` (D,); with ``vectorized=True``
        ``fun(X) -> (S,)`` with ``X`` (S, D), one particle per row.
    bounds : sequence of (low, high), or scipy.optimize.Bounds
    n_particles : int
        Swarm size (Table III: 20).
    c1, c2 : float
        Cognitive and social learning coefficients (Table III: 1.8 / 1.3).
    constriction : float
        ``chi`` in (0, 1] multiplying the whole velocity update (Table III: 0.45).
    maxiter : int
        Iterations after the initial swarm (Table III: 20).
    seed, vectorized, callback, workers, maxfev
        As in :func:`companion.tuning.abc.abc_minimize`.

    Returns
    -------
    TuneResult
        ``population`` holds the final particle positions and
        ``population_fun`` their costs.
    """
    lo, hi = check_bounds(bounds)
    n_particles = check_positive_int("n_particles", n_particles, minimum=2)
    maxiter = check_positive_int("maxiter", maxiter, minimum=0)
    for name, value in (("c1", c1), ("c2", c2)):
        if not (np.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a finite number >= 0; got {value!r}")
    if not (np.isfinite(constriction) and 0 < constriction <= 1):
        raise ValueError(f"constriction must be in (0, 1]; got {constriction!r}")
    rng = make_rng(seed)
    d = len(lo)
    width = hi - lo
    ev = Evaluator(fun, vectorized=vectorized, workers=workers, maxfev=maxfev)
    try:
        X = lo + rng.random((n_particles, d)) * width
        V = rng.uniform(-0.1, 0.1, (n_particles, d)) * width
        f = ev(X)
        if len(f) < n_particles:
            raise ValueError(f"maxfev={maxfev} does not cover the initial swarm of {n_particles}")
        P, fp = X.copy(), f.copy()
        nit, message = 0, f"maximum number of iterations ({maxiter}) reached"
        for nit in range(1, maxiter + 1):
            g = P[np.argmin(fp)]
            r1, r2 = rng.random((n_particles, d)), rng.random((n_particles, d))
            V = constriction * (V + c1 * r1 * (P - X) + c2 * r2 * (g - X))
            V = np.clip(V, -width, width)
            X_prev = X
            X = X + V
            outside = (X < lo) | (X > hi)
            X = np.clip(X, lo, hi)
            V[outside] = 0.0
            f_new = ev(X)
            m = len(f_new)
            X[m:] = X_prev[m:]  # particles the budget did not reach stay where they were evaluated
            f = np.concatenate([f_new, f[m:]])
            better = np.zeros(n_particles, dtype=bool)
            better[:m] = f_new < fp[:m]
            P[better], fp[better] = X[better], f[better]
            if ev.exhausted:
                message = f"evaluation budget (maxfev={ev.maxfev}) reached"
                break
            if call_callback(callback, ev, nit):
                message = "stopped by the callback"
                break
        return ev.result(nit=nit, message=message, population=X, population_fun=f)
    finally:
        ev.close()

"""Artificial bee colony (ABC) minimization, as in Sun & Duan's steps 1-7 (Karaboga's ABC).

Algorithm (paper's notation; ``N_s = colony_size``, ``N_e = N_u = N_s / 2``)

1. Draw ``N_s`` points uniformly in the bounds (eq. 10), evaluate them all and
   keep the best ``N_e`` as the employed bees' food sources.
2. Employed phase: each source ``X_i`` proposes ``V_i = X_i`` except on one
   random dimension ``j``: ``V_i^j = X_i^j + phi (X_i^j - X_k^j)`` with a random
   partner ``k != i`` and ``phi ~ U(-1, 1)`` (eq. 11).
3. Greedy selection (eq. 12): ``V_i`` replaces ``X_i`` when its fitness is at
   least as good; otherwise the source's trial counter grows by one.
4. Each of the ``N_u`` onlookers picks a source with probability
   ``fit_i / sum(fit)`` (eq. 13), where ``fit = 1 / (1 + c)`` for a cost
   ``c >= 0`` and ``1 + |c|`` for ``c < 0`` (Karaboga's fitness of a cost).
5. Each onlooker searches around its source as in step 2, with greedy
   selection as in step 3 (several onlookers may improve the same source in turn).
6. Scouts (eq. 14): every source whose trial counter has reached ``limit``
   is replaced by a fresh uniform draw (its counter reset).  The new source is
   evaluated in the next cycle's employed batch (or alone after the last
   cycle): the neighbour search needs positions only, so this is the same
   algorithm with one batch fewer per cycle.
7. Repeat from 2 for ``maxiter`` cycles; the best point ever evaluated is kept.

Each phase proposes all its candidates from the population as it stands at
the start of the phase, so a phase is one batch: one call of a vectorized
``fun``.  Candidates that leave the bounds are clipped onto them (Karaboga's
reference implementation does the same).

A source still awaiting its evaluation (a scout cut off by ``maxfev``) has
cost ``inf`` in ``population_fun``.

Evaluations per cycle: ``N_e + N_u`` plus one per scout; ``nfev`` counts every
one, including the ``N_s`` of the initialisation.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .result import Evaluator, TuneResult, call_callback, check_bounds, check_positive_int, make_rng

__all__ = ["abc_minimize", "fitness_of_cost"]


def fitness_of_cost(cost) -> np.ndarray:
    """Karaboga's fitness of a cost: ``1 / (1 + c)`` for ``c >= 0``, ``1 + |c|`` below.

    Infinite costs get fitness 0 (never chosen by an onlooker while a finite
    source exists).
    """
    c = np.asarray(cost, dtype=float)
    with np.errstate(divide="ignore", over="ignore"):
        fit = np.where(c >= 0, 1.0 / (1.0 + np.abs(c)), 1.0 + np.abs(c))
    return np.where(np.isfinite(c), fit, 0.0)


def _neighbours(X: np.ndarray, sources: np.ndarray, lo, hi, rng) -> np.ndarray:
    """Eq. 11 for each index in ``sources``: one random dimension, one random partner."""
    n_e, d = X.shape
    V = X[sources].copy()
    j = rng.integers(0, d, size=len(sources))
    # A partner k != i, uniform over the other n_e - 1 sources.
    k = rng.integers(0, n_e - 1, size=len(sources))
    k = k + (k >= sources)
    phi = rng.uniform(-1.0, 1.0, size=len(sources))
    rows = np.arange(len(sources))
    V[rows, j] = X[sources, j] + phi * (X[sources, j] - X[k, j])
    return np.clip(V, lo, hi)


def abc_minimize(
    fun: Callable,
    bounds,
    *,
    colony_size: int = 20,
    limit: int = 5,
    maxiter: int = 20,
    seed=None,
    vectorized: bool = False,
    callback: Callable | None = None,
    workers=1,
    maxfev: int | None = None,
) -> TuneResult:
    """Minimize ``fun`` over a box with the artificial bee colony algorithm.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> float`` with ``x`` of shape (D,); with ``vectorized=True``
        ``fun(X) -> (S,)`` with ``X`` of shape (S, D), one candidate per row.
    bounds : sequence of (low, high), or scipy.optimize.Bounds
        The search box, D pairs (Table II: 0.1 to 100).
    colony_size : int
        ``N_s``, an even number >= 4: ``N_s / 2`` employed bees and as many
        onlookers (Table II: 20).
    limit : int
        Failed trials after which a source is abandoned (Table II: 5).
    maxiter : int
        Cycles (Table II: 20).
    seed : None, int or numpy.random.Generator
    vectorized : bool
        Hand each phase's whole batch to ``fun``.
    callback : callable, optional
        ``callback(intermediate_result)`` after each cycle; return True (or
        raise StopIteration) to stop.
    workers : int or map-like callable
        Parallel evaluation for non-vectorized ``fun`` (see
        :mod:`companion.tuning.result`).
    maxfev : int, optional
        Hard cap on evaluations: the run stops once it is reached (the last
        batch is cut short), so ``nfev <= maxfev``.

    Returns
    -------
    TuneResult
        ``population`` holds the final ``N_e`` food sources.
    """
    lo, hi = check_bounds(bounds)
    colony_size = check_positive_int("colony_size", colony_size, minimum=4)
    if colony_size % 2:
        raise ValueError(f"colony_size must be even (employed + onlookers, equally many); got {colony_size}")
    limit = check_positive_int("limit", limit)
    maxiter = check_positive_int("maxiter", maxiter, minimum=0)
    rng = make_rng(seed)
    n_e = colony_size // 2
    d = len(lo)
    ev = Evaluator(fun, vectorized=vectorized, workers=workers, maxfev=maxfev)
    try:
        # Step 1: N_s random solutions (eq. 10); the best N_e become the food sources.
        X0 = lo + rng.random((colony_size, d)) * (hi - lo)
        f0 = ev(X0)
        if len(f0) < n_e:
            raise ValueError(f"maxfev={maxfev} does not cover the initial colony of {colony_size}")
        keep = np.argsort(f0, kind="stable")[:n_e]
        X, f = X0[keep].copy(), f0[keep].copy()
        trials = np.zeros(n_e, dtype=int)
        nit, message = 0, f"maximum number of iterations ({maxiter}) reached"

        def greedy(sources, V, fv):
            for i, v, c in zip(sources, V, fv):  # in order: repeated sources improve in turn
                if c <= f[i]:  # eq. 12: accept when fitness is not worse
                    X[i], f[i], trials[i] = v, c, 0
                else:
                    trials[i] += 1

        pending = np.empty(0, dtype=int)  # scouts placed but not yet evaluated
        for nit in range(1, maxiter + 1):
            # Steps 2-3: employed bees.  Last cycle's scouts are evaluated in the same
            # batch: a neighbour needs only positions, so this equals evaluating them first.
            sources = np.arange(n_e)
            V = _neighbours(X, sources, lo, hi, rng)
            fv = ev(np.vstack([X[pending], V]))
            n_p = min(len(pending), len(fv))
            f[pending[:n_p]] = fv[:n_p]
            pending, fv = pending[n_p:], fv[n_p:]
            greedy(sources[: len(fv)], V, fv)
            # Steps 4-5: onlookers, fitness-proportional (eq. 13).
            if not ev.exhausted:
                fit = fitness_of_cost(f)
                p = fit / fit.sum() if fit.sum() > 0 else np.full(n_e, 1.0 / n_e)
                sources = rng.choice(n_e, size=colony_size - n_e, p=p)
                V = _neighbours(X, sources, lo, hi, rng)
                fv = ev(V)
                greedy(sources[: len(fv)], V, fv)
            if ev.exhausted:
                message = f"evaluation budget (maxfev={ev.maxfev}) reached"
                break
            # Step 6: scouts (eq. 14), evaluated with the next employed batch.
            scouts = np.nonzero(trials >= limit)[0]
            if len(scouts):
                X[scouts] = lo + rng.random((len(scouts), d)) * (hi - lo)
                f[scouts], trials[scouts] = np.inf, 0
                pending = scouts
            if call_callback(callback, ev, nit):
                message = "stopped by the callback"
                break
        if len(pending) and not ev.exhausted:
            fs = ev(X[pending])
            f[pending[: len(fs)]] = fs
        return ev.result(nit=nit, message=message, population=X, population_fun=f)
    finally:
        ev.close()

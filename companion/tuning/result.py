"""The record both optimizers return, and the plumbing they share.

:class:`TuneResult` mirrors :class:`scipy.optimize.OptimizeResult` (``x, fun,
nfev, nit, message, success``) and adds the best-so-far history per
evaluation, which is what the optimizer comparison plots.

Shared conventions of :func:`~companion.tuning.abc.abc_minimize` and
:func:`~companion.tuning.pso.pso_minimize`:

* ``fun(x)`` takes ``x`` of shape (D,) and returns a float.  With
  ``vectorized=True`` it takes the whole batch ``X`` of shape **(S, D)** (one
  candidate per row) and returns shape (S,).  Note that this is the transpose
  of :func:`scipy.optimize.differential_evolution`'s ``(D, S)``: rows as
  candidates match :func:`companion.simulate.simulate`'s batch axis.
* A non-finite cost (NaN, inf) is treated as ``+inf``: it never becomes the
  best, and the candidate is rejected by every comparison.
* ``workers`` is an int (a :class:`multiprocessing.Pool` of that many
  processes when > 1, ``-1`` for all CPUs; ``fun`` must then be picklable) or
  a map-like callable ``workers(fun, iterable)``, as in scipy.  It cannot be
  combined with ``vectorized=True`` (the batch already goes to ``fun``).
* ``seed`` is ``None``, an int or a :class:`numpy.random.Generator`; the same
  int gives the same result, whatever ``vectorized`` and ``workers`` are.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
from typing import Callable

import numpy as np

__all__ = ["TuneResult", "Evaluator", "check_bounds", "make_rng", "call_callback", "check_positive_int"]


@dataclasses.dataclass
class TuneResult:
    """Outcome of an optimization run.

    Attributes
    ----------
    x : ndarray, shape (D,)
        Best point found.
    fun : float
        Its cost.
    nfev : int
        Number of evaluations of ``fun`` (rows, when vectorized).
    nit : int
        Completed iterations (cycles).
    message : str
    success : bool
        True when the run ended normally (iteration limit or budget reached,
        or stopped by the callback) with a finite best cost.
    history_nfev : ndarray of int, shape (nfev,)
        ``1, 2, ..., nfev``.
    history_fun : ndarray, shape (nfev,)
        Best cost seen after each evaluation (non-increasing).
    population : ndarray, shape (P, D)
        Final population (food sources, or particle positions).
    population_fun : ndarray, shape (P,)
        Their costs.
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    message: str
    success: bool
    history_nfev: np.ndarray
    history_fun: np.ndarray
    population: np.ndarray
    population_fun: np.ndarray

    def __getitem__(self, key):  # dict-style access, as OptimizeResult allows
        return getattr(self, key)


def make_rng(seed) -> np.random.Generator:
    """A Generator from ``None``, an int or a Generator (used as is)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be None, an int or a numpy Generator; got {type(seed).__name__}")
    return np.random.default_rng(seed)


def check_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    """``(lower, upper)`` arrays of shape (D,) from a sequence of ``(lo, hi)`` pairs
    or an object with ``lb``/``ub`` (:class:`scipy.optimize.Bounds`)."""
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):
        lo = np.atleast_1d(np.asarray(bounds.lb, dtype=float))
        hi = np.atleast_1d(np.asarray(bounds.ub, dtype=float))
    else:
        try:
            b = np.asarray(bounds, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("bounds must be a sequence of (low, high) pairs") from None
        if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] == 0:
            raise ValueError(f"bounds must be a sequence of (low, high) pairs; got shape {b.shape}")
        lo, hi = b[:, 0], b[:, 1]
    if lo.shape != hi.shape:
        raise ValueError("lower and upper bounds differ in length")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("bounds must be finite")
    if np.any(hi <= lo):
        bad = int(np.nonzero(hi <= lo)[0][0])
        raise ValueError(f"bounds[{bad}]: low {lo[bad]} must be below high {hi[bad]}")
    return lo, hi


def check_positive_int(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


class Evaluator:
    """Counts evaluations, keeps the best-so-far history and enforces ``maxfev``.

    Call it with a batch ``X`` (S, D); it returns the costs (S',), where
    ``S' < S`` only when the budget runs out (the first ``S'`` rows are evaluated).
    """

    def __init__(self, fun: Callable, *, vectorized: bool, workers, maxfev: int | None):
        if vectorized and not (isinstance(workers, (int, np.integer)) and workers == 1):
            raise ValueError("workers cannot be combined with vectorized=True: fun already gets the whole batch")
        self.fun = fun
        self.vectorized = bool(vectorized)
        self.maxfev = None if maxfev is None else check_positive_int("maxfev", maxfev)
        self._pool = None
        if callable(workers):
            self._map = workers
        else:
            if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or (workers < 1 and workers != -1):
                raise ValueError(f"workers must be an int >= 1, -1 (all CPUs) or a map-like callable; got {workers!r}")
            n = (os.cpu_count() or 1) if workers == -1 else int(workers)
            if n > 1:
                self._pool = multiprocessing.get_context("spawn" if os.name == "nt" else "fork").Pool(n)
                self._map = self._pool.map
            else:
                self._map = lambda f, it: list(map(f, it))
        self.nfev = 0
        self.best_x: np.ndarray | None = None
        self.best_fun = np.inf
        self._history: list[float] = []

    @property
    def remaining(self) -> float:
        return np.inf if self.maxfev is None else self.maxfev - self.nfev

    @property
    def exhausted(self) -> bool:
        return self.remaining <= 0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if np.isfinite(self.remaining):
            X = X[: int(self.remaining)]
        if len(X) == 0:
            return np.empty(0)
        if self.vectorized:
            f = np.asarray(self.fun(X.copy()), dtype=float)
            if f.shape != (len(X),):
                raise ValueError(f"vectorized fun must return shape ({len(X)},) for a batch of {len(X)}; got {f.shape}")
        else:
            f = np.array([float(np.asarray(v, dtype=float).reshape(())) for v in self._map(self.fun, list(X.copy()))])
        f = np.where(np.isfinite(f), f, np.inf)
        self.nfev += len(X)
        for i, fi in enumerate(f):
            if fi < self.best_fun or self.best_x is None:
                self.best_fun, self.best_x = float(fi), X[i].copy()
            self._history.append(self.best_fun)
        return f

    def result(self, *, nit: int, message: str, population, population_fun) -> TuneResult:
        return TuneResult(
            x=self.best_x.copy(), fun=float(self.best_fun), nfev=self.nfev, nit=nit, message=message,
            success=bool(np.isfinite(self.best_fun)),
            history_nfev=np.arange(1, self.nfev + 1), history_fun=np.array(self._history),
            population=np.array(population, dtype=float), population_fun=np.array(population_fun, dtype=float),
        )

    def close(self):
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None


def call_callback(callback, evaluator: Evaluator, nit: int) -> bool:
    """Call ``callback(intermediate)`` with a partial :class:`TuneResult`; True means stop.

    Like scipy, a callback stops the run by returning True or raising StopIteration.
    """
    if callback is None:
        return False
    partial = TuneResult(
        x=evaluator.best_x.copy(), fun=float(evaluator.best_fun), nfev=evaluator.nfev, nit=nit,
        message="in progress", success=True, history_nfev=np.arange(1, evaluator.nfev + 1),
        history_fun=np.array(evaluator._history), population=np.empty((0, len(evaluator.best_x))),
        population_fun=np.empty(0),
    )
    try:
        return bool(callback(partial))
    except StopIteration:
        return True

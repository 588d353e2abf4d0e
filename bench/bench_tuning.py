"""Tuning speed: objective evaluations per second (batched) and a full Table II ABC run.

Prints, for the ``settle`` objective (paper space, D = 2):

* evaluations/s when a batch of 10 (one ABC phase) and of 100 candidates goes
  through one ``simulate`` call, with OpenBLAS's default threads and with one
  thread (what ``tune`` uses, see ``companion/tuning/blas.py``);
* the wall time of a full Table II ABC run (20 bees, limit 5, 20 cycles) on
  ``settle`` (target < 2 s), and of the same run with ``--space full``;
* evaluations/s of ``robust`` (10 model variations per candidate).

Usage: ``.venv/bin/python bench/bench_tuning.py``
"""

from __future__ import annotations

import time

import numpy as np

from companion.tuning import abc_minimize, pso_minimize
from companion.tuning.blas import limit_blas_threads
from companion.tuning.objectives import load_objective


def rate(objective, batch: int, repeats: int) -> float:
    rng = np.random.default_rng(0)
    lo, hi = np.array(objective.space.bounds).T
    X = lo + rng.random((batch, objective.space.dim)) * (hi - lo)
    objective(X)  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeats):
        objective(X)
    return batch * repeats / (time.perf_counter() - t0)


def abc_wall(objective, seed: int = 1) -> tuple[float, int]:
    t0 = time.perf_counter()
    res = abc_minimize(objective, objective.space.bounds, seed=seed, vectorized=True)
    return time.perf_counter() - t0, res.nfev


def main() -> None:
    settle = load_objective("settle", "paper")
    print(f"settle, paper space: {rate(settle, 10, 5):8.0f} eval/s (batch 10, default BLAS threads)")
    wall, nfev = abc_wall(settle)
    print(f"Table II ABC run, default BLAS threads: {wall:.2f} s for {nfev} evaluations")
    changed = limit_blas_threads(1)
    print(f"-- OpenBLAS limited to 1 thread in {len(changed)} libraries --")
    for batch, repeats in ((10, 10), (100, 3)):
        print(f"settle, paper space: {rate(settle, batch, repeats):8.0f} eval/s (batch {batch})")
    walls = [abc_wall(settle, seed) for seed in (1, 2, 3)]
    print(f"Table II ABC run on settle (paper space): median {np.median([w for w, _ in walls]):.2f} s "
          f"over 3 seeds ({walls[0][1]} evaluations)   target < 2 s")
    full = load_objective("settle", "full")
    wall, nfev = abc_wall(full)
    print(f"Table II ABC run on settle (full space):  {wall:.2f} s ({nfev} evaluations)")
    t0 = time.perf_counter()
    res = pso_minimize(settle, settle.space.bounds, seed=1, vectorized=True)
    print(f"Table III PSO run on settle (paper space): {time.perf_counter() - t0:.2f} s ({res.nfev} evaluations)")
    robust = load_objective("robust", "paper")
    print(f"robust ({len(robust.cases)} variations x {len(robust.scenarios)} scenarios): "
          f"{rate(robust, 10, 3):8.1f} eval/s (batch 10)")


if __name__ == "__main__":
    main()

"""How often does a Table II ABC run on ``settle`` meet the acceptance targets?

For seeds 0..N-1 (default 30) in the paper (D = 2) and full (D = 5) spaces,
runs ``tune``'s optimizer and prints the settling time into 1 mrad of each
result (nonlinear model, |u| <= 0.78 m/s^2, ``closed_loop_report``), counted
as ``inf`` when the position, clamp or delay-margin limits are broken, and
how many seeds meet 2.4 s (D = 2) / 1.8 s (full) and beat Table IV (2.84 s).

Usage: ``.venv/bin/python bench/bench_tuning_seeds.py [N]``
"""

from __future__ import annotations

import sys

import numpy as np

from companion.commands.tune import tune
from companion.tuning.blas import limit_blas_threads
from companion.tuning.objectives import closed_loop_report, load_objective

TARGETS = {"paper": 2.4, "full": 1.8}
TABLE_IV_SETTLING = 2.84


def settling_of_seed(objective, seed: int) -> float:
    res, _ = tune("abc", objective, seed=seed)
    K, ok = objective.gains(res.x)
    rep = closed_loop_report(objective.model, K[0])
    within = (rep["position_excursion"] <= 0.05 and rep["position_after"] <= 0.01
              and rep["delay_margin"] >= 0.1 and rep["peak_u"] <= 0.78 + 1e-12)
    return rep["settling_time"] if ok[0] and within else np.inf


def main(n: int) -> None:
    limit_blas_threads(1)
    for space, target in TARGETS.items():
        objective = load_objective("settle", space)
        ts = np.array([settling_of_seed(objective, s) for s in range(n)])
        print(f"{space:5s} seeds 0..{n - 1}: settling median {np.median(ts):.3f} s, range {ts.min():.3f}-{ts.max():.3f} s;"
              f" <= {target} s: {(ts <= target).sum()}/{n}; beat Table IV ({TABLE_IV_SETTLING} s):"
              f" {(ts < TABLE_IV_SETTLING).sum()}/{n}")
        print("      " + " ".join(f"{v:.2f}" for v in ts))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 30)

"""Speed of the model: one 10-s closed-loop nonlinear run, a batch of 1000, one LQR design.

Prints best-of-N wall times.  Target (issue 2): the batch of 1000 trajectories
of 10 s at dt = 0.01 s in under 1 s on this machine.

    .venv/bin/python bench/bench_model.py [--repeats N] [--batch N] [--plot FILE]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from companion.design import lqr
from companion.model import load_model
from companion.simulate import simulate

TARGET_BATCH_S = 1.0
TABLE_IV_Q = [7.4158, 20.2363, 0, 0]


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--plot", default="out/bench_model.png",
                    help="PNG of batch time against batch size (default out/bench_model.png; '' for none)")
    args = ap.parse_args(argv)
    repeats = max(1, min(args.repeats, 50))

    model = load_model()
    design = lqr(model, TABLE_IV_Q, 0.1)
    rng = np.random.default_rng(0)
    x0_one = np.array([0, 0.05, 0, 0, 0, -0.03, 0, 0.0])
    x0_batch = np.zeros((args.batch, 8))
    x0_batch[:, [1, 5]] = rng.uniform(-0.1, 0.1, (args.batch, 2))
    gains = design.K[None, :] * rng.uniform(0.8, 1.2, (args.batch, 4))  # a colony of gain rows

    t_one = best_of(lambda: simulate(model, x0_one, design.K, duration=10.0, dt=0.01), repeats)
    t_batch = best_of(lambda: simulate(model, x0_batch, gains, duration=10.0, dt=0.01), repeats)
    t_lqr = best_of(lambda: lqr(model, TABLE_IV_Q, 0.1), max(repeats, 20))

    print(f"cpus available            {os.cpu_count()}")
    print(f"one 10-s nonlinear run    {t_one * 1e3:8.1f} ms  (dt 0.01 s, 1000 RK4 steps, best of {repeats})")
    print(f"batch of {args.batch} x 10 s      {t_batch * 1e3:8.1f} ms  ({t_batch / args.batch * 1e6:.0f} us/trajectory)")
    print(f"batch / 1 s target        {t_batch / TARGET_BATCH_S:8.2f}   ({'meets' if t_batch < TARGET_BATCH_S else 'MISSES'} target)")
    print(f"one LQR design            {t_lqr * 1e3:8.2f} ms  (python-control, best of {max(repeats, 20)})")

    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from companion.plotting import save_figure

        sizes = [1, 10, 100, 300, 1000, 3000]
        ts = []
        for n in sizes:
            x0 = np.repeat(x0_one[None], n, axis=0)
            ts.append(best_of(lambda: simulate(model, x0, design.K, duration=10.0, dt=0.01), 2))
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.loglog(sizes, ts, "o-")
        ax.axhline(TARGET_BATCH_S, ls="--", color="r", label="1 s target")
        ax.set_xlabel("trajectories in batch")
        ax.set_ylabel("wall time for 10 s simulated [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        print(f"wrote {save_figure(fig, args.plot)}")
        for n, t in zip(sizes, ts):
            print(f"  batch {n:5d}: {t * 1e3:8.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

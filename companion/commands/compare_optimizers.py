"""``pendulum-companion compare-optimizers``: Figure 10 again, over many seeds, at one budget.

    pendulum-companion compare-optimizers [--seeds 30] [--budget NFEV]
        [--objective settle|paper|robust|FILE] [--space paper|full]
        [--plot FILE] [--response-plot FILE] [--json]

Runs ABC (Table II), PSO (Table III) and :func:`scipy.optimize.differential_evolution`
(population 20, ``polish=False``, evaluations counted by a wrapper and cut at
the budget) on the same objective, each with seeds ``0 .. seeds-1`` and the
same evaluation budget (default 420 = Table II's 20 + 20 cycles x 20).  Prints
a table of the final best cost (median, best, worst) and wall time per run;
``--plot`` writes the median and interquartile band of the best-so-far cost
against evaluations (PNG).  ``--response-plot`` writes the closed-loop
response of the best tuned gains beside Table IV's (nonlinear model, the
objective's clamp), and the table compares their metrics.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from ..analysis import jsonable
from ..design import lqr
from ..model import ModelError
from ..tuning import abc_minimize, pso_minimize
from ..tuning.blas import limit_blas_threads
from ..tuning.objectives import SEARCH_SPACES, ObjectiveError, closed_loop_report, load_objective
from .tune import ABC_SETTINGS, PSO_SETTINGS

ALGORITHMS = ("abc", "pso", "de")
TABLE_IV_Q = (7.4158, 20.2363, 0.0, 0.0)
TABLE_IV_R = 0.1
DEFAULT_BUDGET = 20 + 20 * 20


def register(subparsers) -> None:
    p = subparsers.add_parser("compare-optimizers", help="ABC vs PSO vs differential evolution at one budget",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=30, help="runs per optimizer (default 30)")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET, metavar="NFEV",
                   help=f"evaluations per run (default {DEFAULT_BUDGET})")
    p.add_argument("--objective", default="settle", metavar="settle|paper|robust|FILE")
    p.add_argument("--space", choices=tuple(SEARCH_SPACES), default="paper")
    p.add_argument("--plot", metavar="FILE", help="PNG of best-so-far cost vs evaluations")
    p.add_argument("--response-plot", metavar="FILE", help="PNG of the best tuned response vs Table IV's")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


class _Counted:
    """Wraps a vectorized objective for scipy's DE: (D, S) in, counts rows, stops at the budget."""

    def __init__(self, objective, budget: int):
        self.objective, self.budget = objective, budget
        self.history: list[float] = []
        self.best = np.inf

    def __call__(self, X):
        X = np.asarray(X, dtype=float)
        X = X[None, :] if X.ndim == 1 else X.T  # scipy's vectorized DE passes (D, S)
        room = self.budget - len(self.history)
        f = np.full(len(X), np.inf)
        if room > 0:
            f[:room] = self.objective(X[:room])
            for v in f[:room]:
                self.best = min(self.best, float(v))
                self.history.append(self.best)
        # Past the budget DE only sees inf: it cannot improve on what the budget found.
        return f


def run_once(algo: str, objective, seed: int, budget: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Best-so-far history (budget,), wall time [s] and best x of one run."""
    bounds = objective.space.bounds
    t0 = time.perf_counter()
    if algo in ("abc", "pso"):
        settings = dict(ABC_SETTINGS if algo == "abc" else PSO_SETTINGS)
        size = settings.get("colony_size", settings.get("n_particles"))
        settings["maxiter"] = max(0, (budget - size) // size + 2)  # the cap, not the count, ends the run
        minimize = abc_minimize if algo == "abc" else pso_minimize
        res = minimize(objective, bounds, seed=seed, vectorized=True, maxfev=budget, **settings)
        hist, x = res.history_fun, res.x
    else:
        from scipy.optimize import differential_evolution  # lazy: keeps CLI start-up light

        counted = _Counted(objective, budget)
        d = objective.space.dim
        popsize = max(1, int(round(20 / d)))
        res = differential_evolution(counted, bounds, popsize=popsize, maxiter=budget // (popsize * d) + 2,
                                     seed=seed, polish=False, vectorized=True, updating="deferred", tol=0, atol=0)
        hist, x = np.array(counted.history), res.x
    wall = time.perf_counter() - t0
    if len(hist) < budget:  # stopped early (converged): the best stays
        hist = np.concatenate([hist, np.full(budget - len(hist), hist[-1])])
    return hist[:budget], wall, np.asarray(x, dtype=float)


def compare(objective, seeds: int, budget: int, progress=None) -> dict:
    """All runs: per algorithm the histories (seeds, budget), wall times and best points."""
    out = {}
    for algo in ALGORITHMS:
        hists, walls, xs = [], [], []
        for s in range(seeds):
            h, w, x = run_once(algo, objective, s, budget)
            hists.append(h)
            walls.append(w)
            xs.append(x)
            if progress:
                progress(algo, s)
        out[algo] = {"history": np.array(hists), "wall": np.array(walls), "x": np.array(xs)}
    return out


def summary_table(runs: dict) -> dict:
    table = {}
    for algo, r in runs.items():
        final = r["history"][:, -1]
        table[algo] = {"median": float(np.median(final)), "best": float(final.min()), "worst": float(final.max()),
                       "q25": float(np.percentile(final, 25)), "q75": float(np.percentile(final, 75)),
                       "wall_median": float(np.median(r["wall"]))}
    return table


def plot_convergence(runs: dict, path, title: str):
    from ..plotting import save_figure
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    colors = {"abc": "tab:orange", "pso": "tab:blue", "de": "tab:green"}
    labels = {"abc": "ABC (Table II)", "pso": "PSO (Table III)", "de": "differential evolution"}
    for algo, r in runs.items():
        h = r["history"]
        n = np.arange(1, h.shape[1] + 1)
        q25, med, q75 = np.percentile(h, [25, 50, 75], axis=0)
        ax.fill_between(n, q25, q75, color=colors[algo], alpha=0.2, linewidth=0)
        ax.plot(n, med, color=colors[algo], label=f"{labels[algo]}: median, IQR band")
    ax.set_xlabel("objective evaluations")
    ax.set_ylabel("best cost so far (lower is better)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def plot_responses(model, designs: dict, path, accel_max: float, duration: float = 8.0):
    """Swing angle, position and command of each named gain row, nonlinear model, clamp."""
    from ..plotting import save_figure
    from ..simulate import simulate
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for name, K in designs.items():
        x0 = np.zeros(8)
        x0[1] = 0.05
        tr = simulate(model, x0, K, duration=duration, dt=0.01, accel_max=accel_max)
        axes[0].plot(tr.t, tr.x[:, 0, 1], label=name)
        axes[1].plot(tr.t, tr.x[:, 0, 0] * 100, label=name)
        axes[2].plot(tr.t, tr.u[:, 0, 0], label=name)
    for band in (1e-3, -1e-3):
        axes[0].axhline(band, color="k", lw=0.6, ls=":")
    axes[0].set_ylabel("phi_x [rad]")
    axes[0].set_ylim(-0.03, 0.055)
    axes[1].set_ylabel("x [cm]")
    axes[2].set_ylabel("u_x [m/s^2]")
    axes[2].set_xlabel("t [s]")
    axes[0].set_title(f"0.05 rad swing, nonlinear model, |u| <= {accel_max} m/s^2 (dotted: 1 mrad band)")
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[0].legend()
    return save_figure(fig, path)


def _table_iv_cost(objective) -> float | None:
    """The objective's cost of Table IV's weights, when the search space contains them."""
    try:
        x = objective.space.encode(TABLE_IV_Q, TABLE_IV_R)
    except ValueError:
        return None
    return float(objective(x)[0])


def run(args) -> int:
    limit_blas_threads(1)
    if args.seeds < 1 or args.budget < 20:
        print("compare-optimizers: --seeds must be >= 1 and --budget >= 20 (one colony)", file=sys.stderr)
        return 2
    try:
        objective = load_objective(args.objective, args.space)
    except (ObjectiveError, ModelError) as exc:
        print(f"compare-optimizers: {exc}", file=sys.stderr)
        return 2
    show = sys.stderr.isatty() and not args.json

    def progress(algo, s):
        if show:
            sys.stderr.write(f"\r{algo} seed {s + 1}/{args.seeds} ")
            sys.stderr.flush()

    runs = compare(objective, args.seeds, args.budget, progress)
    if show:
        sys.stderr.write("\n")
    table = summary_table(runs)
    best_algo = min(table, key=lambda a: table[a]["best"])
    i_best = int(np.argmin(runs[best_algo]["history"][:, -1]))
    q, r = objective.weights(runs[best_algo]["x"][i_best])
    K_tuned = lqr(objective.model, q[0], float(r[0])).K
    K_table = lqr(objective.model, TABLE_IV_Q, TABLE_IV_R).K
    accel = getattr(objective, "accel_max", 0.78)
    metrics = {"table_iv": closed_loop_report(objective.model, K_table, accel_max=accel),
               f"best_{best_algo}": closed_loop_report(objective.model, K_tuned, accel_max=accel)}
    result = {"objective": objective.describe(), "space": args.space, "seeds": args.seeds, "budget": args.budget,
              "table": table, "best": {"algorithm": best_algo, "seed": i_best, "Q": q[0].tolist(),
                                       "R": float(r[0]), "K": K_tuned.tolist()},
              "table_iv_cost": _table_iv_cost(objective),
              "metrics": metrics}
    try:
        if args.plot:
            result["plot"] = str(plot_convergence(
                runs, args.plot, f"{objective.name} objective, space {args.space}: {args.seeds} seeds, "
                                 f"{args.budget} evaluations"))
        if args.response_plot:
            result["response_plot"] = str(plot_responses(
                objective.model, {"Table IV": K_table, f"tuned ({best_algo.upper()}, seed {i_best})": K_tuned},
                args.response_plot, accel))
    except OSError as exc:
        print(f"compare-optimizers: cannot write plot: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(jsonable(result)))
        return 0
    print(f"objective {objective.name} ({objective.path.name}), space {args.space}, "
          f"{args.seeds} seeds x {args.budget} evaluations")
    print(f"{'optimizer':<10}{'median':>12}{'best':>12}{'worst':>12}{'IQR':>24}{'wall/run [s]':>14}")
    for algo, row in table.items():
        print(f"{algo:<10}{row['median']:>12.5g}{row['best']:>12.5g}{row['worst']:>12.5g}"
              f"{'[%.4g, %.4g]' % (row['q25'], row['q75']):>24}{row['wall_median']:>14.2f}")
    print(f"{'gains':<24}{'settle 1 mrad [s]':>18}{'peak |u|':>10}{'max |x| [cm]':>13}{'delay margin [s]':>18}")
    if result["table_iv_cost"] is not None:
        print(f"Table IV's weights cost {result['table_iv_cost']:.5g} on this objective")
    for name, m in metrics.items():
        print(f"{name:<24}{m['settling_time']:>18.3f}{m['peak_u']:>10.3f}{m['position_excursion'] * 100:>13.2f}"
              f"{m['delay_margin']:>18.3f}")
    for key in ("plot", "response_plot"):
        if key in result:
            print(f"wrote {result[key]}")
    return 0

"""``pendulum-companion tune``: ABC- (or PSO-) tuned LQR weights, written as a gain set.

    pendulum-companion tune [--algo abc|pso] [--objective settle|paper|robust|FILE]
                            [--space paper|full] [--seed N] [--budget NFEV]
                            [--out params/gains/NAME.yaml] [--json]

Runs the optimizer (Table II / Table III settings; ``--budget`` caps the
evaluations and sets the iteration count from it) on the objective, designs
the LQR for the best weights and writes a gain set with its provenance
(algorithm and settings, seed, objective file and sha256, model file, package
version, UTC date, final cost, closed-loop metrics).  The default output is
``params/gains/tuned_<algo>_<objective>_<space>_seed<N>.yaml``.

A progress line (cycle, best cost, evaluations/s) goes to stderr only when it
is a terminal and ``--json`` is not given.  Exit codes: 0 written, 1 no valid
design found (nothing written), 2 bad arguments or files.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
import time
from pathlib import Path

from .. import __version__
from ..analysis import jsonable
from ..design import DesignError, lqr
from ..gains import GainSet, GainSetError, save_gainset
from ..model import ModelError
from ..paramfiles import ParamFileError, read_param_file, write_param_file
from ..paths import GAINS_DIR
from ..tuning import abc_minimize, pso_minimize
from ..tuning.blas import limit_blas_threads
from ..tuning.objectives import SEARCH_SPACES, ObjectiveError, closed_loop_report, load_objective

ALGORITHMS = ("abc", "pso")
#: Table II (ABC) and Table III (PSO) settings.
ABC_SETTINGS = {"colony_size": 20, "limit": 5, "maxiter": 20}
PSO_SETTINGS = {"n_particles": 20, "c1": 1.8, "c2": 1.3, "constriction": 0.45, "maxiter": 20}


def register(subparsers) -> None:
    p = subparsers.add_parser("tune", help="tune the LQR weights with ABC or PSO and write a gain set",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", choices=ALGORITHMS, default="abc", help="optimizer (default abc)")
    p.add_argument("--objective", default="settle", metavar="settle|paper|robust|FILE",
                   help="objective name in params/tuning/ or a YAML file (default settle)")
    p.add_argument("--space", choices=tuple(SEARCH_SPACES), default="paper",
                   help="paper: (q11, q22), R = 0.1 (D = 2); full: q11..q44 and R (D = 5)")
    p.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    p.add_argument("--budget", type=int, metavar="NFEV", help="cap on objective evaluations")
    p.add_argument("--out", metavar="FILE", help="gain-set YAML to write")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=run)


def settings_for(algo: str, budget: int | None) -> dict:
    """Optimizer keyword arguments; a budget sets ``maxiter`` from it and caps ``maxfev``.

    One cycle costs a colony (ABC: ``colony_size`` plus scouts) or a swarm
    (PSO: ``n_particles``), after an initial colony/swarm of the same size.
    """
    base = dict(ABC_SETTINGS if algo == "abc" else PSO_SETTINGS)
    if budget is None:
        return base
    size = base["colony_size"] if algo == "abc" else base["n_particles"]
    if budget < size:
        raise ValueError(f"--budget {budget} is below one {'colony' if algo == 'abc' else 'swarm'} of {size}")
    base["maxiter"] = (budget - size) // size
    base["maxfev"] = budget
    return base


def default_out(algo: str, objective_name: str, space: str, seed: int) -> Path:
    return GAINS_DIR / f"tuned_{algo}_{objective_name}_{space}_seed{seed}.yaml"


class Progress:
    """Callback printing ``cycle, best cost, evaluations/s`` on one stderr line."""

    def __init__(self, maxiter: int, stream):
        self.maxiter, self.stream, self.t0 = maxiter, stream, time.perf_counter()

    def __call__(self, res) -> bool:
        rate = res.nfev / max(time.perf_counter() - self.t0, 1e-9)
        self.stream.write(f"\rcycle {res.nit:3d}/{self.maxiter}  best {res.fun:.6g}  {rate:7.0f} eval/s ")
        self.stream.flush()
        return False

    def close(self):
        self.stream.write("\n")
        self.stream.flush()


def tune(algo: str, objective, *, seed: int, budget: int | None = None, callback=None):
    """Run the optimizer on a loaded objective; returns ``(result, settings)``."""
    settings = settings_for(algo, budget)
    minimize = abc_minimize if algo == "abc" else pso_minimize
    res = minimize(objective, objective.space.bounds, seed=seed, vectorized=True, callback=callback, **settings)
    return res, settings


def run(args) -> int:
    limit_blas_threads(1)  # tiny matrices: BLAS threads only slow the tuner down (companion/tuning/blas.py)
    try:
        objective = load_objective(args.objective, args.space)
        settings = settings_for(args.algo, args.budget)
    except (ObjectiveError, ModelError, ValueError) as exc:
        print(f"tune: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else default_out(args.algo, objective.name, args.space, args.seed)
    show = sys.stderr.isatty() and not args.json
    progress = Progress(settings["maxiter"], sys.stderr) if show else None
    t0 = time.perf_counter()
    try:
        res, settings = tune(args.algo, objective, seed=args.seed, budget=args.budget, callback=progress)
    finally:
        if progress:
            progress.close()
    wall = time.perf_counter() - t0
    q, r = objective.weights(res.x)
    q, r = q[0], float(r[0])
    try:
        if not res.fun < objective.failure_cost:
            raise DesignError("no candidate gave a valid LQR design")
        design = lqr(objective.model, q, r)
    except DesignError as exc:
        print(f"tune: {exc}; nothing written", file=sys.stderr)
        return 1
    metrics = closed_loop_report(objective.model, design.K)
    summary = {
        "path": str(out),
        "algorithm": args.algo,
        "settings": settings,
        "seed": args.seed,
        "space": objective.space.describe(),
        "objective": objective.describe(),
        "x": res.x.tolist(),
        "Q": q.tolist(),
        "R": r,
        "K": design.K.tolist(),
        "fun": res.fun,
        "nfev": res.nfev,
        "nit": res.nit,
        "message": res.message,
        "wall_time": wall,
        "metrics": metrics,
    }
    provenance = {
        "tool": "pendulum-companion tune",
        "version": __version__,
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "algorithm": args.algo,
        "settings": settings,
        "seed": args.seed,
        "space": objective.space.describe(),
        "objective": objective.describe(),
        "model_file": objective.model_file,
        "final_cost": res.fun,
        "nfev": res.nfev,
        "nit": res.nit,
        "metrics": metrics,
    }
    try:
        gs = GainSet.from_design(
            out.stem, design, model_file=objective.model_file,
            description=f"{args.algo.upper()}-tuned LQR, objective {objective.name}, space {args.space}, seed {args.seed}",
            provenance=jsonable(provenance))
        save_gainset(gs, out)
        # The same gains as a .parm beside it, for MAVProxy / Mission Planner `param load`.
        parm = write_param_file(out.with_suffix(".parm"), read_param_file(out))
    except (GainSetError, ParamFileError, OSError) as exc:
        print(f"tune: cannot write {out}: {exc}", file=sys.stderr)
        return 2
    summary["parm_path"] = str(parm)
    if args.json:
        print(json.dumps(jsonable(summary)))
    else:
        print(f"wrote {out} and {parm.name}")
        print(f"Q = diag({', '.join(f'{v:.5g}' for v in q)}), R = {r:.5g}")
        print(f"K = [{', '.join(f'{v:.4f}' for v in design.K)}]")
        print(f"cost {res.fun:.6g} after {res.nfev} evaluations ({wall:.2f} s); "
              f"settling to 1 mrad {metrics['settling_time']:.2f} s, peak |u| {metrics['peak_u']:.3f} m/s^2, "
              f"position excursion {metrics['position_excursion'] * 100:.1f} cm, "
              f"delay margin {metrics['delay_margin']:.3f} s")
    return 0

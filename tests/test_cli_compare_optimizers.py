"""``pendulum-companion compare-optimizers``: a real subprocess, small budget, plots into tmp_path."""

import json
import os
import subprocess
import sys

import numpy as np

from companion.commands.compare_optimizers import _Counted, run_once
from companion.tuning.objectives import load_objective


def test_small_comparison_writes_table_and_plots(tmp_path):
    conv, resp = tmp_path / "conv.png", tmp_path / "resp.png"
    p = subprocess.run([sys.executable, "-m", "companion", "compare-optimizers", "--seeds", "2", "--budget", "60",
                        "--json", "--plot", str(conv), "--response-plot", str(resp)],
                       capture_output=True, text=True, timeout=240, env=dict(os.environ, MPLBACKEND="Agg"))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert set(out["table"]) == {"abc", "pso", "de"}
    for row in out["table"].values():
        assert row["best"] <= row["median"] <= row["worst"]
    assert out["table_iv_cost"] > 0
    assert set(out["metrics"]) == {"table_iv", f"best_{out['best']['algorithm']}"}
    for f in (conv, resp):
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_optimizer_spends_exactly_the_budget():
    # In-process: this checks the evaluation accounting (pure computation, no I/O).
    obj = load_objective("settle", "paper")
    for algo in ("abc", "pso", "de"):
        hist, wall, x = run_once(algo, obj, seed=0, budget=45)
        assert hist.shape == (45,) and np.all(np.diff(hist) <= 0), algo
        assert hist[-1] == obj(x)[0] or algo == "de" and hist[-1] <= obj(x)[0] + 1e-12, algo


def test_de_wrapper_counts_rows_and_stops_at_the_budget():
    class Sum:
        space = type("S", (), {"dim": 2})()

        def __call__(self, X):
            return X.sum(axis=1)

    c = _Counted(Sum(), budget=5)
    f = c(np.array([[1.0, 2.0, 3.0], [0.0, 0.0, -10.0]]))  # (D, S) as scipy passes it
    np.testing.assert_array_equal(f, [1.0, 2.0, -7.0])
    f = c(np.array([[1.0, 2.0, 3.0], [1.0, 1.0, 1.0]]))
    np.testing.assert_array_equal(f, [2.0, 3.0, np.inf])
    assert c.history == [1.0, 1.0, -7.0, -7.0, -7.0]

"""``pendulum-companion tune``: a real subprocess writing a gain set into tmp_path."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from companion.design import lqr
from companion.paramfiles import read_param_file
from companion.gains import load_gainset
from companion.model import load_model
from companion.tuning.objectives import closed_loop_report

TABLE_IV_SETTLING = 2.84  # s, closed_loop_report of Table IV's gains (tests/test_objectives.py)


def tune(*args, timeout=240):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "companion", "tune", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    # The acceptance command with the default Table II budget (20 bees, 20 cycles).
    out = tmp_path_factory.mktemp("tune") / "tuned.yaml"
    p = tune("--seed", "1", "--json", "--out", str(out))
    assert p.returncode == 0, p.stderr
    return out, json.loads(p.stdout), p.stderr


def test_default_run_writes_a_valid_gain_set_with_provenance(default_run):
    out, summary, stderr = default_run
    assert stderr == ""  # no terminal: no progress line
    gs = load_gainset(out)
    np.testing.assert_allclose(gs.K[0], summary["K"])
    np.testing.assert_allclose(gs.K[1], summary["K"])
    np.testing.assert_allclose(gs.Q[0], summary["Q"])
    assert gs.R[0] == pytest.approx(0.1)
    prov = gs.provenance
    for key in ("algorithm", "settings", "seed", "objective", "model_file", "version", "date", "final_cost",
                "metrics", "nfev"):
        assert key in prov, key
    assert prov["seed"] == 1 and prov["algorithm"] == "abc"
    assert prov["settings"] == {"colony_size": 20, "limit": 5, "maxiter": 20}
    assert len(prov["objective"]["sha256"]) == 64
    assert summary["nfev"] >= 420 and summary["nit"] == 20


def test_default_run_writes_the_same_gains_as_a_parm_beside_it(default_run):
    out, summary, _ = default_run
    parm = out.with_suffix(".parm")
    assert summary["parm_path"] == str(parm)
    doc = read_param_file(parm)
    np.testing.assert_allclose(doc.to_gainset().K, load_gainset(out).K, rtol=1e-6)


def test_default_run_beats_table_iv_within_limits(default_run):
    out, summary, _ = default_run
    model = load_model()
    rep = closed_loop_report(model, load_gainset(out).K[0])  # recomputed, not trusted from the file
    assert rep == pytest.approx(summary["metrics"], rel=1e-9)
    assert rep["peak_u"] <= 0.78 + 1e-12
    assert rep["settling_time"] <= 2.4  # the acceptance target for D = 2 (Table IV: 2.84 s)
    assert rep["settling_time_both"] <= 2.4
    assert rep["position_excursion"] <= 0.05
    assert rep["position_after"] <= 0.01
    assert rep["delay_margin"] >= 0.1
    table_iv = closed_loop_report(model, lqr(model, [7.4158, 20.2363, 0, 0], 0.1).K)
    assert table_iv["settling_time"] == pytest.approx(TABLE_IV_SETTLING, abs=0.02)


def test_full_space_meets_its_target(tmp_path):
    # Acceptance, --space full with the default Table II budget: into 1 mrad within 1.8 s.
    out = tmp_path / "full.yaml"
    p = tune("--seed", "1", "--space", "full", "--json", "--out", str(out))
    assert p.returncode == 0, p.stderr
    rep = closed_loop_report(load_model(), load_gainset(out).K[0])
    assert rep["settling_time"] <= 1.8 and rep["settling_time_both"] <= 1.8
    assert rep["peak_u"] <= 0.78 + 1e-12
    assert rep["position_excursion"] <= 0.05 and rep["position_after"] <= 0.01
    assert rep["delay_margin"] >= 0.1


def test_budget_caps_evaluations_and_pso_runs(tmp_path):
    out = tmp_path / "pso.yaml"
    p = tune("--algo", "pso", "--budget", "60", "--seed", "3", "--json", "--out", str(out))
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["nfev"] == 60 and s["settings"]["maxiter"] == 2
    assert load_gainset(out).provenance["algorithm"] == "pso"


def test_full_space_and_paper_objective(tmp_path):
    out = tmp_path / "full.yaml"
    p = tune("--space", "full", "--objective", "paper", "--budget", "40", "--json", "--out", str(out))
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert len(s["x"]) == 5 and s["objective"]["name"] == "paper"
    assert load_gainset(out).R[0] == pytest.approx(s["R"])


@pytest.mark.parametrize("args,msg", [
    (["--objective", "nosuch"], "built-in names"),
    (["--budget", "5"], "below one colony"),
    (["--space", "huge"], "invalid choice"),
])
def test_bad_arguments_exit_2_and_write_nothing(tmp_path, args, msg):
    out = tmp_path / "x.yaml"
    p = tune(*args, "--out", str(out))
    assert p.returncode == 2 and msg in p.stderr
    assert not out.exists()


def test_progress_line_only_on_a_terminal(tmp_path):
    # stderr on a pseudo-terminal: the progress line appears; with --json it does not.
    import pty

    for extra, expect in (([], True), (["--json"], False)):
        master, slave = pty.openpty()
        try:
            p = subprocess.run([sys.executable, "-m", "companion", "tune", "--budget", "60", "--out",
                                str(tmp_path / "p.yaml"), *extra], stdout=subprocess.PIPE, stderr=slave,
                               text=True, timeout=120, env=dict(os.environ, MPLBACKEND="Agg"))
            os.close(slave)
            slave = None
            chunks = []
            while True:
                try:
                    data = os.read(master, 4096)
                except OSError:  # EIO: the child side is closed
                    break
                if not data:
                    break
                chunks.append(data)
        finally:
            if slave is not None:
                os.close(slave)
            os.close(master)
        err = b"".join(chunks).decode()
        assert p.returncode == 0
        assert ("cycle" in err and "eval/s" in err) == expect, err


def test_existing_file_survives_a_failed_run(tmp_path):
    out = tmp_path / "keep.yaml"
    out.write_text("precious")
    p = tune("--objective", str(tmp_path / "missing.yaml"), "--out", str(out))
    assert p.returncode == 2 and out.read_text() == "precious"

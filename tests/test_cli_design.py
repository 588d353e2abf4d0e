"""The design/analyze/reproduce/demo commands, run as the installed console script."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from companion.analysis import agree_to_significant_digits
from companion.cli import main

TABLE_IV_K = [8.6115, -15.6414, 6.0681, 0.5931]
SCRIPT = Path(sys.executable).with_name("pendulum-companion")


def run(*args, cwd=None, timeout=60):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([str(SCRIPT), *args], capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env)


def test_design_json_reproduces_table_iv():
    p = run("design", "--q", "7.4158", "20.2363", "0", "0", "--r", "0.1", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert agree_to_significant_digits(out["K"], TABLE_IV_K, 4), out["K"]
    assert len(out["poles"]) == 4 and all(re < 0 for re, _ in out["poles"])
    assert out["gain_margin"][1] is None  # inf -> null in strict JSON
    assert 0 < out["delay_margin"] < 1


def test_design_text():
    p = run("design", "--q", "7.4158", "20.2363", "0", "0", "--r", "0.1")
    assert p.returncode == 0 and "8.6115" in p.stdout and "-15.6418" in p.stdout


# Error paths run in-process through companion.cli.main: they exercise the same
# argument parsing and exit codes without paying ~1.5 s of interpreter start each.
@pytest.mark.parametrize("argv, message", [
    (["design", "--q", "1", "-1", "0", "0", "--r", "0.1"], "positive semi-definite"),
    (["design", "--q", "1", "1", "0", "0", "--r", "0"], "R must be positive definite"),
    (["design", "--q", "1", "1", "0", "0", "--r", "nan"], "R must be positive definite"),
    (["design", "--q", "1", "1", "0", "0", "--r", "1", "--model", "/nonexistent.yaml"], "/nonexistent.yaml"),
    (["analyze", "no_such_gainset"], "no gain set file"),
    (["analyze", "paper_table_iv", "--duration", "-1"], "--duration"),
    (["analyze", "paper_table_iv", "--x0", "0", "1.6", "0", "0"], "PHI must be within"),
    (["analyze", "paper_table_iv", "--x0", "1e200", "0", "0", "0"], "X [m] must be within"),
    (["analyze", "paper_table_iv", "--disturbance", "inf"], "--disturbance must be finite"),
])
def test_bad_arguments_exit_2_with_message(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_analyze_refuses_destabilising_gain_file(tmp_path, capsys):
    bad = tmp_path / "unstable.yaml"
    bad.write_text("name: u\nmodel: model/ur_paper.yaml\naxes:\n  x: {K: [-1, 0, 0, 0]}\n  y: {K: [1, -2, 1, 0]}\n")
    assert main(["analyze", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "unstable closed-loop poles" in err and str(bad) in err


def test_analyze_json_keys_and_plot(tmp_path):
    png = tmp_path / "resp.png"
    p = run("analyze", "paper_table_iv", "--json", "--disturbance", "0.2", "--duration", "12", "--plot", str(png))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    for key in ("settling_time_phi", "settling_time_phi_abs", "settling_time_x", "peak_u", "overshoot_x",
                "energy", "steady_state_x", "gain_margin", "delay_margin", "poles"):
        assert key in out
    assert out["steady_state_x"] == pytest.approx(0.2 / 8.6115, rel=1e-3)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_reproduce_writes_figures_and_table(tmp_path):
    p = run("reproduce", "--out", str(tmp_path / "figs"))
    assert p.returncode == 0, p.stderr
    assert "Table IV K" in p.stdout and "0.024" in p.stdout
    pngs = sorted(f.name for f in (tmp_path / "figs").glob("*.png"))
    assert pngs == ["figure11_closed_loop.png", "figure12_disturbance.png", "figure4_open_loop.png"]

"""A wheel install (what ``pip install .`` on a companion computer does) finds its data files.

Builds the wheel from this tree, installs it under a temporary prefix without dependencies (the
test's own environment provides them), and runs the installed CLI from outside the source tree.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", str(REPO), "-w", str(tmp / "dist")], check=True, timeout=300,
                   capture_output=True)
    wheel = next((tmp / "dist").glob("pendulum_companion-*.whl"))
    prefix = tmp / "prefix"
    # --ignore-installed: without it pip uninstalls this environment's (editable) copy first.
    subprocess.run([*pip, "install", "--no-deps", "--no-compile", "--ignore-installed", "--prefix", str(prefix),
                    str(wheel)], check=True, timeout=300, capture_output=True)
    site = next(prefix.glob("lib/python*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site), MPLBACKEND="Agg")
    env.pop("PENDULUM_PARAMS_DIR", None)
    return prefix, env, tmp


def run(env, cwd, *args):
    return subprocess.run([sys.executable, "-m", "companion", *args], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def test_the_test_environment_keeps_its_own_install(installed):
    assert (Path(sys.executable).parent / "pendulum-companion").exists()


def test_installed_package_uses_its_shared_params(installed):
    prefix, env, tmp = installed
    code = "import companion, companion.paths as p; print(companion.__file__); print(p.PARAMS_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp, capture_output=True, text=True,
                         timeout=60, check=True).stdout.split("\n")
    assert out[0].startswith(str(prefix))                       # the installed copy, not the source tree
    assert out[1] == str(prefix / "share" / "pendulum-companion" / "params")


def test_installed_cli_loads_the_default_model_and_a_named_gain_set(installed):
    _, env, tmp = installed
    p = run(env, tmp, "analyze", "paper_table_iv", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["peak_u"] == pytest.approx(0.782, abs=0.001)
    p = run(env, tmp, "design", "--q", "7.4158", "20.2363", "0", "0", "--r", "0.1", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["K"][0] == pytest.approx(8.6115, abs=1e-4)

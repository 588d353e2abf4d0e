"""``pendulum-companion demo`` (what ``make demo`` runs): SITL stub and companion as separate processes.

The demo starts both itself (over loopback TCP on free ports) and stops them by PID; the test runs it
as a subprocess with short phases and checks its summary and its plot.
"""

import re
import subprocess
import sys

import pytest


@pytest.mark.e2e
def test_live_demo_damps_the_swing_and_writes_the_plot(tmp_path):
    p = subprocess.run([sys.executable, "-m", "companion", "demo", "--seconds", "4", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    out = p.stdout
    assert "ENGAGED" in out
    m = re.search(r"settling time into 1 mrad: ([0-9.]+) s \(linear model: ([0-9.]+) s\)", out)
    assert m, out[-2000:]
    measured, predicted = float(m.group(1)), float(m.group(2))
    assert predicted == pytest.approx(2.83, abs=0.05)      # Table IV from 0.05 rad on eq. 9
    assert measured <= predicted + 0.5
    peak = float(re.search(r"peak commanded acceleration: ([0-9.]+) m/s\^2", out).group(1))
    assert peak == pytest.approx(15.64 * 0.05, abs=0.03)  # Table IV's k_phi times the kick, seen at 50 Hz
    png = tmp_path / "demo_swing.png"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

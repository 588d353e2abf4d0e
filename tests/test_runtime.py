"""The runtime's pure helpers: geometry, clock mapping, the PND_* refusal rules, the upload plan."""

import math

import numpy as np
import pytest

from companion.commands.params import _plan
from companion.gains import load_gainset
from companion.model import load_model
from companion.paramfiles import GAIN_NAMES, PND_PARAMS
from companion.paths import GAINS_DIR
from companion.runtime import _ClockMap, build_param_table, ned_offset

K_IV = load_gainset(GAINS_DIR / "paper_table_iv.yaml").K


def test_ned_offset_matches_metres_per_degree():
    d = ned_offset(47.0, 8.0, 500.0, 47.0 + 1e-5, 8.0 + 1e-5, 497.0)
    assert d[0] == pytest.approx(math.radians(1e-5) * 6378137.0, rel=1e-9)          # ~1.11 m north
    assert d[1] == pytest.approx(math.radians(1e-5) * 6378137.0 * math.cos(math.radians(47.0)), rel=1e-9)
    assert d[2] == pytest.approx(3.0)                                                 # 3 m below: +down


def test_clock_map_takes_the_least_delayed_sample_and_follows_a_reboot():
    c = _ClockMap()
    c.observe(100.020, 1.000)   # 20 ms late
    c.observe(100.025, 1.020)   # 5 ms late: the better estimate
    assert c.offset == pytest.approx(99.005, abs=1e-3)
    assert c.boot_time(100.105) == pytest.approx(1.100, abs=1e-3)
    c.observe(200.000, 0.010)   # the autopilot rebooted: its clock starts again
    assert c.boot_time(200.000) == pytest.approx(0.010)


@pytest.fixture
def table(tmp_path):
    return build_param_table(load_model(), persist_path=tmp_path / "p.json")


def test_table_has_every_pnd_parameter_with_defaults(table):
    assert table.names == [p.name for p in PND_PARAMS]
    assert [table[n] for n in GAIN_NAMES] == pytest.approx(K_IV.reshape(8).tolist())


def test_destabilising_gain_refused_while_enabled_allowed_while_disabled(table, tmp_path):
    err = table.set("PND_KX2", 15.6)
    assert err and "refused: unstable" in err and len(err) <= 50
    assert table["PND_KX2"] == pytest.approx(K_IV[0, 1])
    assert table.set("PND_ENABLE", 0.0) is None
    assert table.set("PND_KX2", 15.6) is None              # staged while disabled
    err = table.set("PND_ENABLE", 1.0)                      # but not flown
    assert err and err.startswith("PND_ENABLE 1 refused: unstable")
    assert table["PND_ENABLE"] == 0.0
    assert table.set("PND_KX2", float(K_IV[0, 1])) is None
    assert table.set("PND_ENABLE", 1.0) is None
    assert table.set("PND_ENABLE", 0.5) == "PND_ENABLE must be 0 or 1, got 0.5"
    assert "outside" in table.set("PND_TIMEOUT", 0.0)
    assert "not finite" in table.set("PND_ACC_MAX", math.nan)


def test_accepted_values_persist_and_reload(table, tmp_path):
    assert table.set("PND_ACC_MAX", 2.25) is None
    again = build_param_table(load_model(), persist_path=tmp_path / "p.json")
    assert again["PND_ACC_MAX"] == 2.25 and again.load_warnings == []


def test_upload_plan_brackets_gain_changes_with_enable():
    cur = {"PND_ENABLE": 1.0, **{n: 1.0 for n in GAIN_NAMES}, "PND_ACC_MAX": 3.0}
    new = {**{n: 2.0 for n in GAIN_NAMES}}
    plan = _plan(new, cur)
    assert plan[0] == ("PND_ENABLE", 0.0) and plan[-1] == ("PND_ENABLE", 1.0)
    assert [n for n, _ in plan[1:-1]] == list(GAIN_NAMES)
    # Settings only: no bracket.  Nothing different: nothing sent.
    assert _plan({"PND_ACC_MAX": 2.0}, cur) == [("PND_ACC_MAX", 2.0)]
    assert _plan({n: 1.0 for n in GAIN_NAMES}, cur) == []
    # Disabled companion, file enables it: gains first, enable last.
    off = {**cur, "PND_ENABLE": 0.0}
    plan = _plan({**new, "PND_ENABLE": 1.0}, off)
    assert plan[-1] == ("PND_ENABLE", 1.0) and ("PND_ENABLE", 0.0) not in plan
    # float32 round-off is not a change
    assert _plan({"PND_ACC_MAX": float(np.float32(3.0000001))}, cur) == []

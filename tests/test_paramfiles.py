"""Gain sets <-> PND_* parameters <-> .parm <-> .params, and their errors."""

import math

import numpy as np
import pytest

from companion.gains import load_gainset
from companion.model import load_model
from companion.paramfiles import (GAIN_NAMES, PND_PARAMS, ParamFileError, check_pnd_params, format_parm,
                                  format_qgc, gains_to_params, params_to_gains, parse_parm, parse_qgc,
                                  read_param_file, write_param_file)
from companion.paths import GAINS_DIR

TABLE_IV = GAINS_DIR / "paper_table_iv.yaml"

# A QGroundControl file as QGC writes it (header, tab-separated rows).
QGC_SAMPLE = (
    "# Onboard parameters for Vehicle 1\n#\n# Stack: ArduPilot\n# Vehicle: Multi-Rotor\n#\n"
    "# Vehicle-Id Component-Id Name Value Type\n"
    "1\t191\tPND_KX1\t8.611499786376953125\t9\n"
    "1\t191\tPND_ACC_MAX\t2.5\t9\n"
)


def test_names_fit_mavlink_and_defaults_are_in_range():
    for p in PND_PARAMS:
        assert len(p.name) <= 16 and p.minimum <= p.default <= p.maximum, p
    assert GAIN_NAMES == ("PND_KX1", "PND_KX2", "PND_KX3", "PND_KX4", "PND_KY1", "PND_KY2", "PND_KY3", "PND_KY4")


def test_gains_params_round_trip():
    K = np.array([[1.0, -2.0, 3.0, 0.5], [4.0, -5.0, 6.0, -0.25]])
    p = gains_to_params(K)
    assert p["PND_KX2"] == -2.0 and p["PND_KY4"] == -0.25
    np.testing.assert_array_equal(params_to_gains(p), K)
    del p["PND_KY3"]
    with pytest.raises(ParamFileError, match="missing gain parameter.*PND_KY3"):
        params_to_gains(p)


def test_parm_accepts_both_separators_comments_and_hex():
    text = "# saved by MAVProxy\nPND_KX1 8.5\nPND_KX2,-15.25  # trailing comment\n\nPND_ENABLE 0x1\n"
    params, lines, _ = parse_parm(text, "g.parm")
    assert params == {"PND_KX1": 8.5, "PND_KX2": -15.25, "PND_ENABLE": 1.0}
    assert lines == {"PND_KX1": 2, "PND_KX2": 3, "PND_ENABLE": 5}


@pytest.mark.parametrize("text, message", [
    ("PND_KX1 1\nPND_KX2\n", "g.parm:2: expected 'NAME VALUE'"),
    ("PND_KX1 1 2\n", "g.parm:1: expected"),
    ("PND_KX1 abc\n", "g.parm:1: value 'abc' is not a number"),
    ("PND_KX1 nan\n", "g.parm:1: value 'nan' is not finite"),
    ("PND_KX1 1\nPND_KX1 2\n", "g.parm:2: PND_KX1 given twice \\(first on line 1\\)"),
    ("THIS_NAME_IS_TOO_LONG 1\n", "g.parm:1: parameter name"),
    ("# only a comment\n", "g.parm: no parameters"),
])
def test_parm_errors_are_line_numbered(text, message):
    with pytest.raises(ParamFileError, match=message):
        parse_parm(text, "g.parm")


def test_qgc_file_as_qgc_writes_it():
    params, lines, meta = parse_qgc(QGC_SAMPLE, "q.params")
    assert params == {"PND_KX1": pytest.approx(8.6115, abs=1e-6), "PND_ACC_MAX": 2.5}
    assert lines["PND_ACC_MAX"] == 8 and meta["component_id"] == 191


@pytest.mark.parametrize("row, message", [
    ("1 191 PND_KX1 1.0 9", "q.params:2: expected 5 tab-separated fields"),
    ("1\tx\tPND_KX1\t1.0\t9", "q.params:2: vehicle-id, component-id and type must be integers"),
    ("1\t191\tPND_KX1\t1.0\t42", "q.params:2: type 42"),
    ("1\t300\tPND_KX1\t1.0\t9", "q.params:2: vehicle-id and component-id must be 0..255"),
    ("1\t191\tPND_KX1\tinf\t9", "q.params:2: value 'inf' is not finite"),
])
def test_qgc_errors_are_line_numbered(row, message):
    with pytest.raises(ParamFileError, match=message):
        parse_qgc("# header\n" + row + "\n", "q.params")


def test_whole_set_check_lists_every_problem():
    model = load_model()
    bad = {"PND_ACC_MAX": 50.0, "PND_FOO": 1.0, "PND_TIMEOUT": math.inf}
    with pytest.raises(ParamFileError) as exc:
        check_pnd_params(bad, model, where="f.parm", lines={"PND_ACC_MAX": 3, "PND_FOO": 4, "PND_TIMEOUT": 5})
    text = str(exc.value)
    assert "f.parm:3: PND_ACC_MAX = 50 outside [0.1, 20] m/s^2" in text
    assert "f.parm:4: PND_FOO is not a companion parameter" in text
    assert "f.parm:5: PND_TIMEOUT = inf is not finite" in text


def test_destabilising_gains_are_refused_with_poles():
    p = gains_to_params([8.6115, 15.6414, 6.0681, 0.5931])  # wrong sign on the swing gain
    with pytest.raises(ParamFileError, match="does not stabilise.*unstable closed-loop poles"):
        check_pnd_params(p, load_model(), where="f.parm")


@pytest.mark.parametrize("chain", [(".parm", ".params", ".yaml"), (".params", ".parm", ".yaml")])
def test_round_trips_yaml_parm_params_keep_gains_name_and_model(tmp_path, chain):
    doc = read_param_file(TABLE_IV)
    src = load_gainset(TABLE_IV)
    for i, ext in enumerate(chain):
        out = tmp_path / f"step{i}{ext}"
        write_param_file(out, doc)
        doc = read_param_file(out)
    back = doc.to_gainset()
    np.testing.assert_array_equal(back.K, src.K)  # exact: full precision in every file
    assert back.name == src.name and back.model_file == src.model_file
    assert back.description == src.description


def test_written_parm_is_what_mavproxy_reads(tmp_path):
    """MAVProxy's own parser (pymavlink.mavparm) reads our .parm: the same loader `param load` uses."""
    from pymavlink import mavparm

    out = tmp_path / "g.parm"
    write_param_file(out, read_param_file(TABLE_IV))
    p = mavparm.MAVParmDict()
    p.load(str(out), mav=None)
    assert p["PND_KX2"] == pytest.approx(-15.6414)
    assert set(p.keys()) == set(GAIN_NAMES)


def test_qgc_writer_output_parses_back_with_types():
    text = format_qgc({"PND_KX1": 1.5, "PND_ENABLE": 1.0}, {"gainset": "g"}, vehicle_id=3, component_id=191)
    params, _, meta = parse_qgc(text)
    assert params == {"PND_KX1": 1.5, "PND_ENABLE": 1.0}
    assert meta["vehicle_id"] == 3 and meta["gainset"] == "g"
    assert all(line.endswith("\t9") for line in text.splitlines() if not line.startswith("#"))


def test_read_refuses_unknown_extension_and_missing_file(tmp_path):
    with pytest.raises(ParamFileError, match="unknown file type .txt"):
        read_param_file(tmp_path / "g.txt")
    with pytest.raises(ParamFileError, match="cannot read"):
        read_param_file(tmp_path / "missing.parm")


def test_failed_write_leaves_existing_file(tmp_path, monkeypatch):
    out = tmp_path / "g.parm"
    out.write_text("PND_KX1 1\n")
    import companion.fileio as fileio

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(fileio.os, "replace", boom)
    with pytest.raises(OSError):
        write_param_file(out, read_param_file(TABLE_IV))
    assert out.read_text() == "PND_KX1 1\n"
    assert [p.name for p in tmp_path.iterdir()] == ["g.parm"]


def test_format_parm_header_and_alignment():
    text = format_parm({"PND_KX1": 2.0, "PND_ANG_MAX": 0.25}, {"gainset": "x", "description": "two\nlines"})
    assert text.splitlines()[:2] == ["# gainset: x", "# description: two lines"]
    assert "PND_ANG_MAX      0.25" in text

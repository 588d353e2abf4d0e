"""Gain-set files: round trip, the Table IV file, and every kind of bad file."""

import numpy as np
import pytest
import yaml

from companion.design import lqr
from companion.gains import (GainSet, GainSetError, dump_gainset_yaml, load_gainset, model_file_for,
                             resolve_gainset_path, save_gainset, validate_gains)
from companion.model import load_model
from companion.paths import GAINS_DIR, MODEL_DIR

TABLE_IV_K = [8.6115, -15.6414, 6.0681, 0.5931]


@pytest.fixture(scope="module")
def model():
    return load_model()


def _doc():
    axis = {"Q": [7.4158, 20.2363, 0, 0], "R": 0.1, "K": list(TABLE_IV_K)}
    return {"name": "t", "description": "d", "model": "model/ur_paper.yaml",
            "axes": {"x": dict(axis), "y": dict(axis)}, "provenance": {"source": "test"}}


def _write(tmp_path, doc, name="g.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    return p


def test_paper_table_iv_file_loads_with_printed_k():
    path = resolve_gainset_path("paper_table_iv")
    assert path == GAINS_DIR / "paper_table_iv.yaml"
    gs = load_gainset(path)
    np.testing.assert_array_equal(gs.K, [TABLE_IV_K, TABLE_IV_K])
    np.testing.assert_array_equal(gs.R, [0.1, 0.1])
    assert gs.model_file == "model/ur_paper.yaml"
    assert "Table IV" in gs.provenance["source"]


def test_round_trip_from_design(tmp_path, model):
    dx = lqr(model, [7.4158, 20.2363, 0, 0], 0.1)
    dy = lqr(model, [1.0, 5.0, 0.1, 0], 0.5)
    gs = GainSet.from_design("rt", dx, dy, model_file=model_file_for(MODEL_DIR / "ur_paper.yaml"),
                             description="round trip", provenance={"seed": np.int64(3), "fitness": np.float64(0.5),
                                                                   "hist": np.arange(3)})
    path = save_gainset(gs, tmp_path / "sub" / "rt.yaml")
    back = load_gainset(path)
    np.testing.assert_array_equal(back.K, gs.K)  # repr of floats is exact
    np.testing.assert_array_equal(back.Q, [[7.4158, 20.2363, 0, 0], [1, 5, 0.1, 0]])
    np.testing.assert_array_equal(back.R, [0.1, 0.5])
    assert back.provenance == {"seed": 3, "fitness": 0.5, "hist": [0, 1, 2]}
    assert back.description == "round trip" and back.model_file == "model/ur_paper.yaml"
    assert not list(path.parent.glob(".*tmp"))  # no temp file left behind
    assert dump_gainset_yaml(back) == path.read_text()


def test_gains_without_weights_and_absolute_model(tmp_path):
    doc = _doc()
    for ax in doc["axes"].values():
        del ax["Q"], ax["R"]
    doc["model"] = str(MODEL_DIR / "ur_paper.yaml")
    gs = load_gainset(_write(tmp_path, doc))
    assert gs.Q is None and gs.R is None


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.pop("axes"), "missing field 'axes'"),
    (lambda d: d.pop("name"), "missing field 'name'"),
    (lambda d: d["axes"].pop("y"), "missing field 'axes.y'"),
    (lambda d: d["axes"]["x"].pop("K"), "missing field 'axes.x.K'"),
    (lambda d: d["axes"]["x"].update(K=[1, 2, 3]), r"axes.x.K' must have 4 entries"),
    (lambda d: d["axes"]["y"].update(K=[[1, 2, 3, 4], 0, 0, 0]), r"axes.y.K\[0\]' must be a number"),
    (lambda d: d["axes"]["x"].update(K=[1, float("nan"), 3, 4]), r"axes.x.K\[1\]' must be finite"),
    (lambda d: d["axes"]["x"].update(K=[1, "abc", 3, 4]), r"axes.x.K\[1\]' must be a number"),
    (lambda d: d["axes"]["x"].update(K=[True, 1, 3, 4]), r"axes.x.K\[0\]' must be a number"),
    (lambda d: d.update(gain=1), r"unknown field\(s\) gain"),
    (lambda d: d["axes"]["x"].update(Kp=1), r"unknown field\(s\) axes.x.Kp"),
    (lambda d: d["axes"].update(z={}), r"unknown field\(s\) axes.z"),
    (lambda d: d["axes"]["x"].pop("R"), "both Q and R"),
    (lambda d: d["axes"]["x"].update(R=0.0), "R must be positive"),
    (lambda d: d["axes"]["x"].update(Q=[-1, 0, 0, 0]), "positive semi-definite"),
    (lambda d: d.update(model="model/nope.yaml"), "field 'model'.*cannot read"),
    (lambda d: d.update(provenance=[1]), "'provenance' must be a mapping"),
])
def test_bad_files_are_refused_with_file_and_field(tmp_path, mutate, match):
    doc = _doc()
    mutate(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(GainSetError, match=match) as err:
        load_gainset(path)
    assert str(path) in str(err.value)


def test_destabilising_gains_refused_with_poles(tmp_path):
    doc = _doc()
    doc["axes"]["y"]["K"] = [-1.0, 0.0, 0.0, 0.0]  # positive feedback on position
    path = _write(tmp_path, doc)
    with pytest.raises(GainSetError, match=r"axis y: .*does not stabilise.*unstable closed-loop poles 0\.7\d+\+0j"):
        load_gainset(path)


def test_not_yaml_not_mapping_unreadable(tmp_path):
    with pytest.raises(GainSetError, match="not valid YAML"):
        load_gainset(_write(tmp_path, "axes: [1, 2\n"))
    with pytest.raises(GainSetError, match="mapping"):
        load_gainset(_write(tmp_path, "- 1\n- 2\n"))
    with pytest.raises(GainSetError, match="cannot read"):
        load_gainset(tmp_path / "missing.yaml")
    with pytest.raises(GainSetError, match="known: .*paper_table_iv"):
        resolve_gainset_path("no_such_gainset")


def test_validate_gains_shapes_and_model_override(model):
    validate_gains(TABLE_IV_K, model)
    with pytest.raises(GainSetError, match=r"shape \(2, 4\)"):
        validate_gains(np.zeros((3, 4)), model)
    with pytest.raises(GainSetError, match="non-finite"):
        validate_gains([1, 2, np.inf, 4], model, where="w")
    # Passing a model checks stability on it instead of the file's: the
    # undamped pendulum with zero gains is only marginally stable.
    with pytest.raises(GainSetError, match="axis x"):
        validate_gains(np.zeros(4), model.without_damping())


def test_save_refuses_malformed_and_keeps_existing(tmp_path, model):
    path = save_gainset(GainSet("ok", TABLE_IV_K), tmp_path / "g.yaml")
    before = path.read_text()
    with pytest.raises(GainSetError):
        save_gainset(GainSet("", TABLE_IV_K), path)  # empty name would not load
    assert path.read_text() == before
    with pytest.raises(GainSetError, match="unstable closed-loop poles"):
        save_gainset(GainSet("unstable", [-1.0, 0, 0, 0]), path)
    with pytest.raises(GainSetError, match="field 'model'"):
        save_gainset(GainSet("nomodel", TABLE_IV_K, model_file="model/nope.yaml"), path)
    with pytest.raises(GainSetError, match="must be finite"):
        save_gainset(GainSet("nan", [np.nan, 0, 0, 0]), path)
    assert path.read_text() == before
    assert not list(tmp_path.glob(".*tmp"))
    with pytest.raises(GainSetError, match="shape"):
        GainSet("bad", np.zeros(3))

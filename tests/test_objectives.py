"""Tuning objectives: paper (ill-posed, checked), settle (fixed criterion), robust; files; margins."""

import numpy as np
import pytest
import yaml

from companion.design import delay_margin, lqr
from companion.model import load_model
from companion.tuning import abc_minimize
from companion.tuning.objectives import (SEARCH_SPACES, ObjectiveError, SearchSpace, batch_delay_margin,
                                         closed_loop_report, load_objective)
from companion.paths import TUNING_DIR
from companion.tuning.blas import limit_blas_threads

# The tuner's 4x4 algebra runs 3x faster single-threaded on a busy machine (companion/tuning/blas.py);
# this only lowers the thread count of this test process's OpenBLAS.
limit_blas_threads(1)

TABLE_IV_Q = [7.4158, 20.2363, 0.0, 0.0]


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def settle():
    return load_objective("settle", "paper")


def test_batch_delay_margin_matches_design(model):
    Ks = [lqr(model, q, 0.1).K for q in (TABLE_IV_Q, [0.55, 58.2, 0, 0], [100, 100, 0, 0], [1, 1, 1, 1])]
    got = batch_delay_margin(model, np.array(Ks))
    want = [delay_margin(model, K) for K in Ks]
    np.testing.assert_allclose(got, want, rtol=2e-3)


def test_paper_cost_is_50_x0_P_x0(model):
    obj = load_objective("paper", "full")
    X = np.log10([[7.4158, 20.2363, 1e-4, 1e-4, 0.1], [1.0, 5.0, 0.1, 0.01, 1.0]])
    cost = obj(X)
    q, r = obj.weights(X)
    x0 = np.array([0, 0.05, 0, 0])
    want = [50 * x0 @ lqr(model, qi, ri).P @ x0 for qi, ri in zip(q, r)]
    np.testing.assert_allclose(cost, want, rtol=1e-2)


def test_paper_objective_is_ill_posed_it_drives_q_to_the_lower_bound():
    obj = load_objective("paper", "paper")
    lo = np.array(SEARCH_SPACES["paper"].bounds)[:, 0]
    # Scaling Q down lowers J = x0' P x0 monotonically: the cost has no interior optimum ...
    scales = np.array([[a, a] for a in np.linspace(2.0, -1.0, 7)])
    assert np.all(np.diff(obj(scales)) < 0)
    # ... and the optimizer finds the corner of the box (q11 = q22 = 0.1).
    r = abc_minimize(obj, obj.space.bounds, seed=0, vectorized=True)
    np.testing.assert_allclose(r.x, lo, atol=0.05)


def test_settle_is_independent_of_the_weights_scale(model):
    # Q and R scaled together give the same K, so a fixed criterion gives the same cost.
    obj = load_objective("settle", "full")
    x = np.log10([0.55, 58.2, 1e-3, 1e-3, 0.1])
    shifted = x + 0.7  # every weight x 10^0.7
    c = obj(np.vstack([x, shifted]))
    assert c[0] == pytest.approx(c[1], rel=1e-6)


def test_settle_batch_equals_one_by_one(settle):
    X = np.log10([[7.4158, 20.2363], [0.55, 58.2], [100, 0.1], [0.1, 0.1]])
    batch = settle(X)
    single = np.array([settle(x)[0] for x in X])
    np.testing.assert_allclose(batch, single, rtol=1e-12)


def test_settle_prefers_the_fast_ridge_over_table_iv(settle):
    c_tab, c_ridge = settle(np.log10([TABLE_IV_Q[:2], [1.226, 98.87]]))
    assert c_ridge < c_tab


def test_settle_penalises_a_small_delay_margin(settle):
    ev = settle.evaluate(np.log10([[100.0, 0.1], [7.4158, 20.2363]]))
    assert ev["delay_margin"][1] > 0.1 and ev["penalty"][1] == 0.0
    # The penalty is finite and grows with the shortfall below 0.1 s.
    short = ev["delay_margin"][0] < 0.1
    assert not short or ev["penalty"][0] > 0.0


def test_design_failure_costs_a_large_finite_penalty(tmp_path):
    space = SearchSpace("zero", ("q11", "q22"), ((0.0, 1.0), (0.0, 1.0)), False, (0, 0, 0, 0), (0, 1), 0.1)
    obj = load_objective("settle", space)
    c = obj(np.array([[0.0, 0.0], [0.5, 0.5]]))
    assert c[0] == obj.failure_cost and np.isfinite(c[0])
    assert c[1] < obj.failure_cost


def test_robust_with_only_the_nominal_case_equals_settle(tmp_path, settle):
    doc = yaml.safe_load((TUNING_DIR / "robust.yaml").read_text())
    doc["variations"] = [{}]
    p = tmp_path / "nominal.yaml"
    p.write_text(yaml.safe_dump(doc))
    robust = load_objective(p, "paper")
    X = np.log10([[7.4158, 20.2363], [0.55, 58.2]])
    np.testing.assert_allclose(robust(X), settle(X), rtol=1e-12)


def test_robust_costs_more_than_nominal():
    robust = load_objective("robust", "paper")
    settle = load_objective("settle", "paper")
    X = np.log10([[7.4158, 20.2363], [0.55, 58.2]])
    assert np.all(robust(X) > settle(X))
    assert len(robust.cases) == 10


def test_table_iv_report(model):
    rep = closed_loop_report(model, lqr(model, TABLE_IV_Q, 0.1).K)
    assert rep["settling_time"] == pytest.approx(2.84, abs=0.02)
    assert rep["peak_u"] == pytest.approx(0.78)  # the clamp: Table IV's own peak
    assert rep["position_after"] < 0.01 and rep["delay_margin"] > 0.1


def _write(tmp_path, mutate):
    doc = yaml.safe_load((TUNING_DIR / "settle.yaml").read_text())
    mutate(doc)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


@pytest.mark.parametrize("mutate,msg", [
    (lambda d: d.update(extra=1), "unknown field"),
    (lambda d: d["simulation"].pop("dt"), "'dt'"),
    (lambda d: d["simulation"].update(dt=-0.1), "'dt' must be > 0"),
    (lambda d: d["criterion"].update(angle_band="1e-3"), "exponent"),
    (lambda d: d["limits"].update(speed_max=3), "unknown field"),
    (lambda d: d.update(kind="fast"), "'kind'"),
    (lambda d: d["scenarios"][0].update(x0=[0, 0.05]), "x0"),
    (lambda d: d.update(scenarios=[]), "scenarios"),
])
def test_malformed_files_name_field_and_file(tmp_path, mutate, msg):
    p = _write(tmp_path, mutate)
    with pytest.raises(ObjectiveError, match=msg) as exc:
        load_objective(p)
    assert str(p) in str(exc.value)


def test_unknown_names_are_refused():
    with pytest.raises(ObjectiveError, match="built-in names"):
        load_objective("nosuch")
    with pytest.raises(ObjectiveError, match="search space"):
        load_objective("settle", "huge")


def test_space_decode_shapes():
    q, r = SEARCH_SPACES["full"].decode(np.zeros((3, 5)))
    assert q.shape == (3, 4) and r.shape == (3,) and np.all(q == 1) and np.all(r == 1)
    q, r = SEARCH_SPACES["paper"].decode([1.0, 2.0])
    np.testing.assert_allclose(q, [[10, 100, 0, 0]])
    np.testing.assert_allclose(r, [0.1])

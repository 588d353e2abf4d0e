"""PSO optimizer (Table III settings): known optima, determinism, bounds, exact nfev, batch, workers."""

import numpy as np
import pytest

from companion.tuning import pso_minimize

from test_tuning_abc import Counter, batch, rastrigin, rosenbrock, sphere

# Table III's swarm (c1 = 1.8, c2 = 1.3, constriction 0.45) contracts fast: it nails the
# sphere and Rastrigin but stalls in Rosenbrock's valley, hence the looser tolerance there.
CASES = [
    ("sphere", sphere, [(-5, 5)] * 2, [0, 0], dict(maxiter=100), 1e-6, 1e-10),
    ("rastrigin", rastrigin, [(-5.12, 5.12)] * 2, [0, 0], dict(maxiter=100, n_particles=40), 1e-3, 1e-4),
    ("rosenbrock", rosenbrock, [(-2, 2)] * 2, [1, 1], dict(maxiter=100, n_particles=40), 0.5, 0.1),
]


@pytest.mark.parametrize("name,f,bounds,xopt,kw,xtol,ftol", CASES, ids=[c[0] for c in CASES])
def test_reaches_known_optimum(name, f, bounds, xopt, kw, xtol, ftol):
    res = [pso_minimize(f, bounds, seed=s, **kw) for s in range(5)]
    fs = np.array([r.fun for r in res])
    xs = np.array([np.abs(r.x - xopt).max() for r in res])
    assert np.median(fs) <= ftol, (name, fs)
    assert np.median(xs) <= xtol, (name, xs)


def test_table_iii_budget_and_nfev():
    counter = Counter(sphere)
    r = pso_minimize(counter, [(0.1, 100)] * 2, seed=0)
    assert r.nfev == counter.rows == 20 * (1 + 20)
    assert r.nit == 20
    assert len(r.history_fun) == r.nfev and np.all(np.diff(r.history_fun) <= 0)
    assert r.fun == r.history_fun[-1] == pytest.approx(sphere(r.x))


def test_same_seed_same_result():
    a = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=4)
    b = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=np.random.default_rng(4))
    c = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=5)
    np.testing.assert_array_equal(a.history_fun, b.history_fun)
    np.testing.assert_array_equal(a.x, b.x)
    assert not np.array_equal(a.history_fun, c.history_fun)


def test_bounds_respected_on_every_evaluation():
    lo, hi = np.array([0.1, -3.0]), np.array([100.0, 3.0])
    seen = []

    def f(x):
        seen.append(np.array(x))
        return float(np.sum((x - np.array([-50.0, 10.0])) ** 2))

    r = pso_minimize(f, list(zip(lo, hi)), seed=1, maxiter=30)
    seen = np.array(seen)
    assert np.all(seen >= lo) and np.all(seen <= hi)
    # The absorbing wall holds particles on the face nearest the outside optimum; Table III's
    # strong constriction may stall the swarm before the corner, so only the first face is sure.
    assert r.x[0] == pytest.approx(0.1) and r.fun < r.history_fun[19]


def test_maxfev_caps_exactly():
    counter = Counter(sphere)
    r = pso_minimize(counter, [(-5, 5)] * 2, seed=0, maxiter=1000, maxfev=95)
    assert r.nfev == counter.rows == 95 and "budget" in r.message
    # The final population and its costs still agree, also for the particles cut off.
    np.testing.assert_allclose(r.population_fun, [sphere(x) for x in r.population])


def test_batch_equals_one_by_one():
    a = pso_minimize(rosenbrock, [(-2, 2)] * 2, seed=2, maxiter=30)
    b = pso_minimize(batch(rosenbrock), [(-2, 2)] * 2, seed=2, maxiter=30, vectorized=True)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history_fun, b.history_fun)
    assert a.nfev == b.nfev


def test_workers_two_same_as_serial():
    a = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=9, maxiter=10)
    b = pso_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=9, maxiter=10, workers=2)
    np.testing.assert_array_equal(a.history_fun, b.history_fun)


def test_callback_stops():
    r = pso_minimize(sphere, [(-5, 5)] * 2, seed=0, callback=lambda res: res.nit >= 2)
    assert r.nit == 2 and r.nfev == 60


@pytest.mark.parametrize("kw,msg", [
    (dict(n_particles=1), "n_particles"),
    (dict(constriction=0.0), "constriction"),
    (dict(constriction=1.5), "constriction"),
    (dict(c1=-1.0), "c1"),
    (dict(c2=np.nan), "c2"),
    (dict(vectorized=True, workers=2), "workers"),
])
def test_bad_arguments_are_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        pso_minimize(sphere, [(-1, 1)] * 2, **kw)

"""ABC optimizer: known optima, determinism, bounds, exact nfev, batch == one-by-one, workers."""

import numpy as np
import pytest

from companion.tuning import abc_minimize, fitness_of_cost
from companion.tuning.abc import _neighbours


def sphere(x):
    return float(np.sum(np.asarray(x) ** 2))


def rosenbrock(x):
    return float(100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2)


def rastrigin(x):
    x = np.asarray(x)
    return float(10.0 * len(x) + np.sum(x ** 2 - 10.0 * np.cos(2.0 * np.pi * x)))


def batch(f):
    return lambda X: np.array([f(x) for x in X])


class Counter:
    """Counts rows seen by fun (picklable; used to check nfev)."""

    def __init__(self, f):
        self.f, self.rows = f, 0

    def __call__(self, x):
        self.rows += 1
        return self.f(x)


# (function, bounds, optimum x, kwargs, tolerance on |x - x*|, on f) at stated budgets.
CASES = [
    ("sphere", sphere, [(-5, 5)] * 2, [0, 0], dict(maxiter=100, limit=20), 1e-3, 1e-6),
    ("rastrigin", rastrigin, [(-5.12, 5.12)] * 2, [0, 0], dict(maxiter=300, limit=20), 1e-2, 1e-3),
    ("rosenbrock", rosenbrock, [(-2, 2)] * 2, [1, 1], dict(maxiter=300, limit=20), 0.25, 0.05),
]


@pytest.mark.parametrize("name,f,bounds,xopt,kw,xtol,ftol", CASES, ids=[c[0] for c in CASES])
def test_reaches_known_optimum(name, f, bounds, xopt, kw, xtol, ftol):
    # Median over 5 seeds: ABC is stochastic; a single unlucky run must not hide a broken search.
    res = [abc_minimize(f, bounds, seed=s, **kw) for s in range(5)]
    fs = np.array([r.fun for r in res])
    xs = np.array([np.abs(r.x - xopt).max() for r in res])
    assert np.median(fs) <= ftol, (name, fs)
    assert np.median(xs) <= xtol, (name, xs)


def test_table_ii_defaults_improve_on_random_search():
    # Table II budget (20 bees, limit 5, 20 cycles) on the sphere: far better than the initial colony.
    r = abc_minimize(sphere, [(0.1, 100)] * 2, seed=0)
    assert r.fun < 1.0  # optimum 0.02 at the (0.1, 0.1) corner; the box is 100 wide
    assert r.nit == 20


def test_same_seed_same_result_and_generator_accepted():
    a = abc_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=7)
    b = abc_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=7)
    c = abc_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=np.random.default_rng(7))
    d = abc_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=8)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history_fun, b.history_fun)
    np.testing.assert_array_equal(a.x, c.x)
    assert not np.array_equal(a.history_fun, d.history_fun)


def test_bounds_respected_on_every_evaluation():
    lo, hi = np.array([0.1, -3.0, 2.0]), np.array([100.0, 3.0, 2.5])
    seen = []

    def f(x):
        seen.append(np.array(x))
        return float(np.sum((x - np.array([-50.0, 10.0, 0.0])) ** 2))  # optimum outside the box

    r = abc_minimize(f, list(zip(lo, hi)), seed=1, maxiter=30)
    seen = np.array(seen)
    assert np.all(seen >= lo) and np.all(seen <= hi)
    np.testing.assert_allclose(r.x, [0.1, 3.0, 2.0], atol=1e-6)  # pushed onto the faces


def test_nfev_exact_and_history_consistent():
    counter = Counter(rastrigin)
    r = abc_minimize(counter, [(-5.12, 5.12)] * 2, seed=3)
    assert r.nfev == counter.rows
    # Initial colony of 20 plus 10 employed + 10 onlookers per cycle, plus scouts.
    assert r.nfev >= 20 + 20 * 20
    assert len(r.history_fun) == r.nfev
    np.testing.assert_array_equal(r.history_nfev, np.arange(1, r.nfev + 1))
    assert np.all(np.diff(r.history_fun) <= 0)
    assert r.history_fun[-1] == r.fun == pytest.approx(rastrigin(r.x))


def test_maxfev_caps_exactly():
    counter = Counter(sphere)
    r = abc_minimize(counter, [(-5, 5)] * 2, seed=0, maxiter=1000, maxfev=137)
    assert r.nfev == counter.rows == 137
    assert "budget" in r.message


def test_batch_equals_one_by_one():
    a = abc_minimize(rosenbrock, [(-2, 2)] * 2, seed=5, maxiter=40)
    calls = []

    def vec(X):
        calls.append(X.shape)
        return batch(rosenbrock)(X)

    b = abc_minimize(vec, [(-2, 2)] * 2, seed=5, maxiter=40, vectorized=True)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history_fun, b.history_fun)
    assert a.nfev == b.nfev == sum(s[0] for s in calls)
    assert all(len(s) == 2 and s[1] == 2 for s in calls)  # (S, D): one candidate per row


def test_workers_two_processes_and_map_like_same_as_serial():
    a = abc_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=11, maxiter=10)
    b = abc_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=11, maxiter=10, workers=2)
    c = abc_minimize(rastrigin, [(-5.12, 5.12)] * 2, seed=11, maxiter=10, workers=lambda f, it: list(map(f, it)))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.history_fun, b.history_fun)
    np.testing.assert_array_equal(a.history_fun, c.history_fun)


def test_callback_stops_and_sees_progress():
    seen = []

    def cb(res):
        seen.append((res.nit, res.nfev, res.fun))
        return res.nit == 3

    r = abc_minimize(sphere, [(-5, 5)] * 2, seed=0, callback=cb)
    assert r.nit == 3 and len(seen) == 3 and "callback" in r.message
    assert seen[-1][1] == r.nfev


def test_nonfinite_costs_never_win():
    def f(x):
        return np.nan if x[0] < 0 else float(np.sum(x ** 2))

    r = abc_minimize(f, [(-5, 5)] * 2, seed=0)
    assert r.x[0] >= 0 and np.isfinite(r.fun)


def test_fitness_of_cost_is_karaboga():
    np.testing.assert_allclose(fitness_of_cost([0.0, 1.0, 3.0, -2.0, np.inf]), [1.0, 0.5, 0.25, 3.0, 0.0])


def test_neighbour_changes_one_dimension_with_a_different_partner():
    rng = np.random.default_rng(0)
    X = rng.random((10, 4))
    V = _neighbours(X, np.arange(10), np.zeros(4), np.ones(4), rng)
    changed = (V != X).sum(axis=1)
    assert np.all(changed <= 1)


@pytest.mark.parametrize("kw,msg", [
    (dict(colony_size=7), "even"),
    (dict(colony_size=2), "colony_size"),
    (dict(limit=0), "limit"),
    (dict(maxiter=-1), "maxiter"),
    (dict(vectorized=True, workers=2), "workers"),
    (dict(workers=0), "workers"),
    (dict(seed="x"), "seed"),
])
def test_bad_arguments_are_refused(kw, msg):
    with pytest.raises((ValueError, TypeError), match=msg):
        abc_minimize(sphere, [(-1, 1)] * 2, **kw)


@pytest.mark.parametrize("bounds", [[(1, 1)], [(2, 1)], [(0, np.inf)], [1, 2], []])
def test_bad_bounds_are_refused(bounds):
    with pytest.raises(ValueError, match="bounds"):
        abc_minimize(sphere, bounds)

"""The one pendulum model: symbolic derivation, linearisations, integration, files."""

import numpy as np
import pytest
import sympy as sp

from companion import model as M
from companion.simulate import simulate, stack_coefficients

# Eq. 9 exactly as printed in the paper (4 significant digits).
EQ9_A_PRINTED = np.array([
    [0, 0, 1, 0],
    [0, 0, 0, 1],
    [0, 0, -0.6500, 0.6500],
    [0, -8.547, 0.5669, -0.3924],
])
EQ9_B_PRINTED = np.array([0, 0, 1, -0.872])
# Half a unit in the last printed digit of each entry.
EQ9_A_HALF_ULP = np.array([
    [0, 0, 0, 0],
    [0, 0, 0, 0],
    [0, 0, 5e-5, 5e-5],
    [0, 5e-4, 5e-5, 5e-5],
])


@pytest.fixture(scope="module")
def paper():
    return M.load_model()


@pytest.fixture(scope="module")
def symbolic_eom():
    """Lagrange's equations (eq. 4-5) derived from the kinematics of eq. 1-3.

    Point mass m_t at distance l plus a rod inertia J about its centroid
    (perpendicular to the rod), suspension point driven by a prescribed
    acceleration; NED, so the potential is -m_t g z_t.
    """
    t = sp.symbols("t")
    mt, l, g, J = sp.symbols("m_t l g J", positive=True)
    ax, ay = sp.symbols("a_x a_y")
    tx, ty = sp.Function("theta_x")(t), sp.Function("theta_y")(t)
    # Suspension point with constant acceleration (only its acceleration matters).
    vx0, vy0 = sp.symbols("v_x0 v_y0")
    rh = sp.Matrix([vx0 * t + ax * t**2 / 2, vy0 * t + ay * t**2 / 2, 0])
    T = sp.Matrix([
        [sp.cos(ty), sp.sin(tx) * sp.sin(ty), sp.cos(tx) * sp.sin(ty)],
        [0, sp.cos(tx), -sp.sin(tx)],
        [-sp.sin(ty), sp.sin(tx) * sp.cos(ty), sp.cos(tx) * sp.cos(ty)],
    ])  # eq. 1
    rt = rh + T * sp.Matrix([0, 0, l])  # eq. 3
    vt = rt.diff(t)
    # Angular velocity of the rod frame, in that frame: omega = T^T dT/dt (skew).
    W = sp.simplify(T.T * T.diff(t))
    wx2, wy2 = W[2, 1], W[0, 2]
    L = sp.Rational(1, 2) * mt * (vt.T * vt)[0] + sp.Rational(1, 2) * J * (wx2**2 + wy2**2) + mt * g * rt[2]
    eqs = [sp.diff(L.diff(q.diff(t)), t) - L.diff(q) for q in (tx, ty)]  # eq. 5
    qdd = sp.solve(eqs, [tx.diff(t, 2), ty.diff(t, 2)], dict=True)[0]
    s = sp.symbols("tx ty txd tyd")
    subs = {tx.diff(t): s[2], ty.diff(t): s[3]}
    exprs = []
    for q in (tx, ty):
        e = qdd[q.diff(t, 2)].subs(subs).subs({tx: s[0], ty: s[1]})
        exprs.append(sp.simplify(e))
    return sp.lambdify((*s, ax, ay, mt, l, g, J), exprs, "numpy")


def test_symbolic_equations_match_coded_rhs(paper, symbolic_eom):
    rng = np.random.default_rng(7)
    undamped = paper.without_damping()
    coeffs = undamped.coefficients()
    J = paper.inertia_ratio * paper.mass_pendulum * paper.length**2
    for _ in range(50):
        state = rng.uniform(-1, 1, 8) * np.array([1, 0.8, 2, 2, 1, 0.8, 2, 2])
        u = rng.uniform(-3, 3, 2)
        d = M.rhs(state, u, coeffs)
        tx, ty, txd, tyd = -state[5], state[1], -state[7], state[3]
        txdd, tydd = symbolic_eom(tx, ty, txd, tyd, u[0], u[1],
                                  paper.mass_pendulum, paper.length, paper.gravity, J)
        assert d[3] == pytest.approx(tydd, rel=1e-9, abs=1e-9)   # phi_x = theta_y
        assert d[7] == pytest.approx(-txdd, rel=1e-9, abs=1e-9)  # phi_y = -theta_x
        np.testing.assert_allclose(d[[0, 1, 4, 5]], state[[2, 3, 6, 7]])
        np.testing.assert_allclose(d[[2, 6]], u)


def test_undamped_jacobian_is_eq8(paper):
    m = paper.without_damping()
    a, b = 3 * m.gravity / (4 * m.length), 3 / (4 * m.length)
    A8 = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [0, -a, 0, 0]])
    B8 = np.array([[0], [0], [1], [-b]])
    An, Bn = M.numerical_jacobian(m)
    for axis in (slice(0, 4), slice(4, 8)):
        np.testing.assert_allclose(An[axis, axis], A8, atol=1e-6)
    np.testing.assert_allclose(Bn[0:4, 0:1], B8, atol=1e-6)
    np.testing.assert_allclose(Bn[4:8, 1:2], B8, atol=1e-6)
    # The axes are decoupled at hover (eq. 8 is block diagonal).
    assert np.abs(An[0:4, 4:8]).max() < 1e-6 and np.abs(An[4:8, 0:4]).max() < 1e-6
    assert np.abs(Bn[0:4, 1]).max() < 1e-6 and np.abs(Bn[4:8, 0]).max() < 1e-6


def test_damped_jacobian_is_eq9(paper):
    An, Bn = M.numerical_jacobian(paper)
    A, B = M.linearize(paper)
    # Numerical Jacobian of the coded nonlinear model equals the analytic eq. 9.
    np.testing.assert_allclose(An, M.linearize_2axis(paper)[0], atol=1e-6)
    np.testing.assert_allclose(Bn, M.linearize_2axis(paper)[1], atol=1e-6)
    # The velocity columns are the paper's identified numbers to 1e-6 ...
    np.testing.assert_allclose(An[2:4, 2:4], EQ9_A_PRINTED[2:4, 2:4], atol=1e-6)
    # ... and every printed entry agrees within its printed rounding.
    assert np.all(np.abs(A - EQ9_A_PRINTED) <= EQ9_A_HALF_ULP + 1e-12)
    assert abs(B[3, 0] - EQ9_B_PRINTED[3]) <= 5e-4
    np.testing.assert_allclose(Bn[0:4, 0], B.ravel(), atol=1e-6)


def test_batch_equals_scalar_integration(paper):
    rng = np.random.default_rng(3)
    x0 = rng.normal(scale=[0.2, 0.05, 0.1, 0.1, 0.2, 0.05, 0.1, 0.1], size=(16, 8))
    K = rng.uniform(0.5, 1.5, size=(16, 2, 4)) * np.array([8.6, -15.6, 6.1, 0.59])
    batch = simulate(paper, x0, K, duration=3.0, dt=0.01, accel_max=0.78)
    for i in range(16):
        one = simulate(paper, x0[i], K[i], duration=3.0, dt=0.01, accel_max=0.78)
        np.testing.assert_allclose(batch.x[:, i], one.x[:, 0], rtol=1e-12, atol=1e-12)
    # rk4_step on a single state is the same path the SITL uses.
    s = x0[0].copy()
    for k in range(300):
        u = np.clip(-np.einsum("ij,ij->i", K[0], s.reshape(2, 4)), -0.78, 0.78)
        s = M.rk4_step(s, u, 0.01, paper.coefficients())
    np.testing.assert_allclose(s, batch.x[-1, 0], rtol=1e-10, atol=1e-12)


def test_scalar_path_equals_vectorised_path(paper):
    """rk4_step_scalar (plain floats, the SITL's) and rk4_step (numpy) are the same equations."""
    rng = np.random.default_rng(5)
    coeffs = paper.coefficients()
    for _ in range(200):
        s = rng.normal(scale=[1, 0.6, 1, 1, 1, 0.6, 1, 1], size=8)
        u, d = rng.normal(size=2), rng.normal(scale=0.2, size=2)
        np.testing.assert_allclose(M.rhs_scalar(s, u[0] + d[0], u[1] + d[1], coeffs), M.rhs(s, u, coeffs, d),
                                   rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(M.rk4_step_scalar(s, u, 0.0025, coeffs, d), M.rk4_step(s, u, 0.0025, coeffs, d),
                                   rtol=1e-13, atol=1e-13)


def test_batch_of_model_variations(paper):
    models = [paper, paper.replace(length=1.2), paper.without_damping()]
    coeffs = stack_coefficients(models)
    x0 = np.zeros(8)
    x0[1] = 0.05
    batch = simulate(coeffs, np.tile(x0, (3, 1)), duration=2.0)
    for i, m in enumerate(models):
        one = simulate(m, x0, duration=2.0)
        np.testing.assert_allclose(batch.x[:, i], one.x[:, 0], rtol=1e-12, atol=1e-14)


def test_small_swing_nonlinear_matches_linear(paper):
    x0 = np.zeros(8)
    x0[1], x0[5] = 1e-4, -2e-4
    nl = simulate(paper, x0, duration=5.0)
    lin = simulate(paper, x0, duration=5.0, linear=True)
    np.testing.assert_allclose(nl.x, lin.x, atol=1e-9)


def test_energy_is_conserved_without_damping(paper):
    """Undamped, unforced: the pendulum's energy in the suspension frame is constant."""
    m = paper.without_damping()
    x0 = np.array([0, 0.6, 0, 0.3, 0, -0.4, 0, 0.8])
    tr = simulate(m, x0, duration=5.0, dt=0.002)
    phx, phy, wx, wy = (tr.x[:, 0, i] for i in (1, 5, 3, 7))
    tx, ty, txd, tyd = -phy, phx, -wy, wx
    inertia = m.mass_pendulum * m.length**2 * (1 + m.inertia_ratio)
    E = 0.5 * inertia * (txd**2 + np.cos(tx) ** 2 * tyd**2) - m.mass_pendulum * m.gravity * m.length * np.cos(tx) * np.cos(ty)
    assert np.ptp(E) < 1e-6 * abs(E[0])


def test_table1_values_loaded(paper):
    assert (paper.mass_suspension, paper.mass_pendulum, paper.length, paper.gravity) == (10.0, 20.0, 0.86, 9.8)
    assert paper.k == pytest.approx(3 / (4 * 0.86))


@pytest.mark.parametrize("text, message", [
    ("mass_pendulum: 20\nlength: 0.86\ngravity: 9.8\n", "missing field 'mass_suspension'"),
    ("mass_suspension: 10\nmass_pendulum: 20\nlength: -1\ngravity: 9.8\n", "field 'length' must be a finite positive"),
    ("mass_suspension: 10\nmass_pendulum: abc\nlength: 1\ngravity: 9.8\n", "field 'mass_pendulum' must be a number"),
    ("mass_suspension: 10\nmass_pendulum: 20\nlength: .nan\ngravity: 9.8\n", "field 'length'"),
    ("mass_suspension: 10\nmass_pendulum: 20\nlength: 1\ngravity: 9.8\nlenght: 2\n", "unknown field(s) lenght"),
    ("mass_suspension: 10\nmass_pendulum: 20\nlength: 1\ngravity: 9.8\neq9_velocity_terms: {xdd_xd: 1}\n",
     "missing field 'eq9_velocity_terms.xdd_phid'"),
    ("- just\n- a list\n", "expected a mapping"),
    ("mass_suspension: [1\n", "not valid YAML"),
])
def test_bad_model_files_name_field_and_file(tmp_path, text, message):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(M.ModelError) as err:
        M.load_model(f)
    assert message in str(err.value)
    assert str(f) in str(err.value)


def test_missing_model_file(tmp_path):
    with pytest.raises(M.ModelError, match="cannot read model file"):
        M.load_model(tmp_path / "nope.yaml")

"""The pendulum model of the unmanned rotorcraft: one source of truth.

The rotorcraft hangs below its suspension point ``O_h`` like a physical
pendulum (Sun & Duan, Figure 3).  The suspension point is driven by a
commanded horizontal acceleration; the pendulum answers to the *actual*
acceleration of the suspension point, which also carries the aerodynamic
drag identified in the paper's eq. 9.

State and input (NED, SI units, radians; see ``docs/conventions.md``)

=====  ==========  =======  ===================================================
index  symbol      unit     meaning
=====  ==========  =======  ===================================================
0      x           m        suspension point north of the hover point
1      phi_x       rad      swing in the x (north) axis, positive when the mass
                            is north of the suspension point (= pitch)
2      x_dot       m/s      north velocity of the suspension point
3      phi_x_dot   rad/s    rate of phi_x
4      y           m        suspension point east of the hover point
5      phi_y       rad      swing in the y (east) axis, positive when the mass
                            is east of the suspension point (= -roll)
6      y_dot       m/s      east velocity of the suspension point
7      phi_y_dot   rad/s    rate of phi_y
=====  ==========  =======  ===================================================

=====  ======  =======  ========================================================
input  symbol  unit     meaning
=====  ======  =======  ========================================================
0      u_x     m/s^2    commanded north acceleration of the suspension point
1      u_y     m/s^2    commanded east acceleration of the suspension point
=====  ======  =======  ========================================================

The per-axis state ``[x, phi_x, x_dot, phi_x_dot]`` is the paper's ``X_x``
(eq. 8, eq. 9) and the 8-vector is ``[X_x; X_y]``.

Equations of motion
-------------------
With the paper's angles ``theta_x = -phi_y`` and ``theta_y = phi_x`` (the
rotation ``T = R_y(theta_y) R_x(theta_x)`` of eq. 1), a point mass ``m_t`` at
distance ``l`` plus a rod inertia ``J = kappa m_t l^2`` about its centroid,
and the suspension acceleration ``a = (a_x, a_y, 0)``, the Lagrangian of eq.
4 gives (derived in ``docs/model.md``, checked symbolically in the tests)::

    theta_x_dd = k (a_x sx sy + a_y cx - g sx cy) - sx cx theta_y_d**2
    theta_y_dd = -k (a_x cy + g sy) / cx + 2 tan(theta_x) theta_x_d theta_y_d

with ``k = 1 / ((1 + kappa) l)`` (``3 / (4 l)`` for the paper's rod) and
``s*, c*`` the sines and cosines of ``theta_x``, ``theta_y``.  The printed eq.
6 and 7 are damaged; these are not copied from them.

Aerodynamic terms (eq. 9), per axis::

    a       = u + d + c_sv * v + c_sw * phi_dot          (suspension point)
    phi_dd += c_pv * v + c_pw * phi_dot                  (pendulum's own)

where ``d`` is an external disturbance acceleration (the paper's ``x_g``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import yaml

from .paths import MODEL_DIR

__all__ = [
    "STATE_NAMES",
    "AXIS_STATE_NAMES",
    "ModelError",
    "PendulumModel",
    "Coefficients",
    "DEFAULT_MODEL_FILE",
    "load_model",
    "rhs",
    "rk4_step",
    "rhs_scalar",
    "rk4_step_scalar",
    "linearize",
    "linearize_2axis",
    "numerical_jacobian",
]

STATE_NAMES = ("x", "phi_x", "x_dot", "phi_x_dot", "y", "phi_y", "y_dot", "phi_y_dot")
AXIS_STATE_NAMES = ("pos", "phi", "vel", "phi_dot")

#: The embedded default model: Table I of the paper.
DEFAULT_MODEL_FILE = MODEL_DIR / "ur_paper.yaml"


class ModelError(ValueError):
    """A model file or model parameter is missing, malformed or unphysical."""


class Coefficients(NamedTuple):
    """Numbers the right-hand side needs; floats, or arrays broadcasting over a batch.

    ``k`` [1/m] is ``1 / ((1 + kappa) l)``, ``g`` [m/s^2]; ``c_sv`` [1/s],
    ``c_sw`` [m/(s rad)] act on the suspension point; ``c_pv`` [rad/(m s)],
    ``c_pw`` [1/s] on the swing.
    """

    k: float | np.ndarray
    g: float | np.ndarray
    c_sv: float | np.ndarray
    c_sw: float | np.ndarray
    c_pv: float | np.ndarray
    c_pw: float | np.ndarray


def _positive(name: str, value, source: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{source}: field '{name}' must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ModelError(f"{source}: field '{name}' must be a finite positive number, got {value!r}")
    return v


def _finite(name: str, value, source: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{source}: field '{name}' must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ModelError(f"{source}: field '{name}' must be finite, got {value!r}")
    return v


@dataclasses.dataclass(frozen=True)
class PendulumModel:
    """Physical parameters of the two-axis pendulum.

    Parameters
    ----------
    mass_suspension : float
        ``m`` [kg], mass of the suspension centre.  With an acceleration input
        it does not enter the dynamics; it is kept for the record and for
        force/thrust conversions.
    mass_pendulum : float
        ``m_t`` [kg].
    length : float
        ``l`` [m], suspension point to the pendulum mass.
    gravity : float
        ``g`` [m/s^2].
    inertia_ratio : float
        ``kappa = J / (m_t l^2)``, rod inertia about the centroid; 1/3 in the paper.
    c_sv, c_sw : float
        Suspension-point drag: ``a = u + c_sv v + c_sw phi_dot`` [1/s], [m/(s rad)].
    c_pv, c_pw : float
        The pendulum's own aerodynamic terms: ``phi_dd += c_pv v + c_pw phi_dot``.
    name, source : str
        Where the numbers came from.
    """

    mass_suspension: float
    mass_pendulum: float
    length: float
    gravity: float
    inertia_ratio: float = 1.0 / 3.0
    c_sv: float = 0.0
    c_sw: float = 0.0
    c_pv: float = 0.0
    c_pw: float = 0.0
    name: str = "unnamed"
    source: str = ""

    def __post_init__(self):
        where = self.source or self.name
        for f in ("mass_suspension", "mass_pendulum", "length", "gravity"):
            object.__setattr__(self, f, _positive(f, getattr(self, f), where))
        object.__setattr__(self, "inertia_ratio", _finite("inertia_ratio", self.inertia_ratio, where))
        if self.inertia_ratio < 0.0:
            raise ModelError(f"{where}: field 'inertia_ratio' must be >= 0, got {self.inertia_ratio!r}")
        for f in ("c_sv", "c_sw", "c_pv", "c_pw"):
            object.__setattr__(self, f, _finite(f, getattr(self, f), where))

    # -- derived quantities -------------------------------------------------
    @property
    def k(self) -> float:
        """Coupling ``1 / ((1 + kappa) l)`` [1/m]: ``3 / (4 l)`` for the paper's rod."""
        return 1.0 / ((1.0 + self.inertia_ratio) * self.length)

    @property
    def omega_n(self) -> float:
        """Undamped small-swing natural frequency ``sqrt(k g)`` [rad/s]."""
        return math.sqrt(self.k * self.gravity)

    @property
    def period(self) -> float:
        """Undamped small-swing period [s]."""
        return 2.0 * math.pi / self.omega_n

    @property
    def damped(self) -> bool:
        return any((self.c_sv, self.c_sw, self.c_pv, self.c_pw))

    def coefficients(self) -> Coefficients:
        return Coefficients(self.k, self.gravity, self.c_sv, self.c_sw, self.c_pv, self.c_pw)

    def without_damping(self) -> "PendulumModel":
        """The same pendulum with the aerodynamic terms off (eq. 8)."""
        return dataclasses.replace(self, c_sv=0.0, c_sw=0.0, c_pv=0.0, c_pw=0.0)

    def replace(self, **changes) -> "PendulumModel":
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_eq9_terms(cls, *, xdd_xd, xdd_phid, phidd_xd, phidd_phid, **physical) -> "PendulumModel":
        """Build from eq. 9's velocity columns (identified at this length).

        The suspension point gets the x_ddot row as drag; the pendulum already
        feels that drag through ``-k a``, so its own terms are what remains of
        the phi_ddot row.
        """
        base = cls(**physical)
        k = base.k
        return dataclasses.replace(
            base,
            c_sv=float(xdd_xd),
            c_sw=float(xdd_phid),
            c_pv=float(phidd_xd) + k * float(xdd_xd),
            c_pw=float(phidd_phid) + k * float(xdd_phid),
        )


_REQUIRED = ("mass_suspension", "mass_pendulum", "length", "gravity")
_EQ9_KEYS = ("xdd_xd", "xdd_phid", "phidd_xd", "phidd_phid")
_KNOWN = set(_REQUIRED) | {"name", "source", "inertia_ratio", "eq9_velocity_terms"}


def load_model(path: str | Path | None = None) -> PendulumModel:
    """Load and validate a model file (YAML); the default is Table I.

    Raises
    ------
    ModelError
        Naming the file and the field for anything missing, unknown or invalid.
    """
    path = Path(path) if path is not None else DEFAULT_MODEL_FILE
    where = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ModelError(f"{where}: cannot read model file ({exc.strerror or exc})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ModelError(f"{where}: not valid YAML ({exc})") from None
    if not isinstance(doc, dict):
        raise ModelError(f"{where}: expected a mapping of model fields at the top level")
    unknown = sorted(set(doc) - _KNOWN)
    if unknown:
        raise ModelError(f"{where}: unknown field(s) {', '.join(unknown)}")
    for f in _REQUIRED:
        if f not in doc or doc[f] is None:
            raise ModelError(f"{where}: missing field '{f}'")
    physical = {f: _positive(f, doc[f], where) for f in _REQUIRED}
    physical["inertia_ratio"] = _finite("inertia_ratio", doc.get("inertia_ratio", 1.0 / 3.0), where)
    physical["name"] = str(doc.get("name", path.stem))
    physical["source"] = where
    terms = doc.get("eq9_velocity_terms")
    if terms is None:
        return PendulumModel(**physical)
    if not isinstance(terms, dict):
        raise ModelError(f"{where}: field 'eq9_velocity_terms' must be a mapping of {', '.join(_EQ9_KEYS)}")
    bad = sorted(set(terms) - set(_EQ9_KEYS))
    if bad:
        raise ModelError(f"{where}: unknown field(s) eq9_velocity_terms.{', eq9_velocity_terms.'.join(bad)}")
    vals = {}
    for key in _EQ9_KEYS:
        if key not in terms:
            raise ModelError(f"{where}: missing field 'eq9_velocity_terms.{key}'")
        vals[key] = _finite(f"eq9_velocity_terms.{key}", terms[key], where)
    return PendulumModel.from_eq9_terms(**vals, **physical)


# -- dynamics -------------------------------------------------------------------

def _swing_accelerations(ax, ay, phi_x, phi_y, w_x, w_y, k, g, sin, cos):
    """``(phi_x_dd, phi_y_dd)`` from the suspension acceleration: the equations of motion, once.

    Written in the paper's angles (``theta_x = -phi_y``, ``theta_y = phi_x``);
    ``sin``/``cos`` are numpy's for arrays or :mod:`math`'s for the scalar path.
    The pendulum's own aerodynamic terms are added by the callers.
    """
    tx, ty, txd, tyd = -phi_y, phi_x, -w_y, w_x
    sx, cx, sy, cy = sin(tx), cos(tx), sin(ty), cos(ty)
    txdd = k * (ax * sx * sy + ay * cx - g * sx * cy) - sx * cx * tyd * tyd
    tydd = -k * (ax * cy + g * sy) / cx + 2.0 * (sx / cx) * txd * tyd
    return tydd, -txdd


def rhs(state, u, coeffs: Coefficients, disturbance=0.0) -> np.ndarray:
    """Time derivative of the two-axis nonlinear model (vectorised).

    Parameters
    ----------
    state : array_like, shape (..., 8)
        See the module table; any leading batch shape.
    u : array_like, shape (..., 2)
        Commanded suspension acceleration ``[u_x, u_y]`` [m/s^2].
    coeffs : Coefficients
        From :meth:`PendulumModel.coefficients`; fields may be arrays that
        broadcast against the batch shape (model variations per trajectory).
    disturbance : array_like, shape (..., 2) or scalar
        External acceleration of the suspension point [m/s^2], added to ``u``.

    Returns
    -------
    ndarray, shape (..., 8)
    """
    state = np.asarray(state, dtype=float)
    u = np.asarray(u, dtype=float) + disturbance
    k, g, c_sv, c_sw, c_pv, c_pw = coeffs
    vx, wx = state[..., 2], state[..., 3]
    vy, wy = state[..., 6], state[..., 7]
    ax = u[..., 0] + c_sv * vx + c_sw * wx
    ay = u[..., 1] + c_sv * vy + c_sw * wy
    pxdd, pydd = _swing_accelerations(ax, ay, state[..., 1], state[..., 5], wx, wy, k, g, np.sin, np.cos)

    out = np.empty(np.broadcast_shapes(state.shape, np.shape(ax) + (8,)))
    out[..., 0] = vx
    out[..., 1] = wx
    out[..., 2] = ax
    out[..., 3] = pxdd + c_pv * vx + c_pw * wx
    out[..., 4] = vy
    out[..., 5] = wy
    out[..., 6] = ay
    out[..., 7] = pydd + c_pv * vy + c_pw * wy
    return out


def rk4_step(state, u, dt: float, coeffs: Coefficients, disturbance=0.0) -> np.ndarray:
    """One classical Runge-Kutta step with the input held over the step (vectorised).

    Shapes as in :func:`rhs`; works on one state or a batch.  For one state
    in a tight loop (the SITL) :func:`rk4_step_scalar` is several times faster.
    """
    k1 = rhs(state, u, coeffs, disturbance)
    k2 = rhs(state + 0.5 * dt * k1, u, coeffs, disturbance)
    k3 = rhs(state + 0.5 * dt * k2, u, coeffs, disturbance)
    k4 = rhs(state + dt * k3, u, coeffs, disturbance)
    return state + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def rhs_scalar(state, ax_cmd: float, ay_cmd: float, coeffs: Coefficients) -> tuple:
    """:func:`rhs` for one state in plain floats (no numpy overhead).

    ``state`` is a sequence of 8 floats; ``ax_cmd, ay_cmd`` already include
    any disturbance.  Returns a tuple of 8 floats.
    """
    k, g, c_sv, c_sw, c_pv, c_pw = coeffs
    _, px, vx, wx, _, py, vy, wy = state
    ax = ax_cmd + c_sv * vx + c_sw * wx
    ay = ay_cmd + c_sv * vy + c_sw * wy
    pxdd, pydd = _swing_accelerations(ax, ay, px, py, wx, wy, k, g, math.sin, math.cos)
    return (vx, wx, ax, pxdd + c_pv * vx + c_pw * wx, vy, wy, ay, pydd + c_pv * vy + c_pw * wy)


def rk4_step_scalar(state, u, dt: float, coeffs: Coefficients, disturbance=(0.0, 0.0)) -> list:
    """:func:`rk4_step` for one state in plain floats: the SITL's physics step.

    Parameters
    ----------
    state : sequence of 8 floats
    u, disturbance : sequence of 2 floats [m/s^2]
    dt : float [s]
    coeffs : Coefficients (floats)

    Returns
    -------
    list of 8 floats
    """
    ax, ay = float(u[0]) + float(disturbance[0]), float(u[1]) + float(disturbance[1])
    s0 = [float(v) for v in state]
    h2 = 0.5 * dt
    k1 = rhs_scalar(s0, ax, ay, coeffs)
    k2 = rhs_scalar([s + h2 * d for s, d in zip(s0, k1)], ax, ay, coeffs)
    k3 = rhs_scalar([s + h2 * d for s, d in zip(s0, k2)], ax, ay, coeffs)
    k4 = rhs_scalar([s + dt * d for s, d in zip(s0, k3)], ax, ay, coeffs)
    h6 = dt / 6.0
    return [s + h6 * (a + 2.0 * (b + c) + d) for s, a, b, c, d in zip(s0, k1, k2, k3, k4)]


# -- linear models --------------------------------------------------------------

def linearize(model: PendulumModel) -> tuple[np.ndarray, np.ndarray]:
    """Analytic per-axis linear model at hover (eq. 9; eq. 8 without damping).

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 1)
        For the state ``[pos, phi, vel, phi_dot]`` and input ``u`` of one axis.
    """
    k, g, c_sv, c_sw, c_pv, c_pw = model.coefficients()
    A = np.array([
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, c_sv, c_sw],
        [0.0, -k * g, c_pv - k * c_sv, c_pw - k * c_sw],
    ])
    B = np.array([[0.0], [0.0], [1.0], [-k]])
    return A, B


def linearize_2axis(model: PendulumModel) -> tuple[np.ndarray, np.ndarray]:
    """Block-diagonal eq. 8/9 for the 8-state vector: A (8, 8), B (8, 2)."""
    A, B = linearize(model)
    Z4, Z1 = np.zeros((4, 4)), np.zeros((4, 1))
    return np.block([[A, Z4], [Z4, A]]), np.block([[B, Z1], [Z1, B]])


def numerical_jacobian(model: PendulumModel, state=None, u=None, eps: float = 1e-6):
    """Central-difference Jacobians of :func:`rhs` at ``state``, ``u`` (default hover).

    Returns A (8, 8) and B (8, 2).
    """
    coeffs = model.coefficients()
    x0 = np.zeros(8) if state is None else np.asarray(state, dtype=float)
    u0 = np.zeros(2) if u is None else np.asarray(u, dtype=float)
    A = np.empty((8, 8))
    B = np.empty((8, 2))
    for i in range(8):
        d = np.zeros(8)
        d[i] = eps
        A[:, i] = (rhs(x0 + d, u0, coeffs) - rhs(x0 - d, u0, coeffs)) / (2 * eps)
    for j in range(2):
        d = np.zeros(2)
        d[j] = eps
        B[:, j] = (rhs(x0, u0 + d, coeffs) - rhs(x0, u0 - d, coeffs)) / (2 * eps)
    return A, B

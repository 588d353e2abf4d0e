"""LQR design of the per-axis swing damper, and closed-loop checks.

Sign convention (python-control's): ``K = R^-1 B^T P`` and ``u = -K x``.  The
paper's step 6 prints ``K = -R^-1 B^T P`` together with ``u = -K x``; that is
a sign slip, since Table IV's K is the positive-definite-cost gain of this
convention (see ``docs/reproduction.md``).

All functions are pure; they take the per-axis ``A`` (4, 4) and ``B`` (4, 1)
of :func:`companion.model.linearize`, or a model.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .model import PendulumModel, linearize

__all__ = [
    "DesignError",
    "LQRDesign",
    "lqr",
    "check_weights",
    "closed_loop_poles",
    "is_stable",
    "loop_transfer",
    "gain_margin",
    "delay_margin",
]


class DesignError(ValueError):
    """Weights, model or gains that give no valid, stabilising design."""


@dataclasses.dataclass(frozen=True)
class LQRDesign:
    """An LQR design for one axis.

    Attributes
    ----------
    K : ndarray, shape (4,)
        Gain row ``[k_pos, k_phi, k_vel, k_phi_dot]`` with ``u = -K x``.
    P : ndarray, shape (4, 4)
        Riccati solution.
    poles : ndarray, shape (4,), complex
        Eigenvalues of ``A - B K`` [1/s].
    Q : ndarray, shape (4, 4)
    R : float
    """

    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    Q: np.ndarray
    R: float


def _ab(model_or_ab):
    if isinstance(model_or_ab, PendulumModel):
        return linearize(model_or_ab)
    A, B = model_or_ab
    return np.asarray(A, dtype=float), np.asarray(B, dtype=float).reshape(-1, 1)


def check_weights(Q, R) -> tuple[np.ndarray, float]:
    """Validate LQR weights; returns ``Q`` as a (4, 4) array and ``R`` as a float.

    ``Q`` may be a vector of the 4 diagonal entries or a 4x4 matrix; it must
    be finite, symmetric and positive semi-definite.  ``R`` must be a finite
    positive scalar (one input per axis).
    """
    Q = np.asarray(Q, dtype=float)
    if Q.shape == (4,):
        Q = np.diag(Q)
    if Q.shape != (4, 4):
        raise DesignError(f"Q must be 4 diagonal entries or a 4x4 matrix; got shape {Q.shape}")
    if not np.all(np.isfinite(Q)):
        raise DesignError("Q has non-finite entries")
    if not np.allclose(Q, Q.T, rtol=0, atol=1e-12 * max(1.0, np.abs(Q).max())):
        raise DesignError("Q must be symmetric")
    eig = np.linalg.eigvalsh(Q)
    if eig.min() < -1e-12 * max(1.0, np.abs(eig).max()):
        raise DesignError(f"Q must be positive semi-definite; its smallest eigenvalue is {eig.min():.6g}")
    R_arr = np.asarray(R, dtype=float)
    if R_arr.size != 1:
        raise DesignError(f"R must be a scalar for the single-input axis; got shape {R_arr.shape}")
    r = float(R_arr.reshape(()))
    if not math.isfinite(r) or r <= 0.0:
        raise DesignError(f"R must be positive definite (a finite scalar > 0); got {r!r}")
    return Q, r


def _check_stabilizable(A, B):
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -1e-12:
            rank = np.linalg.matrix_rank(np.hstack([A - lam * np.eye(n), B]), tol=1e-9)
            if rank < n:
                raise DesignError(f"(A, B) is not stabilisable: the mode at {lam:.4g} is uncontrollable")


def lqr(model_or_ab, Q, R) -> LQRDesign:
    """Continuous-time LQR for one axis.

    Parameters
    ----------
    model_or_ab : PendulumModel or (A, B)
        A model (its eq. 9 linearisation is used) or per-axis matrices.
    Q : array_like, shape (4,) or (4, 4)
    R : float

    Raises
    ------
    DesignError
        Bad weights, an unstabilisable pair, or a Riccati equation without a
        stabilising solution (e.g. an undetectable unstable mode in Q).
    """
    import control as ct  # here, not at import: python-control costs ~1 s at CLI start-up

    A, B = _ab(model_or_ab)
    Q, r = check_weights(Q, R)
    _check_stabilizable(A, B)
    try:
        K, P, poles = ct.lqr(A, B, Q, np.array([[r]]))
    except Exception as exc:  # python-control raises several types here
        raise DesignError(f"no stabilising LQR solution for Q={np.diag(Q).tolist()}, R={r}: {exc}") from None
    K = np.asarray(K, dtype=float).reshape(4)
    poles = np.linalg.eigvals(A - B @ K[None, :])
    if not np.all(poles.real < 0):
        raise DesignError(f"LQR gave a closed loop that is not asymptotically stable: poles {poles}")
    return LQRDesign(K=K, P=np.asarray(P, dtype=float), poles=poles, Q=Q, R=r)


def closed_loop_poles(model_or_ab, K) -> np.ndarray:
    """Eigenvalues of ``A - B K`` for a per-axis gain row ``K`` (4,)."""
    A, B = _ab(model_or_ab)
    K = np.asarray(K, dtype=float).reshape(1, 4)
    return np.linalg.eigvals(A - B @ K)


def is_stable(model_or_ab, K, margin: float = 0.0) -> bool:
    """True when every closed-loop pole has real part below ``-margin``."""
    return bool(np.all(closed_loop_poles(model_or_ab, K).real < -margin))


def loop_transfer(model_or_ab, K, w) -> np.ndarray:
    """``L(jw) = K (jwI - A)^-1 B``, the loop broken at the plant input, at ``w`` [rad/s]."""
    A, B = _ab(model_or_ab)
    K = np.asarray(K, dtype=float).reshape(1, 4)
    w = np.atleast_1d(np.asarray(w, dtype=float))
    eye = np.eye(A.shape[0])
    return np.array([(K @ np.linalg.solve(1j * wi * eye - A, B))[0, 0] for wi in w])


def gain_margin(model_or_ab, K) -> tuple[float, float]:
    """Range ``(low, high)`` of a scalar loop-gain factor that keeps ``A - a B K`` stable.

    Found from the closed-loop poles, so it holds for any crossing count;
    ``high`` is ``inf`` where no finite factor destabilises (LQR's classic
    ``[1/2, inf)`` guarantee is a subset of this range).
    """
    A, B = _ab(model_or_ab)
    K = np.asarray(K, dtype=float).reshape(1, 4)
    if not is_stable((A, B), K):
        raise DesignError("gain margin of an unstable closed loop is undefined")

    def stable(a):
        return bool(np.all(np.linalg.eigvals(A - a * B @ K).real < 0))

    def edge(lo, hi):  # lo stable, hi unstable
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        return lo

    low = 0.0 if stable(1e-9) else edge(1.0, 0.0)
    high = math.inf
    a = 1.0
    while a < 1e6:
        if not stable(a * 2.0):
            high = edge(a, a * 2.0)
            break
        a *= 2.0
    return low, high


def delay_margin(model_or_ab, K, w_max: float = 1e3, n: int = 20000) -> float:
    """Smallest pure input delay [s] that destabilises the loop ``u = -K x``.

    At each gain crossover ``|L(jw)| = 1`` a delay ``tau`` adds phase
    ``-w tau``; the loop goes unstable at ``tau = ((arg L + pi) mod 2 pi) / w``.
    Returns ``inf`` if ``|L|`` never crosses 1.
    """
    A, B = _ab(model_or_ab)
    if not is_stable((A, B), K):
        raise DesignError("delay margin of an unstable closed loop is undefined")
    w = np.logspace(-3, math.log10(w_max), n)
    mag = np.abs(loop_transfer((A, B), K, w)) - 1.0
    idx = np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]
    best = math.inf
    for i in idx:
        lo, hi = w[i], w[i + 1]
        for _ in range(60):  # bisection on |L| - 1
            mid = math.sqrt(lo * hi)
            m = abs(loop_transfer((A, B), K, mid)[0]) - 1.0
            if np.sign(m) == np.sign(mag[i]):
                lo = mid
            else:
                hi = mid
        wc = math.sqrt(lo * hi)
        phase = float(np.angle(loop_transfer((A, B), K, wc)[0]))
        tau = ((phase + math.pi) % (2 * math.pi)) / wc
        best = min(best, tau)
    return best

"""Costs over LQR weights for the tuner: ``paper``, ``settle`` and ``robust``.

An :class:`Objective` maps a batch of decision vectors ``X`` (S, D) of a
:class:`SearchSpace` to costs (S,) (lower is better), with ONE batched call of
:func:`companion.simulate.simulate` for the whole batch.  Its numbers come from
a YAML file in ``params/tuning/`` (see ``docs/tuning.md``); nothing numeric is
hidden here except the two search spaces.

Kinds
-----
``paper``
    Sun & Duan's step 4 taken literally: ``cost = 50 J`` (the paper's
    fitness is ``f = 1 / (50 J)``) with ``J = integral (x'Qx + u'Ru) dt`` on
    the linear closed loop from ``x0 = [0, 0.05, 0, 0]``, using the very
    ``Q`` and ``R`` being optimised.  Since ``J = x0' P x0`` and ``P`` grows
    with ``Q``, this is not well posed (``docs/tuning.md``).
``settle``
    A fixed criterion, independent of the decision variables, on the
    nonlinear two-axis model with the command clamped at ``accel_max``::

        sum over scenarios s of  w_s * [ w_out  int (t/T)^p n_out(phi, b_phi) dt
                                       + w_phi  int (t/T)^p e(phi, b_phi) dt
                                       + w_pos  int (t/T)^p e(pos, b_pos) dt
                                       + w_u    int |u|^2 / u_ref^2 dt ] / T

    where ``n_out`` counts the axes whose swing is outside the settling band
    ``b_phi`` (the time-weighted time outside the band), and
    ``e(z, b) = sum over both axes of log(1 + |z| / b)`` is an error measured
    relative to a band (logarithmic, so the small late errors that decide
    settling are not swamped by the large early ones); plus penalties ``penalty * relative
    violation`` for an angle above ``angle_max``, a position excursion above
    ``position_max``, a final position error above ``final_position_max``
    and a delay margin below ``delay_margin_min``.
``robust``
    The ``settle`` criterion over declared model variations (length, mass,
    damping scale, actuator lag, telemetry delay), combined as
    ``mean_weight * mean + worst_weight * max``.

A weight set whose LQR design fails (:class:`companion.design.DesignError`)
or whose simulation is not finite costs ``failure_cost``, a large finite number.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..design import DesignError, lqr
from ..gains import resolve_model_path
from ..metrics import settling_time
from ..model import PendulumModel, linearize, load_model
from ..paths import PARAMS_DIR, TUNING_DIR
from ..simulate import simulate, stack_coefficients

__all__ = [
    "ObjectiveError",
    "SearchSpace",
    "SEARCH_SPACES",
    "Objective",
    "load_objective",
    "resolve_objective_path",
    "batch_delay_margin",
    "closed_loop_report",
    "BUILTIN_OBJECTIVES",
]

BUILTIN_OBJECTIVES = ("settle", "paper", "robust")


class ObjectiveError(ValueError):
    """A malformed objective file (the message names the field and the file)."""


# -- search spaces -------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SearchSpace:
    """How a decision vector ``x`` (D,) maps to the LQR weights ``diag(Q)``, ``R``.

    Attributes
    ----------
    name : str
    names : tuple of str
        Decision variable names.
    bounds : tuple of (low, high)
        In decision units: the weights themselves, or their log10 when ``log``.
    log : bool
        Decision variables are ``log10`` of the weights.
    fixed_q : tuple of 4 float or None
        ``diag(Q)`` template; decision variables fill the indices ``q_index``.
    q_index : tuple of int
    fixed_r : float or None
        ``R`` when it is not a decision variable.
    """

    name: str
    names: tuple
    bounds: tuple
    log: bool
    fixed_q: tuple
    q_index: tuple
    fixed_r: float | None

    @property
    def dim(self) -> int:
        return len(self.names)

    def decode(self, X) -> tuple[np.ndarray, np.ndarray]:
        """``(diag(Q) (S, 4), R (S,))`` for decision vectors ``X`` (S, D) or (D,)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.dim:
            raise ValueError(f"space '{self.name}' has {self.dim} decision variables; got shape {X.shape}")
        W = 10.0 ** X if self.log else X
        q = np.tile(np.asarray(self.fixed_q, dtype=float), (len(X), 1))
        q[:, list(self.q_index)] = W[:, : len(self.q_index)]
        r = np.full(len(X), self.fixed_r) if self.fixed_r is not None else W[:, len(self.q_index)]
        return q, r

    def encode(self, q, r) -> np.ndarray:
        """Decision vector (D,) of weights ``diag(Q)`` (4,) and ``R``; inverse of :meth:`decode`.

        Raises ValueError when the weights are not in this space (fixed entries
        differ, or a zero weight in a log space).
        """
        q = np.asarray(q, dtype=float).reshape(4)
        free = list(self.q_index)
        fixed = [i for i in range(4) if i not in free]
        if not np.allclose(q[fixed], np.asarray(self.fixed_q)[fixed]) or (
                self.fixed_r is not None and not np.isclose(r, self.fixed_r)):
            raise ValueError(f"weights Q={q.tolist()}, R={r} are not in space '{self.name}'")
        w = list(q[free]) + ([] if self.fixed_r is not None else [float(r)])
        w = np.array(w)
        if self.log:
            if np.any(w <= 0):
                raise ValueError(f"space '{self.name}' is logarithmic: weights must be > 0")
            return np.log10(w)
        return w

    def describe(self) -> dict:
        return {"name": self.name, "variables": list(self.names), "bounds": [list(b) for b in self.bounds],
                "log10": self.log, "fixed_q": list(self.fixed_q), "fixed_r": self.fixed_r}


#: ``paper``: Table II's D = 2, (q11, q22) in [0.1, 100], q33 = q44 = 0 and
#: R = 0.1 (the R that reproduces Table IV's K; the text's R = 1 does not),
#: searched as log10 over the same box: the fastest-settling designs lie on a
#: narrow ridge q11 / q22 ~ 0.012 near the small-q11 edge, which a linear
#: search of a 0.1..100 box almost never samples (docs/tuning.md).
#: ``full``: log10 of (q11, q22, q33, q44, R), D = 5.  Only Q/R matters to K,
#: so one direction of this space is redundant; log scale because useful
#: weights span decades.
SEARCH_SPACES = {
    "paper": SearchSpace("paper", ("log10_q11", "log10_q22"), ((-1.0, 2.0), (-1.0, 2.0)), True,
                         (0.0, 0.0, 0.0, 0.0), (0, 1), 0.1),
    "full": SearchSpace("full", ("log10_q11", "log10_q22", "log10_q33", "log10_q44", "log10_R"),
                        ((-2.0, 3.0), (-2.0, 3.0), (-4.0, 2.0), (-4.0, 2.0), (-3.0, 1.0)), True,
                        (0.0, 0.0, 0.0, 0.0), (0, 1, 2, 3), None),
}


# -- delay margin for a batch of gains ----------------------------------------------

_W_GRID = np.logspace(-2, 3, 4000)


def batch_delay_margin(model_or_ab, K, w=_W_GRID) -> np.ndarray:
    """Delay margins [s] of many gain rows at once (same definition as
    :func:`companion.design.delay_margin`).

    ``L(jw) = K (jwI - A)^-1 B`` with the frequency response of the plant
    computed once for all gains; each crossing ``|L| = 1`` on the grid is
    located by interpolation in ``log w`` and gives ``((arg L + pi) mod 2 pi) / w_c``.

    Parameters
    ----------
    model_or_ab : PendulumModel or (A, B)
    K : array_like, shape (S, 4)
        Gain rows of stable closed loops (not checked here).
    w : array_like
        Frequency grid [rad/s].

    Returns
    -------
    ndarray, shape (S,)
        ``inf`` where ``|L|`` never crosses 1 on the grid.
    """
    if isinstance(model_or_ab, PendulumModel):
        A, B = linearize(model_or_ab)
    else:
        A, B = (np.asarray(m, dtype=float) for m in model_or_ab)
    B = B.reshape(-1, 1)
    K = np.atleast_2d(np.asarray(K, dtype=float))
    n = A.shape[0]
    G = np.linalg.solve(1j * w[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (len(w), n, 1)))[..., 0]
    L = K @ G.T  # (S, nw)
    mag = np.log(np.abs(L))
    phase = np.unwrap(np.angle(L), axis=1)
    logw = np.log(w)
    out = np.full(len(K), np.inf)
    s_idx, w_idx = np.nonzero(np.sign(mag[:, :-1]) != np.sign(mag[:, 1:]))
    if len(s_idx):
        m0, m1 = mag[s_idx, w_idx], mag[s_idx, w_idx + 1]
        frac = m0 / (m0 - m1)
        wc = np.exp(logw[w_idx] + frac * (logw[w_idx + 1] - logw[w_idx]))
        ph = phase[s_idx, w_idx] + frac * (phase[s_idx, w_idx + 1] - phase[s_idx, w_idx])
        tau = np.mod(ph + math.pi, 2 * math.pi) / wc
        np.minimum.at(out, s_idx, tau)
    return out


# -- config parsing -------------------------------------------------------------------

def _num(doc: dict, key: str, where: str, *, minimum=None, positive=False, default=None) -> float:
    if key not in doc:
        if default is not None:
            return float(default)
        raise ObjectiveError(f"{where}: missing field '{key}'")
    v = doc[key]
    if isinstance(v, str):
        try:
            float(v)
        except ValueError:
            pass
        else:  # PyYAML (YAML 1.1) reads 1e6 or 1.0e6 as a string
            raise ObjectiveError(f"{where}: field '{key}' is the string {v!r}; write the exponent with a sign "
                                 f"(1.0e+6) or the number in full")
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ObjectiveError(f"{where}: field '{key}' must be a finite number; got {v!r}")
    if positive and v <= 0:
        raise ObjectiveError(f"{where}: field '{key}' must be > 0; got {v!r}")
    if minimum is not None and v < minimum:
        raise ObjectiveError(f"{where}: field '{key}' must be >= {minimum}; got {v!r}")
    return float(v)


def _section(doc: dict, key: str, where: str, allowed: set) -> dict:
    sec = doc.get(key)
    if not isinstance(sec, dict):
        raise ObjectiveError(f"{where}: field '{key}' must be a mapping")
    unknown = set(sec) - allowed
    if unknown:
        raise ObjectiveError(f"{where}: unknown field(s) {sorted(unknown)} in '{key}' (allowed: {sorted(allowed)})")
    return sec


def _vector(v, n: int, field: str, where: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ObjectiveError(f"{where}: field '{field}' must be a list of {n} numbers") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ObjectiveError(f"{where}: field '{field}' must be a list of {n} finite numbers; got {v!r}")
    return a


_TOP = {"name", "description", "kind", "model", "simulation", "scenarios", "criterion", "limits",
        "penalties", "variations", "combine", "paper"}
_SIM = {"duration", "dt", "accel_max"}
_CRIT = {"outside_weight", "angle_weight", "angle_band", "position_weight", "position_band", "control_weight", "control_ref",
         "time_power"}
_LIM = {"angle_max", "position_max", "final_position_max", "final_after", "delay_margin_min"}
_PEN = {"limit", "failure_cost"}
_VAR = {"length_scale", "mass_scale", "damping_scale", "actuator_lag", "delay"}
_COMB = {"mean_weight", "worst_weight"}
_PAPER = {"x0", "scale", "duration", "dt"}


def resolve_objective_path(name_or_path) -> Path:
    """``settle``/``paper``/``robust`` name ``params/tuning/<name>.yaml``; anything else is a path."""
    s = str(name_or_path)
    if s in BUILTIN_OBJECTIVES:
        return TUNING_DIR / f"{s}.yaml"
    p = Path(s)
    if not p.is_file():
        raise ObjectiveError(f"no objective file '{s}' (built-in names: {', '.join(BUILTIN_OBJECTIVES)})")
    return p


@dataclasses.dataclass
class _Scenario:
    name: str
    x0: np.ndarray
    weight: float


class Objective:
    """A cost over a search space, vectorised: ``objective(X (S, D)) -> (S,)``.

    Build with :func:`load_objective`.  Besides the call, :meth:`gains`
    turns decision vectors into LQR gain rows and :meth:`breakdown` returns
    the cost's terms for one vector.

    Attributes
    ----------
    name, description, kind : str
    path : Path
        The objective file; ``sha256`` its hash.
    space : SearchSpace
    model : PendulumModel
    model_file : str
        As written in the file (relative to ``params/``).
    config : dict
        The parsed file.
    """

    def __init__(self, doc: dict, path: Path, space: SearchSpace, model: PendulumModel | None = None):
        where = str(path)
        if not isinstance(doc, dict):
            raise ObjectiveError(f"{where}: not a mapping of fields")
        unknown = set(doc) - _TOP
        if unknown:
            raise ObjectiveError(f"{where}: unknown field(s) {sorted(unknown)} (allowed: {sorted(_TOP)})")
        self.path = Path(path)
        self.sha256 = hashlib.sha256(self.path.read_bytes()).hexdigest()
        self.config = doc
        self.name = str(doc.get("name") or self.path.stem)
        self.description = str(doc.get("description", ""))
        self.kind = doc.get("kind")
        if self.kind not in BUILTIN_OBJECTIVES:
            raise ObjectiveError(f"{where}: field 'kind' must be one of {list(BUILTIN_OBJECTIVES)}; got {self.kind!r}")
        self.space = space
        self.model_file = str(doc.get("model", "model/ur_paper.yaml"))
        self.model = model if model is not None else load_model(resolve_model_path(self.model_file))
        pen = _section(doc, "penalties", where, _PEN)
        self.failure_cost = _num(pen, "failure_cost", where, positive=True)
        if self.kind == "paper":
            self._parse_paper(doc, where)
        else:
            self._parse_settle(doc, where)
            if self.kind == "robust":
                self._parse_robust(doc, where)

    # -- parsing --
    def _parse_paper(self, doc, where):
        p = _section(doc, "paper", where, _PAPER)
        self.paper_x0 = _vector(p.get("x0"), 4, "paper.x0", where)
        self.paper_scale = _num(p, "scale", where, positive=True)
        self.duration = _num(p, "duration", where, positive=True)
        self.dt = _num(p, "dt", where, positive=True)

    def _parse_settle(self, doc, where):
        sim = _section(doc, "simulation", where, _SIM)
        self.duration = _num(sim, "duration", where, positive=True)
        self.dt = _num(sim, "dt", where, positive=True)
        self.accel_max = _num(sim, "accel_max", where, positive=True)
        scen = doc.get("scenarios")
        if not isinstance(scen, list) or not scen:
            raise ObjectiveError(f"{where}: field 'scenarios' must be a non-empty list")
        self.scenarios = []
        for i, s in enumerate(scen):
            w = f"{where}: scenarios[{i}]"
            if not isinstance(s, dict) or set(s) - {"name", "x0", "weight"}:
                raise ObjectiveError(f"{w} must be a mapping with name, x0 (8 numbers) and weight")
            self.scenarios.append(_Scenario(str(s.get("name", i)), _vector(s.get("x0"), 8, "x0", w),
                                            _num(s, "weight", w, positive=True)))
        c = _section(doc, "criterion", where, _CRIT)
        self.crit = {k: _num(c, k, where, minimum=0.0) for k in _CRIT}
        for k in ("angle_band", "position_band", "control_ref"):
            if self.crit[k] <= 0:
                raise ObjectiveError(f"{where}: field 'criterion.{k}' must be > 0")
        lim = _section(doc, "limits", where, _LIM)
        self.limits = {k: _num(lim, k, where, positive=True) for k in _LIM}
        self.penalty = _num(_section(doc, "penalties", where, _PEN), "limit", where, minimum=0.0)
        self.cases = [dict(length_scale=1.0, mass_scale=1.0, damping_scale=1.0, actuator_lag=0.0, delay=0.0)]
        self.mean_weight, self.worst_weight = 1.0, 0.0

    def _parse_robust(self, doc, where):
        var = doc.get("variations")
        if not isinstance(var, list) or not var:
            raise ObjectiveError(f"{where}: field 'variations' must be a non-empty list of cases")
        self.cases = []
        for i, case in enumerate(var):
            w = f"{where}: variations[{i}]"
            if not isinstance(case, dict) or set(case) - _VAR:
                raise ObjectiveError(f"{w} must be a mapping with fields among {sorted(_VAR)}")
            self.cases.append(dict(
                length_scale=_num(case, "length_scale", w, positive=True, default=1.0),
                mass_scale=_num(case, "mass_scale", w, positive=True, default=1.0),
                damping_scale=_num(case, "damping_scale", w, minimum=0.0, default=1.0),
                actuator_lag=_num(case, "actuator_lag", w, minimum=0.0, default=0.0),
                delay=_num(case, "delay", w, minimum=0.0, default=0.0)))
        comb = _section(doc, "combine", where, _COMB)
        self.mean_weight = _num(comb, "mean_weight", where, minimum=0.0)
        self.worst_weight = _num(comb, "worst_weight", where, minimum=0.0)
        if self.mean_weight + self.worst_weight <= 0:
            raise ObjectiveError(f"{where}: 'combine' weights must not both be 0")

    # -- evaluation --
    def weights(self, X) -> tuple[np.ndarray, np.ndarray]:
        """``diag(Q)`` (S, 4) and ``R`` (S,) of decision vectors ``X``."""
        return self.space.decode(X)

    def gains(self, X) -> tuple[np.ndarray, np.ndarray]:
        """LQR gain rows (S, 4) and a mask (S,) of designs that succeeded (NaN rows where not)."""
        q, r = self.weights(X)
        K = np.full((len(q), 4), np.nan)
        ok = np.zeros(len(q), dtype=bool)
        for i in range(len(q)):
            try:
                K[i] = lqr(self.model, q[i], r[i]).K
                ok[i] = True
            except DesignError:
                pass
        return K, ok

    def __call__(self, X) -> np.ndarray:
        """Costs (S,) of decision vectors ``X`` (S, D) (or one vector (D,) -> (1,))."""
        return self.evaluate(X)["cost"]

    def evaluate(self, X) -> dict:
        """Costs and their terms for a batch: a dict of arrays (S,) with ``cost`` and, for
        ``settle``/``robust``, ``criterion``, ``penalty``, ``delay_margin``."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        K, ok = self.gains(X)
        q, r = self.weights(X)
        cost = np.full(len(X), self.failure_cost)
        out = {"cost": cost}
        if not ok.any():
            return out
        if self.kind == "paper":
            cost[ok] = self._paper_cost(K[ok], q[ok], r[ok])
        else:
            terms = self._settle_cost(K[ok])
            for key, val in terms.items():
                full = np.full(len(X), np.nan)
                full[ok] = val
                out[key] = full
            cost[ok] = terms["cost"]
        out["cost"] = np.where(np.isfinite(cost), np.minimum(cost, self.failure_cost), self.failure_cost)
        return out

    def _paper_cost(self, K, q, r) -> np.ndarray:
        x0 = np.zeros(8)
        x0[:4] = self.paper_x0
        tr = simulate(self.model, np.tile(x0, (len(K), 1)), _per_axis(K), duration=self.duration, dt=self.dt,
                      linear=True)
        xs = tr.x[:, :, :4]  # (T+1, S, 4): the disturbed axis; the other stays at rest
        us = tr.u[:, :, 0]
        xqx = np.einsum("tsi,si,tsi->ts", xs, q, xs)
        # Trapezoid for the state term, zero-order hold for the held command.
        J = np.trapezoid(xqx, tr.t, axis=0) + np.sum(r * us[:-1] ** 2, axis=0) * self.dt
        return self.paper_scale * J

    def _settle_cost(self, K) -> dict:
        s_n = len(K)
        cases, scen = self.cases, self.scenarios
        n_c, n_s = len(cases), len(scen)
        # One batch over (candidate, case, scenario), candidate-major.
        idx_k = np.repeat(np.arange(s_n), n_c * n_s)
        idx_c = np.tile(np.repeat(np.arange(n_c), n_s), s_n)
        idx_s = np.tile(np.arange(n_s), s_n * n_c)
        models = [self._varied_model(c) for c in cases]
        coeffs = stack_coefficients([models[c] for c in idx_c])
        x0 = np.array([scen[s].x0 for s in idx_s])
        delay = np.array([cases[c]["delay"] for c in idx_c])
        lag = np.array([cases[c]["actuator_lag"] for c in idx_c])
        tr = simulate(coeffs, x0, _per_axis(K[idx_k]), duration=self.duration, dt=self.dt, accel_max=self.accel_max,
                      delay=delay, actuator_lag=lag)
        t, T = tr.t, self.duration
        c = self.crit
        tw = (t / T) ** c["time_power"]
        b = c["angle_band"]
        out = (np.abs(tr.x[:, :, 1]) > b).astype(float) + (np.abs(tr.x[:, :, 5]) > b)
        phi = _log_error(tr.x[:, :, 1], b) + _log_error(tr.x[:, :, 5], b)
        pos = _log_error(tr.x[:, :, 0], c["position_band"]) + _log_error(tr.x[:, :, 4], c["position_band"])
        u2 = np.sum(tr.u ** 2, axis=2)
        crit = (c["outside_weight"] * np.sum(tw[:-1, None] * out[:-1], axis=0) * self.dt
                + c["angle_weight"] * np.trapezoid(tw[:, None] * phi, t, axis=0)
                + c["position_weight"] * np.trapezoid(tw[:, None] * pos, t, axis=0)
                + c["control_weight"] * np.sum(u2[:-1], axis=0) * self.dt / c["control_ref"] ** 2) / T
        lim = self.limits
        peak_phi = np.max(np.maximum(np.abs(tr.x[:, :, 1]), np.abs(tr.x[:, :, 5])), axis=0)
        peak_pos = np.max(np.maximum(np.abs(tr.x[:, :, 0]), np.abs(tr.x[:, :, 4])), axis=0)
        late = t >= lim["final_after"] - 1e-9
        final_pos = (np.max(np.maximum(np.abs(tr.x[late, :, 0]), np.abs(tr.x[late, :, 4])), axis=0)
                     if late.any() else np.zeros(len(idx_k)))
        viol = (np.maximum(0.0, peak_phi / lim["angle_max"] - 1.0)
                + np.maximum(0.0, peak_pos / lim["position_max"] - 1.0)
                + np.maximum(0.0, final_pos / lim["final_position_max"] - 1.0))
        per_traj = crit + self.penalty * viol
        per_traj = np.where(np.isfinite(per_traj), per_traj, self.failure_cost)
        weights = np.array([s.weight for s in scen])
        per_case = (per_traj.reshape(s_n, n_c, n_s) * weights).sum(axis=2) / weights.sum()
        combined = (self.mean_weight * per_case.mean(axis=1) + self.worst_weight * per_case.max(axis=1)) / (
            self.mean_weight + self.worst_weight)
        dm = batch_delay_margin(self.model, K)
        dm_pen = self.penalty * np.maximum(0.0, 1.0 - dm / lim["delay_margin_min"])
        crit_c = crit.reshape(s_n, n_c, n_s).mean(axis=(1, 2))
        return {"cost": combined + dm_pen, "criterion": crit_c, "penalty": combined - crit_c + dm_pen,
                "delay_margin": dm}

    def _varied_model(self, case: dict) -> PendulumModel:
        m = self.model
        d = case["damping_scale"]
        # The damping terms of eq. 9 scale together; mass does not enter an
        # acceleration-driven pendulum (kept so the file can say it varied).
        return m.replace(length=m.length * case["length_scale"],
                         mass_pendulum=m.mass_pendulum * case["mass_scale"],
                         c_sv=m.c_sv * d, c_sw=m.c_sw * d, c_pv=m.c_pv * d, c_pw=m.c_pw * d)

    def describe(self) -> dict:
        """Identity of the objective for provenance."""
        return {"name": self.name, "kind": self.kind, "file": _display_path(self.path), "sha256": self.sha256}


def _per_axis(K) -> np.ndarray:
    """Gain rows (N, 4) as (N, 2, 4), the same row on both axes: a bare (2, 4) would be
    read by :func:`companion.simulate.simulate` as one trajectory's two axes."""
    return np.repeat(np.asarray(K, dtype=float)[:, None, :], 2, axis=1)


def _log_error(z, band: float) -> np.ndarray:
    """``log(1 + |z| / b)``: an error relative to its band, compressed."""
    return np.log1p(np.abs(z) / band)


def _display_path(p: Path) -> str:
    try:
        return p.resolve().relative_to(PARAMS_DIR.resolve().parent).as_posix()
    except ValueError:
        return str(p.resolve())


def load_objective(name_or_path="settle", space: str | SearchSpace = "paper",
                   model: PendulumModel | None = None) -> Objective:
    """Load an objective file (a built-in name or a path) for a search space.

    Parameters
    ----------
    name_or_path : str or Path
        ``settle`` (default), ``paper``, ``robust``, or a YAML file.
    space : str or SearchSpace
        ``paper`` (D = 2) or ``full`` (D = 5); see :data:`SEARCH_SPACES`.
    model : PendulumModel, optional
        Overrides the model file the objective names.

    Raises
    ------
    ObjectiveError
        Unknown name, unreadable or malformed file (field and file named).
    """
    if isinstance(space, str):
        if space not in SEARCH_SPACES:
            raise ObjectiveError(f"unknown search space '{space}' (known: {', '.join(SEARCH_SPACES)})")
        space = SEARCH_SPACES[space]
    path = resolve_objective_path(name_or_path)
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ObjectiveError(f"{path}: not valid YAML: {exc}") from None
    except OSError as exc:
        raise ObjectiveError(f"{path}: cannot read: {exc}") from None
    return Objective(doc, path, space, model)


def closed_loop_report(model: PendulumModel, K, *, phi0: float = 0.05, accel_max: float = 0.78,
                       duration: float = 10.0, dt: float = 0.01, band: float = 1e-3,
                       final_after: float = 6.0) -> dict[str, Any]:
    """The acceptance metrics of a per-axis gain row on the nonlinear model.

    Starts from ``phi0`` on the x axis with ``|u| <= accel_max``.

    Returns
    -------
    dict
        ``settling_time`` [s] of the swing into ``band`` [rad] (and staying),
        ``peak_u`` [m/s^2], ``position_excursion`` = max ``|x|`` [m],
        ``position_after`` = max ``|x|`` from ``final_after`` on [m],
        ``delay_margin`` [s] (:func:`companion.design.delay_margin`), and the
        same settling time with a swing on both axes (``settling_time_both``).
    """
    from ..design import delay_margin

    K = np.asarray(K, dtype=float).reshape(4)
    x0 = np.zeros((2, 8))
    x0[0, 1] = phi0
    x0[1, 1] = x0[1, 5] = phi0
    tr = simulate(model, x0, K, duration=duration, dt=dt, accel_max=accel_max)
    t = tr.t
    late = t >= final_after - 1e-9
    return {
        "settling_time": settling_time(t, tr.x[:, 0, 1], band),
        "settling_time_both": max(settling_time(t, tr.x[:, 1, 1], band), settling_time(t, tr.x[:, 1, 5], band)),
        "peak_u": float(np.max(np.abs(tr.u[:, 0, 0]))),
        "position_excursion": float(np.max(np.abs(tr.x[:, 0, 0]))),
        "position_after": float(np.max(np.abs(tr.x[late, 0, 0]))),
        "delay_margin": float(delay_margin(model, K)),
    }

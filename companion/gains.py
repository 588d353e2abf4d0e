"""Gain sets: the per-axis LQR gains the companion flies with, as YAML files.

A gain set holds one gain row per horizontal axis (``u = -K x``, python-control's
sign, state ``[pos, phi, vel, phi_dot]``), the LQR weights that produced them
when known, the model they were designed on, and free-form provenance.  Every
load checks shape, finiteness and closed-loop stability on that model's eq. 9
linearisation, so a file that would destabilise the pendulum never reaches the
controller.

File format (``params/gains/paper_table_iv.yaml``)::

    name: paper_table_iv
    description: Sun & Duan, Table IV
    model: model/ur_paper.yaml        # relative to params/, or absolute
    axes:
      x: {Q: [7.4158, 20.2363, 0, 0], R: 0.1, K: [8.6115, -15.6414, 6.0681, 0.5931]}
      y: {Q: [7.4158, 20.2363, 0, 0], R: 0.1, K: [8.6115, -15.6414, 6.0681, 0.5931]}
    provenance: {source: "Sun & Duan, Table IV"}

``Q`` (the 4 diagonal entries) and ``R`` are optional, but all-or-nothing
across the axes.  Unknown fields are refused.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .design import DesignError, check_weights, closed_loop_poles
from .fileio import atomic_write_text
from .model import ModelError, PendulumModel, load_model
from .paths import GAINS_DIR, PARAMS_DIR

__all__ = [
    "AXES",
    "GainSetError",
    "GainSet",
    "validate_gains",
    "load_gainset",
    "save_gainset",
    "dump_gainset_yaml",
    "resolve_gainset_path",
    "resolve_model_path",
    "model_file_for",
]

AXES = ("x", "y")
_TOP_FIELDS = {"name", "description", "model", "axes", "provenance"}
_AXIS_FIELDS = {"K", "Q", "R"}
DEFAULT_MODEL_REF = "model/ur_paper.yaml"


class GainSetError(ValueError):
    """A gain set that is malformed, non-finite or does not stabilise its model."""


@dataclasses.dataclass(frozen=True)
class GainSet:
    """Per-axis LQR gains and where they came from.

    Attributes
    ----------
    name : str
    K : ndarray, shape (2, 4)
        Row 0 the x (north) axis, row 1 the y (east) axis; ``u = -K x`` with
        ``u`` [m/s^2] and the per-axis state ``[pos, phi, vel, phi_dot]``.
    Q : ndarray, shape (2, 4), or None
        Diagonal LQR state weights per axis, when known.
    R : ndarray, shape (2,), or None
        LQR input weight per axis, when known.
    model_file : str
        Model the gains were designed on: relative to ``params/`` when inside
        it, else absolute.
    description : str
    provenance : dict
        Free-form: source, algorithm, seed, objective, version, date, metrics...
    """

    name: str
    K: np.ndarray
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    model_file: str = DEFAULT_MODEL_REF
    description: str = ""
    provenance: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        K = np.array(self.K, dtype=float)
        if K.shape == (4,):
            K = np.vstack([K, K])
        if K.shape != (2, 4):
            raise GainSetError(f"gain set '{self.name}': K must have shape (2, 4) or (4,); got {K.shape}")
        object.__setattr__(self, "K", K)
        if (self.Q is None) != (self.R is None):
            raise GainSetError(f"gain set '{self.name}': give both Q and R, or neither")
        if self.Q is not None:
            Q = np.array(self.Q, dtype=float)
            if Q.shape == (4,):
                Q = np.vstack([Q, Q])
            R = np.array(self.R, dtype=float).reshape(-1)
            if R.shape == (1,):
                R = np.repeat(R, 2)
            if Q.shape != (2, 4) or R.shape != (2,):
                raise GainSetError(
                    f"gain set '{self.name}': Q must have shape (2, 4) and R (2,); got {Q.shape}, {R.shape}")
            object.__setattr__(self, "Q", Q)
            object.__setattr__(self, "R", R)
        object.__setattr__(self, "provenance", dict(self.provenance or {}))

    @classmethod
    def from_design(cls, name: str, design_x, design_y=None, **kw) -> "GainSet":
        """Gain set from :class:`companion.design.LQRDesign` results (y defaults to x).

        Extra keyword arguments (``model_file``, ``description``,
        ``provenance``) are passed to the constructor.
        """
        design_y = design_x if design_y is None else design_y
        designs = (design_x, design_y)
        return cls(
            name=name,
            K=np.vstack([np.asarray(d.K, dtype=float).reshape(4) for d in designs]),
            Q=np.vstack([np.diag(np.asarray(d.Q, dtype=float)) for d in designs]),
            R=np.array([float(d.R) for d in designs]),
            **kw,
        )

    def model(self) -> PendulumModel:
        """Load the model this gain set names."""
        return load_model(resolve_model_path(self.model_file))


# -- validation ------------------------------------------------------------------

def _fmt_poles(poles) -> str:
    return ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in poles)


def validate_gains(K, model: PendulumModel, *, where: str = "") -> None:
    """Check gains for shape, finiteness and closed-loop stability on ``model``.

    Parameters
    ----------
    K : array_like, shape (2, 4) or (4,)
        Per-axis gain rows (a single row is used for both axes).
    model : PendulumModel
        Stability is checked on its eq. 9 linearisation, ``A - B K`` per axis.
    where : str
        Prefix for error messages (a file name).

    Raises
    ------
    GainSetError
        Naming the axis and listing the closed-loop poles, the unstable ones first.
    """
    prefix = f"{where}: " if where else ""
    K = np.asarray(K, dtype=float)
    if K.shape == (4,):
        K = np.vstack([K, K])
    if K.shape != (2, 4):
        raise GainSetError(f"{prefix}K must have shape (2, 4) or (4,); got {K.shape}")
    for i, axis in enumerate(AXES):
        if not np.all(np.isfinite(K[i])):
            raise GainSetError(f"{prefix}axis {axis}: K has non-finite entries {K[i].tolist()}")
        poles = closed_loop_poles(model, K[i])
        bad = poles[poles.real >= 0]
        if bad.size:
            raise GainSetError(
                f"{prefix}axis {axis}: K = {K[i].tolist()} does not stabilise model '{model.name}': "
                f"unstable closed-loop poles {_fmt_poles(bad)} (all poles: {_fmt_poles(poles)})")


# -- paths -------------------------------------------------------------------------

def resolve_model_path(ref: str | os.PathLike) -> Path:
    """A gain set's ``model`` reference as a path: relative ones are under ``params/``."""
    p = Path(ref)
    return p if p.is_absolute() else PARAMS_DIR / p


def model_file_for(path: str | os.PathLike) -> str:
    """How a gain set refers to a model file: relative to ``params/`` when inside it."""
    p = Path(path).resolve()
    try:
        return p.relative_to(PARAMS_DIR.resolve()).as_posix()
    except ValueError:
        return str(p)


def resolve_gainset_path(name_or_path: str | os.PathLike) -> Path:
    """A gain set argument as a file: an existing path, or a name in ``params/gains/``.

    ``paper_table_iv`` and ``paper_table_iv.yaml`` both find
    ``params/gains/paper_table_iv.yaml``.

    Raises
    ------
    GainSetError
        When neither exists; the message lists the available names.
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    stem = p.name[:-5] if p.name.endswith(".yaml") else p.name
    if p.parent == Path("."):
        for candidate in (GAINS_DIR / f"{stem}.yaml", GAINS_DIR / f"{stem}.yml"):
            if candidate.is_file():
                return candidate
    known = sorted(q.stem for q in GAINS_DIR.glob("*.yaml"))
    raise GainSetError(f"no gain set file '{name_or_path}' (and no such name in {GAINS_DIR}; "
                       f"known: {', '.join(known) or 'none'})")


# -- parsing -----------------------------------------------------------------------

def _number(value, field: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GainSetError(f"{where}: field '{field}' must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise GainSetError(f"{where}: field '{field}' must be finite, got {value!r}")
    return v


def _vector4(value, field: str, where: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)):
        raise GainSetError(f"{where}: field '{field}' must be a list of 4 numbers, got {value!r}")
    if len(value) != 4:
        raise GainSetError(f"{where}: field '{field}' must have 4 entries (shape (4,)), got {len(value)}")
    return np.array([_number(v, f"{field}[{i}]", where) for i, v in enumerate(value)])


def _parse_axis(doc, axis: str, where: str):
    field = f"axes.{axis}"
    if not isinstance(doc, dict):
        raise GainSetError(f"{where}: field '{field}' must be a mapping with K (and optionally Q, R)")
    unknown = sorted(set(doc) - _AXIS_FIELDS)
    if unknown:
        raise GainSetError(f"{where}: unknown field(s) {', '.join(f'{field}.{u}' for u in unknown)}")
    if "K" not in doc:
        raise GainSetError(f"{where}: missing field '{field}.K'")
    K = _vector4(doc["K"], f"{field}.K", where)
    if ("Q" in doc) != ("R" in doc):
        raise GainSetError(f"{where}: '{field}' must give both Q and R, or neither")
    if "Q" not in doc:
        return K, None, None
    Q = _vector4(doc["Q"], f"{field}.Q", where)
    R = _number(doc["R"], f"{field}.R", where)
    try:
        check_weights(Q, R)
    except DesignError as exc:
        raise GainSetError(f"{where}: '{field}': {exc}") from None
    return K, Q, R


def _parse(doc, where: str) -> GainSet:
    if not isinstance(doc, dict):
        raise GainSetError(f"{where}: expected a mapping of gain-set fields at the top level")
    unknown = sorted(set(doc) - _TOP_FIELDS)
    if unknown:
        raise GainSetError(f"{where}: unknown field(s) {', '.join(unknown)}")
    for f in ("name", "model", "axes"):
        if doc.get(f) is None:
            raise GainSetError(f"{where}: missing field '{f}'")
    if not isinstance(doc["name"], str) or not doc["name"].strip():
        raise GainSetError(f"{where}: field 'name' must be a non-empty string")
    if not isinstance(doc["model"], str) or not doc["model"].strip():
        raise GainSetError(f"{where}: field 'model' must be a path string")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise GainSetError(f"{where}: field 'description' must be a string")
    provenance = doc.get("provenance") or {}
    if not isinstance(provenance, dict):
        raise GainSetError(f"{where}: field 'provenance' must be a mapping")
    axes = doc["axes"]
    if not isinstance(axes, dict):
        raise GainSetError(f"{where}: field 'axes' must be a mapping with x and y")
    unknown = sorted(set(axes) - set(AXES))
    if unknown:
        raise GainSetError(f"{where}: unknown field(s) {', '.join(f'axes.{u}' for u in unknown)}")
    parsed = []
    for axis in AXES:
        if axis not in axes:
            raise GainSetError(f"{where}: missing field 'axes.{axis}'")
        parsed.append(_parse_axis(axes[axis], axis, where))
    has_q = [q is not None for _, q, _ in parsed]
    if any(has_q) and not all(has_q):
        raise GainSetError(f"{where}: Q and R must be given for both axes or for neither")
    return GainSet(
        name=doc["name"],
        K=np.vstack([k for k, _, _ in parsed]),
        Q=np.vstack([q for _, q, _ in parsed]) if all(has_q) else None,
        R=np.array([r for _, _, r in parsed]) if all(has_q) else None,
        model_file=doc["model"],
        description=description,
        provenance=provenance,
    )


def load_gainset(path: str | os.PathLike, model: PendulumModel | None = None) -> GainSet:
    """Load, parse and validate a gain-set YAML file.

    Parameters
    ----------
    path : path-like
        The file (see :func:`resolve_gainset_path` for names).
    model : PendulumModel, optional
        Check stability on this model instead of the one the file names.

    Raises
    ------
    GainSetError
        Unreadable file, bad YAML, missing/unknown/malformed field, unknown
        model file, or gains that do not stabilise the model (poles listed).
    """
    where = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise GainSetError(f"{where}: cannot read gain set file ({exc.strerror or exc})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise GainSetError(f"{where}: not valid YAML ({exc})") from None
    gs = _parse(doc, where)
    if model is None:
        try:
            model = gs.model()
        except ModelError as exc:
            raise GainSetError(f"{where}: field 'model': {exc}") from None
    validate_gains(gs.K, model, where=where)
    return gs


# -- writing -----------------------------------------------------------------------

def _plain(value: Any):
    """numpy scalars/arrays and tuples to plain YAML-safe Python."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def dump_gainset_yaml(gs: GainSet) -> str:
    """The YAML text of a gain set (the format :func:`load_gainset` reads)."""
    axes = {}
    for i, axis in enumerate(AXES):
        entry = {}
        if gs.Q is not None:
            entry["Q"] = [float(v) for v in gs.Q[i]]
            entry["R"] = float(gs.R[i])
        entry["K"] = [float(v) for v in gs.K[i]]
        axes[axis] = entry
    doc = {
        "name": gs.name,
        "description": gs.description,
        "model": gs.model_file,
        "axes": axes,
        "provenance": _plain(gs.provenance),
    }

    class _Dumper(yaml.SafeDumper):
        pass

    def _list(dumper, data):  # flow style for number lists only: one readable line per row
        flow = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in data)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)

    _Dumper.add_representer(list, _list)
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=False, allow_unicode=True)


def save_gainset(gainset: GainSet, path: str | os.PathLike, model: PendulumModel | None = None) -> Path:
    """Write a gain set atomically (temp file in the same folder + ``os.replace``).

    The text is parsed back and the gains are checked for stability on
    ``model`` (default: the model the gain set names) before anything is
    replaced, so a file is never written that :func:`load_gainset` would refuse.

    Raises
    ------
    GainSetError
        Malformed or destabilising gains, or a model file that cannot be loaded.
    """
    path = Path(path)
    text = dump_gainset_yaml(gainset)
    _parse(yaml.safe_load(text), str(path))
    if model is None:
        try:
            model = gainset.model()
        except ModelError as exc:
            raise GainSetError(f"{path}: field 'model': {exc}") from None
    validate_gains(gainset.K, model, where=str(path))
    return atomic_write_text(path, text)

"""The companion's PND_* parameters and the files that carry them.

Three interchangeable forms of a gain set:

* our YAML gain set (:mod:`companion.gains`), the source of truth with Q, R,
  model and provenance;
* a MAVProxy / Mission Planner ``.parm`` file: one ``NAME VALUE`` or
  ``NAME,VALUE`` per line, ``#`` starts a comment (MAVProxy's ``param load``
  and ``param save`` format);
* a QGroundControl ``.params`` file: ``#`` header lines, then
  ``vehicle-id<TAB>component-id<TAB>name<TAB>value<TAB>type`` per line,
  ``type`` the MAV_PARAM_TYPE (9 = REAL32, 6 = INT32).

The two parameter-file forms carry only the gains and settings; our writers
add ``# gainset:``, ``# model:`` and ``# description:`` comment lines so that
a file converted back to YAML keeps its name and model.

Every parser error names the file and the line.  Pure: parsing and
formatting of text, plus atomic writing of files; no MAVLink.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np

from .fileio import atomic_write_text

__all__ = [
    "ParamFileError",
    "PndParam",
    "PND_PARAMS",
    "GAIN_NAMES",
    "MAV_PARAM_TYPE_REAL32",
    "MAV_PARAM_TYPE_INT32",
    "gains_to_params",
    "params_to_gains",
    "gainset_to_params",
    "params_to_gainset",
    "check_pnd_params",
    "parse_parm",
    "format_parm",
    "parse_qgc",
    "format_qgc",
    "ParamDocument",
    "read_param_file",
    "write_param_file",
    "file_kind",
]

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_NAME_RE = re.compile(r"^[A-Za-z0-9_]{1,16}$")


class ParamFileError(ValueError):
    """A parameter file or value that cannot be used; the message names file and line."""


@dataclasses.dataclass(frozen=True)
class PndParam:
    """Definition of one companion parameter (all REAL32 on the wire).

    Attributes
    ----------
    name : str
        At most 16 characters.
    default, minimum, maximum : float
        Inclusive bounds.
    units, description : str
    """

    name: str
    default: float
    minimum: float
    maximum: float
    units: str = ""
    description: str = ""


AXIS_LETTERS = ("X", "Y")
#: The gain parameter names, row-major like ``K`` (2, 4): PND_KX1..4, PND_KY1..4.
GAIN_NAMES = tuple(f"PND_K{a}{i}" for a in AXIS_LETTERS for i in range(1, 5))
_GAIN_UNITS = ("m/s^2/m", "m/s^2/rad", "m/s^2/(m/s)", "m/s^2/(rad/s)")
_GAIN_STATES = ("position", "swing angle", "velocity", "swing rate")
# Table IV's gains are the defaults: a fresh companion flies the paper's damper.
_K_DEFAULT = (8.6115, -15.6414, 6.0681, 0.5931)

PND_PARAMS: tuple[PndParam, ...] = (
    PndParam("PND_ENABLE", 1.0, 0.0, 1.0, "",
             "1: damp when armed in GUIDED/OFFBOARD; 0: never command. Gain sets may be "
             "changed freely while 0; setting 1 is refused unless the gains stabilise the model"),
    *(PndParam(f"PND_K{a}{i + 1}", _K_DEFAULT[i], -1000.0, 1000.0, _GAIN_UNITS[i],
               f"{'north' if a == 'X' else 'east'} gain on {_GAIN_STATES[i]} (u = -K x)")
      for a in AXIS_LETTERS for i in range(4)),
    PndParam("PND_ACC_MAX", 3.0, 0.1, 20.0, "m/s^2", "clamp on the commanded horizontal acceleration"),
    PndParam("PND_RATE_HZ", 50.0, 5.0, 200.0, "Hz", "control and setpoint rate"),
    PndParam("PND_TIMEOUT", 0.5, 0.05, 5.0, "s", "telemetry older than this disengages"),
    PndParam("PND_ANG_MAX", 0.5, 0.01, 1.5, "rad", "a swing beyond this disengages"),
    PndParam("PND_SOURCE", 0.0, 0.0, 1.0, "",
             "swing source: 0 vehicle attitude, 1 slung payload position (read at start)"),
    PndParam("PND_LINE_LEN", 3.0, 0.1, 100.0, "m", "payload line length (payload source)"),
    PndParam("PND_PAYLOAD_ID", 2.0, 1.0, 255.0, "", "MAVLink system id of the payload (payload source, read at start)"),
)
PND_BY_NAME = {p.name: p for p in PND_PARAMS}


# -- gains <-> parameters ------------------------------------------------------------

def gains_to_params(K) -> dict[str, float]:
    """``K`` (2, 4) or (4,) to ``{PND_KX1: .., .., PND_KY4: ..}``."""
    K = np.asarray(K, dtype=float)
    if K.shape == (4,):
        K = np.vstack([K, K])
    if K.shape != (2, 4):
        raise ParamFileError(f"K must have shape (2, 4); got {K.shape}")
    return {n: float(v) for n, v in zip(GAIN_NAMES, K.reshape(8))}


def params_to_gains(params: dict, *, where: str = "parameters") -> np.ndarray:
    """``K`` (2, 4) from the eight PND_K* entries of ``params``.

    Raises
    ------
    ParamFileError
        Naming the missing gains.
    """
    missing = [n for n in GAIN_NAMES if n not in params]
    if missing:
        raise ParamFileError(f"{where}: missing gain parameter(s) {', '.join(missing)}")
    return np.array([float(params[n]) for n in GAIN_NAMES]).reshape(2, 4)


def gainset_to_params(gainset) -> dict[str, float]:
    """The PND_K* parameters of a :class:`companion.gains.GainSet`."""
    return gains_to_params(gainset.K)


def params_to_gainset(params: dict, *, name: str, model_file: str | None = None,
                      description: str = "", provenance: dict | None = None, where: str = "parameters"):
    """A :class:`companion.gains.GainSet` from PND_K* parameters (Q and R unknown)."""
    from .gains import DEFAULT_MODEL_REF, GainSet

    return GainSet(name=name, K=params_to_gains(params, where=where), model_file=model_file or DEFAULT_MODEL_REF,
                   description=description, provenance=dict(provenance or {}))


def check_pnd_params(params: dict, model=None, *, where: str = "parameters", lines: dict | None = None) -> None:
    """Validate a set of companion parameters as a whole.

    Every name must be a PND_* parameter, every value finite and in range;
    if the gains are all present (or ``model`` given with partial gains
    completed from defaults is not attempted) and ``model`` is given, the
    closed loop must be stable on it.

    Parameters
    ----------
    params : dict
        ``{name: value}``.
    model : companion.model.PendulumModel, optional
    where : str
        File name for messages.
    lines : dict, optional
        ``{name: line number}`` for messages.

    Raises
    ------
    ParamFileError
        Listing every problem, one per line.
    """
    problems = []

    def at(name):
        return f"{where}:{lines[name]}" if lines and name in lines else where

    for name, value in params.items():
        spec = PND_BY_NAME.get(name)
        if spec is None:
            problems.append(f"{at(name)}: {name} is not a companion parameter "
                            f"(known: PND_ENABLE, PND_KX1..4, PND_KY1..4, {', '.join(p.name for p in PND_PARAMS[9:])})")
            continue
        v = float(value)
        if not math.isfinite(v):
            problems.append(f"{at(name)}: {name} = {value!r} is not finite")
        elif not spec.minimum <= v <= spec.maximum:
            limits = f"[{spec.minimum:g}, {spec.maximum:g}] {spec.units}".rstrip()
            problems.append(f"{at(name)}: {name} = {v:g} outside {limits}")
    if not problems and model is not None and all(n in params for n in GAIN_NAMES):
        from .gains import GainSetError, validate_gains

        try:
            validate_gains(params_to_gains(params), model)
        except GainSetError as exc:
            problems.append(f"{where}: {exc}")
    if problems:
        raise ParamFileError("\n".join(problems))


# -- number and name parsing ------------------------------------------------------------

def _parse_value(text: str, where: str, lineno: int) -> float:
    t = text.strip()
    try:
        v = float(int(t[2:], 16)) if t.lower().startswith("0x") else float(t)
    except ValueError:
        raise ParamFileError(f"{where}:{lineno}: value {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ParamFileError(f"{where}:{lineno}: value {text!r} is not finite")
    return v


def _check_name(name: str, where: str, lineno: int) -> str:
    if not _NAME_RE.match(name):
        raise ParamFileError(f"{where}:{lineno}: parameter name {name!r} must be 1..16 of A-Z, 0-9, _")
    return name


def _header(comments: list[str]) -> dict[str, str]:
    """``# key: value`` comment lines our writers add (gainset, model, description)."""
    meta = {}
    for c in comments:
        m = re.match(r"^\s*(gainset|model|description)\s*:\s*(.*?)\s*$", c)
        if m and m.group(1) not in meta:
            meta[m.group(1)] = m.group(2)
    return meta


def _fmt(v: float) -> str:
    return repr(float(v)) if v != int(v) or abs(v) >= 1e15 else f"{int(v)}"


# -- .parm -------------------------------------------------------------------------------

def parse_parm(text: str, where: str = "<parm>"):
    """Parse a MAVProxy / Mission Planner ``.parm`` text.

    Returns
    -------
    params : dict
        ``{name: value}`` in file order.
    lines : dict
        ``{name: line number}``.
    meta : dict
        ``gainset``, ``model``, ``description`` from our comment header, when present.

    Raises
    ------
    ParamFileError
        ``FILE:LINE: ...`` for a malformed line, a bad name or value, or a
        name given twice.
    """
    params, lines, comments = {}, {}, []
    for lineno, raw in enumerate(text.splitlines(), 1):
        body, _, comment = raw.partition("#")
        if comment:
            comments.append(comment)
        body = body.strip()
        if not body:
            continue
        fields = body.replace(",", " ").split()
        if len(fields) != 2:
            raise ParamFileError(f"{where}:{lineno}: expected 'NAME VALUE' or 'NAME,VALUE', got {body!r}")
        name = _check_name(fields[0], where, lineno)
        if name in params:
            raise ParamFileError(f"{where}:{lineno}: {name} given twice (first on line {lines[name]})")
        params[name] = _parse_value(fields[1], where, lineno)
        lines[name] = lineno
    if not params:
        raise ParamFileError(f"{where}: no parameters in file")
    return params, lines, _header(comments)


def format_parm(params: dict, meta: dict | None = None) -> str:
    """``.parm`` text: our comment header, then ``NAME VALUE`` lines in the given order."""
    out = [f"# {k}: {' '.join(str(v).split())}" for k, v in (meta or {}).items() if v]
    width = max(16, max(len(n) for n in params))
    out += [f"{n:<{width}} {_fmt(v)}" for n, v in params.items()]
    return "\n".join(out) + "\n"


# -- QGroundControl .params ------------------------------------------------------------------

def parse_qgc(text: str, where: str = "<params>"):
    """Parse a QGroundControl ``.params`` text.

    Returns
    -------
    params, lines, meta : dict
        As :func:`parse_parm`; ``meta`` also has ``vehicle_id`` and
        ``component_id`` of the first row.

    Raises
    ------
    ParamFileError
        ``FILE:LINE: ...`` for a row without 5 tab-separated fields, bad ids,
        names, values or types, or a name given twice.
    """
    params, lines, comments, meta = {}, {}, [], {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        stripped = raw.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            comments.append(stripped[1:])
            continue
        fields = raw.rstrip("\r\n").split("\t")
        if len(fields) != 5:
            raise ParamFileError(f"{where}:{lineno}: expected 5 tab-separated fields "
                                 f"(vehicle-id component-id name value type), got {len(fields)}")
        try:
            vid, cid, ptype = int(fields[0]), int(fields[1]), int(fields[4])
        except ValueError:
            raise ParamFileError(f"{where}:{lineno}: vehicle-id, component-id and type must be integers") from None
        if not (0 <= vid <= 255 and 0 <= cid <= 255):
            raise ParamFileError(f"{where}:{lineno}: vehicle-id and component-id must be 0..255")
        if not 1 <= ptype <= 10:
            raise ParamFileError(f"{where}:{lineno}: type {ptype} is not a MAV_PARAM_TYPE (1..10)")
        name = _check_name(fields[2].strip(), where, lineno)
        if name in params:
            raise ParamFileError(f"{where}:{lineno}: {name} given twice (first on line {lines[name]})")
        params[name] = _parse_value(fields[3], where, lineno)
        lines[name] = lineno
        meta.setdefault("vehicle_id", vid)
        meta.setdefault("component_id", cid)
    if not params:
        raise ParamFileError(f"{where}: no parameters in file")
    meta.update(_header(comments))
    return params, lines, meta


def format_qgc(params: dict, meta: dict | None = None, *, vehicle_id: int = 1, component_id: int = 191) -> str:
    """QGroundControl ``.params`` text (all values REAL32, as the companion's are)."""
    out = ["# Onboard parameters for the pendulum-companion", "#"]
    out += [f"# {k}: {' '.join(str(v).split())}" for k, v in (meta or {}).items()
            if v and k in ("gainset", "model", "description")]
    out.append("# Vehicle-Id Component-Id Name Value Type")
    out += [f"{vehicle_id}\t{component_id}\t{n}\t{float(v):.18g}\t{MAV_PARAM_TYPE_REAL32}" for n, v in params.items()]
    return "\n".join(out) + "\n"


# -- files ---------------------------------------------------------------------------------------

@dataclasses.dataclass
class ParamDocument:
    """A parameter file read into memory.

    Attributes
    ----------
    kind : {"yaml", "parm", "params"}
    params : dict
        ``{name: value}`` in file order (for YAML: the eight gains).
    lines : dict
        ``{name: line}`` (empty for YAML).
    meta : dict
        ``gainset``, ``model``, ``description``, ids.
    gainset : companion.gains.GainSet or None
        The YAML gain set itself.
    path : str
    """

    kind: str
    params: dict
    lines: dict
    meta: dict
    gainset: object = None
    path: str = ""

    def to_gainset(self):
        """This document as a GainSet (YAML: itself; others: from the gains and header)."""
        if self.gainset is not None:
            return self.gainset
        name = self.meta.get("gainset") or Path(self.path).stem or "gains"
        return params_to_gainset(self.params, name=name, model_file=self.meta.get("model"),
                                 description=self.meta.get("description", ""),
                                 provenance={"converted_from": self.path}, where=self.path)


def file_kind(path) -> str:
    """``yaml``, ``parm`` or ``params`` from the extension.

    Raises
    ------
    ParamFileError
        For any other extension.
    """
    suffix = Path(path).suffix.lower()
    kinds = {".yaml": "yaml", ".yml": "yaml", ".parm": "parm", ".param": "parm", ".params": "params"}
    if suffix not in kinds:
        raise ParamFileError(f"{path}: unknown file type {suffix or '(none)'}; use .yaml (gain set), "
                             f".parm (MAVProxy/Mission Planner) or .params (QGroundControl)")
    return kinds[suffix]


def read_param_file(path, *, model=None) -> ParamDocument:
    """Read a gain set or parameter file and validate it as companion parameters.

    Parameters
    ----------
    path : path-like
    model : PendulumModel, optional
        Check closed-loop stability on this model; default the model named by
        the file (YAML ``model:``, or our ``# model:`` header), else Table I.

    Raises
    ------
    ParamFileError
        Unreadable, malformed (with line numbers), unknown names, out of
        range, or destabilising gains.
    """
    from .gains import GainSetError, load_gainset, resolve_model_path
    from .model import ModelError, load_model

    where = str(path)
    kind = file_kind(path)
    if kind == "yaml":
        try:
            gs = load_gainset(path, model=model)
        except GainSetError as exc:
            raise ParamFileError(str(exc)) from None
        params = gainset_to_params(gs)
        return ParamDocument("yaml", params, {}, {"gainset": gs.name, "model": gs.model_file,
                                                   "description": gs.description}, gs, where)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ParamFileError(f"{where}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ParamFileError(f"{where}: not a text file") from None
    params, lines, meta = (parse_parm if kind == "parm" else parse_qgc)(text, where)
    if model is None:
        try:
            model = load_model(resolve_model_path(meta["model"]) if meta.get("model") else None)
        except ModelError as exc:
            raise ParamFileError(f"{where}: '# model:' header: {exc}") from None
    check_pnd_params(params, model, where=where, lines=lines)
    return ParamDocument(kind, params, lines, meta, None, where)


def write_param_file(path, doc: ParamDocument, *, vehicle_id: int = 1, component_id: int = 191) -> Path:
    """Write ``doc`` in the format the extension of ``path`` names, atomically.

    YAML output needs the gains; ``.parm``/``.params`` output carries all
    of ``doc.params`` plus the comment header.
    """
    kind = file_kind(path)
    if kind == "yaml":
        from .gains import save_gainset

        return save_gainset(doc.to_gainset(), path)
    meta = {k: doc.meta.get(k) for k in ("gainset", "model", "description")}
    text = format_parm(doc.params, meta) if kind == "parm" else \
        format_qgc(doc.params, meta, vehicle_id=vehicle_id, component_id=component_id)
    return atomic_write_text(path, text)

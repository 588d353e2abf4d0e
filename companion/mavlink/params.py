"""A typed MAVLink parameter table and the parameter-protocol handler.

The table is general (the SITL stub's ``SIM_*`` parameters and the
companion's ``PND_*`` parameters both use it): each parameter has a name of
at most 16 characters, a MAVLink type (REAL32 or INT32), bounds, a default,
an optional per-set validator that may refuse a value with a reason, an
optional callback run after a value is accepted, and the table may persist
itself atomically to a JSON file.

:class:`ParamProtocol` answers PARAM_REQUEST_LIST, PARAM_REQUEST_READ (by name
or by index) and PARAM_SET the way ArduPilot does:

* every answer is a PARAM_VALUE carrying ``param_count``;
* by-name answers and PARAM_SET echoes carry ``param_index = 65535``
  (ArduPilot sends ``-1`` in the uint16 field), list and by-index answers the
  real index;
* a PARAM_SET echo goes to every link (``broadcast``), with the value in force:
  the new one when accepted, the old one when refused (plus a STATUSTEXT that
  says why, to the requesting link only);
* unknown names or indices get no PARAM_VALUE (as in ArduPilot) but a
  STATUSTEXT naming the parameter.

Values travel as float32.  INT32 values are cast to float by default (the
ArduPilot convention); ``encoding="bytewise"`` reinterprets the int32 bits
as float32 (the PX4 convention).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import struct
from pathlib import Path
from typing import Callable, Iterable

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ..fileio import atomic_write_text

__all__ = [
    "REAL32",
    "INT32",
    "NAME_MAX",
    "ParamError",
    "ParamSpec",
    "ParamTable",
    "ParamReply",
    "ParamProtocol",
]

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
INT32 = mavlink2.MAV_PARAM_TYPE_INT32
NAME_MAX = 16
INDEX_BY_NAME = 65535
_TYPE_NAMES = {REAL32: "REAL32", INT32: "INT32"}
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


class ParamError(ValueError):
    """A parameter definition, value or persisted file is invalid."""


Validator = Callable[[float], "str | None"]


@dataclasses.dataclass(frozen=True)
class ParamSpec:
    """One parameter.

    Parameters
    ----------
    name : str
        At most 16 characters, ``[A-Z0-9_]`` by convention.
    default : float
        Value at start (and after :meth:`ParamTable.reset`).
    type : int
        ``REAL32`` or ``INT32`` (MAV_PARAM_TYPE).
    minimum, maximum : float
        Inclusive bounds; ``-inf``/``inf`` for none.
    units, description : str
        Shown in the docs and in refusal messages.
    validator : callable, optional
        ``validator(value) -> None | str``; a string refuses the set with
        that reason (called after type and range checks).
    on_set : callable, optional
        ``on_set(name, value)`` called after a value is accepted.
    """

    name: str
    default: float
    type: int = REAL32
    minimum: float = -math.inf
    maximum: float = math.inf
    units: str = ""
    description: str = ""
    validator: Validator | None = None
    on_set: Callable[[str, float], None] | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or len(self.name) > NAME_MAX:
            raise ParamError(f"parameter name {self.name!r} must be 1..{NAME_MAX} characters")
        if self.type not in _TYPE_NAMES:
            raise ParamError(f"{self.name}: type must be REAL32 ({REAL32}) or INT32 ({INT32}), got {self.type!r}")
        if not self.minimum <= self.maximum:
            raise ParamError(f"{self.name}: minimum {self.minimum} > maximum {self.maximum}")
        err = self.check(self.default, run_validator=False)
        if err:
            raise ParamError(f"{self.name}: default {self.default!r} invalid: {err}")

    def check(self, value, run_validator: bool = True) -> str | None:
        """Return why ``value`` is refused, or None when it is acceptable."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            return f"{self.name}: value {value!r} is not a number"
        if not math.isfinite(v):
            return f"{self.name}: value {v!r} is not finite"
        if self.type == INT32:
            if v != round(v):
                return f"{self.name}: INT32 parameter needs an integer, got {v!r}"
            if not _INT32_MIN <= v <= _INT32_MAX:
                return f"{self.name}: {v!r} outside the INT32 range"
        if not self.minimum <= v <= self.maximum:
            unit = f" {self.units}" if self.units else ""
            return f"{self.name}: {v:g}{unit} outside [{self.minimum:g}, {self.maximum:g}]"
        if run_validator and self.validator is not None:
            return self.validator(v)
        return None

    def coerce(self, value) -> float:
        v = float(value)
        return float(int(round(v))) if self.type == INT32 else v


class ParamTable:
    """Ordered, typed parameter values with optional atomic persistence.

    Parameters
    ----------
    specs : iterable of ParamSpec
        Order defines the MAVLink ``param_index``.
    persist_path : path, optional
        JSON file ``{name: value}``: loaded at construction (entries that
        are unknown or refused are skipped and listed in
        :attr:`load_warnings`) and rewritten atomically after every accepted
        set.

    Raises
    ------
    ParamError
        Duplicate names, or an unreadable / malformed persisted file.
    """

    def __init__(self, specs: Iterable[ParamSpec], *, persist_path: str | os.PathLike | None = None):
        self._specs: dict[str, ParamSpec] = {}
        for s in specs:
            if s.name in self._specs:
                raise ParamError(f"duplicate parameter name {s.name}")
            self._specs[s.name] = s
        self._names = list(self._specs)
        self._values = {n: s.coerce(s.default) for n, s in self._specs.items()}
        self.persist_path = Path(persist_path) if persist_path is not None else None
        self.load_warnings: list[str] = []
        if self.persist_path is not None and self.persist_path.exists():
            self._load()

    # -- access ------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name) -> bool:
        return name in self._specs

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    @property
    def names(self) -> list[str]:
        return list(self._names)

    def spec(self, name: str) -> ParamSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def index(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str:
        if not 0 <= index < len(self._names):
            raise ParamError(f"parameter index {index} outside 0..{len(self._names) - 1}")
        return self._names[index]

    def get(self, name: str) -> float:
        self.spec(name)
        return self._values[name]

    def items(self):
        return [(n, self._values[n]) for n in self._names]

    # -- change ------------------------------------------------------------------
    def set(self, name: str, value, *, notify: bool = True) -> str | None:
        """Set a value; return None when accepted or the reason it was refused.

        A refused value leaves the table (and its file) unchanged.
        """
        if name not in self._specs:
            return f"unknown parameter {name!r}"
        spec = self._specs[name]
        err = spec.check(value)
        if err:
            return err
        self._values[name] = spec.coerce(value)
        if self.persist_path is not None:
            self.save()
        if notify and spec.on_set is not None:
            spec.on_set(name, self._values[name])
        return None

    def set_quiet(self, name: str, value) -> None:
        """Store a value without validation or callbacks (internal bookkeeping,
        e.g. a one-shot trigger resetting itself to 0)."""
        spec = self.spec(name)
        self._values[name] = spec.coerce(value)

    def reset(self) -> None:
        """All values back to their defaults (no callbacks, file untouched)."""
        self._values = {n: s.coerce(s.default) for n, s in self._specs.items()}

    # -- persistence -------------------------------------------------------------
    def save(self, path: str | os.PathLike | None = None) -> None:
        """Write ``{name: value}`` as JSON, atomically."""
        path = Path(path) if path is not None else self.persist_path
        if path is None:
            raise ParamError("no persistence file configured")
        data = json.dumps({n: self._values[n] for n in self._names}, indent=1, sort_keys=False)
        atomic_write_text(path, data + "\n")

    def _load(self) -> None:
        where = str(self.persist_path)
        try:
            doc = json.loads(self.persist_path.read_text())
        except OSError as exc:
            raise ParamError(f"{where}: cannot read parameter file ({exc.strerror or exc})") from None
        except json.JSONDecodeError as exc:
            raise ParamError(f"{where}: not valid JSON ({exc})") from None
        if not isinstance(doc, dict):
            raise ParamError(f"{where}: expected a JSON object of name: value")
        for name, value in doc.items():
            if name not in self._specs:
                self.load_warnings.append(f"{where}: unknown parameter {name!r} ignored")
                continue
            err = self._specs[name].check(value)
            if err:
                self.load_warnings.append(f"{where}: {err}; default kept")
                continue
            self._values[name] = self._specs[name].coerce(value)


@dataclasses.dataclass
class ParamReply:
    """What the link layer sends after a parameter message.

    ``to_sender`` go to the link the request came from; ``to_all`` go to every
    link (the PARAM_SET echo, as ArduPilot broadcasts it).
    """

    to_sender: list = dataclasses.field(default_factory=list)
    to_all: list = dataclasses.field(default_factory=list)
    accepted: bool | None = None  # PARAM_SET only: whether the value was taken
    error: str | None = None


def _decode_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamProtocol:
    """The parameter microservice over a :class:`ParamTable`.

    Parameters
    ----------
    table : ParamTable
    system_id, component_id : int
        Requests whose ``target_system`` is neither this nor 0, or whose
        ``target_component`` is neither this nor 0, are ignored.
    encoding : {"cast", "bytewise"}
        How INT32 values travel in the float field (ArduPilot: cast; PX4:
        bytewise).
    """

    HANDLED = ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET")

    def __init__(self, table: ParamTable, *, system_id: int = 1, component_id: int = 1, encoding: str = "cast"):
        if encoding not in ("cast", "bytewise"):
            raise ParamError(f"encoding must be 'cast' or 'bytewise', got {encoding!r}")
        self.table = table
        self.system_id = system_id
        self.component_id = component_id
        self.encoding = encoding

    # -- encoding ------------------------------------------------------------------
    def encode(self, name: str) -> float:
        spec = self.table.spec(name)
        v = self.table[name]
        if spec.type == INT32 and self.encoding == "bytewise":
            return struct.unpack("<f", struct.pack("<i", int(v)))[0]
        return float(v)

    def decode(self, name: str, wire_value: float) -> float:
        spec = self.table.spec(name)
        if spec.type == INT32 and self.encoding == "bytewise":
            return float(struct.unpack("<i", struct.pack("<f", wire_value))[0])
        return float(wire_value)

    def value_message(self, name: str, index: int | None = None):
        """PARAM_VALUE for ``name``; ``index=None`` gives the by-name 65535."""
        spec = self.table.spec(name)
        return mavlink2.MAVLink_param_value_message(
            name.encode("ascii"), self.encode(name), spec.type, len(self.table),
            INDEX_BY_NAME if index is None else index,
        )

    @staticmethod
    def statustext(text: str, severity: int = mavlink2.MAV_SEVERITY_WARNING):
        return mavlink2.MAVLink_statustext_message(severity, text[:50].encode("ascii", errors="replace"))

    # -- handling --------------------------------------------------------------------
    def targets_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, self.component_id)

    def handle(self, msg) -> ParamReply | None:
        """Answer a parameter message; None if it is not one or not for us."""
        kind = msg.get_type()
        if kind not in self.HANDLED or not self.targets_us(msg):
            return None
        if kind == "PARAM_REQUEST_LIST":
            return ParamReply(to_sender=[self.value_message(n, i) for i, n in enumerate(self.table.names)])
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg)
        return self._set(msg)

    def _read(self, msg) -> ParamReply:
        if msg.param_index >= 0:
            try:
                name = self.table.name_at(msg.param_index)
            except ParamError as exc:
                return ParamReply(to_sender=[self.statustext(str(exc))], error=str(exc))
            return ParamReply(to_sender=[self.value_message(name, msg.param_index)])
        name = _decode_name(msg.param_id)
        if name not in self.table:
            err = f"unknown parameter {name}"
            return ParamReply(to_sender=[self.statustext(err)], error=err)
        return ParamReply(to_sender=[self.value_message(name)])

    def _set(self, msg) -> ParamReply:
        name = _decode_name(msg.param_id)
        if name not in self.table:
            err = f"unknown parameter {name}"
            return ParamReply(to_sender=[self.statustext(err)], accepted=False, error=err)
        err = self.table.set(name, self.decode(name, msg.param_value))
        reply = ParamReply(to_all=[self.value_message(name)], accepted=err is None, error=err)
        if err:
            reply.to_sender.append(self.statustext(err))
        return reply

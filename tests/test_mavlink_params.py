"""The shared parameter table and protocol handler (pure: message objects, no sockets)."""

import json
import math
import struct

import pytest

from companion.mavlink.params import (INT32, REAL32, ParamError, ParamProtocol, ParamSpec, ParamTable)
from pymavlink.dialects.v20 import ardupilotmega as mav


def _table(tmp_path=None, validator=None, calls=None):
    on_set = (lambda n, v: calls.append((n, v))) if calls is not None else None
    specs = [
        ParamSpec("PND_GAIN", 1.5, REAL32, 0.0, 10.0, units="1/s", on_set=on_set, validator=validator),
        ParamSpec("PND_MODE", 2, INT32, 0, 5, on_set=on_set),
    ]
    return ParamTable(specs, persist_path=None if tmp_path is None else tmp_path / "p.json")


def _set(name, value, ptype=REAL32, ts=1, tc=1):
    return mav.MAVLink_param_set_message(ts, tc, name.encode(), value, ptype)


def test_spec_rejects_bad_definitions():
    with pytest.raises(ParamError, match="1..16"):
        ParamSpec("A" * 17, 0.0)
    with pytest.raises(ParamError, match="REAL32"):
        ParamSpec("X", 0.0, type=3)
    with pytest.raises(ParamError, match="default"):
        ParamSpec("X", 20.0, minimum=0.0, maximum=1.0)
    with pytest.raises(ParamError, match="duplicate"):
        ParamTable([ParamSpec("X", 0.0), ParamSpec("X", 1.0)])


@pytest.mark.parametrize("name,value,why", [
    ("PND_GAIN", 11.0, "outside"), ("PND_GAIN", math.nan, "not finite"), ("PND_MODE", 2.5, "integer"),
    ("PND_MODE", -1, "outside"), ("NOPE", 1.0, "unknown"),
])
def test_refused_values_leave_table_unchanged(name, value, why):
    t = _table()
    before = t.items()
    assert why in t.set(name, value)
    assert t.items() == before


def test_validator_and_callback():
    calls = []
    t = _table(validator=lambda v: "must not be 3" if v == 3.0 else None, calls=calls)
    assert t.set("PND_GAIN", 3.0) == "must not be 3"
    assert t.set("PND_GAIN", 4.0) is None
    assert calls == [("PND_GAIN", 4.0)] and t["PND_GAIN"] == 4.0


def test_list_read_set_protocol():
    proto = ParamProtocol(_table(), system_id=1, component_id=1)
    listing = proto.handle(mav.MAVLink_param_request_list_message(1, 1)).to_sender
    assert [m.param_id for m in listing] == ["PND_GAIN", "PND_MODE"]
    assert [m.param_index for m in listing] == [0, 1] and {m.param_count for m in listing} == {2}
    assert listing[1].param_type == INT32 and listing[1].param_value == 2.0

    by_name = proto.handle(mav.MAVLink_param_request_read_message(1, 1, b"PND_MODE", -1)).to_sender[0]
    assert by_name.param_id == "PND_MODE" and by_name.param_index == 65535
    by_index = proto.handle(mav.MAVLink_param_request_read_message(1, 1, b"", 0)).to_sender[0]
    assert by_index.param_id == "PND_GAIN" and by_index.param_index == 0

    ok = proto.handle(_set("PND_GAIN", 2.5))
    assert ok.accepted and ok.to_all[0].param_value == 2.5 and ok.to_all[0].param_index == 65535
    assert not ok.to_sender

    refused = proto.handle(_set("PND_GAIN", 99.0))
    assert refused.accepted is False
    assert refused.to_all[0].param_value == 2.5          # echo carries the value in force
    assert "outside" in refused.to_sender[0].text        # and a STATUSTEXT says why


def test_unknown_and_not_for_us():
    proto = ParamProtocol(_table(), system_id=1, component_id=1)
    r = proto.handle(mav.MAVLink_param_request_read_message(1, 1, b"NOPE", -1))
    assert r.to_sender[0].get_type() == "STATUSTEXT" and "NOPE" in r.to_sender[0].text
    assert proto.handle(mav.MAVLink_param_request_read_message(1, 1, b"", 7)).error
    assert proto.handle(mav.MAVLink_param_request_list_message(5, 1)) is None   # other system
    assert proto.handle(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)) is None


def test_bytewise_int_encoding():
    proto = ParamProtocol(_table(), encoding="bytewise")
    wire = proto.value_message("PND_MODE").param_value
    assert struct.unpack("<i", struct.pack("<f", wire))[0] == 2
    five = struct.unpack("<f", struct.pack("<i", 5))[0]
    assert proto.handle(_set("PND_MODE", five, INT32)).accepted and proto.table["PND_MODE"] == 5.0


def test_persistence_is_atomic_and_reloaded(tmp_path):
    t = _table(tmp_path)
    assert t.set("PND_GAIN", 7.0) is None
    assert json.loads((tmp_path / "p.json").read_text())["PND_GAIN"] == 7.0
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]        # no temp files left
    assert t.set("PND_GAIN", 70.0) is not None
    assert json.loads((tmp_path / "p.json").read_text())["PND_GAIN"] == 7.0
    assert _table(tmp_path)["PND_GAIN"] == 7.0


def test_persisted_file_errors(tmp_path):
    (tmp_path / "p.json").write_text("{not json")
    with pytest.raises(ParamError, match="not valid JSON"):
        _table(tmp_path)
    (tmp_path / "p.json").write_text(json.dumps({"PND_GAIN": 50.0, "OLD": 1}))
    t = _table(tmp_path)
    assert t["PND_GAIN"] == 1.5 and len(t.load_warnings) == 2

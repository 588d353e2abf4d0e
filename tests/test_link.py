"""The companion's MAVLink link against a small pymavlink peer over real UDP.

The peer lives in this process (a thread for the answering cases) rather than
being the SITL stub because these tests need an autopilot that misbehaves in
ways the stub does not offer: one that refuses SET_MESSAGE_INTERVAL, never
sends a heartbeat, or shares the link with strangers.
"""

import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from companion.mavlink.link import (Attitude, CompanionLink, GlobalPosition, Heartbeat, Incoming,  # noqa: E402
                                    LinkError, TlogWriter)

M = mavutil.mavlink


def _peer(sysid=1, compid=1):
    p = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=sysid, source_component=compid,
                                   dialect="ardupilotmega")
    return p, p.port.getsockname()[1]


def _as(peer, sysid, compid):
    peer.mav.srcSystem, peer.mav.srcComponent = sysid, compid


def _autopilot_heartbeat(peer, custom_mode=4, armed=True):
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    peer.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, custom_mode, M.MAV_STATE_ACTIVE)


def _attached(tmp_path=None, **kw):
    peer, port = _peer()
    tlog = TlogWriter(tmp_path / "c.tlog") if tmp_path else None
    link = CompanionLink(f"udpout:127.0.0.1:{port}", tlog=tlog, **kw)
    link.send_heartbeat()
    ours = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
    assert ours is not None
    _autopilot_heartbeat(peer)
    hb = link.wait_heartbeat(2.0)
    return peer, link, ours, hb


def test_identity_and_autopilot_heartbeat(tmp_path):
    peer, link, ours, hb = _attached()
    try:
        assert ours.type == M.MAV_TYPE_ONBOARD_CONTROLLER and ours.autopilot == M.MAV_AUTOPILOT_INVALID
        assert ours.get_srcComponent() == 191
        assert isinstance(hb, Heartbeat) and hb.armed and hb.mode == "GUIDED" and not hb.is_px4
        assert (link.target_system, link.target_component, link.source_system) == (1, 1, 1)
    finally:
        link.close()
        peer.close()


def test_no_heartbeat_is_a_clear_error():
    peer, port = _peer()
    link = CompanionLink(f"udpout:127.0.0.1:{port}")
    t0 = time.monotonic()
    with pytest.raises(LinkError, match=r"no autopilot heartbeat from any autopilot on 'udpout:127.0.0.1:\d+' "
                                        r"within 0.5 s"):
        link.wait_heartbeat(0.5)
    assert time.monotonic() - t0 < 2.0
    link.close()
    peer.close()


def test_bad_connection_string_is_a_clear_error():
    with pytest.raises(LinkError, match="cannot open MAVLink connection 'tcp:127.0.0.1:1'"):
        CompanionLink("tcp:127.0.0.1:1")


def test_trust_filter_accepts_only_the_autopilot_and_the_payload():
    peer, link, _, _ = _attached(payload_system=2)
    try:
        peer.mav.attitude_send(1000, 0.1, 0.2, 0.0, 0.0, 0.0, 0.0)          # autopilot: accepted
        _as(peer, 7, 1)
        peer.mav.attitude_send(1000, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0)          # a stranger: dropped
        _as(peer, 1, 154)
        peer.mav.attitude_send(1000, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0)          # a gimbal of ours: dropped
        _as(peer, 2, 1)
        peer.mav.global_position_int_send(1000, 10, 20, 30, 40, 0, 0, 0, 0)  # the payload: accepted
        peer.mav.attitude_send(1000, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0)          # but only its position
        _as(peer, 255, 190)
        peer.mav.param_request_list_send(1, 191)                              # a GCS asking us: accepted
        time.sleep(0.2)
        got = link.poll()
        atts = [s for s in got if isinstance(s, Attitude)]
        assert len(atts) == 1 and atts[0].roll == pytest.approx(0.1) and atts[0].t_boot == 1.0
        assert [s.system for s in got if isinstance(s, GlobalPosition)] == [2]
        assert [s.type for s in got if isinstance(s, Incoming)] == ["PARAM_REQUEST_LIST"]
        assert link.counts["untrusted"] == 3
    finally:
        link.close()
        peer.close()


class _Responder(threading.Thread):
    """Answers COMMAND_LONG with ``result`` and PARAM_REQUEST_READ from ``params``; bounded in time."""

    def __init__(self, peer, result, params=None, seconds=3.0):
        super().__init__(daemon=True)
        self.peer, self.result, self.params = peer, result, params or {}
        self.deadline = time.monotonic() + seconds
        self.seen = []

    def run(self):
        while time.monotonic() < self.deadline:
            m = self.peer.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            self.seen.append(m)
            if m.get_type() == "COMMAND_LONG":
                self.peer.mav.command_ack_send(m.command, self.result)
            elif m.get_type() == "PARAM_REQUEST_READ":
                name = m.param_id
                if name in self.params:
                    self.peer.mav.param_value_send(name.encode(), self.params[name], M.MAV_PARAM_TYPE_REAL32, 1, 0)


@pytest.mark.parametrize("result, accepted", [(M.MAV_RESULT_ACCEPTED, True), (M.MAV_RESULT_UNSUPPORTED, False)])
def test_message_interval_request_and_data_stream_fallback(result, accepted):
    peer, link, _, _ = _attached()
    r = _Responder(peer, result, {"GUID_OPTIONS": 48.0})
    r.start()
    try:
        assert link.request_message_interval(M.MAVLINK_MSG_ID_ATTITUDE, 50.0) is accepted
        link.request_data_stream(M.MAV_DATA_STREAM_EXTRA1, 50.0)
        assert link.read_param("GUID_OPTIONS", 1.0) == 48.0
        assert link.read_param("NO_SUCH", 0.3) is None
    finally:
        r.deadline = 0
        r.join(1)
        link.close()
        peer.close()
    cmd = next(m for m in r.seen if m.get_type() == "COMMAND_LONG")
    assert cmd.command == M.MAV_CMD_SET_MESSAGE_INTERVAL and cmd.param1 == M.MAVLINK_MSG_ID_ATTITUDE
    assert cmd.param2 == pytest.approx(20000.0)  # us
    rds = next(m for m in r.seen if m.get_type() == "REQUEST_DATA_STREAM")
    assert (rds.req_stream_id, rds.req_message_rate, rds.start_stop) == (M.MAV_DATA_STREAM_EXTRA1, 50, 1)


def test_setpoint_wire_format_and_non_finite_refusal():
    peer, link, _, _ = _attached()
    try:
        link.send_accel_setpoint(0.25, -0.5)
        sp = peer.recv_match(type="SET_POSITION_TARGET_LOCAL_NED", blocking=True, timeout=2)
        assert sp.type_mask == 3135 and sp.coordinate_frame == M.MAV_FRAME_LOCAL_NED
        assert (sp.afx, sp.afy, sp.afz) == (0.25, -0.5, 0.0)
        assert (sp.target_system, sp.target_component) == (1, 1)
        with pytest.raises(ValueError, match="non-finite"):
            link.send_accel_setpoint(math.nan, 0.0)
    finally:
        link.close()
        peer.close()


def test_tlog_is_readable_by_mavlogdump(tmp_path):
    peer, link, _, _ = _attached(tmp_path)
    try:
        peer.mav.attitude_send(1234, 0.1, 0.2, 0.0, 0.0, 0.0, 0.0)
        time.sleep(0.1)
        link.poll()
        link.send_statustext("PND: hello")
    finally:
        link.tlog.close()
        link.close()
        peer.close()
    dump = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run([sys.executable, str(dump), str(tmp_path / "c.tlog")], capture_output=True, text=True,
                         timeout=30, env={**os.environ, "MAVLINK20": "1"}).stdout
    assert "ATTITUDE {time_boot_ms : 1234" in out
    assert "STATUSTEXT" in out and "PND: hello" in out
    assert out.count("HEARTBEAT") >= 2  # ours (sent) and the autopilot's (received)


def test_run_without_an_autopilot_exits_3_with_a_clear_message(tmp_path):
    """The real command as a process: nothing answers on the port it is pointed at."""
    peer, port = _peer()  # bound, silent: no heartbeat ever comes
    try:
        r = subprocess.run([sys.executable, "-m", "companion", "run", "--connect", f"udpout:127.0.0.1:{port}",
                            "--heartbeat-timeout", "1", "--params-file", str(tmp_path / "p.json")],
                           capture_output=True, text=True, timeout=30, env={**os.environ, "MAVLINK20": "1"})
    finally:
        peer.close()
    assert r.returncode == 3
    assert f"no autopilot heartbeat from any autopilot on 'udpout:127.0.0.1:{port}' within 1 s" in r.stderr

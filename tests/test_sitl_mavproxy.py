"""A standard ground station (MAVProxy from PyPI) attaches to the stub (separate processes).

MAVProxy runs with its console on a pipe: the test types commands into its
stdin and reads its stdout; what it changed is checked from the stub's side by
a second, plain pymavlink client.
"""

import os

import pytest

from mavproxy_helpers import MAVPROXY, Mavproxy
from sitl_helpers import connect, recv, sitl  # noqa: F401

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
pytestmark = [pytest.mark.e2e, pytest.mark.skipif(not MAVPROXY.exists(), reason="MAVProxy not installed")]


def test_mavproxy_attaches_sees_mode_and_changes_things(sitl, tmp_path):
    stub = sitl("--speedup", "1")
    watcher = connect(stub)
    assert recv(watcher, "HEARTBEAT") is not None
    watcher.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, M.MAVLINK_MSG_ID_ATTITUDE, 2e4, 0, 0, 0, 0, 0)
    try:
        with Mavproxy(["--master", stub.tcp_url], tmp_path) as gcs:
            assert gcs.wait("Mode STABILIZE", 20), gcs.seen                 # it sees the mode
            assert gcs.wait("parameters", 20), gcs.seen                     # fetched the parameter list
            gcs.send("mode GUIDED")
            hb = recv(watcher, "HEARTBEAT", 5, cond=lambda m: m.custom_mode == 4)
            assert hb is not None
            assert gcs.wait("GUIDED", 5), gcs.seen
            gcs.send("param set SIM_SWING_X 0.1")
            pv = recv(watcher, "PARAM_VALUE", 5, cond=lambda m: m.param_id == "SIM_SWING_X")
            assert pv is not None and pv.param_value == pytest.approx(0.1)
            att = recv(watcher, "ATTITUDE", 3, cond=lambda m: m.pitch > 0.09)   # the kick happened
            assert att is not None
            gcs.send("arm throttle")
            assert recv(watcher, "HEARTBEAT", 5, cond=lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None
            assert gcs.wait("ARMED", 5), gcs.seen                            # and it sees arming
    finally:
        watcher.close()

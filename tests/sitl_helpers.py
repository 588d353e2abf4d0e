"""Start ``pendulum-sitl`` as a separate process on free loopback ports (shared helper).

Usage in a test module::

    from sitl_helpers import sitl, connect, recv   # noqa: F401  (sitl is a fixture)

    def test_something(sitl):
        stub = sitl("--speedup", "5")          # waits for READY, killed in teardown
        conn = connect(stub)                   # pymavlink client over TCP
        hb = recv(conn, "HEARTBEAT", timeout=5)

Each stub gets a TCP server on a free port (``--tcp 127.0.0.1:0``; the bound
port is read from its READY line) and, unless asked, no UDP stream.  Every
process is killed by PID in the fixture teardown.
"""

from __future__ import annotations

import os
import selectors
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

import pytest  # noqa: E402

from companion.process import stop_process  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SITL_CMD = [sys.executable, "-m", "sitl"]


def free_udp_port() -> int:
    """A UDP port that was free a moment ago (bind port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SitlProcess:
    """A running stub: ``proc``, ``ready`` (the READY line), ``tcp`` (host, port), ``udpin``."""

    def __init__(self, args, ready_timeout: float = 15.0):
        cmd = SITL_CMD + list(args)
        if "--tcp" not in args and "--no-tcp" not in args:
            cmd += ["--tcp", "127.0.0.1:0"]
        if "--udpout" not in args:
            cmd += ["--no-udpout"]
        self.cmd = cmd
        self.stderr_text = ""
        # stderr goes to a file, not a pipe nobody drains (a full pipe would stall the stub).
        self._err = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=self._err,
                                     env={**os.environ, "MAVLINK20": "1", "PYTHONUNBUFFERED": "1"})
        self.ready = self._wait_ready(ready_timeout)
        fields = dict(f.split("=", 1) for f in self.ready.split()[1:])
        self.fields = fields
        self.tcp = _addr(fields.get("tcp"))
        self.udpin = _addr(fields.get("udpin"))

    def _wait_ready(self, timeout: float) -> str:
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout
        try:
            while time.monotonic() < deadline:
                if not sel.select(max(0.0, deadline - time.monotonic())):
                    continue
                line = self.proc.stdout.readline().decode()
                if not line:
                    break
                if line.startswith("READY"):
                    return line.strip()
        finally:
            sel.close()
        err = self.stop()
        raise RuntimeError(f"pendulum-sitl did not print READY within {timeout} s: {self.cmd}\n{err}")

    def stop(self, timeout: float = 5.0) -> str:
        """SIGTERM, then SIGKILL if needed (by PID); returns stderr text."""
        stop_process(self.proc, timeout)
        if not self._err.closed:
            self._err.seek(0)
            self.stderr_text = self._err.read().decode(errors="replace")
            self._err.close()
            self.proc.stdout.close()
        return self.stderr_text

    @property
    def tcp_url(self) -> str:
        return "tcp:%s:%d" % self.tcp


def _addr(text):
    if not text or text == "none":
        return None
    host, _, port = text.rpartition(":")
    return host, int(port)


@pytest.fixture
def sitl():
    """Factory fixture: ``sitl(*args)`` starts a stub; all are stopped at teardown."""
    procs: list[SitlProcess] = []

    def start(*args, ready_timeout: float = 15.0) -> SitlProcess:
        p = SitlProcess([str(a) for a in args], ready_timeout)
        procs.append(p)
        return p

    yield start
    for p in procs:
        p.stop()


def connect(stub: SitlProcess, source_system: int = 255, url: str | None = None):
    """A pymavlink client over TCP (or ``url``), ardupilotmega dialect, MAVLink 2."""
    conn = mavutil.mavlink_connection(url or stub.tcp_url, source_system=source_system,
                                      source_component=190, dialect="ardupilotmega", autoreconnect=False)
    return conn


def recv(conn, kind, timeout: float = 5.0, cond=None, sysid: int | None = 1):
    """First message of ``kind`` (str or list) from ``sysid`` satisfying ``cond`` within ``timeout`` s, else None."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        m = conn.recv_match(type=kind, blocking=True, timeout=min(left, 0.5))
        if m is None:
            continue
        if sysid is not None and m.get_srcSystem() != sysid:
            continue
        if cond is None or cond(m):
            return m


def collect(conn, kind, duration: float, sysid: int | None = 1) -> list:
    """All messages of ``kind`` for ``duration`` wall seconds."""
    out = []
    deadline = time.monotonic() + duration
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return out
        m = conn.recv_match(type=kind, blocking=True, timeout=min(left, 0.2))
        if m is not None and (sysid is None or m.get_srcSystem() == sysid):
            out.append(m)


def command(conn, cmd: int, *params, timeout: float = 5.0, target_system: int = 1):
    """COMMAND_LONG and its COMMAND_ACK (None if none came)."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(target_system, 1, cmd, 0, *p)
    return recv(conn, "COMMAND_ACK", timeout, cond=lambda m: m.command == cmd)


def set_param(conn, name: str, value: float, ptype=mavutil.mavlink.MAV_PARAM_TYPE_REAL32, timeout: float = 5.0):
    """PARAM_SET and the PARAM_VALUE echo for ``name`` (None if none came)."""
    conn.mav.param_set_send(1, 1, name.encode(), float(value), ptype)
    return recv(conn, "PARAM_VALUE", timeout, cond=lambda m: m.param_id == name)

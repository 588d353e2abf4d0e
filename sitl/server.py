"""The stub's MAVLink side: endpoints, per-link streams, commands, faults.

One process, one loop.  Each iteration services the sockets (a selector, all
non-blocking), steps the physics once (``sitl.plant``), lets the vehicle
state machine pick the command (``sitl.vehicle``) and sends whatever telemetry
is due on each link, in simulated time.  Real-time pacing uses the monotonic
clock: the step that ends at simulated ``t`` is taken at wall time
``t0 + t / speedup``; ``afap`` never waits.

Links
-----
* TCP server (default 127.0.0.1:5760): every accepted client is a link.
* UDP out (default 127.0.0.1:14550, repeatable): sends to the address and
  reads whatever the peer sends back from that address (ArduPilot's
  ``udpclient``).
* UDP in: binds an address, answers the last sender.
* the log link (``--log FILE.tlog``): a file, fault-free, all streams.

Each link has its own pymavlink ``MAVLink`` object (own sequence numbers),
its own parser and its own stream intervals.
"""

from __future__ import annotations

import dataclasses
import math
import random
import gc
import selectors
import socket
import sys
import time

import numpy as np

from companion.mavlink.params import ParamProtocol
from pymavlink.dialects.v20 import ardupilotmega as mav

from .faults import FaultState, OutQueue
from .log import CsvLog, open_log
from .parameters import build_params
from .plant import InnerLoopConfig, Plant, hold_command
from .telemetry import Telemetry
from .vehicle import PX4Vehicle, make_vehicle

__all__ = ["SitlConfig", "SitlServer", "STREAMS", "DEFAULT_RATES", "STREAM_GROUPS", "PAYLOAD_SYSID"]

STREAMS = ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT",
           "SYSTEM_TIME", "POSITION_TARGET_LOCAL_NED")
MSG_ID = {name: getattr(mav, "MAVLINK_MSG_ID_" + name) for name in STREAMS}
NAME_OF_ID = {v: k for k, v in MSG_ID.items()}
#: Rates [Hz] a link starts with (and gets back after a reboot).
DEFAULT_RATES = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "ATTITUDE": 4.0, "LOCAL_POSITION_NED": 4.0,
                 "GLOBAL_POSITION_INT": 4.0, "SYSTEM_TIME": 1.0, "POSITION_TARGET_LOCAL_NED": 2.0}
#: REQUEST_DATA_STREAM ids (ArduPilot's grouping) -> messages of this stub in them.
STREAM_GROUPS = {
    mav.MAV_DATA_STREAM_RAW_SENSORS: (),
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "POSITION_TARGET_LOCAL_NED"),
    mav.MAV_DATA_STREAM_RC_CHANNELS: (),
    mav.MAV_DATA_STREAM_RAW_CONTROLLER: (),
    mav.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mav.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mav.MAV_DATA_STREAM_EXTRA2: (),
    mav.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME",),
}
PAYLOAD_SYSID = 2
_LINK_ACTIONS = ("SIM_NAN", "SIM_GARBAGE", "SIM_LINK_CLOSE", "SIM_REBOOT")
PAYLOAD_RATES = {"HEARTBEAT": 1.0, "GLOBAL_POSITION_INT": 10.0}
FTP_NAK = 129
FTP_ERR_FILE_NOT_FOUND = 10
REBOOT_SILENCE = 1.0          # s without any message while "rebooting"
TCP_BACKLOG_LIMIT = 1 << 20   # bytes queued for a client that does not read: drop it
MAX_TCP_CLIENTS = 32
CATCH_UP_MAX = 0.2            # s (simulated) of lag caught up in a burst; a longer lag skips slots
REOPEN_RETRY = 0.5            # s between attempts to reopen endpoints after SIM_LINK_CLOSE
CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)


@dataclasses.dataclass
class SitlConfig:
    """Everything ``pendulum-sitl`` takes on its command line (see :mod:`sitl.cli`)."""

    tcp: tuple[str, int] | None = ("127.0.0.1", 5760)
    udpout: list = dataclasses.field(default_factory=lambda: [("127.0.0.1", 14550)])
    udpin: tuple[str, int] | None = None
    autopilot: str = "ardupilot"
    vehicle: str = "rotorcraft"
    model: object = None            # a PendulumModel
    speedup: float | None = 1.0     # None: as fast as possible
    rate_hz: float = 400.0
    home: tuple[float, float, float] = (-35.363261, 149.165230, 584.0)
    swing: tuple[float, float] = (0.0, 0.0)
    params: list = dataclasses.field(default_factory=list)   # [(name, value)]
    duration: float | None = None
    logs: list = dataclasses.field(default_factory=list)   # FILE.csv and/or FILE.tlog
    log_rate_hz: float = 50.0
    sysid: int = 1
    seed: int | None = None


class _Sink:
    """The ``file`` of a pymavlink MAVLink object: hands packed bytes to the server."""

    __slots__ = ("server", "link")

    def __init__(self, server, link):
        self.server, self.link = server, link

    def write(self, buf):
        self.server.emit(self.link, bytes(buf))


class Link:
    """One MAVLink peer connection with its own sequence, parser and stream rates."""

    def __init__(self, server, kind: str, sock=None, peer=None, label: str = ""):
        self.server = server
        self.kind = kind               # "tcp" | "udpout" | "udpin" | "log"
        self.sock = sock
        self.peer = peer
        self.label = label
        self.out = OutQueue()
        self.txbuf = bytearray()
        self.nan_pending = False
        self.bad_packets = 0
        self.rx_packets = 0
        self.ignored = 0
        self.closed = False
        self.restart(server.now)

    def restart(self, now: float, rates: dict | None = None) -> None:
        """Fresh MAVLink objects (sequence 0) and default stream rates."""
        s = self.server
        self.mav = mav.MAVLink(_Sink(s, self), srcSystem=s.sysid, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self.mav.robust_parsing = True
        self.payload_mav = mav.MAVLink(_Sink(s, self), srcSystem=PAYLOAD_SYSID, srcComponent=1)
        self.intervals = {n: 1.0 / r for n, r in (rates or DEFAULT_RATES).items() if r > 0}
        self.next_due = {n: now for n in self.intervals}
        self.payload_due = {n: now for n in PAYLOAD_RATES}
        self.out.clear()
        self.txbuf.clear()

    def set_interval(self, name: str, interval: float | None, now: float) -> None:
        if interval is None or interval <= 0:
            self.intervals.pop(name, None)
            self.next_due.pop(name, None)
        else:
            self.intervals[name] = interval
            self.next_due[name] = now

    def describe(self) -> str:
        if self.peer is None:
            return self.kind
        return f"{self.kind}:{self.peer[0]}:{self.peer[1]}"


class SitlServer:
    """The stub: build with a :class:`SitlConfig`, :meth:`open`, :meth:`run`, :meth:`close`."""

    def __init__(self, config: SitlConfig):
        self.cfg = c = config
        if c.model is None:
            raise ValueError("SitlConfig.model is required (a companion.model.PendulumModel)")
        if not (c.rate_hz > 0 and math.isfinite(c.rate_hz)):
            raise ValueError(f"--rate-hz must be positive, got {c.rate_hz!r}")
        if c.speedup is not None and not (c.speedup > 0 and math.isfinite(c.speedup)):
            raise ValueError(f"--speedup must be positive, got {c.speedup!r}")
        if not 1 <= c.sysid <= 255 or c.sysid == PAYLOAD_SYSID and c.vehicle == "slung":
            raise ValueError(f"--sysid {c.sysid}: must be 1..255 and not {PAYLOAD_SYSID} with --vehicle slung")
        self.sysid = c.sysid
        self.now = 0.0
        self.boot_t = 0.0
        self.unix0 = time.time()
        self.rng = np.random.default_rng(c.seed)
        self._pending: list[tuple[str, float]] = []
        self.params = build_params(c.autopilot, c.vehicle, on_set=self._on_param_set)
        self.protocol = ParamProtocol(self.params, system_id=self.sysid, component_id=mav.MAV_COMP_ID_AUTOPILOT1,
                                      encoding="bytewise" if c.autopilot == "px4" else "cast")
        self.faults = FaultState(self.params, rng=random.Random(c.seed))
        self.plant = Plant(c.model, 1.0 / c.rate_hz, InnerLoopConfig())
        self.vehicle = make_vehicle(c.autopilot, self.params)
        self.telemetry = Telemetry(self.plant, self.vehicle, self.params, c.home, c.vehicle == "slung",
                                   c.model.length, self.rng, self.unix0)
        self.target = None
        self.links: list[Link] = []
        self.log_link: Link | None = None
        self.csv: CsvLog | None = None
        # select(2) takes microsecond timeouts; epoll and poll round up to whole ms (0.5 ms jitter).
        self.sel = selectors.SelectSelector()
        self.listen_sock = None
        self.udp_socks: list = []
        self.addresses: dict = {}
        self.stats = {"steps": 0, "overruns": 0, "bad_packets": 0, "rx_packets": 0, "ignored": 0, "late_skipped": 0}
        self._behind = 0.0
        self._poll_every = 1
        self._stop = False
        self._opened = False
        self.plant.kick(*c.swing)
        self.params.set_quiet("SIM_SWING_X", c.swing[0])
        self.params.set_quiet("SIM_SWING_Y", c.swing[1])
        for name, value in c.params:
            err = self.params.set(name, value)
            if err:
                raise ValueError(f"--param {name}={value}: {err}")
        self._apply_pending()   # --param effects are in force from t = 0

    # -- parameters with side effects ---------------------------------------------
    def _on_param_set(self, name: str, value: float) -> None:
        # Effects wait for the next step so the PARAM_VALUE echo (built right
        # after this returns) carries the value that was set.
        self._pending.append((name, value))

    def _apply_pending(self) -> None:
        pending, self._pending = self._pending, []
        if not self._opened:   # --param link faults wait until the endpoints exist
            self._pending = [(n, v) for n, v in pending if n in _LINK_ACTIONS]
            pending = [(n, v) for n, v in pending if n not in _LINK_ACTIONS]
        p, plant, now = self.params, self.plant, self.now
        for link in list(self.links):
            self._flush(link)   # PARAM_VALUE echoes leave before a close or reboot
        for name, value in pending:
            if name == "SIM_SWING_X":
                plant.kick(phi_x=value)
            elif name == "SIM_SWING_Y":
                plant.kick(phi_y=value)
            elif name == "SIM_NAN" and value:
                for link in self.links:
                    link.nan_pending = True
                p.set_quiet("SIM_NAN", 0)
            elif name == "SIM_GARBAGE" and value:
                for link in self.links:
                    link.out.push(now, self.faults.garbage(value))
                p.set_quiet("SIM_GARBAGE", 0)
            elif name == "SIM_DROP_T":
                self.faults.drop_start = now + value
            elif name == "SIM_LINK_CLOSE" and value > 0:
                self._close_links(now + value)
            elif name == "SIM_REBOOT" and value:
                self.reboot()
        inner = plant.inner.config
        inner.lag = p["SIM_LAG"]
        inner.jerk_max = p["SIM_JERK_MAX"]
        if "ANGLE_MAX" in p:
            inner.angle_max = math.radians(p["ANGLE_MAX"] / 100.0)
        else:
            inner.angle_max = math.radians(p["MPC_TILTMAX_AIR"])
        dist = plant.disturbance
        dist.constant = np.array([p["SIM_DIST_X"], p["SIM_DIST_Y"]])
        dist.gust_amp, dist.gust_period, dist.gust_direction = p["SIM_GUST_AMP"], p["SIM_GUST_PERIOD"], p["SIM_GUST_DIR"]

    # -- endpoints ------------------------------------------------------------------
    def open(self) -> str:
        """Open every endpoint; return the READY line (without newline)."""
        c = self.cfg
        for kind, addr, opener in ([("tcp", c.tcp, self._open_tcp)] if c.tcp is not None else []) \
                + [("udpout", d, self._open_udpout) for d in c.udpout] \
                + ([("udpin", c.udpin, self._open_udpin)] if c.udpin is not None else []):
            try:
                opener(addr)
            except OSError as exc:
                raise OSError(f"--{kind} {addr[0]}:{addr[1]}: {exc.strerror or exc}") from None
        for path in c.logs:
            try:
                log = open_log(path, clock=lambda: self.unix0 + self.now)
            except OSError as exc:
                raise OSError(f"--log {path}: {exc.strerror or exc}") from None
            if isinstance(log, CsvLog):
                if self.csv is not None:
                    log.discard()
                    raise ValueError(f"--log {path}: only one CSV log")
                self.csv = log
            else:
                if self.log_link is not None:
                    log.discard()
                    raise ValueError(f"--log {path}: only one .tlog")
                self.log_link = Link(self, "log", label=path)
                self.log_link.file = log
                self._set_log_rates(self.log_link)
        self._opened = True
        parts = ["READY", f"tcp={'%s:%d' % self.addresses['tcp'] if 'tcp' in self.addresses else 'none'}",
                 "udpout=" + (",".join("%s:%d" % d for d in c.udpout) or "none"),
                 f"udpin={'%s:%d' % self.addresses['udpin'] if 'udpin' in self.addresses else 'none'}",
                 f"sysid={self.sysid}", f"autopilot={c.autopilot}", f"vehicle={c.vehicle}"]
        return " ".join(parts)

    def _set_log_rates(self, link: Link) -> None:
        r = self.cfg.log_rate_hz
        rates = {n: (1.0 if n in ("HEARTBEAT", "SYSTEM_TIME") else r) for n in STREAMS}
        link.restart(self.now, rates)

    def _open_tcp(self, addr) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(tuple(addr))
        s.listen(8)
        s.setblocking(False)
        self.listen_sock = s
        self.addresses["tcp"] = s.getsockname()
        self.sel.register(s, selectors.EVENT_READ, ("accept", None))

    def _open_udpout(self, dest) -> None:
        host = socket.gethostbyname(dest[0])        # replies are matched on the numeric address
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0))
        s.setblocking(False)
        link = Link(self, "udpout", sock=s, peer=(host, int(dest[1])))
        self.udp_socks.append(s)
        self.links.append(link)
        self.sel.register(s, selectors.EVENT_READ, ("udp", link))

    def _open_udpin(self, addr) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(tuple(addr) if "udpin" not in self.addresses else self.addresses["udpin"])
        s.setblocking(False)
        self.addresses["udpin"] = s.getsockname()
        link = Link(self, "udpin", sock=s, peer=None)
        self.udp_socks.append(s)
        self.links.append(link)
        self.sel.register(s, selectors.EVENT_READ, ("udp", link))

    def _close_links(self, until: float) -> None:
        """SIM_LINK_CLOSE: every socket closed until ``until``, then reopened."""
        # The listening socket first: a client that sees its link close and reconnects at once must be refused.
        if self.listen_sock is not None:
            self.sel.unregister(self.listen_sock)
            self.listen_sock.close()
            self.listen_sock = None
        for link in list(self.links):
            self._drop_link(link)
        self.udp_socks.clear()
        self.faults.link_closed_until = until

    def _reopen_links(self) -> None:
        self.faults.link_closed_until = None
        c = self.cfg
        try:
            if c.tcp is not None:
                self._open_tcp(self.addresses["tcp"])
            for dest in c.udpout:
                self._open_udpout(dest)
            if c.udpin is not None:
                self._open_udpin(self.addresses["udpin"])
        except OSError as exc:
            # The port was taken meanwhile (e.g. a client's TCP self-connect): stay closed, retry.
            print(f"pendulum-sitl: reopening endpoints failed ({exc.strerror or exc}); retrying in "
                  f"{REOPEN_RETRY} s", file=sys.stderr)
            self._close_links(self.now + REOPEN_RETRY)
            return
        self.params.set_quiet("SIM_LINK_CLOSE", 0)

    def _drop_link(self, link: Link) -> None:
        if link.closed:
            return
        link.closed = True
        if link in self.links:
            self.links.remove(link)
        if link.sock is not None:
            try:
                self.sel.unregister(link.sock)
            except (KeyError, ValueError):
                pass
            link.sock.close()

    # -- output -------------------------------------------------------------------
    def emit(self, link: Link, buf: bytes) -> None:
        """Every packed packet passes here (pymavlink's file.write)."""
        if link.kind == "log":
            link.file.write(buf)
            return
        if link.closed or self.faults.silent(self.now):
            return
        if link.kind == "udpin" and link.peer is None:
            return
        release = self.faults.release_time(self.now, link.out.last_release)
        if release is not None:
            link.out.push(release, buf)

    def _flush(self, link: Link) -> None:
        if link.kind == "log" or link.closed:
            return
        if link.kind == "tcp":
            link.txbuf += link.out.pop_due(self.now)
            if link.txbuf:
                try:
                    n = link.sock.send(link.txbuf)
                    del link.txbuf[:n]
                except (BlockingIOError, InterruptedError):
                    pass
                except OSError:
                    self._drop_link(link)
                    return
                if len(link.txbuf) > TCP_BACKLOG_LIMIT:
                    print(f"pendulum-sitl: dropping {link.describe()}: not reading", file=sys.stderr)
                    self._drop_link(link)
            return
        q = link.out._q
        while q and q[0][0] <= self.now:
            data = q.popleft()[1]
            try:
                link.sock.sendto(data, link.peer)
            except (BlockingIOError, InterruptedError):
                pass          # a full socket buffer loses the datagram, as UDP does
            except OSError:
                pass          # e.g. ECONNREFUSED from an earlier datagram: keep streaming

    def send(self, link: Link, msg, payload: bool = False) -> None:
        (link.payload_mav if payload else link.mav).send(msg)

    def send_all(self, msg) -> None:
        for link in list(self.links):
            self.send(link, msg)
        if self.log_link is not None:
            self.send(self.log_link, msg)

    def statustext_all(self, text: str, severity=mav.MAV_SEVERITY_WARNING) -> None:
        self.send_all(mav.MAVLink_statustext_message(severity, text[:50].encode("ascii", "replace")))

    # -- telemetry ------------------------------------------------------------------
    def _payload_messages(self, link: Link, now: float) -> None:
        due = link.payload_due
        if now >= due["HEARTBEAT"]:
            due["HEARTBEAT"] = _advance(due["HEARTBEAT"], 1.0 / PAYLOAD_RATES["HEARTBEAT"], now)
            # As ArduPilot's SIM_SlungPayload: an AIRSHIP with no autopilot.
            self.send(link, mav.MAVLink_heartbeat_message(mav.MAV_TYPE_AIRSHIP, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                                          mav.MAV_STATE_ACTIVE, 3), payload=True)
        if now >= due["GLOBAL_POSITION_INT"]:
            due["GLOBAL_POSITION_INT"] = _advance(due["GLOBAL_POSITION_INT"], 1.0 / PAYLOAD_RATES["GLOBAL_POSITION_INT"], now)
            self.send(link, self.telemetry.build("PAYLOAD_POSITION", noisy=link.kind != "log"), payload=True)

    def _telemetry(self, link: Link, now: float) -> None:
        noisy = link.kind != "log"
        if link.next_due and now + 1e-9 < min(link.next_due.values()) and self.cfg.vehicle != "slung":
            return  # most physics steps: nothing due on this link
        for name, due in list(link.next_due.items()):
            if now + 1e-9 >= due:
                interval = link.intervals[name]
                link.next_due[name] = _advance(due, interval, now)
                if noisy and self._behind > max(interval, CATCH_UP_MAX):
                    # Catching up after a long stall: skip the slot instead of a burst of stale
                    # messages, as an overloaded autopilot does (the .tlog keeps every one).
                    # Short stalls (a busy VM's tens of ms) are caught up, so rates hold.
                    self.stats["late_skipped"] += 1
                    continue
                nan = name == "ATTITUDE" and link.nan_pending
                if nan:
                    link.nan_pending = False
                self.send(link, self.telemetry.build(name, noisy=noisy, nan=nan))
        if self.cfg.vehicle == "slung":
            self._payload_messages(link, now)

    # -- input ------------------------------------------------------------------
    def _service_io(self, timeout: float) -> None:
        for key, _ in self.sel.select(timeout):
            what, link = key.data
            if what == "accept":
                self._accept()
            else:
                self._receive(key.fileobj, link)

    def _accept(self) -> None:
        try:
            conn, peer = self.listen_sock.accept()
        except (BlockingIOError, InterruptedError):
            return
        if sum(link.kind == "tcp" for link in self.links) >= MAX_TCP_CLIENTS:
            print(f"pendulum-sitl: refusing TCP client {peer[0]}:{peer[1]}: {MAX_TCP_CLIENTS} already connected",
                  file=sys.stderr)
            conn.close()
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        link = Link(self, "tcp", sock=conn, peer=peer)
        self.links.append(link)
        self.sel.register(conn, selectors.EVENT_READ, ("tcp", link))

    def _receive(self, sock, link: Link) -> None:
        for _ in range(64):      # bounded: never starve the physics
            try:
                if link.kind == "tcp":
                    data = sock.recv(65536)
                    if not data:
                        self._drop_link(link)
                        return
                else:
                    data, addr = sock.recvfrom(65536)
                    if link.kind == "udpin":
                        link.peer = addr
                    elif addr != link.peer:
                        continue     # only the configured peer talks on an udpout link
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                if link.kind == "tcp":
                    self._drop_link(link)
                return   # UDP: ICMP errors (ECONNREFUSED) surface here; keep going
            self._parse(link, data)
            if link.closed:
                return

    def _parse(self, link: Link, data: bytes) -> None:
        try:
            msgs = link.mav.parse_buffer(data) or []
        except Exception:   # pymavlink raises on some malformed input even when robust
            link.bad_packets += 1
            self.stats["bad_packets"] += 1
            return
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                link.bad_packets += 1
                self.stats["bad_packets"] += 1
                continue
            link.rx_packets += 1
            self.stats["rx_packets"] += 1
            if self.faults.silent(self.now):
                continue    # rebooting: nobody listens
            try:
                self.handle(link, msg)
            except Exception as exc:   # a malformed field must not stop the vehicle
                link.bad_packets += 1
                self.stats["bad_packets"] += 1
                print(f"pendulum-sitl: dropped {msg.get_type()} from {link.describe()}: {exc}", file=sys.stderr)

    def _for_us(self, msg, link) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        ok = ts in (0, self.sysid) and tc in (0, mav.MAV_COMP_ID_AUTOPILOT1)
        if not ok:
            link.ignored += 1
            self.stats["ignored"] += 1
        return ok

    def handle(self, link: Link, msg) -> None:
        kind = msg.get_type()
        if kind in ParamProtocol.HANDLED:
            reply = self.protocol.handle(msg)
            if reply is not None:
                for m in reply.to_sender:
                    self.send(link, m)
                for m in reply.to_all:
                    self.send_all(m)
            return
        if kind in ("HEARTBEAT", "SYSTEM_TIME", "RADIO_STATUS", "COMMAND_ACK") or not self._for_us(msg, link):
            return
        if kind == "COMMAND_LONG":
            self._command(link, msg, msg.command, [msg.param1, msg.param2, msg.param3, msg.param4,
                                                   msg.param5, msg.param6, msg.param7])
        elif kind == "COMMAND_INT":
            self._command(link, msg, msg.command, [msg.param1, msg.param2, msg.param3, msg.param4,
                                                   msg.x, msg.y, msg.z])
        elif kind == "SET_MODE":
            self._set_mode_message(link, msg)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED":
            if msg.target_system == self.sysid:
                self.vehicle.on_setpoint(msg, self.now)
        elif kind == "REQUEST_DATA_STREAM":
            self._request_data_stream(link, msg)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                now_ns = int(round((self.now - self.boot_t) * 1e9))
                self.send(link, mav.MAVLink_timesync_message(now_ns, msg.ts1))
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._ftp_nak(link, msg)
        elif kind == "MISSION_REQUEST_LIST":
            self.send(link, mav.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                                              getattr(msg, "mission_type", 0)))

    def _ftp_nak(self, link, msg) -> None:
        """No MAVLink FTP here: NAK every request (FileNotFound) so ground stations
        fall back to the parameter protocol at once."""
        req = bytes(msg.payload)
        seq = int.from_bytes(req[0:2], "little")
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = req[2]           # session
        reply[3] = FTP_NAK
        reply[4] = 1                # size: one error byte
        reply[5] = req[3]           # req_opcode
        reply[12] = FTP_ERR_FILE_NOT_FOUND
        self.send(link, mav.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                   list(reply)))

    # -- commands ------------------------------------------------------------------
    def _ack(self, link, msg, command: int, result: int) -> None:
        self.send(link, mav.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                                        msg.get_srcComponent()))

    def _text(self, link, text: str | None) -> None:
        if text:
            self.send(link, mav.MAVLink_statustext_message(mav.MAV_SEVERITY_WARNING, text[:50].encode("ascii", "replace")))

    def _command(self, link, msg, command: int, p: list) -> None:
        try:
            result, text = self._run_command(link, command, p)
        except (ValueError, OverflowError):   # NaN or absurd where an integer is needed
            result, text = mav.MAV_RESULT_DENIED, f"Command {command}: invalid parameter"
        self._ack(link, msg, command, result)
        self._text(link, text)

    def _run_command(self, link, command: int, p: list) -> tuple[int, str | None]:
        v, now = self.vehicle, self.now
        result, text = mav.MAV_RESULT_UNSUPPORTED, None
        if command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                result, text = v.arm(True, now)
            elif p[0] == 0.0:
                result, text = v.arm(False, now)
        elif command == mav.MAV_CMD_DO_SET_MODE:
            result, text = self._set_mode(int(p[0]), p[1], p[2])
        elif command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_message_interval(link, p[0], p[1])
        elif command == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            result = self._get_message_interval(link, p[0])
        elif command == mav.MAV_CMD_REQUEST_MESSAGE:
            result = self._request_message(link, p[0])
        elif command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send(link, self._autopilot_version())
            result = mav.MAV_RESULT_ACCEPTED
        elif command == mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if p[0] == 1.0:
                if v.armed:
                    result, text = mav.MAV_RESULT_FAILED, "Reboot refused: armed"
                else:
                    result = mav.MAV_RESULT_ACCEPTED
                    self._pending.append(("SIM_REBOOT", 1))
        return result, text

    def _set_mode(self, base_mode: int, custom, sub=0.0) -> tuple[int, str | None]:
        if not base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mav.MAV_RESULT_DENIED, "Mode change needs a custom mode"
        v = self.vehicle
        try:
            name = v.mode_from_custom(int(custom), int(sub))
        except (TypeError, ValueError, OverflowError):
            name = None
        if name is None:
            return v.refuse_result, f"Unknown mode {custom!r}"
        return v.set_mode(name, self.now)

    def _set_mode_message(self, link, msg) -> None:
        v = self.vehicle
        if isinstance(v, PX4Vehicle):
            main, sub = v.split_custom(msg.custom_mode)
            result, text = self._set_mode(msg.base_mode, main, sub)
            self._ack(link, msg, mav.MAV_CMD_DO_SET_MODE, result)
        else:
            result, text = self._set_mode(msg.base_mode, msg.custom_mode)
            # ArduPilot acks the SET_MODE message with its message id as "command".
            self._ack(link, msg, mav.MAVLINK_MSG_ID_SET_MODE, result)
        self._text(link, text)

    def _set_message_interval(self, link, msg_id, interval_us) -> int:
        name = NAME_OF_ID.get(int(msg_id)) if math.isfinite(msg_id) else None
        if name is None:
            return mav.MAV_RESULT_FAILED
        if interval_us == -1:
            link.set_interval(name, None, self.now)
        elif interval_us == 0:
            link.set_interval(name, 1.0 / DEFAULT_RATES[name], self.now)
        elif interval_us > 0 and math.isfinite(interval_us):
            link.set_interval(name, max(interval_us * 1e-6, self.plant.dt), self.now)
        else:
            return mav.MAV_RESULT_DENIED
        return mav.MAV_RESULT_ACCEPTED

    def _get_message_interval(self, link, msg_id) -> int:
        name = NAME_OF_ID.get(int(msg_id)) if math.isfinite(msg_id) else None
        if name is None:
            mid = int(msg_id) & 0xFFFF if math.isfinite(msg_id) else 0
            self.send(link, mav.MAVLink_message_interval_message(mid, 0))   # 0: not available
            return mav.MAV_RESULT_ACCEPTED
        iv = link.intervals.get(name)
        self.send(link, mav.MAVLink_message_interval_message(int(msg_id), int(round(iv * 1e6)) if iv else -1))
        return mav.MAV_RESULT_ACCEPTED

    def _request_message(self, link, msg_id) -> int:
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.send(link, self._autopilot_version())
            return mav.MAV_RESULT_ACCEPTED
        name = NAME_OF_ID.get(int(msg_id)) if math.isfinite(msg_id) else None
        if name is None:
            return mav.MAV_RESULT_FAILED
        self.send(link, self.telemetry.build(name, noisy=True))
        return mav.MAV_RESULT_ACCEPTED

    def _autopilot_version(self):
        return mav.MAVLink_autopilot_version_message(CAPABILITIES, 0x040500FF, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                     0, 0, self.sysid)

    def _request_data_stream(self, link, msg) -> None:
        sid = msg.req_stream_id
        if sid == mav.MAV_DATA_STREAM_ALL:
            names = [n for group in STREAM_GROUPS.values() for n in group]
        else:
            names = list(STREAM_GROUPS.get(sid, ()))
        rate = msg.req_message_rate
        for n in names:
            link.set_interval(n, max(1.0 / rate, self.plant.dt) if msg.start_stop and rate > 0 else None, self.now)

    # -- lifecycle ------------------------------------------------------------------
    def reboot(self) -> None:
        """SIM_REBOOT / MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: silence, then a fresh autopilot."""
        now = self.now
        self.vehicle.reset()
        self.boot_t = now + REBOOT_SILENCE
        self.faults.reboot_silence_until = now + REBOOT_SILENCE
        for link in self.links:
            link.restart(now + REBOOT_SILENCE)
        self.params.set_quiet("SIM_REBOOT", 0)

    def request_stop(self, *_):
        self._stop = True

    def step(self) -> None:
        """One physics step plus the telemetry due at its end."""
        if self._pending:
            self._apply_pending()
        if self.faults.link_closed_until is not None and self.now >= self.faults.link_closed_until:
            self._reopen_links()
        plant, p = self.plant, self.params
        target, events = self.vehicle.update(self.now, plant.pos)
        if target.source == "hold":
            target.accel = hold_command(plant.pos, plant.vel, target.hold_pos, p["SIM_HOLD_KP"], p["SIM_HOLD_KD"])
        self.target = target
        plant.step(target.accel)
        self.now = plant.t
        self.stats["steps"] += 1
        self.telemetry.begin(self.now, self.boot_t, target, self.stats["bad_packets"])
        for text in events:
            self.statustext_all(text)
        silent = self.faults.silent(self.now)
        # Paced: every step's messages leave at once (timing fidelity).  As fast as possible:
        # sends are batched to the I/O polls, a syscall per 10 ms simulated instead of per step.
        flush = self.cfg.speedup is not None or self.stats["steps"] % self._poll_every == 0
        for link in list(self.links):
            if not silent:
                self._telemetry(link, self.now)
            if flush:
                self._flush(link)
        if self.log_link is not None:
            self._telemetry(self.log_link, self.now)
        if self.csv is not None and self.stats["steps"] % self._log_every == 0:
            self.csv.row(self.now, plant.state, target.accel, plant.accel_actual, plant.disturbance.at(self.now),
                         self.vehicle.mode, self.vehicle.armed)

    def run(self) -> None:
        """Step until :meth:`request_stop` or ``duration``."""
        c = self.cfg
        dt = self.plant.dt
        self._log_every = max(1, int(round(c.rate_hz / c.log_rate_hz)))
        poll_every = self._poll_every = max(1, int(round(0.01 / dt)))   # afap: sockets every 10 ms simulated
        # Everything built so far lives for the whole run: move it out of the collector's generations so a
        # collection in the loop stays short (a full one over pymavlink's and numpy's objects stalls ~ms).
        gc.collect()
        gc.freeze()
        wall0, sim0 = time.monotonic(), self.now
        while not self._stop:
            if c.duration is not None and self.now >= c.duration - 1e-9:
                break
            if c.speedup is not None:
                deadline = wall0 + (self.now + dt - sim0) / c.speedup
                while True:
                    remaining = deadline - time.monotonic()
                    self._service_io(max(0.0, remaining))
                    if remaining <= 0 or self._stop:
                        break
                late = time.monotonic() - deadline
                if late > 0.25:   # far behind (machine busy): re-anchor, no burst
                    self.stats["overruns"] += 1
                    wall0, sim0 = time.monotonic(), self.now
                    late = 0.0
                self._behind = max(0.0, late) * c.speedup   # simulated seconds behind the clock
            elif self.stats["steps"] % poll_every == 0:
                self._service_io(0.0)
            self.step()

    def close(self, discard_logs: bool = False) -> None:
        """Close every socket; logs are renamed into place (or deleted if ``discard_logs``)."""
        for link in list(self.links):
            if link.kind == "tcp" and link.txbuf:
                try:
                    link.sock.send(link.txbuf)
                except OSError:
                    pass
            self._drop_link(link)
        if self.listen_sock is not None:
            self.listen_sock.close()
            self.listen_sock = None
        for log in ([self.log_link.file] if self.log_link is not None else []) + ([self.csv] if self.csv else []):
            if discard_logs:
                log.discard()
            else:
                log.close()
        self.sel.close()


def _advance(due: float, interval: float, now: float) -> float:
    """Next due time on the fixed grid; skip missed slots instead of bursting."""
    due += interval
    if due <= now:
        due = now + interval
    return due

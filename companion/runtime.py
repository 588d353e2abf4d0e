"""The companion runtime: link + estimator + controller + parameters.

:class:`Runtime` is the thin shell around the pure core
(:mod:`companion.estimator`, :mod:`companion.controller`,
:mod:`companion.paramfiles`): it attaches to the autopilot through
:class:`companion.mavlink.link.CompanionLink`, turns telemetry into
estimator samples, runs the controller at a fixed rate and sends what it
says, serves the PND_* parameters, optionally routes a ground station link,
and writes a ``.tlog`` of everything received and sent.

Timing: the control step runs when the primary telemetry message arrives
(ATTITUDE with the attitude source, LOCAL_POSITION_NED with the payload
source), so the setpoint follows the sample it was computed from without
waiting for a timer; if that message is more than half a period late, a
timer runs the step on the prediction alone.  Steps are never closer than
0.3 periods.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import os
import select
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

from .controller import Command, Controller, ControllerSettings, VehicleStatus
from .conventions import attitude_to_phi, phi_rates_from_attitude
from .estimator import EstimatorConfig, SwingEstimator
from .gains import GainSetError, load_gainset, resolve_gainset_path, validate_gains
from .model import ModelError, PendulumModel, load_model
from .paramfiles import GAIN_NAMES, PND_PARAMS, gains_to_params, params_to_gains
from .paths import MODEL_DIR
from .mavlink.link import (Attitude, CompanionLink, GlobalPosition, Heartbeat, Incoming, LinkError, LocalPosition,
                           TlogWriter, mavlink2)
from .mavlink.params import ParamProtocol, ParamSpec, ParamTable

__all__ = ["RuntimeConfig", "Runtime", "RuntimeError_", "build_param_table", "SLUNG_MODEL_FILE"]

SLUNG_MODEL_FILE = MODEL_DIR / "slung_1kg_3m.yaml"
EARTH_RADIUS = 6378137.0  # [m] WGS-84 equatorial, as ArduPilot's location code uses
HEARTBEAT_TIMEOUT = 3.0  # [s] autopilot heartbeat silence that counts as a lost link
MSG_ID = {"ATTITUDE": mavlink2.MAVLINK_MSG_ID_ATTITUDE,
          "LOCAL_POSITION_NED": mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
          "GLOBAL_POSITION_INT": mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT}
DATA_STREAM = {"ATTITUDE": mavlink2.MAV_DATA_STREAM_EXTRA1,
               "LOCAL_POSITION_NED": mavlink2.MAV_DATA_STREAM_POSITION,
               "GLOBAL_POSITION_INT": mavlink2.MAV_DATA_STREAM_POSITION}
PAYLOAD_RATE_HZ = 10.0


class RuntimeError_(Exception):
    """Configuration or start-up failure with a message for the user (exit code in ``code``)."""

    def __init__(self, message: str, code: int = 2):
        super().__init__(message)
        self.code = code


@dataclasses.dataclass
class RuntimeConfig:
    """Everything ``pendulum-companion run`` takes (see its ``--help``)."""

    connect: str
    baud: int = 921600
    gains: str | None = None
    model: str | None = None
    rate: float | None = None
    source: str | None = None
    target_system: int | None = None
    source_system: int | None = None
    params_file: str | None = None
    tlog: str | None = None
    duration: float | None = None
    status: bool = False
    gcs: list = dataclasses.field(default_factory=list)
    heartbeat_timeout: float = 10.0
    rate_check_time: float = 2.0


# -- parameters -------------------------------------------------------------------------

def build_param_table(model: PendulumModel, persist_path=None, on_set=None) -> ParamTable:
    """The PND_* table with the companion's refusal rules.

    * A gain that would leave the loop unstable on ``model`` is refused
      while PND_ENABLE is 1 (with the poles in the reason).
    * PND_ENABLE = 1 is refused unless the gains in force stabilise ``model``.
    * While PND_ENABLE is 0 gains are only range checked, so a whole new
      gain set can be loaded one parameter at a time, then enabled.
    """
    holder: dict = {}

    def gains_with(name=None, value=None):
        t = holder["table"]
        p = {n: t[n] for n in GAIN_NAMES}
        if name is not None:
            p[name] = value
        return params_to_gains(p)

    def stability_error(K, what):
        try:
            validate_gains(K, model)
        except GainSetError as exc:
            text = str(exc)
            poles = text.split("unstable closed-loop poles", 1)[-1].split("(all", 1)[0].strip(" :")
            return f"{what} refused: unstable ({poles})"[:50]
        return None

    def gain_validator(name):
        def check(v):
            # While the persisted file loads, values are only range-checked; the whole set is checked after.
            if "table" not in holder or holder["table"]["PND_ENABLE"] < 0.5:
                return None
            return stability_error(gains_with(name, v), f"{name} {v:g}")
        return check

    def enable_validator(v):
        if v >= 0.5 and "table" in holder:
            return stability_error(gains_with(), "PND_ENABLE 1")
        return None

    specs = []
    for p in PND_PARAMS:
        if p.name in GAIN_NAMES:
            validator = gain_validator(p.name)
        elif p.name == "PND_ENABLE":
            def validator(v, _ev=enable_validator):  # noqa: E306
                if v not in (0.0, 1.0):
                    return f"PND_ENABLE must be 0 or 1, got {v:g}"
                return _ev(v)
        else:
            validator = None
        specs.append(ParamSpec(p.name, p.default, minimum=p.minimum, maximum=p.maximum, units=p.units,
                               description=p.description, validator=validator, on_set=on_set))
    table = ParamTable(specs, persist_path=persist_path)
    holder["table"] = table
    return table


def default_params_file() -> Path:
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return Path(base) / "pendulum-companion" / "params.json"


# -- helpers -------------------------------------------------------------------------------

def ned_offset(lat0, lon0, alt0, lat1, lon1, alt1) -> np.ndarray:
    """NED vector [m] from point 0 to point 1 (degrees, metres up); flat earth, fine over metres."""
    dn = math.radians(lat1 - lat0) * EARTH_RADIUS
    de = math.radians(lon1 - lon0) * EARTH_RADIUS * math.cos(math.radians(lat0))
    return np.array([dn, de, -(alt1 - alt0)])


class _ClockMap:
    """Autopilot boot time from the companion's monotonic clock: ``t_boot = t_local - offset``.

    The offset is the smallest ``t_local - t_boot`` seen (least delayed
    sample), leaking 1 ms/s upward so clock drift is followed.
    """

    def __init__(self):
        self.offset: float | None = None
        self._t = 0.0

    def observe(self, t_local: float, t_boot: float) -> None:
        off = t_local - t_boot
        if self.offset is None or abs(off - self.offset) > 1.0:
            self.offset = off  # first sample, or the autopilot rebooted
        else:
            self.offset = min(self.offset + 1e-3 * max(0.0, t_local - self._t), off)
        self._t = t_local

    def boot_time(self, t_local: float) -> float | None:
        return None if self.offset is None else t_local - self.offset


# -- the runtime ---------------------------------------------------------------------------

class Runtime:
    """One companion process: see the module docstring.

    Parameters
    ----------
    config : RuntimeConfig
    out : file
        Where warnings and status go (stderr).

    Raises
    ------
    RuntimeError_
        Bad gains/model/parameter files (code 2) or no autopilot (code 3),
        from :meth:`start`.
    """

    def __init__(self, config: RuntimeConfig, out=None):
        self.cfg = config
        self.out = out or sys.stderr
        self.link: CompanionLink | None = None
        self.gcs_links: list = []
        self.tlog: TlogWriter | None = None
        self.stats = {"steps": 0, "setpoints": 0, "timer_steps": 0, "engagements": 0, "disengagements": 0}
        self.events: list[tuple[float, str]] = []
        self._stop = False

    # -- set-up ---------------------------------------------------------------------------
    def say(self, text: str) -> None:
        print(f"pendulum-companion: {text}", file=self.out, flush=True)

    def _load_model_and_gains(self):
        cfg = self.cfg
        gainset = None
        if cfg.gains:
            try:
                path = resolve_gainset_path(cfg.gains)
                gainset = load_gainset(path, model=load_model(cfg.model) if cfg.model else None)
            except (GainSetError, ModelError) as exc:
                raise RuntimeError_(f"--gains: {exc}") from None
        try:
            if cfg.model:
                model = load_model(cfg.model)
            elif gainset is not None:
                model = gainset.model()
            else:
                model = load_model(SLUNG_MODEL_FILE if cfg.source == "payload" else None)
        except ModelError as exc:
            raise RuntimeError_(f"model: {exc}") from None
        return model, gainset

    def _setup_params(self, model, gainset):
        cfg = self.cfg
        path = Path(cfg.params_file) if cfg.params_file else default_params_file()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self.params = build_param_table(model, persist_path=path, on_set=self._on_param_set)
        except (OSError, ValueError) as exc:
            raise RuntimeError_(f"parameter file {path}: {exc}") from None
        for w in self.params.load_warnings:
            self.say(f"warning: {w}")
        start = {}
        if gainset is not None:
            start.update(gains_to_params(gainset.K))
        if cfg.rate is not None:
            start["PND_RATE_HZ"] = cfg.rate
        if cfg.source is not None:
            start["PND_SOURCE"] = 1.0 if cfg.source == "payload" else 0.0
        if start:
            # New gains may not stabilise with the old ones in between: disable, load, restore.
            enable = self.params["PND_ENABLE"]
            self.params.set_quiet("PND_ENABLE", 0.0)
            for name, value in start.items():
                err = self.params.set(name, value, notify=False)
                if err:
                    raise RuntimeError_(f"start-up parameter refused: {err}")
            err = self.params.set("PND_ENABLE", enable, notify=False)
            if err:
                self.say(f"warning: PND_ENABLE left 0: {err}")
        if self.params["PND_ENABLE"] >= 0.5:
            try:
                validate_gains(params_to_gains(dict(self.params.items())), model)
            except GainSetError as exc:  # a persisted file from another model
                self.params.set("PND_ENABLE", 0.0, notify=False)
                self.say(f"warning: PND_ENABLE set to 0: persisted gains do not stabilise this model: {exc}")

    def _settings(self) -> ControllerSettings:
        p = self.params
        return ControllerSettings(K=params_to_gains(dict(p.items())), enabled=p["PND_ENABLE"] >= 0.5,
                                  acc_max=p["PND_ACC_MAX"], timeout=p["PND_TIMEOUT"], ang_max=p["PND_ANG_MAX"])

    def _on_param_set(self, name: str, value: float) -> None:
        if self.controller is not None:
            self.controller.update_settings(self._settings())
        if name == "PND_RATE_HZ":
            self.period = 1.0 / value
            self._streams_dirty = True  # ask the autopilot for the new rate from the loop, not from here
        self.say(f"parameter {name} = {value:g}")

    def start(self) -> None:
        """Load files, open the link, wait for the autopilot, request telemetry, check settings."""
        cfg = self.cfg
        model, gainset = self._load_model_and_gains()
        self.model = model
        self.controller = None  # built once the autopilot (ArduPilot or PX4) is known
        self._setup_params(model, gainset)
        self.payload_mode = self.params["PND_SOURCE"] >= 0.5
        self.period = 1.0 / self.params["PND_RATE_HZ"]
        est_cfg = EstimatorConfig(q_swing=0.1, sigma_phi=1.5e-3) if self.payload_mode else EstimatorConfig()
        self.estimator = SwingEstimator(model, est_cfg)
        self.estimator.warm_up(max(0.1, 3.0 / self.params["PND_RATE_HZ"]))
        if cfg.tlog:
            try:
                self.tlog = TlogWriter(cfg.tlog)
            except OSError as exc:
                raise RuntimeError_(f"--tlog {cfg.tlog}: {exc.strerror or exc}") from None
        payload_id = int(self.params["PND_PAYLOAD_ID"]) if self.payload_mode else None
        try:
            self.link = CompanionLink(cfg.connect, baud=cfg.baud, source_system=cfg.source_system,
                                      target_system=cfg.target_system, payload_system=payload_id, tlog=self.tlog)
            for g in cfg.gcs:
                self.gcs_links.append(self._open_gcs(g))
            hb = self.link.wait_heartbeat(cfg.heartbeat_timeout)
        except LinkError as exc:
            raise RuntimeError_(str(exc), code=3) from None
        self.px4 = hb.is_px4
        self.guided_mode = "OFFBOARD" if self.px4 else "GUIDED"
        self.controller = Controller(self._settings(), prime_offboard=self.px4)
        self.protocol = ParamProtocol(self.params, system_id=self.link.source_system,
                                      component_id=self.link.mav.mav.srcComponent)
        self.link.on_raw = self._route_to_gcs
        self.say(f"autopilot system {hb.system} component {hb.component} "
                 f"({'PX4' if self.px4 else 'ArduPilot'}, mode {hb.mode}, {'armed' if hb.armed else 'disarmed'}); "
                 f"we are {self.link.source_system}/{self.protocol.component_id}; "
                 f"source {'payload' if self.payload_mode else 'attitude'}, model {model.name}, "
                 f"rate {1 / self.period:g} Hz")
        self._last_hb = hb
        self._init_state()
        self._request_streams()
        self._check_autopilot_settings()

    def _open_gcs(self, conn: str):
        from pymavlink import mavutil

        try:
            g = mavutil.mavlink_connection(conn, source_system=self.link.source_system,
                                           source_component=mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER,
                                           dialect="ardupilotmega")
        except Exception as exc:
            raise LinkError(f"cannot open ground-station link '{conn}': {exc}") from None
        g.mav.robust_parsing = True
        return g

    def _init_state(self):
        self._clock = _ClockMap()
        self._arrival = {"angle": -math.inf, "position": -math.inf}
        self._vehicle_global: GlobalPosition | None = None
        self._last_step = -math.inf
        self._last_trigger = -math.inf
        self._trigger_arrival = -math.inf
        #: Seconds from the parse of the triggering telemetry message to the setpoint's send (last 20000).
        self.latencies: deque = deque(maxlen=20000)
        self._next_heartbeat = 0.0
        self._next_status = 0.0
        self._resets_seen = 0
        self._reboot_until = -math.inf
        self._last_boot: float | None = None
        self.last_cmd: Command | None = None

    def _request_streams(self):
        rate = 1.0 / self.period
        wanted = {"ATTITUDE": rate, "LOCAL_POSITION_NED": rate}
        if self.payload_mode:
            wanted["GLOBAL_POSITION_INT"] = rate
        self.requested = dict(wanted)
        for name, hz in wanted.items():
            if not self.link.request_message_interval(MSG_ID[name], hz):
                self.say(f"SET_MESSAGE_INTERVAL for {name} not accepted; falling back to REQUEST_DATA_STREAM")
                self.link.request_data_stream(DATA_STREAM[name], hz)
        if self.payload_mode:
            ok = self.link.request_message_interval(MSG_ID["GLOBAL_POSITION_INT"], PAYLOAD_RATE_HZ,
                                                    target_system=self.link.payload_system, target_component=0)
            if not ok:
                self.say(f"payload system {self.link.payload_system} did not acknowledge a stream request "
                         f"(it may stream GLOBAL_POSITION_INT on its own)")
        self._rate_check_at = time.monotonic() + self.cfg.rate_check_time
        self._next_stream_check = time.monotonic() + self.cfg.rate_check_time + 1.0

    def _rerequest_if_starved(self, now: float) -> None:
        """An autopilot that rebooted, or a link that was reopened, streams at its defaults: ask again."""
        hb = self._last_hb
        if hb is None or now - hb.t_local > HEARTBEAT_TIMEOUT:
            return
        for name, hz in self.requested.items():
            if self.link.measured_rate(name, 1.0, now) < 0.5 * hz:
                self.event(now, f"{name} below half the requested rate: requesting streams again")
                self._request_streams()
                return

    def _check_rates(self):
        window = self.cfg.rate_check_time
        for name, hz in self.requested.items():
            got = self.link.measured_rate(name, window)
            if got < 0.8 * hz:
                self.say(f"warning: {name} arrives at {got:.1f} Hz, asked for {hz:g} Hz "
                         f"(check the autopilot's stream rates / link bandwidth)")
            else:
                self.say(f"{name} at {got:.1f} Hz (asked {hz:g})")
        if self.payload_mode:
            got = self.link.measured_rate("PAYLOAD_POSITION", window)
            level = "warning: " if got < 0.8 * PAYLOAD_RATE_HZ else ""
            self.say(f"{level}payload GLOBAL_POSITION_INT at {got:.1f} Hz (needs {PAYLOAD_RATE_HZ:g})")

    def _check_autopilot_settings(self):
        """Read the autopilot parameters that decide whether it fights the damper; warn in plain words."""
        read = self.link.read_param
        acc_max = self.params["PND_ACC_MAX"]
        if self.px4:
            loss = read("COM_OF_LOSS_T")
            if loss is None:
                self.say("warning: could not read COM_OF_LOSS_T from PX4")
            elif loss > 1.0:
                self.say(f"warning: COM_OF_LOSS_T = {loss:g} s: if the companion stops, PX4 keeps the last "
                         f"acceleration that long before its failsafe; 0.5-1 s is safer")
            self.say("PX4: the companion streams zero setpoints while not in OFFBOARD so OFFBOARD can be entered")
            return
        opts = read("GUID_OPTIONS")
        if opts is None:
            self.say("warning: could not read GUID_OPTIONS; check bits 4 and 5 by hand")
        else:
            missing = [b for b in (4, 5) if not int(opts) & (1 << b)]
            if missing:
                self.say(f"warning: GUID_OPTIONS = {int(opts)}: bit(s) {', '.join(map(str, missing))} clear, so "
                         f"GUIDED holds position/velocity under our acceleration setpoints and fights the damper; "
                         f"set GUID_OPTIONS to {int(opts) | 48} (adds bits 4 and 5)")
        gto = read("GUID_TIMEOUT")
        if gto is not None and gto > 1.0:
            self.say(f"note: GUID_TIMEOUT = {gto:g} s: if the companion dies mid-command ArduPilot keeps the last "
                     f"acceleration that long before braking (the companion sends zero when it disengages)")
        ang = read("ANGLE_MAX")
        if ang is not None and ang > 0:
            a_lim = 9.80665 * math.tan(math.radians(ang / 100.0))
            if a_lim < acc_max:
                self.say(f"warning: ANGLE_MAX = {ang / 100:g} deg limits acceleration to {a_lim:.2f} m/s^2, "
                         f"below PND_ACC_MAX = {acc_max:g}: the autopilot will clip commands")

    # -- the loop -------------------------------------------------------------------------
    def stop(self) -> None:
        self._stop = True

    def run(self) -> int:
        """Run until ``duration`` or :meth:`stop`; returns the exit code."""
        t_end = math.inf if self.cfg.duration is None else time.monotonic() + self.cfg.duration
        # Everything imported and built so far lives for the whole run: keep it out of the collector's
        # generations so a collection in the loop stays short.
        gc.collect()
        gc.freeze()
        try:
            while not self._stop:
                now = time.monotonic()
                if now >= t_end:
                    break
                self.tick(now)
                wake = min(self._last_step + 1.5 * self.period, t_end, self._next_heartbeat, self._stale_deadline())
                self._wait(wake - time.monotonic())
        finally:
            self.shutdown()
        return 0

    def _wait(self, timeout: float) -> None:
        timeout = max(0.0, min(timeout, self.period))
        fds = [f for f in [getattr(self.link.mav, "fd", None)] + [getattr(g, "fd", None) for g in self.gcs_links]
               if isinstance(f, int) and f >= 0]
        if not fds:
            time.sleep(timeout)
            return
        try:
            select.select(fds, [], [], timeout)
        except (OSError, ValueError):
            time.sleep(min(timeout, 0.01))

    def tick(self, now: float) -> None:
        """Read everything pending, then run a control step if one is due."""
        self.link.service(now)
        trigger = False
        for s in self.link.poll():
            trigger |= self._handle(s)
        for g in self.gcs_links:
            self._poll_gcs(g)
        if self.estimator.counts["reset"] != self._resets_seen:
            self._resets_seen = self.estimator.counts["reset"]
            self._reboot_until = now + 0.2
            self.event(now, "telemetry clock jumped back: autopilot rebooted, estimator reset")
        now = time.monotonic()
        if trigger:
            self._last_trigger = now
        # Telemetry paces the loop; the timer only fills in when the primary message is late.
        paced = now - self._last_trigger < 2.0 * self.period
        due = now >= self._last_step + (1.5 if paced else 1.0) * self.period or now >= self._stale_deadline()
        if (trigger and now >= self._last_step + 0.3 * self.period) or due:
            if due and not trigger:
                self.stats["timer_steps"] += 1
            cmd = self.step(now)
            if trigger and cmd.send:
                self.latencies.append(time.monotonic() - self._trigger_arrival)
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self.link.send_heartbeat()
            for g in self.gcs_links:
                self._gcs_send(g, mavlink2.MAVLink_heartbeat_message(
                    mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                    mavlink2.MAV_STATE_ACTIVE, 3))
            if self.tlog is not None:
                self.tlog.flush()
        if now >= self._rate_check_at:
            self._rate_check_at = math.inf
            self._check_rates()
        if getattr(self, "_streams_dirty", False) and hasattr(self, "requested"):
            self._streams_dirty = False
            self._request_streams()
        if now >= self._next_stream_check:
            self._next_stream_check = now + 1.0
            self._rerequest_if_starved(now)
        if (self.cfg.status or self.out.isatty()) and now >= self._next_status:
            self._next_status = now + 0.2
            self._print_status()

    def _handle(self, s) -> bool:
        """Feed one sample; True when it is the primary (step-triggering) telemetry."""
        est = self.estimator
        if isinstance(s, Attitude):
            self._clock.observe(s.t_local, s.t_boot)
            if not self.payload_mode:
                phi_x, phi_y = attitude_to_phi(s.roll, s.pitch, s.yaw)
                rx, ry = phi_rates_from_attitude(s.roll, s.pitch, s.yaw, s.rollspeed, s.pitchspeed, s.yawspeed)
                if est.update_attitude(s.t_boot, float(phi_x), float(phi_y), float(rx), float(ry)):
                    self._arrival["angle"] = s.t_local
                self._trigger_arrival = s.t_local
                return True
            return False
        if isinstance(s, LocalPosition):
            self._clock.observe(s.t_local, s.t_boot)
            if est.update_position(s.t_boot, s.x, s.y, s.vx, s.vy):
                self._arrival["position"] = s.t_local
            if self.payload_mode:
                self._trigger_arrival = s.t_local
                return True
            return False
        if isinstance(s, GlobalPosition):
            if s.system == self.link.target_system:
                self._vehicle_global = s
            elif self.payload_mode and s.system == self.link.payload_system and self._vehicle_global is not None:
                v = self._vehicle_global
                dt = s.t_local - v.t_local
                lat = v.lat + math.degrees(v.vx * dt / EARTH_RADIUS)
                lon = v.lon + math.degrees(v.vy * dt / (EARTH_RADIUS * math.cos(math.radians(v.lat))))
                alt = v.alt - v.vz * dt
                rel = ned_offset(lat, lon, alt, s.lat, s.lon, s.alt)
                t = self._clock.boot_time(s.t_local)
                if t is not None and est.update_payload(round(t, 3), rel, line_length=self.params["PND_LINE_LEN"]):
                    self._arrival["angle"] = s.t_local
            return False
        if isinstance(s, Heartbeat):
            if s.system == self.link.target_system:
                if self._last_hb is not None and (s.mode != self._last_hb.mode or s.armed != self._last_hb.armed):
                    self.event(s.t_local, f"autopilot {s.mode} {'armed' if s.armed else 'disarmed'}")
                self._last_hb = s
            return False
        if isinstance(s, Incoming):
            self._handle_incoming(s.msg, self.link)
        return False

    def _handle_incoming(self, msg, origin) -> None:
        kind = msg.get_type()
        if kind in ParamProtocol.HANDLED:
            reply = self.protocol.handle(msg)
            if reply is None:
                return
            for m in reply.to_all:  # the echo first, then the STATUSTEXT that explains a refusal
                self.link.send(m)
                for g in self.gcs_links:
                    self._gcs_send(g, m)
            for m in reply.to_sender:
                self._send_on(origin, m)
            if reply.error:
                self.say(f"parameter refused: {reply.error}")
        elif kind == "STATUSTEXT" and origin is self.link:
            text = msg.text.decode("ascii", "replace") if isinstance(msg.text, bytes) else msg.text
            self.event(time.monotonic(), f"autopilot says: {text.rstrip(chr(0))}")

    def _send_on(self, origin, m) -> None:
        if origin is self.link:
            self.link.send(m)
        else:
            self._gcs_send(origin, m)

    def _gcs_send(self, g, m) -> None:
        try:
            g.mav.send(m)
        except OSError:
            pass
        if self.tlog is not None:
            self.tlog.write(m.get_msgbuf())

    def _route_to_gcs(self, msg) -> None:
        buf = msg.get_msgbuf()
        for g in self.gcs_links:
            try:
                g.write(buf)
            except OSError:
                pass

    def _poll_gcs(self, g) -> None:
        for _ in range(200):
            try:
                msg = g.recv_msg()
            except OSError:
                return
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                continue
            if self.tlog is not None:
                self.tlog.write(msg.get_msgbuf())
            tc = getattr(msg, "target_component", None)
            ours = msg.get_type() in ParamProtocol.HANDLED and self.protocol.targets_us(msg)
            if ours:
                self._handle_incoming(msg, g)
            if not (ours and tc == self.protocol.component_id):
                self.link.write_raw(msg.get_msgbuf())  # the rest is the autopilot's business

    def _stale_deadline(self) -> float:
        """While engaged, the moment the telemetry becomes too old to command on (a step is forced then)."""
        if not self.controller.engaged:
            return math.inf
        oldest = min(self._arrival["angle"], self._arrival["position"])
        return oldest + self.params["PND_TIMEOUT"] - self.period

    def _status(self, now: float) -> VehicleStatus:
        hb = self._last_hb
        hb_age = now - hb.t_local if hb is not None else math.inf
        link_ok, note = True, ""
        if self.link.lost_reason is not None:
            link_ok, note = False, self.link.lost_reason
        elif hb_age > HEARTBEAT_TIMEOUT:
            link_ok, note = False, f"no heartbeat for {hb_age:.1f}s"
        elif now < self._reboot_until:
            link_ok, note = False, "autopilot rebooted"
        # The age the telemetry will have at the next step: so no command goes out on telemetry older than
        # PND_TIMEOUT (the zero setpoint goes at most one period early rather than one period late).
        age = now - min(self._arrival["angle"], self._arrival["position"]) + self.period
        return VehicleStatus(armed=bool(hb and hb.armed), mode=hb.mode if hb else "unknown",
                             mode_ok=bool(hb and hb.mode == self.guided_mode), telemetry_age=age,
                             link_ok=link_ok, link_note=note or "autopilot link lost")

    def step(self, now: float) -> Command:
        """One control period: status, controller, send."""
        self._last_step = now
        self.stats["steps"] += 1
        status = self._status(now)
        cmd = self.controller.step(status, self.estimator, self._clock.boot_time(now))
        if cmd.message:  # first, so a log reads "why" before the setpoint that follows from it
            engaged = cmd.message == "PND: engaged"
            self.stats["engagements" if engaged else "disengagements"] += 1
            sev = mavlink2.MAV_SEVERITY_NOTICE if engaged else mavlink2.MAV_SEVERITY_WARNING
            self.link.send_statustext(cmd.message, sev)
            for g in self.gcs_links:
                self._gcs_send(g, mavlink2.MAVLink_statustext_message(sev, cmd.message.encode("ascii", "replace")))
            self.event(now, cmd.message)
        if cmd.send:
            self.link.send_accel_setpoint(float(cmd.accel[0]), float(cmd.accel[1]))
            self.stats["setpoints"] += 1
        self.last_cmd = cmd
        return cmd

    def event(self, now: float, text: str) -> None:
        self.events.append((now, text))
        self.say(text)

    def _print_status(self) -> None:
        x = self.estimator.predict(self._clock.boot_time(time.monotonic())) if self.estimator.ready else None
        hb = self._last_hb
        u = self.last_cmd.accel if self.last_cmd is not None else np.zeros(2)
        engaged = self.controller.engaged
        if x is None:
            line = f"{hb.mode if hb else '?':>8} {'ENGAGED' if engaged else 'idle':7} waiting for telemetry"
        else:
            line = (f"{hb.mode if hb else '?':>8} {'armed' if hb and hb.armed else 'disarmed':8} "
                    f"{'ENGAGED' if engaged else 'idle   '} phi=({x[0, 1]:+.4f},{x[1, 1]:+.4f}) rad "
                    f"x=({x[0, 0]:+.3f},{x[1, 0]:+.3f}) m u=({u[0]:+.2f},{u[1]:+.2f}) m/s^2")
        end = "\r" if self.out.isatty() else "\n"
        print(line, end=end, file=self.out, flush=True)

    def shutdown(self) -> None:
        """Leave the vehicle with a zero setpoint if we were commanding, close files and links."""
        try:
            if self.link is not None and getattr(self, "controller", None) is not None and self.controller.engaged:
                self.link.send_accel_setpoint(0.0, 0.0)
                self.link.send_statustext("PND: off: companion stopping", mavlink2.MAV_SEVERITY_WARNING)
                self.controller.engaged = False
                self.event(time.monotonic(), "PND: off: companion stopping")
        finally:
            if getattr(self, "estimator", None) is not None:
                self.say("estimator samples: " + " ".join(f"{k}={v}" for k, v in self.estimator.counts.items()))
            if self.link is not None:
                self.say("link: " + " ".join(f"{k}={v}" for k, v in self.link.counts.items())
                         + " " + " ".join(f"{k}={v}" for k, v in self.stats.items()))
            lat = getattr(self, "latencies", None)
            if lat:
                ms = np.sort(np.fromiter(lat, float)) * 1e3
                self.say(f"telemetry-to-setpoint inside the companion: p50 {ms[len(ms) // 2]:.3f} ms, "
                         f"p99 {ms[int(0.99 * (len(ms) - 1))]:.3f} ms, max {ms[-1]:.3f} ms over {len(ms)} steps")
            if self.tlog is not None:
                self.tlog.close()
            if self.link is not None:
                self.link.close()
            for g in self.gcs_links:
                try:
                    g.close()
                except Exception:
                    pass

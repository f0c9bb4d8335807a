"""What the vehicle did, as its autopilot tells it: a flight summary for every log and
link, whether or not mavkin's own estimate could be scored.

Facts come from the messages and records the autopilot sends for itself (HEARTBEAT or
DataFlash MODE/EV/ARM or ULog vehicle_status; GPS; GLOBAL_POSITION_INT; VFR_HUD;
SYS_STATUS / BATTERY_STATUS or BAT / CURR or battery_status; STATUSTEXT or MSG or
logged messages; AUTOPILOT_VERSION or VER or the ULog's info). Times are session
seconds (the pipeline's clock: vehicle time, continued across reboots).

Definitions (``tests/test_flight_summary.py`` computes each from the log itself):

- a mode's ``seconds`` and ``armed_s`` are the session time between the facts seen
  while it held (a gap of over ``GAP_S`` in those facts counts nothing);
- ``gps.fixes_3d``: the GPS reports with a 3D fix or better; ``distance_m``: the sum of
  the horizontal great-circle steps between consecutive such fixes as the pipeline took
  them (a repeat moves nothing; a fix no vehicle could make is left out), ``R_EARTH``,
  equirectangular per step;
- ``speed_max_mps``: the highest GPS ground speed of those fixes;
- ``altitude_m``: AMSL from those fixes; ``relative`` from GLOBAL_POSITION_INT's
  ``relative_alt`` where the autopilot sends it, else AMSL above the first 3D fix;
- warnings are texts of severity WARNING (4) or worse; a failsafe is such a text that
  says "failsafe" (any case) and not that one is off, cleared, disabled, resolved or
  ended, as ArduPilot's failsafe texts and a DataFlash ERR record of a failsafe
  subsystem do;
- satellites and HDOP are over the 3D fixes.
"""

from __future__ import annotations

import math
import re

from mavkin.events import (
    Battery,
    EkfStatus,
    Event,
    Firmware,
    FlightMode,
    GlobalPosition,
    GpsFix,
    Heartbeat,
    Speed,
    StatusText,
)

GAP_S = 10.0  # longer without a fact: the link or log has a hole, not a mode
R_EARTH = 6_371_000.0  # m, the mean radius: a step of a few metres needs no ellipsoid
WARNING = 4  # MAV_SEVERITY_WARNING
LISTED = 10  # warnings and failsafes listed; the rest counted
CUSTOM_MODE_ENABLED, ARMED = 1, 128  # MAV_MODE_FLAG bits of HEARTBEAT.base_mode
PX4 = 12  # MAV_AUTOPILOT_PX4
# EKF_STATUS_FLAGS (ArduPilot's; PX4's ESTIMATOR_STATUS_FLAGS mapped onto them by the
# ULog source): what a pilot needs of the estimate, named when it is missing
EKF_NEEDS = ((1, "attitude"), (2, "horizontal velocity"), (4, "vertical velocity"),
             (16, "horizontal position"), (32, "vertical position"))  # fmt: skip
EKF_UNINITIALISED, EKF_GPS_GLITCH = 1024, 32768


def ekf_words(flags: int) -> str:
    """The autopilot EKF's status flags in words: "good", "no horizontal position",
    "uninitialised", with "; GPS glitch" when it says so."""
    if flags & EKF_UNINITIALISED:
        return "uninitialised"
    missing = [name for bit, name in EKF_NEEDS if not flags & bit]
    text = "good" if not missing else "no " + ", no ".join(missing)
    return text + ("; GPS glitch" if flags & EKF_GPS_GLITCH else "")


FIX_NAMES = {0: "no GPS", 1: "no fix", 2: "2D", 3: "3D", 4: "DGPS", 5: "RTK float",
             6: "RTK fixed", 7: "static", 8: "PPP"}  # fmt: skip


FAILSAFE = re.compile(r"failsafe", re.IGNORECASE)
ENDED = re.compile(r"\b(off|clear(ed)?|disabled|resolved|ended)\b", re.IGNORECASE)
# ArduPilot's banner text: its firmware's name and version ("ArduSub V4.1.1 BETA5"), the
# build's hash after, in brackets
BANNER = re.compile(r"^(?:Ardu\w+|APM:\w+|Rover|Blimp|AntennaTracker)\s+V?\d")


def mode_name(vehicle_type: int, autopilot: int, base_mode: int, custom_mode: int) -> str:
    """The flight mode's name as pymavlink's ``mode_string_v10`` gives it for a
    HEARTBEAT (ArduPilot's per-vehicle maps; PX4's main and sub modes)."""
    from pymavlink import mavutil

    if autopilot == PX4:
        return mavutil.interpret_px4_mode(base_mode, custom_mode)
    names = mavutil.mode_mapping_bynumber(vehicle_type) or {}
    return names.get(custom_mode, f"Mode({custom_mode})")


def type_name(vehicle_type: int) -> str:
    """MAV_TYPE's name in words ("quadrotor", "fixed wing"), or "unknown"."""
    from pymavlink.dialects.v20 import common

    e = common.enums["MAV_TYPE"].get(vehicle_type)
    if e is None or vehicle_type == 0:
        return "unknown"
    return e.name.removeprefix("MAV_TYPE_").replace("_", " ").lower()


def _range(lo: float | None, hi: float | None, v: float) -> tuple[float, float]:
    return (v if lo is None else min(lo, v)), (v if hi is None else max(hi, v))


class FlightSummary:
    """Gathers the flight's facts as they come (:meth:`take`); :meth:`as_dict` says them.
    Memory is bounded: counters, ranges and at most ``LISTED`` texts a kind."""

    def __init__(self) -> None:
        self.vehicle_type = 0
        self.autopilot: int | None = None
        self.banner: str | None = None  # ArduPilot's boot text names its firmware
        self.firmware_said: str | None = None  # AUTOPILOT_VERSION's, VER's, the ULog's
        self.mode: str | int | None = None
        self.armed: bool | None = None
        self.arms = 0
        self.armed_s = 0.0
        # name (or a log's bare number) -> [seconds, times entered]
        self.modes: dict[str | int, list] = {}
        self._last_ts: float | None = None
        self.first_fix_alt: float | None = None
        self.amsl = (None, None)
        self.relative = (None, None)
        self.relative_source: str | None = None
        self.distance_m = 0.0
        self._last_fix: GpsFix | None = None
        self.fixes = 0
        self.fix_best: int | None = None
        self.sats = (None, None)
        self.hdop = (None, None)
        self.speed_max: float | None = None
        self.airspeed_max: float | None = None
        self.climb = (None, None)
        self.voltage = (None, None)
        self.current_max: float | None = None
        self.used_mah: float | None = None
        self.remaining_pct: float | None = None
        self.warnings: list[dict] = []
        self.n_warnings = 0
        self.failsafes: list[dict] = []
        self.n_failsafes = 0
        self.now: dict = {}  # the latest of each: the pilot's strip
        # per event type, what it tells (a dict lookup a fact: speeds come at 10 Hz)
        self._on = {
            GpsFix: self._fix, Heartbeat: self._heartbeat, FlightMode: self._mode,
            GlobalPosition: self._position, Speed: self._speed, Battery: self._battery,
            StatusText: self._text, Firmware: self._firmware, EkfStatus: self._ekf,
        }  # fmt: skip

    # ------------------------------------------------------------------ input

    def take(self, ev: Event, ts: float) -> None:
        """One fact at session time ``ts`` (s)."""
        self._advance(ts)
        on = self._on.get(type(ev))
        if on is not None:
            on(ev, ts)

    def _mode(self, ev: FlightMode, ts: float) -> None:
        # a log's bare number is named at the end, by the type the log says by then
        self._state(ev.mode if ev.name is None else ev.name, ev.armed)

    def _position(self, ev: GlobalPosition, ts: float) -> None:
        rel = ev.relative_alt
        lo, hi = self.relative
        self.relative = (
            rel if lo is None or rel < lo else lo,
            rel if hi is None or rel > hi else hi,
        )
        self.relative_source = "GLOBAL_POSITION_INT"
        self.now["altitude_relative_m"] = rel
        self.now["altitude_amsl_m"] = ev.alt

    def _speed(self, ev: Speed, ts: float) -> None:
        if self.airspeed_max is None or ev.airspeed > self.airspeed_max:
            self.airspeed_max = ev.airspeed
        self.climb = _range(*self.climb, ev.climb)
        now = self.now
        now["airspeed_mps"] = ev.airspeed
        now["climb_mps"] = ev.climb

    def _firmware(self, ev: Firmware, ts: float) -> None:
        self.firmware_said = ev.text

    def _ekf(self, ev: EkfStatus, ts: float) -> None:
        self.now["ekf"] = ekf_words(ev.flags)

    def _advance(self, ts: float) -> None:
        last = self._last_ts
        if last is not None and ts <= last:
            return  # facts of several streams interleave: time only moves on
        self._last_ts = ts
        if last is None or ts - last > GAP_S:
            return
        dt = ts - last
        if self.mode is not None:
            self.modes[self.mode][0] += dt
        if self.armed:
            self.armed_s += dt

    def _state(self, mode: str | int | None, armed: bool | None) -> None:
        if mode is not None and mode != self.mode:
            self.mode = mode
            self.modes.setdefault(mode, [0.0, 0])[1] += 1
        if armed is not None and armed != self.armed:
            self.arms += bool(armed)
            self.armed = armed
            self.now["armed"] = armed

    def _heartbeat(self, ev: Heartbeat, ts: float) -> None:
        self.vehicle_type, self.autopilot = ev.vehicle_type, ev.autopilot
        if not ev.base_mode & CUSTOM_MODE_ENABLED:  # a log's stand-in: says no mode
            return
        name = mode_name(ev.vehicle_type, ev.autopilot, ev.base_mode, ev.custom_mode)
        self._state(name, bool(ev.base_mode & ARMED))

    def _fix(self, ev: GpsFix, ts: float) -> None:
        self.fix_best = ev.fix_type if self.fix_best is None else max(self.fix_best, ev.fix_type)
        self.now.update(gps_fix=FIX_NAMES.get(ev.fix_type, str(ev.fix_type)),
                        satellites=ev.satellites)  # fmt: skip
        if ev.fix_type < 3:
            return
        if ev.satellites is not None:
            self.sats = _range(*self.sats, ev.satellites)
        if ev.hdop is not None:
            self.hdop = _range(*self.hdop, ev.hdop)
        self.fixes += 1

    def place(self, ev: GpsFix) -> None:
        """A 3D fix the pipeline took as where the vehicle was (not a repeat of the last,
        not one no vehicle could make): altitude, speed and distance come from these."""
        self.amsl = _range(*self.amsl, ev.alt)
        if self.first_fix_alt is None:
            self.first_fix_alt = ev.alt
        if self.relative_source != "GLOBAL_POSITION_INT":
            self.relative = _range(*self.relative, ev.alt - self.first_fix_alt)
            self.relative_source = "GPS above its first 3D fix"
        if ev.ground_speed is not None:
            self.speed_max = max(self.speed_max or 0.0, ev.ground_speed)
            self.now["ground_speed_mps"] = ev.ground_speed
        p = self._last_fix
        if p is not None:
            dn = ev.lat - p.lat
            de = (ev.lon - p.lon) * math.cos(0.5 * (ev.lat + p.lat))
            self.distance_m += R_EARTH * math.hypot(dn, de)
        self._last_fix = ev

    def _battery(self, ev: Battery, ts: float) -> None:
        if ev.voltage is not None:
            self.voltage = _range(*self.voltage, ev.voltage)
            self.now["battery_v"] = ev.voltage
        if ev.current is not None:
            self.current_max = max(self.current_max or 0.0, ev.current)
            self.now["battery_a"] = ev.current
        if ev.consumed_mah is not None:
            self.used_mah = ev.consumed_mah
        if ev.remaining_pct is not None:
            self.remaining_pct = ev.remaining_pct
            self.now["battery_pct"] = ev.remaining_pct

    def _text(self, ev: StatusText, ts: float) -> None:
        if self.banner is None:
            m = BANNER.match(ev.text)
            if m:  # ArduPilot's boot banner: "ArduCopter V4.5.7" and its build in brackets
                self.banner = ev.text.split(" (", 1)[0].strip()
        row = {"t_s": round(ts, 3), "severity": ev.severity, "text": ev.text}
        if ev.severity <= WARNING and FAILSAFE.search(ev.text) and not ENDED.search(ev.text):
            self.n_failsafes += 1
            if len(self.failsafes) < LISTED:
                self.failsafes.append(row)
        if ev.severity <= WARNING:
            self.n_warnings += 1
            if len(self.warnings) < LISTED:
                self.warnings.append(row)
            self.now["warning"] = ev.text

    def reset_link(self) -> None:
        """A reboot: the next fact starts a new interval (the clock jumped)."""
        self._last_ts = None
        self._last_fix = None

    # ----------------------------------------------------------------- output

    def as_dict(self, duration_s: float) -> dict:
        """The summary (docs/api.md, "flight summary")."""

        def r(v, n=2):
            return None if v is None else round(v, n) + 0.0  # never "-0.0"

        def rng(pair, n=2):
            lo, hi = pair
            if lo is None:
                return None
            if n == 0:  # counts
                return {"min": int(lo), "max": int(hi)}
            return {"min": r(lo, n), "max": r(hi, n)}

        battery = None
        if self.voltage[0] is not None or self.used_mah is not None:
            battery = {"voltage_v": rng(self.voltage), "current_max_a": r(self.current_max),
                       "used_mah": r(self.used_mah, 0), "remaining_pct": r(self.remaining_pct, 0)}  # fmt: skip
        gps = None
        if self.fix_best is not None:
            gps = {"fix_best": self.fix_best, "fix_best_name": FIX_NAMES.get(self.fix_best),
                   "fixes_3d": self.fixes, "satellites": rng(self.sats, 0), "hdop": rng(self.hdop)}  # fmt: skip
        autopilot = {3: "ArduPilot", PX4: "PX4"}.get(self.autopilot or -1)
        firmware = self.banner or self.firmware_said
        if firmware is not None and firmware[:1].isdigit():  # a bare version
            firmware = f"{autopilot or 'firmware'} {firmware}"
        return {
            "vehicle": {
                "type": self.vehicle_type,
                "type_name": type_name(self.vehicle_type),
                "autopilot": autopilot,
                "firmware": firmware,
            },
            "duration_s": r(duration_s, 1),
            "armed_s": r(self.armed_s, 1) if self.armed is not None else None,
            "arms": self.arms,
            "modes": [
                {"mode": m, "seconds": round(s, 1), "entered": n}
                for m, (s, n) in self._named_modes().items()
            ],  # fmt: skip
            "altitude_m": None
            if self.amsl[0] is None and self.relative[0] is None
            else {
                "amsl": rng(self.amsl, 1),
                "relative": rng(self.relative, 1),
                "relative_from": self.relative_source,
            },  # fmt: skip
            "distance_m": r(self.distance_m, 0) if self.fixes else None,
            "speed_max_mps": r(self.speed_max, 1),
            "airspeed_max_mps": r(self.airspeed_max, 1),
            "climb_mps": rng(self.climb, 1),
            "battery": battery,
            "gps": gps,
            "warnings": {
                "count": self.n_warnings,
                "first": list(self.warnings),
                "more": self.n_warnings - len(self.warnings),
            },  # fmt: skip
            "failsafes": {
                "count": self.n_failsafes,
                "first": list(self.failsafes),
                "more": self.n_failsafes - len(self.failsafes),
            },  # fmt: skip
            "now": {**self.now, **({} if self.mode is None else {"mode": self._name(self.mode)})},
        }

    def _name(self, mode: str | int) -> str:
        if isinstance(mode, str):
            return mode
        return mode_name(self.vehicle_type, self.autopilot or 3, CUSTOM_MODE_ENABLED, mode)

    def _named_modes(self) -> dict[str, list]:
        out: dict[str, list] = {}
        for key, (s, n) in self.modes.items():
            row = out.setdefault(self._name(key), [0.0, 0])
            row[0] += s
            row[1] += n
        return out

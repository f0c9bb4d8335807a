"""A log's flight facts read independently of mavkin, with pymavlink (tlog, DataFlash) and
pyulog: what the flight summary must say, by the same definitions, computed here."""

from __future__ import annotations

import contextlib
import io
import math

from mavkin.sources.ulog import NAV_STATES
from mavkin.vehicle.flight import R_EARTH

ERR_FAILSAFES = {5, 6, 7, 8, 9, 17, 20, 23, 26, 27, 29, 31}  # ArduPilot's FAILSAFE_* ERR


class Facts:
    """What the test reads from the log: the same definitions, computed here."""

    def __init__(self) -> None:
        self.modes: list[str] = []
        self.arms = 0
        self.armed: bool | None = None
        self.fixes = 0
        self.distance = 0.0
        self.last: tuple[float, float] | None = None
        self.speed = self.amsl = self.sats = self.hdop = self.volt = self.rel = None
        self.current = None
        self.used = self.remaining = None
        self.warnings = 0
        self.firmware: str | None = None
        self.type = 0
        self.ekf_max = None  # velocity, horizontal, vertical, compass test ratios
        self.vibe_max = None
        self.clips: list[int] = []  # each report's count since boot
        self.innov: dict[str, list[float]] = {}  # each channel's sizes, report by report

    def innovations(self, vel, pos, mag_gauss, heading_deg=math.nan) -> None:
        """One report of the EKF's innovations: velocity and position north, east, down
        (m/s, m), the magnetometer's three axes (gauss), the heading (deg)."""
        sizes = {
            "velocity_horizontal_mps": math.hypot(vel[0], vel[1]),
            "velocity_vertical_mps": abs(vel[2]),
            "position_horizontal_m": math.hypot(pos[0], pos[1]),
            "position_vertical_m": abs(pos[2]),
            "magnetometer_gauss": math.sqrt(sum(m * m for m in mag_gauss)),
            "heading_deg": abs(heading_deg),
        }
        for k, v in sizes.items():
            if not math.isnan(v):
                self.innov.setdefault(k, []).append(v)

    def ekf(self, *ratios) -> None:
        """The largest of each ratio; a NaN is one the EKF does not compute (None)."""
        got = [r if math.isfinite(r) else None for r in ratios]
        old = self.ekf_max or (None,) * len(got)
        self.ekf_max = tuple(
            o if n is None else n if o is None else max(o, n) for o, n in zip(old, got, strict=True)
        )

    def vibration(self, level: float, clips: int) -> None:
        self.vibe_max = max(self.vibe_max or 0.0, level)
        self.clips.append(clips)

    def clipping(self) -> int:
        """What the log adds to the counts since boot, boot by boot."""
        total, first = 0, self.clips[0]
        for prev, now in zip(self.clips, self.clips[1:], strict=False):
            if now < prev:
                total, first = total + prev - first, now
        return total + self.clips[-1] - first

    def mode(self, name: str) -> None:
        if not self.modes or self.modes[-1] != name:
            self.modes.append(name)

    def arm(self, armed: bool) -> None:
        if armed and self.armed is not True:
            self.arms += 1
        self.armed = armed

    @staticmethod
    def grow(r, v):
        return (v, v) if r is None else (min(r[0], v), max(r[1], v))

    def fix(self, lat_deg, lon_deg, alt, speed, sats, hdop) -> None:
        self.fixes += 1
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        if self.last is not None:
            dn = lat - self.last[0]
            de = (lon - self.last[1]) * math.cos(0.5 * (lat + self.last[0]))
            self.distance += R_EARTH * math.hypot(dn, de)
        self.last = (lat, lon)
        self.amsl = self.grow(self.amsl, alt)
        if speed is not None:
            self.speed = max(self.speed or 0.0, speed)
        if sats is not None:
            self.sats = self.grow(self.sats, sats)
        if hdop is not None:
            self.hdop = self.grow(self.hdop, hdop)

    def battery(self, volts=None, amps=None, used=None, remaining=None) -> None:
        if volts is not None:
            self.volt = self.grow(self.volt, volts)
        if amps is not None:
            self.current = max(self.current or 0.0, amps)
        if used is not None:
            self.used = used
        if remaining is not None:
            self.remaining = remaining


def tlog_facts(path: str) -> Facts:
    from pymavlink import mavutil

    f = Facts()
    m = mavutil.mavlink_connection(path, dialect="ardupilotmega", robust_parsing=True)
    while (msg := m.recv_match()) is not None:
        if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.base_mode & 1:
            f.type = msg.type
            f.mode(mavutil.mode_string_v10(msg))
            f.arm(bool(msg.base_mode & 128))
        elif kind == "GPS_RAW_INT" and msg.fix_type >= 3:
            f.fix(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3,
                  None if msg.vel == 65535 else msg.vel * 0.01,
                  None if msg.satellites_visible == 255 else msg.satellites_visible,
                  None if msg.eph == 65535 else msg.eph * 0.01)  # fmt: skip
        elif kind == "GLOBAL_POSITION_INT" and (msg.lat or msg.lon):
            f.rel = f.grow(f.rel, msg.relative_alt * 1e-3)
        elif kind == "SYS_STATUS" and 0 < msg.voltage_battery < 65535:
            f.battery(msg.voltage_battery * 1e-3,
                      msg.current_battery * 0.01 if msg.current_battery >= 0 else None,
                      remaining=msg.battery_remaining if 0 <= msg.battery_remaining <= 100 else None)  # fmt: skip
        elif kind == "BATTERY_STATUS" and msg.id == 0:
            f.battery(None, msg.current_battery * 0.01 if msg.current_battery >= 0 else None,
                      msg.current_consumed if msg.current_consumed >= 0 else None,
                      msg.battery_remaining if 0 <= msg.battery_remaining <= 100 else None)  # fmt: skip
        elif kind == "EKF_STATUS_REPORT":
            f.ekf(msg.velocity_variance, msg.pos_horiz_variance, msg.pos_vert_variance,
                  msg.compass_variance)  # fmt: skip
        elif kind == "VIBRATION":
            f.vibration(max(msg.vibration_x, msg.vibration_y, msg.vibration_z),
                        msg.clipping_0 + msg.clipping_1 + msg.clipping_2)  # fmt: skip
        elif kind == "STATUSTEXT":
            f.warnings += msg.severity <= 4
            if f.firmware is None and msg.text.startswith(("Ardu", "APM:")):
                f.firmware = msg.text.split(" (", 1)[0]
    return f


def dataflash_facts(path: str) -> Facts:
    from pymavlink import DFReader, mavutil

    f = Facts()
    types = {"MSG", "MODE", "EV", "ARM", "BAT", "CURR", "GPS", "ERR", "XKF4", "NKF4", "EKF4",
             "XKF3", "NKF3", "EKF3", "VIBE"}  # fmt: skip
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        r = DFReader.DFReader_binary(path, zero_time_base=True)
        msgs = []
        while (m := r.recv_match(type=types)) is not None:
            if m.get_type() in types:
                msgs.append(m)
    modes, first_arming = [], None
    # the EKF's status: EKF3's XKF4 where the log has it, else EKF2's NKF4, else the first
    # EKF's EKF4, whose compass ratio is the length of its three (ArduPilot sends that)
    ekf = [k for k in ("XKF4", "NKF4", "EKF4") if any(m.get_type() == k for m in msgs)][:1]
    innov = [k for k in ("XKF3", "NKF3", "EKF3") if any(m.get_type() == k for m in msgs)][:1]
    for m in msgs:
        kind = m.get_type()
        if kind == "MSG" and f.firmware is None and m.Message.startswith(("Ardu", "APM:")):
            f.firmware = m.Message.split(" (", 1)[0]
            f.type = 2 if "Copter" in m.Message else 0
        elif kind == "MODE":
            modes.append(m.Mode)
        elif kind == "EV" and m.Id in (10, 11) or kind == "ARM":
            armed = m.Id == 10 if kind == "EV" else bool(m.ArmState)
            if first_arming is None:
                first_arming = armed
                if not armed:  # a disarm first: the log began armed
                    f.arm(True)
            f.arm(armed)
        elif kind in ("BAT", "CURR") and getattr(m, "Inst", 0) == 0:
            old = kind == "CURR" and isinstance(m.Volt, int)  # hundredths before 3.4
            f.battery(m.Volt / 100 if old else m.Volt, m.Curr / 100 if old else m.Curr,
                      m.CurrTot, getattr(m, "RemPct", None))  # fmt: skip
        elif kind == "GPS" and getattr(m, "I", 0) == 0 and m.Status >= 3:
            f.fix(m.Lat, m.Lng, m.Alt, m.Spd, m.NSats, m.HDop)
        elif kind == "ERR":
            f.warnings += m.ECode != 0
        elif [kind] == ekf and getattr(m, "C", 0) == 0:
            sm = m.SM if kind != "EKF4" else math.sqrt(m.SMX**2 + m.SMY**2 + m.SMZ**2)
            f.ekf(m.SV, m.SP, m.SH, sm)
        elif [kind] == innov and getattr(m, "C", 0) == 0:
            # ArduPilot logs the magnetometer's innovations in milligauss
            f.innovations((m.IVN, m.IVE, m.IVD), (m.IPN, m.IPE, m.IPD),
                          (m.IMX / 1000, m.IMY / 1000, m.IMZ / 1000),
                          getattr(m, "IYAW", math.nan))  # fmt: skip
        elif kind == "VIBE" and getattr(m, "IMU", 0) == 0:
            clips = m.Clip if hasattr(m, "Clip") else m.Clip0 + m.Clip1 + m.Clip2
            f.vibration(max(m.VibeX, m.VibeY, m.VibeZ), clips)
    names = mavutil.mode_mapping_bynumber(f.type or 2)
    for n in modes:
        f.mode(names.get(n, f"Mode({n})"))
    return f


def ulog_facts(path: str) -> Facts:
    from pyulog import ULog

    f = Facts()
    u = ULog(path, ["vehicle_status", "battery_status", "vehicle_gps_position", "estimator_status",
                    "estimator_innovations"])  # fmt: skip
    data = {d.name: d.data for d in u.data_list if d.multi_id == 0}
    vs = data["vehicle_status"]
    for nav, arming in zip(vs["nav_state"], vs["arming_state"], strict=True):
        f.mode(NAV_STATES.get(int(nav), f"nav_state {nav}"))
        f.arm(int(arming) == 2)
    bs = data.get("battery_status")
    for i in range(len(bs["timestamp"]) if bs else 0):
        if bs["voltage_v"][i] > 0:
            f.battery(float(bs["voltage_v"][i]), float(bs["current_a"][i]),
                      float(bs["discharged_mah"][i]), 100 * float(bs["remaining"][i]))  # fmt: skip
    gp = data.get("vehicle_gps_position")
    for i in range(len(gp["timestamp"]) if gp else 0):
        if gp["fix_type"][i] >= 3:
            lat = gp["latitude_deg"][i] if "latitude_deg" in gp else gp["lat"][i] * 1e-7
            lon = gp["longitude_deg"][i] if "longitude_deg" in gp else gp["lon"][i] * 1e-7
            alt = gp["altitude_msl_m"][i] if "altitude_msl_m" in gp else gp["alt"][i] * 1e-3
            f.fix(float(lat), float(lon), float(alt),
                  math.hypot(float(gp["vel_n_m_s"][i]), float(gp["vel_e_m_s"][i])),
                  int(gp["satellites_used"][i]), float(gp["hdop"][i]))  # fmt: skip
    es = data["estimator_status"]
    mag = es["hdg_test_ratio"] if "hdg_test_ratio" in es else es["mag_test_ratio"]
    for i in range(len(es["timestamp"])):
        f.ekf(*(float(c[i]) for c in (es["vel_test_ratio"], es["pos_test_ratio"],
                                      es["hgt_test_ratio"], mag)))  # fmt: skip
    ei = data.get("estimator_innovations")
    for i in range(len(ei["timestamp"]) if ei else 0):  # PX4 1.12 on: the names below
        at = lambda k, i=i: float(ei[k][i])  # noqa: E731
        f.innovations((at("gps_hvel[0]"), at("gps_hvel[1]"), at("gps_vvel")),
                      (at("gps_hpos[0]"), at("gps_hpos[1]"), at("gps_vpos")),
                      [at(f"mag_field[{k}]") for k in range(3)],
                      math.degrees(at("heading")))  # fmt: skip
    f.warnings = sum(int(m.log_level) - 48 <= 4 for m in u.logged_messages)
    v = u.msg_info_dict["ver_sw_release"]
    kind = {255: "", 192: "-rc", 128: "-beta", 64: "-alpha"}.get(v & 0xFF, "-dev")
    f.firmware = f"PX4 {v >> 24 & 0xFF}.{v >> 16 & 0xFF}.{v >> 8 & 0xFF}{kind}"
    return f


def facts_of(path: str) -> Facts:
    if path.endswith(".tlog"):
        return tlog_facts(path)
    if path.endswith(".ulg"):
        return ulog_facts(path)
    return dataflash_facts(path)

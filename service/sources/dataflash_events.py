"""DataFlash records as mavkin's events: IMU -> ImuSample (with the latest MAG),
ATT / AHR2 -> AttitudeReport, GPS -> GpsFix, SIM -> Truth, MSG -> StatusText (and the
firmware banner -> the vehicle's type), VIBE -> VibrationReport, XKF4 -> EkfStatus.

Each type's events are made from its columns at once (:class:`Records`), one window of
the log at a time, and put back in file order."""

from __future__ import annotations

import math
import re

import numpy as np
from mavkin.events import (
    AttitudeReport,
    EkfStatus,
    Event,
    GpsFix,
    Heartbeat,
    ImuSample,
    StatusText,
    Truth,
    VibrationReport,
)
from mavkin.sources.dataflash_records import Records

SYSID, COMPID = 1, 1
DEG = math.pi / 180.0


# The firmware's first MSG names it ("ArduCopter V4.7.0-dev", "APM:Copter V3.3"): the
# vehicle's MAV_TYPE, as its HEARTBEAT would say (a copter as a quadrotor; its frame
# class is in FRAME_CLASS, which older logs lack)
FIRMWARE_TYPES = (
    (re.compile(r"^(ArduCopter|APM:Copter|ArduHeli)\b"), 2),
    (re.compile(r"^(ArduPlane|APM:Plane)\b"), 1),
    (re.compile(r"^(ArduRover|APM:Rover|Rover)\b"), 10),
    (re.compile(r"^(ArduSub|APM:Sub)\b"), 12),
    (re.compile(r"^(Blimp)\b"), 7),
)


def firmware_type(text: str) -> int | None:
    """MAV_TYPE from a firmware banner MSG, or None when the text is not one."""
    for pattern, mav_type in FIRMWARE_TYPES:
        if pattern.match(text):
            return mav_type
    return None


# XKF4.SS (the EKF's nav_filter_status bits) -> EKF_STATUS_FLAGS: bits 0-9 are the same
_SS_GLITCHING, _SS_INITIALISED = 1 << 14, 1 << 16

# the record types mavkin reads; the rest of a log is never decoded
READ = ("IMU", "MAG", "ATT", "AHR2", "GPS", "SIM", "MSG", "VIBE", "XKF4")


def _times(rec: Records) -> np.ndarray | None:
    """Boot time of each record, s: ``TimeUS`` where the log has it; older logs
    (ArduCopter 3.3 and before) have ``TimeMS``, except GPS, whose ``TimeMS`` is the GPS
    time of week and whose boot time is ``T``: read as boot time, each fix would jump the
    clock by days and make every IMU record after it a reboot. None: the type has no
    time."""
    if rec.has("TimeUS"):
        return rec.array("TimeUS").astype(np.float64) * 1e-6
    col = "T" if rec.layout.name == "GPS" else "TimeMS"
    if rec.has(col):
        return rec.array(col).astype(np.float64) * 1e-3
    return None


def _first(rec: Records, col: str, value: int = 0) -> Records:
    """The records of the first instance (``col`` == ``value``), or all where the log has
    no instance column (older logs give other instances their own record types)."""
    return rec.select(rec.array(col) == value) if rec.has(col) else rec


def _col(rec: Records, col: str, default) -> list:
    return rec.column(col) if rec.has(col) else [default] * len(rec)


def _imu(rec: Records, t: list, mag: list) -> list[Event]:
    return [
        ImuSample(SYSID, COMPID, ti, ti, g, a, m, 0, "IMU")
        for ti, g, a, m in zip(
            t,
            zip(rec.column("GyrX"), rec.column("GyrY"), rec.column("GyrZ"), strict=True),
            zip(rec.column("AccX"), rec.column("AccY"), rec.column("AccZ"), strict=True),
            mag,
            strict=True,
        )
    ]


def _attitude(rec: Records, t: list) -> list[Event]:
    """ATT (the EKF's attitude) or AHR2 (the onboard DCM's)."""
    source = "ATTITUDE" if rec.layout.name == "ATT" else "AHR2"
    roll, pitch, yaw = ((rec.array(c) * DEG).tolist() for c in ("Roll", "Pitch", "Yaw"))
    return [
        AttitudeReport(SYSID, COMPID, ti, ti, r, p, y, (0.0, 0.0, 0.0), None, source)
        for ti, r, p, y in zip(t, roll, pitch, yaw, strict=True)
    ]


def _gps(rec: Records, t: list) -> list[Event]:
    out = []
    vz = _col(rec, "VZ", None)
    sats = _col(rec, "NSats", None)
    lat, lng = (rec.array(c) * DEG for c in ("Lat", "Lng"))
    for ti, la, ln, alt, spd, crs, vzi, st, ns in zip(
        t, lat.tolist(), lng.tolist(), rec.column("Alt"), rec.column("Spd"),
        (rec.array("GCrs") * DEG).tolist(), vz, rec.column("Status"), sats, strict=True,
    ):  # fmt: skip
        vel = (spd * math.cos(crs), spd * math.sin(crs), vzi)
        out.append(GpsFix(SYSID, COMPID, ti, ti, la, ln, alt, vel, spd, crs, int(st),
                          None, None, ns, "GPS", ti))  # fmt: skip
    return out


def _truth(rec: Records, t: list) -> list[Event]:
    roll, pitch, yaw = ((rec.array(c) * DEG).tolist() for c in ("Roll", "Pitch", "Yaw"))
    lat = (rec.array("Lat") * DEG).tolist() if rec.has("Lat") else [0.0] * len(rec)
    lng = (rec.array("Lng") * DEG).tolist() if rec.has("Lng") else [0.0] * len(rec)
    alt = _col(rec, "Alt", None)
    return [
        Truth(SYSID, COMPID, ti, ti, r, p, y, None, None, None, la, ln, al, None, "SIM")
        for ti, r, p, y, la, ln, al in zip(t, roll, pitch, yaw, lat, lng, alt, strict=True)
    ]


def _vibration(rec: Records, t: list) -> list[Event]:
    if rec.has("Clip0"):  # older logs: one count per accelerometer
        clips = zip(rec.column("Clip0"), rec.column("Clip1"), rec.column("Clip2"), strict=True)
    else:
        clips = ((c, 0, 0) for c in _col(rec, "Clip", 0))
    levels = zip(rec.column("VibeX"), rec.column("VibeY"), rec.column("VibeZ"), strict=True)
    return [
        VibrationReport(SYSID, COMPID, ti, ti, lv, tuple(int(c) for c in cl))
        for ti, lv, cl in zip(t, levels, clips, strict=True)
    ]


def _ekf(rec: Records, t: list) -> list[Event]:
    """XKF4 (core 0) as EKF_STATUS_REPORT: its SS bits as EKF_STATUS_FLAGS."""
    ss = rec.array("SS").astype(np.int64) if rec.has("SS") else np.zeros(len(rec), np.int64)
    flags = (ss & 0x3FF) | np.where(ss & _SS_GLITCHING, 32768, 0)
    flags |= np.where(ss & _SS_INITIALISED, 0, 1024)
    return [
        EkfStatus(SYSID, COMPID, ti, ti, f, sv, sp, sh, sm, svt)
        for ti, f, sv, sp, sh, sm, svt in zip(
            t, flags.tolist(), rec.column("SV"), rec.column("SP"), rec.column("SH"),
            rec.column("SM"), _col(rec, "SVT", 0.0), strict=True,
        )
    ]  # fmt: skip


class Carry:
    """What one window passes to the next: the latest magnetometer sample, the last
    record time, whether the firmware banner has been seen."""

    def __init__(self) -> None:
        self.mag: tuple[float, float, float] | None = None
        self.t: float | None = None
        self.typed = False


def window_events(window: dict[str, Records], carry: Carry) -> list[Event]:
    """The events of one window's records, in file order."""
    keys: list[np.ndarray] = []
    made: list[list[Event]] = []

    def add(offsets: np.ndarray, events: list[Event]) -> None:
        keys.append(offsets.astype(np.float64))
        made.append(events)

    times = {}
    for name, rec in window.items():
        t = _times(rec)
        if t is not None:
            times[name] = (rec.offsets, t)
    # the time of the last timed record before each offset, for records that have none
    timed_at = np.concatenate([o for o, _ in times.values()]) if times else np.zeros(0, np.int64)
    timed_t = np.concatenate([t for _, t in times.values()]) if times else np.zeros(0)
    order = np.argsort(timed_at, kind="stable")
    timed_at, timed_t = timed_at[order], timed_t[order]

    def time_before(offsets: np.ndarray) -> list[float | None]:
        i = np.searchsorted(timed_at, offsets) - 1
        before = timed_t[np.maximum(i, 0)].tolist()
        return [b if k >= 0 else carry.t for b, k in zip(before, i.tolist(), strict=True)]

    mag = window.get("MAG")
    mags: list = [carry.mag]
    mag_at = np.zeros(0, np.int64)
    if mag is not None and "MAG" in times:
        mag = _first(mag, "I")
        mag_at = mag.offsets
        xyz = ((mag.array(c) * 1e-3).tolist() for c in ("MagX", "MagY", "MagZ"))
        mags += list(zip(*xyz, strict=True))
    for name, rec in window.items():
        if name == "MSG":
            _messages(rec, times.get(name), time_before, carry, add)
            continue
        if name not in times or name == "MAG":
            continue
        if name in ("IMU", "GPS", "VIBE", "XKF4"):
            rec = _first(rec, {"IMU": "I", "GPS": "I", "VIBE": "IMU", "XKF4": "C"}[name])
        t = _times(rec).tolist()
        if name == "IMU":
            idx = np.searchsorted(mag_at, rec.offsets).tolist()  # the MAG before each IMU
            add(rec.offsets, _imu(rec, t, [mags[i] for i in idx]))
        elif name in ("ATT", "AHR2"):
            add(rec.offsets, _attitude(rec, t))
        else:
            add(rec.offsets, _BUILDERS[name](rec, t))
    if len(mags) > 1:
        carry.mag = mags[-1]
    if len(timed_t):
        carry.t = float(timed_t[-1])
    if not made:
        return []
    flat = [ev for evs in made for ev in evs]
    return [flat[i] for i in np.argsort(np.concatenate(keys), kind="stable").tolist()]


def _messages(rec: Records, timed, time_before, carry: Carry, add) -> None:
    """MSG records as StatusText; an old log's MSG has no time and comes when it is
    written (the last record's time). The first firmware banner also gives the vehicle's
    type, as a HEARTBEAT would, just before its text."""
    texts = rec.column("Message")
    before = time_before(rec.offsets)
    t = timed[1].tolist() if timed is not None else before
    sev = _col(rec, "Sev", 6)
    keep = [i for i, ti in enumerate(t) if ti is not None]
    add(
        rec.offsets[keep],
        [StatusText(SYSID, COMPID, t[i], t[i], int(sev[i]), texts[i]) for i in keep],
    )
    if carry.typed:
        return
    for i, text in enumerate(texts):
        mav_type = firmware_type(text)
        if mav_type is not None:  # the banner comes first, often before any time
            carry.typed = True
            at = before[i] or 0.0
            add(
                np.array([rec.offsets[i] - 0.5]),
                [Heartbeat(SYSID, COMPID, at, at, mav_type, 3, 0, 0, 0, 3)],
            )
            return


_BUILDERS = {"GPS": _gps, "SIM": _truth, "VIBE": _vibration, "XKF4": _ekf}

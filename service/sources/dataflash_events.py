"""DataFlash records as mavkin's events: IMU -> ImuSample (with the latest MAG),
ATT / AHR2 -> AttitudeReport, GPS -> GpsFix, SIM -> Truth, MSG -> StatusText (and the
firmware banner -> the vehicle's type), VIBE -> VibrationReport, XKF4 / NKF4 / EKF4 ->
EkfStatus, XKF3 / NKF3 / EKF3 -> EkfInnovations, and the flight's facts (MODE, EV, ARM,
BAT, CURR, ERR, VER, PARM) by :mod:`mavkin.sources.dataflash_facts`. Each type's events
are made from its columns at once (:class:`Records`), one window of the log at a time,
and put back in file order."""

from __future__ import annotations

import math

import numpy as np
from mavkin.events import (
    AttitudeReport,
    EkfInnovations,
    EkfStatus,
    Event,
    Firmware,
    FlightMode,
    GpsFix,
    Heartbeat,
    ImuSample,
    StatusText,
    Truth,
    VibrationReport,
)
from mavkin.sources.dataflash_facts import FACT_BUILDERS
from mavkin.sources.dataflash_names import COMPID, SYSID, firmware_type
from mavkin.sources.dataflash_records import Records

DEG = math.pi / 180.0


# XKF4.SS (the EKF's nav_filter_status bits) -> EKF_STATUS_FLAGS: bits 0-9 are the same;
# "initialised" is bit 16, which only a 32-bit SS has (EKF3's; EKF2's and the first EKF's
# are 16-bit, from before the bit)
_SS_GLITCHING, _SS_INITIALISED = 1 << 14, 1 << 16

# the EKF status records, newest EKF first: EKF3 (XKF4), EKF2 (NKF4), ArduPilot's first EKF
# (EKF4, whose compass ratio is three axes, SMX SMY SMZ); a log gives the newest it has
EKF_STATUS = ("XKF4", "NKF4", "EKF4")
EKF_INNOVATIONS = ("XKF3", "NKF3", "EKF3")  # the same EKFs' innovations
# the record types mavkin reads; the rest of a log is never decoded
READ = ("IMU", "MAG", "ATT", "AHR2", "GPS", "SIM", "MSG", "VIBE", *EKF_STATUS, *EKF_INNOVATIONS, "MODE", "EV",
        "ARM", "BAT", "CURR", "ERR", "VER", "PARM")  # fmt: skip
# types an old log writes without a time: they take the time of the record before (PARM,
# written at boot before any timed record, the boot's start)
UNTIMED = frozenset({"MSG", "EV", "ERR", "MODE", "PARM"})
# the instance column of types with several instances: mavkin reads the first
FIRST = {"IMU": "I", "GPS": "I", "VIBE": "IMU", "XKF4": "C", "NKF4": "C", "XKF3": "C", "NKF3": "C",
         "BAT": "Inst"}  # fmt: skip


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


def _first(rec: Records, col: str, value: int = 0) -> np.ndarray | None:
    """Which records are of the first instance (``col`` == ``value``); None (all) where
    the log has no instance column (older logs give other instances their own types)."""
    return rec.array(col) == value if rec.has(col) else None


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
    vz = rec.column_or("VZ", None)
    sats = rec.column_or("NSats", None)
    hdop = rec.column_or("HDop", None)
    lat, lng = (rec.array(c) * DEG for c in ("Lat", "Lng"))
    for ti, la, ln, alt, spd, crs, vzi, st, ns, hd in zip(
        t, lat.tolist(), lng.tolist(), rec.column("Alt"), rec.column("Spd"),
        (rec.array("GCrs") * DEG).tolist(), vz, rec.column("Status"), sats, hdop, strict=True,
    ):  # fmt: skip
        vel = (spd * math.cos(crs), spd * math.sin(crs), vzi)
        out.append(GpsFix(SYSID, COMPID, ti, ti, la, ln, alt, vel, spd, crs, int(st),
                          None, None, ns, "GPS", ti, hd))  # fmt: skip
    return out


def _truth(rec: Records, t: list) -> list[Event]:
    roll, pitch, yaw = ((rec.array(c) * DEG).tolist() for c in ("Roll", "Pitch", "Yaw"))
    lat = (rec.array("Lat") * DEG).tolist() if rec.has("Lat") else [0.0] * len(rec)
    lng = (rec.array("Lng") * DEG).tolist() if rec.has("Lng") else [0.0] * len(rec)
    alt = rec.column_or("Alt", None)
    return [
        Truth(SYSID, COMPID, ti, ti, r, p, y, None, None, None, la, ln, al, None, "SIM")
        for ti, r, p, y, la, ln, al in zip(t, roll, pitch, yaw, lat, lng, alt, strict=True)
    ]


def _vibration(rec: Records, t: list) -> list[Event]:
    if rec.has("Clip0"):  # older logs: one count per accelerometer
        clips = zip(rec.column("Clip0"), rec.column("Clip1"), rec.column("Clip2"), strict=True)
    else:
        clips = ((c, 0, 0) for c in rec.column_or("Clip", 0))
    levels = zip(rec.column("VibeX"), rec.column("VibeY"), rec.column("VibeZ"), strict=True)
    return [
        VibrationReport(SYSID, COMPID, ti, ti, lv, tuple(int(c) for c in cl))
        for ti, lv, cl in zip(t, levels, clips, strict=True)
    ]


def _ekf(rec: Records, t: list) -> list[Event]:
    """XKF4, NKF4 (core 0) or EKF4 as EKF_STATUS_REPORT: its SS bits as EKF_STATUS_FLAGS,
    and for EKF4 the compass ratio as the length of its three axes' (SMX, SMY, SMZ), which
    is what that firmware sends as EKF_STATUS_REPORT's compass_variance."""
    ss = rec.array("SS").astype(np.int64) if rec.has("SS") else np.zeros(len(rec), np.int64)
    flags = (ss & 0x3FF) | np.where(ss & _SS_GLITCHING, 32768, 0)
    if rec.has("SS") and rec.layout.chars["SS"] in "Ii":
        flags |= np.where(ss & _SS_INITIALISED, 0, 1024)
    axes = ("SMX", "SMY", "SMZ")
    sm = (
        rec.column("SM")
        if rec.has("SM")
        else np.sqrt(sum(rec.array(c) ** 2 for c in axes)).tolist()
    )
    return [
        EkfStatus(SYSID, COMPID, ti, ti, f, sv, sp, sh, m, svt)
        for ti, f, sv, sp, sh, m, svt in zip(
            t, flags.tolist(), rec.column("SV"), rec.column("SP"), rec.column("SH"), sm,
            rec.column_or("SVT", 0.0), strict=True,
        )
    ]  # fmt: skip


def _innovations(rec: Records, t: list) -> list[Event]:
    """XKF3, NKF3 (core 0) or EKF3: velocity (m/s) and position (m) innovations, the
    magnetometer's in milligauss (as ArduPilot logs them: gauss here) and the heading's
    in degrees (IYAW, which the first EKF lacks: NaN)."""
    col = lambda c, k=1.0: (rec.array(c) * k).tolist()  # noqa: E731
    vel = zip(col("IVN"), col("IVE"), col("IVD"), strict=True)
    pos = zip(col("IPN"), col("IPE"), col("IPD"), strict=True)
    mag = zip(col("IMX", 1e-3), col("IMY", 1e-3), col("IMZ", 1e-3), strict=True)
    yaw = col("IYAW", DEG) if rec.has("IYAW") else [math.nan] * len(rec)
    return [EkfInnovations(SYSID, COMPID, ti, ti, v, p, m, y)
            for ti, v, p, m, y in zip(t, vel, pos, mag, yaw, strict=True)]  # fmt: skip


OUTLIER_S = 5.0  # a record this far in time from both its neighbours, which agree, is wrong


def time_outliers(t: np.ndarray, before: float | None) -> np.ndarray:
    """Which of the record times ``t`` (s, file order; ``before``: the time of the record
    before the first) are wrong on their own: more than :data:`OUTLIER_S` from both
    neighbours while those two agree within it. A flipped bit in a TimeUS makes one such
    record (its high bits: years ahead, or a step back that would read as a reboot); a
    real reboot's step back is followed by records that agree with it. The last record
    has no next neighbour and is kept."""
    n = len(t)
    prev = np.empty(n)
    nxt = np.empty(n)
    if n:
        prev[0] = t[0] if before is None else before
        prev[1:] = t[:-1]
        nxt[:-1] = t[1:]
        nxt[-1] = t[-1]
    g = OUTLIER_S
    return (np.abs(t - prev) > g) & (np.abs(nxt - t) > g) & (np.abs(nxt - prev) <= g)


class Carry:
    """What one window passes to the next: the latest magnetometer sample, the last
    record time, whether the firmware banner has been seen, and whether the log began
    armed (said once, at its first record time)."""

    def __init__(self, armed_at_start: bool = False) -> None:
        self.mag: tuple[float, float, float] | None = None
        self.t: float | None = None
        self.time_outliers = 0  # records dropped for a time far from both neighbours
        self.typed = False
        self.armed_at_start = armed_at_start


def window_events(window: dict[str, Records], carry: Carry) -> list[Event]:
    """The events of one window's records, in file order."""
    keys: list[np.ndarray] = []
    made: list[list[Event]] = []

    def add(offsets: np.ndarray, events: list[Event | None]) -> None:
        """A record type's events, one per record at ``offsets`` (None: a record that
        makes no event)."""
        keep = [i for i, ev in enumerate(events) if ev is not None]
        if len(keep) < len(events):
            offsets, events = offsets[keep], [events[i] for i in keep]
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
    bad = time_outliers(timed_t, carry.t)
    if bad.any():
        carry.time_outliers += int(bad.sum())
        drop = timed_at[bad]
        for name, (offs, t) in list(times.items()):
            ok = ~np.isin(offs, drop)
            if not ok.all():
                window[name] = window[name].select(ok)
                times[name] = (offs[ok], t[ok])
        timed_at, timed_t = timed_at[~bad], timed_t[~bad]

    def time_before(offsets: np.ndarray) -> list[float | None]:
        i = np.searchsorted(timed_at, offsets) - 1
        before = timed_t[np.maximum(i, 0)].tolist()
        return [b if k >= 0 else carry.t for b, k in zip(before, i.tolist(), strict=True)]

    mag = window.get("MAG")
    mags: list = [carry.mag]
    mag_at = np.zeros(0, np.int64)
    if mag is not None and "MAG" in times:
        first = _first(mag, "I")
        mag = mag if first is None else mag.select(first)
        mag_at = mag.offsets
        xyz = ((mag.array(c) * 1e-3).tolist() for c in ("MagX", "MagY", "MagZ"))
        mags += list(zip(*xyz, strict=True))
    for name, rec in window.items():
        if name == "MAG":
            continue
        if name == "MSG":
            _messages(rec, times[name][1].tolist() if name in times else None, time_before,
                      carry, add)  # fmt: skip
            continue
        if name in times:
            t = times[name][1]  # computed once, above, for every record of the window
            first = _first(rec, FIRST[name]) if name in FIRST else None
            if first is not None:
                rec, t = rec.select(first), t[first]
            t = t.tolist()
        elif name in UNTIMED:  # an old log's: when it is written, the last record's time
            before = time_before(rec.offsets)
            if name == "PARM":
                before = [0.0 if b is None else b for b in before]
            rec = rec.select(np.array([b is not None for b in before], dtype=bool))
            t = [b for b in before if b is not None]
        else:
            continue
        if name == "IMU":
            idx = np.searchsorted(mag_at, rec.offsets).tolist()  # the MAG before each IMU
            add(rec.offsets, _imu(rec, t, [mags[i] for i in idx]))
        elif name in ("ATT", "AHR2"):
            add(rec.offsets, _attitude(rec, t))
        else:
            add(rec.offsets, _BUILDERS[name](rec, t))
    if carry.armed_at_start and len(timed_t):
        carry.armed_at_start = False
        t0 = float(timed_t[0])
        add(np.array([timed_at[0] - 0.25]), [FlightMode(SYSID, COMPID, t0, t0, None, None, True)])
    if len(mags) > 1:
        carry.mag = mags[-1]
    if len(timed_t):
        carry.t = float(timed_t[-1])
    if not made:
        return []
    flat = [ev for evs in made for ev in evs]
    return [flat[i] for i in np.argsort(np.concatenate(keys), kind="stable").tolist()]


def _messages(rec: Records, t: list | None, time_before, carry: Carry, add) -> None:
    """MSG records as StatusText; an old log's MSG has no time (``t`` None) and comes
    when it is written, at the last record's time (none before it: left out). The first
    firmware banner also gives the vehicle's type, as a HEARTBEAT would, and the
    firmware, just before its text."""
    texts = rec.column("Message")
    before = time_before(rec.offsets)
    t = before if t is None else t
    sev = rec.column_or("Sev", 6)
    add(rec.offsets, [None if ti is None else StatusText(SYSID, COMPID, ti, ti, int(s), x)
                      for ti, s, x in zip(t, sev, texts, strict=True)])  # fmt: skip
    if carry.typed:
        return
    for i, text in enumerate(texts):
        mav_type = firmware_type(text)
        if mav_type is not None:  # the banner comes first, often before any time
            carry.typed = True
            at = before[i] or 0.0
            firmware = Firmware(SYSID, COMPID, at, at, text.split(" (", 1)[0])
            heartbeat = Heartbeat(SYSID, COMPID, at, at, mav_type, 3, 0, 0, 0, 3)
            add(np.array([rec.offsets[i] - 0.5] * 2), [heartbeat, firmware])
            return


_BUILDERS = {
    "GPS": _gps, "SIM": _truth, "VIBE": _vibration, **dict.fromkeys(EKF_STATUS, _ekf),
    **dict.fromkeys(EKF_INNOVATIONS, _innovations),
    **FACT_BUILDERS,
}  # fmt: skip

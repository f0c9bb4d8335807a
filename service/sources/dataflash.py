"""ArduPilot DataFlash logs (``.bin``), read with pymavlink's DFReader and mapped onto
the same events as MAVLink: IMU -> ImuSample (with the latest MAG), ATT ->
AttitudeReport, GPS -> GpsFix, SIM -> Truth. Times from ``TimeUS``."""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import re
import sys
import threading
from collections.abc import Iterator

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
from mavkin.sources.base import Source, SourceError

DEG = math.pi / 180.0
log = logging.getLogger("mavkin.dataflash")
SYSID, COMPID = 1, 1


REPORTS = frozenset({"MSG", "VIBE", "XKF4"})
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


def _report(kind: str, m, t: float):
    """The autopilot's health records as the events MAVLink gives: MSG -> StatusText,
    VIBE (IMU 0) -> VibrationReport, XKF4 (core 0) -> EkfStatus."""
    if kind == "MSG":
        return StatusText(SYSID, COMPID, t, t, int(getattr(m, "Sev", 6)), str(m.Message))
    if kind == "VIBE" and getattr(m, "IMU", 0) == 0:
        clips = (int(getattr(m, "Clip", 0)), 0, 0)
        if hasattr(m, "Clip0"):  # older logs: one count per accelerometer
            clips = (int(m.Clip0), int(m.Clip1), int(m.Clip2))
        return VibrationReport(SYSID, COMPID, t, t, (m.VibeX, m.VibeY, m.VibeZ), clips)
    if kind == "XKF4" and getattr(m, "C", 0) == 0:
        ss = int(getattr(m, "SS", 0))
        flags = (ss & 0x3FF) | (32768 if ss & _SS_GLITCHING else 0)
        flags |= 0 if ss & _SS_INITIALISED else 1024
        return EkfStatus(SYSID, COMPID, t, t, flags, m.SV, m.SP, m.SH, m.SM, getattr(m, "SVT", 0.0))
    return None


def _t(m, kind: str) -> float | None:
    """A record's boot time, s. ``TimeUS`` where the log has it; older logs (ArduCopter
    3.3 and before) have ``TimeMS``, except GPS, whose ``TimeMS`` is the GPS time of week
    and whose boot time is ``T``: read as boot time, each fix would jump the clock by
    days and make every IMU record after it a reboot."""
    us = getattr(m, "TimeUS", None)
    if us is not None:
        return us * 1e-6
    if kind == "GPS":
        ms = getattr(m, "T", None)
        return ms * 1e-3 if ms is not None else None
    ms = getattr(m, "TimeMS", None)
    return ms * 1e-3 if ms is not None else None


_SKIPPED = re.compile(r"Skipped (\d+) bad bytes in log at offset (\d+)")


class _ReaderNoise(io.TextIOBase):
    """DFReader prints what it skips (a line per bad byte, then a summary) to stderr, and a
    few warnings to stdout: caught here, so that neither floods the terminal nor reaches
    ``analyze --json``'s output, and counted."""

    def __init__(self) -> None:
        self.skipped_bytes = 0
        self.skips = 0
        self.first_at: int | None = None
        self.bad_headers = 0  # from the indexer, which reads the whole file first

    def write(self, text: str) -> int:
        self.bad_headers += text.count("bad header")
        for m in _SKIPPED.finditer(text):
            self.skipped_bytes += int(m.group(1))
            self.skips += 1
            if self.first_at is None:
                self.first_at = int(m.group(2))
        return len(text)


def _end_of_whole_records(r, size: int) -> int:
    """Where the last whole record ends, from DFReader's index of record starts (its
    ``offset`` at the end of a read is not that: with an index it jumps to the end)."""
    try:
        start, mtype = max((r.offsets[t][r.counts[t] - 1], t) for t in range(256) if r.counts[t])
        length = r.formats[mtype].len
    except (AttributeError, KeyError, IndexError, ValueError, TypeError):
        return size  # no index to judge by: say nothing
    return start + length if start + length <= size else start


@contextlib.contextmanager
def _fd2_to(sink: _ReaderNoise):
    """pymavlink's C indexer writes "bad header" lines to file descriptor 2 itself: while
    it runs (once, when the log is opened), fd 2 goes to a file whose lines are counted."""
    import tempfile

    sys_err = sys.stderr
    with tempfile.TemporaryFile("w+b") as tmp:
        sys_err.flush()
        saved = os.dup(2)
        try:
            os.dup2(tmp.fileno(), 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        sink.write(tmp.read(1 << 20).decode(errors="replace"))


class DataFlashSource(Source):
    name = "dataflash"
    kind = "events"
    live = False

    def __init__(self, path: str) -> None:
        from pymavlink import DFReader

        self.path = path
        self.size = os.path.getsize(path)
        self._noise = _ReaderNoise()
        try:
            with (
                _fd2_to(self._noise),
                contextlib.redirect_stdout(self._noise),
                contextlib.redirect_stderr(self._noise),
            ):
                self._reader = DFReader.DFReader_binary(path, zero_time_base=True)
        except Exception as exc:  # DFReader raises many kinds on garbage
            raise SourceError(f"cannot read DataFlash log {path!r}: {exc}") from None
        self._closed = threading.Event()
        self.pos = 0
        self._records: dict[str, int] = {}  # DataFlash has at most 256 record types
        self._stopped: tuple[int, str] | None = None

    def records(self) -> dict[str, int]:
        return dict(sorted(self._records.items(), key=lambda kv: -kv[1]))

    def damage(self) -> dict | None:
        n = self._noise
        if self._stopped is None and not n.skips and not n.bad_headers:
            return None
        out: dict = {"size": self.size}
        if self._stopped is not None:
            out["stopped_at"], out["reason"] = self._stopped
        if n.skips:
            out["skipped_bytes"], out["skips"], out["first_skip_at"] = (
                n.skipped_bytes, n.skips, n.first_at,
            )  # fmt: skip
        if n.bad_headers:
            out["bad_headers"] = n.bad_headers  # bytes where no record could start
        return out

    def _stop(self, at: int, reason: str, level: int = logging.WARNING) -> None:
        self._stopped = (at, reason)
        log.log(level, "DataFlash %s: reading stopped at byte %s of %s: %s",
                self.path, at, self.size, reason)  # fmt: skip

    def events(self) -> Iterator[Event]:
        r = self._reader
        noise = self._noise
        mag = None
        last_t = None
        typed = False  # a firmware MSG told the vehicle's type
        yield Heartbeat(SYSID, COMPID, 0.0, 0.0, 0, 3, 0, 0, 0, 3)
        while not self._closed.is_set():
            try:
                with contextlib.redirect_stdout(noise), contextlib.redirect_stderr(noise):
                    m = r.recv_msg()
            except Exception as exc:  # a damaged record: DFReader cannot go on past it
                self._stop(int(getattr(r, "offset", self.pos)), f"{type(exc).__name__}: {exc}")
                break
            if m is None:
                end = _end_of_whole_records(r, self.size)
                if end < self.size:  # the last record is cut short: a truncated file
                    # as logs stopped by a power-off are: said, not warned about
                    self._stop(
                        end,
                        f"the log ends inside a record (the last {self.size - end} bytes)",
                        logging.INFO,
                    )
                break
            self.pos = getattr(r, "offset", self.pos)
            kind = m.get_type()
            self._records[kind] = self._records.get(kind, 0) + 1
            if kind == "MSG" and not typed:
                mav_type = firmware_type(str(m.Message))
                if mav_type is not None:  # the vehicle's type, as a heartbeat tells it
                    typed = True
                    at = last_t or 0.0  # the banner comes first, often before any time
                    yield Heartbeat(SYSID, COMPID, at, at, mav_type, 3, 0, 0, 0, 3)
            t = _t(m, kind)
            if t is None:
                if kind != "MSG" or last_t is None:
                    continue
                t = last_t  # an old log's MSG has no time: it comes when it is written
            last_t = t
            t_host = t
            if kind == "MAG" and getattr(m, "I", 0) == 0:
                mag = (m.MagX * 1e-3, m.MagY * 1e-3, m.MagZ * 1e-3)
            elif kind == "IMU" and getattr(m, "I", 0) == 0:
                yield ImuSample(
                    SYSID,
                    COMPID,
                    t,
                    t_host,
                    (m.GyrX, m.GyrY, m.GyrZ),
                    (m.AccX, m.AccY, m.AccZ),
                    mag,
                    0,
                    "IMU",
                )
            elif kind in ("ATT", "AHR2"):  # the EKF's attitude, the onboard DCM's
                yield AttitudeReport(
                    SYSID, COMPID, t, t_host, m.Roll * DEG, m.Pitch * DEG, m.Yaw * DEG,
                    (0.0, 0.0, 0.0), None, "ATTITUDE" if kind == "ATT" else "AHR2",
                )  # fmt: skip
            elif kind == "GPS" and getattr(m, "I", 0) == 0:
                spd, crs = m.Spd, m.GCrs * DEG
                vz = getattr(m, "VZ", None)
                yield GpsFix(
                    SYSID, COMPID, t, t_host, m.Lat * DEG, m.Lng * DEG, m.Alt,
                    (spd * math.cos(crs), spd * math.sin(crs), vz), spd, crs, int(m.Status),
                    None, None, getattr(m, "NSats", None), "GPS", t,
                )  # fmt: skip
            elif kind in REPORTS:
                ev = _report(kind, m, t)
                if ev is not None:
                    yield ev
            elif kind == "SIM":
                lat = getattr(m, "Lat", 0.0) * DEG
                lng = getattr(m, "Lng", 0.0) * DEG
                yield Truth(
                    SYSID,
                    COMPID,
                    t,
                    t_host,
                    m.Roll * DEG,
                    m.Pitch * DEG,
                    m.Yaw * DEG,
                    None,
                    None,
                    None,
                    lat,
                    lng,
                    getattr(m, "Alt", None),
                    None,
                    "SIM",
                )
        self.pos = self.size

    def progress(self) -> tuple[float, float]:
        return float(self.pos), float(self.size)

    def close(self) -> None:
        self._closed.set()

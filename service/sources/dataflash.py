"""ArduPilot DataFlash logs (``.bin``), read with pymavlink's DFReader and mapped onto
the same events as MAVLink: IMU -> ImuSample (with the latest MAG), ATT ->
AttitudeReport, GPS -> GpsFix, SIM -> Truth. Times from ``TimeUS``."""

from __future__ import annotations

import logging
import math
import os
import threading
from collections.abc import Iterator

from mavkin.events import AttitudeReport, Event, GpsFix, Heartbeat, ImuSample, Truth
from mavkin.sources.base import Source, SourceError

DEG = math.pi / 180.0
log = logging.getLogger("mavkin.dataflash")
SYSID, COMPID = 1, 1


def _t(m) -> float | None:
    us = getattr(m, "TimeUS", None)
    if us is not None:
        return us * 1e-6
    ms = getattr(m, "TimeMS", None)
    return ms * 1e-3 if ms is not None else None


class DataFlashSource(Source):
    name = "dataflash"
    kind = "events"
    live = False

    def __init__(self, path: str) -> None:
        from pymavlink import DFReader

        self.path = path
        self.size = os.path.getsize(path)
        try:
            self._reader = DFReader.DFReader_binary(path, zero_time_base=True)
        except Exception as exc:  # DFReader raises many kinds on garbage
            raise SourceError(f"cannot read DataFlash log {path!r}: {exc}") from None
        self._closed = threading.Event()
        self.pos = 0

    def events(self) -> Iterator[Event]:
        r = self._reader
        mag = None
        yield Heartbeat(SYSID, COMPID, 0.0, 0.0, 0, 3, 0, 0, 0, 3)
        while not self._closed.is_set():
            try:
                m = r.recv_msg()
            except Exception as exc:  # a damaged record: DFReader cannot go on past it
                log.warning(
                    "DataFlash %s: reading stopped at byte %s of %s: %s",
                    self.path, getattr(r, "offset", "?"), self.size, exc,
                )  # fmt: skip
                break
            if m is None:
                break
            self.pos = getattr(r, "offset", self.pos)
            kind = m.get_type()
            t = _t(m)
            if t is None:
                continue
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
            elif kind == "ATT":
                yield AttitudeReport(
                    SYSID,
                    COMPID,
                    t,
                    t_host,
                    m.Roll * DEG,
                    m.Pitch * DEG,
                    m.Yaw * DEG,
                    (0.0, 0.0, 0.0),
                    None,
                    "ATTITUDE",
                )
            elif kind == "GPS" and getattr(m, "I", 0) == 0:
                spd, crs = m.Spd, m.GCrs * DEG
                vz = getattr(m, "VZ", None)
                yield GpsFix(
                    SYSID, COMPID, t, t_host, m.Lat * DEG, m.Lng * DEG, m.Alt,
                    (spd * math.cos(crs), spd * math.sin(crs), vz), spd, crs, int(m.Status),
                    None, None, getattr(m, "NSats", None), "GPS",
                )  # fmt: skip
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

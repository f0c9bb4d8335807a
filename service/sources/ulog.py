"""PX4 ULog files (``.ulg``), read with pyulog and mapped onto the same events:
sensor_combined (+ vehicle_magnetometer) -> ImuSample, vehicle_attitude ->
AttitudeReport, vehicle_gps_position -> GpsFix. Times from ``timestamp`` (us)."""

from __future__ import annotations

import contextlib
import heapq
import io
import math
import mmap
import os
import threading
from collections.abc import Iterator

from mavkin.events import AttitudeReport, Event, GpsFix, Heartbeat, ImuSample, StatusText
from mavkin.kinematics.scalar import quat_to_attitude
from mavkin.sources.base import Source, SourceError

SYSID, COMPID = 1, 1
TOPICS = [
    "sensor_combined",
    "vehicle_attitude",
    "vehicle_gps_position",
    "sensor_gps",
    "vehicle_magnetometer",
    "sensor_mag",  # one sensor's own reading, in its own frame: the last fall-back
]


_HEADER_LEN = 16  # "ULog" magic, version, start timestamp
_TYPES = frozenset(b"ABCDFILMOPQRS")  # the message types of the ULog format


def ulog_extent(path: str) -> tuple[int, int | None]:
    """Walk a ULog's message headers (uint16 size, uint8 type): ``(end, bad)``, the end of
    the last whole message and the offset of the first message of no known type (None)."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size <= _HEADER_LEN:
            return min(size, _HEADER_LEN), None
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            i = _HEADER_LEN
            while i + 3 <= size:
                if buf[i + 2] not in _TYPES:
                    return i, i
                end = i + 3 + (buf[i] | (buf[i + 1] << 8))
                if end > size:
                    break
                i = end
            return i, None


def _col(d, *names):
    for n in names:
        if n in d:
            return d[n]
    return None


def _magnetometer(data: dict):
    """``(timestamps, [x, y, z] columns)`` of the magnetometer in gauss, body frame, from
    where the log has it: ``vehicle_magnetometer`` (PX4 1.11 on), else the
    ``magnetometer_ga`` fields of ``sensor_combined`` (older logs), else ``sensor_mag``
    (one sensor's own reading); ``(None, None)`` when there is none."""
    vm = data.get("vehicle_magnetometer")
    if vm is not None and "magnetometer_ga[0]" in vm:
        return vm["timestamp"], [vm[f"magnetometer_ga[{i}]"] for i in range(3)]
    sc = data.get("sensor_combined")
    if sc is not None and "magnetometer_ga[0]" in sc:
        return sc["timestamp"], [sc[f"magnetometer_ga[{i}]"] for i in range(3)]
    sm = data.get("sensor_mag")
    if sm is not None and "x" in sm:
        return sm["timestamp"], [sm["x"], sm["y"], sm["z"]]
    return None, None


class ULogSource(Source):
    name = "ulog"
    kind = "events"
    live = False

    def __init__(self, path: str) -> None:
        try:
            from pyulog import ULog
        except ImportError:
            raise SourceError(
                "reading .ulg needs pyulog: pip install 'mavkin[logs]' (or pyulog)"
            ) from None
        self.path = path
        self.size = os.path.getsize(path)
        said = io.StringIO()  # pyulog prints its warnings: they must not reach stdout
        try:
            with contextlib.redirect_stdout(said):
                self._ulog = ULog(path, TOPICS)
        except Exception as exc:
            raise SourceError(f"cannot read ULog {path!r}: {exc}") from None
        self._warnings = [w for w in said.getvalue().splitlines() if w.strip()][:10]
        self._extent = ulog_extent(path)
        self._closed = threading.Event()
        self._done = 0
        self._total = 1

    def records(self) -> dict[str, int]:
        """Rows read by topic (pyulog reads the topics mavkin uses: TOPICS)."""
        rows = {}
        for d in self._ulog.data_list:
            name = d.name if d.multi_id == 0 else f"{d.name}[{d.multi_id}]"
            rows[name] = len(d.data["timestamp"])
        return dict(sorted(rows.items(), key=lambda kv: -kv[1]))

    def damage(self) -> dict | None:
        end, bad = self._extent
        corrupt = self._ulog.file_corruption or bad is not None
        if end >= self.size and not corrupt:
            return None
        out: dict = {"size": self.size}
        if bad is not None:
            out["stopped_at"] = bad
            out["reason"] = f"corrupt data at byte {bad}: pyulog skips what follows"
        elif end < self.size:
            out["stopped_at"] = end
            out["reason"] = f"the last {self.size - end} bytes are not a whole message"
        else:
            out["reason"] = "pyulog found corrupt data"
        if self._warnings:
            out["warnings"] = self._warnings
        return out

    def _streams(self):
        data = {d.name: d.data for d in self._ulog.data_list if d.multi_id == 0}
        streams = []
        sc = data.get("sensor_combined")
        mag_t, mg = _magnetometer(data)
        if sc is not None:
            g = [sc[f"gyro_rad[{i}]"] for i in range(3)]
            a = [sc[f"accelerometer_m_s2[{i}]"] for i in range(3)]

            def imu():
                j = -1
                for i, ts in enumerate(sc["timestamp"]):
                    m = None
                    if mg is not None:
                        while j + 1 < len(mag_t) and mag_t[j + 1] <= ts:
                            j += 1
                        if j >= 0:
                            m = (float(mg[0][j]), float(mg[1][j]), float(mg[2][j]))
                    t = int(ts) * 1e-6  # a float: numpy scalars are slow per sample
                    yield (
                        t,
                        ImuSample(
                            SYSID,
                            COMPID,
                            t,
                            t,
                            (float(g[0][i]), float(g[1][i]), float(g[2][i])),
                            (float(a[0][i]), float(a[1][i]), float(a[2][i])),
                            m,
                            0,
                            "sensor_combined",
                        ),
                    )

            streams.append(imu())
        va = data.get("vehicle_attitude")
        if va is not None:

            def att():
                q = [va[f"q[{i}]"] for i in range(4)]
                for i, ts in enumerate(va["timestamp"]):
                    w, x, y, z = (float(q[k][i]) for k in range(4))
                    roll, pitch, yaw = quat_to_attitude(w, x, y, z)
                    t = int(ts) * 1e-6  # a float: numpy scalars are slow per sample
                    yield (
                        t,
                        AttitudeReport(
                            SYSID,
                            COMPID,
                            t,
                            t,
                            roll,
                            pitch,
                            yaw,
                            (0.0, 0.0, 0.0),
                            (w, x, y, z),
                            "vehicle_attitude",
                        ),
                    )

            streams.append(att())
        gp = data.get("vehicle_gps_position", data.get("sensor_gps"))
        if gp is not None:

            def gps():
                lat_deg = _col(gp, "latitude_deg")
                lon_deg = _col(gp, "longitude_deg")
                lat_e7, lon_e7 = _col(gp, "lat"), _col(gp, "lon")
                alt_m = _col(gp, "altitude_msl_m")
                alt_mm = _col(gp, "alt")
                vn, ve, vd = _col(gp, "vel_n_m_s"), _col(gp, "vel_e_m_s"), _col(gp, "vel_d_m_s")
                fix = _col(gp, "fix_type")
                sats = _col(gp, "satellites_used")
                for i, ts in enumerate(gp["timestamp"]):
                    lat = float(lat_deg[i]) if lat_deg is not None else float(lat_e7[i]) * 1e-7
                    lon = float(lon_deg[i]) if lon_deg is not None else float(lon_e7[i]) * 1e-7
                    alt = float(alt_m[i]) if alt_m is not None else float(alt_mm[i]) * 1e-3
                    v = (float(vn[i]), float(ve[i]), float(vd[i])) if vn is not None else None
                    gs = math.hypot(v[0], v[1]) if v else None
                    t = int(ts) * 1e-6  # a float: numpy scalars are slow per sample
                    yield (
                        t,
                        GpsFix(
                            SYSID,
                            COMPID,
                            t,
                            t,
                            math.radians(lat),
                            math.radians(lon),
                            alt,
                            v,
                            gs,
                            math.atan2(v[1], v[0]) if v and gs > 0.5 else None,
                            int(fix[i]) if fix is not None else 3,
                            None,
                            None,
                            int(sats[i]) if sats is not None else None,
                            "vehicle_gps_position",
                            t,
                        ),
                    )

            streams.append(gps())
        logged = sorted(self._ulog.logged_messages, key=lambda m: m.timestamp)
        if logged:

            def messages():
                # the log level is an ASCII digit, '0' emergency .. '7' debug, as MAV_SEVERITY
                for m in logged:
                    t = int(m.timestamp) * 1e-6
                    severity = min(7, max(0, int(m.log_level) - 48))
                    text = str(m.message).rstrip()
                    yield t, StatusText(SYSID, COMPID, t, t, severity, text)

            streams.append(messages())
        self._total = sum(len(d["timestamp"]) for d in data.values()) + len(logged)
        return streams

    def vehicle_type(self) -> int:
        """MAV_TYPE of the vehicle, from the log's MAV_TYPE parameter (0: not there)."""
        v = self._ulog.initial_parameters.get("MAV_TYPE")
        try:
            return int(v) if v is not None and 0 <= int(v) < 256 else 0
        except (TypeError, ValueError):
            return 0

    def events(self) -> Iterator[Event]:
        # MAV_AUTOPILOT_PX4 (12), and the type the log's parameters say
        yield Heartbeat(SYSID, COMPID, 0.0, 0.0, self.vehicle_type(), 12, 0, 0, 0, 3)
        for _, ev in heapq.merge(*self._streams(), key=lambda x: x[0]):
            if self._closed.is_set():
                return
            self._done += 1
            yield ev

    def progress(self) -> tuple[float, float]:
        return float(self._done), float(self._total)

    def close(self) -> None:
        self._closed.set()

"""PX4 ULog files (``.ulg``), read with pyulog and mapped onto the same events:
sensor_combined (+ vehicle_magnetometer) -> ImuSample, vehicle_attitude ->
AttitudeReport, vehicle_gps_position -> GpsFix; for the flight summary,
vehicle_status -> FlightMode (at each change), battery_status -> Battery, the info's
``ver_sw_release`` -> Firmware, logged messages -> StatusText. Times from
``timestamp`` (us)."""

from __future__ import annotations

import contextlib
import heapq
import io
import math
import os
import threading
from collections.abc import Iterator

from mavkin.events import (
    AttitudeReport,
    Battery,
    EkfInnovations,
    EkfStatus,
    Event,
    Firmware,
    FlightMode,
    GpsFix,
    Heartbeat,
    ImuSample,
    StatusText,
)
from mavkin.kinematics.scalar import quat_to_attitude
from mavkin.mavlink.quirks import firmware_version
from mavkin.sources.base import Source, SourceError
from mavkin.sources.ulog_extent import ReadUpTo, junk_after, ulog_extent

SYSID, COMPID = 1, 1
TOPICS = [
    "sensor_combined",
    "vehicle_attitude",
    "vehicle_gps_position",
    "sensor_gps",
    "vehicle_magnetometer",
    "sensor_mag",  # one sensor's own reading, in its own frame: the last fall-back
    "vehicle_status",
    "battery_status",
    "estimator_status",
    "estimator_innovations",
    "ekf2_innovations",  # PX4 1.10 and before: the same innovations under older names
]
# vehicle_status.nav_state (PX4's vehicle_status.msg), named as pymavlink names PX4's
# modes where it has the name
NAV_STATES = {
    0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "MISSION", 4: "LOITER", 5: "RTL",
    6: "POSITION_SLOW", 10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD",
    15: "STABILIZED", 17: "TAKEOFF", 18: "LAND", 19: "FOLLOWME", 20: "PRECLAND", 21: "ORBIT",
    22: "VTOL_TAKEOFF",
}  # fmt: skip
ARMING_STATE_ARMED = 2  # vehicle_status.arming_state
# estimator_status.solution_status_flags are MAVLink's ESTIMATOR_STATUS_FLAGS (what PX4
# sends as ESTIMATOR_STATUS.flags); bits 0-9 are EKF_STATUS_FLAGS' too, and its GPS
# glitch (1024) is EKF_STATUS_FLAGS' 32768
PX4_GPS_GLITCH, EKF_GPS_GLITCHING = 1024, 32768


def _facts(data: dict) -> list:
    """The flight summary's streams: vehicle_status at each change of mode or arming,
    EKF2's estimator_status (its test ratios and solution flags, as PX4 sends them in
    ESTIMATOR_STATUS) and battery_status as they are logged; each ``(t, event)`` in time
    order."""
    out = []
    vs = data.get("vehicle_status")
    if vs is not None and "nav_state" in vs and "arming_state" in vs:

        def status():
            last = None
            for ts, nav, arming in zip(vs["timestamp"], vs["nav_state"], vs["arming_state"],
                                       strict=True):  # fmt: skip
                now = (int(nav), int(arming) == ARMING_STATE_ARMED)
                if now != last:
                    last, t = now, int(ts) * 1e-6
                    name = NAV_STATES.get(now[0], f"nav_state {now[0]}")
                    yield t, FlightMode(SYSID, COMPID, t, t, now[0], name, now[1])

        out.append(status())
    es = data.get("estimator_status")
    if es is not None and "vel_test_ratio" in es:

        def ekf():
            mag = _col(es, "hdg_test_ratio", "mag_test_ratio")
            cols = [es["vel_test_ratio"], es["pos_test_ratio"], es["hgt_test_ratio"], mag,
                    _col(es, "hagl_test_ratio")]  # fmt: skip
            flags = _col(es, "solution_status_flags")
            for i, ts in enumerate(es["timestamp"]):
                f = int(flags[i]) if flags is not None else 0
                f = (f & 0x3FF) | (EKF_GPS_GLITCHING if f & PX4_GPS_GLITCH else 0)
                vel, hor, ver, mg, hagl = (0.0 if c is None else float(c[i]) for c in cols)
                t = int(ts) * 1e-6
                yield t, EkfStatus(SYSID, COMPID, t, t, f, vel, hor, ver, mg, hagl)

        out.append(ekf())
    ei = data.get("estimator_innovations", data.get("ekf2_innovations"))
    if ei is not None:
        out.append(_innovations(ei))
    bs = data.get("battery_status")
    if bs is not None and "voltage_v" in bs:

        def battery():
            cols = [_col(bs, n) for n in ("voltage_v", "current_a", "discharged_mah", "remaining")]
            for i, ts in enumerate(bs["timestamp"]):
                v, a, mah, rem = (None if c is None else float(c[i]) for c in cols)
                if v is None or not v > 0:  # 0: no battery monitor
                    continue
                t = int(ts) * 1e-6
                yield t, Battery(
                    SYSID, COMPID, t, t, v, a if a is not None and a >= 0 else None,
                    mah if mah is not None and mah >= 0 else None,
                    100.0 * rem if rem is not None and 0 <= rem <= 1 else None,
                )  # fmt: skip

        out.append(battery())
    return out


# the innovations' fields, estimator_innovations' names (PX4's EstimatorInnovations.msg, 1.11
# on) first, then ekf2_innovations' (ekf2_innovations.msg, 1.10 and before, where velocity
# and position are one vel_pos_innov[6]): GPS velocity north, east, down (m/s), position
# (m), the magnetometer's axes (gauss), the heading (rad)
INNOVATION_FIELDS = (
    ("gps_hvel[0]", "vel_pos_innov[0]"), ("gps_hvel[1]", "vel_pos_innov[1]"),
    ("gps_vvel", "vel_pos_innov[2]"), ("gps_hpos[0]", "vel_pos_innov[3]"),
    ("gps_hpos[1]", "vel_pos_innov[4]"), ("gps_vpos", "vel_pos_innov[5]"),
    ("mag_field[0]", "mag_innov[0]"), ("mag_field[1]", "mag_innov[1]"),
    ("mag_field[2]", "mag_innov[2]"), ("heading", "heading_innov"),
)  # fmt: skip


def _innovations(ei: dict):
    """estimator_innovations as EkfInnovations, ``(t, event)`` in time order; a field the
    log lacks is NaN."""
    nan = [math.nan] * len(ei["timestamp"])
    cols = [(c if (c := _col(ei, *names)) is not None else nan) for names in INNOVATION_FIELDS]
    for i, ts in enumerate(ei["timestamp"]):
        v = [float(c[i]) for c in cols]
        t = int(ts) * 1e-6
        yield t, EkfInnovations(SYSID, COMPID, t, t, tuple(v[0:3]), tuple(v[3:6]),
                                tuple(v[6:9]), v[9])  # fmt: skip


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
        self._extent = end, bad = ulog_extent(path)
        self._cut = bad is not None and junk_after(path, bad)
        try:
            with contextlib.redirect_stdout(said):
                log = io.BufferedReader(ReadUpTo(path, bad), 1 << 16) if self._cut else path
                self._ulog = ULog(log, TOPICS)
        except Exception as exc:
            raise SourceError(f"cannot read ULog {path!r}: {exc}") from None
        self._warnings = [w for w in said.getvalue().splitlines() if w.strip()][:10]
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
        if bad is not None and self._cut:
            out["stopped_at"] = bad
            out["skipped_bytes"] = self.size - bad
            out["reason"] = (
                f"corrupt data at byte {bad} and no sync sequence after it: the last "
                f"{self.size - bad} bytes cannot be read"
            )
        elif bad is not None:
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
                hdop = _col(gp, "hdop")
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
                            float(hdop[i]) if hdop is not None else None,
                        ),
                    )

            streams.append(gps())
        streams.extend(_facts(data))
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

    def firmware(self) -> str | None:
        """The firmware's version from the log's info (``ver_sw_release``, laid out as
        AUTOPILOT_VERSION's ``flight_sw_version``), e.g. "1.15.0-dev"."""
        v = self._ulog.msg_info_dict.get("ver_sw_release")
        if not isinstance(v, int) or not v:
            return None
        (major, minor, patch), kind = firmware_version(v)
        return f"{major}.{minor}.{patch}" + ("" if kind == "official" else f"-{kind}")

    def events(self) -> Iterator[Event]:
        # MAV_AUTOPILOT_PX4 (12), and the type the log's parameters say
        yield Heartbeat(SYSID, COMPID, 0.0, 0.0, self.vehicle_type(), 12, 0, 0, 0, 3)
        firmware = self.firmware()
        if firmware is not None:
            yield Firmware(SYSID, COMPID, 0.0, 0.0, firmware)
        for _, ev in heapq.merge(*self._streams(), key=lambda x: x[0]):
            if self._closed.is_set():
                return
            self._done += 1
            yield ev

    def progress(self) -> tuple[float, float]:
        return float(self._done), float(self._total)

    def close(self) -> None:
        self._closed.set()

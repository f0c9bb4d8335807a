"""What one vehicle's stream says about its own health, kept for the diagnosis of alerts.

Two kinds of record, all in session time (s) and all bounded:

- the autopilot's *messages*: every STATUSTEXT, and a line for each change of its EKF
  status flags and sensor health bits (:class:`Message`, the timeline the API, the report
  and ``analyze --json`` show);
- *measures* kept as one bucket a second (the worst value of that second): VIBRATION
  levels and clipping counts, EKF innovation ratios, GPS fix quality and position jumps,
  and our own diagnostics (accelerometer noise, reference weight, magnetometer field
  strength), and the runs of repeated IMU samples (a stuck sensor).

:mod:`mavkin.vehicle.diagnosis` reads them over an alert's span.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from mavkin.events import (
    EkfInnovations,
    EkfStatus,
    GpsFix,
    SensorHealth,
    StatusText,
    VibrationReport,
)
from mavkin.vehicle.autopilot_health import innovation_sizes

MESSAGES_KEPT = 500
SECONDS_KEPT = 1800  # one bucket a second: half an hour of measures
STUCK_MIN_SAMPLES = 10  # this many identical IMU samples in a row is a stuck sensor
TURNING_RAD_S = 0.05  # the autopilot's body rate (any axis) that says the vehicle turns
TILT_AGREES_RAD = math.radians(3.0)  # our roll and pitch this close to the autopilot's
GPS_JUMP_M = 10.0  # a fix this far from where the last one and its velocity put it

# MAV_SYS_STATUS_SENSOR bits the diagnosis reads, and EKF_STATUS_FLAGS
SENSOR_NAMES = {1: "gyro", 2: "accelerometer", 4: "magnetometer", 32: "GPS", 2097152: "AHRS"}
EKF_FLAG_NAMES = {
    1: "attitude", 2: "horizontal velocity", 4: "vertical velocity",
    8: "relative horizontal position", 16: "absolute horizontal position",
    32: "absolute vertical position", 1024: "uninitialised", 32768: "GPS glitch",
}  # fmt: skip
EKF_GPS_GLITCHING = 32768
EKF_UNINITIALIZED = 1024


@dataclass(slots=True)
class Message:
    """One line of the autopilot's timeline: ``t_s`` session time, ``source`` the message
    it came from (STATUSTEXT, EKF_STATUS_REPORT, SYS_STATUS), ``severity`` MAV_SEVERITY."""

    t_s: float
    source: str
    severity: int
    text: str

    def as_dict(self) -> dict:
        return {
            "t_s": round(self.t_s, 3),
            "source": self.source,
            "severity": self.severity,
            "text": self.text,
        }


class Buckets:
    """A measure kept as its worst (largest) values per whole second, for ``SECONDS_KEPT``."""

    __slots__ = ("rows",)

    def __init__(self) -> None:
        self.rows: deque[list] = deque(maxlen=SECONDS_KEPT)

    def add(self, ts: float, *values: float) -> None:
        sec = math.floor(ts)
        rows = self.rows
        if rows and rows[-1][0] == sec:
            row = rows[-1]
            for i, v in enumerate(values, 1):
                if v > row[i]:
                    row[i] = v
        elif not rows or sec > rows[-1][0]:
            rows.append([sec, *values])

    def between(self, t0: float, t1: float) -> list[list]:
        return [r for r in self.rows if t0 - 1.0 < r[0] <= t1]


class Evidence:
    """Per vehicle: the autopilot's messages and the measures of its and our health."""

    def __init__(self) -> None:
        self.messages: deque[Message] = deque(maxlen=MESSAGES_KEPT)
        self.messages_total = 0
        self.vibration = Buckets()  # (max level m/s^2, clips since boot, summed)
        self.ekf = Buckets()  # (velocity, pos_horiz, pos_vert, compass ratios)
        self.innovations = Buckets()  # the EKF's, as autopilot_health.INNOVATIONS
        self.gps = Buckets()  # (jump m, h_acc m, -satellites): worst is largest
        # (accel noise m/s^2, 1 - reference weight, |mag| deviation, inclination's deg)
        self.own = Buckets()
        self.stuck: deque[list] = deque(maxlen=200)  # [start ts, end ts, samples]
        self.imu_source: str | None = None
        self._ekf_flags: int | None = None
        self._health: int | None = None
        self._last_imu: tuple | None = None
        self._run = 0
        self._run_start = 0.0
        self._run_turning = False
        self._run_logged = False
        self._mag_ref: float | None = None
        self._dip_ref = 0.0
        self._fix_prev: tuple | None = None  # (ts, n, e, vn, ve)

    # ------------------------------------------------------------ the autopilot

    def ekf_ratios(self, ts: float, fresh_s: float = 5.0) -> tuple[float, float] | None:
        """The autopilot EKF's latest (velocity, compass) innovation test ratios
        (EKF_STATUS_REPORT, DataFlash XKF4 / NKF4 / EKF4), the worst of their second, if reported within
        ``fresh_s`` of session time ``ts``; else None."""
        rows = self.ekf.rows
        if not rows or ts - rows[-1][0] > fresh_s:
            return None
        return rows[-1][1], rows[-1][4]

    def take(self, ev, ts: float) -> Message | None:
        """An autopilot report at session time ``ts``; returns the timeline line it made."""
        if isinstance(ev, StatusText):
            text = ev.text if ev.complete else ev.text + " (incomplete)"
            return self._message(ts, "STATUSTEXT", ev.severity, text)
        if isinstance(ev, VibrationReport):
            self.vibration.add(ts, max(ev.levels), float(sum(ev.clipping)))
        elif isinstance(ev, EkfStatus):
            self.ekf.add(ts, ev.velocity, ev.pos_horiz, ev.pos_vert, ev.compass)
            return self._ekf_flags_change(ev.flags, ts)
        elif isinstance(ev, EkfInnovations):
            self.innovations.add(ts, *innovation_sizes(ev))
        elif isinstance(ev, SensorHealth):
            return self._health_change(ev, ts)
        return None

    def _message(self, ts: float, source: str, severity: int, text: str) -> Message:
        m = Message(ts, source, severity, text)
        self.messages.append(m)
        self.messages_total += 1
        return m

    def _ekf_flags_change(self, flags: int, ts: float) -> Message | None:
        old, self._ekf_flags = self._ekf_flags, flags
        if old is None or old == flags:
            return None
        gained = [n for b, n in EKF_FLAG_NAMES.items() if flags & b and not old & b]
        lost = [n for b, n in EKF_FLAG_NAMES.items() if old & b and not flags & b]
        parts = [f"+{n}" for n in gained] + [f"-{n}" for n in lost]
        if not parts:
            return None
        bad = flags & ~old & (EKF_GPS_GLITCHING | EKF_UNINITIALIZED)
        return self._message(ts, "EKF_STATUS_REPORT", 4 if bad else 6, "EKF " + ", ".join(parts))

    def _health_change(self, ev: SensorHealth, ts: float) -> Message | None:
        watched = ev.present & ev.enabled
        bad = 0
        for bit in SENSOR_NAMES:
            if watched & bit and not ev.health & bit:
                bad |= bit
        old, self._health = self._health, bad
        if old is None and not bad or old == bad:
            return None
        now = [SENSOR_NAMES[b] for b in SENSOR_NAMES if bad & b]
        back = [SENSOR_NAMES[b] for b in SENSOR_NAMES if (old or 0) & b and not bad & b]
        text = "; ".join(
            p for p in (f"unhealthy: {', '.join(now)}" if now else "",
                        f"healthy again: {', '.join(back)}" if back else "") if p
        )  # fmt: skip
        return self._message(ts, "SYS_STATUS", 3 if now else 6, text)

    def unhealthy_between(self, t0: float, t1: float) -> list[tuple[float, str]]:
        """SYS_STATUS lines that named an unhealthy sensor in ``[t0, t1]``."""
        return [
            (m.t_s, m.text)
            for m in self.messages
            if m.source == "SYS_STATUS" and t0 <= m.t_s <= t1 and "unhealthy" in m.text
        ]

    # ------------------------------------------------------------------ ours

    def imu(self, ts: float, source: str, gyro, accel, mag, diag, turning: bool,
            tilt_agrees: bool = False) -> None:  # fmt: skip
        """Every IMU sample that feeds our filter, after the filter's update (``diag``);
        ``turning``: the autopilot reports the vehicle rotating (its body rates);
        ``tilt_agrees``: its roll and pitch are within ``TILT_AGREES_RAD`` of ours, so the
        field's inclination measured with ours says something of the compass."""
        self.imu_source = source
        sample = (gyro, accel)
        if sample == self._last_imu:
            self._run += 1
            self._run_turning = self._run_turning or turning
            # a still vehicle's IMU may repeat itself (a simulator's has no noise at rest);
            # one that repeats itself while the autopilot sees it turn is stuck
            if self._run >= STUCK_MIN_SAMPLES and self._run_turning:
                if self._run_logged:
                    self.stuck[-1][1] = ts
                    self.stuck[-1][2] = self._run + 1
                else:
                    self.stuck.append([self._run_start, ts, self._run + 1])
                    self._run_logged = True
        else:
            self._run = 0
            self._run_start = ts
            self._run_turning = turning
            self._run_logged = False
            self._last_imu = sample
        # the filter's compass guard measures the field's strength and inclination
        # against their usual values
        dev = diag.mag_deviation if mag is not None else 0.0
        dip = math.degrees(diag.mag_dip_deviation) if mag is not None and tilt_agrees else 0.0
        self._mag_ref = diag.mag_norm
        self._dip_ref = math.degrees(diag.mag_dip)
        self.own.add(ts, diag.accel_noise, 1.0 - diag.accel_weight, dev, dip)

    def mag_reference(self) -> float | None:
        """The usual field strength (gauss), as the filter's compass guard learnt it."""
        return self._mag_ref

    def dip_reference(self) -> float:
        """The usual inclination of the field (deg, positive down), as the guard learnt it."""
        return self._dip_ref

    def fix(self, ts: float, ev: GpsFix, ned) -> None:
        """A new GPS fix at ``ned`` (m about home): its quality and any position jump."""
        vn, ve = (ev.vel_ned[0], ev.vel_ned[1]) if ev.vel_ned is not None else (0.0, 0.0)
        jump = 0.0
        p = self._fix_prev
        if p is not None and 0 < ts - p[0] <= 2.0:
            dt = ts - p[0]
            pn = p[1] + 0.5 * (p[3] + vn) * dt
            pe = p[2] + 0.5 * (p[4] + ve) * dt
            jump = math.hypot(ned[0] - pn, ned[1] - pe)
        self._fix_prev = (ts, ned[0], ned[1], vn, ve)
        sats = ev.satellites if ev.satellites is not None else 99
        self.gps.add(ts, jump, ev.h_acc or 0.0, -float(sats))

    def reset(self) -> None:
        """A reboot: the runs and references of the old segment mean nothing now."""
        self._last_imu = None
        self._run = 0
        self._fix_prev = None
        self._ekf_flags = None
        self._health = None

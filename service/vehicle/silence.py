"""Silence alerts: the autopilot's attitude stops while the IMU flows, or the reverse;
no GPS report with a 3-D fix for a while once there has been one.

A stream is silent when nothing of it came for the threshold (``silence_s``,
``gps_silence_s``) or for ``PERIODS`` of its own usual interval, whichever is longer: a
stream that comes every 2 s by design (a slow telemetry link) is not silent between
two reports. A stream that never came is never silent."""

from __future__ import annotations

from mavkin.vehicle.divergence import DivergenceMonitor

AP_MISSING = "autopilot_attitude_missing"
IMU_MISSING = "imu_missing"
GPS_MISSING = "gps_missing"
GPS_IMPOSSIBLE = "gps_impossible"  # fixes dropped as no vehicle could be there (vehicle.gps)
PERIODS = 3.0  # silent: this many of the stream's usual intervals with nothing
GAP_WEIGHT = 0.1  # of each new interval in the usual one (a running mean)


class Cadence:
    """A stream's usual interval (s), a running mean of the intervals between its
    reports (a gap much longer than it, a silence, does not teach it), and ``after``:
    how long without a report makes the stream silent, never under ``floor``."""

    __slots__ = ("after", "floor", "last", "usual")

    def __init__(self, floor: float) -> None:
        self.floor = self.after = floor
        self.last: float | None = None
        self.usual: float | None = None

    def seen(self, t: float) -> None:
        last, self.last = self.last, t
        if last is None or t <= last:
            return
        dt = t - last
        u = self.usual
        if u is None:
            u = dt
        elif dt < PERIODS * u:
            u += GAP_WEIGHT * (dt - u)
        else:
            return
        self.usual = u
        self.after = max(self.floor, PERIODS * u)


class SilenceWatch:
    """Raises and clears silence alerts on the vehicle's alert monitor.

    Each method returns the ``(state, alert)`` pairs that changed.
    """

    def __init__(self, alerts: DivergenceMonitor, silence_s: float, gps_silence_s: float) -> None:
        self.alerts = alerts
        self.silence_s = silence_s
        self.gps_silence_s = gps_silence_s
        self.reset()

    def reset(self) -> None:
        self.last_attitude_t: float | None = None
        self.last_gps_t: float | None = None
        # the IMU comes at 10 Hz or more wherever it is used: its floor is enough
        self.attitude_cadence = Cadence(self.silence_s)
        self.gps_cadence = Cadence(self.gps_silence_s)

    def imu(self, t: float, ts: float) -> list:
        """An IMU sample at vehicle time ``t`` (session time ``ts``)."""
        out = []
        last = self.last_attitude_t
        if last is not None and t - last > self.attitude_cadence.after:
            a = self.alerts.raise_silence(AP_MISSING, ts, ts - (t - last))
            if a:
                out.append(a)
        last = self.last_gps_t
        if last is not None and t - last > self.gps_cadence.after:
            a = self.alerts.raise_silence(GPS_MISSING, ts, ts - (t - last))
            if a:
                out.append(a)
        return out

    def gps(self, t: float, ts: float) -> list:
        """A GPS report with a 3-D fix at vehicle time ``t``."""
        self.last_gps_t = t
        self.gps_cadence.seen(t)
        a = (
            self.alerts.clear_silence(GPS_MISSING, ts)
            if GPS_MISSING in self.alerts.active
            else None
        )
        return [a] if a else []

    def attitude(self, t: float, ts: float, t_imu: float | None) -> list:
        """An autopilot attitude report at ``t``; ``t_imu`` is the last IMU sample's time."""
        out = []
        active = self.alerts.active
        if AP_MISSING in active:
            a = self.alerts.clear_silence(AP_MISSING, ts)
            if a:
                out.append(a)
        if t_imu is not None and t - t_imu > self.silence_s:
            a = self.alerts.raise_silence(IMU_MISSING, ts, ts - (t - t_imu))
            if a:
                out.append(a)
        elif IMU_MISSING in active:
            a = self.alerts.clear_silence(IMU_MISSING, ts)
            if a:
                out.append(a)
        self.last_attitude_t = t
        self.attitude_cadence.seen(t)
        return out

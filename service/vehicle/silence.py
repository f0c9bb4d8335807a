"""Silence alerts: the autopilot's attitude stops while the IMU flows, or the reverse."""

from __future__ import annotations

from mavkin.vehicle.compare import DivergenceMonitor

AP_MISSING = "autopilot_attitude_missing"
IMU_MISSING = "imu_missing"


class SilenceWatch:
    """Raises and clears silence alerts on the vehicle's alert monitor.

    Each method returns the ``(state, alert)`` pairs that changed.
    """

    def __init__(self, alerts: DivergenceMonitor, silence_s: float) -> None:
        self.alerts = alerts
        self.silence_s = silence_s
        self.reset()

    def reset(self) -> None:
        self.last_attitude_t: float | None = None

    def imu(self, t: float, ts: float) -> list:
        """An IMU sample at vehicle time ``t`` (session time ``ts``)."""
        last = self.last_attitude_t
        if last is not None and t - last > self.silence_s:
            a = self.alerts.raise_silence(AP_MISSING, ts, ts - (t - last))
            return [a] if a else []
        return []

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
        return out

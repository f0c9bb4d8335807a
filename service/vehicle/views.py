"""What a vehicle's pipeline reports: read-only views of its parts, the alerts and
estimates as updates, the 1 Hz status and the running scores. A part of
:class:`~mavkin.vehicle.pipeline.VehiclePipeline`, whose state these methods read."""

from __future__ import annotations

import math

from mavkin.events import AttitudeReport, GpsFix, ImuSample, Truth
from mavkin.vehicle.diagnosis import diagnose
from mavkin.vehicle.status import vehicle_metrics, vehicle_status
from mavkin.vehicle.updates import (
    AlertUpdate,
    EstimateUpdate,
    StatusUpdate,
)


class PipelineViews:
    """Read-only views and reports (a mixin of the pipeline)."""

    def session_time(self) -> float:
        """Seconds since this vehicle's first message, across reboots (segments)."""
        return self.clock.now

    @property
    def t_imu(self) -> float | None:
        """Vehicle time (s) of the last IMU sample used."""
        return self.imu.t

    @property
    def imu_source(self) -> str | None:
        """The IMU message feeding the estimators (e.g. RAW_IMU)."""
        return self.imu.source

    @property
    def imu_rate_hz(self) -> float:
        return self.imu.rate_hz

    @property
    def last_gps(self) -> GpsFix | None:
        """The last new GPS fix used (not one hidden by a GPS-outage drill)."""
        return self.gps.last

    @property
    def autopilot(self) -> AttitudeReport | None:
        """The autopilot's latest attitude report (the stream we compare with)."""
        return self.vs_autopilot.latest

    @property
    def truth(self) -> Truth | None:
        return self.vs_truth.latest

    @property
    def segment(self) -> int:
        return self.clock.segment

    @property
    def reboots(self) -> int:
        return self.clock.reboots

    @property
    def segments(self):
        return self.clock.segments

    @property
    def declination_source(self) -> str | None:
        return self.heading.source

    def _second_opinion(self, i: int, err) -> dict:
        return self.onboard.second_opinion(i, err, self.imu.t)

    def _sigmas(self):
        """(ours, the autopilot's) 1-sigma roll, pitch, yaw (deg) for the alert thresholds:
        ours from our estimator (None without a covariance), the autopilot's EKF's as
        settings say, scaled by its innovation test ratios (0.5, ArduPilot's warning
        level, doubles it)."""
        own = self.filter.sigma()
        if own is None:
            return None, None
        base = self.settings.alerts.autopilot_sigma_deg
        ratios = self.evidence.ekf_ratios(self.clock.now)
        kv, kc = (
            (1.0, 1.0) if ratios is None else (max(1.0, 2.0 * ratios[0]), max(1.0, 2.0 * ratios[1]))
        )
        theirs = (base[0] * kv, base[1] * kv, base[2] * kc)
        return tuple(math.degrees(v) for v in own), theirs

    def _explain(self, alert: dict, t: float) -> dict:
        return diagnose(
            alert, self.evidence, t, self.settings.diagnosis, self.alerts.active.values()
        )

    def _alert_update(self, a) -> AlertUpdate:
        state, alert = a
        return AlertUpdate(self.imu.t, self.clock.last_t_host, state, alert)

    def estimate_update(self, ev: ImuSample) -> EstimateUpdate:
        f = self.filter
        r, p, y = self.own_euler
        return EstimateUpdate(
            ev.t, ev.t_host, tuple(self.own_q), r, p, y, ev.gyro, tuple(f.bias),
            f.diag.accel_ignored, f.diag.heading_source,
        )  # fmt: skip

    def alerts_held(self) -> str | None:
        """Why divergence alerts are held now, in words, or None when they are armed."""
        reason = self.attitude_validity()
        if reason is not None:
            return reason
        f = self.filter
        if not f.diag.aligned:
            return "our filter is not aligned yet"
        if f.diag.initialising:
            return "our filter is initialising (the first seconds after alignment)"
        if self.heading.learning:
            return "our heading reference is being learnt from the autopilot"
        return None

    def attitude_validity(self) -> str | None:
        """None when the attitude comparison means something, else the reason."""
        return self.imu.unusable_reason(self.settings.min_imu_rate_hz)

    def stale_samples(self) -> dict[str, int]:
        """Samples dropped as stale (duplicated, reordered), by event type."""
        out = dict(self.order.stale)
        if self.gps.late:
            out["GpsFix"] = out.get("GpsFix", 0) + self.gps.late
        return out

    def status_update(self) -> StatusUpdate:
        """The 1 Hz snapshot: status and the running scores (so that a remote view has both)."""
        extra = {"metrics": self.metrics()}
        if self._link_report is not None:
            extra["link_stats"] = self._link_report()
        return StatusUpdate(self.imu.t, self.clock.last_t_host, {**self.status(), **extra})

    def metrics(self) -> dict:
        """Running error statistics (deg) and dead-reckoning scores (m) so far."""
        return vehicle_metrics(self)

    def status(self) -> dict:
        """Link, IMU, filter and propagator health, active alerts and thresholds."""
        return vehicle_status(self)

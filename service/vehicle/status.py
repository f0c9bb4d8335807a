"""What a vehicle pipeline reports about itself: status and running metrics (the 1 Hz
snapshot that the API, the dashboard and zenoh show)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mavkin.vehicle.pipeline import VehiclePipeline

RECENT_ALERTS = 100  # alerts in the 1 Hz metrics


def accel_bias_summary(diag) -> dict:
    """The accelerometer's bias as the filter learnt it (:mod:`mavkin.kinematics.accelbias`),
    body FRD, m/s^2: ``estimate`` and its 1-sigma ``sigma`` (None until learning starts,
    once the filter has settled and the GPS delay is chosen), what is ``applied``
    (subtracted from the accelerometer), and what became of the velocity matches
    (``fixes``: used, outliers, carried through fast turns; times it lost track)."""
    r4 = lambda v: None if v is None else [round(x, 4) for x in v]  # noqa: E731
    return {
        "estimate_mps2": r4(diag.accel_bias),
        "sigma_mps2": r4(diag.accel_bias_sigma),
        "applied_mps2": r4(diag.accel_bias_applied),
        "fixes": dict(diag.accel_bias_fixes),
    }


def vehicle_metrics(p: VehiclePipeline) -> dict:
    """Running error statistics (deg) and dead-reckoning scores (m) so far."""
    dist = p.gps.distance
    return {
        "vs_autopilot": p.vs_autopilot.own.summary(),
        "vs_truth": p.vs_truth.own.summary(),
        "autopilot_vs_truth": p.vs_truth.autopilot.summary(),
        "vs_onboard_dcm": p.onboard.vs_ours.own.summary(),
        "onboard_dcm_vs_truth": p.vs_truth.onboard.summary(),
        "gyro_only_vs_autopilot": {n: s.summary() for n, s in p.vs_autopilot.gyro.items()},
        "dead_reckoning": p.dead_reckoning.scores(dist),
        "alerts": p.alerts.all_alerts()[-RECENT_ALERTS:],  # the latest, in start order
        "alerts_total": p.alerts.closed_total + len(p.alerts.active),
    }


def vehicle_status(p: VehiclePipeline) -> dict:
    f = p.filter
    extra = f.report()  # first: it brings the filter's diagnostics up to now
    a = p.settings.alerts
    props = None
    if p.props is not None:
        props = {
            "euler321_singular": p.props.euler.singular,
            "euler321_singular_events": p.props.euler.singular_events,
            "euler321_reinits": p.props.euler.reinits,
            "mrp_switches": p.props.mrp.switches,
        }
    return {
        "t": p.imu.t, "vehicle_type": p.vehicle_type, "segment": p.clock.segment, "reboots": p.clock.reboots,
        "link": p.link_state, "stale_samples": p.stale_samples(), "gps_impossible": p.gps.impossible, "imu_source": p.imu.source, "imu_rate_hz": round(p.imu.rate_hz, 2), "imu_lag": p.imu.lag_summary(), "trim": p.trim.summary(),
        "attitude_valid": p.attitude_validity() is None, "reason": p.attitude_validity(),
        "filter": {
            "aligned": f.diag.aligned, "initialising": f.diag.initialising,
            "accel_ignored": f.diag.accel_ignored, "accel_ignored_count": f.diag.accel_ignored_count,
            "heading_source": f.diag.heading_source, "error_angle_deg": round(math.degrees(f.diag.error_angle), 4),
            "bias_dps": [round(math.degrees(b), 4) for b in f.bias], "long_gaps": f.diag.long_gaps,
            "declination_deg": round(math.degrees(f.settings.declination), 3), "declination_source": p.heading.source,
            "gps_delay_s": f.diag.gps_delay, "mag_delay_s": round(f.diag.mag_delay, 4),
            "accel_bias": accel_bias_summary(f.diag),
            "accel_spare": p.accels.name, "accel_spare_switches": p.accels.switches,
            "mag_gated": f.diag.mag_gated, "mag_gated_count": f.diag.mag_gated_count,
            "mag_rejected": f.diag.mag_rejected, "mag_rejected_count": f.diag.mag_rejected_count,
            "estimator": p.settings.estimator, **extra,
        },
        "propagators": props,
        "alerts_active": list(p.alerts.active.values()),
        "alerts_held": p.alerts_held(),
        "alert_thresholds_deg": {"roll": a.roll_deg, "pitch": a.pitch_deg, "yaw": a.yaw_deg},
        "flight": p.flight.as_dict(p.session_time()),
        "replay": p.settings.replay,
    }  # fmt: skip

"""What a vehicle pipeline scored, as the ``analyze --json`` object of one vehicle
(docs/api.md, "analyze JSON"), and the comparisons the table and the report show."""

from __future__ import annotations

import math

from mavkin.vehicle.dead_reckoning_monitor import DR_KEYS
from mavkin.vehicle.pipeline import PROPAGATORS, VehiclePipeline
from mavkin.vehicle.status import accel_bias_summary

# (label, key under "attitude") of the comparisons shown by the table and the report
COMPARISONS = (
    ("ours vs autopilot", "vs_autopilot"),
    ("ours vs truth", "vs_truth"),
    ("autopilot vs truth", "autopilot_vs_truth"),
    ("ours vs onboard DCM", "vs_onboard_dcm"),
    ("onboard DCM vs autopilot", "onboard_dcm_vs_autopilot"),
    ("onboard DCM vs truth", "onboard_dcm_vs_truth"),
    ("gyro-only vs autopilot", "gyro_only_vs_autopilot"),
    ("accel tilt vs truth", "accel_tilt_vs_truth"),
)


def vehicle_report(sysid: int, clock, pipe: VehiclePipeline) -> dict:
    """One vehicle's scores; ``clock`` is its ingestion state (autopilot, type, rates)."""
    reason = pipe.attitude_validity()
    if reason is None and pipe.autopilot is None:
        reason_ap = "no ATTITUDE or ATTITUDE_QUATERNION from the autopilot"
    else:
        reason_ap = None
    ok = reason is None

    def summ(stats):
        return stats.summary() if ok else None

    gyro = {
        name: {
            "vs_autopilot": summ(pipe.vs_autopilot.gyro[name]),
            "vs_truth": summ(pipe.vs_truth.gyro[name]),
        }
        for name in PROPAGATORS
    }
    attitude = {
        "estimator": pipe.settings.estimator,
        "vs_autopilot": summ(pipe.vs_autopilot.own),
        "vs_truth": summ(pipe.vs_truth.own),
        "autopilot_vs_truth": pipe.vs_truth.autopilot.summary(),
        # the autopilot's second estimator (AHRS2, AHRS3, DataFlash AHR2): ArduPilot's DCM
        "vs_onboard_dcm": summ(pipe.onboard.vs_ours.own),
        "onboard_dcm_vs_truth": pipe.vs_truth.onboard.summary(),
        # the autopilot's two estimators against each other: scored whether ours is or not
        "onboard_dcm_vs_autopilot": pipe.onboard.vs_autopilot.summary(),
        "gyro_only_vs_autopilot": gyro["quat"]["vs_autopilot"],
        "gyro_only": gyro,
        "accel_tilt_vs_truth": summ(pipe.vs_truth.accel_tilt),
        "angle_vs_truth": summ(pipe.vs_truth.angle),
        "gyro_only_angle_vs_truth": {n: summ(s) for n, s in pipe.vs_truth.gyro_angle.items()},
        "reason": reason or reason_ap,
        "imu_source": pipe.imu_source,
        "imu_rate_hz": round(pipe.imu_rate_hz, 3),
        "imu_lag": pipe.imu.lag_summary(),
        "trim": pipe.trim.summary(),
        "declination_deg": round(math.degrees(pipe.filter.settings.declination), 3),
        "declination_source": pipe.declination_source,
        "euler321_singular_events": pipe.euler_singular_events,
        # what our estimator learnt, where its estimate means something
        "estimator_diagnostics": pipe.filter.report() if ok else None,  # brings diag up to now
        "gps_delay_s": pipe.filter.diag.gps_delay if ok else None,
        "mag_delay_s": round(pipe.filter.diag.mag_delay, 4) if ok else None,
        "accel_bias": accel_bias_summary(pipe.filter.diag) if ok else None,
        "accel_spare": [
            {"t_s": round(t, 3), "to": name, "own_mean_g": round(g, 3)}
            for t, name, g in pipe.accel_changes
        ],
        "settled": pipe.settled.summary(),
    }
    dr_reason = None if pipe.gps.home is not None else "no 3-D GPS fix from the autopilot"
    if dr_reason is None and reason is not None:  # said once, under attitude
        dr_reason = "dead reckoning needs our own heading, which is not scored (see attitude)"
    dr_ok = dr_reason is None
    dead_reckoning = {
        **(pipe.dead_reckoning.scores(pipe.gps.distance) if dr_ok else dict.fromkeys(DR_KEYS)),
        "reason": dr_reason,
        "home": None
        if pipe.gps.home is None
        else {
            "lat": math.degrees(pipe.gps.home[0]),
            "lon": math.degrees(pipe.gps.home[1]),
            "alt": pipe.gps.home[2],
        },
    }
    segments = [dict(s) for s in pipe.segments]
    if segments and segments[-1]["end_s"] is None:
        segments[-1]["end_s"] = round(pipe.session_time(), 3)
    return {
        "sysid": sysid,
        "autopilot_compid": clock.autopilot_compid,
        "vehicle_type": clock.vehicle_type,
        # what the vehicle did, as its autopilot tells it: there whether or not we scored
        "summary": pipe.flight.as_dict(pipe.session_time()),
        # how the autopilot's own estimators fared, by what it says of them
        "autopilot_health": pipe.autopilot_health.as_dict(),
        "attitude": attitude,
        "dead_reckoning": dead_reckoning,
        "alerts": [
            {k: (round(v, 3) if isinstance(v, float) else v) for k, v in a.items()}
            for a in pipe.alerts.all_alerts()
        ],
        # the autopilot's timeline: STATUSTEXT, EKF flag and sensor health changes
        "autopilot_messages": [m.as_dict() for m in pipe.evidence.messages],
        "autopilot_messages_total": pipe.evidence.messages_total,
        "segments": segments,
        "reboots": pipe.reboots,
        "rates": {name: m.as_dict() for name, m in clock.rates.items()},
    }

"""Response models of the HTTP API about vehicles: every field named, with its unit
(OpenAPI at /docs); the service's own answers are in :mod:`.answers`.

Angles are radians unless the field name ends in ``_deg``; positions metres
(local NED about the vehicle's home, the first GPS fix); ``t`` is vehicle time
(s since boot), ``t_host`` host time (s since the UNIX epoch).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Path
from pydantic import BaseModel, ConfigDict, Field


class _Open(BaseModel):
    # payloads may carry more than the contract names; keep it, typed where named
    model_config = ConfigDict(extra="allow")


class Attitude(_Open):
    t: float | None = Field(None, description="vehicle time of the IMU sample, s")
    t_host: float | None = Field(None, description="host time, s since the epoch")
    q: list[float] = Field(description="quaternion (w, x, y, z), body FRD to NED, w >= 0")
    roll: float = Field(description="3-2-1 roll, rad")
    pitch: float = Field(description="3-2-1 pitch, rad")
    yaw: float = Field(description="3-2-1 yaw (heading from true north), rad")
    roll_deg: float | None = Field(None, description="roll, deg")
    pitch_deg: float | None = Field(None, description="pitch, deg")
    yaw_deg: float | None = Field(None, description="yaw, deg")


class Estimate(Attitude):
    rates: list[float] | None = Field(None, description="body rates p, q, r used, rad/s")
    bias: list[float] | None = Field(None, description="estimated gyro bias, rad/s")
    accel_ignored: bool | None = Field(None, description="accelerometer not trusted this sample")
    heading_source: str | None = Field(None, description="mag, gps_course, none")


class AttitudeDifference(_Open):
    t: float | None = Field(None, description="vehicle time, s")
    t_host: float | None = None
    t_session: float | None = Field(None, description="s since this vehicle's first message")
    roll_deg: float = Field(description="own minus autopilot roll, deg")
    pitch_deg: float = Field(description="own minus autopilot pitch, deg")
    yaw_deg: float = Field(description="own minus autopilot yaw, wrapped to (-180, 180], deg")


class Gps(_Open):
    t: float | None = None
    t_host: float | None = None
    lat: float = Field(description="latitude, deg")
    lon: float = Field(description="longitude, deg")
    alt: float = Field(description="altitude (MSL), m")
    ned: list[float] = Field(description="north, east, down about home, m")
    vel_ned: list[float | None] | None = Field(
        None, description="velocity NED, m/s (down may be null)"
    )
    fix_type: int = Field(description="GPS_FIX_TYPE: 3 = 3-D")
    satellites: int | None = None


class Position(_Open):
    t: float | None = None
    t_host: float | None = None
    planar: list[float] = Field(description="planar dead reckoning north, east about home, m")
    strapdown: list[float] = Field(description="strapdown north, east, down about home, m")
    outage: bool = Field(False, description="GPS hidden from the estimators (a drill)")


class Evidence(_Open):
    rule: str = Field(description="vibration, gps_glitch, compass, imu, or ekf (a symptom)")
    strength: int = Field(description="1 a hint .. 3 conclusive")
    t_s: float | None = Field(None, description="session time of the evidence, s")
    text: str


class Alert(_Open):
    axis: str = Field(
        description="roll, pitch, yaw (divergence), autopilot_attitude_missing, imu_missing, "
        "gps_missing, gps_impossible (silence), compass_refused (our estimator refuses the "
        "compass)"
    )
    start_s: float = Field(description="session time the alert started, s")
    end_s: float | None = Field(None, description="session time it ended, s; null while active")
    peak_deg: float | None = Field(None, description="largest error while active, deg")
    threshold_deg: float | None = Field(
        None,
        description="the threshold as the alert started, deg: the fixed one (floor_deg) or "
        "sigma_scale sigmas of the difference, whichever is larger",
    )
    floor_deg: float | None = Field(None, description="the fixed threshold, deg")
    our_sigma_deg: float | None = Field(
        None, description="our estimator's 1-sigma on this axis as it started, deg"
    )
    autopilot_sigma_deg: float | None = Field(
        None, description="the autopilot EKF's 1-sigma on this axis as it started, deg"
    )
    silent_s: float | None = Field(
        None,
        description="for silence and refusal alerts: how long so far, s (summed over the episode)",
    )
    count: int | None = Field(
        None,
        description="for silence and refusal alerts: the spells in this episode (spells of one "
        "kind less than 30 s apart are one alert)",
    )
    state: str | None = Field(None, description="start or end (in streams)")
    vs_onboard_dcm_deg: float | None = Field(
        None, description="as it started: ours minus the autopilot's onboard DCM on this axis"
    )
    onboard_dcm_agrees_with: str | None = Field(
        None, description="ours or autopilot: which the onboard DCM was closer to as it started"
    )
    cause: str | None = Field(
        None,
        description="why, in words (docs/estimator.md, Diagnosis), e.g. \"the autopilot's EKF is degraded by "
        'vibration"; null when the stream holds no evidence. Refined when the alert ends',
    )
    evidence: list[Evidence] = Field(default_factory=list, description="ranked, strongest first")


class AutopilotMessage(_Open):
    t_s: float = Field(description="session time, s")
    t: float | None = Field(None, description="vehicle time, s")
    source: str = Field(description="STATUSTEXT, EKF_STATUS_REPORT or SYS_STATUS")
    severity: int = Field(description="MAV_SEVERITY: 0 emergency .. 4 warning .. 7 debug")
    text: str


class ErrorSummary(_Open):
    roll_rms_deg: float
    pitch_rms_deg: float
    yaw_rms_deg: float
    samples: int
    roll_max_deg: float | None = None
    pitch_max_deg: float | None = None
    yaw_max_deg: float | None = None
    roll_recent_rms_deg: float | None = Field(None, description="RMS over the last 10 s, deg")
    pitch_recent_rms_deg: float | None = None
    yaw_recent_rms_deg: float | None = None


class DistanceSummary(_Open):
    rms_error_m: float
    max_error_m: float
    final_error_m: float
    distance_m: float = Field(description="horizontal GPS track length, m")
    fixes: int


class DeadReckoningMetrics(_Open):
    vs_gps: DistanceSummary | None = Field(None, description="planar DR over each fix interval")
    strapdown_vs_gps: DistanceSummary | None = None
    outage: dict | None = Field(
        None, description="the last GPS-outage drill: error_m after distance_m"
    )


class Metrics(_Open):
    vs_autopilot: ErrorSummary | None = None
    vs_truth: ErrorSummary | None = None
    autopilot_vs_truth: ErrorSummary | None = None
    vs_onboard_dcm: ErrorSummary | None = Field(
        None, description="ours minus the autopilot's onboard DCM (AHRS2), its second estimator"
    )
    onboard_dcm_vs_truth: ErrorSummary | None = None
    gyro_only_vs_autopilot: dict[str, ErrorSummary | None] = Field(
        default_factory=dict, description="quat, dcm, mrp, euler321: gyro integration alone"
    )
    dead_reckoning: DeadReckoningMetrics | None = None
    alerts: list[Alert] = Field(default_factory=list, description="the latest alerts, at most 100")
    alerts_total: int = 0


class AccelBias(_Open):
    estimate_mps2: list[float] | None = Field(
        None, description="m/s^2, body FRD (x forward, y right, z down); null until learning starts"
    )
    sigma_mps2: list[float] | None = Field(
        None, description="m/s^2, its 1 sigma: near the prior (0.2) on an axis not observed"
    )
    applied_mps2: list[float] = Field(
        default_factory=list, description="m/s^2, subtracted from the accelerometer"
    )
    fixes: dict[str, int] = Field(
        default_factory=dict,
        description="velocity matches used, outliers, carried through fast turns "
        "(not measured); lost_track: times our attitude error was started again",
    )


class FilterStatus(_Open):
    aligned: bool
    initialising: bool
    accel_ignored: bool
    accel_ignored_count: int
    heading_source: str | None
    error_angle_deg: float
    bias_dps: list[float] = Field(description="gyro bias, deg/s")
    long_gaps: int
    declination_deg: float
    declination_source: str | None
    gps_delay_s: float | None
    mag_delay_s: float = Field(0.0, description="s, the compass's lag behind the gyro")
    accel_bias: AccelBias | None = Field(
        None, description="the accelerometer's bias as learnt from GPS velocity matching"
    )
    estimator: str | None = Field(None, description="eskf or complementary")
    sigma_deg: list[float] | None = Field(
        None, description="the error-state filter's 1-sigma roll, pitch, yaw, deg"
    )
    velocity_sigma_mps: list[float] | None = Field(None, description="NED, m/s")
    test_ratios: dict[str, float] | None = Field(
        None,
        description="each measurement's last innovation test ratio (1: at the gate): gps_vn, "
        "gps_ve, gps_vd, gps_pn, gps_pe, gps_pd, heading, gps_course, gravity_n, gravity_e",
    )
    fused: dict[str, int] | None = Field(None, description="measurements used, by name")
    gated: dict[str, int] | None = Field(None, description="beyond the gate, by name")
    gps_resets: int | None = Field(
        None, description="restarts from the GPS after its velocities were all refused"
    )
    coarse_alignments: int | None = Field(
        None, description="tilts taken whole from two GPS velocities (in-motion alignment)"
    )
    imu_stuck: bool | None = Field(None, description="the IMU repeats one sample")
    imu_stuck_runs: int | None = None


class LinkStats(_Open):
    rates_hz: dict[str, float] = Field(default_factory=dict, description="by message, Hz")
    received: int = Field(0, description="frames from the autopilot")
    lost: int = Field(0, description="frames lost (MAVLink sequence numbers)")
    last_heartbeat_host: float | None = Field(None, description="host time, s since the epoch")
    last_message_host: float | None = None
    bad_frames: dict[str, int] = Field(default_factory=dict, description="whole stream, by cause")
    rejected: int = Field(0, description="implausible values dropped")
    decode_errors: int = 0
    field_checks: dict[str, dict] = Field(
        default_factory=dict,
        description="IMU fields that failed a physics check, by 'MESSAGE.field': count and "
        "the latest problem in words",
    )
    autopilot: dict | None = Field(
        None, description="name (family and firmware), family, firmware, quirks, imu_stamp"
    )
    streams_lacking: list[dict] | None = Field(
        None,
        description="live links: the streams mavkin asks (or with --passive would ask) "
        "that come at under 90 % of that rate: message, wanted_hz, rate_hz",
    )


class Status(_Open):
    t: float | None = None
    t_host: float | None = None
    vehicle_type: int | None = Field(None, description="MAV_TYPE from its HEARTBEAT")
    segment: int = 0
    reboots: int = 0
    link: str = Field("up", description="up or lost")
    stale_samples: dict[str, int] = Field(
        default_factory=dict,
        description="samples no newer than the last of their stream (duplicated or reordered), dropped, by type",
    )
    imu_source: str | None = None
    imu_rate_hz: float = 0.0
    attitude_valid: bool = False
    reason: str | None = Field(None, description="why the attitude is not scored, in words")
    filter: FilterStatus | None = None
    propagators: dict | None = Field(None, description="euler321_singular, mrp_switches, ...")
    alerts_active: list[Alert] = Field(default_factory=list)
    alerts_held: str | None = Field(
        None, description="why divergence alerts are held now (no reference yet), or null"
    )
    alert_thresholds_deg: dict[str, float] | None = Field(None, description="roll, pitch, yaw")
    replay: dict | None = Field(
        None, description='a replayed log: {"speed": X} (its times are the log\'s own); null live'
    )
    flight: dict | None = Field(
        None,
        description="the flight as the autopilot tells it: vehicle, mode times, armed time, "
        "altitude, distance, speeds, battery, GPS, warnings, failsafes, and `now` (the latest "
        "mode, armed state, altitude, speeds, battery, GPS fix, warning); docs/api.md",
    )
    metrics: Metrics | None = None
    link_stats: LinkStats | None = None


class VehicleState(BaseModel):
    sysid: int
    online: bool = Field(description="link up (local) or liveliness token present (zenoh)")
    t: float | None = Field(None, description="vehicle time of the latest estimate, s")
    t_host: float | None = None
    estimate: Estimate | None = None
    autopilot: Attitude | None = None
    onboard_dcm: Attitude | None = Field(
        None, description="the autopilot's onboard DCM (AHRS2), its second estimator"
    )
    error: AttitudeDifference | None = None
    truth: Attitude | None = None
    position: Position | None = None
    gps: Gps | None = None
    status: Status | None = None
    alerts_active: list[Alert] = Field(default_factory=list)


class VehicleSummary(BaseModel):
    sysid: int
    online: bool
    vehicle_type: int | None = Field(None, description="MAV_TYPE from its HEARTBEAT")
    link: str | None = None
    imu_source: str | None = None
    imu_rate_hz: float | None = None
    segment: int | None = None
    attitude_valid: bool | None = None
    reason: str | None = None
    age_s: float | None = Field(None, description="seconds since the last update from it")
    type_name: str | None = Field(None, description='MAV_TYPE in words ("quadrotor")')
    mode: str | None = Field(None, description="the flight mode the autopilot reports")
    armed: bool | None = None
    error_deg: dict[str, float] | None = Field(
        None, description="ours minus the autopilot's attitude: roll, pitch, yaw (deg)"
    )
    alerts: list[str] = Field(default_factory=list, description="the axes of its active alerts")


class ForgottenVehicle(BaseModel):
    sysid: int
    t_host: float = Field(description="when it was forgotten (s since the epoch), after silent_s")
    silent_s: float
    summary: dict = Field(description="its flight summary and running metrics then")


class History(BaseModel):
    sysid: int
    seconds: float
    hz: float | None
    t: list[float] = Field(description="vehicle time, s")
    own_roll: list[float | None]
    own_pitch: list[float | None]
    own_yaw: list[float | None]
    ap_roll: list[float | None]
    ap_pitch: list[float | None]
    ap_yaw: list[float | None]
    truth_roll: list[float | None]
    truth_pitch: list[float | None]
    truth_yaw: list[float | None]
    err_roll_deg: list[float | None]
    err_pitch_deg: list[float | None]
    err_yaw_deg: list[float | None]
    track: list[list[float | bool | None]] = Field(
        description="[t, gps_n, gps_e, planar_n, planar_e, strapdown_n, strapdown_e, outage]"
    )
    alerts: list[Alert] = Field(default_factory=list, description="alerts in the window")


# a MAVLink system id, as a path parameter
SysId = Annotated[int, Path(ge=0, le=255, description="MAVLink system id of the vehicle")]

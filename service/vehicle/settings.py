"""The settings of a vehicle pipeline: every gain and threshold in one object."""

from __future__ import annotations

from dataclasses import dataclass, field

from mavkin.kinematics.error_state import ErrorStateSettings
from mavkin.kinematics.navigation import StrapdownSettings
from mavkin.vehicle.diagnosis import DiagnosisSettings
from mavkin.vehicle.divergence import AlertSettings


@dataclass
class PipelineSettings:
    """Everything a vehicle pipeline can be tuned with."""

    # "eskf" (the error-state Kalman filter) or "complementary"; their settings are one object
    estimator: str = "eskf"
    filter: ErrorStateSettings = field(default_factory=ErrorStateSettings)
    strapdown: StrapdownSettings = field(default_factory=StrapdownSettings)
    alerts: AlertSettings = field(default_factory=AlertSettings)
    diagnosis: DiagnosisSettings = field(default_factory=DiagnosisSettings)
    align: str = "sensors"  # "sensors" (accelerometer + magnetometer) or "autopilot"
    declination_deg: float | None = None  # None: magnetic model at home, else learnt
    declination_learn_s: float = 10.0
    min_imu_rate_hz: float = 10.0  # below this gyro integration means nothing
    gps_outage: tuple[float, float] | None = None  # (start s, seconds) in session time
    record: bool = False  # keep time series (for analyze reports)
    # analyze: statistics kept as samples and computed at the end, no 1 Hz status snapshots
    batch: bool = False
    publish_rate_hz: float = 50.0  # estimate, autopilot, error, truth updates (0: every sample)
    gps_fresh_s: float = 1.0
    speed_fresh_s: float = 2.0
    # a replayed log: {"speed": X}, said in every status (its times are the log's, not ours)
    replay: dict | None = None

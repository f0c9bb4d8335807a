"""The complementary filter's gains and thresholds (:class:`ComplementarySettings`, one
object for all of them) and its named diagnostics (:class:`ComplementaryDiagnostics`, the
flags and values of the last update, cf. imufusion's flags). SI units, rad, s. The filter
itself is :mod:`.complementary`; both names are importable from there too."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class ComplementarySettings:
    """Every gain and threshold of the filter, in one place (SI units, rad)."""

    kp: float = (
        0.1  # 1/s, gain on the accelerometer tilt error (no GPS): averages out accelerations
    )
    ki: float = 0.01  # 1/s^2, integral gain (gyro bias)
    kp_heading: float = 0.2  # 1/s, gain on the heading error
    ki_heading: float = 0.002  # bias about the down axis from the heading error
    init_seconds: float = 3.0  # high-gain start-up (fast convergence from alignment)
    init_kp: float = 5.0
    accel_rejection: float = 0.15  # fraction of g: |f| outside g (1 +- this) -> ignored
    turn_rate_rejection: float = math.radians(150.0)  # rad/s
    bias_limit: float = math.radians(5.0)  # rad/s per axis
    declination: float = 0.0  # rad, added to the magnetic heading
    gps_heading_min_speed: float = 5.0  # m/s: GPS course as heading above this
    use_gps_course: bool = True  # only for vehicles that move nose-first
    use_centripetal: bool = True
    # s the compass lags the gyro; None: learnt from the heading errors in turns (once they
    # weigh mag_delay_min_turn rad^2/s, over the last mag_delay_tau s), at most mag_delay_max
    mag_delay: float | None = None
    mag_delay_min_turn: float = 1.0
    mag_delay_tau: float = 60.0
    mag_delay_max: float = 0.25
    mag_max_pitch: float = math.radians(60.0)  # tilt compensation of the compass fails near 90 deg
    # a field this far (fraction) from its usual strength is disturbed (motor currents, steel
    # nearby): the heading then coasts on the gyro instead of following it
    mag_reject: float = 0.25
    mag_dip_reject: float = math.radians(10.0)  # or its inclination this far from the usual
    mag_norm_rate: float = 0.001  # per sample: how fast the usual strength and dip are learnt
    # innovation gate: once initialised, a compass heading this far from ours is not
    # followed, unless GPS velocity matching says ours is the wrong one (its mean heading
    # error of the same sign, at least half the gate, updated within mag_gate_gps_s), or the gate has
    # held for mag_gate_timeout with no such word from the GPS
    mag_gate: float = math.radians(25.0)
    mag_gate_gps_s: float = 5.0
    mag_gate_timeout: float = 60.0  # s: the gyro alone holds the heading that long
    max_dt: float = 0.5  # s: a longer gap re-seeds the integration step (no huge jump)
    # s the GPS velocity lags the IMU (receiver and link latency); None: estimated
    # from the data, as the candidate whose shifted IMU integral matches best
    gps_delay: float | None = None
    gps_delay_candidates: tuple[float, ...] = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)
    gps_delay_min_dv: float = 0.2  # m/s of horizontal velocity change between fixes to score
    kp_gps: float = (
        0.5  # 1/s, gain on the tilt error from GPS velocity matching (used instead of kp)
    )
    init_kp_gps: float = 2.0  # 1/s, the same while initialising: re-aligned in flight after a
    # reboot, tilt is back within 3 deg of truth in 2 s (1.0: 3 s; 3.0 rings)
    gps_valid_s: float = 1.0  # the velocity-matching error is used this long after a fix
    # Heading from velocity matching: observable while accelerating horizontally.
    gps_heading_min_accel: float = 1.0  # m/s^2 of horizontal acceleration needed
    align_samples: int = 10  # accelerometer samples averaged for the initial tilt
    # The accelerometer as a reference, judged as it goes (vibration, clipping, a bad scale):
    quality_tau: float = 1.0  # s, time constant of the running noise measures
    accel_lp_tau: float = 0.02  # s, low-pass of the specific force used as the up reference
    accel_norm_sigma: float = 0.05  # fraction of g: weight exp(-d^2/2s^2) of the |f| deviation
    accel_norm_tau: float = 3.0  # s, of the mean |f|: longer than a manoeuvre's acceleration
    gps_norm_sigma: float = (
        0.08  # fraction: |integral of f| against |dv - g dt| (velocity matching)
    )
    bias_hold_weight: float = 0.5  # below this reference weight the gyro bias is held
    # The accelerometer's bias (:mod:`.accelbias`), learnt from velocity matching once the
    # filter has settled and the GPS delay is chosen, and subtracted once known
    accel_bias: bool = True  # learn it (and report it)
    accel_bias_feedback: bool = True  # subtract it from the accelerometer
    accel_bias_shrink: float = 1.5  # sigmas: applied b (1 - (k sigma / b)^2), 0 within k sigma
    accel_bias_prior: float = 0.2  # m/s^2, 1 sigma per axis before anything is learnt
    accel_bias_walk: float = 2e-4  # m/s^2/sqrt(s): how fast it may drift
    accel_bias_limit: float = 0.3  # m/s^2 an axis, at most subtracted (a calibrated MEMS IMU)
    gyro_bias_walk: float = 2e-4  # rad/s/sqrt(s): the gyro's, in the same estimate


@dataclass
class ComplementaryDiagnostics:
    """Named flags and values of the last update (cf. imufusion's flags)."""

    initialising: bool = True
    aligned: bool = False
    accel_ignored: bool = False
    accel_ignored_count: int = 0
    heading_source: str = "none"  # "mag", "gps", "none"
    tilt_source: str = "none"  # "gps velocity", "accelerometer", "none"
    centripetal_corrected: bool = False
    error_angle: float = 0.0  # rad, angle between measured and estimated up
    heading_error: float = 0.0  # rad
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    long_gaps: int = 0
    samples: int = 0
    gps_heading_updates: int = 0
    gps_delay: float | None = None  # s, the GPS delay in use (estimated unless given)
    gps_heading_error: float = 0.0  # rad, last heading error seen by velocity matching
    accel_weight: float = 1.0  # 0..1, the weight of the tilt reference in use
    accel_norm: float = 0.0  # m/s^2, running mean of |f| (after any acceleration removed)
    accel_noise: float = 0.0  # m/s^2, running sample-to-sample noise of the accelerometer (1 sigma)
    gyro_noise: float = 0.0  # rad/s, the same for the gyro
    bias_held: bool = False  # the gyro bias is not learnt: the reference is poor
    mag_rejected: bool = False  # the field's strength or inclination is off its usual one
    mag_rejected_count: int = 0
    mag_gated: bool = False  # the compass heading is outside the innovation gate
    mag_gated_count: int = 0
    mag_deviation: float = 0.0  # fraction: the field strength off its usual value
    mag_norm: float | None = None  # the usual field strength (the magnetometer's unit)
    mag_dip_deviation: float = 0.0  # rad: the field's inclination off its usual one
    mag_dip: float = 0.0  # rad, the usual inclination (positive: the field points down)
    mag_delay: float = 0.0  # s, how long the compass lags the gyro (compensated)
    accel_bias: tuple[float, float, float] | None = None  # m/s^2, body; None: not learnt yet
    accel_bias_sigma: tuple[float, float, float] | None = None  # m/s^2, its 1 sigma
    accel_bias_applied: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s^2, subtracted
    # fixes learnt from, outliers, carried through fast turns; times our error was lost
    accel_bias_fixes: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

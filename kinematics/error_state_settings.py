"""The error-state Kalman filter's noises, gates and start (:class:`ErrorStateSettings`,
one object holding the complementary filter's settings too, which it shares: the
compass's guard and gate, the declination, the GPS delay's candidates, the bias limits)
and its named diagnostics (:class:`ErrorStateDiagnostics`). 1 sigma, SI units, rad. The
filter itself is :mod:`.error_state`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .complementary_settings import ComplementaryDiagnostics, ComplementarySettings


@dataclass
class ErrorStateSettings(ComplementarySettings):
    """Every noise and gate of the error-state filter, with the settings it shares with the
    complementary filter (the compass's guard and gate, the declination, the GPS delay and
    its candidates, alignment, the bias limit): one object. 1 sigma, SI units, rad."""

    # process noise: white noise on the rates and specific forces integrated, as a density
    # (the sample-to-sample noise measured on the sensors is added to it)
    gyro_density: float = 1.5e-3  # rad/s/sqrt(Hz)
    accel_density: float = 0.035  # m/s^2/sqrt(Hz)
    gyro_bias_density: float = 1e-4  # rad/s/sqrt(s), the gyro bias's random walk
    accel_bias_density: float = 1e-4  # m/s^2/sqrt(s)
    # measurement noise
    gps_velocity_noise: float = 0.3  # m/s, north and east
    gps_velocity_noise_down: float = 0.5  # m/s
    gps_position_noise: float = 0.5  # m, north and east
    gps_position_noise_down: float = 1.0  # m
    heading_noise: float = 0.2  # rad: the compass heading (its errors are not white)
    gps_course_noise: float = 0.1  # rad: the GPS course, as heading
    heading_interval: float = 0.1  # s: the compass heading is fused at most this often
    # rad: how far the declination in use may be from the true one (the world magnetic
    # model's own uncertainty is 0.3-0.5 deg), added to the yaw's sigma
    declination_sigma: float = math.radians(0.5)
    # the accelerometer as the up reference (no fresh GPS velocity): its noise in still
    # flight, and how much a sign of acceleration (|f| off g, turning) adds to it
    gravity_noise: float = 0.5  # m/s^2
    gravity_norm_scale: float = 5.0  # per m/s^2 of |f| off g
    gravity_turn_scale: float = 20.0  # m/s^2 per rad/s of body rate
    gravity_interval: float = 0.05  # s between up references fused
    # a fixed wing's airspeed (VFR_HUD): with no fresh GPS velocity, the turn's centripetal
    # acceleration w x (V, 0, 0) comes off the up reference (turn_acceleration); used while
    # at most airspeed_valid_s old and at least airspeed_min (below it the wings do not fly)
    use_airspeed: bool = True
    airspeed_valid_s: float = 1.0  # s
    airspeed_min: float = 5.0  # m/s
    # the turn accounted for, the up reference's noise grows with the body rate by this
    # much instead of gravity_turn_scale (the model's own errors: sideslip, incidence)
    airspeed_turn_scale: float = 5.0  # m/s^2 per rad/s
    gate: float = 5.0  # sigmas: an innovation beyond is not used
    # s of GPS velocities all beyond the gate: ours is the wrong one (a sensor's fault, a
    # bias that jumped), and the velocity and position restart from the GPS, the tilt and
    # the accelerometer's bias as uncertain as at alignment
    gps_reset_s: float = 2.0
    # at alignment (1 sigma)
    init_tilt_sigma: float = 0.05  # rad
    init_heading_sigma: float = 0.5  # rad, with a compass; without, pi
    init_velocity_sigma: float = 1.0  # m/s
    init_position_sigma: float = 10.0  # m
    init_gyro_bias_sigma: float = 0.005  # rad/s
    init_accel_bias_sigma: float = 0.05  # m/s^2
    gps_delay_fixes: int = 50  # fixes with enough velocity change before a delay is chosen
    gps_delay_early_fixes: int = 10  # fixes before the delay found so far is in use
    gps_delay_prior: float = 0.1  # s, in use until then (a receiver's usual lag behind a fix)
    # s, 1 sigma: how far the delay in use may be from the true one, until it is chosen
    # and after. A GPS velocity compared with ours of the wrong time differs from it by the
    # acceleration times the error: that is added to its noise, so that a manoeuvre flown
    # before the delay is known turns the attitude and teaches the bias far less. Not to
    # the position's (the speed times the error): on a fixed wing that is a metre, and so
    # slighted the positions were the simulator's fixed wing left its bias 3 sigma off.
    # Neither while a delay is given.
    gps_delay_sigma_prior: float = 0.05
    gps_delay_sigma: float = 0.01
    # aligned with a tilt this uncertain (in flight: the accelerometer read thrust), the tilt
    # is first taken whole from two GPS velocities at least coarse_span s apart: the turn
    # from our integral of the specific force to the GPS's, as in-motion alignment does
    coarse_tilt_sigma: float = 0.1  # rad
    coarse_span: float = 0.6  # s
    # over a gap in the IMU (or a stuck IMU's run), how fast the vehicle may have turned
    # and accelerated: what our attitude and velocity lose
    gap_rate: float = 0.1  # rad/s
    gap_accel: float = 3.0  # m/s^2


@dataclass
class ErrorStateDiagnostics(ComplementaryDiagnostics):
    """The complementary filter's named diagnostics (those that mean something here) and
    the error-state filter's own."""

    sigma: tuple[float, float, float] = (math.pi, math.pi, math.pi)  # rad, roll pitch yaw
    velocity_sigma: tuple[float, float, float] | None = None  # m/s, NED
    # the last innovation of each measurement and its test ratio (1: at the gate)
    innovations: dict = field(default_factory=dict)
    test_ratios: dict = field(default_factory=dict)
    fused: dict = field(default_factory=dict)  # measurements used, by name
    gated: dict = field(default_factory=dict)  # measurements beyond the gate, by name
    gps_resets: int = 0  # restarts of velocity and position from the GPS (gps_reset_s)
    coarse_alignments: int = 0  # tilts taken whole from two GPS velocities (coarse_tilt_sigma)
    imu_stuck: bool = False  # the IMU repeats one sample (STUCK_SAMPLES in a row, or more)
    imu_stuck_runs: int = 0
    # what the up reference's kinematic acceleration came from: "given" (acc_ned),
    # "airspeed" (a fixed wing's turn), "velocity" (our velocity's turn) or "none"
    centripetal_source: str = "none"

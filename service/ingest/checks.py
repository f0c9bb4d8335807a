"""Units at the MAVLink boundary and the plausibility checks every event passes
(framed MAVLink and pre-decoded DataFlash/ULog records alike)."""

from __future__ import annotations

import math

from mavkin.events import AttitudeReport, Event, GlobalPosition, GpsFix, ImuSample
from mavkin.kinematics import STANDARD_GRAVITY

# RAW_IMU/SCALED_IMU accel is in mG of standard gravity (ArduPilot's GRAVITY_MSS)
G = STANDARD_GRAVITY
MG = G * 1e-3
MRAD = 1e-3
MGAUSS = 1e-3
DEG = math.pi / 180.0
DEGE7 = 1e-7 * DEG
CDEG = 0.01 * DEG
UINT16_MAX = 65535

# time_usec above this (s) is UNIX time, not time since boot (ArduPilot's GPS_RAW_INT).
EPOCH_THRESHOLD_S = 1e9
# A boot clock that goes back by more than this (s) is a reboot, not jitter between streams.
REBOOT_BACKSTEP_S = 2.0
MAX_GYRO = 40.0  # rad/s: beyond any MEMS gyro's range (2000 deg/s = 34.9 rad/s)
MAX_ACCEL = 32 * G  # beyond the int16 mG range of RAW_IMU
MAX_MAG = 10.0  # gauss


def imu_problem(gyro, accel) -> str | None:
    """Why an IMU sample (rad/s, m/s^2) cannot be used, or None."""
    if not finite(*gyro, *accel):
        return "non-finite"
    if (
        max(abs(gyro[0]), abs(gyro[1]), abs(gyro[2])) > MAX_GYRO
        or max(abs(accel[0]), abs(accel[1]), abs(accel[2])) > MAX_ACCEL
    ):
        return "out of range"
    return None


def attitude_problem(roll: float, pitch: float, yaw: float, rates) -> str | None:
    """Why a reported attitude (rad, rad/s) cannot be used, or None."""
    if not finite(roll, pitch, yaw, *rates) or abs(pitch) > 1.6 or abs(roll) > 7 or abs(yaw) > 7:
        return "out of range"
    return None


def finite(*values: float) -> bool:
    for v in values:
        if not math.isfinite(v):
            return False
    return True


def event_problem(ev: Event) -> str | None:
    """Why a pre-decoded event cannot be used (the frame handlers check the same), or None."""
    if isinstance(ev, ImuSample):
        return imu_problem(ev.gyro, ev.accel)
    if isinstance(ev, AttitudeReport):
        return attitude_problem(ev.roll, ev.pitch, ev.yaw, ev.rates)
    if isinstance(ev, GpsFix | GlobalPosition):
        if not finite(ev.lat, ev.lon, ev.alt) or abs(ev.lat) > math.pi / 2:
            return "out of range"
    return None

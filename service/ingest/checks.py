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

# time_usec above this (s) is UNIX time, not time since boot (the MAVLink spec lets a
# sender use either and the receiver tell them apart by size).
EPOCH_THRESHOLD_S = 1e9
# A fix's own boot-clock stamp is taken as its time up to this long (s) before the
# vehicle's clock; older, it is a receiver time that stopped, not the fix's.
FIX_STAMP_AGE_S = 1.0
# A boot clock that goes back by more than this (s) is a reboot, not jitter between streams.
REBOOT_BACKSTEP_S = 2.0
MAX_GYRO = 40.0  # rad/s: beyond any MEMS gyro's range (2000 deg/s = 34.9 rad/s)
MAX_ACCEL = 32 * G  # beyond the int16 mG range of RAW_IMU
# The Earth's field is 0.22-0.67 gauss everywhere; a compass reading outside this is a
# unit mistake (ArduPilot's HIGHRES_IMU, say), a dead sensor or a magnet, not a heading.
MAG_MIN_GAUSS = 0.1
MAG_MAX_GAUSS = 1.0
# At rest the accelerometer reads 1 g. The mean over a window of consecutive samples
# whose mean rotation rate is small tells a unit mistake (g for m/s^2, a factor of 9.8 or
# 1000) from flight: vibration averages out of both means (a norm would not: 5 g under
# heavy motor vibration, and picking the samples whose own gyro is still picks a phase of
# the vibration), and the bounds leave room for a sustained 45-degree acceleration (1.4 g).
REST_GYRO = 0.05  # rad/s: a window's mean rate below this on every axis is at rest
REST_WINDOW = 25  # samples at rest per verdict (0.5 s at 50 Hz)
REST_ACCEL_MIN_G = 0.3
REST_ACCEL_MAX_G = 3.0


def fix_time(stamp_s: float, now_s: float) -> float:
    """The vehicle time (s since boot) a GPS fix describes: its own stamp ``stamp_s``
    where that is on the boot clock, at most ``now_s`` and at most
    :data:`FIX_STAMP_AGE_S` before it; else ``now_s``, the vehicle's time when it arrived.

    GPS_RAW_INT is sent at the stream's rate, not when the fix comes: the message goes
    out up to a stream period after the fix, at a phase that is the same all through a
    connection and different in the next, and timed by its arrival the fix would carry a
    GPS delay that changes from one connection to the next. ArduPilot stamps the fix's
    arrival from the receiver (``last_fix_time_ms``), PX4 the sample's time.
    """
    if 0.0 < stamp_s < EPOCH_THRESHOLD_S and now_s - FIX_STAMP_AGE_S <= stamp_s <= now_s:
        return stamp_s
    return now_s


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


def mag_problem(mag) -> str | None:
    """Why a magnetometer reading (gauss, body) is not the Earth's field, or None."""
    if not finite(*mag):
        return "non-finite"
    n = math.sqrt(mag[0] * mag[0] + mag[1] * mag[1] + mag[2] * mag[2])
    if n < MAG_MIN_GAUSS or n > MAG_MAX_GAUSS:
        return f"|B| {n:.4g} gauss outside {MAG_MIN_GAUSS}-{MAG_MAX_GAUSS}"
    return None


class AccelAtRest:
    """Whether one IMU stream's accelerometer reads 1 g at rest (see ``REST_WINDOW``).

    :meth:`take` returns the problem with the stream's scale while the latest window at
    rest says it is wrong (every sample of the stream is then unusable), else None. Until
    the first window at rest is full the verdict is None; a window that rotates leaves
    the verdict as it was.
    """

    __slots__ = ("sums", "n", "problem")

    def __init__(self) -> None:
        self.sums = [0.0] * 6  # gyro x y z, accel x y z
        self.n = 0
        self.problem: str | None = None

    def take(self, gyro, accel) -> str | None:
        s = self.sums
        s[0] += gyro[0]
        s[1] += gyro[1]
        s[2] += gyro[2]
        s[3] += accel[0]
        s[4] += accel[1]
        s[5] += accel[2]
        self.n += 1
        if self.n >= REST_WINDOW:
            n = self.n
            self.sums = [0.0] * 6
            self.n = 0
            limit = REST_GYRO * n
            if abs(s[0]) < limit and abs(s[1]) < limit and abs(s[2]) < limit:
                g = math.sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5]) / n / G
                if g < REST_ACCEL_MIN_G or g > REST_ACCEL_MAX_G:
                    self.problem = (
                        f"|a| at rest {g:.3g} g, outside {REST_ACCEL_MIN_G}-{REST_ACCEL_MAX_G} g"
                    )
                else:
                    self.problem = None
        return self.problem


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

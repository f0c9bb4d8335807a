"""The first attitude from the sensors: roll and pitch from the mean specific force of the
first samples, heading from their mean magnetic field. Body FRD; m/s^2, rad, the
magnetometer in any unit. Plain floats."""

from __future__ import annotations

import math


class SensorAlignment:
    """``add(accel, mag)`` per sample until it says there are enough, then ``means``."""

    def __init__(self, samples: int) -> None:
        self.samples = samples
        self._acc = [0.0, 0.0, 0.0]
        self._mag = [0.0, 0.0, 0.0]
        self.n = 0

    def add(self, accel, mag) -> bool:
        """One sample (``mag`` may be None); True once ``samples`` are in."""
        a = self._acc
        a[0] += accel[0]
        a[1] += accel[1]
        a[2] += accel[2]
        if mag is not None:
            m = self._mag
            m[0] += mag[0]
            m[1] += mag[1]
            m[2] += mag[2]
        self.n += 1
        return self.n >= self.samples

    def means(self, have_mag: bool) -> tuple[tuple[float, float, float], tuple | None]:
        """The mean specific force and, ``have_mag``, the mean field (over every sample)."""
        n = self.n
        a, m = self._acc, self._mag
        acc = (a[0] / n, a[1] / n, a[2] / n)
        return acc, ((m[0] / n, m[1] / n, m[2] / n) if have_mag else None)


def tilt_of(accel) -> tuple[float, float]:
    """Roll and pitch (rad, 3-2-1) of a body at rest whose specific force is ``accel``:
    up in body is f/|f| (Schaub: gravity along body z)."""
    ax, ay, az = accel
    return math.atan2(-ay, -az), math.atan2(ax, math.hypot(ay, az))

"""The accelerometer as a tilt reference, judged as it goes (per sample, plain floats).

Vibration, clipping or a bad scale make an accelerometer a poor reference without making
it look wrong sample by sample. :class:`AccelReference` keeps running measures of it:
the sample-to-sample noise of the accelerometer and the gyro, a low-passed specific force
(the up reference itself), and the mean of its magnitude, whose distance from g gives the
weight of the reference (and, over a shorter mean, when the gyro bias should be held).
"""

from __future__ import annotations

import math

from .deadreckoning import STANDARD_GRAVITY as G


class AccelReference:
    """``update(...)`` once per IMU sample; read ``noise``, ``gyro_noise``, ``norm``."""

    def __init__(
        self, quality_tau: float, lp_tau: float, norm_tau: float, norm_sigma: float
    ) -> None:
        self.quality_tau = quality_tau  # s, of the noise measures and the short |f| mean
        self.lp_tau = lp_tau  # s, of the low-passed specific force
        self.norm_tau = norm_tau  # s, of the |f| mean that weighs the reference
        self.norm_sigma = norm_sigma  # fraction of g: weight exp(-d^2 / 2 sigma^2)
        self._f: list[float] | None = None
        self._mean = G
        self._fast = G
        self._a_var = 0.0
        self._g_var = 0.0
        self._a_prev: tuple[float, float, float] | None = None

    @property
    def noise(self) -> float:
        """m/s^2, 1 sigma per axis, sample to sample."""
        return math.sqrt(self._a_var)

    @property
    def gyro_noise(self) -> float:
        """rad/s, 1 sigma per axis, sample to sample."""
        return math.sqrt(self._g_var)

    @property
    def norm(self) -> float:
        """m/s^2, the running mean of |f| (``norm_tau``)."""
        return self._mean

    def update(self, dt: float, accel, gyro, gyro_prev, f):
        """``accel``, ``gyro``: this sample as measured; ``gyro_prev``: the one before;
        ``f``: the specific force with any known acceleration removed (m/s^2, body).
        Returns ``(fx, fy, fz, |f|, weight, hold_weight)`` of the low-passed reference."""
        alpha = min(1.0, dt / self.quality_tau)
        ap = self._a_prev
        if ap is not None:
            # white noise: E[(a_k - a_k-1)^2] = 2 sigma^2 per axis, 6 sigma^2 over three
            da = (accel[0] - ap[0]) ** 2 + (accel[1] - ap[1]) ** 2 + (accel[2] - ap[2]) ** 2
            gp = gyro_prev or gyro
            dg = (gyro[0] - gp[0]) ** 2 + (gyro[1] - gp[1]) ** 2 + (gyro[2] - gp[2]) ** 2
            self._a_var += alpha * (da / 6.0 - self._a_var)
            self._g_var += alpha * (dg / 6.0 - self._g_var)
        self._a_prev = (accel[0], accel[1], accel[2])
        fl = self._f
        if fl is None:
            fl = self._f = [f[0], f[1], f[2]]
        else:
            beta = min(1.0, dt / self.lp_tau)
            fl[0] += beta * (f[0] - fl[0])
            fl[1] += beta * (f[1] - fl[1])
            fl[2] += beta * (f[2] - fl[2])
        fx, fy, fz = fl
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        self._mean += min(1.0, dt / self.norm_tau) * (fn - self._mean)
        self._fast += alpha * (fn - self._fast)
        dev = (self._mean / G - 1.0) / self.norm_sigma
        weight = math.exp(-0.5 * dev * dev)
        # the bias is held sooner (a 1 s mean): holding it through a manoeuvre costs little
        dev = (self._fast / G - 1.0) / self.norm_sigma
        hold = min(weight, math.exp(-0.5 * dev * dev))
        return fx, fy, fz, fn, weight, hold

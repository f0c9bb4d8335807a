"""Sensor and autopilot-estimate error models of the simulator (deterministic by seed)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mavkin.kinematics import STANDARD_GRAVITY


def earth_field_ned(lat_deg: float, lon_deg: float) -> np.ndarray:
    """The earth's magnetic field (gauss, NED) from the world magnetic model tables that
    pymavlink shares with ArduPilot (declination, inclination, intensity)."""
    from pymavlink.mavextra import get_mag_field_ef

    d, i, f = get_mag_field_ef(lat_deg, lon_deg)
    d, i = math.radians(d), math.radians(i)
    return np.array([f * math.cos(i) * math.cos(d), f * math.cos(i) * math.sin(d), f * math.sin(i)])


# At the default home (CMAC, Canberra): about 0.58 gauss, pointing up (-65.8 deg), 12.8 deg east.
EARTH_FIELD_NED = earth_field_ned(-35.3632621, 149.1652374)


@dataclass
class ImuErrors:
    """IMU error model: white noise, constant bias and a random-walk bias drift.

    Defaults are those of a typical flight controller's MEMS IMU after the
    autopilot's own gyro calibration at boot.
    """

    gyro_noise: float = 0.002  # rad/s per sample (1 sigma)
    gyro_bias: float = math.radians(0.3)  # rad/s, 1 sigma of the constant part per axis
    gyro_drift: float = 2e-4  # rad/s/sqrt(s): bias random walk
    accel_noise: float = 0.05  # m/s^2 per sample
    accel_bias: float = 0.05  # m/s^2, 1 sigma per axis
    vibration: float = 0.0  # m/s^2 extra white noise (motors)
    mag_noise: float = 0.002  # gauss
    gyro_vibration: float = 0.0  # rad/s extra white noise (motors)
    # motor vibration: a sinusoid per axis at the motors' frequency, sampled at the IMU
    # rate, so that it aliases into the samples as on a real airframe
    motor_hz: float = 80.0
    motor_accel: float = 0.0  # m/s^2 amplitude
    motor_gyro: float = 0.0  # rad/s amplitude
    accel_range: float = 16.0 * STANDARD_GRAVITY  # m/s^2: MEMS accelerometers clip here

    @classmethod
    def ideal(cls) -> ImuErrors:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @classmethod
    def heavy_vibration(cls) -> ImuErrors:
        """A badly mounted flight controller: about 2 m/s^2 RMS of accelerometer noise and
        5 deg/s RMS of gyro noise at the IMU rate, about half of each from the motors."""
        return cls(
            vibration=1.2,
            motor_accel=2.3,
            gyro_vibration=math.radians(3.0),
            motor_gyro=math.radians(5.6),
        )


class ImuModel:
    """Adds the errors of :class:`ImuErrors` to true rates and specific force, block by block."""

    def __init__(self, errors: ImuErrors, rng: np.random.Generator) -> None:
        self.e = errors
        self.gyro_bias = rng.normal(0.0, 1.0, 3) * errors.gyro_bias
        self.accel_bias = rng.normal(0.0, 1.0, 3) * errors.accel_bias
        # one generator per noise stream: the output does not depend on block sizes
        seeds = rng.integers(1 << 62, size=4)
        self._walk, self._gn, self._an, self._mn = (np.random.default_rng(int(x)) for x in seeds)
        self._phase = rng.uniform(0.0, 2 * math.pi, (2, 3))  # motor vibration, per axis
        self._t = 0.0  # time of the next sample (s), for the motor sinusoid

    def measure(self, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray, dt: float):
        n = gyro.shape[0]
        e = self.e
        walk = self._walk.normal(0.0, 1.0, (n, 3)) * (e.gyro_drift * math.sqrt(dt))
        bias = self.gyro_bias + np.cumsum(walk, axis=0)
        self.gyro_bias = bias[-1].copy() if n else self.gyro_bias
        sigma_g = math.hypot(e.gyro_noise, e.gyro_vibration)
        g = gyro + bias + self._gn.normal(0.0, 1.0, (n, 3)) * sigma_g
        sigma_a = math.hypot(e.accel_noise, e.vibration)
        a = accel + self.accel_bias + self._an.normal(0.0, 1.0, (n, 3)) * sigma_a
        if e.motor_accel or e.motor_gyro:
            t = self._t + dt * np.arange(n)
            # the motors wander a little about their frequency (2 % at 0.3 Hz), as their speed
            # does: the phase is the integral of the frequency, so the tone never leaves it
            wander = 0.02 * e.motor_hz / (2 * math.pi * 0.3)
            phase = 2 * math.pi * (e.motor_hz * t - wander * np.cos(2 * math.pi * 0.3 * t))
            arg = phase[:, None]
            a = a + e.motor_accel * np.sin(arg + self._phase[0])
            g = g + e.motor_gyro * np.sin(arg + self._phase[1])
        self._t += dt * n
        a = np.clip(a, -e.accel_range, e.accel_range)
        m = mag + self._mn.normal(0.0, 1.0, (n, 3)) * e.mag_noise
        return g, a, m, bias


class GaussMarkov:
    """First-order Gauss-Markov process (per axis): correlation time ``tau`` (s), std ``sigma``."""

    def __init__(self, sigma, tau: float, rng: np.random.Generator) -> None:
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.tau = tau
        self.rng = rng
        self.x = rng.normal(0.0, 1.0, self.sigma.shape) * self.sigma

    def sample(self, n: int, dt: float) -> np.ndarray:
        out = np.empty((n,) + self.sigma.shape)
        phi = math.exp(-dt / self.tau)
        q = self.sigma * math.sqrt(1.0 - phi * phi)
        w = self.rng.normal(0.0, 1.0, out.shape) * q
        x = self.x
        for i in range(n):
            x = phi * x + w[i]
            out[i] = x
        self.x = x
        return out


class EstimatorDrift:
    """The autopilot's own estimate: truth turned by a slowly varying small rotation.

    Tilt errors of about ``tilt_deg`` and a heading error of about
    ``heading_deg`` (1 sigma), as sums of two sinusoids with seeded phases, in
    the navigation frame (``q_ap = delta (x) q_truth``).
    """

    def __init__(self, rng: np.random.Generator, tilt_deg: float = 0.15, heading_deg: float = 1.0):
        # a sum of two unit sinusoids has a standard deviation of 1
        self.amp = np.radians([tilt_deg, tilt_deg, heading_deg])
        self.periods = rng.uniform(20.0, 90.0, (2, 3))
        self.phase = rng.uniform(0.0, 2 * math.pi, (2, 3))

    def rotation_vectors(self, t: np.ndarray) -> np.ndarray:
        arg = 2 * math.pi * t[:, None, None] / self.periods + self.phase
        return self.amp * np.sin(arg).sum(axis=1)

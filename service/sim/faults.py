"""Faults the simulator can inject, each from ``start`` for ``seconds`` (simulation time),
and what the simulated autopilot then says of its health.

- ``vibration``: the motors shake the flight controller (an 80 Hz tone of 150 m/s^2 on
  every accelerometer axis, so the accelerometer clips at 16 g, and 3 deg/s of gyro
  noise); the autopilot's EKF is pulled off (a roll error growing to 8 deg over 4 s),
  it says "Vibration compensation ON" and switches lanes; its onboard DCM is not pulled.
- ``gps-glitch``: the GPS position jumps 40 m north (velocity unharmed), its accuracy
  drops to 9 m with 5 satellites; the EKF flags a GPS glitch, says "GPS Glitch or Compass
  error", and is pulled off by 7 deg in pitch.
- ``compass``: a magnetic disturbance on the vehicle (0.35 gauss along body x and -0.2
  along y) building up over 20 s (``COMPASS_RAMP_S``; 0 makes it a step); the EKF's
  compass innovations rise, its estimate is not harmed.
- ``imu-stuck``: the IMU message (RAW_IMU or HIGHRES_IMU) repeats its last sample while
  time goes on; the autopilot (using its other IMUs) is not harmed.
- ``accel``: the first IMU's accelerometer reads 1.6 m/s^2 too much on every axis, as
  ArduPilot SITL's does after touchdown under vibration (0.87 g level, 11 deg of false
  roll and as much pitch); a second IMU (``imus=2``) is not harmed.

On the command line: ``--fault KIND@START:SECONDS`` (repeatable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

KINDS = ("vibration", "gps-glitch", "compass", "imu-stuck", "accel")

VIBRATION_TONE = 150.0  # m/s^2 amplitude, 80 Hz
VIBRATION_GYRO = math.radians(3.0)  # rad/s white
EKF_PULL_DEG = {"vibration": (8.0, 0.0), "gps-glitch": (0.0, 7.0)}  # (roll, pitch) deg
PULL_RAMP_S = 4.0
GPS_JUMP_N = 40.0  # m
MAG_DISTURBANCE = (0.35, -0.2, 0.0)  # gauss, body
COMPASS_RAMP_S = 20.0
ACCEL_OFFSET = (1.6, 1.6, 1.6)  # m/s^2, body, on the first IMU's accelerometer


@dataclass(frozen=True)
class Fault:
    kind: str
    start: float  # s, simulation time
    seconds: float

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown fault {self.kind!r}: one of {', '.join(KINDS)}")
        if self.seconds <= 0 or self.start < 0:
            raise ValueError("a fault needs START >= 0 and SECONDS > 0")

    @property
    def end(self) -> float:
        return self.start + self.seconds

    def active(self, t: np.ndarray) -> np.ndarray:
        return (t >= self.start) & (t < self.end)


def parse_fault(text: str) -> Fault:
    """``KIND@START:SECONDS``, e.g. ``gps-glitch@60:10``."""
    kind, _, when = text.partition("@")
    start, _, seconds = when.partition(":")
    try:
        return Fault(kind.strip(), float(start), float(seconds))
    except ValueError as exc:
        raise ValueError(
            f"bad fault {text!r}: {exc}" if "fault" in str(exc)
            else f"bad fault {text!r}: write KIND@START:SECONDS, KIND one of {', '.join(KINDS)}"
        ) from None  # fmt: skip


class FaultSet:
    """The faults of one simulation, applied stream by stream (arrays of sample times)."""

    def __init__(self, faults, rng: np.random.Generator) -> None:
        self.faults = tuple(faults)
        # each IMU's vibration noise from a generator of its own: one shared would hand
        # them its draws in turns, a block at a time, and the frames would depend on the blocks
        self._rng = rng
        self._rng2 = np.random.default_rng(rng.bit_generator.seed_seq.spawn(1)[0])
        self._held: np.ndarray | None = None  # the stuck IMU's last good sample (9 values)
        # the first IMU's newest sample of the last block: what a fault starting at a
        # block's first sample holds, so that the frames do not depend on the blocks
        self._last: np.ndarray | None = None

    def of(self, kind: str):
        return [f for f in self.faults if f.kind == kind]

    def window(self, kind: str, t: np.ndarray) -> np.ndarray:
        on = np.zeros(t.shape, dtype=bool)
        for f in self.of(kind):
            on |= f.active(t)
        return on

    # ----------------------------------------------------------------- IMU

    def imu(self, t, g, a, m, accel_range: float, first: bool = True):
        """Vibration and compass disturbance on the true-plus-noise samples (every IMU on
        the board feels them), then, on the ``first`` IMU only, the faulty accelerometer
        and the stuck sensor; returns ``(g, a, m, clipped samples per row)``."""
        clipped = np.zeros(t.shape, dtype=np.int64)
        if not self.faults:
            return g, a, m, clipped
        vib = self.window("vibration", t)
        if vib.any():
            n = int(vib.sum())
            tone = VIBRATION_TONE * np.sin(2 * math.pi * 80.0 * t[vib])[:, None] * [1.0, 0.8, 1.2]
            a = a.copy()
            a[vib] = np.clip(a[vib] + tone, -accel_range, accel_range)
            clipped[vib] = (np.abs(a[vib]) >= accel_range).sum(axis=1)
            g = g.copy()
            g[vib] += (self._rng if first else self._rng2).normal(0.0, VIBRATION_GYRO, (n, 3))
        for f in self.of("compass"):
            on = f.active(t)
            if on.any():
                # it builds up over COMPASS_RAMP_S (a motor current rising, a payload
                # powering up): too slowly for an innovation gate to see it as a jump
                ramp = (
                    np.clip((t[on] - f.start) / COMPASS_RAMP_S, 0.0, 1.0)[:, None]
                    if COMPASS_RAMP_S > 0 else 1.0
                )  # fmt: skip
                m = m.copy()
                m[on] += ramp * np.asarray(MAG_DISTURBANCE)
        if not first:
            return g, a, m, clipped
        bad = self.window("accel", t)
        if bad.any():
            a = a.copy()
            a[bad] = np.clip(a[bad] + np.asarray(ACCEL_OFFSET), -accel_range, accel_range)
        stuck = self.window("imu-stuck", t)
        if stuck.any():
            g, a, m = g.copy(), a.copy(), m.copy()
            for i in range(t.size):
                if stuck[i]:
                    if self._held is None:
                        self._held = (
                            np.concatenate([g[i - 1], a[i - 1], m[i - 1]]) if i > 0
                            else self._last if self._last is not None
                            else np.concatenate([g[i], a[i], m[i]])
                        )  # fmt: skip
                    g[i], a[i], m[i] = self._held[:3], self._held[3:6], self._held[6:]
                else:
                    self._held = None
        elif t.size:
            self._held = None
        if t.size:
            self._last = np.concatenate([g[-1], a[-1], m[-1]])
        return g, a, m, clipped

    # ------------------------------------------------------------ autopilot

    def ekf_pull(self, t: np.ndarray) -> np.ndarray:
        """Rotation vectors (N, 3) that faults add to the autopilot's EKF estimate (rad, NED:
        small roll and pitch about the body axes at level flight)."""
        out = np.zeros((t.size, 3))
        for f in self.faults:
            pull = EKF_PULL_DEG.get(f.kind)
            if pull is None:
                continue
            on = f.active(t)
            ramp = np.clip((t[on] - f.start) / PULL_RAMP_S, 0.0, 1.0)[:, None]
            out[on] += ramp * np.radians([pull[0], pull[1], 0.0])
        return out

    def gps_offset(self, t: np.ndarray) -> np.ndarray:
        out = np.zeros((t.size, 3))
        out[self.window("gps-glitch", t), 0] = GPS_JUMP_N
        return out

    def texts(self) -> list[tuple[float, int, str]]:
        """``(t, MAV_SEVERITY, text)`` the autopilot says about the faults."""
        out = []
        for f in self.faults:
            if f.kind == "vibration":
                out += [
                    (f.start + 1.0, 2, "Vibration compensation ON"),
                    (f.start + 2.0, 2, "EKF3 lane switch 1"),
                    (f.start + 2.0, 4, "EKF primary changed:1"),
                    (f.end + 1.0, 2, "Vibration compensation OFF"),
                ]
            elif f.kind == "gps-glitch":
                out += [
                    (f.start + 0.4, 2, "GPS Glitch or Compass error"),
                    (f.end, 2, "Glitch cleared"),
                ]
        return out

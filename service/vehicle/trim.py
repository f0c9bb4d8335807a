"""The autopilot's trim: the rotation from its board's frame, which its IMU samples are
in, to the vehicle's, which it reports its attitude in.

ArduPilot's ``AHRS_TRIM_X`` and ``AHRS_TRIM_Y`` (rad, roll and pitch) are set where the
board is not mounted level with the airframe (the accelerometer calibration's "level"
step sets them). ``AP_AHRS`` builds ``from_euler(trim_x, trim_y, 0)`` as the rotation
from the board's body to the vehicle's and reports every backend's attitude (EKF, DCM)
turned by it: ``[NB]_vehicle = [NB]_board R(trim)^T``. RAW_IMU, SCALED_IMU and the
DataFlash IMU are the board's. Our estimate, made from those samples, is the board's;
it is compared, scored and reported as the vehicle's, turned the same way: a 1 deg
trim left out is 1 deg of difference from the autopilot in every sample, which no
estimator can remove. The gyro-only propagators run in the vehicle's frame too, on the
board's rates turned into it (``q_v = q_b (x) conj(t)`` moves with the rate ``R(t) w_b``)."""

from __future__ import annotations

import math

from mavkin.kinematics.scalar import attitude_to_quat, body_to_nav, times_conjugate

TRIM_PARAMETERS = ("AHRS_TRIM_X", "AHRS_TRIM_Y")
TRIM_LIMIT_RAD = math.radians(10.0)  # AP_AHRS_TRIM_LIMIT: no trim is larger


class BoardTrim:
    """The trim in use (roll, pitch, rad; none until the vehicle's parameters say it) and
    our attitude turned by it."""

    def __init__(self) -> None:
        self.roll = self.pitch = 0.0
        self._q: list[float] | None = None  # R(trim), None for no trim

    def set(self, name: str, value: float) -> None:
        """One of :data:`TRIM_PARAMETERS` (rad), as the vehicle's parameters have it."""
        v = max(-TRIM_LIMIT_RAD, min(TRIM_LIMIT_RAD, value))
        if name == "AHRS_TRIM_X":
            self.roll = v
        elif name == "AHRS_TRIM_Y":
            self.pitch = v
        else:
            raise ValueError(f"not a trim parameter: {name!r}")
        zero = self.roll == 0.0 and self.pitch == 0.0
        self._q = None if zero else attitude_to_quat(self.roll, self.pitch, 0.0)

    def vehicle(self, q) -> list[float]:
        """The vehicle's attitude ``[w, x, y, z]`` of the board's ``q`` (``[NB] = R(q)``)."""
        return q if self._q is None else times_conjugate(q, self._q)

    def rates(self, w):
        """The board's body rates ``w`` (rad/s, three) in the vehicle's body frame: ``w``
        itself without a trim (per IMU sample: nothing made for nothing)."""
        return w if self._q is None else body_to_nav(self._q, w)

    def summary(self) -> dict | None:
        """``roll_deg`` and ``pitch_deg`` of the trim in use; None without one."""
        if self._q is None:
            return None
        return {"roll_deg": round(math.degrees(self.roll), 3),
                "pitch_deg": round(math.degrees(self.pitch), 3), "from": "AHRS_TRIM"}  # fmt: skip

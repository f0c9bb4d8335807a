"""Deferred statistics, for ``analyze``: each sample kept in flat arrays, the statistics
computed once, with numpy, when they are asked for.

:class:`~mavkin.vehicle.compare.ErrorStats` keeps running sums, because the live service
shows them every second. A whole-log analysis needs them only at the end: appending a few
floats per sample costs a fraction of updating a dozen sums, and the arithmetic that turns
two attitudes into an error (3-2-1 angles of a quaternion, wrapping) runs as one batch.
Same definitions, same summaries (:func:`~mavkin.vehicle.compare.error_summary`): the
streaming and batch analyses agree to rounding (tests/test_batch.py).

Memory: 8 bytes a value, at most 8 values a sample (a one-hour 50 Hz log: 12 MB a series).
"""

from __future__ import annotations

import math
from array import array

import numpy as np
from mavkin.kinematics.scalar import quat_to_attitude
from mavkin.vehicle.compare import (
    SettledWindow,
    angle_summary,
    error_summary,
    euler_error_deg,
    settled_summary,
)

# what one sample holds, by the method that added it
_STRIDE = {"error": 3, "attitudes": 6, "quat": 7}


def euler_errors_deg(est: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``est - ref`` per axis in degrees, ``(N, 3)`` 3-2-1 angles (rad) in, roll and yaw
    wrapped to (-180, 180]: :func:`~mavkin.vehicle.compare.euler_error_deg` on arrays."""
    d = np.degrees(est - ref)
    for i in (0, 2):
        a = np.fmod(d[:, i] + 180.0, 360.0)
        a[a <= 0.0] += 360.0
        d[:, i] = a - 180.0
    return d


def quats_to_attitudes(q: np.ndarray) -> np.ndarray:
    """MAVLink ``(roll, pitch, yaw)`` of ``(N, 4)`` unit quaternions (scalar first), the
    formula of :func:`mavkin.kinematics.scalar.quat_to_attitude` on arrays."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((len(q), 3))
    out[:, 0] = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    out[:, 1] = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    out[:, 2] = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return out


def recent_start(t: np.ndarray, window_s: float) -> int:
    """Index of the first sample still in ErrorStats' recent window after the last add.

    ErrorStats drops samples from the front of its window while the front is older than
    ``window_s`` before, or later than, the sample just added: replayed here on the times."""
    n = len(t)
    if n == 0:
        return 0
    if n == 1 or bool(np.all(t[1:] >= t[:-1])):
        # in time order no front sample is ever later than a new one
        return int(np.searchsorted(t, t[-1] - window_s, side="left"))
    front = 0
    tl = t.tolist()
    for k in range(n):
        tk = tl[k]
        lo = tk - window_s
        while front < k and (tl[front] < lo or tl[front] > tk):
            front += 1
    return front


class DeferredErrorStats:
    """:class:`~mavkin.vehicle.compare.ErrorStats`' twin: stores, computes at the end.

    ``add(t, err)`` takes an error (deg); ``add_attitudes(t, est, ref)`` two sets of 3-2-1
    angles (rad); ``add_quat(t, q, ref)`` a quaternion and the angles it is compared with.
    One object takes one kind. Whether a sample is in the settled window is decided as it
    is added, as in ErrorStats."""

    deferred = True

    def __init__(
        self, window_s: float = 10.0, settled: SettledWindow | None = None, yaw: bool = True
    ) -> None:
        self.window_s = window_s
        self.settled = settled
        self.yaw = yaw
        self._t = array("d")
        self._in = array("b")  # 1: in the settled window when added
        self._v = array("d")
        self._kind: str | None = None
        self._cache: tuple[int, np.ndarray, np.ndarray] | None = None

    def _take(self, kind: str, t: float) -> None:
        if self._kind != kind:
            if self._kind is not None:
                raise ValueError(f"this statistic holds {self._kind!r}, not {kind!r}")
            self._kind = kind
        self._t.append(t)
        sw = self.settled
        self._in.append(1 if sw is not None and sw.start is not None and t >= sw.start else 0)

    def add(self, t: float, err: tuple[float, float, float]) -> tuple[float, float, float]:
        self._take("error", t)
        self._v.extend(err)
        return err

    def add_attitudes(self, t: float, est, ref) -> None:
        self._take("attitudes", t)
        self._v.extend(est)
        self._v.extend(ref)

    def add_quat(self, t: float, q, ref) -> None:
        self._take("quat", t)
        self._v.extend(q)
        self._v.extend(ref)

    @property
    def n(self) -> int:
        return len(self._t)

    @property
    def last(self) -> tuple[float, float, float] | None:
        """The latest error (deg), or None."""
        if not self._t:
            return None
        k = _STRIDE[self._kind]
        row = self._v[-k:]
        if self._kind == "error":
            return tuple(row)
        if self._kind == "attitudes":
            return euler_error_deg(row[:3], row[3:])
        return euler_error_deg(quat_to_attitude(*row[:4]), row[4:])

    def errors(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, err)``: the session times (s) and the ``(N, 3)`` errors (deg) added."""
        n = self.n
        if self._cache is not None and self._cache[0] == n:
            return self._cache[1], self._cache[2]
        t = np.frombuffer(self._t, dtype=float).copy()
        if not n:
            err = np.empty((0, 3))
        else:
            v = np.frombuffer(self._v, dtype=float).reshape(n, _STRIDE[self._kind])
            if self._kind == "error":
                err = v.copy()
            elif self._kind == "attitudes":
                err = euler_errors_deg(v[:, :3], v[:, 3:])
            else:
                err = euler_errors_deg(quats_to_attitudes(v[:, :4]), v[:, 4:])
        self._cache = (n, t, err)
        return t, err

    def rms(self) -> tuple[float, float, float] | None:
        if not self.n:
            return None
        _, err = self.errors()
        return tuple(math.sqrt(s / self.n) for s in _sum_sq(err))

    def summary(self) -> dict | None:
        n = self.n
        if not n:
            return None
        t, err = self.errors()
        k = recent_start(t, self.window_s)
        settled = self._settled(err) if self.settled is not None else None
        return error_summary(
            n, _sum_sq(err), np.abs(err).max(axis=0).tolist(), n - k, _sum_sq(err[k:]),
            settled, self.yaw,
        )  # fmt: skip

    def settled_summary(self) -> dict | None:
        return settled_summary(*self._settled(self.errors()[1]), self.yaw)

    def _settled(self, err: np.ndarray) -> tuple[int, list[float], list[float]]:
        sel = err[np.frombuffer(self._in, dtype=np.int8).astype(bool)]
        if not len(sel):
            return 0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        return len(sel), _sum_sq(sel), np.abs(sel).max(axis=0).tolist()


def _sum_sq(err: np.ndarray) -> list[float]:
    return (err * err).sum(axis=0).tolist() if len(err) else [0.0, 0.0, 0.0]


class DeferredAngleStats:
    """:class:`~mavkin.vehicle.compare.AngleStats`' twin: the rotation angle (deg) between
    pairs of unit quaternions, kept as the pairs and computed at the end."""

    deferred = True

    def __init__(self) -> None:
        self._v = array("d")

    @property
    def n(self) -> int:
        return len(self._v) // 8

    def add_quats(self, q1, q2) -> None:
        self._v.extend(q1)
        self._v.extend(q2)

    def angles(self) -> np.ndarray:
        """The angles (deg), in the order added."""
        v = np.frombuffer(self._v, dtype=float).reshape(-1, 8)
        d = np.abs((v[:, :4] * v[:, 4:]).sum(axis=1))
        return np.degrees(2.0 * np.arccos(np.minimum(1.0, d)))

    def summary(self) -> dict | None:
        if not self.n:
            return None
        a = self.angles()
        return angle_summary(self.n, float((a * a).sum()), float(a.max()))

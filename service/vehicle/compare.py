"""What the comparison statistics share: the error of two attitudes, the settled window,
the summaries' definitions (the statistics that gather and sum the samples are
:mod:`mavkin.vehicle.deferred` and :mod:`mavkin.vehicle.deferred_angles`), and the dead
reckoning's distance statistics; the alarms on them are in
:mod:`mavkin.vehicle.divergence`."""

from __future__ import annotations

import math
from collections import deque

AXES = ("roll", "pitch", "yaw")


def wrap_deg(a: float) -> float:
    """Wrap an angle in degrees to (-180, 180]."""
    a = math.fmod(a + 180.0, 360.0)
    if a <= 0.0:
        a += 360.0
    return a - 180.0


def euler_error_deg(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    """``a - b`` per axis in degrees (rad in), yaw and roll wrapped to (-180, 180]."""
    return (
        wrap_deg(math.degrees(a[0] - b[0])),
        math.degrees(a[1] - b[1]),
        wrap_deg(math.degrees(a[2] - b[2])),
    )


SETTLE_S = 30.0  # s of autopilot reports (and of GPS, if any) before the settled window


class SettledWindow:
    """The settled part of a flight, shared by every statistic of a vehicle so that all are
    over the same time span (session time, s).

    It starts once three things hold: our filter has finished initialising and has a
    heading reference; the autopilot has reported its attitude for ``settle_s``; and, if
    the vehicle has sent a 3-D GPS fix, ``settle_s`` have passed since its first (the
    autopilot's EKF converges over that time). A reboot ends it until they hold again.
    """

    def __init__(self, settle_s: float = SETTLE_S) -> None:
        self.settle_s = settle_s
        self.first_start: float | None = None  # when it first began
        self.total_s = 0.0  # settled time before the current stretch
        self.closed: deque[tuple[float, float]] = deque(maxlen=256)  # stretches ended by reboots
        self.reset()

    def reset(self) -> None:
        """A reboot: the estimators start again, and so does the wait."""
        if getattr(self, "start", None) is not None and self._last is not None:
            self.total_s += max(0.0, self._last - self.start)
            self.closed.append((self.start, self._last))
        self.start: float | None = None
        self._last: float | None = None
        self._attitude: float | None = None
        self._fix: float | None = None

    def attitude(self, ts: float) -> None:
        if self._attitude is None:
            self._attitude = ts

    def fix(self, ts: float) -> None:
        if self._fix is None:
            self._fix = ts

    def check(self, ts: float, ours_ready: bool) -> None:
        """Per IMU sample: begin the window when the conditions hold."""
        self._last = ts
        if self.start is not None or not ours_ready or self._attitude is None:
            return
        if ts - self._attitude < self.settle_s:
            return
        if self._fix is not None and ts - self._fix < self.settle_s:
            return
        self.start = ts
        if self.first_start is None:
            self.first_start = ts

    def spans(self) -> list[tuple[float, float]]:
        """The settled stretches so far, ``(start, end)`` in session time (s)."""
        out = list(self.closed)
        if self.start is not None and self._last is not None:
            out.append((self.start, self._last))
        return out

    def summary(self) -> dict:
        cur = 0.0 if self.start is None or self._last is None else self._last - self.start
        return {
            "start_s": None if self.first_start is None else round(self.first_start, 3),
            "duration_s": round(self.total_s + cur, 3),
            "rule": f"ours initialised with a heading, {self.settle_s:g} s of autopilot attitude "
            f"and {self.settle_s:g} s after the first 3-D fix (if any); a reboot restarts it",
        }


def error_summary(n: int, sq, mx, m: int, recent_sq, settled, yaw: bool) -> dict:
    """The summary of ``n`` errors (deg) with sums of squares ``sq`` and maxima ``mx`` per
    axis; ``m`` of them in the recent window with sums of squares ``recent_sq``;
    ``settled`` the ``(n, sq, max)`` of the settled window, or None without one; the yaw
    figures None unless ``yaw``; ``n`` at least 1. Written out key by key: a live status
    makes a dozen of these a vehicle a second."""
    out = settled_summary(n, sq, mx, yaw)  # the same first keys: RMS, samples, max
    if m:
        r0, r1, r2 = recent_sq
        out["roll_recent_rms_deg"] = round(math.sqrt(max(0.0, r0) / m), 4)
        out["pitch_recent_rms_deg"] = round(math.sqrt(max(0.0, r1) / m), 4)
        out["yaw_recent_rms_deg"] = round(math.sqrt(max(0.0, r2) / m), 4) if yaw else None
    else:
        out["roll_recent_rms_deg"] = out["pitch_recent_rms_deg"] = None
        out["yaw_recent_rms_deg"] = None
    if settled is not None:
        out["settled"] = settled_summary(*settled, yaw)
    return out


def settled_summary(n: int, sq, mx, yaw: bool) -> dict | None:
    """RMS and max over the settled window, or None before it began."""
    if not n:
        return None
    s0, s1, s2 = sq
    x0, x1, x2 = mx
    return {
        "roll_rms_deg": round(math.sqrt(s0 / n), 4),
        "pitch_rms_deg": round(math.sqrt(s1 / n), 4),
        "yaw_rms_deg": round(math.sqrt(s2 / n), 4) if yaw else None,
        "samples": n,
        "roll_max_deg": round(x0, 4),
        "pitch_max_deg": round(x1, 4),
        "yaw_max_deg": round(x2, 4) if yaw else None,
    }


def angle_between_deg(q1, q2) -> float:
    """Angle (deg) of the rotation between two quaternions, sign-insensitive."""
    d = abs(q1[0] * q2[0] + q1[1] * q2[1] + q1[2] * q2[2] + q1[3] * q2[3])
    return math.degrees(2.0 * math.acos(min(1.0, d)))


def angle_summary(n: int, sq: float, mx: float) -> dict | None:
    if not n:
        return None
    return {
        "angle_rms_deg": round(math.sqrt(sq / n), 4),
        "angle_max_deg": round(mx, 4),
        "samples": n,
    }


class DistanceStats:
    """RMS, max and last of a position error against GPS (m); the same over the settled
    window when one is given."""

    def __init__(self, settled: SettledWindow | None = None) -> None:
        self.sq = 0.0
        self.n = 0
        self.max = 0.0
        self.final = None
        self.settled = settled
        self.s_sq = 0.0
        self.s_n = 0
        self.s_max = 0.0

    def add(self, e: float, ts: float | None = None) -> None:
        self.sq += e * e
        self.n += 1
        self.max = max(self.max, e)
        self.final = e
        sw = self.settled
        if ts is not None and sw is not None and sw.start is not None and ts >= sw.start:
            self.s_sq += e * e
            self.s_n += 1
            self.s_max = max(self.s_max, e)

    def summary(self, distance: float) -> dict | None:
        if not self.n:
            return None
        return {
            "rms_error_m": round(math.sqrt(self.sq / self.n), 3),
            "max_error_m": round(self.max, 3),
            "final_error_m": round(self.final, 3),
            "distance_m": round(distance, 2),
            "fixes": self.n,
            "settled": None
            if not self.s_n
            else {
                "rms_error_m": round(math.sqrt(self.s_sq / self.s_n), 3),
                "max_error_m": round(self.s_max, 3),
                "fixes": self.s_n,
            },
        }

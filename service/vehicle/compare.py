"""Running comparison statistics (plain floats, per sample): errors, the settled window,
angles and distances; the alarms on them are in :mod:`mavkin.vehicle.divergence`."""

from __future__ import annotations

import math
from collections import deque

from mavkin.kinematics.scalar import quat_to_attitude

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


class ErrorStats:
    """RMS, max and a recent-window RMS of three error series (degrees); the same over the
    settled window when one is given. ``yaw=False`` for a reference that has no yaw.
    Running sums, for the live service; ``analyze`` uses the deferred twin
    (:class:`mavkin.vehicle.deferred.DeferredErrorStats`)."""

    deferred = False
    keep = False  # running sums keep no samples: no errors() for a plot

    def __init__(
        self, window_s: float = 10.0, settled: SettledWindow | None = None, yaw: bool = True
    ) -> None:
        self.n = 0
        self.sq = [0.0, 0.0, 0.0]
        self.max = [0.0, 0.0, 0.0]
        self.window_s = window_s
        self._recent: deque = deque()
        self._recent_sq = [0.0, 0.0, 0.0]
        self.last: tuple[float, float, float] | None = None
        self.settled = settled
        self.yaw = yaw
        self.s_n = 0
        self.s_sq = [0.0, 0.0, 0.0]
        self.s_max = [0.0, 0.0, 0.0]

    def add(self, t: float, err: tuple[float, float, float]) -> None:
        # unrolled: this runs about a dozen times per truth sample in analyze
        self.n += 1
        self.last = err
        e0, e1, e2 = err
        q0, q1, q2 = e0 * e0, e1 * e1, e2 * e2
        sq = self.sq
        sq[0] += q0
        sq[1] += q1
        sq[2] += q2
        rq = self._recent_sq
        rq[0] += q0
        rq[1] += q1
        rq[2] += q2
        a0, a1, a2 = abs(e0), abs(e1), abs(e2)
        mx = self.max
        if a0 > mx[0]:
            mx[0] = a0
        if a1 > mx[1]:
            mx[1] = a1
        if a2 > mx[2]:
            mx[2] = a2
        sw = self.settled
        if sw is not None and sw.start is not None and t >= sw.start:
            self.s_n += 1
            ss, sm = self.s_sq, self.s_max
            ss[0] += q0
            ss[1] += q1
            ss[2] += q2
            if a0 > sm[0]:
                sm[0] = a0
            if a1 > sm[1]:
                sm[1] = a1
            if a2 > sm[2]:
                sm[2] = a2
        rec = self._recent
        rec.append((t, err))
        lo = t - self.window_s
        while rec and (rec[0][0] < lo or rec[0][0] > t):
            _, old = rec.popleft()
            rq[0] -= old[0] * old[0]
            rq[1] -= old[1] * old[1]
            rq[2] -= old[2] * old[2]

    def add_attitudes(self, t: float, est, ref) -> tuple[float, float, float]:
        """The error of 3-2-1 angles ``est`` against ``ref`` (rad); returns it (deg)."""
        err = euler_error_deg(est, ref)
        self.add(t, err)
        return err

    def add_quat(self, t: float, q, ref) -> tuple[float, float, float]:
        """The error of quaternion ``q`` against 3-2-1 angles ``ref`` (rad); returns it (deg)."""
        return self.add_attitudes(t, quat_to_attitude(*q), ref)

    def rms(self) -> tuple[float, float, float] | None:
        if not self.n:
            return None
        return tuple(math.sqrt(s / self.n) for s in self.sq)

    def summary(self) -> dict | None:
        """The contract's ``{"roll_rms_deg", "pitch_rms_deg", "yaw_rms_deg", "samples"}`` plus extras."""
        if not self.n:
            return None
        m = len(self._recent)
        settled = None
        if self.settled is not None:
            settled = (self.s_n, self.s_sq, self.s_max)
        return error_summary(self.n, self.sq, self.max, m, self._recent_sq, settled, self.yaw)

    def settled_summary(self) -> dict | None:
        """RMS and max over the settled window, or None before it began."""
        return settled_summary(self.s_n, self.s_sq, self.s_max, self.yaw)


def error_summary(n: int, sq, mx, m: int, recent_sq, settled, yaw: bool) -> dict:
    """The summary of ``n`` errors (deg) with sums of squares ``sq`` and maxima ``mx`` per
    axis; ``m`` of them in the recent window with sums of squares ``recent_sq``;
    ``settled`` the ``(n, sq, max)`` of the settled window, or None without one; the yaw
    figures None unless ``yaw``; ``n`` at least 1. One definition for :class:`ErrorStats`
    and its deferred twin, written out key by key (a live status makes a dozen of these a
    vehicle a second)."""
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


class AngleStats:
    """RMS and max of an angle error (deg)."""

    def __init__(self) -> None:
        self.n = 0
        self.sq = 0.0
        self.max = 0.0

    def add(self, a: float) -> None:
        self.n += 1
        self.sq += a * a
        self.max = max(self.max, a)

    def add_quats(self, q1, q2) -> float:
        """The rotation angle between two unit quaternions; returns it (deg)."""
        a = angle_between_deg(q1, q2)
        self.add(a)
        return a

    def summary(self) -> dict | None:
        return angle_summary(self.n, self.sq, self.max)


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

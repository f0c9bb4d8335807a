"""GPS velocity matching: the tilt (and heading) error of an attitude, once per GPS fix.

As ArduPilot's DCM does it: the change of GPS velocity between two fixes, less gravity,
is what the accelerometers should have integrated, rotated to NED with the attitude
estimate, over the same interval shifted by the GPS delay. The rotation that takes the
measured integral onto the expected one is the attitude's error. The delay is estimated
from the data unless given: the candidate whose shifted integral has matched the GPS
velocity changes best. Frames: body FRD, navigation NED; m/s, m/s^2, rad, s. Plain floats.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .deadreckoning import STANDARD_GRAVITY as G

if TYPE_CHECKING:
    from .complementary_settings import ComplementarySettings

_EDGE_S = 1e-7  # s: far below any IMU interval, far above the rounding of times in s


@dataclass(frozen=True, slots=True)
class Match:
    """One fix's result: ``error`` the rotation (nav frame, rad) that takes the measured
    integral onto the expected one, its down component the heading error when that was
    split off (else 0); ``weight`` 0..1 from how well the integral's length fits;
    ``heading_error`` (rad) when the horizontal acceleration made it observable."""

    error: tuple[float, float, float]
    weight: float
    heading_error: float | None
    # what was compared, for the bias estimate (:mod:`.accelbias`): the accelerometer's
    # integral and the GPS's ``dv - g dt`` (nav, m/s) over ``span`` s, and our attitude
    # in the middle of the (delayed) window
    measured: tuple[float, float, float] = (0.0, 0.0, 0.0)
    expected: tuple[float, float, float] = (0.0, 0.0, 0.0)
    span: float = 0.0
    q_mid: tuple | None = None
    samples: int = 0  # IMU samples in the window: span / dt unless some were missing


def scan_window(hist, t0: float, t: float, cands, oldest: float, mid: float):
    """The history's ``[NB] f dt`` summed over ``(t0 - d, t - d]`` for each candidate delay
    ``d``, newest first, back to ``oldest``: per candidate ``[north, east, down, the first
    sample's time or None, samples]``, and the attitude of the newest sample at or before
    ``mid`` (None if none). The loop of :meth:`VelocityMatch._window_sums`."""
    sums = [[0.0, 0.0, 0.0, None, 0] for _ in cands]
    q_mid = None
    for ts, ix, iy, iz, q in reversed(hist):
        if ts <= oldest:
            break
        if q_mid is None and ts <= mid:
            q_mid = q
        for k, d in enumerate(cands):
            if t0 - d < ts <= t - d:
                acc = sums[k]
                acc[3] = ts  # going backwards: ends as the first sample in the window
                acc[4] += 1
                acc[0] += ix
                acc[1] += iy
                acc[2] += iz
    return sums, q_mid


class VelocityMatch:
    """``increment(t, ...)`` per IMU sample once :attr:`started`; ``fix(t, vel_ned)`` per
    GPS velocity. Reads its delays and thresholds from the filter's settings."""

    def __init__(self, settings: ComplementarySettings) -> None:
        self.settings = s = settings
        # (t, [NB] f dt north, east, down, q) per IMU sample
        self.hist: deque = deque(maxlen=2048)
        self._prev: tuple[float, tuple] | None = None
        self._last_dv: tuple[float, float] | None = None
        self._delay_score = [0.0] * len(s.gps_delay_candidates)
        cands = s.gps_delay_candidates
        self._delay_index = cands.index(0.1) if 0.1 in cands else 0
        self._delay_updates = 0
        self.delay: float | None = None  # s, the delay in use once a fix has been matched

    @property
    def delay_chosen(self) -> bool:
        """The delay is given, or has been scored on enough velocity changes to be chosen."""
        return self.settings.gps_delay is not None or self._delay_updates >= 25

    @property
    def started(self) -> bool:
        """From the first GPS velocity on, the IMU's increments are kept."""
        return self._prev is not None

    def fix(self, t: float, vel_ned, split_heading: bool) -> Match | None:
        """A new GPS velocity (NED m/s; the down component may be None). With
        ``split_heading`` (no compass to give it), the turn about the vertical from the
        measured to the expected horizontal integral is taken as a heading error and
        split off, so that it is not taken for tilt. None: nothing to match yet."""
        prev = self._prev
        self._prev = (t, tuple(vel_ned))
        if prev is None:
            return None
        t0, v0 = prev
        span = t - t0
        if span <= 0 or span > 1.0:
            return None
        vd1, vd0 = vel_ned[2], v0[2]
        dvd = vd1 - vd0 if vd1 is not None and vd0 is not None else 0.0
        ex_n, ey_n, ez_n = vel_ned[0] - v0[0], vel_ned[1] - v0[1], dvd - G * span
        self._last_dv = (ex_n, ey_n)
        sums = self._window_sums(t0, t)
        if sums is None:
            return None  # the IMU history does not cover the interval
        fx, fy, fz, q_mid, n = sums
        measured = (fx, fy, fz)
        # rotation vector from measured (f) onto expected (e): f x e / (|f| |e|)
        nf = math.sqrt(fx * fx + fy * fy + fz * fz)
        ne = math.sqrt(ex_n * ex_n + ey_n * ey_n + ez_n * ez_n)
        if nf < 0.5 * G * span or ne < 0.5 * G * span:
            return None
        # the heading error is observable while accelerating horizontally
        cz = 0.0
        he = None
        nh = math.hypot(ex_n, ey_n)
        if nh >= self.settings.gps_heading_min_accel * span and math.hypot(fx, fy) > 0.5 * nh:
            he = math.atan2(fx * ey_n - fy * ex_n, fx * ex_n + fy * ey_n)
            if split_heading:
                c, sn = math.cos(he), math.sin(he)
                fx, fy = c * fx - sn * fy, sn * fx + c * fy
                cz = he
        cx = (fy * ez_n - fz * ey_n) / (nf * ne)
        cy = (fz * ex_n - fx * ez_n) / (nf * ne)
        # an accelerometer whose integral is too long or short for the GPS velocity change
        # (a scale error, rectified vibration, clipping) tilts us wrongly: weigh it down
        dev = (nf / ne - 1.0) / self.settings.gps_norm_sigma
        return Match(
            (cx, cy, cz), math.exp(-0.5 * dev * dev), he, measured, (ex_n, ey_n, ez_n), span,
            q_mid, n,
        )  # fmt: skip

    def _window_sums(self, t0: float, t: float) -> tuple[float, float, float, tuple, int] | None:
        """``[NB] f dt`` summed over ``(t0 - delay, t - delay]``, for the delay in use, and
        the attitude of the sample in the middle of that window and the samples in it; with
        ``gps_delay`` None (automatic) also scores every candidate delay and keeps
        the one whose integral has matched the GPS velocity changes best."""
        s = self.settings
        cands = s.gps_delay_candidates if s.gps_delay is None else (s.gps_delay,)
        span = t - t0
        # Samples often fall on a window's edges (a GPS fix on the IMU's clock, delays a
        # whole number of samples): ``t0 - d`` rounds either way, and a sample at an edge
        # went in or out by chance, one sample too many or too few, for some delays more
        # often than others. Shifting the edges by far less than a sample decides every tie
        # alike: a sample at the window's end is in, one at its start is out.
        t0 += _EDGE_S
        t += _EDGE_S
        oldest = t0 - max(cands)
        hist = self.hist
        while hist and hist[0][0] <= oldest - 1.0:
            hist.popleft()  # older than any window can reach
        use = self._delay_index if s.gps_delay is None else 0
        mid = 0.5 * (t0 + t) - cands[use]
        sums, q_mid = scan_window(hist, t0, t, cands, oldest, mid)
        pick = sums[use]
        if pick[3] is None or pick[3] - (t0 - cands[use]) > 0.2 * span:
            return None
        if s.gps_delay is None:
            vd = self._last_dv
            # the delay shows only while the velocity changes: at a steady velocity every
            # candidate fits alike and the scores would learn the accelerometer's noise
            if vd is not None and math.hypot(vd[0], vd[1]) >= s.gps_delay_min_dv:
                for k, acc in enumerate(sums):
                    if acc[3] is not None and acc[3] - (t0 - cands[k]) <= 0.2 * span:
                        r = (acc[0] - vd[0]) ** 2 + (acc[1] - vd[1]) ** 2
                        self._delay_score[k] += 0.02 * (r - self._delay_score[k])
                self._delay_updates += 1
                if self._delay_updates >= 25:
                    self._delay_index = min(range(len(cands)), key=self._delay_score.__getitem__)
        self.delay = cands[use if s.gps_delay is not None else self._delay_index]
        return pick[0], pick[1], pick[2], q_mid, pick[4]

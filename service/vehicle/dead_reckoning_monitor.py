"""Dead reckoning (planar and strapdown) scored against GPS, and the GPS-outage drill.

At each fix both are scored, then restarted (planar) or corrected (strapdown).
During a drill the estimators do not see GPS; at its end the free-running
dead reckoning is scored against the hidden fix.
"""

from __future__ import annotations

import math

from mavkin.events import GpsFix
from mavkin.kinematics.navigation import (
    StrapdownSettings,
    planar_dead_reckoner,
    strapdown_navigator,
)
from mavkin.kinematics.scalar import wrap_pi
from mavkin.vehicle.compare import DistanceStats, SettledWindow
from mavkin.vehicle.series import SeriesRecorder
from mavkin.vehicle.updates import PositionUpdate

DR_KEYS = ("vs_gps", "strapdown_vs_gps", "outage")  # what scores() gives


class DeadReckoningMonitor:
    def __init__(
        self,
        strapdown: StrapdownSettings,
        outage: tuple[float, float] | None,
        series: SeriesRecorder | None,
        settled: SettledWindow | None = None,
    ) -> None:
        self._strapdown_settings = strapdown
        self.outage = outage  # (start, seconds) in session time
        self.series = series
        self.planar_stats = DistanceStats(settled)
        self.strapdown_stats = DistanceStats(settled)
        self.outage_result: dict | None = None
        self.reset()

    def reset(self) -> None:
        self.planar = planar_dead_reckoner()
        self.strap = strapdown_navigator(self._strapdown_settings)
        self._track: list[tuple[float, float, float]] = []

    def hidden(self, ts: float) -> bool:
        """Whether GPS is hidden from the estimators at session time ``ts`` (a drill)."""
        o = self.outage
        return o is not None and o[0] <= ts < o[0] + o[1]

    def drill(self, start: float, seconds: float) -> None:
        """Start a new drill (the last result is replaced when it ends)."""
        self.outage = (start, seconds)
        self.outage_result = None
        self._track = []

    def imu(self, t: float, q, accel, yaw: float, prev_yaw, dt: float, u, ned_last) -> None:
        """Propagate both with one IMU sample (``u``: forward speed, m/s, or None)."""
        if not self.planar.started and ned_last is not None:
            self.planar.restart(ned_last[0], ned_last[1], t)
        if u is not None:
            # heading rate in the navigation frame over this step (not the body z rate)
            rate = wrap_pi(yaw - prev_yaw) / dt if prev_yaw is not None and dt > 0 else 0.0
            self.planar.step(t, yaw, u, 0.0, rate)
        self.strap.step(t, q, accel)

    def hidden_fix(self, ts: float, ned) -> None:
        self._track.append((ts, ned[0], ned[1]))

    def fix(self, ev: GpsFix, ts: float, ned, t_imu: float | None) -> None:
        """A fix the estimators see: end a drill, score, then restart and correct."""
        o = self.outage
        if o is not None and self._track and self.outage_result is None:
            self._score_drill(o, ned)
        planar, strap = self.planar, self.strap
        if planar.started:
            self.planar_stats.add(math.hypot(planar.x - ned[0], planar.y - ned[1]), ts)
        if strap.started:
            self.strapdown_stats.add(math.hypot(strap.p[0] - ned[0], strap.p[1] - ned[1]), ts)
        if self.series is not None:
            self.series.fix(
                ts,
                ned,
                (planar.x, planar.y) if planar.started else None,
                tuple(strap.p) if strap.started else None,
            )
        planar.restart(ned[0], ned[1], ev.t)
        v = ev.vel_ned
        vfix = None if v is None else (v[0], v[1], v[2] if v[2] is not None else strap.v[2])
        if not strap.started:
            strap.start(ned, vfix or (0.0, 0.0, 0.0), t_imu or ev.t)
        else:
            strap.correct(ned, vfix, 0.0)

    def _score_drill(self, o: tuple[float, float], ned) -> None:
        track = self._track
        dist = sum(
            math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(track, track[1:], strict=False)
        )
        p, s = self.planar, self.strap
        err = math.hypot(p.x - ned[0], p.y - ned[1]) if p.started else None
        serr = math.hypot(s.p[0] - ned[0], s.p[1] - ned[1]) if s.started else None
        self.outage_result = {
            "start_s": o[0], "seconds": o[1],
            "error_m": None if err is None else round(err, 3),
            "distance_m": round(dist + math.hypot(ned[0] - track[-1][1], ned[1] - track[-1][2]), 2),
            "strapdown_error_m": None if serr is None else round(serr, 3),
        }  # fmt: skip

    def scores(self, distance_m: float) -> dict:
        """Planar and strapdown dead reckoning against GPS (m; ``distance_m`` flown) and
        the last drill's result, under the keys of :data:`DR_KEYS`."""
        return {
            "vs_gps": self.planar_stats.summary(distance_m),
            "strapdown_vs_gps": self.strapdown_stats.summary(distance_m),
            "outage": self.outage_result,
        }

    def update(self, ev: GpsFix, outage: bool) -> PositionUpdate:
        return PositionUpdate(
            ev.t, ev.t_host, (self.planar.x, self.planar.y), tuple(self.strap.p), outage
        )

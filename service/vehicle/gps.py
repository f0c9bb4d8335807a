"""GPS and speed as the estimators use them: new fixes only, home, NED about it,
the kinematic acceleration between fixes, and the autopilot's speed and climb."""

from __future__ import annotations

import math
from collections import deque

from mavkin.events import GpsFix, Speed
from mavkin.kinematics.scalar import geodetic_to_ned

STILL_SPEED = 0.5  # m/s: below this, a fix may repeat its position
# s: a fix this much older than the last is a reordered datagram, dropped; further back,
# the receiver's clock was reset (a GPS reboot), and its fixes are taken again
LATE_S = 2.0
# What no vehicle mavkin monitors does: faster than 300 m/s (over Mach 0.85), or 10 g
# between two fixes a second apart. A fix that implies either is a glitch or a forgery:
# taken, a teleport of 1,000 km would put the dead reckoning far off for the rest of a
# session. A GPS error of tens of metres is the autopilot's EKF's business, not this.
MAX_SPEED = 300.0  # m/s
MAX_ACCEL = 100.0  # m/s^2
JUMP_SLACK_M = 50.0  # m of position noise allowed on top of MAX_SPEED * dt
# s: fixes that keep disagreeing with the last good one this long are the truth (the
# vehicle is there; the fix before was the wrong one), and are taken again
REANCHOR_S = 5.0


class GpsTrack:
    def __init__(self) -> None:
        self.home: tuple[float, float, float] | None = None  # lat, lon (rad), alt (m)
        self.distance = 0.0  # horizontal track length (m), across segments
        self.late = 0  # fixes older than the last by their fix time (reordered), dropped
        self.impossible = 0  # new fixes dropped as physically impossible (see MAX_SPEED)
        self.reset()

    def reset(self) -> None:
        self.last: GpsFix | None = None  # the last fix used by the estimators
        self.last_t: float | None = None
        self.acc: tuple[float, float, float] | None = None
        self.ned_last: tuple[float, float, float] | None = None
        self.speed: Speed | None = None
        self._climb: deque = deque(maxlen=64)
        self._key = None
        self._fix_time: float | None = None
        self._good: GpsFix | None = None  # the last fix that passed :meth:`implausible`
        self._bad_since: float | None = None  # vehicle time of the first fix refused since

    def is_new(self, ev: GpsFix) -> bool:
        """A 3-D fix we have not seen (GPS_RAW_INT is sent faster than fixes come).

        A fix that says something else is new. One that says the same is new too when its
        fix time moved and the vehicle stands still (under 0.5 m/s): standing on the
        ground, every field repeats, and without the time those fixes were taken for one,
        stopping velocity matching just where a vibrating, landed vehicle needs it. A
        vehicle in motion cannot give the same position twice, so there the same fields
        are a repeat, whatever the time says (some senders stamp the time of sending).
        A fix older than the last by its fix time (up to :data:`LATE_S`) came late, from a
        reordered datagram: taken, it would match the old velocity against the new
        interval; it is dropped and counted in :attr:`late`."""
        if ev.fix_type < 3:
            return False
        if ev.fix_time is not None and self._fix_time is not None:
            if 0.0 < self._fix_time - ev.fix_time <= LATE_S:
                self.late += 1
                return False
        key = (ev.lat, ev.lon, ev.alt, ev.ground_speed)
        moved_on = ev.fix_time is not None and ev.fix_time != self._fix_time
        self._fix_time = ev.fix_time
        if key != self._key:
            self._key = key
            return True
        return moved_on and (ev.ground_speed or 0.0) < STILL_SPEED

    def implausible(self, ev: GpsFix) -> str | None:
        """Why a new fix cannot be where the vehicle is, in words, or None (then it is the
        new reference). Its reported speed, and its distance and change of velocity from
        the last good fix, are held against :data:`MAX_SPEED` and :data:`MAX_ACCEL`."""
        problem = None
        v = ev.vel_ned
        speed = math.hypot(v[0], v[1]) if v is not None else (ev.ground_speed or 0.0)
        good = self._good
        if speed > MAX_SPEED:
            problem = f"a reported speed of {speed:.0f} m/s"
        elif good is not None and ev.t > good.t:
            dt = ev.t - good.t
            n, e, _ = geodetic_to_ned(ev.lat, ev.lon, ev.alt, good.lat, good.lon, good.alt)
            dist = math.hypot(n, e)
            if dist > MAX_SPEED * dt + JUMP_SLACK_M:
                problem = f"a jump of {dist:,.0f} m in {dt:.2f} s ({dist / dt:,.0f} m/s)"
            elif v is not None and good.vel_ned is not None and dt <= 1.0:
                gv = good.vel_ned
                dv = math.hypot(v[0] - gv[0], v[1] - gv[1]) / dt
                if dv > MAX_ACCEL:
                    problem = f"an acceleration of {dv:.0f} m/s^2"
        if problem is not None:
            if self._bad_since is None:
                self._bad_since = ev.t
            if ev.t - self._bad_since < REANCHOR_S:
                self.impossible += 1
                return problem
        self._good, self._bad_since = ev, None
        return None

    def place(self, ev: GpsFix) -> tuple[float, float, float]:
        """NED (m) of a new fix about home (the first fix is home); adds to the distance."""
        if self.home is None:
            self.home = (ev.lat, ev.lon, ev.alt)
        ned = geodetic_to_ned(ev.lat, ev.lon, ev.alt, *self.home)
        prev = self.ned_last
        if prev is not None:
            self.distance += math.hypot(ned[0] - prev[0], ned[1] - prev[1])
        self.ned_last = ned
        return ned

    def use(self, ev: GpsFix) -> None:
        """A fix the estimators take: kinematic acceleration from the one before (down: 0
        when unknown)."""
        v = ev.vel_ned
        last = self.last
        if (
            v is not None
            and last is not None
            and last.vel_ned is not None
            and 0 < ev.t - self.last_t <= 1.0
        ):
            dt = ev.t - self.last_t
            lv = last.vel_ned
            ad = (v[2] - lv[2]) / dt if v[2] is not None and lv[2] is not None else 0.0
            self.acc = ((v[0] - lv[0]) / dt, (v[1] - lv[1]) / dt, ad)
        else:
            self.acc = None
        self.last = ev
        self.last_t = ev.t

    def take_speed(self, ev: Speed) -> None:
        self.speed = ev
        self._climb.append((ev.t, ev.climb))

    def velocity_for_filter(self, ev: GpsFix, fresh_s: float, gps_delay: float):
        """The fix's NED velocity (m/s) for velocity matching, or None. GPS_RAW_INT has no
        vertical velocity: the autopilot's climb rate (VFR_HUD, if recent) at the time the
        fix describes (it lags by the GPS delay) stands in for it."""
        v = ev.vel_ned
        if v is None:
            return None
        sp = self.speed
        if v[2] is None and sp is not None and ev.t - sp.t <= fresh_s:
            v = (v[0], v[1], -self.climb_at(ev.t - gps_delay))
        return v

    def fresh_velocity(self, t: float, fresh_s: float):
        """``(vel_ned, acc_ned)`` of the last fix if it is recent, else ``(None, None)``."""
        if self.last is None or t - self.last_t > fresh_s:
            return None, None
        v = self.last.vel_ned
        if v is None:
            return None, None
        return (v[0], v[1], v[2] if v[2] is not None else 0.0), self.acc

    def climb_at(self, t: float) -> float:
        """VFR_HUD climb rate (m/s, up) interpolated at vehicle time ``t``."""
        h = self._climb
        prev = None
        for ti, c in reversed(h):
            if ti <= t:
                if prev is None or prev[0] == ti:
                    return c
                a = (t - ti) / (prev[0] - ti)
                return c + a * (prev[1] - c)
            prev = (ti, c)
        return h[0][1] if h else 0.0

    def forward_speed(self, t: float, fresh_s: float) -> float | None:
        """Ground speed (m/s) from VFR_HUD, else from GPS, if recent."""
        sp = self.speed
        if sp is not None and t - sp.t <= fresh_s:
            return sp.ground_speed
        g = self.last
        if g is not None and g.ground_speed is not None and t - self.last_t <= fresh_s:
            return g.ground_speed
        return None

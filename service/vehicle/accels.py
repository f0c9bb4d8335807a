"""Which accelerometer is our tilt reference: the feeding IMU's, or a spare IMU's.

Autopilots carry two or three IMUs, and one of them can go wrong alone: on the shared
vibration SITL flight, after touchdown with the motors still running, the first IMU reads
0.87 g with 15 deg of false tilt while the second reads 0.96 g and 3 deg. ArduPilot's DCM
takes the accelerometer that agrees best with its reference; so do we, by the one test
that needs no reference: over a few seconds the mean specific force of a vehicle that is
not falling or climbing harder and harder is g, whatever it does meanwhile. The gyro
always comes from the feeding IMU (its rate and integration are what every estimator
uses); only the accelerometer is swapped, with hysteresis so that noise cannot toggle it.

Per sample, plain floats (m/s^2, body FRD, vehicle time in s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavkin.events import ImuSample
from mavkin.kinematics import STANDARD_GRAVITY as G


@dataclass
class AccelChoiceSettings:
    norm_tau: float = 3.0  # s, of the running mean |f| of each accelerometer
    switch_deviation: float = 0.03  # fraction of g: the feeding IMU's mean |f| this far off g...
    switch_ratio: float = 0.5  # ...and a spare's deviation below this fraction of it: swap
    hold_s: float = 2.0  # s a choice is kept at least (no toggling on noise)
    fresh_s: float = 0.1  # s: a spare's sample older than this is not used
    min_rate_hz: float = 20.0  # a spare slower than this is never used (held too long)


class _Track:
    __slots__ = ("accel", "t", "mean", "rate_dt")

    def __init__(self, accel, t: float) -> None:
        self.accel = accel
        self.t = t
        self.mean = math.sqrt(accel[0] ** 2 + accel[1] ** 2 + accel[2] ** 2)
        self.rate_dt = 0.0

    def take(self, accel, t: float, tau: float) -> None:
        dt = t - self.t
        if dt > 0.0:
            self.rate_dt = dt if self.rate_dt == 0.0 else self.rate_dt + 0.05 * (dt - self.rate_dt)
            n = math.sqrt(accel[0] ** 2 + accel[1] ** 2 + accel[2] ** 2)
            self.mean += min(1.0, dt / tau) * (n - self.mean)
        self.accel = accel
        self.t = t

    def deviation(self) -> float:
        return abs(self.mean / G - 1.0)


class AccelChoice:
    """``spare(ev)`` for every IMU sample that does not feed the estimators; ``choose(ev)``
    for every one that does: returns the accelerometer to use. ``source`` names it."""

    def __init__(self, settings: AccelChoiceSettings | None = None) -> None:
        self.settings = settings or AccelChoiceSettings()
        self.switches = 0  # changes of source since the start, a restart's drop included
        self.source: tuple[str, int] | None = None
        self.reset()

    def reset(self) -> None:
        """A restart of the estimators: back to our own accelerometer, nothing learnt."""
        if self.source is not None:
            self.switches += 1
        self._spares: dict[tuple[str, int], _Track] = {}
        self._own: _Track | None = None
        self.source = None  # None: the feeding IMU's own
        self._since = -math.inf

    @property
    def name(self) -> str | None:
        """The spare in use as ``"SCALED_IMU2"`` (``"HIGHRES_IMU[1]"``), or None."""
        if self.source is None:
            return None
        src, inst = self.source
        return f"{src}[{inst}]" if src == "HIGHRES_IMU" else src

    @property
    def own_norm_g(self) -> float | None:
        """The feeding IMU's running mean |f|, in g (None before its first sample)."""
        return None if self._own is None else self._own.mean / G

    def spare(self, ev: ImuSample, primary_instance: int | None) -> None:
        if ev.instance == primary_instance:
            return  # the same IMU under another message (RAW_IMU and SCALED_IMU)
        key = (ev.source, ev.instance)
        tr = self._spares.get(key)
        if tr is None:
            self._spares[key] = _Track(ev.accel, ev.t)
        else:
            tr.take(ev.accel, ev.t, self.settings.norm_tau)

    def choose(self, ev: ImuSample):
        if not self._spares:
            return ev.accel  # one IMU (most links): nothing to choose, nothing to track
        s = self.settings
        own = self._own
        if own is None:
            own = self._own = _Track(ev.accel, ev.t)
        else:
            own.take(ev.accel, ev.t, s.norm_tau)
        best = None
        for key, tr in self._spares.items():
            usable = ev.t - tr.t <= s.fresh_s and 0.0 < tr.rate_dt <= 1.0 / s.min_rate_hz
            if usable and (best is None or tr.deviation() < best[1].deviation()):
                best = (key, tr)
        dev = own.deviation()
        want = None
        if best is not None and dev > s.switch_deviation:
            if best[1].deviation() < s.switch_ratio * dev:
                want = best[0]
            elif self.source is not None and best[1].deviation() < dev:
                want = self.source  # still the better one: no reason to go back yet
        if want != self.source and ev.t - self._since >= s.hold_s:
            self.source = want
            self._since = ev.t
            self.switches += 1
        if self.source is None:
            return ev.accel
        tr = self._spares[self.source]
        if ev.t - tr.t <= s.fresh_s:
            return tr.accel
        self.source = None  # the spare fell silent: back to our own at once
        self._since = ev.t
        self.switches += 1
        return ev.accel

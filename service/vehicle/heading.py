"""Where our heading reference (the magnetic declination) comes from.

In order of preference: the user (``--declination``); the world magnetic model
tables that pymavlink shares with ArduPilot, at the vehicle's home (first GPS
fix); else learnt from the autopilot's heading over the first seconds after
our filter settles (the fallback without GPS).
"""

from __future__ import annotations

import logging
import math

from mavkin.kinematics.complementary import ComplementaryFilter, ComplementarySettings
from mavkin.kinematics.scalar import turn_about_down, wrap_pi
from mavkin.vehicle.updates import DeclinationUpdate

log = logging.getLogger("mavkin.heading")

GIVEN = "given"
MODEL = "magnetic model at home"
LEARNT = "autopilot heading"
ALIGNED = "autopilot alignment"


def model_declination_deg(lat: float, lon: float) -> float | None:
    """Declination (deg, east positive) at ``lat``/``lon`` (rad) from pymavlink's tables."""
    try:
        from pymavlink.mavextra import get_mag_field_ef
    except ImportError:  # an older pymavlink without the tables
        log.warning("pymavlink has no magnetic model tables: heading learnt from the autopilot")
        return None
    try:
        field = get_mag_field_ef(math.degrees(lat), math.degrees(lon))
    except (ValueError, IndexError, ZeroDivisionError) as exc:  # outside the tables
        log.warning("no magnetic model at lat %.4f lon %.4f: %s", lat, lon, exc)
        return None
    return field[0] if field else None


class HeadingReference:
    def __init__(self, declination_deg: float | None, learn_s: float) -> None:
        self.given = declination_deg
        self.learn_s = learn_s
        self._model: float | None = None  # rad, from the home of an earlier segment
        self.source: str | None = None
        self.reset()

    def reset(self) -> None:
        self.source = GIVEN if self.given is not None else None
        if self.source is None and self._model is not None:
            self.source = MODEL
        self._sum = 0.0
        self._n = 0
        self._t0: float | None = None

    def configure(self, fs: ComplementarySettings) -> None:
        """Set a new filter's declination from what is known."""
        if self.given is not None:
            fs.declination = math.radians(self.given)
        elif self._model is not None:
            fs.declination = self._model

    @property
    def learning(self) -> bool:
        """No reference yet: our yaw is not comparable with the autopilot's."""
        return self.source is None

    def at_home(self, lat: float, lon: float, f: ComplementaryFilter) -> bool:
        """The first fix: take the model's declination. True when the filter's heading was
        turned (gyro-only propagators seeded before then have the old reference)."""
        if self.source == GIVEN:
            return False
        decl = model_declination_deg(lat, lon)
        if decl is None:
            return False
        new = self._model = math.radians(decl)
        delta = new - f.settings.declination
        f.settings.declination = new
        self.source = MODEL
        if f.diag.aligned and f.diag.heading_source == "mag":
            f.q = turn_about_down(f.q, delta)
            return True
        return False

    def learn(
        self, t: float, t_host: float, ap_yaw: float, own_yaw: float, f: ComplementaryFilter
    ) -> DeclinationUpdate | None:
        """One autopilot comparison while learning; at the end, turn the filter."""
        if self._t0 is None:
            self._t0 = t
        self._sum += wrap_pi(ap_yaw - own_yaw)
        self._n += 1
        if t - self._t0 < self.learn_s:
            return None
        delta = self._sum / self._n
        f.settings.declination += delta
        f.q = turn_about_down(f.q, delta)
        self.source = LEARNT
        return DeclinationUpdate(
            t, t_host, round(math.degrees(f.settings.declination), 3), self.source
        )

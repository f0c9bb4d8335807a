"""The magnetometer as a heading reference, judged as it goes (per sample, plain floats).

A magnetic disturbance (motor currents, steel nearby) turns the compass heading without
making a sample look wrong. :class:`CompassGuard` keeps the usual field strength and
inclination (learnt slowly from undisturbed samples) and refuses a field off either, and
holds an innovation gate: once the filter is initialised, a compass heading far from ours
is not followed, unless GPS velocity matching says ours is the wrong one, or for longer
than a timeout. The compass also lags the gyro (it is read at its own rate):
:class:`CompassDelay` learns by how much from the heading errors in turns.
:class:`CompassHeading` puts the three together for the filter; :func:`turn_to_declination`
is the heading taken again about a known body axis (the error-state filter's in-motion
alignment). Frames: body FRD, navigation NED; rad, s; any field unit.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .scalar import wrap_pi

if TYPE_CHECKING:
    from .complementary_settings import ComplementaryDiagnostics, ComplementarySettings


class CompassGuard:
    """``check`` each magnetometer sample, ``gate`` each compass heading error."""

    def __init__(
        self,
        reject: float,
        dip_reject: float,
        rate: float,
        gate: float,
        gate_gps_s: float,
        gate_timeout: float,
    ) -> None:
        self.reject = reject  # fraction: strength this far off the usual is disturbed
        self.dip_reject = dip_reject  # rad: inclination this far off the usual is disturbed
        self.rate = rate  # per sample: how fast the usual strength and dip are learnt
        self.gate_width = gate  # rad
        self.gate_gps_s = gate_gps_s  # s: how fresh the GPS's word must be
        self.gate_timeout = gate_timeout  # s
        self.norm: float | None = None  # the usual field strength
        self.dip = 0.0  # rad, the usual inclination (positive: the field points down)
        self.deviation = 0.0  # fraction, of the last sample's strength from the usual
        self.dip_deviation = 0.0  # rad, of the last sample's inclination from the usual
        self._gated_s = 0.0

    def check(self, mag, q, aligned: bool) -> bool:
        """True when ``mag`` (body) is disturbed: its strength off the usual one by
        ``reject``, or its inclination (from the attitude ``q``, scalar first) off the
        usual one by ``dip_reject``. Before alignment it only sets the usual values."""
        m = math.sqrt(mag[0] * mag[0] + mag[1] * mag[1] + mag[2] * mag[2])
        if m <= 0.0:
            return False
        w, x, y, z = q
        # the field's component along the navigation down axis, in body: [BN] e_down
        down = (mag[0] * 2.0 * (x * z - w * y) + mag[1] * 2.0 * (y * z + w * x)
                + mag[2] * (w * w - x * x - y * y + z * z))  # fmt: skip
        dip = math.asin(max(-1.0, min(1.0, down / m)))
        if self.norm is None or not aligned:
            self.norm, self.dip, self.deviation, self.dip_deviation = m, dip, 0.0, 0.0
            return False
        dev = abs(m / self.norm - 1.0)
        ddip = abs(dip - self.dip)
        self.deviation, self.dip_deviation = dev, ddip
        if dev < 0.5 * self.reject and ddip < 0.5 * self.dip_reject:
            self.norm += self.rate * (m - self.norm)
            self.dip += self.rate * (dip - self.dip)
        return dev > self.reject or ddip > self.dip_reject

    def gate(self, he: float, dt: float, initialising: bool, ours_wrong: float | None) -> bool:
        """True while the compass heading error ``he`` (rad) is not to be followed: outside
        the gate once initialised, unless ``ours_wrong`` (the GPS's fresh mean heading
        error, or None) has its sign and at least half the gate, or for ``gate_timeout``."""
        if initialising or abs(he) <= self.gate_width:
            self._gated_s = 0.0
            return False
        self._gated_s += dt
        if ours_wrong is not None and ours_wrong * he > 0.0:
            if abs(ours_wrong) >= 0.5 * self.gate_width:
                return False
        return self._gated_s < self.gate_timeout


class CompassDelay:
    """How long the compass lags the gyro (s), learnt from the heading errors in turns.

    A compass sample that describes the heading ``delay`` ago reads, in a turn at ``r``
    rad/s about the vertical, ``r * delay`` behind (ArduPilot SITL's: 80-95 ms behind
    RAW_IMU; at 90 deg/s that is 8 deg, which pulled our heading 2 deg off at every turn).
    The delay is the least-squares slope of the heading error on the yaw rate,
    ``he = a - r delay``, with an offset ``a`` for a heading error of ours that has nothing
    to do with turning (a vehicle that always turns one way would otherwise take that for
    lag), over the last ``tau`` seconds (older samples fade, so a start learnt from a late
    compass is forgotten). It is used once the yaw rate's variance over that window, times
    its length, weighs ``min_turn`` (rad^2/s: 1 is about a 1 s turn at 1 rad/s), between 0
    and ``max_delay``; until then 0, and between turns the last value holds."""

    __slots__ = ("min_turn", "max_delay", "tau", "delay", "_n", "_r", "_h", "_hr", "_rr")

    def __init__(self, min_turn: float, max_delay: float, tau: float = 60.0) -> None:
        self.min_turn = min_turn  # rad^2/s
        self.max_delay = max_delay  # s
        self.tau = tau  # s
        self.delay = 0.0  # s, in use
        # dt-weighted sums, fading over tau: of 1, r, he, he r, r^2
        self._n = self._r = self._h = self._hr = self._rr = 0.0

    def observe(self, he: float, rate: float, dt: float) -> None:
        """``he`` the compass heading error before any compensation (rad), ``rate`` the
        yaw rate (rad/s, about the navigation down axis), ``dt`` the IMU interval (s)."""
        if dt <= 0.0:
            return
        k = 1.0 - dt / self.tau if dt < self.tau else 0.0
        n = self._n = k * self._n + dt
        r = self._r = k * self._r + rate * dt
        h = self._h = k * self._h + he * dt
        hr = self._hr = k * self._hr + he * rate * dt
        rr = self._rr = k * self._rr + rate * rate * dt
        var = rr - r * r / n  # rad^2/s: the yaw rate's spread, weighed by time
        if var >= self.min_turn:
            d = (r * h / n - hr) / var
            self.delay = 0.0 if d < 0.0 else (self.max_delay if d > self.max_delay else d)


class CompassHeading:
    """The magnetometer as the filter's heading reference, per sample: :meth:`check` each
    sample (the guard's strength and dip), :meth:`yaw` its tilt-compensated heading,
    :meth:`error` the heading error against ours with the compass's lag learnt and
    compensated and the innovation gate applied. Thresholds (and the declination, which
    the pipeline may change) come from the filter's settings; the named diagnostics go to
    the filter's ``diag``."""

    def __init__(self, settings: ComplementarySettings) -> None:
        self.settings = st = settings
        self.guard = CompassGuard(
            st.mag_reject, st.mag_dip_reject, st.mag_norm_rate, st.mag_gate,
            st.mag_gate_gps_s, st.mag_gate_timeout,
        )  # fmt: skip
        self.lag = CompassDelay(st.mag_delay_min_turn, st.mag_delay_max, st.mag_delay_tau)

    def relearn(self) -> None:
        """Forget the usual field strength and inclination: learnt with an attitude that
        was wrong (an alignment in flight), they would refuse every sample after it."""
        self.guard.norm = None

    def check(self, mag, q, d: ComplementaryDiagnostics):
        """``mag``, or None while the guard finds it disturbed (``q`` our attitude)."""
        g = self.guard
        rejected = g.check(mag, q, d.aligned)
        d.mag_deviation, d.mag_norm = g.deviation, g.norm
        d.mag_dip_deviation, d.mag_dip = g.dip_deviation, g.dip
        d.mag_rejected = rejected
        if rejected:
            d.mag_rejected_count += 1
            return None
        return mag

    def yaw(self, mag, roll: float, pitch: float) -> float:
        """rad: the heading of the field ``mag`` (body) at ``roll`` and ``pitch`` (rad), the
        declination added."""
        mx, my, mz = mag
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        # de-rotate roll then pitch: horizontal components of the field
        hx = mx * cp + my * sr * sp + mz * cr * sp
        hy = my * cr - mz * sr
        return wrap_pi(math.atan2(-hy, hx) + self.settings.declination)

    def error(
        self, mag, q, rate: float, dt: float, initialising: bool, gps_word: float | None,
        d: ComplementaryDiagnostics, span: float | None = None,
    ) -> float | None:  # fmt: skip
        """The compass heading less ours (rad), the lag compensated; None where it is not
        to be followed (tilted past ``mag_max_pitch``, outside the innovation gate). ``q``
        our attitude of the sample before (``dt`` s before this one), ``rate`` the yaw
        rate (rad/s about the navigation down axis), ``gps_word`` the GPS's fresh mean
        heading error or None; ``span`` the time since the last call (s), when it is not
        called every sample: what the lag's fit and the gate's timeout weigh it by."""
        span = dt if span is None else span
        s = self.settings
        w, x, y, z = q
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        if abs(pitch) >= s.mag_max_pitch:
            return None
        ours = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        # ours is the attitude of the sample before (this one's step comes last): carried
        # on to this sample's time, so that what is left is the compass's own lag
        he = wrap_pi(self.yaw(mag, roll, pitch) - ours - rate * dt)
        d.heading_source = "mag"
        if s.mag_delay is None:
            # a compass outside the innovation gate says nothing of its lag
            if not initialising and abs(he) <= s.mag_gate:
                self.lag.observe(he, rate, span)
            delay = self.lag.delay
        else:
            delay = s.mag_delay
        d.mag_delay = delay
        # a sample from ``delay`` ago reads ``rate * delay`` behind in a turn
        he += rate * delay
        gated = self.guard.gate(he, span, initialising, gps_word)
        d.mag_gated = gated
        if gated:
            d.mag_gated_count += 1
            return None
        return he


def turn_to_declination(axis, m, declination: float) -> float | None:
    """The angle (rad) to turn about the unit ``axis`` (NED) that brings the field ``m``
    (NED, any unit) to the heading ``declination`` (rad): the smaller of the two, None
    when no turn does (the field along the axis). Rodrigues: ``m(b) = p + u cos b + w sin
    b`` with ``p`` the field's part along the axis, ``u`` the rest, ``w = axis x m``;
    the heading of ``(m_n, m_e)`` is the declination where ``m_e cos D - m_n sin D = 0``
    and ``m_n cos D + m_e sin D > 0``."""
    zn, ze, zd = axis
    along = zn * m[0] + ze * m[1] + zd * m[2]
    p = (zn * along, ze * along)
    u = (m[0] - p[0], m[1] - p[1])
    w = (ze * m[2] - zd * m[1], zd * m[0] - zn * m[2])
    cd, sd = math.cos(declination), math.sin(declination)
    a = u[1] * cd - u[0] * sd
    b = w[1] * cd - w[0] * sd
    k = p[1] * cd - p[0] * sd
    r = math.hypot(a, b)
    if r <= abs(k) or r == 0.0:
        return None
    base, half = math.atan2(b, a), math.acos(-k / r)
    best = None
    for beta in (wrap_pi(base + half), wrap_pi(base - half)):
        c, s = math.cos(beta), math.sin(beta)
        if (p[0] + u[0] * c + w[0] * s) * cd + (p[1] + u[1] * c + w[1] * s) * sd > 0.0:
            if best is None or abs(beta) < abs(best):
                best = beta
    return best

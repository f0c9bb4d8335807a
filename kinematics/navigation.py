"""Per-sample dead reckoning: the planar model and a GPS-aided 3-D strapdown.

Both work in a local NED frame about a home point (m), with plain floats.

- :class:`PlanarDeadReckoner` (MIT 2.017 section 9.4): heading from the attitude
  estimate, forward speed ``U`` (and lateral ``V`` when known) from the speed
  sensor; each GPS fix restarts it at the fix, and without fixes it runs free.
- :class:`StrapdownNavigator`: ``dv_N/dt = [NB] f_B + g_N``, ``dp_N/dt = v_N``,
  corrected at each GPS fix by a small complementary filter on position and
  velocity (gains ``k_pos``, ``k_vel``) that also learns a navigation-frame
  acceleration bias (``k_bias``); free-running without fixes.

A Cython pure-Python-mode module: this file runs as Python, and pip compiles the same
file to C as ``mavkin.kinematics._navigation`` where it finds a compiler (the state in C
doubles). :func:`planar_dead_reckoner` and :func:`strapdown_navigator` give the compiled
classes where they were built (:data:`COMPILED`; ``MAVKIN_PURE_PYTHON=1`` gives these).
Frames: NED about home; m, m/s, m/s^2, rad, s.
"""

from __future__ import annotations

from dataclasses import dataclass

from .compiled import PURE_PYTHON, twin
from .deadreckoning import STANDARD_GRAVITY, planar_step
from .scalar import body_to_nav

try:
    import cython
except ModuleNotFoundError:  # running as Python without Cython installed
    from . import _cython as cython


@cython.final
@cython.cclass
class PlanarDeadReckoner:
    """The planar model's position (north ``x``, east ``y``, m), restarted at each fix."""

    x = cython.declare(cython.double, visibility="public")
    y = cython.declare(cython.double, visibility="public")
    started = cython.declare(cython.bint, visibility="readonly")
    t_last: cython.double
    has_t: cython.bint

    def __init__(self) -> None:
        self.x = self.y = 0.0
        self.started = False
        self.has_t = False
        self.t_last = 0.0

    @property
    def t(self) -> float | None:
        """s: the last step's time (None before the first)."""
        return self.t_last if self.has_t else None

    def restart(self, north: cython.double, east: cython.double, t: cython.double) -> None:
        self.x, self.y = north, east
        self.started = True
        self.t_last, self.has_t = t, True

    @cython.ccall
    @cython.locals(dt=cython.double)
    def step(
        self, t: cython.double, heading: cython.double, u: cython.double,
        v: cython.double = 0.0, yaw_rate: cython.double = 0.0,
    ):  # fmt: skip
        """Advance to ``t`` with heading (rad), speeds (m/s) and yaw rate (rad/s) at ``t``."""
        if not self.started:
            return
        dt = t - self.t_last if self.has_t else 0.0
        self.t_last, self.has_t = t, True
        if dt <= 0.0 or dt > 5.0:
            return
        # start-of-step heading so that the exact arc ends at ``heading``
        self.x, self.y, _ = planar_step(self.x, self.y, heading - yaw_rate * dt, u, v, yaw_rate, dt)


@dataclass
class StrapdownSettings:
    k_pos: float = 0.3  # fraction of the position error removed per fix
    k_vel: float = 0.3  # fraction of the velocity error removed per fix
    k_pos_vel: float = 0.1  # 1/s: velocity correction from the position error
    k_bias: float = 0.002  # 1/s^2: acceleration bias learnt from the position error
    gravity: float = STANDARD_GRAVITY
    max_dt: float = 0.5


@cython.final
@cython.cclass
class StrapdownNavigator:
    """Position ``p`` and velocity ``v`` (NED about home, m and m/s) and the learnt
    acceleration bias ``bias`` (NED, m/s^2). The gains are read from ``settings`` once,
    when it is made."""

    settings = cython.declare(object, visibility="readonly")
    started = cython.declare(cython.bint, visibility="readonly")
    pos: cython.double[3]
    vel: cython.double[3]
    acc_bias: cython.double[3]
    a_prev: cython.double[3]  # the last step's acceleration (NED), when has_a
    has_a: cython.bint
    t_last: cython.double
    has_t: cython.bint
    k_pos: cython.double
    k_vel: cython.double
    k_pos_vel: cython.double
    k_bias: cython.double
    gravity: cython.double
    max_dt: cython.double

    def __init__(self, settings: StrapdownSettings | None = None) -> None:
        s = self.settings = settings or StrapdownSettings()
        self.k_pos, self.k_vel, self.k_pos_vel = s.k_pos, s.k_vel, s.k_pos_vel
        self.k_bias, self.gravity, self.max_dt = s.k_bias, s.gravity, s.max_dt
        self.pos = [0.0, 0.0, 0.0]
        self.vel = [0.0, 0.0, 0.0]
        self.acc_bias = [0.0, 0.0, 0.0]
        self.a_prev = [0.0, 0.0, 0.0]
        self.started = self.has_a = self.has_t = False
        self.t_last = 0.0

    @property
    def p(self) -> list[float]:
        return [self.pos[0], self.pos[1], self.pos[2]]

    @property
    def v(self) -> list[float]:
        return [self.vel[0], self.vel[1], self.vel[2]]

    @property
    def bias(self) -> list[float]:
        return [self.acc_bias[0], self.acc_bias[1], self.acc_bias[2]]

    @property
    def t(self) -> float | None:
        """s: the last step's time (None before the first)."""
        return self.t_last if self.has_t else None

    def start(self, p, v, t: cython.double) -> None:
        pos: cython.double[3] = [p[0], p[1], p[2]]  # both read first: a bad one changes nothing
        vel: cython.double[3] = [v[0], v[1], v[2]]
        self.pos, self.vel = pos, vel
        self.started = True
        self.t_last, self.has_t = t, True
        self.has_a = False

    @cython.ccall
    @cython.locals(i=cython.int, dt=cython.double, vn=cython.double, ax=cython.double,
                   ay=cython.double, az=cython.double)  # fmt: skip
    def step(self, t: cython.double, q, f_b):
        """Advance to ``t`` with attitude ``q`` ([NB] = R(q)) and specific force ``f_b``
        (body, m/s^2)."""
        if not self.started:
            return
        ax, ay, az = body_to_nav(q, f_b)  # first: a bad input changes nothing
        dt = t - self.t_last if self.has_t else 0.0
        self.t_last, self.has_t = t, True
        # a_N = [NB] f_B + g - bias
        a: cython.double[3] = [ax, ay, az + self.gravity]
        ap: cython.double[3] = [0.0, 0.0, 0.0]
        for i in range(3):
            a[i] -= self.acc_bias[i]
            ap[i] = self.a_prev[i] if self.has_a else a[i]
            self.a_prev[i] = a[i]
        self.has_a = True
        if dt <= 0.0 or dt > self.max_dt:
            return
        # trapezoids: the velocity on the mean acceleration, the position on the mean velocity
        for i in range(3):
            vn = self.vel[i] + 0.5 * (a[i] + ap[i]) * dt
            self.pos[i] += 0.5 * (self.vel[i] + vn) * dt
            self.vel[i] = vn

    @cython.locals(i=cython.int, e=cython.double)
    def correct(self, p_fix, v_fix, dt_since_last: float) -> None:
        """Blend in a GPS fix (NED position, and velocity or None)."""
        if not self.started:
            self.start(p_fix, v_fix or (0.0, 0.0, 0.0), self.t_last if self.has_t else 0.0)
            return
        for i in range(3):
            e = p_fix[i] - self.pos[i]
            self.pos[i] += self.k_pos * e
            self.vel[i] += self.k_pos_vel * e
            self.acc_bias[i] -= self.k_bias * e
            if v_fix is not None:
                self.vel[i] += self.k_vel * (v_fix[i] - self.vel[i])


_twin = twin("_navigation", cython.compiled)
COMPILED = _twin is not None and not PURE_PYTHON
_Planar = _twin.PlanarDeadReckoner if _twin is not None else None
_Strapdown = _twin.StrapdownNavigator if _twin is not None else None


def planar_dead_reckoner() -> PlanarDeadReckoner:
    """The planar dead reckoner: compiled where built (:data:`COMPILED`)."""
    return _Planar() if COMPILED else PlanarDeadReckoner()


def strapdown_navigator(settings: StrapdownSettings | None = None) -> StrapdownNavigator:
    """The strapdown: compiled where built (:data:`COMPILED`)."""
    settings = settings or StrapdownSettings()
    return _Strapdown(settings) if COMPILED else StrapdownNavigator(settings)

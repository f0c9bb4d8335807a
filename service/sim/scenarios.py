"""Trajectory scenarios of the built-in simulator: the truth, analytic in time.

Each scenario gives, for any array of times ``t`` (s since the simulated boot),
the attitude quaternion (scalar first, body FRD relative to local NED),
velocity and position in NED about the home point. The simulator derives the
body rates, accelerations and specific force from these by central
differences, so every scenario is kinematically consistent by construction.
Scenarios repeat with a period after their start-up phase, so a live
simulator can run for ever.
"""

from __future__ import annotations

import math

import numpy as np
from mavkin import kinematics as k
from mavkin.mavlink.messages import MAV_TYPE_FIXED_WING, MAV_TYPE_GROUND_ROVER, MAV_TYPE_QUADROTOR
from mavkin.sim.profiles import periodic_pulse, piecewise_smooth_step, smooth_step

G = k.STANDARD_GRAVITY


class Scenario:
    """Base: subclasses implement ``attitude``, ``velocity`` and ``position``."""

    name = "base"
    mav_type = MAV_TYPE_QUADROTOR
    description = ""

    def attitude(self, t: np.ndarray) -> np.ndarray:  # (N, 4)
        raise NotImplementedError

    def velocity(self, t: np.ndarray) -> np.ndarray:  # (N, 3)
        raise NotImplementedError

    def position(self, t: np.ndarray) -> np.ndarray:  # (N, 3)
        raise NotImplementedError


def _multirotor_attitude(acc_n: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Attitude of a multirotor whose thrust makes ``acc_n``: body z along -(a - g), heading ``yaw``."""
    f = acc_n - np.array([0.0, 0.0, G])  # specific force in NED
    z_b = -f / np.linalg.norm(f, axis=-1, keepdims=True)
    x_c = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    y_b = np.cross(z_b, x_c)
    y_b /= np.linalg.norm(y_b, axis=-1, keepdims=True)
    x_b = np.cross(y_b, z_b)
    dcm_nb = np.stack([x_b, y_b, z_b], axis=-1)  # columns: body axes in NED
    return k.dcm_to_quat(np.swapaxes(dcm_nb, -1, -2))


class _Multirotor(Scenario):
    """A multirotor following ``path(t) -> (p, v, a)`` with heading ``yaw(t)``."""

    mav_type = MAV_TYPE_QUADROTOR

    def path(self, t):
        raise NotImplementedError

    def yaw(self, t):
        raise NotImplementedError

    def attitude(self, t):
        t = np.asarray(t, dtype=np.float64)
        _, _, a = self.path(t)
        return _multirotor_attitude(a, self.yaw(t))

    def velocity(self, t):
        return self.path(np.asarray(t, dtype=np.float64))[1]

    def position(self, t):
        return self.path(np.asarray(t, dtype=np.float64))[0]


class Hover(_Multirotor):
    name = "hover"
    description = "multirotor holding 10 m with a slow wander of about a metre and +-20 deg of yaw"

    def path(self, t):
        w = 2 * np.pi / np.array([11.0, 7.0, 13.0])
        # amplitudes (m) of the wander in N, E, D
        amp = np.array([1.0, 0.8, 0.3])
        ph = np.array([0.0, 1.0, 2.0])
        arg = t[:, None] * w + ph
        p = amp * np.sin(arg) + np.array([0.0, 0.0, -10.0])
        v = amp * w * np.cos(arg)
        a = -amp * w * w * np.sin(arg)
        return p, v, a

    def yaw(self, t):
        return np.radians(20.0) * np.sin(2 * np.pi * t / 23.0)


class Square(_Multirotor):
    name = "square"
    description = (
        "multirotor: 10 s on the ground, takeoff to 20 m, then a 60 m square flown nose-first "
        "with a yaw turn at each corner (0, 90, 180, 270 deg), climbing and descending 5 m, repeated"
    )
    side = 60.0
    t_takeoff = 10.0
    t_loop = 20.0  # the square starts here
    turn_s = 3.0
    leg_s = 12.0
    hold_s = 1.0

    def __init__(self) -> None:
        s = self.side
        corners = [
            (0.0, 0.0, -20.0),
            (s, 0.0, -25.0),
            (s, s, -20.0),
            (0.0, s, -25.0),
            (0.0, 0.0, -20.0),
        ]
        knots, pos, yk, yv = [0.0], [corners[0]], [0.0], [0.0]
        t = 0.0
        for i in range(4):
            heading = i * math.pi / 2
            # turn in place, then fly, then hold
            t += self.turn_s
            knots.append(t)
            pos.append(corners[i])
            yk.append(t)
            yv.append(heading)
            t += self.leg_s
            knots.append(t)
            pos.append(corners[i + 1])
            yk.append(t)
            yv.append(heading)
            t += self.hold_s
            knots.append(t)
            pos.append(corners[i + 1])
            yk.append(t)
            yv.append(heading)
        self.period = t
        self._knots = np.array(knots)
        self._pos = np.array(pos)
        self._yk = np.array(yk)
        # the loop ends at 270 deg; the next starts with a turn to 360 = 0 deg
        self._yv = np.array(yv)

    def path(self, t):
        t = np.asarray(t, dtype=np.float64)
        n = t.shape[0]
        p = np.zeros((n, 3))
        v = np.zeros((n, 3))
        a = np.zeros((n, 3))
        pre = t < self.t_loop
        if np.any(pre):
            tk = np.array([0.0, self.t_takeoff, self.t_takeoff + 8.0, self.t_loop])
            vals = np.array([[0, 0, 0], [0, 0, 0], [0, 0, -20.0], [0, 0, -20.0]])
            p[pre], v[pre], a[pre] = piecewise_smooth_step(t[pre], tk, vals)
        loop = ~pre
        if np.any(loop):
            tau = np.mod(t[loop] - self.t_loop, self.period)
            p[loop], v[loop], a[loop] = piecewise_smooth_step(tau, self._knots, self._pos)
        return p, v, a

    def yaw(self, t):
        t = np.asarray(t, dtype=np.float64)
        out = np.zeros_like(t)
        loop = t >= self.t_loop
        if np.any(loop):
            rel = t[loop] - self.t_loop
            n = np.floor(rel / self.period)
            tau = rel - n * self.period
            # each loop starts where the previous ended (270 deg), turning on to 360
            yv = self._yv.copy()
            yv[0] = -math.pi / 2
            y, _, _ = piecewise_smooth_step(tau, self._yk, yv[:, None])
            first = n == 0
            y = y[:, 0]
            # the very first turn starts from 0 (after takeoff), not from -90 deg
            y0, _, _ = piecewise_smooth_step(tau, self._yk, self._yv[:, None])
            out[loop] = np.where(first, y0[:, 0], y) + 2 * math.pi * n
        return out


def _turns(tau, n, turns, width: float, period: float):
    """Yaw rate (rad/s) and heading (rad) of smooth constant-rate turns
    ``(start, end, deg/s)``, periodic in ``period``; the heading keeps what the
    ``n`` whole periods before turned."""
    r = np.zeros_like(tau)
    psi = np.zeros_like(tau)
    for a, b, rate in turns:
        v, integ = periodic_pulse(tau, a, b, width, period)
        r += math.radians(rate) * v
        psi += math.radians(rate) * integ
    net = sum(math.radians(rate) * (b - a) for a, b, rate in turns)
    return r, psi + n * net


class _Integrated(Scenario):
    """Scenarios whose position is the integral of an analytic velocity, periodic in time.

    The velocity is integrated once over one period on a fine grid (trapezoid,
    2 ms); the position at any time is the period's displacement times the
    number of whole periods plus the interpolated integral.
    """

    period = 120.0
    start = np.array([0.0, 0.0, -100.0])
    _grid_dt = 0.002

    def _grid(self):
        if not hasattr(self, "_pgrid"):
            tg = np.arange(0.0, self.period + self._grid_dt / 2, self._grid_dt)
            vg = self.velocity(tg)
            pg = np.concatenate(
                [np.zeros((1, 3)), np.cumsum(0.5 * (vg[1:] + vg[:-1]) * self._grid_dt, axis=0)]
            )
            self._tgrid, self._vgrid, self._pgrid = tg, vg, pg
        return self._tgrid, self._vgrid, self._pgrid

    def position(self, t):
        t = np.asarray(t, dtype=np.float64)
        tg, vg, pg = self._grid()
        n = np.floor(t / self.period)
        tau = t - n * self.period
        i = np.clip((tau / self._grid_dt).astype(int), 0, tg.size - 2)
        h = (tau - tg[i])[:, None]
        # exact for a linear velocity over the grid interval
        v0, v1 = vg[i], vg[i + 1]
        p = pg[i] + v0 * h + 0.5 * (v1 - v0) / self._grid_dt * h * h
        return self.start + n[:, None] * pg[-1] + p


class FixedWing(_Integrated):
    name = "fixed-wing"
    mav_type = MAV_TYPE_FIXED_WING
    description = "aircraft at 20 m/s: coordinated turns up to 33 deg of bank and 5 deg climbs"
    airspeed = 20.0
    alpha = math.radians(2.0)
    turns = ((10.0, 30.0, 9.0), (45.0, 65.0, 9.0), (80.0, 100.0, -18.0))  # start, end, deg/s
    climbs = ((20.0, 35.0, 5.0), (60.0, 75.0, -5.0), (90.0, 104.0, 3.0), (104.0, 118.0, -3.0))

    def _angles(self, t):
        tau = np.mod(t, self.period)
        r, psi = _turns(tau, np.floor(t / self.period), self.turns, 1.0, self.period)
        gamma = np.zeros_like(t)
        for a, b, deg in self.climbs:
            gamma += math.radians(deg) * periodic_pulse(tau, a, b, 1.5, self.period)[0]
        return psi, r, gamma

    def attitude(self, t):
        t = np.asarray(t, dtype=np.float64)
        psi, r, gamma = self._angles(t)
        bank = np.arctan(self.airspeed * r * np.cos(gamma) / G)
        return k.attitude_to_quat(bank, gamma + self.alpha, psi)

    def velocity(self, t):
        t = np.asarray(t, dtype=np.float64)
        psi, _, gamma = self._angles(t)
        v = self.airspeed
        return np.stack(
            [v * np.cos(gamma) * np.cos(psi), v * np.cos(gamma) * np.sin(psi), -v * np.sin(gamma)],
            -1,
        )


class Aerobatic(_Integrated):
    name = "aerobatic"
    mav_type = MAV_TYPE_FIXED_WING
    description = "aircraft at 25 m/s flying inside loops (through pitch +-90 deg) and full rolls"
    airspeed = 25.0
    period = 60.0
    start = np.array([0.0, 0.0, -150.0])
    loops = ((10.0, 18.0), (40.0, 48.0))
    rolls = ((26.0, 30.0), (52.0, 56.0))

    def _angles(self, t):
        tau = np.mod(t, self.period)
        pitch = np.zeros_like(t)
        for a, b in self.loops:
            pitch += 2 * math.pi * smooth_step((tau - a) / (b - a))[0]
        roll = np.zeros_like(t)
        for a, b in self.rolls:
            roll += 2 * math.pi * smooth_step((tau - a) / (b - a))[0]
        return pitch, roll

    def attitude(self, t):
        t = np.asarray(t, dtype=np.float64)
        pitch, roll = self._angles(t)
        # yaw (x) pitch (x) roll as quaternions: no Euler singularity in the truth
        return k.euler_to_quat(np.stack([np.zeros_like(t), pitch, roll], -1), "321")

    def velocity(self, t):
        q = self.attitude(t)
        # flying along the body x axis: v_N = [NB] (V, 0, 0)
        return self.airspeed * np.swapaxes(k.quat_to_dcm(q), -1, -2)[..., :, 0]


class Rover(_Integrated):
    name = "rover"
    mav_type = MAV_TYPE_GROUND_ROVER
    description = "ground rover up to 4 m/s with turns and a little side slip on flat ground"
    period = 90.0
    start = np.array([0.0, 0.0, 0.0])
    turns = ((15.0, 22.0, 25.0), (35.0, 41.0, -30.0), (50.0, 60.0, 18.0), (68.0, 75.0, -25.0))

    def _state(self, t):
        tau = np.mod(t, self.period)
        u = 4.0 * periodic_pulse(tau, 6.0, 84.0, 1.2, self.period)[0]
        r, psi = _turns(tau, np.floor(t / self.period), self.turns, 0.8, self.period)
        return u, r, psi, tau

    def attitude(self, t):
        t = np.asarray(t, dtype=np.float64)
        _, _, psi, tau = self._state(t)
        bumps = math.radians(0.5)
        roll = bumps * np.sin(2 * np.pi * tau / 3.0)  # periods divide the scenario's
        pitch = bumps * np.sin(2 * np.pi * tau / 4.5)
        return k.attitude_to_quat(roll, pitch, psi)

    def velocity(self, t):
        t = np.asarray(t, dtype=np.float64)
        u, r, psi, _ = self._state(t)
        v = 0.1 * u * r  # side slip grows with speed and turn rate
        return np.stack(
            [
                u * np.cos(psi) - v * np.sin(psi),
                u * np.sin(psi) + v * np.cos(psi),
                np.zeros_like(t),
            ],
            -1,
        )


SCENARIOS: dict[str, type[Scenario]] = {
    cls.name: cls for cls in (Hover, Square, Aerobatic, FixedWing, Rover)
}


def make_scenario(name: str) -> Scenario:
    """The scenario called ``name``; ValueError listing the choices otherwise."""
    try:
        return SCENARIOS[name]()
    except KeyError:
        raise ValueError(
            f"unknown scenario {name!r}: choose one of {', '.join(SCENARIOS)}"
        ) from None

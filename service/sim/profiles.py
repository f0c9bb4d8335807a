"""Smooth motion profiles with analytic derivatives, for the trajectory scenarios.

All take and return numpy arrays; time in s.
"""

from __future__ import annotations

import numpy as np


def smooth_step(tau):
    """Smooth blend from 0 to 1 on [0, 1] (clamped outside): the septic
    ``s = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7``, whose velocity,
    acceleration and jerk all start and end at 0, so a multirotor following
    it has continuous body rates. Returns ``s`` and its first two derivatives."""
    x = np.clip(tau, 0.0, 1.0)
    s = x**4 * (35 - 84 * x + 70 * x * x - 20 * x**3)
    ds = 140 * x**3 * (1 - x) ** 3
    dds = 420 * x * x * (1 - x) ** 2 * (1 - 2 * x)
    inside = (tau > 0) & (tau < 1)
    return s, np.where(inside, ds, 0.0), np.where(inside, dds, 0.0)


def pulse(t, start: float, end: float, width: float):
    """Smooth rectangular pulse: ~0 before ``start``, ~1 between, ~0 after ``end``;
    edges are logistic with time constant ``width``. Returns (value, integral from -inf)."""
    a = (t - start) / width
    b = (t - end) / width
    value = 0.5 * (np.tanh(0.5 * a) - np.tanh(0.5 * b))
    integral = width * (np.logaddexp(0.0, a) - np.logaddexp(0.0, b))
    return value, integral


def periodic_pulse(tau, start: float, end: float, width: float, period: float):
    """:func:`pulse` made exactly periodic (the copies one period either side are added),
    with its integral from ``tau = 0``; over one whole period the integral is ``end - start``."""
    value = np.zeros_like(tau)
    integral = np.zeros_like(tau)
    for m in (-1, 0, 1):
        v, i = pulse(tau + m * period, start, end, width)
        _, i0 = pulse(np.float64(m * period), start, end, width)
        value += v
        integral += i - i0
    return value, integral


def piecewise_smooth_step(t, knots: np.ndarray, values: np.ndarray):
    """Position through ``values[i]`` at ``knots[i]`` with a smooth blend on each
    interval (rest at every knot). ``values`` is (K, D); returns (p, v, a), each (N, D).
    Outside the knots the ends are held."""
    t = np.asarray(t, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    k = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(knots) - 2)
    t0, t1 = knots[k], knots[k + 1]
    span = t1 - t0
    s, ds, dds = smooth_step((t - t0) / span)
    a0, a1 = values[k], values[k + 1]
    d = a1 - a0
    p = a0 + d * s[:, None]
    v = d * (ds / span)[:, None]
    acc = d * (dds / span**2)[:, None]
    return p, v, acc

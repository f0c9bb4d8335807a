"""Integration of the attitude kinematic differential equations.

Single steps (``rk4_step`` for any rate function; exact steps for a constant
body rate ``w`` over ``dt``: quaternion exponential and the Rodrigues formula
for the DCM) and :func:`propagate`, which integrates a whole gyro series.

Body rates ``w`` are of B relative to N in B components (rad/s); time in s.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ._array import as_vectors
from .dcm import renormalize
from .errors import SingularityError
from .euler import DEFAULT_SINGULAR_TOL
from .prv import prv_to_dcm
from .quaternion import quat_exp, quat_multiply
from .rodrigues import add_mrp, mrp_switch, quat_to_mrp


def rk4_step(f: Callable, x, t: float, dt: float, *args) -> np.ndarray:
    """One classical Runge-Kutta step of ``dx/dt = f(x, t, *args)``.

    For the attitude rate functions wrap the rate: ``f = lambda x, t: mrp_rate(x, w(t))``.
    """
    x = np.asarray(x, dtype=np.float64)
    k1 = f(x, t, *args)
    k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt, *args)
    k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt, *args)
    k4 = f(x + dt * k3, t + dt, *args)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def quat_step(q, w, dt: float) -> np.ndarray:
    """Exact quaternion update for constant body rate: ``q (x) exp(w dt / 2)``."""
    return quat_multiply(q, quat_exp(as_vectors(w, 3, "w") * dt))


def dcm_step(dcm_bn, w, dt: float) -> np.ndarray:
    """Exact DCM update for constant body rate: ``[B'N] = exp(-[w~] dt) [BN]`` (Rodrigues)."""
    return prv_to_dcm(as_vectors(w, 3, "w") * dt) @ np.asarray(dcm_bn, dtype=np.float64)


def rotation_increments(gyro, t, *, coning: bool = True) -> np.ndarray:
    """Rotation vectors (rad) of each interval ``[t_n, t_n+1]`` from rate samples at ``t_n``.

    The rate is taken as linear between samples (trapezoid); with ``coning``
    the second-order Bortz term ``(w_n x w_n+1) dt^2 / 12`` is added, which is
    exact to third order for a linearly varying rate (Savage, "Strapdown
    Inertial Navigation Integration Algorithm Design", part 1, eq. 7.1.1.1-11).
    Returns ``(N-1, 3)``.
    """
    return np.stack(_increments_soa(as_vectors(gyro, 3, "gyro"), t, coning), axis=-1)


def _increments_soa(gyro: np.ndarray, t, coning: bool) -> tuple[np.ndarray, ...]:
    # Component arrays: numpy's (N, 3) cross and norm are several times slower.
    gx, gy, gz = (np.ascontiguousarray(gyro[:, i]) for i in range(3))
    dt = np.diff(np.asarray(t, dtype=np.float64))
    h = 0.5 * dt
    ix = (gx[:-1] + gx[1:]) * h
    iy = (gy[:-1] + gy[1:]) * h
    iz = (gz[:-1] + gz[1:]) * h
    if coning:
        c = dt * dt / 12.0
        ix += (gy[:-1] * gz[1:] - gz[:-1] * gy[1:]) * c
        iy += (gz[:-1] * gx[1:] - gx[:-1] * gz[1:]) * c
        iz += (gx[:-1] * gy[1:] - gy[:-1] * gx[1:]) * c
    return ix, iy, iz


# Above this half-angle (rad) the series below loses accuracy; per-step
# increments of real gyro series are far smaller.
_SERIES_MAX_HALF = 0.1


def _exp_soa(ix, iy, iz) -> tuple[np.ndarray, ...]:
    """``quat_exp`` on component arrays: ``(cos(th/2), v sin(th/2)/th)``.

    For increments with ``th/2 <= 0.1`` rad (the usual case) the Taylor series
    to ``h^8`` is used instead of ``cos``/``sin``: its truncation error is
    below ``h^10/10! < 3e-17`` and it costs a few multiplications.
    """
    u = 0.25 * (ix * ix + iy * iy + iz * iz)  # (th/2)^2
    if u.size and float(u.max()) <= _SERIES_MAX_HALF**2:
        c = 1.0 + u * (-1 / 2 + u * (1 / 24 + u * (-1 / 720 + u * (1 / 40320))))
        s = 0.5 + u * (-1 / 12 + u * (1 / 240 + u * (-1 / 10080 + u * (1 / 725760))))
        return c, ix * s, iy * s, iz * s
    half = np.sqrt(u)
    small = half < 1e-4
    s = np.where(small, 0.5 - u / 12.0, np.sin(half) / np.where(small, 1.0, 2.0 * half))
    return np.cos(half), ix * s, iy * s, iz * s


def _scan(x: tuple[np.ndarray, ...], op: Callable) -> tuple[np.ndarray, ...]:
    """Inclusive prefix scan ``y_n = x_0 op x_1 op ... op x_n`` of an associative ``op``.

    Work-efficient (about 2N applications of ``op``) and vectorised: each level
    combines pairs, recurses on the pair products, then fills the even slots.
    ``x`` is a tuple of component arrays, each of length N (structure of arrays).
    """
    n = x[0].shape[0]
    if n == 1:
        return x
    pairs = op(tuple(c[0 : n - 1 : 2] for c in x), tuple(c[1:n:2] for c in x))
    sp = _scan(pairs, op)
    out = tuple(np.empty_like(c) for c in x)
    for o, c, p in zip(out, x, sp, strict=True):
        o[0] = c[0]
        o[1:n:2] = p
    if n > 2:
        even = op(tuple(p[: (n - 1) // 2] for p in sp), tuple(c[2:n:2] for c in x))
        for o, e in zip(out, even, strict=True):
            o[2:n:2] = e
    return out


def _qmul_soa(p, q):
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def _mrp_add_soa(a, b):
    s = add_mrp(np.stack(a, axis=-1), np.stack(b, axis=-1))
    return (s[:, 0], s[:, 1], s[:, 2])


def _dcm_mul_soa(a, b):
    # "a then b" as DCMs: [b][a]
    return (b[0] @ a[0],)


REPRESENTATIONS = ("quat", "dcm", "mrp", "euler321")


def propagate(
    gyro,
    t,
    initial,
    representation: str = "quat",
    *,
    coning: bool = True,
    singular_tol: float = DEFAULT_SINGULAR_TOL,
) -> np.ndarray:
    """Integrate a body-rate series ``gyro (N, 3)`` (rad/s) sampled at ``t (N,)`` (s).

    ``initial`` is the attitude at ``t[0]`` in the chosen representation:

    - ``"quat"``: ``(4,)`` scalar first; result ``(N, 4)`` canonical. Exact
      exponential steps of :func:`rotation_increments`, chained by a
      vectorised prefix scan of quaternion products.
    - ``"dcm"``: ``(3, 3)`` ``[BN]``; result ``(N, 3, 3)``. Rodrigues steps
      chained by a prefix scan of matrix products, then renormalised.
    - ``"mrp"``: ``(3,)``; result ``(N, 3)`` with ``|s| <= 1``: steps chained
      by MRP addition (Schaub eq. 3.152) with shadow switching.
    - ``"euler321"``: ``(yaw, pitch, roll)``; result ``(N, 3)``. RK4 on
      ``dE/dt = B(E) w`` sample by sample (an ODE with no group structure, so
      a loop); raises :class:`SingularityError` with ``index`` and ``t`` at
      the first sample whose pitch comes within ``singular_tol`` of +-90 deg,
      instead of returning wrong angles.
    """
    gyro = as_vectors(gyro, 3, "gyro")
    t = np.asarray(t, dtype=np.float64)
    if gyro.ndim != 2 or t.shape != gyro.shape[:1]:
        raise ValueError(f"gyro must be (N, 3) and t (N,); got {gyro.shape} and {t.shape}")
    if representation not in REPRESENTATIONS:
        raise ValueError(f"unknown representation {representation!r}: use one of {REPRESENTATIONS}")
    if t.size > 1 and np.any(np.diff(t) < 0):
        raise ValueError("t must be non-decreasing")
    if representation == "euler321":
        return _propagate_euler321(gyro, t, np.asarray(initial, dtype=np.float64), singular_tol)
    inc = _increments_soa(gyro, t, coning)
    if representation == "quat":
        q0 = as_vectors(initial, 4, "initial")
        steps = _exp_soa(*inc)
        comps = tuple(np.concatenate([[q0[i]], steps[i]]) for i in range(4))
        w, x, y, z = _scan(comps, _qmul_soa)
        inv = 1.0 / np.sqrt(w * w + x * x + y * y + z * z)
        inv = np.copysign(inv, w)  # canonical sign w >= 0
        return np.stack([w * inv, x * inv, y * inv, z * inv], axis=-1)
    inc = np.stack(inc, axis=-1)
    if representation == "dcm":
        c0 = np.asarray(initial, dtype=np.float64).reshape(1, 3, 3)
        steps = prv_to_dcm(inc)
        (out,) = _scan((np.concatenate([c0, steps]),), _dcm_mul_soa)
        return renormalize(out)
    s0 = mrp_switch(as_vectors(initial, 3, "initial"))
    steps = quat_to_mrp(quat_exp(inc))
    comps = tuple(np.concatenate([[s0[i]], steps[:, i]]) for i in range(3))
    return np.stack(_scan(comps, _mrp_add_soa), axis=-1)


def _propagate_euler321(gyro: np.ndarray, t: np.ndarray, e0: np.ndarray, tol: float) -> np.ndarray:
    """RK4 of the 3-2-1 Euler-rate equation with plain floats (Schaub eq. 3.57)."""
    out = np.empty((t.shape[0], 3))
    yaw, pitch, roll = (float(v) for v in e0)

    def rate(yaw, pitch, roll, p, q, r):
        cp = math.cos(pitch)
        if abs(cp) < tol:
            raise ZeroDivisionError
        sr, cr = math.sin(roll), math.cos(roll)
        yaw_dot = (sr * q + cr * r) / cp
        pitch_dot = cr * q - sr * r
        roll_dot = p + math.sin(pitch) * yaw_dot
        return yaw_dot, pitch_dot, roll_dot

    g = gyro.tolist()
    for n in range(t.shape[0]):
        if abs(math.cos(pitch)) < tol:
            raise SingularityError(
                f"3-2-1 Euler propagation reached pitch {math.degrees(pitch):.4f} deg at "
                f"t = {t[n]:.6f} s (sample {n}); Gamma(E) is singular there",
                index=n,
                t=float(t[n]),
            )
        out[n] = (yaw, pitch, roll)
        if n + 1 == t.shape[0]:
            break
        dt = t[n + 1] - t[n]
        w0, w1 = g[n], g[n + 1]
        wm = [(a + b) * 0.5 for a, b in zip(w0, w1, strict=True)]
        try:
            k1 = rate(yaw, pitch, roll, *w0)
            k2 = rate(
                yaw + 0.5 * dt * k1[0], pitch + 0.5 * dt * k1[1], roll + 0.5 * dt * k1[2], *wm
            )
            k3 = rate(
                yaw + 0.5 * dt * k2[0], pitch + 0.5 * dt * k2[1], roll + 0.5 * dt * k2[2], *wm
            )
            k4 = rate(yaw + dt * k3[0], pitch + dt * k3[1], roll + dt * k3[2], *w1)
        except ZeroDivisionError:
            raise SingularityError(
                f"3-2-1 Euler propagation reached pitch 90 deg within the step after "
                f"t = {t[n]:.6f} s (sample {n}); Gamma(E) is singular there",
                index=n,
                t=float(t[n]),
            ) from None
        yaw += dt / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        pitch += dt / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        roll += dt / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        if abs(pitch) > 0.5 * math.pi:
            # Crossing +-90 deg in one step: the Euler set can't follow it.
            raise SingularityError(
                f"3-2-1 Euler propagation crossed pitch 90 deg after t = {t[n]:.6f} s "
                f"(sample {n}); Gamma(E) is singular there",
                index=n,
                t=float(t[n]),
            )
    wrap = np.remainder(out[:, [0, 2]] + np.pi, 2 * np.pi) - np.pi
    out[:, 0], out[:, 2] = wrap[:, 0], wrap[:, 1]
    return out

"""Dead-reckoning kinematics: the planar vehicle model and a 3-D strapdown step.

Planar model (MIT 2.017, section 9.4), heading ``phi`` from north toward east
(rad), forward speed ``U`` and lateral (rightward) speed ``V`` (m/s), yaw
rate ``r`` (rad/s), position ``(x, y)`` = (north, east) in m::

    dphi/dt = r,  dx/dt = U cos(phi) - V sin(phi),  dy/dt = U sin(phi) + V cos(phi)

Strapdown in local NED: ``dv_N/dt = [NB] f_B + g_N``, ``dp_N/dt = v_N``, with
``f_B`` the specific force the accelerometer measures (FRD, m/s^2; at rest
and level ``(0, 0, -g)``) and ``g_N = (0, 0, +g)``.
"""

from __future__ import annotations

import math

import numpy as np

from ._array import as_matrices, as_vectors

STANDARD_GRAVITY = 9.80665


def _wrap(a):
    return np.remainder(np.asarray(a) + np.pi, 2.0 * np.pi) - np.pi


def planar_dead_reckoning(
    t,
    u,
    *,
    yaw_rate=None,
    heading=None,
    v=None,
    x0: float = 0.0,
    y0: float = 0.0,
    heading0: float = 0.0,
) -> np.ndarray:
    """Integrate the planar model over a series; returns ``(N, 3)`` of ``(x, y, phi)``.

    Give either ``yaw_rate`` (``r``, integrated from ``heading0``) or
    ``heading`` (used as given). ``u``, ``v``, ``r`` are held constant over
    each interval ``[t_n, t_n+1]`` at their value at ``t_n``, and each step is
    the exact arc for constant ``U, V, r``:
    ``dx = dt sinc(dphi/2) (U cos(phi_m) - V sin(phi_m))``,
    ``dy = dt sinc(dphi/2) (U sin(phi_m) + V cos(phi_m))``, with ``phi_m`` the
    mid-step heading and ``sinc(a) = sin(a)/a``; it closes a circle exactly.
    """
    t = np.asarray(t, dtype=np.float64)
    n = t.shape[0]
    u = np.broadcast_to(np.asarray(u, dtype=np.float64), (n,))
    v = np.zeros(n) if v is None else np.broadcast_to(np.asarray(v, dtype=np.float64), (n,))
    if (yaw_rate is None) == (heading is None):
        raise ValueError("give exactly one of yaw_rate or heading")
    dt = np.diff(t)
    if heading is None:
        r = np.broadcast_to(np.asarray(yaw_rate, dtype=np.float64), (n,))
        dphi = r[:-1] * dt
        phi = heading0 + np.concatenate([[0.0], np.cumsum(dphi)])
    else:
        phi = np.unwrap(np.broadcast_to(np.asarray(heading, dtype=np.float64), (n,)))
        dphi = np.diff(phi)
    phi_m = phi[:-1] + 0.5 * dphi
    s = np.sinc(0.5 * dphi / np.pi) * dt
    dx = s * (u[:-1] * np.cos(phi_m) - v[:-1] * np.sin(phi_m))
    dy = s * (u[:-1] * np.sin(phi_m) + v[:-1] * np.cos(phi_m))
    out = np.empty((n, 3))
    out[:, 0] = x0 + np.concatenate([[0.0], np.cumsum(dx)])
    out[:, 1] = y0 + np.concatenate([[0.0], np.cumsum(dy)])
    out[:, 2] = _wrap(phi)
    return out


def planar_step(x: float, y: float, phi: float, u: float, v: float, r: float, dt: float):
    """One exact arc step of the planar model with plain floats (for per-sample use)."""
    dphi = r * dt
    half = 0.5 * dphi
    s = dt if abs(half) < 1e-9 else dt * math.sin(half) / half
    pm = phi + half
    c, sn = math.cos(pm), math.sin(pm)
    return x + s * (u * c - v * sn), y + s * (u * sn + v * c), phi + dphi


def strapdown_step(p_n, v_n, dcm_bn, f_b, dt: float, g: float = STANDARD_GRAVITY):
    """One strapdown step: ``a_N = [BN]^T f_B + (0, 0, g)``; trapezoidal position.

    Returns ``(p_n', v_n', a_n)``; every vector in NED (m, m/s, m/s^2).
    """
    p_n = as_vectors(p_n, 3, "p_n")
    v_n = as_vectors(v_n, 3, "v_n")
    c = as_matrices(dcm_bn, "dcm_bn")
    a = np.einsum("...ji,...j->...i", c, as_vectors(f_b, 3, "f_b"))
    a = a + np.array([0.0, 0.0, g])
    v1 = v_n + a * dt
    return p_n + 0.5 * (v_n + v1) * dt, v1, a


def strapdown(t, f_b, dcm_bn, p0=(0.0, 0.0, 0.0), v0=(0.0, 0.0, 0.0), g: float = STANDARD_GRAVITY):
    """Batch strapdown over a series: ``f_b (N, 3)``, ``dcm_bn (N, 3, 3)`` at ``t (N,)``.

    Trapezoidal integration of acceleration and velocity. Returns
    ``(p (N, 3), v (N, 3))`` in NED.
    """
    t = np.asarray(t, dtype=np.float64)
    c = as_matrices(dcm_bn, "dcm_bn")
    a = np.einsum("...ji,...j->...i", c, as_vectors(f_b, 3, "f_b")) + np.array([0.0, 0.0, g])
    dt = np.diff(t)[:, None]
    dv = 0.5 * (a[1:] + a[:-1]) * dt
    v = np.asarray(v0, dtype=np.float64) + np.concatenate([np.zeros((1, 3)), np.cumsum(dv, axis=0)])
    dp = 0.5 * (v[1:] + v[:-1]) * dt
    p = np.asarray(p0, dtype=np.float64) + np.concatenate([np.zeros((1, 3)), np.cumsum(dp, axis=0)])
    return p, v

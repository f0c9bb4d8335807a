"""The arithmetic of :class:`~mavkin.kinematics.accelbias.AccelBias`' Kalman filter.

The state ``x`` is a list of 9 floats (phi: nav, rad; b_a: body, m/s^2; b_g: body,
rad/s), the covariance ``P`` a list of 81 (row-major); both are changed in place. ``M``
is ``sum [NB] dt`` over the fix interval, 9 floats row-major (a body axis per column).
Plain floats rather than numpy: at 9 states numpy's cost is its calls, not the
arithmetic.

A Cython pure-Python-mode module: this file runs as Python, and pip compiles the same
file to C as ``mavkin.kinematics._accelbias`` where it finds a compiler (the work on C
arrays, copied in and out of the lists). :func:`propagate` and :func:`measure` are the
compiled ones where they were built (:data:`COMPILED`; ``MAVKIN_PURE_PYTHON=1`` keeps
these), the same bits either way (``tests/test_accelbias_kf.py``).
"""

from __future__ import annotations

from .compiled import PURE_PYTHON, twin

try:
    import cython
except ModuleNotFoundError:  # running as Python without Cython installed
    from . import _cython as cython


@cython.locals(i=cython.int, j=cython.int, k=cython.int, a=cython.double, b=cython.double,
               c=cython.double, g0=cython.double, g1=cython.double, g2=cython.double)  # fmt: skip
def propagate(
    x: list, P: list, M, dphi, q_phi: cython.double, walk_a: cython.double,
    walk_g: cython.double,
) -> None:  # fmt: skip
    """Between fixes: phi moves by the filter's own turning ``dphi`` (nav, rad) and by the
    gyro's bias through ``M``; the covariance grows by the process noise (``q_phi`` rad^2
    on phi, ``walk_a`` and ``walk_g`` on the biases)."""
    m: cython.double[9] = [M[0], M[1], M[2], M[3], M[4], M[5], M[6], M[7], M[8]]
    p: cython.double[81] = P
    x[0] += dphi[0]
    x[1] += dphi[1]
    x[2] += dphi[2]
    g0, g1, g2 = x[6], x[7], x[8]
    x[0] += m[0] * g0 + m[1] * g1 + m[2] * g2
    x[1] += m[3] * g0 + m[4] * g1 + m[5] * g2
    x[2] += m[6] * g0 + m[7] * g1 + m[8] * g2
    # P = F P F^T, F = I + [[0 0 M], [0 0 0], [0 0 0]]: rows 0-2 first, then columns 0-2
    for j in range(9):
        a, b, c = p[54 + j], p[63 + j], p[72 + j]
        p[j] += m[0] * a + m[1] * b + m[2] * c
        p[9 + j] += m[3] * a + m[4] * b + m[5] * c
        p[18 + j] += m[6] * a + m[7] * b + m[8] * c
    for i in range(0, 81, 9):
        a, b, c = p[i + 6], p[i + 7], p[i + 8]
        p[i] += a * m[0] + b * m[1] + c * m[2]
        p[i + 1] += a * m[3] + b * m[4] + c * m[5]
        p[i + 2] += a * m[6] + b * m[7] + c * m[8]
    for k in range(3):
        p[10 * k] += q_phi
        p[30 + 10 * k] += walk_a
        p[60 + 10 * k] += walk_g
    for i in range(81):
        P[i] = p[i]


@cython.locals(
    i=cython.int, j=cython.int, a=cython.int, b=cython.int, r=cython.int,
    e0=cython.double, e1=cython.double, e2=cython.double, s=cython.double,
    s00=cython.double, s01=cython.double, s02=cython.double, s11=cython.double,
    s12=cython.double, s22=cython.double, A=cython.double, B=cython.double,
    C=cython.double, E=cython.double, F=cython.double, I_=cython.double, det=cython.double,
    y0=cython.double, y1=cython.double, y2=cython.double, u0=cython.double,
    u1=cython.double, u2=cython.double, nis=cython.double, k0=cython.double,
    k1=cython.double, k2=cython.double, v=cython.double, trace=cython.double,
)  # fmt: skip
def measure(
    x: list, P: list, M, measured, expected, applied, noise_var: cython.double,
    gate: cython.double, hold: cython.bint,
) -> tuple[float, float | None]:  # fmt: skip
    """One velocity match: ``measured - expected`` (nav, m/s; the ``applied`` bias, body
    m/s^2, put back through ``M``) against ``phi x expected + M b_a``, with ``noise_var``
    (m/s)^2 on each axis. Returns the normalised innovation squared and, when it is within
    ``gate`` and the update was made, what the innovations hold beyond the state's share
    (``y.y - trace(H P H^T)``, for learning the noise), else None and nothing changes.
    ``hold``: the biases are held (a Schmidt-Kalman "consider" update)."""
    m: cython.double[9] = [M[0], M[1], M[2], M[3], M[4], M[5], M[6], M[7], M[8]]
    xs: cython.double[9] = x
    p: cython.double[81] = P
    e0, e1, e2 = expected[0], expected[1], expected[2]
    # the residual; H's non-zeros by row, and their columns
    y: cython.double[3] = [
        (measured[0] - e0) + (m[0] * applied[0] + m[1] * applied[1] + m[2] * applied[2]),
        (measured[1] - e1) + (m[3] * applied[0] + m[4] * applied[1] + m[5] * applied[2]),
        (measured[2] - e2) + (m[6] * applied[0] + m[7] * applied[1] + m[8] * applied[2]),
    ]
    h: cython.double[15] = [
        e2, -e1, m[0], m[1], m[2], -e2, e0, m[3], m[4], m[5], e1, -e0, m[6], m[7], m[8],
    ]  # fmt: skip
    cols: cython.int[15] = [1, 2, 3, 4, 5, 0, 2, 3, 4, 5, 0, 1, 3, 4, 5]
    for i in range(3):
        s = 0.0
        for j in range(5):
            s += h[5 * i + j] * xs[cols[5 * i + j]]
        y[i] = y[i] - s
    HP: cython.double[27] = [0.0] * 27  # H P, 3 x 9
    for i in range(3):
        for b in range(9):
            s = 0.0
            for j in range(5):
                s += h[5 * i + j] * p[9 * cols[5 * i + j] + b]
            HP[9 * i + b] = s
    hph: cython.double[9] = [0.0] * 9  # H P H^T
    for i in range(3):
        for a in range(3):
            s = 0.0
            for j in range(5):
                s += h[5 * a + j] * HP[9 * i + cols[5 * a + j]]
            hph[3 * i + a] = s
    s00, s01, s02 = hph[0] + noise_var, hph[1], hph[2]
    s11, s12, s22 = hph[4] + noise_var, hph[5], hph[8] + noise_var
    # the inverse of the symmetric S by cofactors (its upper triangle)
    A, B, C = s11 * s22 - s12 * s12, s02 * s12 - s01 * s22, s01 * s12 - s02 * s11
    det = s00 * A + s01 * B + s02 * C
    E, F, I_ = s00 * s22 - s02 * s02, s01 * s02 - s00 * s12, s00 * s11 - s01 * s01
    Si: cython.double[9] = [
        A / det, B / det, C / det, B / det, E / det, F / det, C / det, F / det, I_ / det
    ]  # fmt: skip
    y0, y1, y2 = y[0], y[1], y[2]
    u0 = y0 * Si[0] + y1 * Si[3] + y2 * Si[6]
    u1 = y0 * Si[1] + y1 * Si[4] + y2 * Si[7]
    u2 = y0 * Si[2] + y1 * Si[5] + y2 * Si[8]
    nis = u0 * y0 + u1 * y1 + u2 * y2
    if nis > gate:
        return nis, None
    K: cython.double[27] = [0.0] * 27  # K = (S^-1 H P)^T, 9 x 3
    for b in range(9):
        for i in range(3):
            K[3 * b + i] = (
                Si[3 * i] * HP[b] + Si[3 * i + 1] * HP[9 + b] + Si[3 * i + 2] * HP[18 + b]
            )
    if hold:
        for b in range(9, 18):
            K[b] = 0.0
    for b in range(9):
        k0, k1, k2 = K[3 * b], K[3 * b + 1], K[3 * b + 2]
        xs[b] += k0 * y0 + k1 * y1 + k2 * y2
    if hold:
        _joseph(p, K, h, cols, noise_var)
    else:
        for a in range(9):
            k0, k1, k2 = K[3 * a], K[3 * a + 1], K[3 * a + 2]
            r = 9 * a
            for b in range(9):
                p[r + b] -= k0 * HP[b] + k1 * HP[9 + b] + k2 * HP[18 + b]
    # symmetric again: (P + P^T) / 2
    for a in range(9):
        for b in range(a + 1, 9):
            v = (p[9 * a + b] + p[9 * b + a]) * 0.5
            p[9 * a + b] = v
            p[9 * b + a] = v
    for a in range(9):
        x[a] = xs[a]
    for a in range(81):
        P[a] = p[a]
    trace = hph[0] + hph[4] + hph[8]
    return nis, (y0 * y0 + y1 * y1 + y2 * y2) - trace


@cython.cfunc
@cython.locals(a=cython.int, b=cython.int, c=cython.int, i=cython.int, j=cython.int,
               s=cython.double, kh=cython.double)  # fmt: skip
def _joseph(
    p: cython.p_double, K: cython.p_double, h: cython.p_double, cols: cython.p_int,
    noise_var: cython.double,
) -> cython.void:  # fmt: skip
    """``P = (I - K H) P (I - K H)^T + noise_var K K^T``, for a gain with rows zeroed
    (the simple ``P - K H P`` holds only for the optimal gain)."""
    H: cython.double[27] = [0.0] * 27
    for i in range(3):
        for j in range(5):
            H[9 * i + cols[5 * i + j]] = h[5 * i + j]
    ikh: cython.double[81] = [0.0] * 81
    for a in range(9):
        for b in range(9):
            kh = K[3 * a] * H[b] + K[3 * a + 1] * H[9 + b] + K[3 * a + 2] * H[18 + b]
            ikh[9 * a + b] = (1.0 if a == b else 0.0) - kh
    tmp: cython.double[81] = [0.0] * 81  # (I - K H) P
    for a in range(9):
        for b in range(9):
            s = 0.0
            for c in range(9):
                s += ikh[9 * a + c] * p[9 * c + b]
            tmp[9 * a + b] = s
    for a in range(9):
        for b in range(9):
            s = 0.0
            for c in range(9):
                s += tmp[9 * a + c] * ikh[9 * b + c]
            p[9 * a + b] = s + noise_var * (
                K[3 * a] * K[3 * b] + K[3 * a + 1] * K[3 * b + 1] + K[3 * a + 2] * K[3 * b + 2]
            )


py_propagate, py_measure = propagate, measure
_accelbias = twin("_accelbias", cython.compiled)
COMPILED = _accelbias is not None and not PURE_PYTHON
if COMPILED:
    propagate, measure = _accelbias.propagate, _accelbias.measure

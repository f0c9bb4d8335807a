"""The arithmetic of :class:`~mavkin.kinematics.accelbias.AccelBias`' Kalman filter, in
plain floats: the reference of its C twin (``kinematics/_accelbias.c``), which does the
same operations in the same order and so gives the same bits.

The state ``x`` is a list of 9 floats (phi: nav, rad; b_a: body, m/s^2; b_g: body,
rad/s), the covariance ``P`` a list of 81 (row-major); both are changed in place. ``M``
is ``sum [NB] dt`` over the fix interval, 9 floats row-major (a body axis per column).
Plain floats rather than numpy: at 9 states numpy's cost is its calls, not the
arithmetic, and its matrix products (BLAS: its own summation order, fused multiply-adds)
cannot be followed to the bit in C.
"""

from __future__ import annotations


def propagate(
    x: list, P: list, M, dphi, q_phi: float, walk_a: float, walk_g: float
) -> None:  # fmt: skip
    """Between fixes: phi moves by the filter's own turning ``dphi`` (nav, rad) and by the
    gyro's bias through ``M``; the covariance grows by the process noise (``q_phi`` rad^2
    on phi, ``walk_a`` and ``walk_g`` on the biases)."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = M
    x[0] += dphi[0]
    x[1] += dphi[1]
    x[2] += dphi[2]
    g0, g1, g2 = x[6], x[7], x[8]
    x[0] += m0 * g0 + m1 * g1 + m2 * g2
    x[1] += m3 * g0 + m4 * g1 + m5 * g2
    x[2] += m6 * g0 + m7 * g1 + m8 * g2
    # P = F P F^T, F = I + [[0 0 M], [0 0 0], [0 0 0]]: rows 0-2 first, then columns 0-2
    for j in range(9):
        a, b, c = P[54 + j], P[63 + j], P[72 + j]
        P[j] += m0 * a + m1 * b + m2 * c
        P[9 + j] += m3 * a + m4 * b + m5 * c
        P[18 + j] += m6 * a + m7 * b + m8 * c
    for i in range(0, 81, 9):
        a, b, c = P[i + 6], P[i + 7], P[i + 8]
        P[i] += a * m0 + b * m1 + c * m2
        P[i + 1] += a * m3 + b * m4 + c * m5
        P[i + 2] += a * m6 + b * m7 + c * m8
    for k in (0, 10, 20):
        P[k] += q_phi
    for k in (30, 40, 50):
        P[k] += walk_a
    for k in (60, 70, 80):
        P[k] += walk_g


def measure(
    x: list, P: list, M, measured, expected, applied, noise_var: float, gate: float,
    hold: bool,
) -> tuple[float, float | None]:  # fmt: skip
    """One velocity match: ``measured - expected`` (nav, m/s; the ``applied`` bias, body
    m/s^2, put back through ``M``) against ``phi x expected + M b_a``, with ``noise_var``
    (m/s)^2 on each axis. Returns the normalised innovation squared and, when it is within
    ``gate`` and the update was made, what the innovations hold beyond the state's share
    (``y.y - trace(H P H^T)``, for learning the noise), else None and nothing changes.
    ``hold``: the biases are held (a Schmidt-Kalman "consider" update)."""
    m0, m1, m2, m3, m4, m5, m6, m7, m8 = M
    e0, e1, e2 = expected
    a0, a1, a2 = applied
    r0 = (measured[0] - e0) + (m0 * a0 + m1 * a1 + m2 * a2)
    r1 = (measured[1] - e1) + (m3 * a0 + m4 * a1 + m5 * a2)
    r2 = (measured[2] - e2) + (m6 * a0 + m7 * a1 + m8 * a2)
    # H = [-[e x] M 0]: phi x e = -[e x] phi; its rows' non-zeros, with their columns
    rows = (
        ((1, e2), (2, -e1), (3, m0), (4, m1), (5, m2)),
        ((0, -e2), (2, e0), (3, m3), (4, m4), (5, m5)),
        ((0, e1), (1, -e0), (3, m6), (4, m7), (5, m8)),
    )
    y = [r - _times(h, x) for r, h in zip((r0, r1, r2), rows, strict=True)]
    HP = [[_times_column(h, P, j) for j in range(9)] for h in rows]  # H P, 3 x 9
    hph = [[_times(h, HP[i]) for h in rows] for i in range(3)]  # H P H^T
    s00, s01, s02 = hph[0][0] + noise_var, hph[0][1], hph[0][2]
    s11, s12, s22 = hph[1][1] + noise_var, hph[1][2], hph[2][2] + noise_var
    # the inverse of the symmetric S by cofactors (its upper triangle)
    A, B, C = s11 * s22 - s12 * s12, s02 * s12 - s01 * s22, s01 * s12 - s02 * s11
    det = s00 * A + s01 * B + s02 * C
    E, F, I_ = s00 * s22 - s02 * s02, s01 * s02 - s00 * s12, s00 * s11 - s01 * s01
    Si = ((A / det, B / det, C / det), (B / det, E / det, F / det), (C / det, F / det, I_ / det))
    y0, y1, y2 = y
    u = [y0 * Si[0][k] + y1 * Si[1][k] + y2 * Si[2][k] for k in range(3)]
    nis = u[0] * y0 + u[1] * y1 + u[2] * y2
    if nis > gate:
        return nis, None
    # K = (S^-1 H P)^T, 9 x 3
    K = [
        [Si[i][0] * HP[0][j] + Si[i][1] * HP[1][j] + Si[i][2] * HP[2][j] for i in range(3)]
        for j in range(9)
    ]
    if hold:
        for j in (3, 4, 5):
            K[j] = [0.0, 0.0, 0.0]
    for j in range(9):
        k0, k1, k2 = K[j]
        x[j] += k0 * y0 + k1 * y1 + k2 * y2
    if hold:
        _joseph(P, K, rows, noise_var)
    else:
        for a in range(9):
            k0, k1, k2 = K[a]
            r = 9 * a
            for b in range(9):
                P[r + b] -= k0 * HP[0][b] + k1 * HP[1][b] + k2 * HP[2][b]
    # symmetric again: (P + P^T) / 2
    for a in range(9):
        for b in range(a + 1, 9):
            v = (P[9 * a + b] + P[9 * b + a]) * 0.5
            P[9 * a + b] = P[9 * b + a] = v
    trace = hph[0][0] + hph[1][1] + hph[2][2]
    return nis, (y0 * y0 + y1 * y1 + y2 * y2) - trace


def _times(h, v) -> float:
    """A row of H (its non-zeros: column, value) times the 9-vector ``v``."""
    s = 0.0
    for col, w in h:
        s += w * v[col]
    return s


def _times_column(h, P: list, j: int) -> float:
    """A row of H times column ``j`` of ``P``."""
    s = 0.0
    for col, w in h:
        s += w * P[9 * col + j]
    return s


def _joseph(P: list, K, rows, noise_var: float) -> None:
    """``P = (I - K H) P (I - K H)^T + noise_var K K^T``, for a gain with rows zeroed
    (the simple ``P - K H P`` holds only for the optimal gain)."""
    H = [[0.0] * 9 for _ in range(3)]
    for i in range(3):
        for col, w in rows[i]:
            H[i][col] = w
    ikh = [0.0] * 81
    for a in range(9):
        k0, k1, k2 = K[a]
        for b in range(9):
            kh = k0 * H[0][b] + k1 * H[1][b] + k2 * H[2][b]
            ikh[9 * a + b] = (1.0 if a == b else 0.0) - kh
    tmp = [0.0] * 81  # (I - K H) P
    for a in range(9):
        for b in range(9):
            s = 0.0
            for c in range(9):
                s += ikh[9 * a + c] * P[9 * c + b]
            tmp[9 * a + b] = s
    for a in range(9):
        for b in range(9):
            s = 0.0
            for c in range(9):
                s += tmp[9 * a + c] * ikh[9 * b + c]
            ka, kb = K[a], K[b]
            P[9 * a + b] = s + noise_var * (ka[0] * kb[0] + ka[1] * kb[1] + ka[2] * kb[2])

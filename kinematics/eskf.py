"""The error-state Kalman filter's arithmetic: the nominal state, its covariance, and one
scalar measurement at a time (the measurements' models are :mod:`.error_state_models`).

Nominal state: the attitude ``q`` (scalar first, ``[NB] = R(q)``), velocity ``v`` and
position ``p`` (NED about home), the gyro's bias ``bg`` and the accelerometer's ``ba``
(body). Error state, 15 values in this order: ``dtheta`` (a navigation-frame rotation
vector, the true ``[NB]`` being ``Exp(dtheta) [NB]``: Sola 2017, section 7), ``dv``,
``dp``, ``dbg``, ``dba``. :meth:`ErrorStateKernel.predict` steps the state over one IMU
interval and the covariance as ``P + dt (A P + P A^T) + dt^2 A P A^T + Q``;
:meth:`ErrorStateKernel.fuse` is one scalar measurement ``y = H dx + noise``, gated,
its error injected. The equations are in ``docs/estimator.md``.

A Cython pure-Python-mode module: this file runs as Python, and pip compiles the same
file to C as ``mavkin.kinematics._eskf`` where it finds a compiler.
:func:`error_state_kernel` gives the compiled class where it was built (:data:`COMPILED`;
``MAVKIN_PURE_PYTHON=1`` gives this one). Frames: body FRD, navigation NED; rad, m, s.
"""

from __future__ import annotations

from .compiled import PURE_PYTHON, twin
from .deadreckoning import STANDARD_GRAVITY

try:
    import cython
except ModuleNotFoundError:  # running as Python without Cython installed
    from . import _cython as cython

if cython.compiled:
    from cython.cimports.libc.math import cos, sin, sqrt
else:
    from math import cos, sin, sqrt

N = cython.declare(cython.int, 15)  # error states
THETA = cython.declare(cython.int, 0)  # where each block starts
VEL = cython.declare(cython.int, 3)
POS = cython.declare(cython.int, 6)
BG = cython.declare(cython.int, 9)
BA = cython.declare(cython.int, 12)
# IMU samples of (t, v, p) kept for delayed measurements (2.5 s at 200 Hz)
HISTORY = cython.declare(cython.int, 512)
G = cython.declare(cython.double, STANDARD_GRAVITY)  # m/s^2


@cython.final
@cython.cclass
class ErrorStateKernel:
    """The nominal state and the 15x15 covariance, with explicit getters. The bias walks
    (rad/s/sqrt(s) and m/s^2/sqrt(s)) and limits (an axis) are given when it is made."""

    P: cython.double[225]
    q: cython.double[4]
    v: cython.double[3]
    p: cython.double[3]
    bg: cython.double[3]
    ba: cython.double[3]
    R: cython.double[9]  # [NB] of q, row-major (as of the last predict or injection)
    B: cython.double[225]  # scratch of predict: A P
    D: cython.double[225]  # and A P A^T
    hk: cython.double[30]  # scratch of fuse: H, then P H^T
    dx: cython.double[15]  # the correction to inject
    h_t: cython.double[512]
    h_v: cython.double[1536]
    h_p: cython.double[1536]
    h_n: cython.int
    h_head: cython.int
    gyro_walk: cython.double  # rad/s/sqrt(s): the gyro bias's random walk
    accel_walk: cython.double  # m/s^2/sqrt(s): the accelerometer bias's
    bias_limit_g: cython.double  # rad/s an axis
    bias_limit_a: cython.double  # m/s^2 an axis

    def __init__(
        self, gyro_walk: float, accel_walk: float, bias_limit_g: float, bias_limit_a: float
    ) -> None:
        self.P = [0.0] * 225
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.p = [0.0, 0.0, 0.0]
        self.bg = [0.0, 0.0, 0.0]
        self.ba = [0.0, 0.0, 0.0]
        self.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        self.B = [0.0] * 225
        self.D = [0.0] * 225
        self.hk = [0.0] * 30
        self.dx = [0.0] * 15
        self.h_t = [0.0] * 512  # HISTORY
        self.h_v = [0.0] * 1536
        self.h_p = [0.0] * 1536
        self.h_n, self.h_head = 0, 0
        self.gyro_walk, self.accel_walk = gyro_walk, accel_walk
        self.bias_limit_g, self.bias_limit_a = bias_limit_g, bias_limit_a

    def attitude(self) -> tuple[float, float, float, float]:
        """``(w, x, y, z)``, ``[NB] = R(q)``."""
        return (self.q[0], self.q[1], self.q[2], self.q[3])

    def velocity(self) -> tuple[float, float, float]:
        """m/s, NED."""
        return (self.v[0], self.v[1], self.v[2])

    def position(self) -> tuple[float, float, float]:
        """m, NED about home."""
        return (self.p[0], self.p[1], self.p[2])

    def gyro_bias(self) -> tuple[float, float, float]:
        """rad/s, body."""
        return (self.bg[0], self.bg[1], self.bg[2])

    def accel_bias(self) -> tuple[float, float, float]:
        """m/s^2, body."""
        return (self.ba[0], self.ba[1], self.ba[2])

    def covariance(self) -> list[float]:
        """The 15x15 covariance, row-major (error-state order)."""
        return [self.P[i] for i in range(225)]

    @cython.locals(i=cython.int)
    def variances(self) -> list[float]:
        """The covariance's diagonal (error-state order)."""
        return [self.P[16 * i] for i in range(N)]

    def rotation(self) -> tuple[float, ...]:
        """``[NB]`` of the attitude, row-major."""
        return tuple(self.R[i] for i in range(9))

    def set_attitude(self, w: float, x: float, y: float, z: float) -> None:
        self._set_product(1.0, 0.0, 0.0, 0.0, w, x, y, z)  # normalised

    @cython.locals(i=cython.int)
    def rotate(self, rx: cython.double, ry: cython.double, rz: cython.double) -> None:
        """The attitude turned by the rotation vector ``r`` (NED, rad): ``q <- Exp(r) q``."""
        for i in range(15):
            self.dx[i] = 0.0
        self.dx[0], self.dx[1], self.dx[2] = rx, ry, rz
        self._inject()

    @cython.locals(i=cython.int, j=cython.int)
    def shift(self, dv, dp) -> None:
        """Velocity and position moved by ``dv`` and ``dp`` (NED), and the history kept
        with them: a reset to a measurement, after which the delayed measurements still
        compare like with like."""
        for i in range(3):
            self.v[i] += dv[i]
            self.p[i] += dp[i]
            for j in range(self.h_n):
                self.h_v[3 * j + i] += dv[i]
                self.h_p[3 * j + i] += dp[i]

    @cython.locals(i=cython.int, j=cython.int)
    def set_block(self, start: cython.int, variances) -> None:
        """The rows and columns of a block (``THETA``, ``VEL``, ...) cleared, its diagonal
        ``variances`` (three): what was known of it is forgotten."""
        for i in range(start, start + 3):
            for j in range(N):
                self.P[N * i + j] = 0.0
                self.P[N * j + i] = 0.0
            self.P[16 * i] = variances[i - start]

    @cython.locals(i=cython.int)
    def inflate(self, start: cython.int, variance: cython.double) -> None:
        """Add ``variance`` to a block's diagonal (an unmodelled disturbance)."""
        for i in range(start, start + 3):
            self.P[16 * i] += variance

    @cython.cfunc
    @cython.inline
    @cython.locals(w=cython.double, x=cython.double, y=cython.double, z=cython.double)
    def _rotation(self) -> cython.void:
        w, x, y, z = self.q[0], self.q[1], self.q[2], self.q[3]
        R: cython.p_double = self.R
        R[0] = 1.0 - 2.0 * (y * y + z * z)
        R[1] = 2.0 * (x * y - w * z)
        R[2] = 2.0 * (x * z + w * y)
        R[3] = 2.0 * (x * y + w * z)
        R[4] = 1.0 - 2.0 * (x * x + z * z)
        R[5] = 2.0 * (y * z - w * x)
        R[6] = 2.0 * (x * z - w * y)
        R[7] = 2.0 * (y * z + w * x)
        R[8] = 1.0 - 2.0 * (x * x + y * y)

    @cython.ccall
    @cython.locals(
        i=cython.int, j=cython.int, k=cython.int, fx=cython.double, fy=cython.double,
        fz=cython.double, wx=cython.double, wy=cython.double, wz=cython.double,
        fn=cython.double, fe=cython.double, fd=cython.double, a=cython.double,
        s=cython.double, c=cython.double, h=cython.double, rw=cython.double,
        rx=cython.double, ry=cython.double, rz=cython.double, vn=cython.double,
        ve=cython.double, vd=cython.double, gb=cython.double,
        ab=cython.double,
    )  # fmt: skip
    def predict(
        self, t: cython.double, dt: cython.double, gx: cython.double, gy: cython.double,
        gz: cython.double, ax: cython.double, ay: cython.double, az: cython.double,
        q_theta: cython.double, q_vel: cython.double,
    ):  # fmt: skip
        """One IMU interval ``dt`` (s) ending at ``t``: the body rate ``g`` (rad/s) and
        specific force ``a`` (m/s^2) over it, as measured (the biases come off here);
        ``q_theta`` (rad^2) and ``q_vel`` ((m/s)^2) the interval's process noise on each
        axis of the attitude and the velocity."""
        R: cython.p_double = self.R
        P: cython.p_double = self.P
        B: cython.p_double = self.B
        D: cython.p_double = self.D
        wx, wy, wz = gx - self.bg[0], gy - self.bg[1], gz - self.bg[2]
        ax, ay, az = ax - self.ba[0], ay - self.ba[1], az - self.ba[2]
        # f + (w dt / 2) x f: f in the axes of the interval's middle (the start's errs in turns)
        fx = ax + 0.5 * dt * (wy * az - wz * ay)
        fy = ay + 0.5 * dt * (wz * ax - wx * az)
        fz = az + 0.5 * dt * (wx * ay - wy * ax)
        fn = R[0] * fx + R[1] * fy + R[2] * fz
        fe = R[3] * fx + R[4] * fy + R[5] * fz
        fd = R[6] * fx + R[7] * fy + R[8] * fz
        # B = A P, then D = A B^T = A P A^T: the same rows of A applied twice
        self._times_a(P, B, N, 1, fn, fe, fd)
        self._times_a(B, D, 1, N, fn, fe, fd)
        for i in range(N):
            for j in range(i, N):
                a = P[N * i + j] + dt * (B[N * i + j] + B[N * j + i]) + dt * dt * D[N * i + j]
                P[N * i + j] = a
                P[N * j + i] = a
        gb, ab = self.gyro_walk * self.gyro_walk * dt, self.accel_walk * self.accel_walk * dt
        for k in range(3):
            P[16 * (THETA + k)] += q_theta
            P[16 * (VEL + k)] += q_vel
            P[16 * (BG + k)] += gb
            P[16 * (BA + k)] += ab
        # the nominal state: velocity and position (trapezoid), then the attitude
        vn, ve, vd = self.v[0], self.v[1], self.v[2]
        self.v[0] = vn + fn * dt
        self.v[1] = ve + fe * dt
        self.v[2] = vd + (fd + G) * dt
        self.p[0] += 0.5 * (vn + self.v[0]) * dt
        self.p[1] += 0.5 * (ve + self.v[1]) * dt
        self.p[2] += 0.5 * (vd + self.v[2]) * dt
        # q (x) exp(w dt / 2), exact for a constant rate
        a = sqrt(wx * wx + wy * wy + wz * wz)
        h = 0.5 * a * dt
        c, s = cos(h), 0.5 * dt * (sin(h) / h if h > 1e-9 else 1.0)
        rw, rx, ry, rz = c, s * wx, s * wy, s * wz
        self._set_product(self.q[0], self.q[1], self.q[2], self.q[3], rw, rx, ry, rz)
        self._remember(t)

    @cython.cfunc
    @cython.locals(i=cython.int, j=cython.int, o=cython.int)
    def _times_a(
        self, M: cython.p_double, out: cython.p_double, sr: cython.int, sc: cython.int,
        fn: cython.double, fe: cython.double, fd: cython.double,
    ) -> cython.void:  # fmt: skip
        # out = A M', M'[r][j] = M[sr r + sc j] (M itself, or its transpose); A's rows
        # have at most six entries, so they are applied as they are, not as a 15x15 matrix
        R: cython.p_double = self.R
        for j in range(N):
            o = sc * j
            for i in range(3):
                out[N * i + j] = -(
                    R[3 * i] * M[o + sr * 9]
                    + R[3 * i + 1] * M[o + sr * 10]
                    + R[3 * i + 2] * M[o + sr * 11]
                )  # -[NB] dbg
                out[N * (3 + i) + j] = -(
                    R[3 * i] * M[o + sr * 12]
                    + R[3 * i + 1] * M[o + sr * 13]
                    + R[3 * i + 2] * M[o + sr * 14]
                )  # -[NB] dba
                out[N * (6 + i) + j] = M[o + sr * (3 + i)]  # dp' = dv
            # -[f_N x] dtheta on the velocity rows
            out[N * 3 + j] += fd * M[o + sr] - fe * M[o + sr * 2]
            out[N * 4 + j] += fn * M[o + sr * 2] - fd * M[o]
            out[N * 5 + j] += fe * M[o] - fn * M[o + sr]
            for i in range(9, N):
                out[N * i + j] = 0.0

    @cython.cfunc
    @cython.locals(w=cython.double, x=cython.double, y=cython.double, z=cython.double,
                   n=cython.double)  # fmt: skip
    def _set_product(
        self, aw: cython.double, ax: cython.double, ay: cython.double, az: cython.double,
        bw: cython.double, bx: cython.double, by: cython.double, bz: cython.double,
    ) -> cython.void:  # fmt: skip
        # q <- a (x) b (Hamilton), renormalised with the scalar part kept >= 0
        w = aw * bw - ax * bx - ay * by - az * bz
        x = aw * bx + ax * bw + ay * bz - az * by
        y = aw * by - ax * bz + ay * bw + az * bx
        z = aw * bz + ax * by - ay * bx + az * bw
        n = sqrt(w * w + x * x + y * y + z * z)
        if w < 0.0:
            n = -n
        self.q[0], self.q[1], self.q[2], self.q[3] = w / n, x / n, y / n, z / n
        self._rotation()

    @cython.cfunc
    @cython.locals(k=cython.int)
    def _remember(self, t: cython.double) -> cython.void:
        k = self.h_head
        self.h_t[k] = t
        self.h_v[3 * k], self.h_v[3 * k + 1], self.h_v[3 * k + 2] = self.v[0], self.v[1], self.v[2]
        self.h_p[3 * k], self.h_p[3 * k + 1], self.h_p[3 * k + 2] = self.p[0], self.p[1], self.p[2]
        self.h_head = (k + 1) % HISTORY
        if self.h_n < HISTORY:
            self.h_n += 1

    def forget_history(self) -> None:
        """The velocity and position history is no longer this state's (a reset)."""
        self.h_n = 0
        self.h_head = 0  # so that the entries kept are the first h_n until the ring is full

    @cython.locals(k=cython.int, j=cython.int, a=cython.double)
    def state_at(self, t: cython.double):
        """``(v, p)`` (NED, m/s and m) at time ``t`` (s), interpolated between the IMU
        samples kept; None when ``t`` is before the oldest one or nothing is kept. After
        the newest, the newest."""
        if self.h_n == 0:
            return None
        k = (self.h_head - 1 + HISTORY) % HISTORY
        if t >= self.h_t[k]:
            return (self._between(self.h_v, k, k, 0.0), self._between(self.h_p, k, k, 0.0))
        for _ in range(1, self.h_n):
            j = (k - 1 + HISTORY) % HISTORY  # the one before k
            if self.h_t[j] <= t:
                a = (t - self.h_t[j]) / (self.h_t[k] - self.h_t[j])
                return (self._between(self.h_v, j, k, a), self._between(self.h_p, j, k, a))
            k = j
        return None

    @cython.cfunc
    def _between(self, h: cython.p_double, j: cython.int, k: cython.int, a: cython.double):
        return (
            h[3 * j] + a * (h[3 * k] - h[3 * j]),
            h[3 * j + 1] + a * (h[3 * k + 1] - h[3 * j + 1]),
            h[3 * j + 2] + a * (h[3 * k + 2] - h[3 * j + 2]),
        )

    @cython.ccall
    @cython.locals(i=cython.int, j=cython.int, S=cython.double, nis=cython.double,
                   kj=cython.double, y_=cython.double)  # fmt: skip
    def fuse(self, H, y: cython.double, r: cython.double, gate: cython.double) -> float:
        """One scalar measurement: ``y`` the innovation (measured less predicted), ``H``
        its 15 sensitivities to the error state, ``r`` its noise variance. Returns its
        test ratio ``y^2 / (S gate^2)`` (``S = H P H^T + r``); at most 1 the update is
        made and the error injected, above it nothing changes (``gate`` sigmas: the
        innovation gate)."""
        P: cython.p_double = self.P
        hk: cython.p_double = self.hk
        for i in range(N):
            hk[i] = H[i]
        # hk: H, then k = P H^T; dx the correction k y / S
        for i in range(N):
            kj = 0.0
            for j in range(N):
                if hk[j] != 0.0:
                    kj += P[N * i + j] * hk[j]
            hk[N + i] = kj
        S = r
        for i in range(N):
            S += hk[i] * hk[N + i]
        nis = y * y / S
        if nis > gate * gate:
            return nis / (gate * gate)
        y_ = y / S
        for i in range(N):
            self.dx[i] = hk[N + i] * y_
            kj = hk[N + i] / S
            for j in range(i, N):
                P[N * i + j] -= kj * hk[N + j]
                P[N * j + i] = P[N * i + j]
        self._inject()
        return nis / (gate * gate)

    @cython.cfunc
    @cython.locals(
        i=cython.int, a=cython.double, s=cython.double, c=cython.double, rx=cython.double,
        ry=cython.double, rz=cython.double, lim=cython.double,
    )  # fmt: skip
    def _inject(self) -> cython.void:
        # q <- Exp(dtheta) (x) q: the error is in the navigation frame
        dx: cython.p_double = self.dx
        a = sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2])
        c = cos(0.5 * a)
        s = sin(0.5 * a) / a if a > 1e-12 else 0.5
        rx, ry, rz = s * dx[0], s * dx[1], s * dx[2]
        self._set_product(c, rx, ry, rz, self.q[0], self.q[1], self.q[2], self.q[3])
        lim = self.bias_limit_g
        for i in range(3):
            self.v[i] += dx[VEL + i]
            self.p[i] += dx[POS + i]
            self.bg[i] = min(lim, max(-lim, self.bg[i] + dx[BG + i]))
            self.ba[i] = min(self.bias_limit_a, max(-self.bias_limit_a, self.ba[i] + dx[BA + i]))


_twin = twin("_eskf", cython.compiled)
COMPILED = _twin is not None and not PURE_PYTHON
_Kernel = _twin.ErrorStateKernel if _twin is not None else None


def error_state_kernel(
    gyro_walk: float, accel_walk: float, bias_limit_g: float, bias_limit_a: float
) -> ErrorStateKernel:
    """The kernel: compiled where built (:data:`COMPILED`)."""
    cls = _Kernel if COMPILED else ErrorStateKernel
    return cls(gyro_walk, accel_walk, bias_limit_g, bias_limit_a)

"""The error-state filter's measurement models: what each measurement's innovation is
sensitive to (its row ``H`` over the 15 error states of :mod:`.eskf`, in their order),
and the Euler angles' sensitivity to the attitude error, which turns the covariance into
each axis's 1-sigma.

All take the attitude as ``R = [NB]`` row-major (:meth:`.eskf.ErrorStateKernel.rotation`)
and the error ``dtheta`` as the kernel holds it: a rotation vector in the navigation
frame, the true ``[NB]`` being ``Exp(dtheta) [NB]``. Body FRD, navigation NED; rad,
m/s^2. The derivations are in ``docs/estimator.md``. These run a few times a second
(the compass at 10 Hz, the up reference at 20 Hz, GPS at its rate), so they are Python.
:func:`turn_acceleration` is the kinematic acceleration the up reference takes off the
accelerometer in a coordinated turn.
"""

from __future__ import annotations

import math

from .eskf import BA, N

# H of one error state measured directly (a GPS velocity or position axis, the heading
# as the attitude error about down): UNIT_ROWS[i] is 1 at i, 0 elsewhere
UNIT_ROWS = [tuple(1.0 if j == i else 0.0 for j in range(N)) for i in range(N)]


def heading_row(R: tuple[float, ...]) -> list[float]:
    """``H`` of the heading (3-2-1 yaw, rad): ``d yaw = dtheta_z - R20 (R00 dtheta_x +
    R10 dtheta_y) / (R00^2 + R10^2)`` for ``[NB] <- (I + [dtheta x]) [NB]``."""
    h2 = max(R[0] * R[0] + R[3] * R[3], 1e-12)
    row = [0.0] * N
    row[0] = -R[6] * R[0] / h2
    row[1] = -R[6] * R[3] / h2
    row[2] = 1.0
    return row


def turn_acceleration(
    R: tuple[float, ...], rate: tuple[float, float, float], airspeed: float
) -> tuple[float, float]:
    """The kinematic acceleration (north and east, m/s^2) of a vehicle flying nose-first at
    ``airspeed`` (m/s) along its body x axis while it turns at the body ``rate`` (rad/s,
    the gyro's bias off): ``a = [NB] (w x v_B)`` with ``v_B = (V, 0, 0)``, so
    ``w x v_B = (0, w_z V, -w_y V)``. Coordinated flight at a steady airspeed: no sideslip,
    no angle of attack, a steady wind (which adds no acceleration, so the airspeed, not the
    ground speed, is the speed to take). Premerlani and Bizard's centripetal correction
    of the accelerometer (the DCM's, with the airspeed)."""
    ay, az = rate[2] * airspeed, -rate[1] * airspeed
    return (R[1] * ay + R[2] * az, R[4] * ay + R[5] * az)


def gravity_rows(
    R: tuple[float, ...], ba: tuple[float, float, float], accel, acc_ne: tuple[float, float]
) -> tuple[float, list[float], float, list[float]]:
    """The accelerometer as the up reference, north and east: ``(y_n, H_n, y_e, H_e)``
    for the specific force ``accel`` (body, m/s^2, as measured), the accelerometer's bias
    ``ba`` (body, m/s^2) and the kinematic acceleration ``acc_ne`` (north and east, m/s^2;
    0 when unknown). Horizontally the true ``r = [NB] (f - ba) - a`` is 0 (gravity is
    vertical); to first order it is ``r_est - [f_N x] dtheta - [NB] dba``, so
    ``y = -r_est``."""
    fx, fy, fz = accel[0] - ba[0], accel[1] - ba[1], accel[2] - ba[2]
    fn = R[0] * fx + R[1] * fy + R[2] * fz
    fe = R[3] * fx + R[4] * fy + R[5] * fz
    fd = R[6] * fx + R[7] * fy + R[8] * fz
    hn = [0.0] * N
    he = [0.0] * N
    # -[f_N x]: rows north and east
    hn[1], hn[2] = fd, -fe
    he[0], he[2] = -fd, fn
    for i in range(3):
        hn[BA + i] = -R[i]
        he[BA + i] = -R[3 + i]
    return (acc_ne[0] - fn, hn, acc_ne[1] - fe, he)


def angle_sigma(P_theta: list[float], R: tuple[float, ...]) -> tuple[float, float, float]:
    """1-sigma roll, pitch and yaw (rad) of a navigation-frame attitude covariance
    ``P_theta`` (the 3x3 block, row-major) at the attitude ``R`` (``[NB]``, row-major),
    by the Euler angles' sensitivities to ``dtheta`` (first order)."""
    # d(euler) = J dtheta, J rows: roll and pitch through the body axes, yaw as heading_row
    r00, r10, r20, r21, r22 = R[0], R[3], R[6], R[7], R[8]
    h2 = max(r00 * r00 + r10 * r10, 1e-12)
    c = max(r21 * r21 + r22 * r22, 1e-12)
    # pitch = -asin(R20): dR20 = (dtheta x col0)_z = dth_x R10 - dth_y R00, over cos(pitch);
    # (R00, R10) / cos(pitch) is the heading's direction: at +-90 deg, from the body y axis
    cp = math.sqrt(h2)
    if cp > 1e-6:
        ch, sh = r00 / cp, r10 / cp
    else:
        n = max(math.hypot(R[4], R[1]), 1e-12)
        ch, sh = R[4] / n, -R[1] / n
    j_pitch = (-sh, ch, 0.0)
    # roll = atan2(R21, R22): dR2k = dth_x R1k - dth_y R0k for k = 1, 2
    r01, r02, r11, r12 = R[1], R[2], R[4], R[5]
    j_roll = (
        (r22 * r11 - r21 * r12) / c,
        (r22 * -r01 - r21 * -r02) / c,
        0.0,
    )
    j_yaw = (-r20 * r00 / h2, -r20 * r10 / h2, 1.0)
    out = []
    for j in (j_roll, j_pitch, j_yaw):
        v = 0.0
        for a in range(3):
            for b in range(3):
                v += j[a] * P_theta[3 * a + b] * j[b]
        out.append(math.sqrt(max(v, 0.0)))
    return (out[0], out[1], out[2])

"""The accelerometer's bias, learnt beside the filter from its velocity matching.

A small Kalman filter over the error of the complementary filter, not a second attitude
estimate. Its state is the filter's attitude error ``phi`` (a rotation vector in the
navigation frame: our ``[NB]`` is ``(I + [phi x])`` the true one), the accelerometer's bias
``b_a`` and the gyro's bias ``b_g`` (both body FRD). Each GPS fix's velocity matching
compares the accelerometer's integral ``F = sum [NB] f dt`` over the fix interval with
what the GPS velocity says it was, ``E = dv - g dt``:

    F - E = phi x E + (sum [NB] dt) b_a + noise

Between fixes ``phi`` moves by what the filter itself turned on top of the gyro (known,
summed per sample) and by the gyro's bias, ``(sum [NB] dt) b_g``.

Why the bias shows at all: with a perfect gyro an attitude error stays fixed in the
navigation frame while the vehicle turns (``[NB]^ [NB]^T`` is constant), but a body-fixed
bias turns with the vehicle. A multirotor's thrust stays along body z, so at one heading a
tilt error and a body x/y bias look alike; after a yaw turn they no longer do. A
fixed-wing's banked turns also change ``|f|``. A vehicle that never turns gives no x/y
bias; the covariance then stays near its prior and says so (``accel_bias_sigma``).

The filter subtracts the estimate from the accelerometer, shrunk towards zero by its
uncertainty (``b (1 - k^2 sigma^2 / b^2)``, nothing while ``|b| <= k sigma``), so a bias
that is not yet known is not applied, and never more than ``accel_bias_limit`` an axis. Frames: body FRD, navigation NED; m/s^2, rad,
rad/s, s. Plain floats throughout: the per-fix update's arithmetic is
:mod:`~mavkin.kinematics.accelbias_kf` (compiled by Cython where built).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from . import accelbias_kf
from .scalar import body_to_nav

if TYPE_CHECKING:
    from .complementary_settings import ComplementaryDiagnostics, ComplementarySettings
    from .velocitymatch import Match

# innovations beyond 10 sigma (normalised squared, 3 degrees of freedom) are a glitch, not a
# manoeuvre: at the simulator square's corners they reach 7 sigma and carry most of what
# there is to learn (a gate at 99.9 %, 16.3, learnt 0.049 for its 0.078 m/s^2 of y bias)
_GATE = 100.0
_GAP_S = 1.0  # s between fixes: beyond it the attitude error is lost track of
_REJECTED_RUN = 3  # outliers in a row: so is it (the filter turned in a way not booked)
_VEL_SIGMA0 = 0.1  # m/s, the velocity change's noise until the innovations have told it
_VEL_FLOOR = 0.003  # m/s: SITL's GPS is this clean; below it the model errors dominate
_VEL_RATE = 0.01  # per fix: how fast that noise is learnt from the innovations
_VEL_MAX = 0.5  # m/s: no GPS velocity is worse than this and still worth matching
_SPIN_MAX = 1.0  # rad/s: a fix with a faster body rate in its interval is not measured
_SPIN_SHARE = 0.003  # of the angle turned, unbooked error of ours (1-sigma, random)
_STUCK_SAMPLES = 10  # IMU samples alike in a row: a stuck IMU (cf. the diagnosis's rule)
# learnt only while our attitude is near what the compass and the velocity match say
_HEADING_MAX = 0.2  # rad
_TILT_MAX = 0.1  # rad
# priors at the start, once the filter has settled: its tilt is good to about a degree,
# its heading to a few, its own gyro bias (the start of ours) to a fraction of a deg/s
_PHI0_TILT = 0.02  # rad
_PHI0_HEADING = 0.1  # rad
_GYRO_BIAS0 = 0.005  # rad/s
# after losing track of it (a stuck IMU can leave the filter degrees off)
_PHI_LOST_TILT = 0.1  # rad
_PHI_LOST_HEADING = 0.3  # rad
_GYRO_BIAS_LOST = 0.02  # rad/s: the filter's own may have learnt the fault meanwhile
_REACQUIRE = 25  # fixes (5 s at 5 Hz) with the biases held while it is found again
_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)


def _zero_rows_and_columns(P: list, idx) -> None:
    for i in idx:
        for j in range(9):
            P[9 * i + j] = 0.0
            P[9 * j + i] = 0.0


class AccelBias:
    """The filter calls :meth:`compensate` and :meth:`step` per IMU sample once
    :attr:`started`, :meth:`match` per velocity match (which starts it, and calls
    :meth:`fix` when the match can be learnt from). Reads its prior, random walks,
    shrinkage and limit from the filter's settings; ``updates``, ``rejected`` (outliers),
    ``skipped`` (fast turns) and ``lost`` count what became of the fixes."""

    # the Kalman filter's arithmetic: plain floats here, its C twin in the compiled filter
    _propagate = staticmethod(accelbias_kf.propagate)
    _measure = staticmethod(accelbias_kf.measure)

    def __init__(self, settings: ComplementarySettings) -> None:
        self.settings = settings
        self.reset()

    def reset(self) -> None:
        s = self.settings
        self.started = False
        self.x = [0.0] * 9  # phi (nav, rad), b_a (body, m/s^2), b_g (body, rad/s)
        self.P = [0.0] * 81  # its covariance, row-major
        for i, v in enumerate(
            [_PHI0_TILT**2] * 2 + [_PHI0_HEADING**2] + [s.accel_bias_prior**2] * 3
            + [_GYRO_BIAS0**2] * 3
        ):  # fmt: skip
            self.P[10 * i] = v
        self.applied = (0.0, 0.0, 0.0)  # m/s^2, body: what the filter subtracts
        self.updates = 0
        self.rejected = 0
        self.lost = 0  # times the attitude error was lost track of (after the start)
        self._last_fix: float | None = None  # s, of the last fix used or rejected
        self._rejected_run = 0
        self._hold = 0  # fixes still to come with the biases held
        self._spin = 0.0  # rad/s, the fastest body rate since the last fix
        self._raw_prev: tuple = ((), ())  # the last IMU sample unlike the one before
        self._repeats = 0  # samples since, all alike
        self.skipped = 0  # fixes carried through a fast turn, not measured
        self._gyro_bias0: tuple = (0.0, 0.0, 0.0)  # rad/s: the filter's, when last started
        self._vel_var = _VEL_SIGMA0**2
        self._dphi = [0.0, 0.0, 0.0]  # nav, rad: the filter's own turning since the last fix
        self._gyro_var = 0.0  # rad^2: the gyro noise's share of phi since then

    def start(self, gyro_bias) -> None:
        """From now on (the filter has settled); ``gyro_bias`` its own estimate (rad/s)."""
        self.started = True
        self.x[6:9] = (float(gyro_bias[0]), float(gyro_bias[1]), float(gyro_bias[2]))
        self._gyro_bias0 = tuple(self.x[6:9])

    def lose_track(self, gyro_bias=None) -> None:
        """The filter's attitude error is no longer followed (a gap in the fixes or the
        IMU, outliers in a row, a new alignment): it starts again from a wide prior, the
        gyro's bias from ``gyro_bias`` (the filter's own, rad/s), and the accelerometer's
        bias keeps what it learnt, held until the attitude error has been found again."""
        self._forget_attitude(_PHI_LOST_TILT, _PHI_LOST_HEADING)
        # the gyro's bias too: what a stuck IMU's error taught it is not a bias
        _zero_rows_and_columns(self.P, (6, 7, 8))
        for i in (6, 7, 8):
            self.P[10 * i] = _GYRO_BIAS_LOST**2
        if gyro_bias is not None:
            self._gyro_bias0 = (float(gyro_bias[0]), float(gyro_bias[1]), float(gyro_bias[2]))
        self.x[6:9] = self._gyro_bias0
        self.lost += 1

    def _forget_attitude(self, tilt: float, heading: float) -> None:
        P = self.P
        _zero_rows_and_columns(P, (0, 1, 2))
        P[0] = P[10] = tilt**2
        P[20] = heading**2
        self.x[0:3] = (0.0, 0.0, 0.0)
        self._dphi = [0.0, 0.0, 0.0]
        self._gyro_var = 0.0
        self._hold = _REACQUIRE

    def compensate(self, gyro, accel) -> tuple[float, float, float]:
        """Per IMU sample: ``accel`` (body, m/s^2) less the bias applied; notes a stuck IMU
        (one sample repeated), which nothing is learnt from."""
        if gyro == self._raw_prev[0] and accel == self._raw_prev[1]:
            self._repeats += 1
        else:
            self._repeats = 0
            self._raw_prev = (gyro, accel)
        a0, a1, a2 = self.applied
        return (accel[0] - a0, accel[1] - a1, accel[2] - a2)

    def match(
        self, t: float, m: Match, d: ComplementaryDiagnostics, gyro_bias, delay_chosen: bool,
        dt: float,
    ) -> None:  # fmt: skip
        """A velocity match ``m`` of the filter (diagnostics ``d``, its gyro bias, whether
        its GPS delay is chosen, its IMU interval ``dt``): starts the estimate once the
        filter has settled, learns from the match when it can, reports in ``d``."""
        if not self.started:
            if self.settings.accel_bias and not d.initialising and delay_chosen:
                self.start(gyro_bias)
            return
        if (
            self._repeats >= _STUCK_SAMPLES
            or abs(d.heading_error) > _HEADING_MAX
            or d.error_angle > _TILT_MAX
        ):
            # a stuck IMU, or an attitude far off (after one): its errors are no bias, and
            # outside the small angles this is made for; a second of it and our error is
            # lost track of (the gap), to be found again
            return
        if m.q_mid is None or abs(m.samples * dt - m.span) >= 0.5 * dt:
            return  # only a window the IMU covers whole: one sample short is g dt of velocity
        self.fix(t, m.measured, m.expected, m.span, m.q_mid, d.accel_noise, dt)
        d.accel_bias, d.accel_bias_sigma, d.accel_bias_applied = self.bias, self.sigma, self.applied
        d.accel_bias_fixes = {
            "used": self.updates, "outliers": self.rejected, "fast_turns": self.skipped,
            "lost_track": self.lost,
        }  # fmt: skip

    def step(
        self, q, cx: float, cy: float, cz: float, dt: float, gyro_noise: float, spin: float
    ) -> None:
        """One IMU interval: the filter turned its attitude ``q`` (before the step) by the
        rate ``(cx, cy, cz)`` (body, rad/s) on top of the gyro's own reading, which turned
        at ``spin`` (rad/s)."""
        nx, ny, nz = body_to_nav(q, (cx, cy, cz))
        d = self._dphi
        d[0] += nx * dt
        d[1] += ny * dt
        d[2] += nz * dt
        # a fast turn moves our error in ways not booked (the integration's own error, a
        # gyro's scale): a share of the angle turned
        turned = _SPIN_SHARE * spin * dt
        self._gyro_var += gyro_noise * gyro_noise * dt * dt + turned * turned
        if spin > self._spin:
            self._spin = spin

    def fix(
        self, t: float, measured, expected, span: float, q_mid, accel_noise: float, dt: float
    ) -> bool:
        """One velocity match: ``measured`` the accelerometer's integral (nav, m/s, of the
        accelerometer as the filter saw it, the applied bias already off), ``expected``
        what the GPS says it was (``dv - g dt``), over ``span`` s around the attitude
        ``q_mid``. False: the innovation was an outlier and was not used."""
        s = self.settings
        # phi is carried from fix to fix with the gyro's bias over one fix interval: after a
        # gap that would be wrong by the bias times the gap
        if self._last_fix is None:
            self._forget_attitude(_PHI0_TILT, _PHI0_HEADING)
        elif t - self._last_fix > _GAP_S:
            self.lose_track()
        self._last_fix = t
        x, P = self.x, self.P
        # sum [NB] dt over the interval, row-major: [NB]'s columns are the body axes in NED
        cx, cy, cz = body_to_nav(q_mid, _X), body_to_nav(q_mid, _Y), body_to_nav(q_mid, _Z)
        M = (
            cx[0] * span, cy[0] * span, cz[0] * span,
            cx[1] * span, cy[1] * span, cz[1] * span,
            cx[2] * span, cy[2] * span, cz[2] * span,
        )  # fmt: skip
        # propagate: phi moved by the filter's turning and the gyro's bias
        q_phi = self._gyro_var + (s.gyro_bias_walk * span) ** 2
        walk_a, walk_g = s.accel_bias_walk**2 * span, s.gyro_bias_walk**2 * span
        self._propagate(x, P, M, self._dphi, q_phi, walk_a, walk_g)
        self._dphi = [0.0, 0.0, 0.0]
        self._gyro_var = 0.0
        spin, self._spin = self._spin, 0.0
        if spin > _SPIN_MAX:
            # in a fast turn the window's attitude and its error move too much for the
            # small-angle model: carried through, not measured
            self.skipped += 1
            return False
        # measure: what was subtracted goes back in, so that the state is the whole bias;
        # while finding our attitude error again (``_hold``) the biases are held, their
        # uncertainty counted (a Schmidt-Kalman "consider" update), until it is known: else
        # a filter far off after a stuck IMU would be taken for a bias
        acc_var = accel_noise * accel_noise * dt * span  # the accelerometer's white noise
        nis, excess = self._measure(
            x, P, M, measured, expected, self.applied, self._vel_var + acc_var, _GATE,
            self._hold > 0,
        )  # fmt: skip
        if excess is None:
            self.rejected += 1
            self._rejected_run += 1
            if self._rejected_run >= _REJECTED_RUN:
                self.lose_track()
                self._rejected_run = 0
            return False
        self._rejected_run = 0
        if self._hold:
            self._hold -= 1
        # the velocity noise, learnt from what the innovations hold beyond the state's share;
        # one innovation counts for at most twice the noise believed (a stuck IMU or a
        # glitch must not teach it that anything goes: it would gate nothing out)
        seen = excess / 3.0 - acc_var
        seen = min(max(seen, _VEL_FLOOR**2), 4.0 * self._vel_var, _VEL_MAX**2)
        self._vel_var += _VEL_RATE * (seen - self._vel_var)
        self.updates += 1
        if s.accel_bias_feedback:
            k2 = s.accel_bias_shrink**2
            out = []
            lim = s.accel_bias_limit
            for i in (3, 4, 5):
                b = x[i]
                b = b * max(0.0, 1.0 - k2 * P[10 * i] / b / b) if b else 0.0
                out.append(min(lim, max(-lim, b)))
            self.applied = (out[0], out[1], out[2])
        return True

    @property
    def bias(self) -> tuple[float, float, float]:
        """m/s^2, body FRD: the accelerometer's bias as estimated."""
        return (self.x[3], self.x[4], self.x[5])

    @property
    def sigma(self) -> tuple[float, float, float]:
        """m/s^2, body FRD: its 1-sigma uncertainty (the prior while unobservable)."""
        P = self.P
        return (math.sqrt(P[30]), math.sqrt(P[40]), math.sqrt(P[50]))

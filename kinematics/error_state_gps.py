"""The error-state filter's GPS aiding: velocity and position fixes fused at the GPS's
delay, the coarse alignment of a filter that started in flight, and the restart when
every fix is refused.

A part of :class:`~.error_state.ErrorStateFilter` (its base class), kept apart because
it is the filter's one reader of the GPS: what the fixes do to the state is here, what
the IMU, compass and accelerometer do is in :mod:`.error_state`. Each fix describes the
vehicle ``gps_delay`` before its time, so it is compared with the state of then (the
kernel's history, :meth:`.eskf.ErrorStateKernel.state_at`). Frames: NED about home; m,
m/s, s.
"""

from __future__ import annotations

import math

from .compass import turn_to_declination
from .deadreckoning import STANDARD_GRAVITY as G
from .error_state_models import UNIT_ROWS, heading_row
from .eskf import BA, POS, THETA, VEL
from .scalar import wrap_pi


class GpsAiding:
    """The GPS's methods of :class:`~.error_state.ErrorStateFilter`, which holds the
    state they use (the kernel ``k``, ``settings``, ``diag``, the fix bookkeeping)."""

    def gps_velocity(self, t: float, vel_ned) -> None:
        """A new GPS velocity fix (NED m/s, the down component may be None), describing
        the vehicle ``gps_delay`` before ``t``."""
        d = self.diag
        s = self.settings
        if not d.aligned or self._stale(t):
            return
        k = self.k
        if s.gps_delay is None:
            self._delay_choice.fix(t, vel_ned, self._imu_velocity_at)
            self._delay = d.gps_delay = self._delay_choice.delay
        delay = self._delay
        now = k.state_at(t - delay)
        if now is None:
            return
        v_est = now[0]
        gated_t = self._gps_gated_t
        if gated_t is not None and t - gated_t >= s.gps_reset_s:
            self._restart_from_gps()
        if not self._have_vel:
            # the first fix: the velocity is the GPS's (its noise the uncertainty)
            vd = vel_ned[2] - v_est[2] if vel_ned[2] is not None else 0.0
            k.shift((vel_ned[0] - v_est[0], vel_ned[1] - v_est[1], vd), (0.0, 0.0, 0.0))
            n2 = s.gps_velocity_noise**2
            k.set_block(VEL, (n2, n2, s.gps_velocity_noise_down**2))
            self._have_vel = True
            self._gps_t = t
            if self._coarse:
                self._coarse_from = (t, vel_ned)
            return
        if self._coarse_from is not None:
            if t - self._coarse_from[0] >= s.coarse_span:
                self._coarse_align(t, vel_ned)
            return
        ea = self._delay_sigma() * self._acceleration_at(t - delay)
        n2 = s.gps_velocity_noise**2 + ea * ea
        ok = self._fuse("gps_vn", UNIT_ROWS[VEL], vel_ned[0] - v_est[0], n2)
        ok = self._fuse("gps_ve", UNIT_ROWS[VEL + 1], vel_ned[1] - v_est[1], n2) or ok
        if vel_ned[2] is not None:
            self._fuse(
                "gps_vd", UNIT_ROWS[VEL + 2], vel_ned[2] - v_est[2], s.gps_velocity_noise_down**2
            )
        if ok:
            self._gps_t = t
            self._gps_gated_t = None
            d.tilt_source = "gps velocity"
        elif gated_t is None:
            self._gps_gated_t = t
        if (
            not self._have_mag
            and s.use_gps_course
            and math.hypot(vel_ned[0], vel_ned[1]) >= s.gps_heading_min_speed
        ):
            course = math.atan2(vel_ned[1], vel_ned[0])
            he = wrap_pi(course - self.euler()[2])
            d.heading_source = "gps"
            d.heading_error = he
            self._fuse("gps_course", heading_row(k.rotation()), he, s.gps_course_noise**2)
        self._report()

    def _coarse_align(self, t: float, vel_ned) -> None:
        # our integral of [NB] f dt over the span, F = dv_ours - g dt, against the GPS's,
        # E = dv_gps - g dt: the rotation taking F onto E is our attitude's error
        s = self.settings
        k = self.k
        t1, v1 = self._coarse_from
        self._coarse_from = None
        self._coarse = False
        a, b = k.state_at(t1 - self._delay), k.state_at(t - self._delay)
        if a is None or b is None:
            return
        span = t - t1
        gd = G * span
        F = (b[0][0] - a[0][0], b[0][1] - a[0][1], b[0][2] - a[0][2] - gd)
        vd = (vel_ned[2] - v1[2]) if vel_ned[2] is not None and v1[2] is not None else F[2] + gd
        E = (vel_ned[0] - v1[0], vel_ned[1] - v1[1], vd - gd)
        c = (F[1] * E[2] - F[2] * E[1], F[2] * E[0] - F[0] * E[2], F[0] * E[1] - F[1] * E[0])
        sn = math.sqrt(c[0] ** 2 + c[1] ** 2 + c[2] ** 2)
        angle = math.atan2(sn, F[0] * E[0] + F[1] * E[1] + F[2] * E[2])
        if sn > 0.0:
            k.rotate(c[0] / sn * angle, c[1] / sn * angle, c[2] / sn * angle)
        # the velocity now the GPS's, the tilt as uncertain as two GPS velocities make it
        now = k.state_at(t - self._delay)
        v_est = now[0]
        vdd = vel_ned[2] - v_est[2] if vel_ned[2] is not None else 0.0
        k.shift((vel_ned[0] - v_est[0], vel_ned[1] - v_est[1], vdd), (0.0, 0.0, 0.0))
        n2 = s.gps_velocity_noise**2
        k.set_block(VEL, (n2, n2, s.gps_velocity_noise_down**2))
        tilt = max(s.init_tilt_sigma, math.sqrt(2.0) * s.gps_velocity_noise / gd) ** 2
        yaw_var = k.variances()[2]
        if self._mag is not None:
            # the heading came from a compass tilt-compensated with the wrong tilt: taken
            # again about the body z axis, whose direction in NED the GPS has just given
            R = k.rotation()
            z = (R[2], R[5], R[8])
            m = self._mag
            m0 = (R[0] * m[0] + R[1] * m[1] + R[2] * m[2], R[3] * m[0] + R[4] * m[1] + R[5] * m[2],
                  R[6] * m[0] + R[7] * m[1] + R[8] * m[2])  # fmt: skip
            beta = turn_to_declination(z, m0, s.declination)
            if beta is not None:
                k.rotate(beta * z[0], beta * z[1], beta * z[2])
                yaw_var = s.init_heading_sigma**2
                self._compass.relearn()
        k.set_block(THETA, (tilt, tilt, yaw_var))
        self.diag.coarse_alignments += 1
        self._gps_t = t

    def _restart_from_gps(self) -> None:
        s = self.settings
        k = self.k
        d = self.diag
        d.gps_resets += 1
        self._have_vel = self._have_pos = False  # the next fixes set them
        self._gps_gated_t = None
        var = k.variances()
        tilt = s.init_tilt_sigma**2
        k.set_block(THETA, (max(var[0], tilt), max(var[1], tilt), var[2]))
        k.set_block(BA, (s.init_accel_bias_sigma**2,) * 3)

    def gps_position(self, t: float, ned) -> None:
        """A new GPS position (NED about home, m), describing ``gps_delay`` before ``t``."""
        s = self.settings
        if not self.diag.aligned or self._stale(t):
            return
        k = self.k
        now = k.state_at(t - self._delay)
        if now is None:
            return
        p_est = now[1]
        if not self._have_pos:
            k.shift((0.0, 0.0, 0.0), (ned[0] - p_est[0], ned[1] - p_est[1], ned[2] - p_est[2]))
            n2 = s.gps_position_noise**2
            k.set_block(POS, (n2, n2, s.gps_position_noise_down**2))
            self._have_pos = True
            return
        n2 = s.gps_position_noise**2
        self._fuse("gps_pn", UNIT_ROWS[POS], ned[0] - p_est[0], n2)
        self._fuse("gps_pe", UNIT_ROWS[POS + 1], ned[1] - p_est[1], n2)
        self._fuse("gps_pd", UNIT_ROWS[POS + 2], ned[2] - p_est[2], s.gps_position_noise_down**2)

    def _delay_sigma(self) -> float:
        """How far (s, 1 sigma) the GPS delay in use may be from the true one."""
        s = self.settings
        if s.gps_delay is not None:
            return 0.0
        return s.gps_delay_sigma if self._delay_choice.chosen else s.gps_delay_sigma_prior

    def _acceleration_at(self, t: float) -> float:
        """Our horizontal acceleration (m/s^2) over the 0.1 s before ``t``, from the
        velocity's history; 0 where it does not reach back."""
        a, b = self.k.state_at(t), self.k.state_at(t - 0.1)
        if a is None or b is None:
            return 0.0
        return math.hypot(a[0][0] - b[0][0], a[0][1] - b[0][1]) / 0.1

    def _imu_velocity_at(self, t: float):
        """Our horizontal velocity at ``t`` less the fusions' corrections made before it:
        its changes are the IMU's alone (m/s, NED)."""
        at = self.k.state_at(t)
        if at is None:
            return None
        n, e = self._corrections.before(t)
        return (at[0][0] - n, at[0][1] - e)

    def _stale(self, t: float) -> bool:
        # no IMU sample integrated for max_dt (a gap, a stuck IMU): the state is not now's
        return self.t is None or t - self.t > self.settings.max_dt

"""Mahony-style complementary attitude filter on the quaternion, with gyro bias.

Mahony, Hamel and Pflimlin, "Nonlinear Complementary Filters on the Special
Orthogonal Group", IEEE TAC 53(5), 2008, eqs. (32)-(33) (the "explicit
complementary filter"):

    w_c   = w_gyro - b + kp e,      db/dt = -ki e,      dq/dt = 1/2 q (x) (0, w_c)
    e     = v_meas x v_est           (one term per reference direction)

with ``v`` unit vectors in body frame: the "up" direction (measured by the
accelerometer, estimated as ``-[BN] e_down``) and, for heading, a rotation
about the navigation down axis by the wrapped difference between a measured
yaw (tilt-compensated magnetometer plus declination, or GPS course) and the
estimate. Conventions: body FRD, navigation NED, ``[NB] = R(q)``, rad, s.

The accelerometer is trusted only while ``|f|`` is within ``accel_rejection``
of g and the body rate is below ``turn_rate_rejection``; with a GPS velocity,
the centripetal term ``w x v_B`` is removed from the specific force first
(as ArduPilot's DCM does), so coordinated turns keep their tilt reference.

The per-sample :meth:`update` is plain floats: no numpy on the hot path. It runs as
Python only: mavkin's estimate is the error-state filter (:mod:`.error_state`), and this
filter is the alternative that ``--estimator complementary`` selects.
"""

from __future__ import annotations

import math

from .accelbias import AccelBias
from .alignment import SensorAlignment, tilt_of
from .compass import CompassHeading
from .complementary_settings import ComplementaryDiagnostics, ComplementarySettings
from .deadreckoning import STANDARD_GRAVITY as G
from .propagators import QuaternionPropagator
from .reference import AccelReference
from .scalar import (
    attitude_to_quat,
    body_to_nav,
    nav_to_body,
    quat_to_attitude,
    wrap_pi,
)
from .velocitymatch import VelocityMatch


class ComplementaryFilter:
    """``update(t, gyro, accel, mag=None, vel_ned=None)`` per IMU sample.

    ``gyro`` rad/s and ``accel`` m/s^2 (specific force) in body FRD, ``mag`` in
    any unit (body), ``vel_ned`` m/s from GPS when fresh, ``acc_ned`` the
    kinematic acceleration in NED (m/s^2) when known (e.g. from successive GPS
    velocities): then the whole of it, not just the centripetal part, is
    removed from the specific force before it is used as the up reference. Before the first
    update the filter aligns itself from the accelerometer (and magnetometer),
    unless :meth:`align` was called.
    """

    def __init__(self, settings: ComplementarySettings | None = None) -> None:
        self.settings = settings or ComplementarySettings()
        self.reset()

    def reset(self) -> None:
        self.q = [1.0, 0.0, 0.0, 0.0]
        self.bias = [0.0, 0.0, 0.0]
        self.t: float | None = None
        self.t0: float | None = None
        self._gyro_prev: tuple[float, float, float] | None = None
        self._align = SensorAlignment(self.settings.align_samples)
        self._have_mag = False
        self._gps_he_t = -1e9
        self._gps_he_mean = 0.0
        self._vm = VelocityMatch(self.settings)
        self._e_gps: tuple[float, float, float] | None = None  # nav-frame tilt error
        self._e_gps_t = -1e9
        self._e_gps_w = 1.0
        st = self.settings
        self._ref = AccelReference(
            st.quality_tau, st.accel_lp_tau, st.accel_norm_tau, st.accel_norm_sigma
        )
        self._compass = CompassHeading(st)
        self._ab = AccelBias(st)
        self._dt = 0.0  # s, the last IMU interval
        self.diag = ComplementaryDiagnostics()

    # ------------------------------------------------------------ alignment

    def align(self, q: tuple[float, float, float, float], t: float | None = None) -> None:
        """Start from a known attitude (e.g. the autopilot's first ATTITUDE)."""
        n = math.sqrt(sum(x * x for x in q))
        self.q = [x / n for x in q]
        self.diag.aligned = True
        self.t = t
        self.t0 = t
        if self._ab.started:
            self._ab.lose_track(self.bias)

    def _gather_alignment(self, t: float, gyro, accel, mag=None) -> None:
        # before the first attitude: the sample (``mag`` as checked) into the alignment,
        # which aligns once it has enough
        if not self._align.add(accel, mag):
            self.t = t
            return
        self._align_from_sensors(*self._align.means(self._have_mag))
        self.t = t
        self.t0 = t
        self._gyro_prev = (gyro[0], gyro[1], gyro[2])

    def _long_gap(self) -> None:
        if self._ab.started:  # turns in the gap were never booked
            self._ab.lose_track(self.bias)

    def _align_from_sensors(self, accel, mag) -> None:
        roll, pitch = tilt_of(accel)
        yaw = 0.0 if mag is None else self._compass.yaw(mag, roll, pitch)
        self.q = attitude_to_quat(roll, pitch, yaw)
        self.diag.aligned = True

    # ----------------------------------------------------- GPS velocity matching

    def gps_velocity(self, t: float, vel_ned) -> None:
        """A new GPS velocity fix (NED m/s; the down component may be None): its velocity
        matching (:mod:`.velocitymatch`) gives the tilt error until the next one, and,
        without a compass, the heading error too."""
        m = self._vm.fix(t, vel_ned, split_heading=not self._have_mag)
        d = self.diag
        d.gps_delay = self._vm.delay
        if m is None:
            return
        he = m.heading_error
        if he is not None:
            d.gps_heading_error = he
            d.gps_heading_updates += 1
            self._gps_he_t = t
            # one fix's heading error is noisy (+-20 deg at 1 m/s^2): the gate reads a mean
            self._gps_he_mean += 0.1 * (he - self._gps_he_mean)
        self._e_gps = m.error
        self._e_gps_t = t
        self._e_gps_w = m.weight
        self._ab.match(t, m, d, self.bias, self._vm.delay_chosen, self._dt)

    def sigma(self) -> None:
        """This filter keeps no covariance: no sigma."""
        return None

    def report(self) -> dict:
        """The diagnostics of this filter that its diagnostics' common fields do not hold:
        none."""
        return {}

    def accelerometer_changed(self) -> None:
        """The accelerometer fed is another sensor's: this filter's references judge it as
        they go."""

    def gps_position(self, t: float, ned) -> None:
        """A GPS position (NED about home, m): this filter does not use it."""

    def airspeed(self, t: float, airspeed: float) -> None:
        """A fixed wing's airspeed (m/s): this filter does not use it."""

    # ---------------------------------------------------------------- update

    def update(
        self, t: float, gyro, accel, mag=None, vel_ned=None, acc_ned=None
    ) -> ComplementaryDiagnostics:
        s = self.settings
        d = self.diag
        d.samples += 1
        if mag is not None:
            self._have_mag = True
            mag = self._compass.check(mag, self.q, d)
        if not d.aligned:
            self._gather_alignment(t, gyro, accel, mag)
            return d
        if self.t0 is None:
            self.t0 = t
        dt = 0.0 if self.t is None else t - self.t
        self.t = t
        gx, gy, gz = gyro
        if dt <= 0.0 or dt > s.max_dt:
            if dt > s.max_dt:
                d.long_gaps += 1
                self._long_gap()
            self._gyro_prev = (gx, gy, gz)
            return d
        w, x, y, z = self.q
        bx, by, bz = self.bias
        self._dt = dt
        ab = self._ab
        if ab.started:
            accel = ab.compensate(gyro, accel)
        initialising = t - self.t0 < s.init_seconds
        d.initialising = initialising
        kp = s.init_kp if initialising else s.kp

        # --- estimated up direction in body: -[BN] e_down = -(C02, C12, C22)
        ux = -2.0 * (x * z - w * y)
        uy = -2.0 * (y * z + w * x)
        uz = -(w * w - x * x - y * y + z * z)

        ex = ey = ez = 0.0
        ax, ay, az = accel
        d.centripetal_corrected = False
        # while GPS velocity matching gives the tilt, the accelerometer is not needed
        e_gps = self._e_gps if t - self._e_gps_t <= s.gps_valid_s else None
        if e_gps is None and acc_ned is not None and s.use_centripetal:
            # the whole kinematic acceleration (e.g. from GPS velocity): f_B - [BN] a_N = -g_B
            cx, cy, cz = nav_to_body(self.q, acc_ned)
            ax -= cx
            ay -= cy
            az -= cz
            d.centripetal_corrected = True
        elif e_gps is None and vel_ned is not None and s.use_centripetal:
            # v_B = [BN] v_N; the centripetal specific force w x v_B is not gravity
            vbx, vby, vbz = nav_to_body(self.q, vel_ned)
            wx_, wy_, wz_ = gx - bx, gy - by, gz - bz
            ax -= wy_ * vbz - wz_ * vby
            ay -= wz_ * vbx - wx_ * vbz
            az -= wx_ * vby - wy_ * vbx
            d.centripetal_corrected = True
        # keep [NB] f dt for velocity matching (raw accelerometer, not compensated),
        # from the first GPS velocity on
        vm = self._vm
        if vm.started:
            fn_, fe_, fd_ = body_to_nav(self.q, accel)
            vm.hist.append((t, fn_ * dt, fe_ * dt, fd_ * dt, self.q))
        # --- the accelerometer as a reference: its noise, a low-passed up, its weight
        ref = self._ref
        ax, ay, az, fn, w_acc, w_hold = ref.update(
            dt, accel, (gx, gy, gz), self._gyro_prev, (ax, ay, az)
        )
        d.accel_noise, d.gyro_noise, d.accel_norm = ref.noise, ref.gyro_noise, ref.norm
        rate = spin = math.sqrt(gx * gx + gy * gy + gz * gz)
        if e_gps is not None:
            # nav-frame error to body: [BN] e_N
            # the GPS reference lags: a start-up gain would make the loop ring
            kp = (s.init_kp_gps if initialising else s.kp_gps) * self._e_gps_w
            d.accel_weight = ref_weight = self._e_gps_w
            ex, ey, ez = nav_to_body(self.q, e_gps)
            d.accel_ignored = False
            d.tilt_source = "gps velocity"
            d.error_angle = math.asin(min(1.0, math.hypot(e_gps[0], e_gps[1])))
        elif fn > 0.0 and abs(fn - G) <= s.accel_rejection * G and rate <= s.turn_rate_rejection:
            mx_, my_, mz_ = ax / fn, ay / fn, az / fn  # measured up
            ex = my_ * uz - mz_ * uy
            ey = mz_ * ux - mx_ * uz
            ez = mx_ * uy - my_ * ux
            d.accel_ignored = False
            d.tilt_source = "accelerometer"
            kp *= w_acc
            d.accel_weight = w_acc
            ref_weight = w_hold
            d.error_angle = math.atan2(
                math.sqrt(ex * ex + ey * ey + ez * ez), mx_ * ux + my_ * uy + mz_ * uz
            )
        else:
            d.accel_ignored = True
            d.tilt_source = "none"
            d.accel_ignored_count += 1
            d.accel_weight = ref_weight = 0.0

        # --- heading: rotation about the navigation down axis (in body: -u)
        he = None
        if mag is not None:
            rate = -(ux * (gx - bx) + uy * (gy - by) + uz * (gz - bz))  # about down
            fresh = t - self._gps_he_t <= s.mag_gate_gps_s
            gps_word = self._gps_he_mean if fresh else None
            he = self._compass.error(mag, self.q, rate, dt, initialising, gps_word, d)
        elif (
            vel_ned is not None
            and s.use_gps_course
            and math.hypot(vel_ned[0], vel_ned[1]) >= s.gps_heading_min_speed
        ):
            course = math.atan2(vel_ned[1], vel_ned[0])
            he = wrap_pi(course - math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
            d.heading_source = "gps"
        if he is not None:
            d.heading_error = he
            # down in body is -u: a positive heading error turns about +down
            k_h = (s.init_kp if initialising else s.kp_heading) * he
            ex_h, ey_h, ez_h = -ux * he, -uy * he, -uz * he
        else:
            k_h = 0.0
            ex_h = ey_h = ez_h = 0.0

        # --- bias (integral) and corrected rate
        if not initialising:
            # a poor tilt reference would teach the bias its errors: hold it meanwhile
            held = ref_weight < s.bias_hold_weight
            d.bias_held = held
            ki, kih = (0.0 if held else s.ki), s.ki_heading
            bx -= (ki * ex + kih * ex_h) * dt
            by -= (ki * ey + kih * ey_h) * dt
            bz -= (ki * ez + kih * ez_h) * dt
            lim = s.bias_limit
            if abs(bx) > lim or abs(by) > lim or abs(bz) > lim:
                bx, by, bz = (min(lim, max(-lim, b)) for b in (bx, by, bz))
            self.bias = [bx, by, bz]
        gpx, gpy, gpz = self._gyro_prev or (gx, gy, gz)
        self._gyro_prev = (gx, gy, gz)
        # trapezoid of the two samples, as in kinematics.propagate
        cx = 0.5 * (gx + gpx) - bx + kp * ex - k_h * ux
        cy = 0.5 * (gy + gpy) - by + kp * ey - k_h * uy
        cz = 0.5 * (gz + gpz) - bz + kp * ez - k_h * uz

        if ab.started:  # what we turn on top of the gyro moves our error: the estimate books it
            ab.step(
                (w, x, y, z), cx - 0.5 * (gx + gpx), cy - 0.5 * (gy + gpy),
                cz - 0.5 * (gz + gpz), dt, d.gyro_noise, spin,
            )  # fmt: skip
        # exact quaternion step for the constant corrected rate, q (x) exp(w dt / 2)
        step = QuaternionPropagator(self.q)
        step.step(cx, cy, cz, dt)
        q = step.q
        self.q = q if q[0] >= 0 else [-v for v in q]
        d.bias = (bx, by, bz)
        return d

    # ------------------------------------------------------------ outputs

    def euler(self) -> tuple[float, float, float]:
        """MAVLink ``(roll, pitch, yaw)`` (rad) of the estimate."""
        w, x, y, z = self.q
        return quat_to_attitude(w, x, y, z)

"""An error-state Kalman filter as our attitude estimate: attitude, velocity, position and
both sensor biases, aided by GPS velocity and position, the compass (or, for vehicles
that move nose-first, the GPS course) and, where no GPS velocity is fresh, the
accelerometer as the up reference, trusted by how unaccelerated the vehicle looks.

The arithmetic is :mod:`.eskf` (the kernel, compiled where built); this module is what
happens around it: alignment from the sensors (as the complementary filter aligns), the
compass's guard, lag and innovation gate (:mod:`.compass`), the GPS's delay (chosen from
the candidates by the innovations they give), and the named diagnostics, among them each
axis's 1-sigma and each measurement's innovation and test ratio. The same interface as
:class:`~.complementary.ComplementaryFilter`. Frames: body FRD, navigation NED; SI units,
rad. The equations are in ``docs/estimator.md``; the settings and the diagnostics are
:mod:`.error_state_settings` (both names importable from here too).
"""

from __future__ import annotations

import math

from .alignment import SensorAlignment, tilt_of
from .compass import CompassHeading
from .deadreckoning import STANDARD_GRAVITY as G
from .error_state_gps import GpsAiding
from .error_state_models import UNIT_ROWS, angle_sigma, gravity_rows, turn_acceleration
from .error_state_settings import ErrorStateDiagnostics, ErrorStateSettings
from .eskf import BA, BG, POS, THETA, VEL, error_state_kernel
from .gps_delay import Corrections, GpsDelay
from .scalar import attitude_to_quat, quat_to_attitude

STUCK_SAMPLES = 10  # IMU samples alike in a row: a stuck IMU (as the diagnosis's rule)


class ErrorStateFilter(GpsAiding):
    """``update(t, gyro, accel, mag=None, vel_ned=None, acc_ned=None)`` per IMU sample,
    ``gps_velocity(t, vel_ned)`` and ``gps_position(t, ned)`` per GPS fix (those two
    are :class:`~.error_state_gps.GpsAiding`'s); ``q``, ``bias``, ``diag``, ``settings``
    and ``euler()`` as the complementary filter's."""

    def __init__(self, settings: ErrorStateSettings | None = None) -> None:
        self.settings = settings or ErrorStateSettings()
        self.reset()

    def reset(self) -> None:
        s = self.settings
        self.k = error_state_kernel(
            s.gyro_bias_density, s.accel_bias_density, s.bias_limit, s.accel_bias_limit
        )
        self.t: float | None = None
        self.t0: float | None = None
        self._align = SensorAlignment(s.align_samples)
        self._have_mag = False
        self._mag = None  # the last magnetometer sample
        self._compass = CompassHeading(s)
        self._gyro_prev: tuple[float, float, float] | None = None
        self._repeats = 0  # samples like the one before, in a row
        self._accel_prev: tuple[float, float, float] | None = None
        self._a_var = self._g_var = 0.0
        self._gps_t = -1e9  # s, of the last GPS velocity fused
        self._gps_gated_t: float | None = None  # s, since when every one is gated
        self._have_vel = self._have_pos = False
        self._next_heading = self._next_gravity = -1e9
        self._last_heading: float | None = None  # s, of the last compass heading taken
        self._airspeed: tuple[float, float] | None = None  # (t, m/s) of the last airspeed
        prior = s.gps_delay if s.gps_delay is not None else s.gps_delay_prior
        self._delay_choice = GpsDelay(
            s.gps_delay_candidates, s.gps_delay_min_dv, s.gps_delay_fixes, prior,
            s.gps_delay_early_fixes,
        )  # fmt: skip
        # the fusions' velocity corrections, as long as the delay's scoring reaches back;
        # none to keep where the delay is given
        self._corrections = (
            Corrections(max(s.gps_delay_candidates) + 2.0) if s.gps_delay is None else None
        )
        self._delay = prior
        self.diag = ErrorStateDiagnostics()
        self.diag.gps_delay = self._delay

    # ------------------------------------------------------------ state

    @property
    def q(self) -> list[float]:
        """Our attitude ``[w, x, y, z]`` (``[NB] = R(q)``)."""
        return list(self.k.attitude())

    @q.setter
    def q(self, value) -> None:
        self.k.set_attitude(value[0], value[1], value[2], value[3])

    @property
    def bias(self) -> list[float]:
        """rad/s, body: the gyro's bias."""
        return list(self.k.gyro_bias())

    def euler(self) -> tuple[float, float, float]:
        """MAVLink ``(roll, pitch, yaw)`` (rad) of the estimate."""
        return quat_to_attitude(*self.k.attitude())

    # ------------------------------------------------------------ alignment

    def align(self, q, t: float | None = None) -> None:
        """Start from a known attitude (e.g. the autopilot's first ATTITUDE)."""
        self.q = q
        self._start(t, self.settings.init_heading_sigma)

    def _start(self, t: float | None, heading_sigma: float, tilt_sigma: float = 0.0) -> None:
        s = self.settings
        k = self.k
        tilt = max(tilt_sigma, s.init_tilt_sigma) ** 2
        k.set_block(THETA, (tilt, tilt, heading_sigma**2))
        k.set_block(VEL, (s.init_velocity_sigma**2,) * 3)
        k.set_block(POS, (s.init_position_sigma**2,) * 3)
        k.set_block(BG, (s.init_gyro_bias_sigma**2,) * 3)
        k.set_block(BA, (s.init_accel_bias_sigma**2,) * 3)
        k.forget_history()
        self._have_vel = self._have_pos = False
        self._coarse = tilt > s.coarse_tilt_sigma**2
        self._coarse_from: tuple | None = None  # (t, GPS velocity) of the first fix
        self.diag.aligned = True
        self.t = self.t0 = t

    def _align_from_sensors(self, t: float, gyro) -> None:
        acc, mag = self._align.means(self._have_mag)
        roll, pitch = tilt_of(acc)
        yaw = 0.0 if mag is None else self._compass.yaw(mag, roll, pitch)
        self.q = attitude_to_quat(roll, pitch, yaw)
        # a vehicle aligned in flight: its accelerometer reads thrust, not gravity, tilted
        # from it by about acos(g / |f|) when it does not climb: so uncertain, at least
        n = math.sqrt(acc[0] ** 2 + acc[1] ** 2 + acc[2] ** 2)
        off = math.acos(min(n, G) / max(n, G)) if n > 0.0 else math.pi / 2
        heading = self.settings.init_heading_sigma if mag is not None else math.pi
        self._start(t, heading, self.settings.init_tilt_sigma + 2.0 * off)
        self._gyro_prev = (gyro[0], gyro[1], gyro[2])

    # ------------------------------------------------------------ IMU

    def update(
        self, t: float, gyro, accel, mag=None, vel_ned=None, acc_ned=None
    ) -> ErrorStateDiagnostics:
        """One IMU sample at ``t`` (s): ``gyro`` (rad/s) and ``accel`` (m/s^2, specific
        force) in body FRD, ``mag`` (body, any unit) when read with it, ``acc_ned`` the
        kinematic acceleration (NED, m/s^2) when known. ``vel_ned`` is taken for the
        complementary filter's interface: here the GPS velocity comes by
        :meth:`gps_velocity`."""
        s = self.settings
        d = self.diag
        d.samples += 1
        k = self.k
        if mag is not None:
            self._have_mag = True
            self._mag = mag  # as read: the guard's dip test needs our attitude right
            mag = self._compass.check(mag, k.attitude(), d)
        if not d.aligned:
            if self._align.add(accel, mag):
                self._align_from_sensors(t, gyro)
            else:
                self.t = t
            return d
        if self.t0 is None:
            self.t0 = t
        gx, gy, gz = gyro
        ax, ay, az = accel
        # a stuck IMU repeats its last sample as time goes on: not a measurement of anything
        # (tests/test_diagnosis.py); its run is a gap, closed by the next sample unlike it
        if (gx, gy, gz) == self._gyro_prev and (ax, ay, az) == self._accel_prev:
            self._repeats += 1
            if self._repeats >= STUCK_SAMPLES:
                if not d.imu_stuck:
                    d.imu_stuck_runs += 1
                d.imu_stuck = True
                return d
        else:
            self._repeats = 0
            d.imu_stuck = False
        dt = 0.0 if self.t is None else t - self.t
        self.t = t
        if dt <= 0.0 or dt > s.max_dt:
            if dt > s.max_dt:
                d.long_gaps += 1
                self._gap(dt)
            self._gyro_prev = (gx, gy, gz)
            self._accel_prev = (ax, ay, az)
            return d
        initialising = t - self.t0 < s.init_seconds
        d.initialising = initialising
        # the sensors' own sample-to-sample noise (white: E[(x_k - x_k-1)^2] = 2 sigma^2)
        gp = self._gyro_prev or (gx, gy, gz)
        ap = self._accel_prev or (ax, ay, az)
        alpha = min(1.0, dt / s.quality_tau)
        dg = (gx - gp[0]) ** 2 + (gy - gp[1]) ** 2 + (gz - gp[2]) ** 2
        da = (ax - ap[0]) ** 2 + (ay - ap[1]) ** 2 + (az - ap[2]) ** 2
        self._g_var += alpha * (dg / 6.0 - self._g_var)
        self._a_var += alpha * (da / 6.0 - self._a_var)
        d.gyro_noise, d.accel_noise = math.sqrt(self._g_var), math.sqrt(self._a_var)
        self._gyro_prev = (gx, gy, gz)
        self._accel_prev = (ax, ay, az)
        # the interval's mean rate and specific force (trapezoid, as kinematics.propagate)
        mx, my, mz = 0.5 * (gx + gp[0]), 0.5 * (gy + gp[1]), 0.5 * (gz + gp[2])
        fx, fy, fz = 0.5 * (ax + ap[0]), 0.5 * (ay + ap[1]), 0.5 * (az + ap[2])
        q_theta = (s.gyro_density**2 + self._g_var * dt) * dt
        q_vel = (s.accel_density**2 + self._a_var * dt) * dt
        # the compass first: it is compared with our attitude of the sample before, as the
        # complementary filter's is (CompassHeading carries it on by the yaw rate)
        if mag is not None and t >= self._next_heading:
            span = t - self._last_heading if self._last_heading is not None else dt
            self._last_heading = t
            self._next_heading = t + s.heading_interval
            self._heading(mag, gx, gy, gz, dt, span, initialising)
        k.predict(t, dt, mx, my, mz, fx, fy, fz, q_theta, q_vel)
        # tilt: from the GPS velocity (fused at each fix) while it is fresh, else from the
        # accelerometer, trusted as far as the vehicle looks unaccelerated; not in the first
        # gps_valid_s after alignment, while a GPS fix may yet come (aligned in flight, the
        # accelerometer reads thrust, and the alignment's uncertainty is what says so)
        if t - max(self._gps_t, self.t0) <= s.gps_valid_s:
            d.tilt_source = "gps velocity"
            d.accel_ignored = False
        elif t >= self._next_gravity:
            self._next_gravity = t + s.gravity_interval
            self._gravity(t, ax, ay, az, gx, gy, gz, acc_ned)
        d.bias = k.gyro_bias()
        return d

    def _gap(self, dt: float) -> None:
        # nothing integrated for dt s: the vehicle turned and accelerated as it pleased
        s = self.settings
        k = self.k
        turn = min((s.gap_rate * dt) ** 2, math.pi**2)
        k.inflate(THETA, turn + (s.gyro_density**2 + self._g_var * dt) * dt)
        k.inflate(VEL, (s.gap_accel * dt) ** 2)
        k.forget_history()
        self._have_vel = self._have_pos = False  # the next fixes restart them
        self._coarse = k.variances()[0] > s.coarse_tilt_sigma**2
        self._coarse_from = None

    def _gravity(self, t: float, ax, ay, az, gx, gy, gz, acc_ned) -> None:
        s = self.settings
        d = self.diag
        k = self.k
        R = k.rotation()  # [NB], for the turn and the rows alike
        fnorm = math.sqrt(ax * ax + ay * ay + az * az)
        rate = math.sqrt(gx * gx + gy * gy + gz * gz)
        d.accel_norm = fnorm
        an = ae = 0.0
        source = "none"
        turn_scale = s.gravity_turn_scale
        air = self._airspeed
        if acc_ned is not None and s.use_centripetal:
            an, ae = acc_ned[0], acc_ned[1]
            source = "given"
        elif air is not None and s.use_airspeed and t - air[0] <= s.airspeed_valid_s:
            # a fixed wing: its airspeed along its nose, turning at w (wind or not: a steady
            # wind adds no acceleration, and our velocity drifts without GPS)
            bg = k.gyro_bias()
            w_body = (gx - bg[0], gy - bg[1], gz - bg[2])
            an, ae = turn_acceleration(R, w_body, air[1])
            source = "airspeed"
            # the turn accounted for: what is left of the specific force is to read g, and
            # the turn rate says less of the model's error (sideslip, incidence, airspeed)
            fn_ = R[0] * ax + R[1] * ay + R[2] * az - an
            fe_ = R[3] * ax + R[4] * ay + R[5] * az - ae
            fd_ = R[6] * ax + R[7] * ay + R[8] * az
            fnorm = math.sqrt(fn_ * fn_ + fe_ * fe_ + fd_ * fd_)
            turn_scale = s.airspeed_turn_scale
        elif self._have_vel and s.use_centripetal:
            # turning at w with our velocity v: w x v of the specific force is no gravity
            # (a coordinated turn's; a straight line's acceleration stays unknown)
            bg = k.gyro_bias()
            bx, by, bz = gx - bg[0], gy - bg[1], gz - bg[2]
            wn = R[0] * bx + R[1] * by + R[2] * bz
            we = R[3] * bx + R[4] * by + R[5] * bz
            wd = R[6] * bx + R[7] * by + R[8] * bz
            vn, ve, vd = k.velocity()
            an, ae = we * vd - wd * ve, wd * vn - wn * vd
            source = "velocity"
        d.centripetal_source = source
        d.centripetal_corrected = source != "none"
        sigma = s.gravity_noise + s.gravity_norm_scale * abs(fnorm - G) + turn_scale * rate
        d.accel_weight = (s.gravity_noise / sigma) ** 2
        if fnorm <= 0.0 or abs(fnorm - G) > s.accel_rejection * G:
            d.accel_ignored = True
            d.accel_ignored_count += 1
            d.tilt_source = "none"
            return
        d.accel_ignored = False
        d.tilt_source = "accelerometer"
        yn, hn, ye, he = gravity_rows(R, k.accel_bias(), (ax, ay, az), (an, ae))
        d.error_angle = math.atan2(math.hypot(yn, ye), fnorm)
        self._fuse("gravity_n", hn, yn, sigma * sigma)
        self._fuse("gravity_e", he, ye, sigma * sigma)

    def _heading(self, mag, gx, gy, gz, dt: float, span: float, initialising: bool) -> None:
        d = self.diag
        k = self.k
        R = k.rotation()
        bg = k.gyro_bias()
        # the yaw rate: the body rate about the navigation down axis
        rate = R[6] * (gx - bg[0]) + R[7] * (gy - bg[1]) + R[8] * (gz - bg[2])
        he = self._compass.error(mag, self.q, rate, dt, initialising, None, d, span)
        if he is None:
            return
        d.heading_error = he
        if not self._fuse("heading", UNIT_ROWS[THETA + 2], he, self.settings.heading_noise**2):
            d.mag_gated = True  # beyond the Kalman filter's gate: refused as the compass's
            d.mag_gated_count += 1

    def _fuse(self, name: str, H, y: float, r: float) -> bool:
        d = self.diag
        k = self.k
        ledger = self._corrections
        if ledger is None:
            ratio = k.fuse(H, y, r, self.settings.gate)
        else:
            v0 = k.velocity()
            ratio = k.fuse(H, y, r, self.settings.gate)
            if ratio <= 1.0:  # a gated measurement changes nothing
                v1 = k.velocity()
                ledger.add(self.t, v1[0] - v0[0], v1[1] - v0[1])
        d.innovations[name] = y
        d.test_ratios[name] = ratio
        if ratio > 1.0:
            d.gated[name] = d.gated.get(name, 0) + 1
            return False
        d.fused[name] = d.fused.get(name, 0) + 1
        return True

    def airspeed(self, t: float, airspeed: float) -> None:
        """A fixed wing's airspeed (m/s, VFR_HUD) at ``t`` (s): with no fresh GPS velocity,
        the turn it makes is taken off the up reference (``use_airspeed``). Below
        ``airspeed_min`` (on the ground, a stall) it is not used."""
        s = self.settings
        self._airspeed = (t, airspeed) if airspeed >= s.airspeed_min else None

    def accelerometer_changed(self) -> None:
        """The accelerometer fed is another sensor's from now on: its bias is not known."""
        if self.diag.aligned:
            self.k.set_block(BA, (self.settings.init_accel_bias_sigma**2,) * 3)

    def _report(self) -> None:
        k = self.k
        d = self.diag
        P = k.covariance()
        roll, pitch, yaw = angle_sigma(
            [P[0], P[1], P[2], P[15], P[16], P[17], P[30], P[31], P[32]], k.rotation()
        )
        if d.heading_source == "mag":
            # the compass's heading is magnetic: the declination's own error is not in P
            yaw = math.hypot(yaw, self.settings.declination_sigma)
        d.sigma = (roll, pitch, yaw)
        var = k.variances()
        d.velocity_sigma = tuple(math.sqrt(max(var[VEL + i], 0.0)) for i in range(3))
        d.accel_bias = k.accel_bias()
        d.accel_bias_sigma = tuple(math.sqrt(max(var[BA + i], 0.0)) for i in range(3))
        d.accel_bias_applied = d.accel_bias
        # what became of the GPS velocities it was learnt from
        d.accel_bias_fixes = {
            "used": d.fused.get("gps_vn", 0), "outliers": d.gated.get("gps_vn", 0),
            "lost_track": d.gps_resets,
        }  # fmt: skip

    def report(self) -> dict:
        """The named diagnostics beyond the complementary filter's, for status and
        ``analyze --json``: 1-sigma roll, pitch, yaw (deg) and velocity (m/s, NED), each
        measurement's last test ratio (1: at the gate) and how many were fused and gated,
        the restarts from the GPS, the coarse alignments, a stuck IMU, what the up
        reference's kinematic acceleration came from."""
        self._report()
        d = self.diag
        return {
            "sigma_deg": [round(math.degrees(v), 4) for v in d.sigma],
            "velocity_sigma_mps": None if d.velocity_sigma is None
            else [round(v, 4) for v in d.velocity_sigma],
            "test_ratios": {k: round(v, 4) for k, v in sorted(d.test_ratios.items())},
            "fused": dict(sorted(d.fused.items())), "gated": dict(sorted(d.gated.items())),
            "gps_resets": d.gps_resets, "coarse_alignments": d.coarse_alignments,
            "imu_stuck": d.imu_stuck, "imu_stuck_runs": d.imu_stuck_runs,
            "centripetal_source": d.centripetal_source,
        }  # fmt: skip

    def sigma(self) -> tuple[float, float, float]:
        """1-sigma roll, pitch and yaw (rad) now."""
        self._report()
        return self.diag.sigma

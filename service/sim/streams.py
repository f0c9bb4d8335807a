"""The simulator's MAVLink streams, one method each: what a block of simulated time
sends on each, as ``(time, ORDER, message)`` for :meth:`Simulator._block` to pack in time
order. A part of :class:`~mavkin.sim.simulator.Simulator`, whose state they share.
"""

from __future__ import annotations

import math

import numpy as np
from mavkin import kinematics as k
from mavkin.sim.faults import VIBRATION_TONE
from pymavlink.dialects.v20 import ardupilotmega as mavlink

HOME = (math.radians(-35.3632621), math.radians(149.1652374), 584.0)  # CMAC, lat/lon rad, alt m
G = k.STANDARD_GRAVITY
EPOCH0 = 1_750_000_000.0  # host/GPS clock of the simulated boot, fixed for reproducible logs


BOOT_TEXTS = [(0.5, 6, "ArduPilot Ready"), (1.5, 6, "EKF3 IMU0 initialised")]
EKF_FLAGS_OK = 831  # attitude, velocities, positions, predicted positions: as ArduPilot SITL flies
EKF_GPS_GLITCHING = 32768
SENSORS = 1 | 2 | 4 | 32 | 2097152  # gyro, accelerometer, magnetometer, GPS, AHRS


def _i16(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(x), -32768, 32767).astype(np.int64)


# the order of messages due at the same instant, as ArduPilot's scheduler sends them:
# the IMU sample first, SITL's truth right after it, the estimates, then the rest
ORDER = {
    "IMU": 0, "SIM_STATE": 1, "ATTITUDE": 2, "ATTITUDE_QUATERNION": 3, "AHRS2": 4,
    "GPS_RAW_INT": 4, "GLOBAL_POSITION_INT": 5, "SCALED_IMU2": 5, "VFR_HUD": 6,
    "HEARTBEAT": 7, "VIBRATION": 8, "EKF_STATUS_REPORT": 9, "SYS_STATUS": 10, "STATUSTEXT": 11,
}  # fmt: skip

Frames = list[tuple[float, int, object]]


def _i16(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(x), -32768, 32767).astype(np.int64)


def _e7(rad: float) -> int:
    """An angle (rad) in the 1e-7 degrees of MAVLink's latitudes and longitudes."""
    return int(round(math.degrees(rad) * 1e7))


class SimStreams:
    """The streams of the simulated autopilot (a mixin of the simulator)."""

    def _imu_frames(self, t0: float, t1: float, imu_rate: float) -> Frames:
        """The IMU sample stream (RAW_IMU or HIGHRES_IMU) and, after each sample, SITL's
        SIM_STATE truth."""
        cfg = self.cfg
        mav = self._mav
        out: Frames = []
        ti = self._stream_times(imu_rate, t0, t1)
        if not ti.size:
            return out
        tr = self.truth(ti)
        mag_true = self._mag_true(ti, tr)
        g, a = self._filtered_motion(ti, tr)
        g, a, m, _ = self._imu.measure(g, a, mag_true, 1.0 / imu_rate)
        rng_a = cfg.imu_errors.accel_range
        g, a, m, _ = self._faults.imu(ti, g, a, m, rng_a)
        counts = self._clips + np.cumsum((np.abs(a) >= rng_a).sum(axis=1))
        self._clip_times, self._clip_counts = ti, counts
        self._clips = int(counts[-1])
        boot = self.boot_time(ti)
        silent = self._silent(ti)
        euler = k.quat_to_euler(tr["q"], "321")
        lat, lon, alt = k.ned_to_geodetic(tr["pos"], *HOME)
        if cfg.imu_message == "RAW_IMU":
            ai, gi, mi = _i16(a / G * 1000.0), _i16(g * 1000.0), _i16(m * 1000.0)
        for n in range(ti.size):
            if silent[n]:
                continue
            us = int(round(boot[n] * 1e6))
            if cfg.imu_message == "RAW_IMU":
                msg = mav.raw_imu_encode(
                    us, *ai[n].tolist(), *gi[n].tolist(), *mi[n].tolist(), 0, 0
                )
            else:  # as ArduPilot sends it: the magnetometer in milligauss x 1000
                msg = mav.highres_imu_encode(
                    us, *a[n].tolist(), *g[n].tolist(), *(m[n] * 1e6).tolist(), 1013.0, 0.0, 0.0,
                    25.0, 0x1FF, 0,
                )  # fmt: skip
            out.append((ti[n], ORDER["IMU"], msg))
            if cfg.truth:
                msg = mav.sim_state_encode(
                    *tr["q"][n].tolist(), euler[n, 2], euler[n, 1], euler[n, 0],
                    *tr["accel"][n].tolist(), *tr["gyro"][n].tolist(), math.degrees(lat[n]),
                    math.degrees(lon[n]), alt[n], 0.0, 0.0, *tr["vel"][n].tolist(),
                    _e7(lat[n]), _e7(lon[n]),
                )  # fmt: skip
                out.append((ti[n], ORDER["SIM_STATE"], msg))
        return out

    def _attitude_frames(self, t0: float, t1: float, imu_rate: float) -> Frames:
        """The autopilot's estimate: ATTITUDE and ATTITUDE_QUATERNION, half an IMU
        interval after the sample."""
        cfg = self.cfg
        mav = self._mav
        out: Frames = []
        ta, tr, q_ap, e = self._estimate(
            "ATTITUDE", cfg.attitude_rate, self._ap, t0, t1, 0.5 / max(imu_rate, 1.0)
        )
        if not ta.size:
            return out
        boot_ms = np.rint(self.boot_time(ta) * 1000).astype(np.int64)
        silent = self._silent(ta)
        for n in range(ta.size):
            if silent[n]:
                continue
            w = tr["gyro"][n].tolist()
            msg = mav.attitude_encode(int(boot_ms[n]), e[n, 2], e[n, 1], e[n, 0], *w)
            out.append((ta[n], ORDER["ATTITUDE"], msg))
            if cfg.attitude_quaternion:
                msg = mav.attitude_quaternion_encode(
                    int(boot_ms[n]), *q_ap[n].tolist(), *w, [0.0] * 4
                )
                out.append((ta[n], ORDER["ATTITUDE_QUATERNION"], msg))
        return out

    def _ahrs2_frames(self, t0: float, t1: float, imu_rate: float) -> Frames:
        """The autopilot's onboard DCM (AHRS2): no time field, sent after the attitude."""
        mav = self._mav
        td, tr, _, e = self._estimate(
            "AHRS2", self.cfg.ahrs2_rate, self._dcm, t0, t1, 0.6 / max(imu_rate, 1.0)
        )
        if not td.size:
            return []
        lat, lon, alt = k.ned_to_geodetic(tr["pos"], *HOME)
        silent = self._silent(td)
        return [
            (td[n], ORDER["AHRS2"], mav.ahrs2_encode(
                e[n, 2], e[n, 1], e[n, 0], float(alt[n]), _e7(lat[n]), _e7(lon[n])
            ))
            for n in range(td.size) if not silent[n]
        ]  # fmt: skip

    def _gps_frames(self, t0: float, t1: float) -> Frames:
        """GPS_RAW_INT: the position of ``gps_delay`` before, with correlated and white
        noise, the faults' offsets and a glitch's poor accuracy."""
        cfg = self.cfg
        mav = self._mav
        out: Frames = []
        gps_rate = self.rate_of("GPS_RAW_INT", cfg.gps_rate)
        tg = self._stream_times(gps_rate, t0, t1, 0.013)
        if not tg.size:
            return out
        tr = self.truth(tg - cfg.gps_delay)
        err = self._gps_err.sample(tg.size, 1.0 / gps_rate)
        white = self._gps_white.normal(0.0, 1.0, (tg.size, 3)) * np.array([0.1, 0.1, 0.2])
        pos = tr["pos"] + err + white + self._faults.gps_offset(tg)
        glitch = self._faults.window("gps-glitch", tg)
        vel = tr["vel"] + self._gps_vel_noise.normal(0.0, cfg.gps_velocity_noise, (tg.size, 3))
        lat, lon, alt = k.ned_to_geodetic(pos, *HOME)
        silent = self._silent(tg)
        for n in range(tg.size):
            if silent[n]:
                continue
            gs = math.hypot(vel[n, 0], vel[n, 1])
            cog = math.degrees(math.atan2(vel[n, 1], vel[n, 0])) % 360.0 if gs > 0.2 else 0.0
            msg = mav.gps_raw_int_encode(
                int(round((EPOCH0 + tg[n]) * 1e6)), 3, _e7(lat[n]), _e7(lon[n]),
                int(round(alt[n] * 1000)), 900 if glitch[n] else 80, 120, int(round(gs * 100)),
                int(round(cog * 100)) % 36000, 5 if glitch[n] else 14,
                int(round((alt[n] + 20.0) * 1000)), 9000 if glitch[n] else 800, 1200, 100, 0, 0,
            )  # fmt: skip
            out.append((tg[n], ORDER["GPS_RAW_INT"], msg))
        return out

    def _position_frames(self, t0: float, t1: float) -> Frames:
        """GLOBAL_POSITION_INT: the autopilot's fused position (here, truth)."""
        mav = self._mav
        rate = self.rate_of("GLOBAL_POSITION_INT", self.cfg.position_rate)
        tp = self._stream_times(rate, t0, t1, 0.027)
        if not tp.size:
            return []
        tr = self.truth(tp)
        lat, lon, alt = k.ned_to_geodetic(tr["pos"], *HOME)
        yaw = k.quat_to_euler(tr["q"], "321")[:, 0]
        boot_ms = np.rint(self.boot_time(tp) * 1000).astype(np.int64)
        silent = self._silent(tp)
        out: Frames = []
        for n in range(tp.size):
            if silent[n]:
                continue
            v = tr["vel"][n]
            msg = mav.global_position_int_encode(
                int(boot_ms[n]), _e7(lat[n]), _e7(lon[n]), int(round(alt[n] * 1000)),
                int(round(-tr["pos"][n, 2] * 1000)), int(round(v[0] * 100)),
                int(round(v[1] * 100)), int(round(v[2] * 100)),
                int(round(math.degrees(yaw[n]) % 360 * 100)) % 36000,
            )  # fmt: skip
            out.append((tp[n], ORDER["GLOBAL_POSITION_INT"], msg))
        return out

    def _vfr_frames(self, t0: float, t1: float) -> Frames:
        """VFR_HUD: airspeed (the speed through still air), ground speed, heading."""
        mav = self._mav
        rate = self.rate_of("VFR_HUD", self.cfg.vfr_rate)
        tv = self._stream_times(rate, t0, t1, 0.041)
        if not tv.size:
            return []
        tr = self.truth(tv)
        yaw = k.quat_to_euler(tr["q"], "321")[:, 0]
        _, _, alt = k.ned_to_geodetic(tr["pos"], *HOME)
        silent = self._silent(tv)
        out: Frames = []
        for n in range(tv.size):
            if silent[n]:
                continue
            v = tr["vel"][n]
            gs = math.hypot(v[0], v[1])
            air = float(np.linalg.norm(v))
            hdg = int(round(math.degrees(yaw[n]))) % 360
            msg = mav.vfr_hud_encode(air, gs, hdg, 50, float(alt[n]), float(-v[2]))
            out.append((tv[n], ORDER["VFR_HUD"], msg))
        return out

    def _heartbeat_frames(self, t0: float, t1: float) -> Frames:
        """HEARTBEAT at 1 Hz: an armed ArduPilot vehicle of the scenario's type."""
        th = self._stream_times(1.0, t0, t1, 0.003)
        silent = self._silent(th)
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return [
            (th[n], ORDER["HEARTBEAT"], self._mav.heartbeat_encode(
                self.scenario.mav_type, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mode, 4,
                mavlink.MAV_STATE_ACTIVE,
            ))
            for n in range(th.size) if not silent[n]
        ]  # fmt: skip

    def _filtered_motion(self, t, tr):
        """The body rate and specific force an IMU sample at ``t`` carries: the motion of
        ``imu_lag`` before (the autopilot's low-pass; ``tr`` is the truth at ``t``)."""
        lag = self.cfg.imu_lag
        if not lag:
            return tr["gyro"], tr["accel"]
        before = self.truth(t - lag)
        return before["gyro"], before["accel"]

    def _second_imu(self, t0: float, t1: float) -> list[tuple[float, int, object]]:
        """SCALED_IMU2 (mG, mrad/s, mgauss) from the second IMU: its own noise and bias, the
        board's vibration and magnetic disturbance, none of the first IMU's own faults."""
        cfg = self.cfg
        rate = self.rate_of("SCALED_IMU2", cfg.attitude_rate)
        t = self._stream_times(rate, t0, t1, 0.007)
        if not t.size:
            return []
        tr = self.truth(t)
        mag_true = self._mag_true(t, tr)
        g, a = self._filtered_motion(t, tr)
        g, a, m, _ = self._imu2.measure(g, a, mag_true, 1.0 / rate)
        g, a, m, _ = self._faults.imu(t, g, a, m, cfg.imu_errors.accel_range, first=False)
        ai, gi, mi = _i16(a / G * 1000.0), _i16(g * 1000.0), _i16(m * 1000.0)
        boot_ms = np.rint(self.boot_time(t) * 1000).astype(np.int64)
        silent = self._silent(t)
        mav = self._mav
        return [
            (t[n], ORDER["SCALED_IMU2"], mav.scaled_imu2_encode(
                int(boot_ms[n]), *ai[n].tolist(), *gi[n].tolist(), *mi[n].tolist(), 2500
            ))
            for n in range(t.size) if not silent[n]
        ]  # fmt: skip

    def _health(self, t0: float, t1: float) -> list[tuple[float, int, object]]:
        """What the autopilot says of its health: VIBRATION and EKF_STATUS_REPORT at
        ``health_rate``, SYS_STATUS at half of it, STATUSTEXT at boot and about faults."""
        cfg = self.cfg
        mav = self._mav
        f = self._faults
        out: list[tuple[float, int, object]] = []
        rate = self.rate_of("VIBRATION", cfg.health_rate)
        tv = self._stream_times(rate, t0, t1, 0.071)
        e = cfg.imu_errors
        base = math.sqrt(e.accel_noise**2 + e.vibration**2 + e.motor_accel**2 / 2)
        for t, vib, silent in zip(tv, f.window("vibration", tv), self._silent(tv), strict=True):
            if silent:
                continue
            level = base + (VIBRATION_TONE / math.sqrt(2) if vib else 0.0)
            i = np.searchsorted(self._clip_times, t, side="right") - 1
            clips = int(self._clip_counts[i]) if i >= 0 else 0
            us = int(round(self.boot_time(t) * 1e6))
            msg = mav.vibration_encode(us, level, level * 0.9, level * 1.1, clips, 0, 0)
            out.append((t, ORDER["VIBRATION"], msg))
        rate = self.rate_of("EKF_STATUS_REPORT", cfg.health_rate)
        te = self._stream_times(rate, t0, t1, 0.083)
        vib, gps, mag = (f.window(kind, te) for kind in ("vibration", "gps-glitch", "compass"))
        for n, t in enumerate(te):
            if self._silent(t):
                continue
            flags = EKF_FLAGS_OK | (EKF_GPS_GLITCHING if gps[n] else 0)
            msg = mav.ekf_status_report_encode(
                flags, 0.7 if vib[n] else 0.02, 1.2 if gps[n] else 0.01, 0.01,
                0.9 if mag[n] else 0.02, 0.0, 0.0,
            )  # fmt: skip
            out.append((t, ORDER["EKF_STATUS_REPORT"], msg))
        rate = self.rate_of("SYS_STATUS", cfg.health_rate / 2)
        ts = self._stream_times(rate, t0, t1, 0.097)
        for t in ts:
            if not self._silent(t):
                msg = mav.sys_status_encode(
                    SENSORS, SENSORS, SENSORS, 200, 12000, 500, 80, 0, 0, 0, 0, 0, 0
                )
                out.append((t, ORDER["SYS_STATUS"], msg))
        for t, severity, text in BOOT_TEXTS + f.texts():
            if t0 <= t < t1 and not self._silent(t):
                out.append((t, ORDER["STATUSTEXT"], mav.statustext_encode(severity, text.encode())))
        return out

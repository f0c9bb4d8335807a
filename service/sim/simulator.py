"""The built-in simulator: a scenario's truth -> the MAVLink an ArduPilot vehicle emits.

Deterministic for a given seed: the same arguments give the same bytes.
Streams (rates configurable): HEARTBEAT 1 Hz; RAW_IMU (ArduPilot-scaled, int16
mG, mrad/s, mgauss) or HIGHRES_IMU (float SI, but the magnetometer in milligauss x
1000 as ArduPilot sends it) at ``imu_rate``, with noise,
bias and bias drift; ATTITUDE and ATTITUDE_QUATERNION (the autopilot's
estimate: truth plus a small slowly varying error); SIM_STATE (the truth,
right after each IMU sample, as ArduPilot SITL sends it); GPS_RAW_INT
(delayed, with correlated noise); GLOBAL_POSITION_INT; VFR_HUD.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from mavkin import kinematics as k
from mavkin.sim.faults import VIBRATION_TONE, Fault, FaultSet
from mavkin.sim.scenarios import Scenario, make_scenario
from mavkin.sim.sensors import EARTH_FIELD_NED, AutopilotError, GaussMarkov, ImuErrors, ImuModel
from pymavlink.dialects.v20 import ardupilotmega as mavlink

HOME = (math.radians(-35.3632621), math.radians(149.1652374), 584.0)  # CMAC, lat/lon rad, alt m
G = k.STANDARD_GRAVITY
EPOCH0 = 1_750_000_000.0  # host/GPS clock of the simulated boot, fixed for reproducible logs
_H = 1e-4  # central-difference step (s) for rates and accelerations


BOOT_TEXTS = [(0.5, 6, "ArduPilot Ready"), (1.5, 6, "EKF3 IMU0 initialised")]
EKF_FLAGS_OK = 831  # attitude, velocities, positions, predicted positions: as ArduPilot SITL flies
EKF_GPS_GLITCHING = 32768
SENSORS = 1 | 2 | 4 | 32 | 2097152  # gyro, accelerometer, magnetometer, GPS, AHRS


def _i16(x: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(x), -32768, 32767).astype(np.int64)


class _Sink:
    """File-like that keeps what pymavlink writes, so ``mav.send`` yields bytes."""

    def __init__(self) -> None:
        self.buf = b""

    def write(self, b: bytes) -> None:
        self.buf = bytes(b)


@dataclass
class SimConfig:
    scenario: str = "square"
    seed: int = 0
    imu_rate: float = 50.0
    attitude_rate: float = 50.0
    gps_rate: float = 5.0
    position_rate: float = 10.0
    vfr_rate: float = 10.0
    imu_message: str = "RAW_IMU"  # or "HIGHRES_IMU"
    imu_errors: ImuErrors = field(default_factory=ImuErrors)
    gps_delay: float = 0.2
    mag_delay: float = 0.0  # s the magnetometer lags the IMU (ArduPilot SITL's: 80-95 ms)
    gps_noise: float = 0.5  # m, horizontal, correlated over 30 s
    autopilot_tilt_deg: float = 0.15
    autopilot_heading_deg: float = 1.0
    ahrs2_rate: float = 10.0  # the autopilot's onboard DCM (AHRS2), a second, rougher estimate
    dcm_tilt_deg: float = 0.4
    dcm_heading_deg: float = 2.0
    truth: bool = True  # SIM_STATE, as ArduPilot SITL sends it
    attitude_quaternion: bool = True  # ATTITUDE_QUATERNION beside ATTITUDE
    sysid: int = 1
    compid: int = 1
    boot_offset: float = 1.0  # boot clock at the simulation's t = 0
    reboot_at: float | None = None  # simulation time of a reboot (boot clock restarts)
    reboot_gap: float = 5.0  # s without any message around the reboot
    mavlink1: bool = False
    faults: tuple[Fault, ...] = ()  # see mavkin.sim.faults
    health_rate: float = 2.0  # VIBRATION and EKF_STATUS_REPORT; SYS_STATUS at half of it
    imus: int = 1  # 2: a second IMU, sent as SCALED_IMU2 at attitude_rate


class Simulator:
    """Generates time-ordered MAVLink frames ``(t, bytes)`` block by block.

    ``t`` is the simulation time (s from the start); ``boot_time(t)`` gives the
    vehicle's boot clock that the messages carry.
    """

    def __init__(self, config: SimConfig | None = None, **overrides) -> None:
        cfg = config or SimConfig()
        for key, value in overrides.items():
            if not hasattr(cfg, key):
                raise TypeError(f"unknown simulator option {key!r}")
            setattr(cfg, key, value)
        if cfg.imu_rate <= 0 or cfg.imu_rate > 1000:
            raise ValueError(f"imu_rate must be in (0, 1000] Hz; got {cfg.imu_rate}")
        if cfg.imu_message not in ("RAW_IMU", "HIGHRES_IMU"):
            raise ValueError("imu_message must be RAW_IMU or HIGHRES_IMU")
        if cfg.imus not in (1, 2):
            raise ValueError(f"imus must be 1 or 2; got {cfg.imus}")
        self.cfg = cfg
        self.scenario: Scenario = make_scenario(cfg.scenario)
        rng = np.random.default_rng(cfg.seed)
        self._imu = ImuModel(cfg.imu_errors, np.random.default_rng(rng.integers(1 << 62)))
        self._ap = AutopilotError(
            np.random.default_rng(rng.integers(1 << 62)),
            cfg.autopilot_tilt_deg,
            cfg.autopilot_heading_deg,
        )
        gps_rng = np.random.default_rng(rng.integers(1 << 62))
        self._gps_err = GaussMarkov(
            [cfg.gps_noise, cfg.gps_noise, 2 * cfg.gps_noise], 30.0, gps_rng
        )
        self._gps_white = np.random.default_rng(rng.integers(1 << 62))
        self._gps_vel_noise = np.random.default_rng(rng.integers(1 << 62))
        self._mav = mavlink.MAVLink(_Sink(), srcSystem=cfg.sysid, srcComponent=cfg.compid)
        self._t = 0.0
        self.interval_overrides: dict[str, float] = {}
        # drawn last, so that every other stream stays what it was without it
        self._dcm = AutopilotError(
            np.random.default_rng(rng.integers(1 << 62)), cfg.dcm_tilt_deg, cfg.dcm_heading_deg
        )
        self._faults = FaultSet(cfg.faults, np.random.default_rng(rng.integers(1 << 62)))
        # a second IMU on the board (SCALED_IMU2), with errors of its own
        self._imu2 = (
            ImuModel(cfg.imu_errors, np.random.default_rng(rng.integers(1 << 62)))
            if cfg.imus == 2 else None
        )  # fmt: skip
        self._clips = 0  # accelerometer samples clipped since boot (VIBRATION.clipping_0)
        self._clip_times = np.empty(0)  # the last block's IMU times and running clip counts
        self._clip_counts = np.empty(0, dtype=np.int64)

    # ------------------------------------------------------------------ clocks

    @property
    def accel_bias(self) -> tuple[float, float, float]:
        """m/s^2, body FRD: the constant bias this seed gave the first IMU's accelerometer."""
        b = self._imu.accel_bias
        return (float(b[0]), float(b[1]), float(b[2]))

    def boot_time(self, t):
        """Vehicle boot clock (s) at simulation time ``t``; restarts after a reboot."""
        cfg = self.cfg
        t = np.asarray(t, dtype=np.float64)
        b = t + cfg.boot_offset
        if cfg.reboot_at is not None:
            # the boot clock restarts at 0.5 s when the vehicle speaks again
            b = np.where(t >= cfg.reboot_at, t - cfg.reboot_at - cfg.reboot_gap / 2 + 0.5, b)
        return b

    def _silent(self, t: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        t = np.asarray(t)
        if cfg.reboot_at is None:
            return np.zeros(t.shape, dtype=bool)
        return (t >= cfg.reboot_at - cfg.reboot_gap / 2) & (t < cfg.reboot_at + cfg.reboot_gap / 2)

    # ------------------------------------------------------------------ truth

    def truth(self, t) -> dict[str, np.ndarray]:
        """Truth at times ``t``: ``q`` (N, 4), ``gyro`` body rate (rad/s), ``accel``
        specific force in body (m/s^2), ``vel`` and ``pos`` NED, ``acc_ned``."""
        t = np.asarray(t, dtype=np.float64)
        sc = self.scenario
        q = sc.attitude(t)
        qm, qp = sc.attitude(t - _H), sc.attitude(t + _H)
        gyro = k.quat_log(k.quat_multiply(k.quat_conjugate(qm), qp)) / (2 * _H)
        vel = sc.velocity(t)
        acc = (sc.velocity(t + _H) - sc.velocity(t - _H)) / (2 * _H)
        dcm = k.quat_to_dcm(q)
        f_b = np.einsum("nij,nj->ni", dcm, acc - np.array([0.0, 0.0, G]))
        return {
            "t": t,
            "q": q,
            "gyro": gyro,
            "accel": f_b,
            "vel": vel,
            "pos": sc.position(t),
            "acc_ned": acc,
            "dcm": dcm,
        }

    # ----------------------------------------------------------------- frames

    def _stream_times(self, rate: float, t0: float, t1: float, offset: float = 0.0) -> np.ndarray:
        n0 = math.ceil((t0 - offset) * rate - 1e-9)
        n1 = math.ceil((t1 - offset) * rate - 1e-9)
        return offset + np.arange(n0, n1) / rate

    def rate_of(self, name: str, default: float) -> float:
        iv = self.interval_overrides.get(name)
        return default if iv is None else (1.0 / iv if iv > 0 else 0.0)

    def frames(
        self, duration: float | None = None, block: float = 1.0
    ) -> Iterator[tuple[float, bytes]]:
        """Frames in time order from where the last call stopped, for ``duration`` s (None: for ever)."""
        end = None if duration is None else self._t + duration
        while end is None or self._t < end - 1e-12:
            t1 = self._t + block if end is None else min(self._t + block, end)
            yield from self._block(self._t, t1)
            self._t = t1

    def command_ack(
        self, command: int, result: int, target_system: int, target_component: int
    ) -> bytes:
        """The bytes of a COMMAND_ACK from the simulated autopilot (next sequence number)."""
        ack = self._mav.command_ack_encode(command, result, 0, 0, target_system, target_component)
        return self._pack(ack)

    def _pack(self, msg) -> bytes:
        self._mav.send(msg, force_mavlink1=self.cfg.mavlink1)
        return self._mav.file.buf

    def _estimate(self, name: str, rate: float, error, t0: float, t1: float, offset: float):
        """An autopilot estimator's stream: ``(times, truth, q, 3-2-1 euler)``, truth turned
        by the estimator's own slowly varying error (``error``: an AutopilotError) and, for
        the EKF (ATTITUDE), by what the faults pull it off."""
        rate = self.rate_of(name, rate)
        t = self._stream_times(rate, t0, t1, offset) if rate > 0 else np.empty(0)
        if not t.size:
            return t, None, None, None
        tr = self.truth(t)
        rv = error.rotation_vectors(t)
        if name == "ATTITUDE" and self._faults.faults:
            rv = rv + self._faults.ekf_pull(t)
        q = k.quat_multiply(k.quat_exp(rv), tr["q"])
        return t, tr, q, k.quat_to_euler(q, "321")

    def _mag_true(self, t: np.ndarray, tr: dict[str, np.ndarray]) -> np.ndarray:
        """The earth's field in body (gauss) as the compass reads it at ``t``: the attitude
        of ``mag_delay`` before (a compass read at its own rate, behind the IMU)."""
        lag = self.cfg.mag_delay
        dcm = tr["dcm"] if not lag else k.quat_to_dcm(self.scenario.attitude(t - lag))
        return np.einsum("nij,j->ni", dcm, EARTH_FIELD_NED)

    def _block(self, t0: float, t1: float) -> list[tuple[float, bytes]]:
        cfg = self.cfg
        out: list[tuple[float, int, bytes]] = []
        mav = self._mav
        imu_rate = self.rate_of(cfg.imu_message, cfg.imu_rate)
        # --- IMU, truth
        ti = self._stream_times(imu_rate, t0, t1) if imu_rate > 0 else np.empty(0)
        if ti.size:
            tr = self.truth(ti)
            mag_true = self._mag_true(ti, tr)
            g, a, m, _ = self._imu.measure(tr["gyro"], tr["accel"], mag_true, 1.0 / imu_rate)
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
                        us,
                        *a[n].tolist(),
                        *g[n].tolist(),
                        *(m[n] * 1e6).tolist(),
                        1013.0,
                        0.0,
                        0.0,
                        25.0,
                        0x1FF,
                        0,
                    )
                out.append((ti[n], 0, msg))
                if cfg.truth:
                    q = tr["q"][n]
                    v = tr["vel"][n]
                    msg = mav.sim_state_encode(
                        *q.tolist(), euler[n, 2], euler[n, 1], euler[n, 0], *tr["accel"][n].tolist(),
                        *tr["gyro"][n].tolist(), math.degrees(lat[n]), math.degrees(lon[n]), alt[n],
                        0.0, 0.0, *v.tolist(), int(round(math.degrees(lat[n]) * 1e7)),
                        int(round(math.degrees(lon[n]) * 1e7)),
                    )  # fmt: skip
                    out.append((ti[n], 1, msg))
        if self._imu2 is not None:
            out += self._second_imu(t0, t1)
        # --- the autopilot's attitude estimate
        ta, tr, q_ap, e = self._estimate(
            "ATTITUDE", cfg.attitude_rate, self._ap, t0, t1, 0.5 / max(imu_rate, 1.0)
        )
        if ta.size:
            boot_ms = np.rint(self.boot_time(ta) * 1000).astype(np.int64)
            silent = self._silent(ta)
            for n in range(ta.size):
                if silent[n]:
                    continue
                w = tr["gyro"][n].tolist()
                out.append(
                    (
                        ta[n],
                        2,
                        mav.attitude_encode(int(boot_ms[n]), e[n, 2], e[n, 1], e[n, 0], *w),
                    )
                )
                if not cfg.attitude_quaternion:
                    continue
                q = q_ap[n].tolist()
                out.append(
                    (
                        ta[n],
                        3,
                        mav.attitude_quaternion_encode(int(boot_ms[n]), *q, *w, [0.0] * 4),
                    )
                )
        # --- the autopilot's onboard DCM (AHRS2): no time field, sent after the attitude
        td, tr, _, e = self._estimate(
            "AHRS2", cfg.ahrs2_rate, self._dcm, t0, t1, 0.6 / max(imu_rate, 1.0)
        )
        if td.size:
            lat, lon, alt = k.ned_to_geodetic(tr["pos"], *HOME)
            silent = self._silent(td)
            for n in range(td.size):
                if silent[n]:
                    continue
                msg = mav.ahrs2_encode(
                    e[n, 2], e[n, 1], e[n, 0], float(alt[n]),
                    int(round(math.degrees(lat[n]) * 1e7)), int(round(math.degrees(lon[n]) * 1e7)),
                )  # fmt: skip
                out.append((td[n], 4, msg))
        # --- GPS (delayed, noisy), fused position, speeds
        gps_rate = self.rate_of("GPS_RAW_INT", cfg.gps_rate)
        tg = self._stream_times(gps_rate, t0, t1, 0.013) if gps_rate > 0 else np.empty(0)
        if tg.size:
            tr = self.truth(tg - cfg.gps_delay)
            err = self._gps_err.sample(tg.size, 1.0 / gps_rate)
            white = self._gps_white.normal(0.0, 1.0, (tg.size, 3)) * np.array([0.1, 0.1, 0.2])
            pos = tr["pos"] + err + white + self._faults.gps_offset(tg)
            glitch = self._faults.window("gps-glitch", tg)
            vel = tr["vel"] + self._gps_vel_noise.normal(0.0, 0.05, (tg.size, 3))
            lat, lon, alt = k.ned_to_geodetic(pos, *HOME)
            silent = self._silent(tg)
            for n in range(tg.size):
                if silent[n]:
                    continue
                gs = math.hypot(vel[n, 0], vel[n, 1])
                cog = math.degrees(math.atan2(vel[n, 1], vel[n, 0])) % 360.0 if gs > 0.2 else 0.0
                msg = mav.gps_raw_int_encode(
                    int(round((EPOCH0 + tg[n]) * 1e6)), 3, int(round(math.degrees(lat[n]) * 1e7)),
                    int(round(math.degrees(lon[n]) * 1e7)), int(round(alt[n] * 1000)),
                    900 if glitch[n] else 80, 120, int(round(gs * 100)),
                    int(round(cog * 100)) % 36000, 5 if glitch[n] else 14,
                    int(round((alt[n] + 20.0) * 1000)), 9000 if glitch[n] else 800, 1200, 100, 0, 0,
                )  # fmt: skip
                out.append((tg[n], 4, msg))
        pos_rate = self.rate_of("GLOBAL_POSITION_INT", cfg.position_rate)
        tp = self._stream_times(pos_rate, t0, t1, 0.027) if pos_rate > 0 else np.empty(0)
        if tp.size:
            tr = self.truth(tp)
            lat, lon, alt = k.ned_to_geodetic(tr["pos"], *HOME)
            yaw = k.quat_to_euler(tr["q"], "321")[:, 0]
            boot_ms = np.rint(self.boot_time(tp) * 1000).astype(np.int64)
            silent = self._silent(tp)
            for n in range(tp.size):
                if silent[n]:
                    continue
                v = tr["vel"][n]
                msg = mav.global_position_int_encode(
                    int(boot_ms[n]), int(round(math.degrees(lat[n]) * 1e7)), int(round(math.degrees(lon[n]) * 1e7)),
                    int(round(alt[n] * 1000)), int(round(-tr["pos"][n, 2] * 1000)), int(round(v[0] * 100)),
                    int(round(v[1] * 100)), int(round(v[2] * 100)), int(round(math.degrees(yaw[n]) % 360 * 100)) % 36000,
                )  # fmt: skip
                out.append((tp[n], 5, msg))
        vfr_rate = self.rate_of("VFR_HUD", cfg.vfr_rate)
        tv = self._stream_times(vfr_rate, t0, t1, 0.041) if vfr_rate > 0 else np.empty(0)
        if tv.size:
            tr = self.truth(tv)
            yaw = k.quat_to_euler(tr["q"], "321")[:, 0]
            _, _, alt = k.ned_to_geodetic(tr["pos"], *HOME)
            silent = self._silent(tv)
            for n in range(tv.size):
                if silent[n]:
                    continue
                v = tr["vel"][n]
                gs = math.hypot(v[0], v[1])
                air = float(np.linalg.norm(v))
                hdg = int(round(math.degrees(yaw[n]))) % 360
                msg = mav.vfr_hud_encode(air, gs, hdg, 50, float(alt[n]), float(-v[2]))
                out.append((tv[n], 6, msg))
        out += self._health(t0, t1)
        # --- heartbeat
        th = self._stream_times(1.0, t0, t1, 0.003)
        silent = self._silent(th)
        for n in range(th.size):
            if silent[n]:
                continue
            msg = mav.heartbeat_encode(
                self.scenario.mav_type, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 4,
                mavlink.MAV_STATE_ACTIVE,
            )  # fmt: skip
            out.append((th[n], 7, msg))
        out.sort(key=lambda x: (x[0], x[1]))
        # packed in time order, so that sequence numbers run as on a real link
        return [(t, self._pack(m)) for t, _, m in out]

    def _second_imu(self, t0: float, t1: float) -> list[tuple[float, int, object]]:
        """SCALED_IMU2 (mG, mrad/s, mgauss) from the second IMU: its own noise and bias, the
        board's vibration and magnetic disturbance, none of the first IMU's own faults."""
        cfg = self.cfg
        rate = self.rate_of("SCALED_IMU2", cfg.attitude_rate)
        t = self._stream_times(rate, t0, t1, 0.007) if rate > 0 else np.empty(0)
        if not t.size:
            return []
        tr = self.truth(t)
        mag_true = self._mag_true(t, tr)
        g, a, m, _ = self._imu2.measure(tr["gyro"], tr["accel"], mag_true, 1.0 / rate)
        g, a, m, _ = self._faults.imu(t, g, a, m, cfg.imu_errors.accel_range, first=False)
        ai, gi, mi = _i16(a / G * 1000.0), _i16(g * 1000.0), _i16(m * 1000.0)
        boot_ms = np.rint(self.boot_time(t) * 1000).astype(np.int64)
        silent = self._silent(t)
        mav = self._mav
        return [
            (t[n], 5, mav.scaled_imu2_encode(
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
        tv = self._stream_times(rate, t0, t1, 0.071) if rate > 0 else np.empty(0)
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
            out.append((t, 8, msg))
        rate = self.rate_of("EKF_STATUS_REPORT", cfg.health_rate)
        te = self._stream_times(rate, t0, t1, 0.083) if rate > 0 else np.empty(0)
        vib, gps, mag = (f.window(kind, te) for kind in ("vibration", "gps-glitch", "compass"))
        for n, t in enumerate(te):
            if self._silent(t):
                continue
            flags = EKF_FLAGS_OK | (EKF_GPS_GLITCHING if gps[n] else 0)
            msg = mav.ekf_status_report_encode(
                flags, 0.7 if vib[n] else 0.02, 1.2 if gps[n] else 0.01, 0.01,
                0.9 if mag[n] else 0.02, 0.0, 0.0,
            )  # fmt: skip
            out.append((t, 9, msg))
        rate = self.rate_of("SYS_STATUS", cfg.health_rate / 2)
        ts = self._stream_times(rate, t0, t1, 0.097) if rate > 0 else np.empty(0)
        for t in ts:
            if not self._silent(t):
                msg = mav.sys_status_encode(
                    SENSORS, SENSORS, SENSORS, 200, 12000, 500, 80, 0, 0, 0, 0, 0, 0
                )
                out.append((t, 10, msg))
        for t, severity, text in BOOT_TEXTS + f.texts():
            if t0 <= t < t1 and not self._silent(t):
                out.append((t, 11, mav.statustext_encode(severity, text.encode())))
        return out

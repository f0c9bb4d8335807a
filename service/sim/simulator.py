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
from mavkin.mavlink.quirks import ARDUPILOT, lowpass_lag_s
from mavkin.sim.faults import Fault, FaultSet
from mavkin.sim.scenarios import Scenario, make_scenario
from mavkin.sim.sensors import EARTH_FIELD_NED, EstimatorDrift, GaussMarkov, ImuErrors, ImuModel
from mavkin.sim.streams import EPOCH0, HOME, G, SimStreams

__all__ = ["EPOCH0", "HOME", "SimConfig", "Simulator"]
from pymavlink.dialects.v20 import ardupilotmega as mavlink

_H = 1e-4  # central-difference step (s) for rates and accelerations
IMU_LAG_S = lowpass_lag_s(ARDUPILOT.imu_lowpass_hz)
# s of frames made at once where nothing waits on them (a log written, a run as fast as it
# goes): the truth of every stream is computed a block at a time, with a cost per block
# that 10 s blocks make small (a 300 s square in 2.3 s, 5.5 s in 1 s blocks). A served
# vehicle is made in 1 s blocks (serve.SERVE_BLOCK_S), so that a request is soon honoured.
BLOCK_S = 10.0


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
    # s an IMU sample lags its stamp: ArduPilot's INS low-pass (20 Hz, mavlink.quirks), whose
    # lag well below the cutoff is a delay's; the samples are the motion of that long before
    imu_lag: float = IMU_LAG_S
    gps_noise: float = 0.5  # m, horizontal, correlated over 30 s
    # m/s per axis, white: what receivers report as their speed accuracy in flight (the
    # median DataFlash GPA.SAcc of the two real ArduDiscuss flights: 0.14 and 0.26)
    gps_velocity_noise: float = 0.2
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


class Simulator(SimStreams):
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
        self._ap = EstimatorDrift(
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
        self._dcm = EstimatorDrift(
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
        """The times in ``[t0, t1)`` of a stream at ``rate`` Hz, phase ``offset`` s; none
        for a stream switched off (rate 0)."""
        if rate <= 0:
            return np.empty(0)
        n0 = math.ceil((t0 - offset) * rate - 1e-9)
        n1 = math.ceil((t1 - offset) * rate - 1e-9)
        return offset + np.arange(n0, n1) / rate

    def rate_of(self, name: str, default: float) -> float:
        iv = self.interval_overrides.get(name)
        return default if iv is None else (1.0 / iv if iv > 0 else 0.0)

    def frames(
        self, duration: float | None = None, block: float = BLOCK_S
    ) -> Iterator[tuple[float, bytes]]:
        """Frames in time order from where the last call stopped, for ``duration`` s (None:
        for ever), made ``block`` s at a time; the frames are the same whatever the blocks."""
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
        by the estimator's own slowly varying error (``error``: an EstimatorDrift) and, for
        the EKF (ATTITUDE), by what the faults pull it off."""
        rate = self.rate_of(name, rate)
        t = self._stream_times(rate, t0, t1, offset)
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
        of ``mag_delay`` before the IMU's samples (a compass read at its own rate, behind
        the IMU, whose samples are themselves ``imu_lag`` behind)."""
        lag = self.cfg.mag_delay + self.cfg.imu_lag
        dcm = tr["dcm"] if not lag else k.quat_to_dcm(self.scenario.attitude(t - lag))
        return np.einsum("nij,j->ni", dcm, EARTH_FIELD_NED)

    def _block(self, t0: float, t1: float) -> list[tuple[float, bytes]]:
        """Every stream's frames of ``[t0, t1)``, packed in time order (and, at one
        instant, in :data:`~mavkin.sim.streams.ORDER`), so that sequence numbers run as
        on a real link."""
        imu_rate = self.rate_of(self.cfg.imu_message, self.cfg.imu_rate)
        out = self._imu_frames(t0, t1, imu_rate)
        if self._imu2 is not None:
            out += self._second_imu(t0, t1)
        out += self._attitude_frames(t0, t1, imu_rate)
        out += self._ahrs2_frames(t0, t1, imu_rate)
        out += self._gps_frames(t0, t1)
        out += self._position_frames(t0, t1)
        out += self._vfr_frames(t0, t1)
        out += self._health(t0, t1)
        out += self._heartbeat_frames(t0, t1)
        out.sort(key=lambda x: (x[0], x[1]))
        return [(t, self._pack(m)) for t, _, m in out]

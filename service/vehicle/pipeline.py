"""The per-vehicle pipeline: our own attitude and dead reckoning, compared with the
autopilot and with truth, and the divergence alarms.

One :class:`VehiclePipeline` per vehicle, fed events by the hub. It holds:

- the complementary filter (the default estimate) and the four gyro-only
  propagators (quaternion, DCM, MRP, 3-2-1 Euler), seeded from the filter once
  it has finished initialising (and the magnetic declination is known);
- planar and strapdown dead reckoning, compared with GPS in NED about the
  first good fix (home), with the GPS-outage drill;
- running error statistics and divergence/silence alerts.

Comparisons are made at IMU sample times: the autopilot's attitude is
interpolated (normalised linear interpolation of quaternions) between the two
reports around the sample, and simulator truth (SIM_STATE/SIMSTATE) arrives
right after the IMU sample it belongs to, as ArduPilot sends it.

A vehicle reboot (Reboot event) resets every estimator and starts a new
segment; statistics run across segments.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from mavkin import kinematics as k
from mavkin.events import (
    AttitudeReport,
    Event,
    GlobalPosition,
    GpsFix,
    Heartbeat,
    ImuSample,
    LinkStatus,
    Reboot,
    Speed,
    Truth,
)
from mavkin.kinematics.complementary import ComplementaryFilter, ComplementarySettings
from mavkin.kinematics.navigation import PlanarDeadReckoner, StrapdownNavigator, StrapdownSettings
from mavkin.kinematics.propagators import GyroPropagators
from mavkin.kinematics.scalar import attitude_to_quat, quat_to_attitude, turn_about_down
from mavkin.mavlink.messages import (
    MAV_TYPE_FIXED_WING,
    MAV_TYPE_GROUND_ROVER,
    MAV_TYPE_SURFACE_BOAT,
)
from mavkin.vehicle.compare import AlertSettings, DivergenceMonitor, ErrorStats, euler_error_deg
from mavkin.vehicle.updates import (
    AlertUpdate,
    AutopilotUpdate,
    DeclinationUpdate,
    ErrorUpdate,
    EstimateUpdate,
    EulerSingularUpdate,
    FilterReadyUpdate,
    GpsUpdate,
    LinkUpdate,
    PositionUpdate,
    RebootUpdate,
    StatusUpdate,
    TruthUpdate,
    Update,
)

IMU_PRIORITY = {"HIGHRES_IMU": 0, "RAW_IMU": 1, "SCALED_IMU": 2, "SCALED_IMU2": 3, "SCALED_IMU3": 4}
PROPAGATORS = ("quat", "dcm", "mrp", "euler321")


@dataclass
class PipelineSettings:
    """Everything a vehicle pipeline can be tuned with."""

    filter: ComplementarySettings = field(default_factory=ComplementarySettings)
    strapdown: StrapdownSettings = field(default_factory=StrapdownSettings)
    alerts: AlertSettings = field(default_factory=AlertSettings)
    align: str = "sensors"  # "sensors" (accelerometer + magnetometer) or "autopilot"
    declination_deg: float | None = None  # None: learnt from the autopilot's heading
    declination_learn_s: float = 10.0
    min_imu_rate_hz: float = 10.0  # below this gyro integration means nothing
    gps_outage: tuple[float, float] | None = None  # (start s, seconds) in session time
    record: bool = False  # keep time series (for analyze reports)
    publish_rate_hz: float = 50.0  # estimate, autopilot, error, truth updates (0: every sample)
    gps_fresh_s: float = 1.0
    speed_fresh_s: float = 2.0


def _nlerp(q0, q1, a: float):
    d = q0[0] * q1[0] + q0[1] * q1[1] + q0[2] * q1[2] + q0[3] * q1[3]
    s = -1.0 if d < 0 else 1.0
    q = [(1 - a) * q0[i] + a * s * q1[i] for i in range(4)]
    n = math.sqrt(sum(v * v for v in q))
    return [v / n for v in q]


def _angle_deg(q1, q2) -> float:
    """Angle (deg) of the rotation between two quaternions, sign-insensitive."""
    d = abs(q1[0] * q2[0] + q1[1] * q2[1] + q1[2] * q2[2] + q1[3] * q2[3])
    return math.degrees(2.0 * math.acos(min(1.0, d)))


class AngleStats:
    """RMS and max of an angle error (deg)."""

    def __init__(self) -> None:
        self.n = 0
        self.sq = 0.0
        self.max = 0.0

    def add(self, a: float) -> None:
        self.n += 1
        self.sq += a * a
        self.max = max(self.max, a)

    def summary(self) -> dict | None:
        if not self.n:
            return None
        return {
            "angle_rms_deg": round(math.sqrt(self.sq / self.n), 4),
            "angle_max_deg": round(self.max, 4),
            "samples": self.n,
        }


class _Dr:
    """Dead-reckoning error bookkeeping against GPS (m)."""

    def __init__(self) -> None:
        self.sq = 0.0
        self.n = 0
        self.max = 0.0
        self.final = None

    def add(self, e: float) -> None:
        self.sq += e * e
        self.n += 1
        self.max = max(self.max, e)
        self.final = e

    def summary(self, distance: float) -> dict | None:
        if not self.n:
            return None
        return {
            "rms_error_m": round(math.sqrt(self.sq / self.n), 3),
            "max_error_m": round(self.max, 3),
            "final_error_m": round(self.final, 3),
            "distance_m": round(distance, 2),
            "fixes": self.n,
        }


class VehiclePipeline:
    def __init__(self, sysid: int, settings: PipelineSettings | None = None) -> None:
        self.sysid = sysid
        self.s = settings or PipelineSettings()
        self.segment = 0
        self.segments: list[dict] = []
        self.reboots = 0
        self._session_base = 0.0
        self._seg_t0: float | None = None
        self._last_t_session = 0.0
        self._last_t_host: float | None = None
        self.vehicle_type: int | None = None
        self.link_state = "up"
        self.counts: dict[str, int] = {}
        # comparisons across segments
        self.own_vs_ap = ErrorStats()
        self.own_vs_truth = ErrorStats()
        self.ap_vs_truth = ErrorStats()
        self.gyro_vs_ap = {n: ErrorStats() for n in PROPAGATORS}
        self.gyro_vs_truth = {n: ErrorStats() for n in PROPAGATORS}
        # a plain accelerometer-tilt "filter", for reference
        self.accel_tilt_vs_truth = ErrorStats()
        self.angle_vs_truth = AngleStats()
        self.gyro_angle_vs_truth = {n: AngleStats() for n in PROPAGATORS}
        self.alerts = DivergenceMonitor(self.s.alerts)
        self.dr_planar = _Dr()
        self.dr_strapdown = _Dr()
        self.gps_distance = 0.0
        self.outage_result: dict | None = None
        self.series: dict[str, list] = {} if self.s.record else None
        if self.s.record:
            for key in (
                "t",
                "own",
                "ap",
                "truth_t",
                "truth",
                "own_at_truth",
                "ap_at_truth",
                "gyro_err",
                "dr_t",
                "dr_planar",
                "dr_strapdown",
                "gps_ned",
                "angle_t",
                "angle",
                "gyro_angle",
            ):
                self.series[key] = []
        self.home: tuple[float, float, float] | None = None
        self._table_declination: float | None = None
        self.euler_singular_events = 0
        self.imu_rate_hz = 0.0
        self._reset_estimators()

    # ------------------------------------------------------------ plumbing

    def _reset_estimators(self) -> None:
        s = self.s
        fs = ComplementarySettings(**vars(s.filter))
        if s.declination_deg is not None:
            fs.declination = math.radians(s.declination_deg)
        if self.vehicle_type not in (
            MAV_TYPE_FIXED_WING,
            MAV_TYPE_GROUND_ROVER,
            MAV_TYPE_SURFACE_BOAT,
        ):
            fs.use_gps_course = False  # multirotors and subs need not move nose-first
        self.filter = ComplementaryFilter(fs)
        self.props: GyroPropagators | None = None
        self.planar = PlanarDeadReckoner()
        self.strap = StrapdownNavigator(s.strapdown)
        self.declination_source = "given" if s.declination_deg is not None else None
        if self.declination_source is None and self._table_declination is not None:
            fs.declination = self._table_declination  # known from an earlier segment's home
            self.declination_source = "magnetic model at home"
        self._decl_sum = 0.0
        self._decl_n = 0
        self._decl_t0: float | None = None
        self._imu_source: str | None = None
        self._imu_instance: int | None = None
        self._t_imu: float | None = None
        self._imu_dt = 0.0
        self._last_gyro = (0.0, 0.0, 0.0)
        self._last_accel = (0.0, 0.0, -k.STANDARD_GRAVITY)
        self._ap_prev: tuple[float, list[float]] | None = None
        self._ap_last_t: float | None = None
        self._ap_compared_t: float | None = None
        self._have_euler_stream = False
        self._pending_truth: deque = deque(maxlen=64)
        self._truth_wait: deque = deque(maxlen=64)
        self._gps_last: GpsFix | None = None
        self._gps_acc: tuple[float, float, float] | None = None
        self._gps_last_t: float | None = None
        self._gps_fix_key = None
        self._gps_ned_last: tuple[float, float, float] | None = None
        self._speed: Speed | None = None
        self._climb_hist: deque = deque(maxlen=64)
        self._next_publish = -1e9
        self._last_publish_truth = -1e9
        self._last_publish_cmp = -1e9  # comparisons are decimated on their own clock
        self._last_status = -1e9
        self._outage_track: list[tuple[float, float, float]] = []
        self.own_euler: tuple[float, float, float] | None = None
        self.autopilot: AttitudeReport | None = None
        self.truth: Truth | None = None
        self.global_position: GlobalPosition | None = None

    def _session_time(self, ev: Event) -> float:
        if self._seg_t0 is None:
            self._seg_t0 = ev.t
            self.segments.append(
                {"segment": self.segment, "start_s": round(self._session_base, 3), "end_s": None}
            )
        ts = self._session_base + (ev.t - self._seg_t0)
        if ts > self._last_t_session:
            self._last_t_session = ts
        return ts

    def session_time(self) -> float:
        """Seconds since this vehicle's first message, across reboots (segments)."""
        return self._last_t_session

    @property
    def t_imu(self) -> float | None:
        """Vehicle time (s) of the last IMU sample used."""
        return self._t_imu

    @property
    def imu_source(self) -> str | None:
        """The IMU message feeding the estimators (e.g. RAW_IMU)."""
        return self._imu_source

    @property
    def last_gps(self) -> GpsFix | None:
        """The last new GPS fix used (not one hidden by a GPS-outage drill)."""
        return self._gps_last

    # ---------------------------------------------------------------- input

    def handle(self, ev: Event) -> list[Update]:
        name = type(ev).__name__
        self.counts[name] = self.counts.get(name, 0) + 1
        if isinstance(ev, ImuSample):
            return self._imu(ev)
        if isinstance(ev, AttitudeReport):
            return self._attitude(ev)
        if isinstance(ev, Truth):
            return self._truth(ev)
        if isinstance(ev, GpsFix):
            return self._gps(ev)
        if isinstance(ev, Speed):
            self._speed = ev
            self._climb_hist.append((ev.t, ev.climb))
            return []
        if isinstance(ev, GlobalPosition):
            self.global_position = ev
            return []
        if isinstance(ev, Reboot):
            return self._reboot(ev)
        if isinstance(ev, Heartbeat):
            if ev.vehicle_type != self.vehicle_type:
                self.vehicle_type = ev.vehicle_type
                if self.filter.t is None:
                    self._reset_estimators()
            return []
        if isinstance(ev, LinkStatus):
            self.link_state = ev.state
            return [LinkUpdate(self._t_imu, ev.t_host, ev.state, ev.detail)]
        return []

    def _reboot(self, ev: Reboot) -> list[Update]:
        end = self._last_t_session
        if self.segments:
            self.segments[-1]["end_s"] = round(end, 3)
        gap = 0.0
        if self._last_t_host is not None:
            gap = max(0.0, ev.t_host - self._last_t_host)
        self._session_base = end + gap
        self._seg_t0 = None
        self.segment += 1
        self.reboots += 1
        self._reset_estimators()
        return [RebootUpdate(ev.t, ev.t_host, self.segment, ev.t_before)]

    # ------------------------------------------------------------------ IMU

    def _imu(self, ev: ImuSample) -> list[Update]:
        src = ev.source
        cur = self._imu_source
        if cur is None or IMU_PRIORITY.get(src, 9) < IMU_PRIORITY.get(cur, 9):
            self._imu_source = cur = src
        if src != cur:
            return []
        if self._imu_instance is None:
            self._imu_instance = ev.instance
        elif ev.instance != self._imu_instance:
            return []  # one IMU feeds the estimators
        ts = self._session_time(ev)
        self._last_t_host = ev.t_host
        dt = 0.0 if self._t_imu is None else ev.t - self._t_imu
        if self._t_imu is not None:
            if dt > 0:
                self._imu_dt = (
                    dt if self._imu_dt == 0 else self._imu_dt + 0.05 * (dt - self._imu_dt)
                )
                self.imu_rate_hz = 1.0 / self._imu_dt
        self._t_imu = ev.t
        self._last_gyro = ev.gyro
        self._last_accel = ev.accel
        vel = acc = None
        if (
            self._gps_last is not None
            and ev.t - self._gps_last_t <= self.s.gps_fresh_s
            and not self._hidden(ts)
        ):
            v = self._gps_last.vel_ned
            if v is not None:
                vel = (v[0], v[1], v[2] if v[2] is not None else 0.0)
                acc = self._gps_acc
        f = self.filter
        was_init = f.diag.initialising or not f.diag.aligned
        f.update(ev.t, ev.gyro, ev.accel, ev.mag, vel, acc)
        out: list[Update] = []
        if not f.diag.aligned:
            return out
        q = f.q
        # seed the gyro-only propagators once the filter has settled and the heading is known
        if self.props is None:
            if not f.diag.initialising and (self.declination_source is not None or ev.mag is None):
                self.props = GyroPropagators(q)
        else:
            # the actual interval of this sample (the propagators skip dt <= 0)
            self.props.step(ev.gyro[0], ev.gyro[1], ev.gyro[2], dt)
            if (
                self.props.euler.singular
                and self.props.euler.singular_events > self.euler_singular_events
            ):
                self.euler_singular_events = self.props.euler.singular_events
                pitch = round(math.degrees(quat_to_attitude(*q)[1]), 2)
                out.append(EulerSingularUpdate(ev.t, ev.t_host, pitch))
        prev_yaw = self.own_euler[2] if self.own_euler is not None else None
        self.own_euler = quat_to_attitude(*q)
        if self._truth_wait:
            self._score_waiting_truth(ev.t)
        if was_init and not f.diag.initialising:
            out.append(FilterReadyUpdate(ev.t, ev.t_host))
        # dead reckoning
        if not self.planar.started and self._gps_ned_last is not None:
            n, e, d = self._gps_ned_last
            self.planar.restart(n, e, ev.t)
        u = self._forward_speed(ev.t)
        if u is not None:
            # heading rate in the navigation frame over this step (not the body z rate)
            yaw = self.own_euler[2]
            rate = (
                math.remainder(yaw - prev_yaw, 2 * math.pi) / dt
                if prev_yaw is not None and dt > 0
                else 0.0
            )
            self.planar.step(ev.t, yaw, u, 0.0, rate)
        self.strap.step(ev.t, q, ev.accel)
        # silence of the autopilot's attitude while IMU flows
        if self._ap_last_t is not None and ev.t - self._ap_last_t > self.s.alerts.silence_s:
            a = self.alerts.raise_silence(
                "autopilot_attitude_missing", ts, ts - (ev.t - self._ap_last_t)
            )
            if a:
                out.append(self._alert_update(a))
        if self._publish_due(ts):
            out.append(self.estimate_update(ev))
        if ts - self._last_status >= 1.0:
            self._last_status = ts
            out.append(self.status_update())
        return out

    def _publish_due(self, ts: float) -> bool:
        """Decimation of the estimate updates to ``publish_rate_hz`` (0: every sample)."""
        rate = self.s.publish_rate_hz
        if rate <= 0:
            return True
        period = 1.0 / rate
        # on a grid (with room for rounding), so that 200 Hz IMU gives exactly 50 Hz, never 40
        if ts < self._next_publish - 1e-4 * period:
            return False
        self._next_publish += period
        if self._next_publish <= ts:  # the first one, or after a gap: restart the grid
            self._next_publish = ts + period
        return True

    def _climb_at(self, t: float) -> float:
        """VFR_HUD climb rate (m/s, up) interpolated at vehicle time ``t``."""
        h = self._climb_hist
        prev = None
        for ti, c in reversed(h):
            if ti <= t:
                if prev is None or prev[0] == ti:
                    return c
                a = (t - ti) / (prev[0] - ti)
                return c + a * (prev[1] - c)
            prev = (ti, c)
        return h[0][1] if h else 0.0

    def _forward_speed(self, t: float) -> float | None:
        sp = self._speed
        if sp is not None and t - sp.t <= self.s.speed_fresh_s:
            return sp.ground_speed
        g = self._gps_last
        if (
            g is not None
            and g.ground_speed is not None
            and t - self._gps_last_t <= self.s.speed_fresh_s
        ):
            return g.ground_speed
        return None

    # ------------------------------------------------------------- attitude

    def _attitude(self, ev: AttitudeReport) -> list[Update]:
        if ev.source == "ATTITUDE":
            self._have_euler_stream = True
        elif self._have_euler_stream:
            return []  # ATTITUDE is the reference when both come; the quaternion is a copy
        ts = self._session_time(ev)
        self._last_t_host = ev.t_host
        q_ap = list(ev.q) if ev.q is not None else attitude_to_quat(ev.roll, ev.pitch, ev.yaw)
        self.autopilot = ev
        out: list[Update] = []
        a = (
            self.alerts.clear_silence("autopilot_attitude_missing", ts)
            if "autopilot_attitude_missing" in self.alerts.active
            else None
        )
        if a:
            out.append(self._alert_update(a))
        if self._t_imu is not None and ev.t - self._t_imu > self.s.alerts.silence_s:
            a = self.alerts.raise_silence("imu_missing", ts, ts - (ev.t - self._t_imu))
            if a:
                out.append(self._alert_update(a))
        elif "imu_missing" in self.alerts.active:
            a = self.alerts.clear_silence("imu_missing", ts)
            if a:
                out.append(self._alert_update(a))
        self._ap_last_t = ev.t
        f = self.filter
        if not f.diag.aligned and self.s.align == "autopilot":
            f.align(q_ap, self._t_imu)
            self.declination_source = self.declination_source or "autopilot alignment"
        prev = self._ap_prev
        self._ap_prev = (ev.t, q_ap)
        if prev is None or ev.t - prev[0] > 1.0 or ev.t <= prev[0]:
            return out
        # autopilot vs truth for truth samples bracketed by this report and the last
        while self._pending_truth and self._pending_truth[0][0] <= ev.t:
            tt, ts_t, truth_e = self._pending_truth.popleft()
            if tt >= prev[0]:
                qa = _nlerp(prev[1], q_ap, (tt - prev[0]) / (ev.t - prev[0]))
                err = euler_error_deg(quat_to_attitude(*qa), truth_e)
                self.ap_vs_truth.add(ts_t, err)
                if self.series is not None:
                    self.series["ap_at_truth"].append((ts_t, *quat_to_attitude(*qa)))
        ti = self._t_imu
        if (
            ti is None
            or not (prev[0] <= ti <= ev.t)
            or ti == self._ap_compared_t
            or not f.diag.aligned
        ):
            return out
        self._ap_compared_t = ti
        qa = _nlerp(prev[1], q_ap, (ti - prev[0]) / (ev.t - prev[0]))
        ap_e = quat_to_attitude(*qa)
        # heading reference: learn the declination from the autopilot when nobody gave it
        if self.declination_source is None and not f.diag.initialising:
            if self._decl_t0 is None:
                self._decl_t0 = ti
            self._decl_sum += math.remainder(ap_e[2] - self.own_euler[2], 2 * math.pi)
            self._decl_n += 1
            if ti - self._decl_t0 >= self.s.declination_learn_s:
                delta = self._decl_sum / self._decl_n
                f.settings.declination += delta
                f.q = turn_about_down(f.q, delta)
                self.own_euler = quat_to_attitude(*f.q)
                self.declination_source = "autopilot heading"
                decl = round(math.degrees(f.settings.declination), 3)
                out.append(DeclinationUpdate(ti, ev.t_host, decl, self.declination_source))
            return out
        own = self.own_euler
        err = euler_error_deg(own, ap_e)
        ts_i = self._session_time_of(ti)
        self.own_vs_ap.add(ts_i, err)
        if self.attitude_validity() is None:  # an alert on a meaningless estimate is noise
            for state, alert in self.alerts.update(ts_i, err):
                out.append(self._alert_update((state, alert)))
        gyro_errs = {}
        if self.props is not None:
            for name, qg in self.props.quats().items():
                if qg is not None:
                    gyro_errs[name] = euler_error_deg(quat_to_attitude(*qg), ap_e)
                    self.gyro_vs_ap[name].add(ts_i, gyro_errs[name])
        if self.series is not None:
            self.series["t"].append(ts_i)
            self.series["own"].append(own)
            self.series["ap"].append(ap_e)
            if self.props is not None:
                self.series["gyro_err"].append((ts_i, *(gyro_errs.get(n) for n in PROPAGATORS)))
        rate = self.s.publish_rate_hz
        if rate <= 0 or ts_i - self._last_publish_cmp >= 0.999 / rate:
            self._last_publish_cmp = ts_i
            out.append(ErrorUpdate(ti, ev.t_host, ts_i, err[0], err[1], err[2]))
            out.append(AutopilotUpdate(ti, ev.t_host, tuple(qa), *ap_e))
        return out

    def _session_time_of(self, t: float) -> float:
        return self._session_base + (t - self._seg_t0) if self._seg_t0 is not None else 0.0

    # ---------------------------------------------------------------- truth

    def _truth(self, ev: Truth) -> list[Update]:
        ts = self._session_time(ev)
        self.truth = ev
        truth_e = (ev.roll, ev.pitch, ev.yaw)
        self._pending_truth.append((ev.t, ts, truth_e))
        q_true = list(ev.q) if ev.q is not None else attitude_to_quat(*truth_e)
        out: list[Update] = []
        rate = self.s.publish_rate_hz
        if rate <= 0 or ts - self._last_publish_truth >= 0.999 / rate:
            self._last_publish_truth = ts
            s = -1.0 if q_true[0] < 0 else 1.0
            qc = (s * q_true[0], s * q_true[1], s * q_true[2], s * q_true[3])
            out.append(TruthUpdate(ev.t, ev.t_host, qc, *truth_e))
        f = self.filter
        if self._t_imu is None or not f.diag.aligned or f.diag.initialising:
            return out
        if self.declination_source is None and f.diag.heading_source == "mag":
            return out  # yaw not referenced yet
        if ev.t <= self._t_imu + 1e-3:
            self._score_truth(ts, truth_e, q_true, f.q, self.props.quats() if self.props else {})
        else:
            # truth between IMU samples (no time field: paired by stream order):
            # score it once the next sample brackets it
            self._truth_wait.append(
                (
                    ev.t,
                    ts,
                    truth_e,
                    q_true,
                    self._t_imu,
                    list(f.q),
                    self.props.quats() if self.props else {},
                )
            )
        return out

    def _score_waiting_truth(self, t_imu: float) -> None:
        while self._truth_wait and self._truth_wait[0][0] <= t_imu:
            tt, ts, truth_e, q_true, t0, q0, props0 = self._truth_wait.popleft()
            a = (tt - t0) / (t_imu - t0) if t_imu > t0 else 1.0
            props = {}
            if self.props is not None:
                for name, q1 in self.props.quats().items():
                    p0 = props0.get(name)
                    props[name] = _nlerp(p0, q1, a) if p0 is not None and q1 is not None else None
            self._score_truth(ts, truth_e, q_true, _nlerp(q0, self.filter.q, a), props)

    def _score_truth(self, ts: float, truth_e, q_true, own_q, props_q) -> None:
        own_e = quat_to_attitude(*own_q)
        self.own_vs_truth.add(ts, euler_error_deg(own_e, truth_e))
        # the reference a plain accelerometer-tilt filter would give (no gyro at all)
        ax, ay, az = self._last_accel
        tilt = (math.atan2(-ay, -az), math.atan2(ax, math.hypot(ay, az)), truth_e[2])
        self.accel_tilt_vs_truth.add(ts, euler_error_deg(tilt, truth_e))
        # Euler errors mean little near pitch +-90 deg: the rotation angle always does
        angle = _angle_deg(own_q, q_true)
        self.angle_vs_truth.add(angle)
        angles = {}
        for name, qg in props_q.items():
            if qg is not None:
                self.gyro_vs_truth[name].add(ts, euler_error_deg(quat_to_attitude(*qg), truth_e))
                angles[name] = _angle_deg(qg, q_true)
                self.gyro_angle_vs_truth[name].add(angles[name])
        if self.series is not None:
            self.series["angle_t"].append(ts)
            self.series["angle"].append(angle)
            self.series["gyro_angle"].append(angles)
            self.series["truth_t"].append(ts)
            self.series["truth"].append(truth_e)
            self.series["own_at_truth"].append(own_e)

    # ------------------------------------------------------------------ GPS

    def _hidden(self, ts: float) -> bool:
        o = self.s.gps_outage
        return o is not None and o[0] <= ts < o[0] + o[1]

    def _gps(self, ev: GpsFix) -> list[Update]:
        if ev.fix_type < 3:
            return []
        key = (ev.lat, ev.lon, ev.alt, ev.ground_speed)
        if key == self._gps_fix_key:
            return []  # the same fix repeated (GPS_RAW_INT is sent faster than fixes come)
        self._gps_fix_key = key
        ts = self._session_time(ev)
        if self.home is None:
            self.home = (ev.lat, ev.lon, ev.alt)
            self._declination_from_table(ev)
        ned = tuple(float(v) for v in k.geodetic_to_ned(ev.lat, ev.lon, ev.alt, *self.home))
        prev = self._gps_ned_last
        if prev is not None:
            self.gps_distance += math.hypot(ned[0] - prev[0], ned[1] - prev[1])
        self._gps_ned_last = ned
        out: list[Update] = [
            GpsUpdate(
                ev.t, ev.t_host, math.degrees(ev.lat), math.degrees(ev.lon), ev.alt, ned,
                ev.vel_ned, ev.fix_type, ev.satellites,
            )
        ]  # fmt: skip
        hidden = self._hidden(ts)
        o = self.s.gps_outage
        if hidden:
            self._outage_track.append((ts, ned[0], ned[1]))
            out.append(self._position_update(ev, outage=True))
            return out
        if o is not None and self._outage_track and self.outage_result is None:
            # the drill just ended: score the free-running DR against the hidden GPS at its end
            track = self._outage_track
            dist = sum(
                math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(track, track[1:], strict=False)
            )
            err = (
                math.hypot(self.planar.x - ned[0], self.planar.y - ned[1])
                if self.planar.started
                else None
            )
            serr = (
                math.hypot(self.strap.p[0] - ned[0], self.strap.p[1] - ned[1])
                if self.strap.started
                else None
            )
            self.outage_result = {
                "start_s": o[0], "seconds": o[1],
                "error_m": None if err is None else round(err, 3),
                "distance_m": round(dist + math.hypot(ned[0] - track[-1][1], ned[1] - track[-1][2]), 2),
                "strapdown_error_m": None if serr is None else round(serr, 3),
            }  # fmt: skip
        v = ev.vel_ned
        last = self._gps_last
        if (
            v is not None
            and last is not None
            and last.vel_ned is not None
            and 0 < ev.t - self._gps_last_t <= 1.0
        ):
            # kinematic acceleration from successive GPS velocities (down: 0 when unknown)
            dt = ev.t - self._gps_last_t
            lv = last.vel_ned
            ad = (v[2] - lv[2]) / dt if v[2] is not None and lv[2] is not None else 0.0
            self._gps_acc = ((v[0] - lv[0]) / dt, (v[1] - lv[1]) / dt, ad)
        else:
            self._gps_acc = None
        self._gps_last = ev
        self._gps_last_t = ev.t
        if v is not None:
            if (
                v[2] is None
                and self._speed is not None
                and ev.t - self._speed.t <= self.s.speed_fresh_s
            ):
                # GPS_RAW_INT has no vertical velocity: take the autopilot's climb
                # rate at the time the fix describes (it lags by the GPS delay)
                delay = self.filter.diag.gps_delay or 0.0
                v = (v[0], v[1], -self._climb_at(ev.t - delay))
            self.filter.gps_velocity(ev.t, v)
        # score, then restart / correct
        if self.planar.started:
            self.dr_planar.add(math.hypot(self.planar.x - ned[0], self.planar.y - ned[1]))
        if self.strap.started:
            self.dr_strapdown.add(math.hypot(self.strap.p[0] - ned[0], self.strap.p[1] - ned[1]))
        if self.series is not None:
            self.series["dr_t"].append(ts)
            self.series["gps_ned"].append(ned)
            self.series["dr_planar"].append(
                (self.planar.x, self.planar.y) if self.planar.started else None
            )
            self.series["dr_strapdown"].append(tuple(self.strap.p) if self.strap.started else None)
        self.planar.restart(ned[0], ned[1], ev.t)
        v = ev.vel_ned
        vfix = None if v is None else (v[0], v[1], v[2] if v[2] is not None else self.strap.v[2])
        if not self.strap.started:
            self.strap.start(ned, vfix or (0.0, 0.0, 0.0), self._t_imu or ev.t)
        else:
            self.strap.correct(ned, vfix, 0.0)
        out.append(self._position_update(ev, outage=False))
        return out

    def _position_update(self, ev: GpsFix, outage: bool) -> PositionUpdate:
        return PositionUpdate(
            ev.t, ev.t_host, (self.planar.x, self.planar.y), tuple(self.strap.p), outage
        )

    def _declination_from_table(self, ev: GpsFix) -> None:
        """Magnetic declination at home from the world magnetic model tables that
        pymavlink shares with ArduPilot, unless the user gave one."""
        if self.declination_source == "given":
            return
        try:
            from pymavlink.mavextra import get_mag_field_ef

            field = get_mag_field_ef(math.degrees(ev.lat), math.degrees(ev.lon))
        except Exception:  # outside the tables or an older pymavlink: keep learning
            field = None
        if not field:
            return
        f = self.filter
        new = self._table_declination = math.radians(field[0])
        delta = new - f.settings.declination
        f.settings.declination = new
        if f.diag.aligned and f.diag.heading_source == "mag":
            f.q = turn_about_down(f.q, delta)
            self.own_euler = quat_to_attitude(*f.q)
            if self.props is not None:  # their seed had the old heading reference
                self.props = None
        self.declination_source = "magnetic model at home"

    # -------------------------------------------------------------- outputs

    def _alert_update(self, a) -> AlertUpdate:
        state, alert = a
        return AlertUpdate(self._t_imu, self._last_t_host, state, alert)

    def estimate_update(self, ev: ImuSample) -> EstimateUpdate:
        f = self.filter
        r, p, y = self.own_euler
        return EstimateUpdate(
            ev.t, ev.t_host, tuple(f.q), r, p, y, ev.gyro, tuple(f.bias),
            f.diag.accel_ignored, f.diag.heading_source,
        )  # fmt: skip

    def attitude_validity(self) -> str | None:
        """None when the attitude comparison means something, else the reason."""
        if self._imu_source is None:
            return "no IMU messages (RAW_IMU, SCALED_IMU*, HIGHRES_IMU) from the autopilot"
        if self.imu_rate_hz and self.imu_rate_hz < self.s.min_imu_rate_hz:
            return (
                f"{self._imu_source} arrives at {self.imu_rate_hz:.1f} Hz, below {self.s.min_imu_rate_hz:g} Hz: "
                "integrating the gyro at that rate means nothing (ask the autopilot for a higher rate)"
            )
        return None

    def status_update(self) -> StatusUpdate:
        return StatusUpdate(self._t_imu, self._last_t_host, self.status())

    def status(self) -> dict:
        f = self.filter
        props = None
        if self.props is not None:
            props = {
                "euler321_singular": self.props.euler.singular,
                "euler321_singular_events": self.props.euler.singular_events,
                "euler321_reinits": self.props.euler.reinits,
                "mrp_switches": self.props.mrp.switches,
            }
        return {
            "t": self._t_imu, "segment": self.segment, "reboots": self.reboots,
            "link": self.link_state, "imu_source": self._imu_source, "imu_rate_hz": round(self.imu_rate_hz, 2),
            "attitude_valid": self.attitude_validity() is None, "reason": self.attitude_validity(),
            "filter": {
                "aligned": f.diag.aligned, "initialising": f.diag.initialising,
                "accel_ignored": f.diag.accel_ignored, "accel_ignored_count": f.diag.accel_ignored_count,
                "heading_source": f.diag.heading_source, "error_angle_deg": round(math.degrees(f.diag.error_angle), 4),
                "bias_dps": [round(math.degrees(b), 4) for b in f.bias], "long_gaps": f.diag.long_gaps,
                "declination_deg": round(math.degrees(f.settings.declination), 3), "declination_source": self.declination_source,
                "gps_delay_s": f.diag.gps_delay,
            },
            "propagators": props,
            "alerts_active": list(self.alerts.active.values()),
        }  # fmt: skip

"""The per-vehicle pipeline: our own attitude and dead reckoning, compared with the
autopilot and with truth, and the divergence alarms.

One :class:`VehiclePipeline` per vehicle, fed events by the hub. It
coordinates small parts, each with one job:

- :class:`~mavkin.vehicle.clock.SegmentClock`: session time across reboots;
- :class:`~mavkin.vehicle.imu.ImuSelector`: which IMU stream feeds us, its rate;
- :class:`~mavkin.vehicle.accels.AccelChoice`: a spare IMU's accelerometer as the tilt
  reference while ours reads far from g and the spare does not;
- the complementary filter (our estimate) and the four gyro-only propagators
  (quaternion, DCM, MRP, 3-2-1 Euler), seeded from the filter once it has
  finished initialising and the heading reference is known;
- :class:`~mavkin.vehicle.heading.HeadingReference`: the magnetic declination;
- :class:`~mavkin.vehicle.gps.GpsTrack` and
  :class:`~mavkin.vehicle.deadreckoning.DeadReckoningMonitor`: GPS about home,
  planar and strapdown dead reckoning scored against it, the outage drill;
- :class:`~mavkin.vehicle.order.StreamOrder`: stale (duplicated, reordered) samples out;
- :class:`~mavkin.vehicle.autopilot.AutopilotComparator`,
  :class:`~mavkin.vehicle.onboard.OnboardDcm` (the autopilot's second estimator) and
  :class:`~mavkin.vehicle.truth.TruthScorer`: the comparisons, whole and over the
  :class:`~mavkin.vehicle.compare.SettledWindow`;
- the divergence monitor and :class:`~mavkin.vehicle.silence.SilenceWatch`;
- a :class:`~mavkin.vehicle.series.SeriesRecorder` when ``record`` is set.

Comparisons are made at IMU sample times. A vehicle reboot (Reboot event)
resets every estimator and starts a new segment; statistics run across
segments. :meth:`VehiclePipeline.handle` returns typed updates
(:mod:`mavkin.vehicle.updates`) for the hub's subscribers.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable

from mavkin.events import (
    AUTOPILOT_REPORTS,
    ONBOARD_DCM,
    AttitudeReport,
    Event,
    GlobalPosition,
    GpsFix,
    Heartbeat,
    ImuSample,
    LinkStatus,
    LinkWarning,
    Reboot,
    Speed,
    Truth,
)
from mavkin.kinematics.complementary import ComplementarySettings
from mavkin.kinematics.complementary_compiled import complementary_filter
from mavkin.kinematics.propagators import (
    CompiledGyroPropagators,
    GyroPropagators,
    gyro_propagators,
)
from mavkin.kinematics.scalar import quat_to_attitude
from mavkin.mavlink.messages import (
    MAV_TYPE_FIXED_WING,
    MAV_TYPE_GROUND_ROVER,
    MAV_TYPE_SURFACE_BOAT,
)
from mavkin.mavlink.quirks import quirks_for
from mavkin.vehicle.accels import AccelChoice
from mavkin.vehicle.autopilot import AutopilotComparator
from mavkin.vehicle.clock import SegmentClock
from mavkin.vehicle.compare import SettledWindow
from mavkin.vehicle.deadreckoning import DeadReckoningMonitor
from mavkin.vehicle.diagnosis import diagnose
from mavkin.vehicle.divergence import DivergenceMonitor
from mavkin.vehicle.evidence import TURNING_RAD_S, Evidence
from mavkin.vehicle.gps import GpsTrack
from mavkin.vehicle.heading import ALIGNED, HeadingReference
from mavkin.vehicle.imu import ImuSelector
from mavkin.vehicle.onboard import OnboardDcm
from mavkin.vehicle.order import StreamOrder
from mavkin.vehicle.series import SeriesRecorder
from mavkin.vehicle.settings import PipelineSettings
from mavkin.vehicle.silence import GPS_IMPOSSIBLE, IMU_MISSING, SilenceWatch
from mavkin.vehicle.status import vehicle_metrics, vehicle_status
from mavkin.vehicle.truth import PROPAGATORS, TruthScorer
from mavkin.vehicle.updates import (
    AlertUpdate,
    AutopilotMessageUpdate,
    AutopilotUpdate,
    Decimator,
    ErrorUpdate,
    EstimateUpdate,
    EulerSingularUpdate,
    FilterReadyUpdate,
    GpsUpdate,
    LinkUpdate,
    Muted,
    RebootUpdate,
    StatusUpdate,
    TruthUpdate,
    Update,
)

__all__ = ["PROPAGATORS", "PipelineSettings", "VehiclePipeline"]

# vehicles that move nose-first, so that the GPS course is a heading reference
NOSE_FIRST = (MAV_TYPE_FIXED_WING, MAV_TYPE_GROUND_ROVER, MAV_TYPE_SURFACE_BOAT)


def _nothing(ev: Event) -> list[Update]:
    return []


class VehiclePipeline:
    def __init__(
        self,
        sysid: int,
        settings: PipelineSettings | None = None,
        link_report: Callable[[], dict] | None = None,
    ) -> None:
        """``link_report()``, if given, describes the vehicle's link for the 1 Hz status
        (rates, frames lost, bad frames: what ingestion counted)."""
        self.sysid = sysid
        self._link_report = link_report
        self.s = s = settings or PipelineSettings()
        self.vehicle_type: int | None = None
        self.link_state = "up"
        self._counts: dict[type, int] = {}  # events handled, by type
        self._on: dict[type, Callable[[Event], list[Update]]] = {}  # handle()'s, by type
        self.order = StreamOrder()
        self.euler_singular_events = 0
        self.series = SeriesRecorder() if s.record else None
        self.clock = SegmentClock()
        self.imu = ImuSelector()
        self.accels = AccelChoice()  # a spare IMU's accelerometer, when ours goes wrong
        # (session time s, spare in use or None, our IMU's mean |f| in g) at each change
        self.accel_changes: deque = deque(maxlen=64)
        self.heading = HeadingReference(s.declination_deg, s.declination_learn_s)
        self.gps = GpsTrack()
        self.settled = SettledWindow()
        self.dr = DeadReckoningMonitor(s.strapdown, s.gps_outage, self.series, self.settled)
        self.vs_autopilot = AutopilotComparator(self.settled, s.batch, keep=s.record)
        self.onboard = OnboardDcm(self.settled, s.batch)  # AHRS2: the autopilot's second estimator
        self.vs_truth = TruthScorer(self.series, self.settled, s.batch)
        self.alerts = DivergenceMonitor(s.alerts)
        self.silence = SilenceWatch(self.alerts, s.alerts.silence_s, s.alerts.gps_silence_s)
        self.evidence = Evidence()  # the autopilot's messages and health, for the diagnosis
        self.alerts.explain = self._explain
        self.global_position: GlobalPosition | None = None
        self._reset_estimators()

    def _reset_estimators(self) -> None:
        s = self.s
        fs = ComplementarySettings(**vars(s.filter))
        self.heading.reset()
        self.heading.configure(fs)
        if self.vehicle_type not in NOSE_FIRST:
            fs.use_gps_course = False  # multirotors and subs need not move nose-first
        self.filter = complementary_filter(fs)
        self.props: GyroPropagators | CompiledGyroPropagators | None = None
        self.own_euler: tuple[float, float, float] | None = None
        if self.accels.source is not None:  # a restart goes back to our own accelerometer
            self.accel_changes.append((self.clock.now, None, self.accels.own_norm_g))
        for part in (
            self.imu, self.accels, self.gps, self.dr, self.vs_autopilot, self.onboard,
            self.vs_truth, self.silence,
        ):  # fmt: skip
            part.reset()
        # a batch sends no states: estimates, comparisons and truth updates are not made
        states = Muted if s.batch else (lambda: Decimator(s.publish_rate_hz))
        self._estimates = states()
        self._comparisons = states()
        self._truths = states()
        self._last_status = -1e9
        self.status_due = False  # the 1 Hz status fell due (the hub makes it)

    # ------------------------------------------------------- read-only views

    def session_time(self) -> float:
        """Seconds since this vehicle's first message, across reboots (segments)."""
        return self.clock.now

    @property
    def t_imu(self) -> float | None:
        """Vehicle time (s) of the last IMU sample used."""
        return self.imu.t

    @property
    def imu_source(self) -> str | None:
        """The IMU message feeding the estimators (e.g. RAW_IMU)."""
        return self.imu.source

    @property
    def imu_rate_hz(self) -> float:
        return self.imu.rate_hz

    @property
    def last_gps(self) -> GpsFix | None:
        """The last new GPS fix used (not one hidden by a GPS-outage drill)."""
        return self.gps.last

    @property
    def autopilot(self) -> AttitudeReport | None:
        """The autopilot's latest attitude report (the stream we compare with)."""
        return self.vs_autopilot.latest

    @property
    def truth(self) -> Truth | None:
        return self.vs_truth.latest

    @property
    def segment(self) -> int:
        return self.clock.segment

    @property
    def reboots(self) -> int:
        return self.clock.reboots

    @property
    def segments(self):
        return self.clock.segments

    @property
    def declination_source(self) -> str | None:
        return self.heading.source

    # -------------------------------------------------------------- actions

    def realign(self) -> str:
        """Restart our estimators from the sensors, as at start-up (statistics keep running)."""
        self._reset_estimators()
        return f"vehicle {self.sysid}: our filter restarts alignment at the next IMU sample"

    def gps_outage(self, seconds: float) -> str:
        """A dead-reckoning drill: hide GPS from our estimators for ``seconds`` from now."""
        start = self.clock.now
        self.dr.drill(start, seconds)
        return (
            f"vehicle {self.sysid}: GPS hidden from {start:.1f} s for {seconds:g} s of session "
            "time; the dead-reckoning error at its end is in metrics.dead_reckoning.outage"
        )

    # ---------------------------------------------------------------- input

    @property
    def counts(self) -> dict[str, int]:
        """Events handled, by type name."""
        return {cls.__name__: n for cls, n in self._counts.items()}

    def handle(self, ev: Event) -> list[Update]:
        cls = type(ev)
        self._counts[cls] = self._counts.get(cls, 0) + 1
        on = self._on.get(cls)
        if on is None:  # found once a type: per event, a dict lookup is all it costs
            on = self._on[cls] = self._handler_of(cls)
        return on(ev)

    def _handler_of(self, cls: type) -> Callable[[Event], list[Update]]:
        for types, on in (
            (ImuSample, self._on_imu), (AttitudeReport, self._on_attitude),
            (Truth, self._on_truth), (GpsFix, self._gps), (AUTOPILOT_REPORTS, self._on_report),
            (Speed, self._on_speed), (GlobalPosition, self._on_global_position),
            (Reboot, self._on_reboot), (Heartbeat, self._on_heartbeat),
            (LinkStatus, self._on_link), (LinkWarning, self._on_link_warning),
        ):  # fmt: skip
            if issubclass(cls, types):
                return on
        return _nothing

    # the three streams at the IMU's rate (most of a log's events), stale samples out
    def _on_imu(self, ev: ImuSample) -> list[Update]:
        if not self.order.fresh(("ImuSample", ev.source, ev.instance), ev.t):
            return []
        return self._imu(ev)

    def _on_attitude(self, ev: AttitudeReport) -> list[Update]:
        if not self.order.fresh(("AttitudeReport", ev.source, 0), ev.t):
            return []
        return self._onboard(ev) if ev.source in ONBOARD_DCM else self._attitude(ev)

    def _on_truth(self, ev: Truth) -> list[Update]:
        if not self.order.fresh(("Truth", ev.source, 0), ev.t):
            return []
        return self._truth(ev)

    def _on_report(self, ev: Event) -> list[Update]:
        # reports carry no time of their own: they must not open the session clock
        m = self.evidence.take(ev, max(0.0, self.clock.at(ev.t)))
        return [] if m is None else [AutopilotMessageUpdate(ev.t, ev.t_host, **m.as_dict())]

    def _on_speed(self, ev: Speed) -> list[Update]:
        self.gps.take_speed(ev)
        return []

    def _on_global_position(self, ev: GlobalPosition) -> list[Update]:
        self.global_position = ev
        return []

    def _on_reboot(self, ev: Reboot) -> list[Update]:
        self.order.reset()
        self.settled.reset()
        self.clock.reboot(ev)
        self.evidence.reset()
        if self.series is not None:
            self.series.segment = self.clock.segment
        self._reset_estimators()
        return [RebootUpdate(ev.t, ev.t_host, self.clock.segment, ev.t_before)]

    def _on_heartbeat(self, ev: Heartbeat) -> list[Update]:
        quirks = quirks_for(ev.autopilot)
        if quirks is not self.imu.quirks:
            self.imu.prefer(quirks)
        if ev.vehicle_type != self.vehicle_type:
            self.vehicle_type = ev.vehicle_type
            if self.filter.t is None:
                self._reset_estimators()
            return [self.status_update()]  # a new vehicle (or type) is news at once
        return []

    def _on_link_warning(self, ev: LinkWarning) -> list[Update]:
        """A second sender claiming this vehicle on the link: an alert while it goes on."""
        ts = self.clock.at(self.imu.t) if self.imu.t is not None else 0.0
        if ev.active:
            a = self.alerts.raise_silence(ev.kind, ts, ts)
            if a:
                a[1]["cause"] = self.alerts.active[ev.kind]["cause"] = ev.detail
        else:
            a = self.alerts.clear_silence(ev.kind, ts)
        return [self._alert_update(a)] if a else []

    def _on_link(self, ev: LinkStatus) -> list[Update]:
        self.link_state = ev.state
        # the status is made with the IMU's samples, and a lost link brings none: it goes
        # with the change (rare: its cost does not matter)
        return [LinkUpdate(self.imu.t, ev.t_host, ev.state, ev.detail), self.status_update()]

    # ------------------------------------------------------------------ IMU

    def _imu(self, ev: ImuSample) -> list[Update]:
        if not self.imu.accept(ev):
            self.accels.spare(ev, self.imu.instance)
            return []  # one IMU feeds the estimators
        ts = self.clock.of(ev)
        self.clock.last_t_host = ev.t_host
        dt = self.imu.advance(ev)
        vel = acc = None
        if not self.dr.hidden(ts):
            vel, acc = self.gps.fresh_velocity(ev.t, self.s.gps_fresh_s)
        f = self.filter
        was_init = f.diag.initialising or not f.diag.aligned
        choice = self.accels
        before = choice.source
        accel = choice.choose(ev)
        if choice.source != before:
            self.accel_changes.append((ts, choice.name, choice.own_norm_g))
        f.update(ev.t, ev.gyro, accel, ev.mag, vel, acc)
        ap = self.vs_autopilot.latest
        if ap is None:
            turning = False
        else:
            r = ap.rates  # three, always (a generator over them cost 1 % of analyze)
            turning = max(abs(r[0]), abs(r[1]), abs(r[2])) >= TURNING_RAD_S
        self.evidence.imu(ts, ev.source, ev.gyro, ev.accel, ev.mag, f.diag, turning)
        out: list[Update] = []
        if not f.diag.aligned:
            return self._status_due(ts, out)  # status goes on while nothing is aligned
        q = f.q
        # seed the gyro-only propagators once the filter has settled and the heading is known
        if self.props is None:
            if not f.diag.initialising and (not self.heading.learning or ev.mag is None):
                self.props = gyro_propagators(q)
        else:
            # the actual interval of this sample (the propagators skip dt <= 0)
            self.props.step(ev.gyro[0], ev.gyro[1], ev.gyro[2], dt)
            euler = self.props.euler
            if euler.singular and euler.singular_events > self.euler_singular_events:
                self.euler_singular_events = euler.singular_events
                pitch = round(math.degrees(quat_to_attitude(*q)[1]), 2)
                out.append(EulerSingularUpdate(ev.t, ev.t_host, pitch))
        prev_yaw = self.own_euler[2] if self.own_euler is not None else None
        self.own_euler = quat_to_attitude(*q)
        if self.vs_truth.waiting:
            self.vs_truth.imu(ev.t, f.q, self.props, self.imu.accel)
        if was_init and not f.diag.initialising:
            out.append(FilterReadyUpdate(ev.t, ev.t_host))
        self.settled.check(ts, not f.diag.initialising and not self.heading.learning)
        u = self.gps.forward_speed(ev.t, self.s.speed_fresh_s)
        self.dr.imu(ev.t, q, ev.accel, self.own_euler[2], prev_yaw, dt, u, self.gps.ned_last)
        for a in self.silence.imu(ev.t, ts):
            out.append(self._alert_update(a))
        if self._estimates.due(ts):
            out.append(self.estimate_update(ev))
        return self._status_due(ts, out)

    def _status_due(self, ts: float, out: list[Update]) -> list[Update]:
        # marked, not made: the hub makes it once this sample's own updates are out
        if ts - self._last_status >= 1.0 and not self.s.batch:  # a batch has no one to tell
            self._last_status = ts
            self.status_due = True
        return out

    # ------------------------------------------------------------- attitude

    def _onboard(self, ev: AttitudeReport) -> list[Update]:
        ready = self.filter.diag.aligned and not self.heading.learning
        own = self.own_euler if ready else None
        if self.series is not None and self.clock.segments:
            self.series.onboard(self.clock.at(ev.t), (ev.roll, ev.pitch, ev.yaw))
        return [self.onboard.report(ev, self.vs_truth, own, self.imu.t, self.clock.at)]

    def _attitude(self, ev: AttitudeReport) -> list[Update]:
        cmp = self.vs_autopilot
        if not cmp.accept(ev):
            return []
        ts = self.clock.of(ev)
        self.clock.last_t_host = ev.t_host
        self.settled.attitude(ts)
        q_ap = cmp.quat_of(ev)
        out: list[Update] = [
            self._alert_update(a) for a in self.silence.attitude(ev.t, ts, self.imu.t)
        ]
        if IMU_MISSING in self.alerts.active:
            # the IMU path makes the 1 Hz snapshot; while it is silent, this one does
            self._status_due(ts, out)
        f = self.filter
        if not f.diag.aligned and self.s.align == "autopilot":
            f.align(q_ap, self.imu.t)
            self.heading.source = self.heading.source or ALIGNED
        prev = cmp.bracket(ev, q_ap)
        if prev is None:
            return out
        self.vs_truth.autopilot_report(prev[0], prev[1], ev.t, q_ap)
        if not f.diag.aligned:
            return out
        ti = self.imu.t
        qa = cmp.at_imu(prev, ev, q_ap, ti)
        if qa is None:
            return out
        ap_e = quat_to_attitude(*qa)
        if self.heading.learning and not f.diag.initialising:
            # no heading reference was given or found: learn it from the autopilot
            done = self.heading.learn(ti, ev.t_host, ap_e[2], self.own_euler[2], f)
            if done is not None:
                self.own_euler = quat_to_attitude(*f.q)
                out.append(done)
            return out
        own = self.own_euler
        ts_i = self.clock.at(ti)
        err = cmp.score(ts_i, own, ap_e, self.props)
        if self.alerts_held() is None:  # an alert on an estimate without a reference is noise
            for a in self.alerts.update(ts_i, err, self._second_opinion):
                out.append(self._alert_update(a))
        if self.series is not None:
            self.series.comparison(ts_i, own, ap_e, ti)
        if self._comparisons.due(ts_i):
            out.append(ErrorUpdate(ti, ev.t_host, ts_i, err[0], err[1], err[2]))
            out.append(AutopilotUpdate(ti, ev.t_host, tuple(qa), *ap_e))
        return out

    # ---------------------------------------------------------------- truth

    def _truth(self, ev: Truth) -> list[Update]:
        ts = self.clock.of(ev)
        truth_e, q_true = self.vs_truth.take(ev, ts)
        out: list[Update] = []
        if self._truths.due(ts):
            s = -1.0 if q_true[0] < 0 else 1.0
            qc = (s * q_true[0], s * q_true[1], s * q_true[2], s * q_true[3])
            out.append(TruthUpdate(ev.t, ev.t_host, qc, *truth_e))
        f = self.filter
        if self.imu.t is None or not f.diag.aligned or f.diag.initialising:
            return out
        if self.heading.learning and f.diag.heading_source == "mag":
            return out  # yaw not referenced yet
        self.vs_truth.score_own(
            ev, ts, truth_e, q_true, self.imu.t, f.q, self.props, self.imu.accel
        )
        return out

    # ------------------------------------------------------------------ GPS

    def _gps(self, ev: GpsFix) -> list[Update]:
        g = self.gps
        if ev.fix_type < 3:
            return []  # no 3-D fix: nothing to use, and the GPS silence goes on
        ts = self.clock.of(ev)
        self.settled.fix(ts)
        # a 3-D fix reported (repeated, as GPS_RAW_INT is): the receiver is there
        out: list[Update] = [self._alert_update(a) for a in self.silence.gps(ev.t, ts)]
        if not g.is_new(ev):
            return out
        problem = g.implausible(ev)
        if problem is not None:  # dropped: never home, never dead reckoning, never a match
            a = self.alerts.raise_silence(GPS_IMPOSSIBLE, ts, ts)
            if a:
                cause = f"GPS fixes dropped as no vehicle could make them: {problem}"
                a[1]["cause"] = self.alerts.active[GPS_IMPOSSIBLE]["cause"] = cause
                out.append(self._alert_update(a))
            return out
        if GPS_IMPOSSIBLE in self.alerts.active:
            out.append(self._alert_update(self.alerts.clear_silence(GPS_IMPOSSIBLE, ts)))
        if g.home is None and self.heading.at_home(ev.lat, ev.lon, self.filter):
            self.own_euler = quat_to_attitude(*self.filter.q)
            self.props = None  # their seed had the old heading reference
        ned = g.place(ev)
        out.append(
            GpsUpdate(
                ev.t, ev.t_host, math.degrees(ev.lat), math.degrees(ev.lon), ev.alt, ned,
                ev.vel_ned, ev.fix_type, ev.satellites,
            )
        )  # fmt: skip
        if self.dr.hidden(ts):
            self.dr.hidden_fix(ts, ned)
            out.append(self.dr.update(ev, outage=True))
            return out
        g.use(ev)
        self.evidence.fix(ts, ev, ned)
        v = g.velocity_for_filter(ev, self.s.speed_fresh_s, self.filter.diag.gps_delay or 0.0)
        if v is not None:
            self.filter.gps_velocity(ev.t, v)
        self.dr.fix(ev, ts, ned, self.imu.t)
        out.append(self.dr.update(ev, outage=False))
        return out

    # -------------------------------------------------------------- outputs

    def _second_opinion(self, i: int, err) -> dict:
        return self.onboard.second_opinion(i, err, self.imu.t)

    def _explain(self, alert: dict, t: float) -> dict:
        return diagnose(alert, self.evidence, t, self.s.diagnosis, self.alerts.active.values())

    def _alert_update(self, a) -> AlertUpdate:
        state, alert = a
        return AlertUpdate(self.imu.t, self.clock.last_t_host, state, alert)

    def estimate_update(self, ev: ImuSample) -> EstimateUpdate:
        f = self.filter
        r, p, y = self.own_euler
        return EstimateUpdate(
            ev.t, ev.t_host, tuple(f.q), r, p, y, ev.gyro, tuple(f.bias),
            f.diag.accel_ignored, f.diag.heading_source,
        )  # fmt: skip

    def alerts_held(self) -> str | None:
        """Why divergence alerts are held now, in words, or None when they are armed."""
        reason = self.attitude_validity()
        if reason is not None:
            return reason
        f = self.filter
        if not f.diag.aligned:
            return "our filter is not aligned yet"
        if f.diag.initialising:
            return "our filter is initialising (the first seconds after alignment)"
        if self.heading.learning:
            return "our heading reference is being learnt from the autopilot"
        return None

    def attitude_validity(self) -> str | None:
        """None when the attitude comparison means something, else the reason."""
        return self.imu.unusable_reason(self.s.min_imu_rate_hz)

    def stale_samples(self) -> dict[str, int]:
        """Samples dropped as stale (duplicated, reordered), by event type."""
        out = dict(self.order.stale)
        if self.gps.late:
            out["GpsFix"] = out.get("GpsFix", 0) + self.gps.late
        return out

    def status_update(self) -> StatusUpdate:
        """The 1 Hz snapshot: status and the running scores (so that a remote view has both)."""
        extra = {"metrics": self.metrics()}
        if self._link_report is not None:
            extra["link_stats"] = self._link_report()
        return StatusUpdate(self.imu.t, self.clock.last_t_host, {**self.status(), **extra})

    def metrics(self) -> dict:
        """Running error statistics (deg) and dead-reckoning scores (m) so far."""
        return vehicle_metrics(self)

    def status(self) -> dict:
        """Link, IMU, filter and propagator health, active alerts and thresholds."""
        return vehicle_status(self)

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
  :class:`~mavkin.vehicle.dead_reckoning_monitor.DeadReckoningMonitor`: GPS about home,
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

from collections import deque
from collections.abc import Callable

from mavkin.events import (
    AUTOPILOT_REPORTS,
    FLIGHT_FACTS,
    ONBOARD_DCM,
    AttitudeReport,
    Event,
    GlobalPosition,
    GpsFix,
    Heartbeat,
    ImuSample,
    LinkStatus,
    LinkWarning,
    Parameter,
    Reboot,
    Speed,
    StatusText,
    Truth,
)
from mavkin.kinematics.complementary import ComplementaryFilter
from mavkin.kinematics.error_state import ErrorStateFilter, ErrorStateSettings
from mavkin.kinematics.propagators import (
    CompiledGyroPropagators,
    GyroPropagators,
)
from mavkin.mavlink.messages import (
    MAV_TYPE_FIXED_WING,
    MAV_TYPE_GROUND_ROVER,
    MAV_TYPE_SURFACE_BOAT,
)
from mavkin.mavlink.quirks import quirks_for
from mavkin.vehicle.accels import AccelChoice
from mavkin.vehicle.autopilot import AutopilotComparator
from mavkin.vehicle.autopilot_health import AutopilotHealth
from mavkin.vehicle.clock import SegmentClock
from mavkin.vehicle.compare import SettledWindow
from mavkin.vehicle.dead_reckoning_monitor import DeadReckoningMonitor
from mavkin.vehicle.divergence import DivergenceMonitor
from mavkin.vehicle.evidence import Evidence
from mavkin.vehicle.flight import FlightSummary
from mavkin.vehicle.gps import GpsTrack
from mavkin.vehicle.heading import HeadingReference
from mavkin.vehicle.imu import ImuSelector
from mavkin.vehicle.onboard import OnboardDcm
from mavkin.vehicle.order import StreamOrder
from mavkin.vehicle.refusals import RefusalWatch
from mavkin.vehicle.series import SeriesRecorder
from mavkin.vehicle.settings import PipelineSettings
from mavkin.vehicle.silence import SilenceWatch
from mavkin.vehicle.streams import SensorStreams
from mavkin.vehicle.trim import TRIM_PARAMETERS, BoardTrim
from mavkin.vehicle.truth import PROPAGATORS, TruthScorer
from mavkin.vehicle.updates import (
    AutopilotMessageUpdate,
    Decimator,
    LinkUpdate,
    Muted,
    RebootUpdate,
    Update,
)
from mavkin.vehicle.views import PipelineViews

__all__ = ["PROPAGATORS", "PipelineSettings", "VehiclePipeline"]

# vehicles that move nose-first, so that the GPS course is a heading reference
NOSE_FIRST = (MAV_TYPE_FIXED_WING, MAV_TYPE_GROUND_ROVER, MAV_TYPE_SURFACE_BOAT)


def _nothing(ev: Event) -> list[Update]:
    return []


STREAM_CONFLICT = "stream_conflict"  # the alert: two senders of the autopilot's attitude


class VehiclePipeline(SensorStreams, PipelineViews):
    """One vehicle's estimators and comparisons (see the module's docstring); the
    sensor streams' handlers are :class:`~mavkin.vehicle.streams.SensorStreams`', what it
    reports :class:`~mavkin.vehicle.views.PipelineViews`'."""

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
        self.settings = s = settings or PipelineSettings()
        self.vehicle_type: int | None = None
        self.link_state = "up"
        self._counts: dict[type, int] = {}  # events handled, by type
        self._on: dict[type, Callable[[Event], list[Update]]] = {}  # handle()'s, by type
        self.order = StreamOrder()
        self.euler_singular_events = 0
        self.series = SeriesRecorder() if s.record else None
        self.clock = SegmentClock()
        self.imu = ImuSelector()
        self.trim = BoardTrim()  # the autopilot's board-to-vehicle trim: survives a reboot
        self.accels = AccelChoice()  # a spare IMU's accelerometer, when ours goes wrong
        # (session time s, spare in use or None, our IMU's mean |f| in g) at each change
        self.accel_changes: deque = deque(maxlen=64)
        self.heading = HeadingReference(s.declination_deg, s.declination_learn_s)
        self.gps = GpsTrack()
        self.settled = SettledWindow()
        self.dead_reckoning = DeadReckoningMonitor(
            s.strapdown, s.gps_outage, self.series, self.settled
        )
        self.vs_autopilot = AutopilotComparator(self.settled, s.batch, keep=s.record)
        self.onboard = OnboardDcm(self.settled, s.batch)  # AHRS2: the autopilot's second estimator
        self.vs_truth = TruthScorer(self.series, self.settled, s.batch)
        self.alerts = DivergenceMonitor(s.alerts)
        self.silence = SilenceWatch(self.alerts, s.alerts.silence_s, s.alerts.gps_silence_s)
        self.refusals = RefusalWatch(self.alerts)  # our estimator refusing the compass
        self.evidence = Evidence()  # the autopilot's messages and health, for the diagnosis
        self.flight = FlightSummary()  # what the vehicle did, as its autopilot tells it
        self.heard = 0.0  # host time of its latest event (the hub's, for forgetting)
        self.autopilot_health = AutopilotHealth()  # how its own estimators fared
        self.alerts.explain = self._explain
        self.global_position: GlobalPosition | None = None
        self._reset_estimators()

    def _reset_estimators(self) -> None:
        s = self.settings
        fs = ErrorStateSettings(**vars(s.filter))
        self.heading.reset()
        self.heading.configure(fs)
        if self.vehicle_type not in NOSE_FIRST:
            fs.use_gps_course = False  # multirotors and subs need not move nose-first
        if s.estimator == "complementary":
            self.filter = ComplementaryFilter(fs)
        else:
            self.filter = ErrorStateFilter(fs)
        self.props: GyroPropagators | CompiledGyroPropagators | None = None
        self.own_euler: tuple[float, float, float] | None = None
        self.own_q: list[float] | None = None  # ours at the last sample's stamp (ImuSelector.lead)
        if self.accels.source is not None:  # a restart goes back to our own accelerometer
            self.accel_changes.append((self.clock.now, None, self.accels.own_norm_g))
        for part in (
            self.imu, self.accels, self.gps, self.dead_reckoning, self.vs_autopilot, self.onboard,
            self.vs_truth, self.silence, self.refusals,
        ):  # fmt: skip
            part.reset()
        # a batch sends no states: estimates, comparisons and truth updates are not made
        states = Muted if s.batch else (lambda: Decimator(s.publish_rate_hz))
        self._estimates = states()
        self._comparisons = states()
        self._truths = states()
        self._last_status = -1e9
        self.status_due = False  # the 1 Hz status fell due (the hub makes it)

    # -------------------------------------------------------------- actions

    def realign(self) -> str:
        """Restart our estimators from the sensors, as at start-up (statistics keep running)."""
        self._reset_estimators()
        return f"vehicle {self.sysid}: our filter restarts alignment at the next IMU sample"

    def gps_outage(self, seconds: float) -> str:
        """A dead-reckoning drill: hide GPS from our estimators for ``seconds`` from now."""
        start = self.clock.now
        self.dead_reckoning.drill(start, seconds)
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
            (FLIGHT_FACTS, self._on_fact), (Parameter, self._on_parameter),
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
        order = self.order
        if not order.fresh(("AttitudeReport", ev.source, 0), ev.t):
            return self._conflict_news(ev) if order.news else []
        out = self._onboard(ev) if ev.source in ONBOARD_DCM else self._attitude(ev)
        if order.conflict is not None:  # only while one goes on: the hot path pays a test
            return self._conflict_end(ev, out)
        return out

    def _conflict_end(self, ev: AttitudeReport, out: list[Update]) -> list[Update]:
        """A fresh sample while a conflict goes on: the alert ends once it has been quiet."""
        if self.order.conflict_over(ev.t):
            a = self.alerts.clear_silence(STREAM_CONFLICT, self.clock.at(ev.t))
            if a:
                return [self._alert_update(a), *out]
        return out

    def _conflict_news(self, ev: AttitudeReport) -> list[Update]:
        """The autopilot's attitude keeps coming well behind its own latest: a second
        sender claims this vehicle (or a link replays old frames); whichever is ahead
        holds the reference, so it is said, as an alert, while it goes on."""
        self.order.news = False
        message, lag, _ = self.order.conflict
        ts = max(0.0, self.clock.at(ev.t))
        a = self.alerts.raise_silence(STREAM_CONFLICT, ts, ts)
        if not a:
            return []
        a[1]["cause"] = self.alerts.active[STREAM_CONFLICT]["cause"] = (
            f"{message} samples {lag:.2f} s older than the stream's latest keep coming: a "
            "second sender with this vehicle's system id (or a link replaying old frames); "
            "the autopilot reference follows whichever runs ahead"
        )
        return [self._alert_update(a)]

    def _on_truth(self, ev: Truth) -> list[Update]:
        if not self.order.fresh(("Truth", ev.source, 0), ev.t):
            return []
        return self._truth(ev)

    def _on_report(self, ev: Event) -> list[Update]:
        # reports carry no time of their own: they must not open the session clock
        ts = max(0.0, self.clock.at(ev.t))
        self.flight.take(ev, ts)  # texts and the EKF's status in words
        if not isinstance(ev, StatusText):
            self.autopilot_health.take(ev, ts)
        m = self.evidence.take(ev, ts)
        return [] if m is None else [AutopilotMessageUpdate(ev.t, ev.t_host, **m.as_dict())]

    def _on_speed(self, ev: Speed) -> list[Update]:
        self.gps.take_speed(ev)
        if self.vehicle_type == MAV_TYPE_FIXED_WING:  # flies on its wings, nose first
            self.filter.airspeed(ev.t, ev.airspeed)
        self.flight.take(ev, max(0.0, self.clock.at(ev.t)))
        return []

    def _on_global_position(self, ev: GlobalPosition) -> list[Update]:
        self.global_position = ev
        self.flight.take(ev, max(0.0, self.clock.at(ev.t)))
        return []

    def _on_parameter(self, ev: Parameter) -> list[Update]:
        if ev.name == "INS_GYRO_FILTER":  # the cutoff of the IMU low-pass our attitude is led by
            self.imu.set_lowpass(ev.value)
        elif ev.name in TRIM_PARAMETERS:
            self.trim.set(ev.name, ev.value)
        return []

    def _on_fact(self, ev: Event) -> list[Update]:
        self.flight.take(ev, max(0.0, self.clock.at(ev.t)))
        return []

    def _on_reboot(self, ev: Reboot) -> list[Update]:
        self.order.reset()
        self.settled.reset()
        self.clock.reboot(ev)
        self.evidence.reset()
        self.flight.reset_link()
        if self.series is not None:
            self.series.segment = self.clock.segment
        self._reset_estimators()
        return [RebootUpdate(ev.t, ev.t_host, self.clock.segment, ev.t_before)]

    def _on_heartbeat(self, ev: Heartbeat) -> list[Update]:
        self.flight.take(ev, max(0.0, self.clock.at(ev.t)))
        quirks = quirks_for(ev.autopilot)
        if quirks is not self.imu.quirks or ev.vehicle_type != self.vehicle_type:
            self.imu.prefer(quirks, ev.vehicle_type)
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

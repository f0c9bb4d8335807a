"""The sensor streams of a vehicle's pipeline: each IMU sample through our filter and the
gyro-only propagators; the autopilot's attitude (and its onboard DCM) compared with ours
at our IMU sample's time; truth scored; each new GPS fix to home, dead reckoning and the
filter's velocity matching. A part of :class:`~mavkin.vehicle.pipeline.VehiclePipeline`,
whose state these methods share."""

from __future__ import annotations

import math

from mavkin.events import AttitudeReport, GpsFix, ImuSample, Truth
from mavkin.kinematics.propagators import gyro_propagators
from mavkin.kinematics.scalar import quat_to_attitude, wrap_pi
from mavkin.vehicle.evidence import TILT_AGREES_RAD, TURNING_RAD_S
from mavkin.vehicle.heading import ALIGNED
from mavkin.vehicle.silence import GPS_IMPOSSIBLE, IMU_MISSING
from mavkin.vehicle.updates import (
    AutopilotUpdate,
    ErrorUpdate,
    EulerSingularUpdate,
    FilterReadyUpdate,
    GpsUpdate,
    TruthUpdate,
    Update,
)


class SensorStreams:
    """The handlers of the four sensor streams (a mixin of the pipeline)."""

    def _imu(self, ev: ImuSample) -> list[Update]:
        if not self.imu.accept(ev):
            self.accels.spare(ev, self.imu.instance)
            return []  # one IMU feeds the estimators
        ts = self.clock.of(ev)
        self.clock.last_t_host = ev.t_host
        dt = self.imu.advance(ev)
        vel = acc = None
        if not self.dead_reckoning.hidden(ts):
            vel, acc = self.gps.fresh_velocity(ev.t, self.settings.gps_fresh_s)
        f = self.filter
        was_init = f.diag.initialising or not f.diag.aligned
        choice = self.accels
        before = choice.source
        accel = choice.choose(ev)
        if choice.source != before:
            self.accel_changes.append((ts, choice.name, choice.own_norm_g))
            f.accelerometer_changed()
        f.update(ev.t, ev.gyro, accel, ev.mag, vel, acc)
        ap = self.vs_autopilot.latest
        if ap is None:
            turning = False
        else:
            r = ap.rates  # three, always (a generator over them cost 1 % of analyze)
            turning = max(abs(r[0]), abs(r[1]), abs(r[2])) >= TURNING_RAD_S
        aligned = f.diag.aligned
        prev_yaw = self.own_euler[2] if self.own_euler is not None else None
        if aligned:
            q = self.imu.lead(f.q)  # the board's: dead reckoning uses it
            self._set_own(q)
        # the field's inclination is measured with our attitude: evidence about the
        # compass only while the autopilot's tilt agrees with ours (a wrong tilt of ours
        # turns the inclination as much)
        tilt_agrees = False
        if ev.mag is not None and ap is not None and aligned:
            roll, pitch, _ = self.own_euler
            tilt_agrees = (abs(wrap_pi(roll - ap.roll)) < TILT_AGREES_RAD
                           and abs(pitch - ap.pitch) < TILT_AGREES_RAD)  # fmt: skip
        self.evidence.imu(ts, ev.source, ev.gyro, ev.accel, ev.mag, f.diag, turning, tilt_agrees)
        out: list[Update] = []
        if not aligned:
            return self._status_due(ts, out)  # status goes on while nothing is aligned
        # seed the gyro-only propagators once the filter has settled and the heading is known
        if self.props is None:
            if not f.diag.initialising and (not self.heading.learning or ev.mag is None):
                self.props = gyro_propagators(self.own_q)  # the vehicle's, as they are scored
        else:
            # the actual interval of this sample (the propagators skip dt <= 0)
            w = self.trim.rates(ev.gyro)
            self.props.step(w[0], w[1], w[2], dt)
            euler = self.props.euler
            if euler.singular and euler.singular_events > self.euler_singular_events:
                self.euler_singular_events = euler.singular_events
                pitch = round(math.degrees(self.own_euler[1]), 2)
                out.append(EulerSingularUpdate(ev.t, ev.t_host, pitch))
        if self.vs_truth.waiting:
            self.vs_truth.imu(ev.t, self.own_q, self.props, self.imu.accel)
        if was_init and not f.diag.initialising:
            out.append(FilterReadyUpdate(ev.t, ev.t_host))
        self.settled.check(ts, not f.diag.initialising and not self.heading.learning)
        u = self.gps.forward_speed(ev.t, self.settings.speed_fresh_s)
        self.dead_reckoning.imu(
            ev.t, q, ev.accel, self.own_euler[2], prev_yaw, dt, u, self.gps.ned_last
        )
        for a in self.silence.imu(ev.t, ts):
            out.append(self._alert_update(a))
        if ev.mag is not None:
            d = f.diag
            refused = d.mag_gated or d.mag_rejected
            # as divergence alerts: none from an estimate that is not to be believed yet
            if (refused or self.refusals.alerted) and self.alerts_held() is None:
                for a in self.refusals.compass(ts, refused):
                    out.append(self._alert_update(a))
        if self._estimates.due(ts):
            out.append(self.estimate_update(ev))
        return self._status_due(ts, out)

    def _set_own(self, q) -> None:
        """Our attitude, from the board's led ``q``, as the vehicle's: the autopilot's trim
        taken off, as the autopilot takes it off its own (:mod:`~mavkin.vehicle.trim`)."""
        self.own_q = self.trim.vehicle(q)
        self.own_euler = quat_to_attitude(*self.own_q)

    def _status_due(self, ts: float, out: list[Update]) -> list[Update]:
        # marked, not made: the hub makes it once this sample's own updates are out
        if ts - self._last_status >= 1.0 and not self.settings.batch:  # a batch has no one to tell
            self._last_status = ts
            self.status_due = True
        return out

    def _onboard(self, ev: AttitudeReport) -> list[Update]:
        ready = self.filter.diag.aligned and not self.heading.learning
        own = self.own_euler if ready else None
        if self.series is not None and self.clock.segments:
            self.series.onboard(self.clock.at(ev.t), (ev.roll, ev.pitch, ev.yaw))
        return [
            self.onboard.report(
                ev, self.vs_truth, own, self.imu.t, self.clock.at, self.vs_autopilot.latest
            )
        ]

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
        if not f.diag.aligned and self.settings.align == "autopilot":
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
                self._set_own(self.imu.lead(f.q))
                out.append(done)
            return out
        own = self.own_euler
        ts_i = self.clock.at(ti)
        err = cmp.score(ts_i, own, ap_e, self.props)
        if self.alerts_held() is None:  # an alert on an estimate without a reference is noise
            for a in self.alerts.update(ts_i, err, self._second_opinion, self._sigmas):
                out.append(self._alert_update(a))
        if self.series is not None:
            self.series.comparison(ts_i, own, ap_e, ti)
        if self._comparisons.due(ts_i):
            out.append(ErrorUpdate(ti, ev.t_host, ts_i, err[0], err[1], err[2]))
            out.append(AutopilotUpdate(ti, ev.t_host, tuple(qa), *ap_e))
        return out

    def _truth(self, ev: Truth) -> list[Update]:
        ts = self.clock.of(ev)
        truth_e, q_true = self.vs_truth.take(ev, ts)
        out: list[Update] = []
        if self._truths.due(ts):
            s = -1.0 if q_true[0] < 0 else 1.0
            qc = (s * q_true[0], s * q_true[1], s * q_true[2], s * q_true[3])
            out.append(TruthUpdate(ev.t, ev.t_host, qc, *truth_e))
        f = self.filter
        if self.own_q is None or not f.diag.aligned or f.diag.initialising:
            return out  # (own_q: None until an IMU sample after alignment)
        if self.heading.learning and f.diag.heading_source == "mag":
            return out  # yaw not referenced yet
        self.vs_truth.score_own(
            ev, ts, truth_e, q_true, self.imu.t, self.own_q, self.props, self.imu.accel
        )
        if self.series is not None:
            sigma = f.sigma()
            if sigma is not None:
                self.series.sigma_at_truth(ts, sigma)
        return out

    def _gps(self, ev: GpsFix) -> list[Update]:
        g = self.gps
        self.flight.take(ev, max(0.0, self.clock.at(ev.t)))  # every report: fix, satellites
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
        self.flight.place(ev)  # where the vehicle was: altitude, speed, distance
        if g.home is None and self.heading.at_home(ev.lat, ev.lon, self.filter):
            self._set_own(self.imu.lead(self.filter.q))
            self.props = None  # their seed had the old heading reference
        ned = g.place(ev)
        out.append(
            GpsUpdate(
                ev.t, ev.t_host, math.degrees(ev.lat), math.degrees(ev.lon), ev.alt, ned,
                ev.vel_ned, ev.fix_type, ev.satellites,
            )
        )  # fmt: skip
        if self.dead_reckoning.hidden(ts):
            self.dead_reckoning.hidden_fix(ts, ned)
            out.append(self.dead_reckoning.update(ev, outage=True))
            return out
        g.use(ev)
        self.evidence.fix(ts, ev, ned)
        v = g.velocity_for_filter(
            ev, self.settings.speed_fresh_s, self.filter.diag.gps_delay or 0.0
        )
        if v is not None:
            self.filter.gps_velocity(ev.t, v)
        self.filter.gps_position(ev.t, ned)
        self.dead_reckoning.fix(ev, ts, ned, self.imu.t)
        out.append(self.dead_reckoning.update(ev, outage=False))
        return out

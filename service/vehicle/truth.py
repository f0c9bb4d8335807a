"""Scores against simulator truth (SIM_STATE, SIMSTATE, or mavkin's own simulator).

Truth has no time field in ArduPilot's SITL: it is paired by stream order with
the IMU sample before it (or, when it lies between two samples, interpolated
once the next sample brackets it), and with the autopilot's reports around it.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

from mavkin.events import Truth
from mavkin.kinematics.scalar import attitude_to_quat, nlerp, quat_to_attitude
from mavkin.vehicle.compare import SettledWindow, angle_between_deg, euler_error_deg
from mavkin.vehicle.deferred import (
    BLOCK,
    LIVE_BLOCK,
    DeferredErrorStats,
    euler_errors_deg,
    in_window,
    quats_to_attitudes,
)
from mavkin.vehicle.deferred_angles import DeferredAngleGroup, DeferredAngleStats
from mavkin.vehicle.deferred_groups import DeferredQuatGroup, gather_quats
from mavkin.vehicle.rows import RowLayout, Rows, block

if TYPE_CHECKING:
    from mavkin.vehicle.series import SeriesRecorder

PROPAGATORS = ("quat", "dcm", "mrp", "euler321")


class TruthScorer:
    """Own, autopilot, gyro-only and accelerometer-tilt errors against truth (deg)."""

    def __init__(
        self,
        series: SeriesRecorder | None,
        settled: SettledWindow | None = None,
        deferred: bool = False,
    ) -> None:
        """``deferred``: statistics folded in analyze's blocks, not the live service's."""
        self.series = series
        block = BLOCK if deferred else LIVE_BLOCK

        def stats(yaw: bool = True) -> DeferredErrorStats:
            return DeferredErrorStats(settled=settled, yaw=yaw, block=block)

        self.own = stats()
        self.autopilot = stats()
        self.onboard = stats()  # the autopilot's onboard DCM (AHRS2)
        # a live series wants the rotation angles sample by sample: they are worked out
        # here then (analyze's series has none); else the four gyro-only propagators are
        # gathered with one call a sample
        self._angles_now = series is not None and not deferred
        group = not self._angles_now
        self.gyro_group = (
            DeferredQuatGroup(PROPAGATORS, settled=settled, block=block) if group else None
        )
        self.gyro = self.gyro_group.members if group else {n: stats() for n in PROPAGATORS}
        # a plain accelerometer-tilt "filter", for reference: it has no yaw of its own
        self.accel_tilt = stats(yaw=False)
        self.angle = DeferredAngleStats(block)
        self.angle_group = DeferredAngleGroup(PROPAGATORS, block) if group else None
        self.gyro_angle = (
            self.angle_group.members
            if group
            else {n: DeferredAngleStats(block) for n in PROPAGATORS}
        )
        self.latest: Truth | None = None
        # analyze: one row a truth sample for all of the above instead of a call each
        self._rows = _TruthRows(self, block) if deferred and series is None else None
        self.reset()

    def reset(self) -> None:
        # truth waiting for the autopilot report after it; and for the IMU sample after it
        self._for_autopilot: deque = deque(maxlen=64)
        self._for_onboard: deque = deque(maxlen=64)
        self._for_imu: deque = deque(maxlen=64)

    def take(self, ev: Truth, ts: float) -> tuple[tuple[float, float, float], list[float]]:
        """A truth sample arrives: keep it for the autopilot comparison; returns its
        3-2-1 angles and quaternion."""
        self.latest = ev
        truth_e = (ev.roll, ev.pitch, ev.yaw)
        self._for_autopilot.append((ev.t, ts, truth_e))
        self._for_onboard.append((ev.t, ts, truth_e))
        q_true = list(ev.q) if ev.q is not None else attitude_to_quat(*truth_e)
        return truth_e, q_true

    @property
    def waiting(self) -> bool:
        """Truth samples wait for the next IMU sample to be scored."""
        return bool(self._for_imu)

    def score_own(self, ev: Truth, ts, truth_e, q_true, t_imu, own_q, props, accel) -> None:
        """Score our estimate now if truth is at or before the last IMU sample, else later
        (``props``: the gyro-only propagators, or None)."""
        if ev.t <= t_imu + 1e-3:
            if self._rows is not None:  # analyze: the propagators' own row, no dict
                row = props.row() if props is not None else _NAN_ROW
                self._rows.add(ts, truth_e, q_true, own_q, row, _tilt(accel, truth_e))
            else:
                quats = _quats(props)
                self._score(ts, truth_e, q_true, own_q, quats, accel, ev.t)
        else:
            quats = _quats(props)
            self._for_imu.append((ev.t, ts, truth_e, q_true, t_imu, list(own_q), quats))

    def imu(self, t_imu: float, own_q, props, accel) -> None:
        """A new IMU sample: score the truth it brackets, interpolating ours (and the
        gyro-only ``props``, or None) to its time."""
        props_q = _quats(props)
        wait = self._for_imu
        while wait and wait[0][0] <= t_imu:
            tt, ts, truth_e, q_true, t0, q0, props0 = wait.popleft()
            a = (tt - t0) / (t_imu - t0) if t_imu > t0 else 1.0
            props = {}
            if props_q:
                for name, q1 in props_q.items():
                    p0 = props0.get(name)
                    props[name] = nlerp(p0, q1, a) if p0 is not None and q1 is not None else None
            self._score(ts, truth_e, q_true, nlerp(q0, own_q, a), props, accel, tt)

    def autopilot_report(self, t0: float, q0, t1: float, q1) -> None:
        """Autopilot reports at ``t0`` and ``t1``: score the truth between them."""
        self._report(self._for_autopilot, self.autopilot, t0, q0, t1, q1, self.series)

    def onboard_report(self, t0: float, q0, t1: float, q1) -> None:
        """The same for the autopilot's onboard DCM (AHRS2)."""
        self._report(self._for_onboard, self.onboard, t0, q0, t1, q1, None)

    @staticmethod
    def _report(pend: deque, stats: DeferredErrorStats, t0, q0, t1, q1, series) -> None:
        while pend and pend[0][0] <= t1:
            tt, ts_t, truth_e = pend.popleft()
            if tt >= t0:
                qa = nlerp(q0, q1, (tt - t0) / (t1 - t0))
                if series is None:
                    stats.add_quat(ts_t, qa, truth_e)
                else:
                    ap_e = quat_to_attitude(*qa)
                    stats.add_attitudes(ts_t, ap_e, truth_e)
                    series.autopilot_at_truth(ts_t, ap_e)

    def _score(self, ts: float, truth_e, q_true, own_q, props_q, accel, t=None) -> None:
        if self._rows is not None:
            row = [x for q in gather_quats(PROPAGATORS, props_q) for x in q]
            self._rows.add(ts, truth_e, q_true, own_q, row, _tilt(accel, truth_e))
            return
        if self.series is None:
            self.own.add_quat(ts, own_q, truth_e)
        else:
            own_e = quat_to_attitude(*own_q)
            self.own.add_attitudes(ts, own_e, truth_e)
        self.accel_tilt.add_attitudes(ts, _tilt(accel, truth_e), truth_e)
        # Euler errors mean little near pitch +-90 deg: the rotation angle always does
        self.angle.add_quats(own_q, q_true)
        angle = angle_between_deg(own_q, q_true) if self._angles_now else None
        angles = {}
        if self.gyro_group is not None:  # gathered: no angles now
            self.gyro_group.add_quats(ts, props_q, truth_e)
            self.angle_group.add_quats(props_q, q_true)
        else:
            for name, qg in props_q.items():
                if qg is not None:
                    self.gyro[name].add_quat(ts, qg, truth_e)
                    self.gyro_angle[name].add_quats(qg, q_true)
                    angles[name] = angle_between_deg(qg, q_true)
        if self.series is not None:
            self.series.truth(ts, truth_e, own_e, angle, angles, t)


# a truth row: session time, 1 in the settled window, truth (3-2-1 angles, quaternion),
# ours, the accelerometer tilt's angles, the four propagators' quaternions
_ROW = RowLayout(t=1, settled=1, truth=3, truth_q=4, own_q=4, tilt=3, props=16)
_NAN_ROW = (math.nan,) * 16  # no propagators yet


def _quats(props) -> dict:
    """The gyro-only propagators' quaternions by name (none before they are seeded)."""
    return props.quats() if props is not None else {}


def _tilt(accel, truth_e) -> tuple[float, float, float]:
    """The accelerometer-tilt "filter"'s attitude (rad), with truth's yaw (it has none)."""
    ax, ay, az = accel
    return (math.atan2(-ay, -az), math.atan2(ax, math.hypot(ay, az)), truth_e[2])


class _TruthRows:
    """What :class:`TruthScorer` scores against one truth sample, gathered as one row
    (one call a sample instead of five) and handed, a block at a time, to the same
    deferred statistics and groups as the samples one by one would have been: the same
    blocks, the same numbers (tests/test_batch.py compares the whole analysis)."""

    def __init__(self, scorer: TruthScorer, block: int) -> None:
        self.scorer = scorer
        self.block = block
        self._v = Rows()
        self._m = 0
        for stats in (scorer.own, scorer.accel_tilt, scorer.angle):
            stats.gathered_by(self)  # their reads fold this first
        scorer.gyro_group.feeder = self
        scorer.angle_group.feeder = self

    def add(self, ts: float, truth_e, q_true, own_q, props_row, tilt) -> None:
        """``props_row``: the four propagators' quaternions in PROPAGATORS order, NaN for
        none (16 floats)."""
        self._v.add(
            ts, in_window(self.scorer.own.settled, ts), truth_e, q_true, own_q, tilt, props_row
        )
        self._m += 1
        if self._m >= self.block:
            self.fold()

    def fold(self) -> None:
        m = self._m
        if not m:
            return
        sc = self.scorer
        v = block(self._v, m, _ROW.width)
        self._m = 0
        c = _ROW.columns(v)
        t, inside = c["t"], c["settled"] != 0.0
        truth_e, q_true, own_q, tilt, props = (
            c["truth"], c["truth_q"], c["own_q"], c["tilt"], c["props"]
        )  # fmt: skip
        # the latest errors as the statistics' own ``last`` gives them, per sample
        last = _ROW.of(v[-1].tolist())
        own_last = euler_error_deg(quat_to_attitude(*last["own_q"]), last["truth"])
        own_err = euler_errors_deg(quats_to_attitudes(own_q), truth_e)
        sc.own.add_block(t, inside, own_err, own_last)
        tilt_last = euler_error_deg(last["tilt"], last["truth"])
        sc.accel_tilt.add_block(t, inside, euler_errors_deg(tilt, truth_e), tilt_last)
        sc.angle.add_block(own_q, q_true)
        sc.gyro_group.fold_block(t, inside, props, truth_e)
        sc.angle_group.fold_block(props, q_true)

"""Our estimate against the autopilot's, at the times of our IMU samples.

The autopilot reports its attitude (ATTITUDE, or ATTITUDE_QUATERNION when that
is all it sends) at its own times; each of our IMU samples that falls between
two reports is compared with the normalised linear interpolation of the two.
"""

from __future__ import annotations

from mavkin.events import AttitudeReport
from mavkin.kinematics.scalar import attitude_to_quat, nlerp
from mavkin.vehicle.compare import SettledWindow, euler_error_deg
from mavkin.vehicle.deferred import BLOCK, LIVE_BLOCK, DeferredErrorStats
from mavkin.vehicle.deferred_groups import DeferredQuatGroup
from mavkin.vehicle.truth import PROPAGATORS

MAX_REPORT_GAP_S = 1.0  # no interpolation across a longer silence


class AutopilotComparator:
    def __init__(
        self, settled: SettledWindow | None = None, deferred: bool = False, keep: bool = False
    ) -> None:
        """``deferred``: statistics computed a block at a time (analyze); ``keep``: and the
        gyro-only errors kept for a report's drift plot."""
        block = BLOCK if deferred else LIVE_BLOCK
        self.own = DeferredErrorStats(settled=settled, block=block)
        # the four gyro-only propagators, gathered with one call a sample
        self._gyro_group = DeferredQuatGroup(PROPAGATORS, settled=settled, keep=keep, block=block)
        self.gyro = self._gyro_group.members
        self.reset()

    def reset(self) -> None:
        self.latest: AttitudeReport | None = None
        self._euler_stream = False
        self._prev: tuple[float, list[float]] | None = None
        self._compared_t: float | None = None

    def accept(self, ev: AttitudeReport) -> bool:
        """ATTITUDE is the reference when both come; the quaternion is then a copy.
        Ingestion already leaves that copy out once ATTITUDE came on its link in this boot
        (``Ingestor.supersede``); this rule stays for a vehicle seen on several links."""
        if ev.source == "ATTITUDE":
            self._euler_stream = True
        elif self._euler_stream:
            return False
        self.latest = ev
        return True

    @staticmethod
    def quat_of(ev: AttitudeReport) -> list[float]:
        return list(ev.q) if ev.q is not None else attitude_to_quat(ev.roll, ev.pitch, ev.yaw)

    @property
    def compared_t(self) -> float | None:
        """The IMU time of the last comparison."""
        return self._compared_t

    def bracket(self, ev: AttitudeReport, q_ap) -> tuple[float, list[float]] | None:
        """The previous report, if it and this one bracket an interval we can interpolate in."""
        prev = self._prev
        self._prev = (ev.t, q_ap)
        if prev is None or ev.t - prev[0] > MAX_REPORT_GAP_S or ev.t <= prev[0]:
            return None
        return prev

    def at_imu(self, prev, ev: AttitudeReport, q_ap, t_imu: float | None) -> list[float] | None:
        """The autopilot's quaternion at our last IMU sample, once per sample, or None."""
        if t_imu is None or not (prev[0] <= t_imu <= ev.t) or t_imu == self._compared_t:
            return None
        self._compared_t = t_imu
        return nlerp(prev[1], q_ap, (t_imu - prev[0]) / (ev.t - prev[0]))

    def score(self, ts: float, own, ap_e, props) -> tuple[float, float, float]:
        """Own and gyro-only errors (deg) at session time ``ts`` into the statistics
        (``props``: the gyro-only propagators, or None); returns ours minus the autopilot
        (deg), which the alerts watch."""
        err = euler_error_deg(own, ap_e)
        self.own.add(ts, err)
        if props is not None:
            self._gyro_group.add_row(ts, props.row(), ap_e)
        return err

"""The autopilot's second estimator (ArduPilot's onboard DCM: AHRS2, AHRS3, DataFlash AHR2):
scored against truth, against ours and against the autopilot's EKF (which needs nothing of
ours, so it stands where our estimate cannot be scored), and a second opinion when an
alert starts. It never feeds our filter."""

from __future__ import annotations

from mavkin.events import AttitudeReport
from mavkin.kinematics.scalar import quat_to_attitude
from mavkin.vehicle.autopilot import AutopilotComparator
from mavkin.vehicle.compare import SettledWindow
from mavkin.vehicle.deferred import BLOCK, LIVE_BLOCK, DeferredErrorStats
from mavkin.vehicle.truth import TruthScorer
from mavkin.vehicle.updates import OnboardDcmUpdate

OPINION_FRESH_S = 1.0  # an opinion older than this (vehicle time) is not given
SAME_INSTANT_S = 0.06  # an EKF report this close to a DCM report is of the same instant


class OnboardDcm:
    def __init__(self, settled: SettledWindow | None = None, deferred: bool = False) -> None:
        # ours minus the DCM, at our IMU times
        self.vs_ours = AutopilotComparator(settled, deferred)
        # the DCM minus the EKF, at the DCM's reports that have an EKF report beside them
        self.vs_autopilot = DeferredErrorStats(
            settled=settled, block=BLOCK if deferred else LIVE_BLOCK
        )

    def reset(self) -> None:
        self.vs_ours.reset()

    def report(
        self,
        ev: AttitudeReport,
        truth: TruthScorer,
        own_euler,
        t_imu: float | None,
        ts_of,
        ekf: AttitudeReport | None = None,
    ) -> OnboardDcmUpdate:
        """A report arrives: score the truth between it and the last one; when ``own_euler``
        (ours at ``t_imu``, or None while ours has no reference) is given, score ours against
        the DCM interpolated to ``t_imu`` (session time ``ts_of(t_imu)``); when ``ekf`` (the
        autopilot's latest EKF report) is of the same instant, score the DCM against it."""
        if ekf is not None and abs(ekf.t - ev.t) <= SAME_INSTANT_S:
            self.vs_autopilot.add_attitudes(
                ts_of(ev.t), (ev.roll, ev.pitch, ev.yaw), (ekf.roll, ekf.pitch, ekf.yaw)
            )
        cmp = self.vs_ours
        cmp.latest = ev
        q = cmp.quat_of(ev)
        prev = cmp.bracket(ev, q)
        if prev is not None:
            truth.onboard_report(prev[0], prev[1], ev.t, q)
            if own_euler is not None:
                qa = cmp.at_imu(prev, ev, q, t_imu)
                if qa is not None:
                    cmp.score(ts_of(t_imu), own_euler, quat_to_attitude(*qa), None)
        return OnboardDcmUpdate(ev.t, ev.t_host, tuple(q), ev.roll, ev.pitch, ev.yaw)

    def second_opinion(self, i: int, err, t_imu: float) -> dict:
        """What the DCM says on axis ``i`` as an alert starts (ours minus the EKF is ``err``,
        deg): how far ours is from it, and which of the two it agrees with."""
        cmp = self.vs_ours
        e = cmp.own.last
        if e is None or cmp.compared_t is None or t_imu - cmp.compared_t > OPINION_FRESH_S:
            return {}
        # ours - DCM is e[i]; the EKF - DCM is e[i] - err[i]
        ours, ekf = abs(e[i]), abs(e[i] - err[i])
        return {
            "vs_onboard_dcm_deg": round(e[i], 3),
            "onboard_dcm_agrees_with": "ours" if ours < ekf else "autopilot",
        }

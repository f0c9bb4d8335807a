"""How the autopilot's own estimators fared, from what it says of them: its EKF's
innovation test ratios and flags (EKF_STATUS_REPORT, DataFlash XKF4 / NKF4 / EKF4), its
innovations where a log has them (XKF3 / NKF3 / EKF3, PX4's estimator_innovations / ekf2_innovations), and
vibration and clipping (VIBRATION, DataFlash VIBE). A judgement of the autopilot that
needs none of mavkin's estimates, so it stands where a log's IMU is too slow for ours to
be scored.

Thresholds are ArduPilot's: an innovation test ratio of 0.5 is where it warns and 1.0
where the EKF rejects the measurement; vibration over 30 m/s^2 is where its docs call
it a problem for the EKF, over 60 m/s^2 a danger.
"""

from __future__ import annotations

import math

from mavkin.events import EkfInnovations, EkfStatus, Event, VibrationReport

RATIOS = ("velocity", "pos_horiz", "pos_vert", "compass")
# the innovations' channels as the JSON names them, with their units
INNOVATIONS = ("velocity_horizontal_mps", "velocity_vertical_mps", "position_horizontal_m",
               "position_vertical_m", "magnetometer_gauss", "heading_deg")  # fmt: skip
RATIO_WARN, RATIO_REJECT = 0.5, 1.0
VIBE_HIGH, VIBE_BAD = 30.0, 60.0  # m/s^2
GAP_S = 10.0  # a longer hole between two reports: nothing is counted across it
GPS_GLITCHING = 32768  # EKF_STATUS_FLAGS


def innovation_sizes(ev: EkfInnovations) -> tuple[float, ...]:
    """The innovations' sizes in the order of :data:`INNOVATIONS`: the north-east length of
    velocity (m/s) and position (m), the vertical ones' magnitudes, the magnetometer's
    length (gauss), the heading's magnitude (deg); NaN where the log has no such field."""
    (vn, ve, vd), (pn, pe, pd) = ev.vel_ned, ev.pos_ned
    return (math.hypot(vn, ve), abs(vd), math.hypot(pn, pe), abs(pd), math.hypot(*ev.mag),
            abs(math.degrees(ev.heading)))  # fmt: skip


class AutopilotHealth:
    """Running maxima and time spent past the thresholds; bounded (a few numbers)."""

    def __init__(self) -> None:
        self.ekf_reports = 0
        self.ratio_max: dict[str, float | None] = dict.fromkeys(RATIOS)  # None: never sent
        self.warn_s = self.reject_s = self.glitch_s = 0.0
        self.flag_changes = 0
        self._flags: int | None = None
        self._ekf_last: tuple[float, float, bool] | None = None  # (ts, worst ratio, glitch)
        self.vibe_reports = 0
        self.vibe_max = 0.0
        self.vibe_high_s = self.vibe_bad_s = 0.0
        self._vibe_last: tuple[float, float] | None = None
        self._clips_done = 0  # clipping added in the boots before this one
        self._clip_first: int | None = None  # this boot's first count
        self._clip_last = 0
        # per innovation channel: reports, sum of squares, largest magnitude
        self._innov = {k: [0, 0.0, 0.0] for k in INNOVATIONS}

    def take(self, ev: Event, ts: float) -> None:
        """An EkfStatus, EkfInnovations or VibrationReport at session time ``ts`` (s);
        others are ignored."""
        if isinstance(ev, EkfStatus):
            self._ekf(ev, ts)
        elif isinstance(ev, VibrationReport):
            self._vibration(ev, ts)
        elif isinstance(ev, EkfInnovations):
            self._innovations(ev)

    def _innovations(self, ev: EkfInnovations) -> None:
        for k, v in zip(INNOVATIONS, innovation_sizes(ev), strict=True):
            if math.isfinite(v):  # NaN: a field this log does not have
                acc = self._innov[k]
                acc[0] += 1
                acc[1] += v * v
                acc[2] = max(acc[2], v)

    def _ekf(self, ev: EkfStatus, ts: float) -> None:
        self.ekf_reports += 1
        # a NaN ratio is one the EKF does not compute (PX4's without GPS): not a zero
        values = [v if math.isfinite(v) else None for v in
                  (ev.velocity, ev.pos_horiz, ev.pos_vert, ev.compass)]  # fmt: skip
        for k, v in zip(RATIOS, values, strict=True):
            if v is not None and (self.ratio_max[k] is None or v > self.ratio_max[k]):
                self.ratio_max[k] = v
        worst = max((v for v in values if v is not None), default=0.0)
        glitch = bool(ev.flags & GPS_GLITCHING)
        last = self._ekf_last
        if last is not None and 0.0 < ts - last[0] <= GAP_S:
            dt = ts - last[0]  # the state reported at the last report held until now
            self.warn_s += dt if last[1] >= RATIO_WARN else 0.0
            self.reject_s += dt if last[1] >= RATIO_REJECT else 0.0
            self.glitch_s += dt if last[2] else 0.0
        if last is None or ts > last[0]:
            self._ekf_last = (ts, worst, glitch)
        if self._flags is not None and ev.flags != self._flags:
            self.flag_changes += 1
        self._flags = ev.flags

    def _vibration(self, ev: VibrationReport, ts: float) -> None:
        self.vibe_reports += 1
        level = max(ev.levels)
        self.vibe_max = max(self.vibe_max, level)
        last = self._vibe_last
        if last is not None and 0.0 < ts - last[0] <= GAP_S:
            dt = ts - last[0]
            self.vibe_high_s += dt if last[1] >= VIBE_HIGH else 0.0
            self.vibe_bad_s += dt if last[1] >= VIBE_BAD else 0.0
        if last is None or ts > last[0]:
            self._vibe_last = (ts, level)
        clips = sum(ev.clipping)  # counts since boot: what the log adds is last - first
        if self._clip_first is None:
            self._clip_first = clips
        elif clips < self._clip_last:  # the counter started again: a reboot
            self._clips_done += self._clip_last - self._clip_first
            self._clip_first = clips
        self._clip_last = clips

    def as_dict(self) -> dict:
        """``ekf``, ``innovations`` and ``vibration`` (docs/api.md, "autopilot health");
        each None when the autopilot sent no such report."""
        r = lambda v, n=2: round(v, n) + 0.0  # noqa: E731
        ekf = None
        if self.ekf_reports:
            ekf = {
                "reports": self.ekf_reports,
                "test_ratio_max": {
                    k: None if v is None else r(v) for k, v in self.ratio_max.items()
                },
                "seconds_over_warning": r(self.warn_s, 1),
                "seconds_rejecting": r(self.reject_s, 1),
                "seconds_gps_glitch": r(self.glitch_s, 1),
                "flag_changes": self.flag_changes,
            }
        vibe = None
        if self.vibe_reports:
            vibe = {
                "reports": self.vibe_reports,
                "max_mps2": r(self.vibe_max, 1),
                "seconds_over_30": r(self.vibe_high_s, 1),
                "seconds_over_60": r(self.vibe_bad_s, 1),
                "clipping": self._clips_done + self._clip_last - (self._clip_first or 0),
            }
        innovations = None
        if any(n for n, _, _ in self._innov.values()):
            # a channel the EKF never fused is all zeros in the log: said as None
            innovations = {
                k: {"rms": r(math.sqrt(sq / n), 3), "max": r(mx, 3), "reports": n}
                if n and mx > 0.0 else None
                for k, (n, sq, mx) in self._innov.items()
            }  # fmt: skip
        return {"ekf": ekf, "innovations": innovations, "vibration": vibe}

"""Why mavkin and the autopilot disagree: the evidence of an alert, ranked, and its cause.

An alert's span (from ``lookback_s`` before it started to its end, or to now while it is
open; an alert that starts while others are active belongs to their episode, and its span
starts with the episode's first) is searched by one rule per cause. Each rule turns what the stream holds
(:class:`~mavkin.vehicle.evidence.Evidence`) into findings of strength 1 (hints) to 3
(the autopilot says so, or a measure far past its limit):

- ``vibration``: STATUSTEXT "Vibration compensation ON" (in force until its "OFF");
  VIBRATION levels at or above
  ``vibration_level`` (ArduPilot's own limit, 30 m/s^2); accelerometer clipping counts
  rising; our accelerometer noise at or above ``own_accel_noise`` sample to sample;
- ``gps_glitch``: STATUSTEXT "GPS Glitch" and the EKF's GPS-glitch flag (strength 2: the
  EKF's view, which a bad IMU gives too); a fix that jumped ``GPS_JUMP_M`` or more from
  where the last fix and its velocity put it (3: the GPS's own data); the EKF's
  position innovations at ``ekf_ratio`` of its limit; few satellites or a poor accuracy;
- ``compass``: a STATUSTEXT naming the compass (weak when it names the GPS too, as
  "GPS Glitch or Compass error" does); the EKF's compass innovations at ``ekf_ratio``;
  the magnetometer's field strength ``mag_deviation`` off its usual value, or its
  inclination ``mag_dip_deg``; SYS_STATUS reporting the magnetometer unhealthy;
- ``imu``: the IMU that feeds us repeating one sample for ``STUCK_MIN_S`` or more (a stuck
  sensor: real noise changes the last bit of a sample at every read); SYS_STATUS reporting a gyro or accelerometer unhealthy;
  as a hint, our tilt reference weighing under half for ``poor_reference_s`` seconds
  (the accelerometer does not fit the GPS velocity changes).

Causes rank by their strongest finding, then by the sum of their strengths. Which
estimate is wrong comes from the autopilot's onboard DCM (the second opinion at the
alert's start: the one it agrees with is right); without one, from the symptoms (EKF
lane switches and innovations point at the autopilot, a stuck IMU feeding us at us).
The cause reads "<who> is degraded by <cause>", with the EKF's lane switches after it
("; it switched lanes at ..." when the EKF is the one degraded).
"""

from __future__ import annotations

import re
import statistics
from dataclasses import dataclass

from mavkin.vehicle.evidence import GPS_JUMP_M, Evidence
from mavkin.vehicle.refusals import COMPASS_REFUSED
from mavkin.vehicle.silence import AP_MISSING, GPS_MISSING, IMU_MISSING

# silence alerts, and the one rule whose evidence explains that stream stopping
SILENCES = {GPS_MISSING: "gps_glitch", IMU_MISSING: "imu", AP_MISSING: None}

VIBRATION_TEXT = re.compile(r"vibration compensation (on|off)", re.I)
LANE_TEXT = re.compile(r"lane switch|switching to lane|primary changed", re.I)
GPS_TEXT = re.compile(r"gps glitch", re.I)
COMPASS_TEXT = re.compile(r"compass|\bmag\b.*(anomaly|error|fail|inconsistent)", re.I)
LABELS = {
    "vibration": "vibration",
    "gps_glitch": "a GPS glitch",
    "compass": "compass interference",
    "imu": "a stuck or failing IMU",
}
WHO = {"autopilot": "the autopilot's EKF", "ours": "mavkin's estimate"}
MAX_EVIDENCE = 8
STUCK_MIN_S = 0.5  # s of one repeated IMU sample that make a stuck sensor


@dataclass
class DiagnosisSettings:
    """Thresholds of the rules (SI units; EKF ratios: 1.0 is the EKF's rejection limit)."""

    lookback_s: float = 10.0  # evidence this long before an alert starts belongs to it
    vibration_level: float = 30.0  # m/s^2, VIBRATION: ArduPilot's "may have problems" level
    own_accel_noise: float = 1.0  # m/s^2, 1 sigma sample to sample, of the IMU that feeds us
    ekf_ratio: float = 0.5  # an innovation test ratio this high: the EKF struggles
    mag_deviation: float = 0.25  # fraction: the field strength this far off its usual value
    mag_dip_deg: float = 10.0  # deg: the field's inclination this far off its usual value
    gps_h_acc_m: float = 5.0
    gps_min_satellites: int = 6
    poor_reference: float = 0.5  # 1 - our tilt reference's weight: this high, the gyro bias is held
    poor_reference_s: int = 3  # seconds of it in an alert's span


@dataclass(slots=True)
class Finding:
    rule: str  # a cause (LABELS) or "ekf" (a symptom of the autopilot's EKF)
    strength: int  # 1 a hint .. 3 conclusive
    t_s: float | None  # session time of the evidence, or None for a span's worst value
    text: str

    def as_dict(self) -> dict:
        t = None if self.t_s is None else round(self.t_s, 3)
        return {"rule": self.rule, "strength": self.strength, "t_s": t, "text": self.text}


def _texts(ev: Evidence, t0: float, t1: float, pattern: re.Pattern):
    return [
        m
        for m in ev.messages
        if t0 <= m.t_s <= t1 and m.source == "STATUSTEXT" and pattern.search(m.text)
    ]


def _peak(rule: str, strength: int, rows: list, col: int, limit: float, words) -> list[Finding]:
    """A finding when the worst (largest) value of column ``col`` of per-second ``rows``
    reaches ``limit``; ``words(value)`` says it."""
    if not rows:
        return []
    worst = max(rows, key=lambda r: r[col])
    return [Finding(rule, strength, worst[0], words(worst[col]))] if worst[col] >= limit else []


def _vibration_compensation(ev: Evidence, t0: float, t1: float) -> list[Finding]:
    """ArduPilot's "Vibration compensation ON" holds until its "OFF": on in the span if it
    was turned on in it, or was on when the span began."""
    on = None
    for m in _texts(ev, -1e18, t1, VIBRATION_TEXT):
        if m.text.lower().endswith("on"):
            on = on if on is not None and on.t_s >= t0 else m
        elif m.t_s < t0:
            on = None
    if on is None:
        return []
    return [Finding("vibration", 3, on.t_s, f"the autopilot: {on.text!r} at {on.t_s:.1f} s")]


def vibration(ev: Evidence, t0: float, t1: float, s: DiagnosisSettings) -> list[Finding]:
    out = _vibration_compensation(ev, t0, t1)
    rows = ev.vibration.between(t0, t1)
    out += _peak("vibration", 3, rows, 1, s.vibration_level,
                 lambda v: f"vibration {v:.1f} m/s^2 (VIBRATION; {s.vibration_level:g} is "
                 "ArduPilot's limit)")  # fmt: skip
    if rows and rows[-1][2] > rows[0][2]:
        clips, span = rows[-1][2] - rows[0][2], rows[-1][0] - rows[0][0] + 1
        out.append(
            Finding("vibration", 3, rows[0][0], f"{clips:.0f} accelerometer clips in {span:.0f} s")
        )
    source = ev.imu_source or "the IMU"
    out += _peak("vibration", 2, ev.own.between(t0, t1), 1, s.own_accel_noise,
                 lambda v: f"{source} accelerometer noise {v:.1f} m/s^2 sample to sample")  # fmt: skip
    return out


def gps_glitch(ev: Evidence, t0: float, t1: float, s: DiagnosisSettings) -> list[Finding]:
    out = [
        Finding("gps_glitch", 2, m.t_s, f"the autopilot: {m.text!r}")
        for m in _texts(ev, t0, t1, GPS_TEXT)[:1]
    ]
    # the EKF's view (its GPS innovations failing: the IMU may be to blame), not the GPS's
    out += [
        Finding("gps_glitch", 2, m.t_s, "the autopilot's EKF flagged a GPS glitch")
        for m in ev.messages
        if t0 <= m.t_s <= t1 and m.source == "EKF_STATUS_REPORT" and "+GPS glitch" in m.text
    ][:1]
    rows = ev.gps.between(t0, t1)
    if rows:
        jump = max(rows, key=lambda r: r[1])
        if jump[1] >= GPS_JUMP_M:
            out.append(
                Finding(
                    "gps_glitch", 3, jump[0],
                    f"the GPS position jumped {jump[1]:.0f} m from where its velocity put it",
                )
            )  # fmt: skip
        acc = max(rows, key=lambda r: r[2])
        if acc[2] >= s.gps_h_acc_m:
            out.append(Finding("gps_glitch", 1, acc[0], f"GPS accuracy {acc[2]:.1f} m"))
        sats = max(rows, key=lambda r: r[3])
        if -sats[3] < s.gps_min_satellites:
            out.append(Finding("gps_glitch", 1, sats[0], f"{-sats[3]:.0f} GPS satellites"))
    out += _peak("gps_glitch", 2, ev.ekf.between(t0, t1), 2, s.ekf_ratio,
                 lambda v: f"the EKF's position innovations at {v:.2f} of its limit")  # fmt: skip
    return out


def compass(ev: Evidence, t0: float, t1: float, s: DiagnosisSettings) -> list[Finding]:
    out = []
    for m in _texts(ev, t0, t1, COMPASS_TEXT)[:1]:
        if m.severity <= 4:  # not "MAG0 yaw alignment complete" and the like
            both = GPS_TEXT.search(m.text) is not None  # "GPS Glitch or Compass error"
            out.append(Finding("compass", 1 if both else 3, m.t_s, f"the autopilot: {m.text!r}"))
    out += _peak("compass", 2, ev.ekf.between(t0, t1), 4, s.ekf_ratio,
                 lambda v: f"the EKF's compass innovations at {v:.2f} of its limit")  # fmt: skip
    ref = ev.mag_reference()
    if ref:
        out += _peak("compass", 3, ev.own.between(t0, t1), 3, s.mag_deviation,
                     lambda v: f"the magnetometer's field strength {100 * v:.0f} % off its "
                     f"usual {ref:.2f} gauss")  # fmt: skip
        # the inclination as it is through the span (a second's worst is often a turn's
        # moment of attitude error): the median of the seconds' worst, and the worst
        rows = [r for r in ev.own.between(t0, t1) if r[4] > 0.0]
        typical = statistics.median(r[4] for r in rows) if rows else 0.0
        if typical >= s.mag_dip_deg:
            worst = max(rows, key=lambda r: r[4])
            out.append(Finding(
                "compass", 3, worst[0],
                f"the magnetometer's field inclination {typical:.0f} deg off its usual "
                f"{ev.dip_reference():.0f} deg through the span (at most {worst[4]:.0f})",
            ))  # fmt: skip
    out += [
        Finding("compass", 3, t, f"the autopilot: {text}")
        for t, text in ev.unhealthy_between(t0, t1)
        if "magnetometer" in text.split("healthy again")[0]
    ][:1]
    return out


def imu(ev: Evidence, t0: float, t1: float, s: DiagnosisSettings) -> list[Finding]:
    out = []
    for start, end, n in ev.stuck:
        if end >= t0 and start <= t1 and end - start >= STUCK_MIN_S:
            out.append(
                Finding(
                    "imu", 3, start,
                    f"{ev.imu_source or 'the IMU'} repeated one sample {n} times "
                    f"({end - start:.1f} s)",
                )
            )  # fmt: skip
            break
    for t, text in ev.unhealthy_between(t0, t1):
        bad = text.split("healthy again")[0]
        if "gyro" in bad or "accelerometer" in bad:
            out.append(Finding("imu", 3, t, f"the autopilot: {text}"))
            break
    # our tilt reference weighed under half for seconds: the accelerometer's integral
    # does not fit the GPS velocity changes (or |f| is far from g without GPS). Vibration
    # does that too, so it is a hint: it names the cause only when nothing else is found
    poor = [r for r in ev.own.between(t0, t1) if r[2] >= s.poor_reference]
    if len(poor) >= s.poor_reference_s:
        out.append(
            Finding(
                "imu", 1, poor[0][0],
                f"{ev.imu_source or 'the IMU'}'s accelerometer disagreed with the GPS velocity "
                f"(or with g) for {len(poor)} s: our tilt reference weighed less than "
                f"{1.0 - s.poor_reference:.1f}",
            )
        )  # fmt: skip
    return out


def ekf_symptoms(ev: Evidence, t0: float, t1: float, s: DiagnosisSettings) -> list[Finding]:
    """Not causes: signs that the autopilot's EKF itself struggled."""
    lanes = _texts(ev, t0, t1, LANE_TEXT)
    switches = sorted({round(m.t_s, 1) for m in lanes if "changed" not in m.text.lower()}) or (
        sorted({round(m.t_s, 1) for m in lanes})
    )
    out = []
    if switches:
        times = ", ".join(f"{t:.1f}" for t in switches)
        out.append(
            Finding("ekf", 3, switches[0], f"the autopilot's EKF switched lanes at {times} s")
        )
    out += _peak("ekf", 2, ev.ekf.between(t0, t1), 1, s.ekf_ratio,
                 lambda v: f"the EKF's velocity innovations at {v:.2f} of its limit")  # fmt: skip
    return out


RULES = (vibration, gps_glitch, compass, imu)


def diagnose(alert: dict, ev: Evidence, now: float, s: DiagnosisSettings, active=()) -> dict:
    """``{"cause": str | None, "evidence": [finding dicts, ranked]}`` of an alert (session
    times ``start_s``, ``end_s``; ``now`` ends the span of an open one). As it starts,
    ``active`` (the alerts open then) gives it its episode: ``episode_start_s`` is set."""
    if alert.get("end_s") is None and "episode_start_s" not in alert:
        # one that starts while others are open suffers from what they suffer from (a
        # stuck IMU's heading error outlives the IMU): its evidence starts with theirs
        alert["episode_start_s"] = min(
            [
                alert["start_s"],
                *(a.get("episode_start_s", a["start_s"]) for a in active if a is not alert),
            ]
        )
    t0 = alert.get("episode_start_s", alert["start_s"]) - s.lookback_s
    t1 = alert["end_s"] if alert.get("end_s") is not None else now
    by_cause: dict[str, list[Finding]] = {}
    for rule in RULES:
        found = rule(ev, t0, t1, s)
        if found:
            by_cause[found[0].rule] = sorted(found, key=lambda f: -f.strength)
    ranked = sorted(
        by_cause.items(),
        key=lambda kv: (
            -kv[1][0].strength,
            -sum(f.strength for f in kv[1]),
            list(LABELS).index(kv[0]),
        ),
    )
    symptoms = ekf_symptoms(ev, t0, t1, s)
    evidence = [f for _, fs in ranked for f in fs] + symptoms
    agrees = alert.get("onboard_dcm_agrees_with")
    if agrees == "ours":
        who = "autopilot"
    elif agrees == "autopilot":
        who = "ours"
    elif symptoms:
        who = "autopilot"
    elif "imu" in by_cause and by_cause["imu"][0].text.find("repeated") >= 0:
        who = "ours"
    else:
        who = None
    name = WHO.get(who, "one of the two estimates")
    cause = None
    if alert.get("axis") in SILENCES:
        # a stream that stopped degrades no estimate: its cause is only what would stop
        # that stream, and only when the evidence says so
        rule = SILENCES[alert["axis"]]
        if rule in by_cause:
            cause = f"{LABELS[rule]} at the time"
        return {
            "cause": cause,
            "evidence": [f.as_dict() for f in by_cause.get(rule, [])][:MAX_EVIDENCE],
        }
    if alert.get("axis") == COMPASS_REFUSED:
        # no estimate is degraded (the refusal is what keeps ours whole): what is wrong
        cause = "mavkin's estimate refuses the compass"
        if ranked:
            cause += f" ({LABELS[ranked[0][0]]})"
        return {"cause": cause, "evidence": [f.as_dict() for f in evidence[:MAX_EVIDENCE]]}
    if ranked:
        cause = f"{name} is degraded by {LABELS[ranked[0][0]]}"
        if len(ranked) > 1 and ranked[1][1][0].strength >= 2:  # a hint alone names nothing
            cause += f" (and {LABELS[ranked[1][0]]})"
    elif symptoms:
        cause = "the autopilot's EKF is degraded"
    lanes = [f for f in symptoms if f.text.startswith("the autopilot's EKF switched lanes")]
    if cause is not None and lanes:
        said = lanes[0].text.removeprefix("the autopilot's EKF ")
        cause += "; it " + said if who == "autopilot" else "; " + lanes[0].text
    return {"cause": cause, "evidence": [f.as_dict() for f in evidence[:MAX_EVIDENCE]]}

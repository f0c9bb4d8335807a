"""Silence alerts that mean something: spells of one kind close together are one alert
that counts them; a silence's cause is only what would stop that stream."""

from __future__ import annotations

from mavkin.events import VibrationReport
from mavkin.vehicle.diagnosis import DiagnosisSettings, diagnose
from mavkin.vehicle.divergence import EPISODE_GAP_S, AlertSettings, DivergenceMonitor
from mavkin.vehicle.evidence import Evidence


def test_spells_closer_than_the_gap_are_one_alert_with_their_count_and_sum():
    m = DivergenceMonitor(AlertSettings())
    for start in (10.0, 20.0, 40.0):  # 3 s silences, 7 and 17 s apart
        m.raise_silence("gps_missing", start + 3.0, start)
        m.clear_silence("gps_missing", start + 3.0)
    later = 43.0 + EPISODE_GAP_S + 1.0  # past the gap: a new alert
    m.raise_silence("gps_missing", later + 3.0, later)
    m.clear_silence("gps_missing", later + 3.0)
    m.raise_silence("imu_missing", 41.0, 41.0)  # another kind: its own alert
    alerts = m.all_alerts()
    assert [(a["axis"], a["start_s"], a["count"]) for a in alerts] == [
        ("gps_missing", 10.0, 3), ("imu_missing", 41.0, 1), ("gps_missing", later, 1),
    ]  # fmt: skip
    assert alerts[0]["end_s"] == 43.0 and alerts[0]["silent_s"] == 9.0
    assert m.closed_total == 2  # the open imu_missing is not closed


def test_a_silence_is_not_blamed_on_evidence_about_something_else():
    ev = Evidence()
    s = DiagnosisSettings()
    # the only evidence: heavy vibration, which degrades an estimate but stops no GPS
    for t in range(10):
        ev.take(VibrationReport(1, 1, t, t, (90.0, 90.0, 90.0), (0, 0, 0)), float(t))
    div = {"axis": "roll", "start_s": 6.0, "end_s": 9.0, "peak_deg": 7.0}
    assert "vibration" in diagnose(div, ev, 9.0, s)["cause"]
    alert = {"axis": "gps_missing", "start_s": 6.0, "end_s": 9.0, "peak_deg": None}
    assert diagnose(alert, ev, 9.0, s)["cause"] is None


def test_a_stream_slow_by_design_is_not_silent_between_its_reports_but_is_when_it_stops():
    from mavkin.vehicle.silence import GPS_MISSING, SilenceWatch

    m = DivergenceMonitor(AlertSettings())
    w = SilenceWatch(m, silence_s=2.0, gps_silence_s=3.0)
    raised = []
    t = 0.0
    for _ in range(60):  # GPS every 4 s (a slow link), the IMU at 10 Hz
        w.gps(t, t)
        for k in range(40):
            raised += w.imu(t + 0.1 * k, t + 0.1 * k)
        t += 4.0
    # 4 s apart, past the 3 s floor, is this stream's cadence once two reports taught it
    # (before the second, the floor is all there is to go by)
    assert [a[1]["start_s"] for a in raised if a[0] == "start"] == [0.0]
    raised = []
    for k in range(200):  # then it stops: silent after three of its intervals (12 s)
        raised += w.imu(t + 0.1 * k, t + 0.1 * k)
    assert [(a[1]["axis"], round(a[1]["silent_s"])) for a in raised] == [(GPS_MISSING, 12)]

"""The flight summary (``summary`` of each vehicle in the analyze JSON) on every real log
in ../shared/data, each fact read again here from the log itself with pymavlink or
pyulog; and the summary's own rules on made-up facts."""

from __future__ import annotations

import contextlib
import io
import math

import pytest
from mavkin.commands.analyze import analyze
from mavkin.events import Battery, EkfStatus, FlightMode, GpsFix, Heartbeat, StatusText
from mavkin.vehicle.flight import R_EARTH, FlightSummary

from .conftest import shared_log
from .log_facts import facts_of

REAL = [
    "copter_real_cmac_dronekit_flight.tlog",
    "sub_real_ardusub_small.tlog",
    "copter_real_ardudiscuss_pixhawk_althold_fall.bin",
    "copter_real_ardudiscuss_pixhawk_althold_hover.bin",
    "copter_real_dronekit_la_log171.bin",
    "copter_real_px4_cubeorange_takeoff_land.ulg",
    "copter_real_px4_fmuv6c_stabilized_nogps.ulg",
]


def _close(ours: dict | None, theirs: tuple | None, tol: float) -> None:
    if theirs is None:
        assert ours is None
        return
    assert ours is not None
    assert abs(ours["min"] - theirs[0]) <= tol and abs(ours["max"] - theirs[1]) <= tol, (
        ours,
        theirs,
    )


@pytest.mark.parametrize("name", REAL)
def test_the_summary_of_each_real_log_is_what_the_log_holds(name):
    path = shared_log(name)
    r = analyze(path, progress=False)
    (v,) = r["vehicles"]
    s, f = v["summary"], facts_of(path)
    # the modes in the order entered, each as often as it was entered
    entered = {}
    for m in f.modes:
        entered[m] = entered.get(m, 0) + 1
    assert [(m["mode"], m["entered"]) for m in s["modes"]] == list(entered.items())
    assert s["arms"] == f.arms
    assert sum(m["seconds"] for m in s["modes"]) <= s["duration_s"] + 0.2
    if s["armed_s"] is not None:
        assert 0 <= s["armed_s"] <= s["duration_s"] + 0.1
    if f.firmware is not None:
        assert s["vehicle"]["firmware"] == f.firmware
    # GPS: the 3D fixes, their distance, speed, altitude, satellites, HDOP
    g = s["gps"]
    assert g["fixes_3d"] == f.fixes
    if f.fixes:
        assert s["distance_m"] == pytest.approx(f.distance, rel=0.01, abs=1.0)
        assert s["speed_max_mps"] == pytest.approx(f.speed, abs=0.06)
        _close(s["altitude_m"]["amsl"], f.amsl, 0.06)
        _close(g["satellites"], f.sats, 0)
        _close(g["hdop"], f.hdop, 0.006)
    else:
        assert s["distance_m"] is None and s["altitude_m"] is None
    if f.rel is not None:
        _close(s["altitude_m"]["relative"], f.rel, 0.06)
    b = s["battery"]
    if f.volt is None:
        assert b is None
    else:
        _close(b["voltage_v"], f.volt, 0.006)
        assert b["current_max_a"] == pytest.approx(f.current, abs=0.006)
        assert b["used_mah"] == (None if f.used is None else pytest.approx(f.used, abs=0.5))
        assert b["remaining_pct"] == (None if f.remaining is None else round(f.remaining))
    assert s["warnings"]["count"] == f.warnings
    assert s["warnings"]["more"] == max(0, f.warnings - 10)
    # how the autopilot's own estimator fared, by its own reports
    h = v["autopilot_health"]
    if f.ekf_max is None:
        assert h["ekf"] is None
    else:
        m = h["ekf"]["test_ratio_max"]
        got = (m["velocity"], m["pos_horiz"], m["pos_vert"], m["compass"])
        assert [g is None for g in got] == [e is None for e in f.ekf_max]
        for g, e in zip(got, f.ekf_max, strict=True):
            assert g is None or g == pytest.approx(e, abs=0.006)
    # the EKF's innovations, each channel's RMS and largest, none for a channel never fused
    if not f.innov:
        assert h["innovations"] is None
    else:
        for k, sizes in f.innov.items():
            got = h["innovations"][k]
            if max(sizes) == 0.0:
                assert got is None, k
                continue
            rms = math.sqrt(sum(x * x for x in sizes) / len(sizes))
            assert got["reports"] == len(sizes), k
            assert got["rms"] == pytest.approx(rms, abs=6e-4) and got["max"] == pytest.approx(
                max(sizes), abs=6e-4
            ), (k, got, rms, max(sizes))
        for k in set(h["innovations"]) - set(f.innov):  # a field the log does not have
            assert h["innovations"][k] is None, k
    if f.vibe_max is None:
        assert h["vibration"] is None
    else:
        assert h["vibration"]["max_mps2"] == pytest.approx(f.vibe_max, abs=0.06)
        assert h["vibration"]["clipping"] == f.clipping()
    # no silence alert for a stream the log never had
    for a in v["alerts"]:
        if a["axis"] == "gps_missing":
            assert f.fixes > 0, a


def test_a_low_rate_log_is_summarised_and_judged_by_what_it_has_and_nothing_uncomputed_is_drawn():
    """The CMAC flight's RAW_IMU comes at 3 Hz: ours is not scored, and then nothing of
    ours is shown as if it were (no accelerometer bias, compass lag, our line or the
    difference plot), while the flight itself is told whole."""
    from mavkin.commands.analyze import format_table
    from mavkin.outlets.report import html_report

    path = shared_log("copter_real_cmac_dronekit_flight.tlog")
    r = analyze(path, progress=False, keep_pipelines=True)
    (v,) = r["vehicles"]
    a = v["attitude"]
    assert a["reason"] and a["vs_autopilot"] is None
    assert a["accel_bias"] is None and a["mag_delay_s"] is None
    assert a["estimator_diagnostics"] is None
    table = format_table(r)
    assert "accelerometer bias" not in table and "behind the gyro" not in table
    assert "modes: STABILIZE" in table and "armed" in table and "battery:" in table
    page = html_report(r, r.pop("_pipelines"))
    assert "Ours minus the autopilot" not in page
    assert "<ul class=flight>" in page and "STABILIZE" in page
    # the autopilot judged by its own reports instead: its EKF's test ratios over time,
    # and its two estimators against each other
    assert "innovation test ratios" in page
    assert a["onboard_dcm_vs_autopilot"]["samples"] > 1000
    assert "onboard DCM vs autopilot" in table


# ----------------------------------------------------------- the rules themselves


def _hb(t, mode, armed, vtype=2):
    return Heartbeat(1, 1, t, t, vtype, 3, 1 | (128 if armed else 0), mode, 4, 3)


def test_mode_and_armed_times_count_only_between_facts_and_not_across_a_hole():
    s = FlightSummary()
    for t in range(0, 11):  # STABILIZE (0) disarmed 0-10 s
        s.take(_hb(t, 0, False), float(t))
    for t in range(11, 31):  # GUIDED (4) armed 11-30 s
        s.take(_hb(t, 4, True), float(t))
    s.take(_hb(60, 4, True), 60.0)  # a 30 s hole: not counted
    s.take(_hb(61, 9, False), 61.0)  # LAND disarmed
    d = s.as_dict(61.0)
    assert [(m["mode"], m["entered"]) for m in d["modes"]] == [
        ("STABILIZE", 1), ("GUIDED", 1), ("LAND", 1),
    ]  # fmt: skip
    # STABILIZE holds 0-11 (the switch is seen at 11), GUIDED 11-30 and 60-61
    assert [m["seconds"] for m in d["modes"]] == [11.0, 20.0, 0.0]
    assert d["armed_s"] == 20.0 and d["arms"] == 1
    assert d["now"]["mode"] == "LAND" and d["now"]["armed"] is False


def test_interleaved_streams_do_not_count_time_twice():
    s = FlightSummary()
    s.take(_hb(0, 0, True), 0.0)
    for i in range(100):  # a 10 Hz stream and a late 1 Hz one, out of step
        t = 0.1 * i
        s.take(Battery(1, 1, t, t, 12.0, 1.0, None, None), t)
        if i % 10 == 5:
            s.take(StatusText(1, 1, t - 0.3, t - 0.3, 6, "x"), t - 0.3)
    assert s.as_dict(9.9)["armed_s"] == pytest.approx(9.9)


def test_distance_is_the_great_circle_steps_between_3d_fixes():
    s = FlightSummary()
    lat0, lon0 = math.radians(47.0), math.radians(8.0)
    for i in range(11):  # 10 steps of 100 m north, with a 2D fix between that is not counted
        fix = 3 if i != 5 else 2
        lat = lat0 + i * 100.0 / R_EARTH
        ev = GpsFix(1, 1, i, i, lat, lon0 + (0.01 if fix == 2 else 0.0), 500.0 + i, None,
                    5.0, 0.0, fix, None, None, 12, "GPS_RAW_INT", i, 0.9)  # fmt: skip
        s.take(ev, float(i))
        if fix == 3:  # as the pipeline places the fixes it takes
            s.place(ev)
    d = s.as_dict(10.0)
    assert d["distance_m"] == pytest.approx(1000.0, abs=0.5)
    assert d["gps"]["fixes_3d"] == 10 and d["gps"]["fix_best"] == 3
    assert d["altitude_m"]["relative"] == {"min": 0.0, "max": 10.0}
    assert d["altitude_m"]["relative_from"] == "GPS above its first 3D fix"


def test_failsafes_are_warnings_that_say_so_and_not_that_one_ended():
    s = FlightSummary()
    texts = [(4, "Throttle failsafe off"), (2, "Radio Failsafe"), (6, "Radio Failsafe Cleared"),
             (3, "ERR FAILSAFE_BATT: code 1"), (6, "ERR FAILSAFE_BATT: resolved"), (3, "PreArm: x")]  # fmt: skip
    for i, (sev, text) in enumerate(texts):
        s.take(StatusText(1, 1, i, i, sev, text), float(i))
    d = s.as_dict(6.0)
    assert [x["text"] for x in d["failsafes"]["first"]] == [
        "Radio Failsafe",
        "ERR FAILSAFE_BATT: code 1",
    ]
    assert d["warnings"]["count"] == 4


def test_a_logs_bare_mode_number_is_named_by_the_type_it_says_later():
    s = FlightSummary()
    s.take(FlightMode(1, 1, 0, 0, 4, None, True), 0.0)  # before the firmware banner
    s.take(Heartbeat(1, 1, 0.5, 0.5, 1, 3, 0, 0, 0, 3), 0.5)  # a log's stand-in: type only
    s.take(FlightMode(1, 1, 1, 1, 10, None, None), 1.0)
    assert [m["mode"] for m in s.as_dict(1.0)["modes"]] == ["ACRO", "AUTO"]  # ArduPlane's 4, 10


def test_the_autopilots_health_counts_time_past_its_own_thresholds_and_clipping_by_boot():
    from mavkin.events import EkfStatus, VibrationReport
    from mavkin.vehicle.autopilot_health import AutopilotHealth

    h = AutopilotHealth()
    for i in range(21):  # 1 Hz: ratios 0.6 for 0-9 s, 1.2 for 10-14 s, 0.1 after
        ratio = 0.6 if i < 10 else 1.2 if i < 15 else 0.1
        h.take(
            EkfStatus(1, 1, i, i, 32768 if i == 3 else 0, 0.1, ratio, 0.0, float("nan"), 0.0),
            float(i),
        )
    clips = [
        0,
        5,
        9,
        2,
        4,
    ]  # 9 added, then a reboot, then 2 more (the first after it counts from 2)
    for i, c in enumerate(clips):
        h.take(
            VibrationReport(1, 1, i, i, (10.0, 70.0 if i == 1 else 20.0, 5.0), (c, 0, 0)), float(i)
        )
    d = h.as_dict()
    e = d["ekf"]
    assert e["test_ratio_max"] == {
        "velocity": 0.1,
        "pos_horiz": 1.2,
        "pos_vert": 0.0,
        "compass": None,
    }
    assert e["seconds_over_warning"] == 15.0 and e["seconds_rejecting"] == 5.0
    assert e["seconds_gps_glitch"] == 1.0 and e["flag_changes"] == 2
    v = d["vibration"]
    assert v["max_mps2"] == 70.0 and v["seconds_over_60"] == 1.0 and v["seconds_over_30"] == 1.0
    assert v["clipping"] == 9 + 2


def test_the_autopilots_two_estimators_are_compared_and_the_odd_one_is_named():
    """On the ArduDiscuss hover, ours is 5.5 deg from the onboard DCM in roll and 1 deg
    from the EKF: the DCM against the EKF, read here from ATT and AHR2 of the same
    instants, is the third side, and the table names the DCM as the odd one out."""
    from mavkin.commands.analyze import format_table
    from pymavlink import DFReader

    path = shared_log("copter_real_ardudiscuss_pixhawk_althold_hover.bin")
    with contextlib.redirect_stderr(io.StringIO()):
        r = DFReader.DFReader_binary(path, zero_time_base=True)
        att, ahr = [], []
        while (m := r.recv_match(type={"ATT", "AHR2"})) is not None:
            if m.get_type() == "ATT":
                att.append((m.TimeUS, m.Roll))
            elif m.get_type() == "AHR2" and att and abs(m.TimeUS - att[-1][0]) <= 60_000:
                ahr.append((m.Roll - att[-1][1] + 180) % 360 - 180)
    rms = math.sqrt(sum(d * d for d in ahr) / len(ahr))
    rep = analyze(path, progress=False)
    got = rep["vehicles"][0]["attitude"]["onboard_dcm_vs_autopilot"]
    assert got["samples"] == len(ahr) and got["roll_rms_deg"] == pytest.approx(rms, abs=0.01)
    assert "its onboard DCM is the odd one out" in format_table(rep)


def test_the_ekf_status_in_words_names_what_is_missing():
    from mavkin.vehicle.flight import ekf_words

    assert ekf_words(831) == "good"  # ArduPilot SITL's, flying: every need set
    assert ekf_words(831 & ~16 & ~32) == "no horizontal position, no vertical position"
    assert ekf_words(831 | 32768) == "good; GPS glitch"
    assert ekf_words(1024 | 831) == "uninitialised"
    s = FlightSummary()
    s.take(EkfStatus(1, 1, 0, 0, 831 & ~2, 0.1, 0.1, 0.1, 0.1, 0.0), 0.0)
    assert s.as_dict(0.0)["now"]["ekf"] == "no horizontal velocity"


def test_an_ekf2_status_of_16_bits_is_read_as_it_is_and_never_as_uninitialised():
    """EKF2's NKF4.SS in these ArduCopter 3.4 logs is 16 bits wide, from before the
    "initialised" bit 16 existed: the EKF is judged by the bits it has (attitude,
    velocities, positions: all set in every record, read here with pymavlink)."""
    from pymavlink import DFReader

    path = shared_log("copter_real_ardudiscuss_pixhawk_althold_hover.bin")
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        r = DFReader.DFReader_binary(path, zero_time_base=True)
        assert r.formats[r.name_to_id["NKF4"]].format[11] == "H"  # SS, the 12th field
        ss, n = set(), 0
        while (m := r.recv_match(type="NKF4")) is not None:
            ss.add(m.SS)
            n += 1
    assert ss and all(v & 0b111111 == 0b111111 for v in ss), ss
    (v,) = analyze(path, progress=False)["vehicles"]
    assert v["summary"]["now"]["ekf"] == "good"
    assert v["autopilot_health"]["ekf"]["reports"] == n


@pytest.mark.parametrize(
    "name",
    ["copter_real_dronekit_la_log171.bin", "copter_real_ardudiscuss_pixhawk_althold_hover.bin",
     "copter_real_px4_cubeorange_takeoff_land.ulg", "copter_real_cmac_dronekit_flight.tlog"],
)  # fmt: skip
def test_the_report_draws_the_ekfs_innovations_over_time_where_the_log_has_them(name):
    """The largest of each second, per channel: over the log, their largest is the
    largest the log holds (read again here); the report draws a panel for each channel
    the EKF fused, and no figure for a log without innovations (a tlog)."""
    from mavkin.outlets.report import html_report
    from mavkin.vehicle.autopilot_health import INNOVATIONS

    path = shared_log(name)
    r = analyze(path, progress=False, keep_pipelines=True)
    pipes = r.pop("_pipelines")
    rows = list(pipes[1].evidence.innovations.rows)
    page = html_report(r, pipes)
    f = facts_of(path)
    if not f.innov:
        assert rows == [] and "its innovations (measurement minus prediction)" not in page
        return
    assert "its innovations (measurement minus prediction)" in page
    for i, k in enumerate(INNOVATIONS, 1):
        drawn = max(row[i] for row in rows)
        if k in f.innov:
            assert drawn == pytest.approx(max(f.innov[k]), rel=1e-6), k
        else:
            assert math.isnan(drawn), k
    # the figure has a line for each channel the log fused and none for the others (the
    # hover log's EKF2 fuses the heading, never the magnetometer's three axes)
    caption = page.index("its innovations (measurement minus prediction)")
    figure = page[page.rindex("<figure", 0, caption) : caption]
    for k, label in (("magnetometer_gauss", "magnetometer"), ("heading_deg", "heading")):
        fused = k in f.innov and max(f.innov[k]) > 0.0
        assert (label in figure) == fused, (k, fused)

"""The logs in ../shared/data through ingestion and analysis, with every oddity counted."""

import numpy as np
import pytest
from mavkin.commands.analyze import analyze
from mavkin.sources.tlog import TlogSource

from .conftest import ingest_all, shared_log


@pytest.fixture(scope="module")
def copter_report():
    return analyze(shared_log("copter_real_cmac_dronekit_flight.tlog"), progress=False)


@pytest.fixture(scope="module")
def sub_report():
    return analyze(shared_log("sub_real_ardusub_small.tlog"), progress=False)


def test_real_copter_ingestion_counts_every_oddity():
    ing, events = ingest_all(
        TlogSource(shared_log("copter_real_cmac_dronekit_flight.tlog")).chunks()
    )
    st = ing.framer.stats
    assert st.v1_frames > 70_000 and st.v2_frames == 0
    # message 142 changed its definition: its CRC fails with today's dialect
    assert st.bad_crc[142] > 1000 and sum(st.bad_crc.values()) == st.bad_crc[142]
    assert set(ing.vehicles) == {1}
    assert ing.vehicles[1].autopilot_compid == 1
    # the radio (51/68) and the ground station (255/0) are other senders
    assert ing.stats.other_senders["255/0"] > 0
    assert ing.vehicles[1].reboots == 1


def test_real_copter_analysis(copter_report):
    r = copter_report
    (v,) = r["vehicles"]
    assert v["sysid"] == 1 and v["reboots"] == 1 and len(v["segments"]) == 2
    a = v["attitude"]
    # about 3 Hz of RAW_IMU: the numbers would mean nothing, and mavkin says so
    assert a["vs_autopilot"] is None and "below 10 Hz" in a["reason"]
    assert a["imu_rate_hz"] < 10
    # the dead reckoning runs on our heading: not scored either, and says so
    assert v["dead_reckoning"]["vs_gps"] is None and "heading" in v["dead_reckoning"]["reason"]
    assert v["alerts"] == []  # no divergence alarms from an estimate that means nothing
    assert r["messages"]["RAW_IMU"] == 2856
    assert r["framing"]["bad_crc_by_msgid"]["142"] > 1000


def test_real_sub_analysis(sub_report):
    r = sub_report
    (v,) = r["vehicles"]
    assert v["sysid"] == 1 and v["vehicle_type"] == 12 and v["reboots"] == 0
    assert v["attitude"]["vs_autopilot"] is None and "Hz" in v["attitude"]["reason"]
    assert r["framing"]["mavlink2_frames"] > 30_000
    others = r["ingest"]["other_senders"]
    assert others["1/220"] > 0 and others["1/100"] > 0 and others["1/194"] > 0


@pytest.fixture(scope="module")
def sitl_report():
    return analyze(shared_log("copter_guided_square.tlog"), progress=False)


def test_sitl_log_scores_ours_and_the_autopilot_against_truth(sitl_report):
    (v,) = sitl_report["vehicles"]
    a = v["attitude"]
    assert a["reason"] is None and a["imu_rate_hz"] > 150
    ours, ap, tilt = a["vs_truth"], a["autopilot_vs_truth"], a["accel_tilt_vs_truth"]
    # about 0.15 deg (docs/accuracy.md)
    assert ap["roll_rms_deg"] < 0.5 and ap["pitch_rms_deg"] < 0.5
    # ours beats a plain accelerometer-tilt filter on roll and pitch
    assert (
        ours["roll_rms_deg"] < tilt["roll_rms_deg"]
        and ours["pitch_rms_deg"] < tilt["pitch_rms_deg"]
    )
    assert ours["samples"] > 5000
    assert v["dead_reckoning"]["vs_gps"]["distance_m"] > 100
    # docs/accuracy.md's claim, over the settled window (the same samples for both): roll and pitch
    # no worse than ArduPilot's EKF against truth (0.10 / 0.08 against 0.13 / 0.11), yaw bounded
    so, sa = ours["settled"], ap["settled"]
    assert a["settled"]["start_s"] is not None and so["samples"] > 5000
    assert so["roll_rms_deg"] <= sa["roll_rms_deg"], (so, sa)
    assert so["pitch_rms_deg"] <= sa["pitch_rms_deg"], (so, sa)
    assert so["yaw_rms_deg"] < 1.5
    # SITL's compass lags RAW_IMU by about 95 ms (test below); learnt and compensated, the
    # settled yaw error is 0.5 deg (0.8 before: every 90 deg/s turn pulled it 1-2 deg off)
    assert 0.06 < a["mag_delay_s"] < 0.12, a["mag_delay_s"]
    assert so["yaw_rms_deg"] < 0.6, so
    from mavkin.commands.analyze import format_table

    assert f"compass {1000 * a['mag_delay_s']:.0f} ms behind the gyro" in format_table(sitl_report)
    # and the autopilot's onboard DCM (AHRS2) is scored too
    assert a["onboard_dcm_vs_truth"]["samples"] > 1000 and a["vs_onboard_dcm"]["samples"] > 500


def test_the_autopilots_own_dataflash_log_of_the_square_reads_to_the_end_and_agrees_with_its_tlog(
    sitl_report,
):
    """copter_guided_square.BIN is the same SITL flight as the tlog, as the autopilot logged
    it (IMU at 25 Hz, ATT and AHR2 at 10 Hz, SIM truth): read to its end, it scores the same
    estimators against the same truth, over the part of the flight it holds."""
    r = analyze(shared_log("copter_guided_square.BIN"), progress=False)
    d = r["damage"]
    assert d["stopped_at"] > d["size"] - 100  # only the last record is cut short
    assert r["messages"]["IMU"] > 6000 and r["messages"]["SIM"] > 1000  # records, not 0
    (v,) = r["vehicles"]
    a = v["attitude"]
    assert 24 < a["imu_rate_hz"] < 26 and a["reason"] is None
    assert 130 < r["duration_s"] < 136  # IMU from 41.8 s to 176.1 s of boot time
    (t,) = sitl_report["vehicles"]
    ta = t["attitude"]
    # the same EKF against the same truth: the two logs agree, settled
    for axis in ("roll_rms_deg", "pitch_rms_deg"):
        bin_ap, tlog_ap = a["autopilot_vs_truth"]["settled"][axis], ta["autopilot_vs_truth"]["settled"][axis]  # fmt: skip
        assert 0.6 < bin_ap / tlog_ap < 1.6, (axis, bin_ap, tlog_ap)
        # ours from 25 Hz samples stays within twice ours from the 200 Hz stream, and
        # within twice the EKF of the same log
        bin_ours, tlog_ours = a["vs_truth"]["settled"][axis], ta["vs_truth"]["settled"][axis]
        assert bin_ours < 2.0 * tlog_ours and bin_ours < 2.0 * bin_ap, (axis, bin_ours)
    assert a["onboard_dcm_vs_truth"]["samples"] > 1000  # AHR2
    # the same compass lag learnt from 25 Hz samples as from 200 Hz
    assert abs(a["mag_delay_s"] - ta["mag_delay_s"]) < 0.025, (a["mag_delay_s"], ta["mag_delay_s"])
    dr = v["dead_reckoning"]["vs_gps"]
    assert dr["distance_m"] > 300 and dr["rms_error_m"] < 1.0


def test_the_compass_lag_learnt_on_the_sitl_square_is_the_one_truth_shows(sitl_report):
    """Outside mavkin: RAW_IMU's field, tilt-compensated with SIMSTATE's roll and pitch,
    against SIMSTATE's yaw shifted by each lag from 0 to 200 ms (pymavlink and numpy): the
    best fit is the compass's lag (95 ms). The filter learns it within 15 ms."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(shared_log("copter_guided_square.tlog"))
    imu, truth, t_boot = [], [], None
    while (msg := m.recv_match(type=["RAW_IMU", "SIMSTATE", "ATTITUDE"])) is not None:
        if msg.get_srcSystem() != 1:
            continue
        kind = msg.get_type()
        if kind == "ATTITUDE":
            t_boot = msg.time_boot_ms / 1e3  # SIMSTATE has no time: the message before's
        elif kind == "SIMSTATE" and t_boot is not None:
            truth.append((t_boot, msg.roll, msg.pitch, msg.yaw))
        elif kind == "RAW_IMU":
            imu.append((msg.time_usec / 1e6, msg.xmag, msg.ymag, msg.zmag))
    imu, truth = np.array(imu), np.array(truth)
    imu = imu[(imu[:, 0] > 45.0) & (imu[:, 0] < 170.0)]  # flying
    t, mx, my, mz = imu.T
    yaw = np.unwrap(truth[:, 3])

    def misfit(lag):
        r, p, y = (np.interp(t - lag, truth[:, 0], c) for c in (truth[:, 1], truth[:, 2], yaw))
        hx = mx * np.cos(p) + my * np.sin(r) * np.sin(p) + mz * np.cos(r) * np.sin(p)
        hy = my * np.cos(r) - mz * np.sin(r)
        e = np.angle(np.exp(1j * (np.arctan2(-hy, hx) - y)))
        e = np.angle(np.exp(1j * (e - np.angle(np.mean(np.exp(1j * e))))))  # less declination
        return np.sqrt(np.mean(e**2))

    lags = np.arange(0.0, 0.2001, 0.005)
    best = lags[np.argmin([misfit(lag) for lag in lags])]
    assert 0.05 <= best <= 0.15  # a lag there is, far from 0
    learnt = sitl_report["vehicles"][0]["attitude"]["mag_delay_s"]
    assert abs(learnt - best) < 0.015, (learnt, best)


def test_the_sitl_squares_accelerometer_bias_is_learnt_as_the_zero_its_parameters_say(
    sitl_report,
):
    """ArduPilot SITL simulated this accelerometer without a bias: the DataFlash log of the
    same flight holds SIM_ACC1_BIAS_X/Y/Z = 0 (read here with pymavlink). The square's yaw
    turns make x and y observable: the estimate is zero within 3 sigma, known to 0.02
    m/s^2, and next to nothing of it is subtracted (the error-state filter subtracts its
    whole estimate: the estimate itself is next to nothing)."""
    from mavkin.commands.analyze import format_table
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(shared_log("copter_guided_square.BIN"))
    params = {}
    while (m := log.recv_match(type="PARM")) is not None:
        params[m.Name] = m.Value
    assert [params[f"SIM_ACC1_BIAS_{ax}"] for ax in "XYZ"] == [0.0, 0.0, 0.0]
    ab = sitl_report["vehicles"][0]["attitude"]["accel_bias"]
    est, sd = np.array(ab["estimate_mps2"]), np.array(ab["sigma_mps2"])
    assert np.all(sd < 0.02) and np.all(np.abs(est) < 3 * sd), (est, sd)
    assert np.all(np.abs(ab["applied_mps2"]) < 0.01), ab
    assert ab["fixes"]["used"] > 500 and ab["fixes"]["lost_track"] == 0, ab
    assert "accelerometer bias (body, m/s^2): x " in format_table(sitl_report)


@pytest.mark.parametrize(
    "name",
    ["copter_real_dronekit_la_log171.bin", "copter_real_ardudiscuss_pixhawk_althold_fall.bin",
     "copter_real_ardudiscuss_pixhawk_althold_hover.bin"],
)  # fmt: skip
def test_a_real_dataflash_log_is_one_boot_as_long_as_its_imu_records_say(name):
    """The real DataFlash logs are each one boot. ArduCopter 3.3's records carry TimeMS, but
    its GPS's TimeMS is the GPS time of week (boot time is T): read as the clock, it would
    make hundreds of millions of seconds and a reboot at every fix. The duration and the IMU records' time
    span are read here with pymavlink on its own."""
    from pymavlink import DFReader

    path = shared_log(name)
    r = DFReader.DFReader_binary(path, zero_time_base=True)
    first = last = None
    while (m := r.recv_match(type="IMU")) is not None:
        t = m.TimeUS * 1e-6 if hasattr(m, "TimeUS") else m.TimeMS * 1e-3
        first = t if first is None else first
        last = t
    report = analyze(path, progress=False)
    (v,) = report["vehicles"]
    assert v["reboots"] == 0 and len(v["segments"]) == 1
    assert report["duration_s"] == pytest.approx(last - first, abs=2.0)


@pytest.mark.parametrize(
    "name",
    ["copter_real_dronekit_la_log171.bin", "copter_real_ardudiscuss_pixhawk_althold_fall.bin",
     "copter_real_ardudiscuss_pixhawk_althold_hover.bin", "copter_guided_square.BIN",
     "copter_real_px4_cubeorange_takeoff_land.ulg", "copter_real_px4_fmuv6c_stabilized_nogps.ulg"],
)  # fmt: skip
def test_the_vehicle_type_is_the_one_the_log_says(name):
    """A DataFlash log names its firmware in a MSG ("APM:Copter V3.3-dev", "ArduCopter
    V4.7.0-dev"); a ULog has the MAV_TYPE parameter. Read here with
    pymavlink and pyulog on their own."""
    path = shared_log(name)
    if name.endswith(".ulg"):
        from pyulog import ULog

        expected = int(ULog(path, []).initial_parameters["MAV_TYPE"])
    else:
        from pymavlink import DFReader

        r = DFReader.DFReader_binary(path)
        banners = []
        while len(banners) < 5 and (m := r.recv_match(type="MSG")) is not None:
            banners.append(m.Message)
        assert any("Copter" in b for b in banners), banners
        expected = 2  # MAV_TYPE_QUADROTOR: every one of these is a quad
    (v,) = analyze(path, progress=False)["vehicles"]
    assert v["vehicle_type"] == expected


def test_bad_crcs_are_told_by_message_and_one_that_dominates_is_named(copter_report, sub_report):
    """The real copter's 1,314 bad CRCs are all message 142 (its definition changed since):
    the table and the report say so, and why; the sub's four, of four messages, get no
    cause."""
    from mavkin.commands.analyze import format_table
    from mavkin.outlets.report import html_report

    table = format_table(copter_report)
    line = next(ln for ln in table.splitlines() if "bad CRC by message" in ln)
    assert "RESOURCE_REQUEST (142) x1,314" in line and "differs from mavkin&#x27;s" not in line
    assert "differs from mavkin's" in line
    r = analyze(shared_log("copter_real_cmac_dronekit_flight.tlog"), progress=False,
                keep_pipelines=True)  # fmt: skip
    assert "differs from mavkin&#x27;s" in html_report(r, r.pop("_pipelines"))
    sub = next(ln for ln in format_table(sub_report).splitlines() if "bad CRC by message" in ln)
    assert sub.count(" x1") == 4 and "differs" not in sub


@pytest.mark.parametrize(
    "name",
    ["copter_real_px4_cubeorange_takeoff_land.ulg", "copter_real_px4_fmuv6c_stabilized_nogps.ulg"],
)
def test_a_ulogs_own_messages_are_in_the_autopilots_timeline(name):
    """PX4's logged messages (pyulog's logged_messages, read here on its own) are the
    autopilot's timeline, in order, with their level as the severity."""
    from pyulog import ULog

    path = shared_log(name)
    logged = sorted(ULog(path, []).logged_messages, key=lambda m: m.timestamp)
    (v,) = analyze(path, progress=False)["vehicles"]
    got = [(m["text"], m["severity"]) for m in v["autopilot_messages"]]
    assert got == [(m.message.rstrip(), m.log_level - 48) for m in logged]


def test_on_the_sitl_plane_ours_led_by_the_imu_low_pass_lag_beats_the_ekf_and_not_led_it_does_not(
    monkeypatch,
):
    """ArduPilot's IMU samples lag the motion by its 20 Hz low-pass (11 ms): ours, led by
    that lag, is no worse than the EKF against truth in roll and pitch on the plane's SITL
    figure-eight (0.11 / 0.17 against 0.17 / 0.24 deg settled); the same log with the lag
    taken as none is 1.5x as far off in roll (0.17), level with the EKF."""
    import dataclasses

    from mavkin.mavlink import quirks
    from mavkin.vehicle import pipeline

    def settled(report):
        a = report["vehicles"][0]["attitude"]
        return a["vs_truth"]["settled"], a["autopilot_vs_truth"]["settled"]

    log = shared_log("plane_sitl_figure8.tlog")
    ours, ekf = settled(analyze(log, progress=False, jobs=1))
    assert (
        ours["roll_rms_deg"] <= ekf["roll_rms_deg"]
        and ours["pitch_rms_deg"] <= ekf["pitch_rms_deg"]
    )
    unled = dataclasses.replace(quirks.ARDUPILOT, imu_lowpass_hz=None, imu_lowpass_rover_hz=None)
    monkeypatch.setattr(pipeline, "quirks_for", lambda autopilot: unled)
    ours_unled, ekf_unled = settled(analyze(log, progress=False, jobs=1))
    assert ekf_unled == ekf, (ekf_unled, ekf)
    assert ours_unled["roll_rms_deg"] > 1.3 * ours["roll_rms_deg"], (ours_unled, ours)

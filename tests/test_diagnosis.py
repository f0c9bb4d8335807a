"""Why estimates disagree: the autopilot's health messages as events, the rules on the
simulator's fault scenarios (each fires where it should and nowhere else), and the shared
vibration log's alerts after touchdown."""

import pytest
from mavkin.commands.analyze import analyze
from mavkin.events import EkfStatus, SensorHealth, StatusText, VibrationReport
from mavkin.ingest import Ingestor
from mavkin.sim.faults import parse_fault
from mavkin.vehicle.evidence import MESSAGES_KEPT, Evidence
from mavkin.vehicle.settings import PipelineSettings
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .conftest import shared_log, write_sim_tlog


class _Sink:
    def write(self, b):
        self.buf = bytes(b)


def _encoder(sysid=1, compid=1):
    return mavlink.MAVLink(_Sink(), srcSystem=sysid, srcComponent=compid)


def _frames(mav, msgs, mavlink1=False):
    out = []
    for m in msgs:
        mav.send(m, force_mavlink1=mavlink1)
        out.append(mav.file.buf)
    return out


def _feed(frames):
    ing = Ingestor()
    events = []
    hb = _encoder().heartbeat_encode(2, 3, 0, 0, 4)  # a quadrotor's ArduPilot: the autopilot
    for i, raw in enumerate(_frames(_encoder(), [hb]) + frames):
        events += ing.feed(raw, 1000.0 + i)
    events += ing.flush(2000.0)
    return [
        e for e in events if isinstance(e, StatusText | VibrationReport | EkfStatus | SensorHealth)
    ]


# ------------------------------------------------------------------ ingestion


def test_statustext_chunks_are_joined_as_mavlink_2_specifies():
    mav = _encoder()
    first = b"PreArm: AHRS: EKF3 Yaw inconsistent 24 deg. Wait o"  # 50 chars: no NUL
    assert len(first) == 50
    frames = _frames(
        mav,
        [
            mav.statustext_encode(2, first, 7, 0),
            mav.statustext_encode(2, b"r reboot", 7, 1),
            mav.statustext_encode(6, b"single", 0, 0),
            # a long text whose middle chunk never came
            mav.statustext_encode(4, b"A" * 50, 9, 0),
            mav.statustext_encode(4, b"end", 9, 2),
            # a chunk of a new text while another is pending: the pending one goes out cut
            mav.statustext_encode(3, b"B" * 50, 11, 0),
            mav.statustext_encode(3, b"next", 0, 0),
            # the end of the stream inside a long text
            mav.statustext_encode(5, b"C" * 50, 12, 0),
        ],
    )
    texts = [(e.severity, e.text, e.complete) for e in _feed(frames)]
    assert texts == [
        (2, "PreArm: AHRS: EKF3 Yaw inconsistent 24 deg. Wait or reboot", True),
        (6, "single", True),
        (4, "A" * 50 + "[...]end", False),
        (3, "B" * 50, False),
        (3, "next", True),
        (5, "C" * 50, False),
    ]


def test_a_text_of_chunks_past_the_limit_alone_gives_nothing_and_ends_cleanly():
    # found by bench/fuzz.py: a lone chunk_seq 200 left an empty text pending, and the end
    # of the stream raised (analyze of the fuzz corpus exited with a traceback)
    mav = _encoder()
    frames = _frames(mav, [mav.statustext_encode(4, b"X" * 50, 3, 200)])
    assert _feed(frames) == []
    frames = _frames(
        mav, [mav.statustext_encode(4, b"X" * 50, 3, 200), mav.statustext_encode(6, b"ok", 0, 0)]
    )
    assert [e.text for e in _feed(frames)] == ["ok"]


def test_a_mavlink_1_statustext_has_no_chunks_and_goes_out_at_once():
    mav = _encoder()
    frames = _frames(mav, [mav.statustext_encode(4, b"GPS Glitch or Compass error")], True)
    (ev,) = _feed(frames)
    assert (ev.severity, ev.text, ev.complete) == (4, "GPS Glitch or Compass error", True)


def test_health_reports_decode_to_their_units():
    mav = _encoder()
    frames = _frames(
        mav,
        [
            mav.vibration_encode(5_000_000, 3.5, 2.25, 41.0, 12, 0, 3),
            mav.ekf_status_report_encode(33599, 0.49, 0.14, 0.03, 0.75, 0.0, 0.0),
            mav.sys_status_encode(0x20002F, 0x20002F, 0x20002B, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        ],
    )
    vib, ekf, sys = _feed(frames)
    assert vib.levels == (3.5, 2.25, 41.0) and vib.clipping == (12, 0, 3)
    assert ekf.flags == 33599
    assert [round(x, 6) for x in (ekf.velocity, ekf.pos_horiz, ekf.pos_vert, ekf.compass)] == [
        0.49, 0.14, 0.03, 0.75,
    ]  # fmt: skip
    assert (sys.present, sys.enabled, sys.health) == (0x20002F, 0x20002F, 0x20002B)


def test_reports_from_another_component_are_not_the_autopilots():
    mav = _encoder(1, 1)
    cam = _encoder(1, 100)
    frames = _frames(mav, [mav.statustext_encode(6, b"from the autopilot")])
    frames += _frames(cam, [cam.statustext_encode(6, b"from a camera")])
    assert [e.text for e in _feed(frames)] == ["from the autopilot"]


def test_the_timeline_is_bounded_and_counts_what_it_dropped():
    ev = Evidence()
    for i in range(3 * MESSAGES_KEPT):
        ev.take(StatusText(1, 1, float(i), 0.0, 6, f"text {i}"), float(i))
    assert len(ev.messages) == MESSAGES_KEPT and ev.messages_total == 3 * MESSAGES_KEPT
    assert ev.messages[0].text == f"text {2 * MESSAGES_KEPT}"


def test_sensor_health_and_ekf_flags_become_lines_only_when_they_change():
    ev = Evidence()
    ok, no_mag = 1 | 2 | 4 | 32, 1 | 2 | 32
    lines = [
        ev.take(SensorHealth(1, 1, 0.0, 0.0, ok, ok, h), t)
        for t, h in ((0.0, ok), (1.0, ok), (2.0, no_mag), (3.0, no_mag), (4.0, ok))
    ]
    lines += [
        ev.take(EkfStatus(1, 1, 0.0, 0.0, f, 0.0, 0.0, 0.0, 0.0, 0.0), t)
        for t, f in ((5.0, 831), (6.0, 831), (7.0, 831 | 32768), (8.0, 831))
    ]
    texts = [m.text for m in lines if m is not None]
    assert texts == [
        "unhealthy: magnetometer",
        "healthy again: magnetometer",
        "EKF +GPS glitch",
        "EKF -GPS glitch",
    ]


def test_a_fault_on_the_command_line_names_what_is_wrong_with_it():
    assert parse_fault("gps-glitch@60:10").end == 70.0
    for bad, words in (("gps@1:2", "unknown fault"), ("vibration@x:2", "KIND@START:SECONDS"),
                       ("compass@5:0", "SECONDS > 0")):  # fmt: skip
        with pytest.raises(ValueError, match=words):
            parse_fault(bad)


# ------------------------------------------------------ the rules, on the simulator

FAULT_AT, FAULT_S = 60.0, 30.0
SCENARIOS = {
    # fault: (the estimate it harms, the words of its cause)
    "vibration": ("the autopilot's EKF", "vibration"),
    "gps-glitch": ("the autopilot's EKF", "a GPS glitch"),
    # the complementary filter's heading follows the disturbed compass; the error-state
    # filter's does not (test below): the diagnosis is checked on the one that is harmed
    "compass": ("mavkin's estimate", "compass interference"),
    "imu-stuck": ("mavkin's estimate", "a stuck or failing IMU"),
    # the first (and only) IMU's accelerometer 1.6 m/s^2 off on every axis: only the hint
    # of a tilt reference that weighs almost nothing tells what it is
    "accel": ("mavkin's estimate", "a stuck or failing IMU"),
}
ALL_CAUSES = ("vibration", "a GPS glitch", "compass interference", "a stuck or failing IMU")


@pytest.fixture(scope="module")
def fault_reports(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    out = {}
    for kind in (*SCENARIOS, None):
        seconds = 10.0 if kind == "imu-stuck" else FAULT_S  # enough to lose the attitude
        faults = () if kind is None else (parse_fault(f"{kind}@{FAULT_AT}:{seconds}"),)
        path = write_sim_tlog(d / f"{kind}.tlog", 130.0, scenario="square", seed=4, faults=faults)
        if kind == "compass":
            harmed = PipelineSettings(estimator="complementary")
            out[kind] = analyze(path, progress=False, settings=harmed)["vehicles"][0]
            out["compass, error-state"] = analyze(path, progress=False)["vehicles"][0]
        else:
            out[kind] = analyze(path, progress=False)["vehicles"][0]
    return out


def test_the_error_state_filter_holds_its_heading_through_the_compass_fault(fault_reports):
    """Its innovation gate and the GPS velocity's word on the heading keep it off the
    disturbed compass (0.35 gauss building over 20 s): no divergence, its yaw stays near
    truth, where the complementary filter's is pulled past the alert threshold; it says
    that it refuses the compass."""
    ours = fault_reports["compass, error-state"]
    # one alert: that it refuses the compass, from 5.8 s into the 20 s ramp
    (refused,) = ours["alerts"]
    assert refused["axis"] == "compass_refused", refused
    assert FAULT_AT < refused["start_s"] <= FAULT_AT + 8.0, refused
    assert refused["cause"] == "mavkin's estimate refuses the compass (compass interference)"
    assert ours["attitude"]["vs_truth"]["yaw_max_deg"] < 5.0, ours["attitude"]["vs_truth"]
    pulled = fault_reports["compass"]["attitude"]["vs_truth"]["yaw_max_deg"]
    assert pulled > 15.0, pulled


def test_a_calm_flight_raises_no_alert_and_its_timeline_holds_only_boot_messages(fault_reports):
    v = fault_reports[None]
    assert v["alerts"] == []
    assert [m["text"] for m in v["autopilot_messages"]] == [
        "ArduPilot Ready", "EKF3 IMU0 initialised",
    ]  # fmt: skip


@pytest.mark.parametrize("kind", list(SCENARIOS))
def test_each_fault_is_named_as_the_cause_of_its_alerts_and_nothing_else_is(fault_reports, kind):
    who, words = SCENARIOS[kind]
    alerts = fault_reports[kind]["alerts"]
    assert alerts, f"{kind}: the fault raised no alert"
    for a in alerts:
        # every alert is the fault's: none before it, none long after it
        assert FAULT_AT <= a["start_s"] <= FAULT_AT + FAULT_S + 5.0, a
        if a["axis"] == "compass_refused":  # no estimate is degraded: the compass is
            assert a["cause"] == f"mavkin's estimate refuses the compass ({words})", a
        else:
            assert a["cause"].startswith(f"{who} is degraded by {words}"), a["cause"]
        others = [c for c in ALL_CAUSES if c != words and c in a["cause"]]
        assert others == [], a["cause"]
        ranked = [e["rule"] for e in a["evidence"]]
        rule = {"gps-glitch": "gps_glitch", "imu-stuck": "imu", "accel": "imu"}.get(kind, kind)
        assert ranked[0] == rule


def test_the_evidence_says_what_was_measured(fault_reports):
    vib = " | ".join(e["text"] for e in fault_reports["vibration"]["alerts"][0]["evidence"])
    assert "Vibration compensation ON" in vib and "accelerometer clips" in vib
    assert "switched lanes at 62.0 s" in fault_reports["vibration"]["alerts"][0]["cause"]
    gps = " | ".join(e["text"] for e in fault_reports["gps-glitch"]["alerts"][0]["evidence"])
    assert "jumped 40 m" in gps and "5 GPS satellites" in gps
    mag = " | ".join(e["text"] for a in fault_reports["compass"]["alerts"] for e in a["evidence"])
    assert "field strength" in mag and "compass innovations at 0.90" in mag
    # our filter took the run for what it is: no samples, a gap (docs/reliability.md)
    assert fault_reports["imu-stuck"]["attitude"]["estimator_diagnostics"]["imu_stuck_runs"] == 1
    # the last good sample, then the 10 s window's 500 samples at 50 Hz all equal to it
    stuck = fault_reports["imu-stuck"]["alerts"][0]["evidence"][0]["text"]
    assert stuck.startswith("RAW_IMU repeated one sample 501 times (10.0 s)"), stuck
    poor = fault_reports["accel"]["alerts"][0]["evidence"][0]["text"]
    assert poor.startswith("RAW_IMU's accelerometer disagreed with the GPS velocity"), poor


def test_the_table_prints_each_cause_and_the_autopilots_warnings(tmp_path):
    from mavkin.commands.analyze import format_table

    path = write_sim_tlog(
        tmp_path / "v.tlog", 80.0, scenario="square", seed=4,
        faults=(parse_fault("vibration@50:20"),),
    )  # fmt: skip
    table = format_table(analyze(path, progress=False))
    assert "cause: the autopilot's EKF is degraded by vibration" in table
    assert "Vibration compensation ON" in table and "warnings or worse" in table


# ------------------------------------------------------------- the shared SITL log


def test_the_vibration_logs_alerts_after_touchdown_name_vibration_and_lane_switches(
    vibe_report,
):
    v = vibe_report["vehicles"][0]
    # touchdown at 210.1 s of boot time; the session clock starts at the first message
    texts = {m["text"]: m["t_s"] for m in v["autopilot_messages"]}
    touchdown = texts["SIM Hit ground at 0.495527 m/s"]
    after = [a for a in v["alerts"] if a["start_s"] >= touchdown]
    assert len(after) >= 3
    for a in after:
        assert "degraded by vibration" in a["cause"], a["cause"]
        assert "switched lanes at" in a["cause"], a["cause"]
        # the onboard DCM decides which estimate is the degraded one
        who = "the autopilot's EKF" if a["onboard_dcm_agrees_with"] == "ours" else "mavkin's"
        assert a["cause"].startswith(who), a
    assert "EKF3 lane switch 1" in texts and "Vibration compensation ON" in texts
    assert texts["PreArm: AHRS: EKF3 Yaw inconsistent 24 deg. Wait or reboot"] > touchdown


def test_a_dataflash_log_gives_its_messages_and_health_records_too():
    path = shared_log("copter_guided_square.BIN")
    r = analyze(path, progress=False)
    v = r["vehicles"][0]
    texts = [m["text"] for m in v["autopilot_messages"]]
    # as pymavlink's DFReader prints the log's MSG records
    assert texts[0] == "Arming motors" and "SIM Hit ground at 0.500579 m/s" in texts
    assert texts[-1] == "Disarming motors" and len(texts) == 14
    assert r["messages"]["VIBE"] > 0 and r["messages"]["XKF4"] > 0 and v["alerts"] == []

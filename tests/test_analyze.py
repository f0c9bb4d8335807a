"""``mavkin analyze`` and the command line, run as a user would."""

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from mavkin.commands.analyze import analyze
from mavkin.sources.tlog import TlogSource
from mavkin.vehicle.pipeline import PipelineSettings

from .conftest import ingest_all, shared_log, write_sim_tlog
from .live import mavkin

MAVKIN = [sys.executable, "-m", "mavkin"]
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


STATS_KEYS = {"roll_rms_deg", "pitch_rms_deg", "yaw_rms_deg", "samples"}


def test_json_contract_on_a_simulator_log(square_log):
    # a low alert threshold, so that the alerts' shape is checked on real alerts
    res = mavkin("analyze", square_log, "--json", "--gps-outage", "60:20",
                 "--alert-roll-pitch", "0.3", "--alert-sigmas", "0")  # fmt: skip
    assert res.returncode == 0, res.stderr
    r = json.loads(res.stdout)  # one JSON object, nothing else on stdout
    assert set(r) >= {"source", "duration_s", "messages", "vehicles", "timing"}
    assert r["source"] == "square.tlog" and 119 < r["duration_s"] <= 120.5
    assert r["messages"]["RAW_IMU"] == 6000
    (v,) = r["vehicles"]
    assert v["sysid"] == 1
    a = v["attitude"]
    assert a["estimator"] == "eskf"
    for key in ("vs_autopilot", "vs_truth", "autopilot_vs_truth", "gyro_only_vs_autopilot"):
        assert set(a[key]) >= STATS_KEYS and a[key]["samples"] > 1000, key
    # truth is what the simulator sent: the autopilot model is 0.15 deg of tilt error
    assert a["autopilot_vs_truth"]["roll_rms_deg"] < 0.4
    dr = v["dead_reckoning"]
    assert set(dr["vs_gps"]) >= {"rms_error_m", "max_error_m", "final_error_m", "distance_m"}
    assert set(dr["outage"]) >= {"start_s", "seconds", "error_m", "distance_m"}
    assert dr["outage"]["start_s"] == 60.0 and dr["outage"]["seconds"] == 20.0
    assert v["alerts"], "the 0.3 deg threshold gives alerts"
    for al in v["alerts"]:
        assert set(al) >= {"start_s", "end_s", "axis", "peak_deg"}
    assert set(r["timing"]) == {"wall_s", "messages_per_s", "processes", "ingest_peak_rss_mb"}
    assert r["timing"]["processes"] == (2 if (os.cpu_count() or 1) >= 2 else 1)


def test_yaw_wraps_at_180_instead_of_360_degree_errors(square_log):
    r = analyze(square_log, progress=False, keep_pipelines=True)
    p = r["_pipelines"][1]
    yaws = [e[2] for e in p.series["truth"]]
    assert min(yaws) < -3.0 and max(yaws) > 3.0  # the square flies through 180 deg heading
    s = r["vehicles"][0]["attitude"]["vs_truth"]
    assert s["yaw_max_deg"] < 20.0


def test_reboot_mid_stream_resets_the_estimators(tmp_path):
    path = write_sim_tlog(tmp_path / "reboot.tlog", 90.0, scenario="hover", seed=1, reboot_at=45.0)
    r = analyze(path, progress=False, keep_pipelines=True)
    (v,) = r["vehicles"]
    assert v["reboots"] == 1 and len(v["segments"]) == 2
    assert v["segments"][1]["start_s"] > v["segments"][0]["end_s"]
    p = r["_pipelines"][1]
    # the filter was rebuilt at the reboot: it has seen only the second segment's samples
    assert p.filter.diag.samples < 50 * 46
    assert v["attitude"]["vs_truth"]["yaw_rms_deg"] < 3.0


def test_report_plots_keep_each_buckets_min_and_max():
    from mavkin.outlets.report import decimate_minmax

    n = 100_000
    xs = [i * 0.01 for i in range(n)]
    ys = [0.1 * math.sin(i / 500) for i in range(n)]
    ys[31_337] = 7.5  # a one-sample error peak
    ys[77_777] = -4.0
    ys[50_000] = None  # a gap
    dx, dy = decimate_minmax(xs, ys, 1500)
    assert len(dx) <= 3 * 1500 + 3
    finite = [y for y in dy if y is not None]
    assert max(finite) == 7.5 and min(finite) == -4.0  # a stride would have lost both
    assert None in dy and dx == sorted(dx)


def test_a_log_without_imu_still_reports_what_is_missing(tmp_path):
    from mavkin.sources.tlog import TlogWriter
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    m = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    w = TlogWriter(str(tmp_path / "att.tlog"))
    for i in range(200):
        w.write(1000 + i * 0.1, m.heartbeat_encode(2, 3, 0, 0, 4).pack(m))
        w.write(1000 + i * 0.1, m.attitude_encode(i * 100 + 1000, 0.1, 0, 0, 0, 0, 0).pack(m))
    w.close()
    r = analyze(str(tmp_path / "att.tlog"), progress=False)
    a = r["vehicles"][0]["attitude"]
    assert a["vs_autopilot"] is None and "no IMU" in a["reason"]
    assert r["vehicles"][0]["dead_reckoning"]["reason"].startswith("no 3-D GPS")


def test_cli_help_and_user_errors():
    res = mavkin("--help")
    assert res.returncode == 0 and "analyze" in res.stdout and "sim" in res.stdout
    res = mavkin("run", "--help")
    assert "udpin:0.0.0.0:14550" in res.stdout and "--record" in res.stdout
    res = mavkin("run", "serial-port-that-is-not", "--status-every", "0")
    assert (
        res.returncode == 2 and "connection string" in res.stderr and "Traceback" not in res.stderr
    )
    # --duration bounds the simulator; on a log or a link it was ignored without a word
    res = mavkin("run", "x.tlog", "--duration", "30", "--status-every", "0", "--no-zenoh")
    assert res.returncode == 2 and "--duration is for the simulator" in res.stderr
    assert "'x.tlog'" in res.stderr and "Traceback" not in res.stderr
    res = mavkin("analyze", "x.tlog", "--gps-outage", "soon")
    assert res.returncode == 2 and "START:SECONDS" in res.stderr
    res = mavkin("sim", "--out", "x.tlog", "--scenario", "loop-the-loop")
    assert res.returncode == 2 and "invalid choice" in res.stderr


def test_sim_out_is_deterministic(tmp_path):
    a, b = tmp_path / "a.tlog", tmp_path / "b.tlog"
    for p in (a, b):
        res = mavkin(
            "sim", "--out", str(p), "--duration", "10", "--scenario", "rover", "--seed", "9"
        )
        assert res.returncode == 0, res.stderr
    assert a.read_bytes() == b.read_bytes() and a.stat().st_size > 10_000


def _free_tcp_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _get(url, timeout=1.0):
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return json.loads(r.read())


@pytest.mark.serial  # a live service at 4x: the rest of this file has no clock in it
def test_run_serves_the_api_records_and_stops_cleanly_on_sigterm(tmp_path):
    port = _free_tcp_port()
    rec = tmp_path / "live.tlog"
    proc = subprocess.Popen(
        [*MAVKIN, "run", "sim", "--http", f"127.0.0.1:{port}", "--speed", "4", "--record", str(rec), "--status-every", "0", "--no-zenoh"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        state = None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                health = _get(f"http://127.0.0.1:{port}/api/health")
                if 1 in health["vehicles"]:
                    state = _get(f"http://127.0.0.1:{port}/api/vehicles/1/state")
                    if state["autopilot"] and state["estimate"]:
                        break
            except OSError:
                pass
            time.sleep(0.2)
        assert state and state["estimate"] and state["autopilot"], "no state from the live service"
        assert set(state["estimate"]) >= {"q", "roll", "pitch", "yaw"}
        page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).read().decode()
        # the dashboard and everything it loads come from this service, nothing from outside
        refs = re.findall(r'(?:src|href)="([^"]+)"', page)
        assert {
            "/static/app.js",
            "/static/draw.js",
            "/static/map.js",
            "/static/flight.js",
            "/static/tables.js",
        } <= set(refs), refs
        assert all(r.startswith("/") for r in refs), refs
        for js in ("app.js", "draw.js", "map.js", "flight.js", "tables.js", "replay.js"):
            body = urllib.request.urlopen(f"http://127.0.0.1:{port}/static/{js}", timeout=2).read()
            assert b"http://" not in body and b"https://" not in body, js
        app_js = urllib.request.urlopen(f"http://127.0.0.1:{port}/static/app.js", timeout=2).read()
        assert b"/api/vehicles" in app_js
        with pytest.raises(urllib.error.HTTPError):
            _get(f"http://127.0.0.1:{port}/api/vehicles/42/state")
        metrics = _get(f"http://127.0.0.1:{port}/api/vehicles/1/metrics")
        assert set(metrics) >= {"vs_autopilot", "vs_truth", "dead_reckoning", "alerts"}
        vehicles = _get(f"http://127.0.0.1:{port}/api/vehicles")
        assert vehicles[0]["sysid"] == 1 and vehicles[0]["vehicle_type"] == 2
        paths = _get(f"http://127.0.0.1:{port}/openapi.json")["paths"]
        assert {
            "/api/health",
            "/api/vehicles",
            "/api/vehicles/{sysid}/state",
            "/api/vehicles/{sysid}/metrics",
        } <= set(paths)
        frames_seen = _get(f"http://127.0.0.1:{port}/api/health")["ingest"]["framing"]["frames"]
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "dashboard http://127.0.0.1" in err and "recorded" in err
    ing, _ = ingest_all(TlogSource(str(rec)).chunks())
    st = ing.framer.stats
    # every frame received was recorded, whole: nothing truncated, nothing lost
    assert st.frames >= frames_seen and st.truncated_bytes == 0 and st.junk_bytes == 0


def test_align_autopilot_starts_from_the_autopilots_attitude(square_log):
    r = analyze(
        square_log,
        settings=PipelineSettings(align="autopilot"),
        progress=False,
        keep_pipelines=True,
    )
    p = r["_pipelines"][1]
    a = r["vehicles"][0]["attitude"]
    assert p.filter.diag.aligned and a["vs_autopilot"]["samples"] > 5000
    # from the first comparison on, ours is close to the autopilot
    first = p.series["own"][0], p.series["ap"][0]
    assert max(abs(x - y) for x, y in zip(*first, strict=True)) < 0.05


def test_silence_alerts_when_one_stream_stops(tmp_path):
    from mavkin.mavlink.framing import Framer
    from mavkin.mavlink.messages import MSG_NAME
    from mavkin.sim import Simulator
    from mavkin.sim.simulator import EPOCH0
    from mavkin.sources.tlog import TlogWriter

    fr = Framer()
    w = TlogWriter(str(tmp_path / "gaps.tlog"))
    for t, raw in Simulator(scenario="hover", seed=1).frames(70):
        (f,) = fr.feed(raw)
        name = MSG_NAME[f.msgid]
        if name in ("ATTITUDE", "ATTITUDE_QUATERNION") and 30 <= t < 36:
            continue  # the autopilot's attitude stops while the IMU flows
        if name == "RAW_IMU" and 50 <= t < 55:
            continue  # and later the reverse
        w.write(EPOCH0 + t, raw)
    w.close()
    r = analyze(str(tmp_path / "gaps.tlog"), progress=False)
    alerts = {a["axis"]: a for a in r["vehicles"][0]["alerts"]}
    ap = alerts["autopilot_attitude_missing"]
    assert 29.5 < ap["start_s"] < 31.0 and 35.5 < ap["end_s"] < 37.0
    imu = alerts["imu_missing"]
    assert 49.5 < imu["start_s"] < 51.0 and 54.5 < imu["end_s"] < 56.0


def test_analyze_many_logs_and_a_folder_one_failure_never_stops_the_others(tmp_path):
    (tmp_path / "logs").mkdir()
    a = write_sim_tlog(tmp_path / "logs" / "a.tlog", 40.0, scenario="square", seed=1)
    b = write_sim_tlog(tmp_path / "logs" / "b.tlog", 30.0, scenario="rover", seed=2)
    bad = tmp_path / "logs" / "c.ulg"
    bad.write_bytes(b"not a ULog at all" * 3)
    single = json.loads(mavkin("analyze", a, "--json", "--no-progress").stdout)
    res = mavkin("analyze", str(tmp_path / "logs"), "--json", "--jobs", "2", "--no-progress")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert [r["source"] for r in out["logs"]] == ["a.tlog", "b.tlog", "c.ulg"]
    first = dict(out["logs"][0])
    first.pop("timing"), single.pop("timing")
    assert first == single  # the same analysis as one log alone, on a worker process
    assert out["logs"][1]["vehicles"][0]["vehicle_type"] == 10
    assert set(out["logs"][2]) >= {"source", "error"} and "c.ulg" in out["logs"][2]["path"]
    assert "not a log" in out["logs"][2]["error"]  # by its bytes: no ULog header
    s = out["summary"]
    assert s["logs"] == 3 and s["failed"] == 1 and s["vehicles"] == 2
    assert s["duration_s"] == pytest.approx(
        out["logs"][0]["duration_s"] + out["logs"][1]["duration_s"]
    )
    table = mavkin("analyze", a, b, str(bad), "--jobs", "1", "--no-progress")
    assert table.returncode == 0 and "3 logs (1 failed)" in table.stdout
    assert "1 of 3 logs failed" in table.stderr
    rows = [ln for ln in table.stdout.splitlines() if ln.startswith(("a.tlog", "b.tlog", "c.ulg"))]
    assert len(rows) == 3 and "not a log" in rows[2]
    assert mavkin("analyze", a, b, "--report", str(tmp_path / "r.html")).returncode == 2


def test_series_csv_reproduces_the_scores_with_independent_arithmetic(tmp_path, square_log):
    import csv

    import numpy as np

    out = tmp_path / "series.csv"
    res = mavkin("analyze", square_log, "--json", "--no-progress", "--series", str(out))
    assert res.returncode == 0, res.stderr
    att = json.loads(res.stdout)["vehicles"][0]["attitude"]
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "segment", "own_roll", "own_pitch", "own_yaw", "ap_roll", "ap_pitch",
                       "ap_yaw", "truth_roll", "truth_pitch", "truth_yaw", "own_sigma_roll",
                       "own_sigma_pitch", "own_sigma_yaw"]  # fmt: skip
    num = np.array([[float(v) if v else np.nan for v in r] for r in rows[1:]])
    t = num[:, 0]
    assert np.all(np.diff(t) >= 0) and set(num[:, 1]) == {0.0}
    own, ap, tr = num[:, 2:5], num[:, 5:8], num[:, 8:11]
    has_truth = ~np.isnan(tr[:, 0])
    cmp_rows = ~has_truth & ~np.isnan(ap[:, 0])

    def rms_deg(a, b, i):
        d = np.degrees(a[:, i] - b[:, i])
        if i != 1:  # roll and yaw wrap at 180 deg
            d = (d + 180.0) % 360.0 - 180.0
        return float(np.sqrt(np.mean(d**2)))

    for i, ax in enumerate(("roll", "pitch", "yaw")):
        assert rms_deg(own[has_truth], tr[has_truth], i) == pytest.approx(
            att["vs_truth"][f"{ax}_rms_deg"], abs=2e-4
        )
        assert rms_deg(own[cmp_rows], ap[cmp_rows], i) == pytest.approx(
            att["vs_autopilot"][f"{ax}_rms_deg"], abs=2e-4
        )
    assert has_truth.sum() == att["vs_truth"]["samples"]
    assert cmp_rows.sum() == att["vs_autopilot"]["samples"]
    # our sigma on every truth row, on no other: a tenth of a degree or so, yaw's widest
    sig = num[:, 11:14]
    assert np.all(np.isnan(sig[~has_truth]))
    s = np.degrees(sig[has_truth])
    assert np.all((s > 0.05) & (s < 10.0)) and np.median(s[:, 2]) > np.median(s[:, 0])


def test_the_table_says_how_many_alerts_and_warnings_it_does_not_list():
    """Twelve alerts and twelve warnings: ten of each listed, and the count of the rest;
    a silence alert gives its length, not 'peak None'."""
    from mavkin.commands.analyze import format_table

    r = analyze(shared_log("copter_real_cmac_dronekit_flight.tlog"), progress=False)
    (v,) = r["vehicles"]
    v["alerts"] = [
        {"axis": "gps_missing", "start_s": float(k), "end_s": k + 2.0, "peak_deg": None,
         "silent_s": 2.0} for k in range(12)
    ]  # fmt: skip
    v["autopilot_messages"] = [
        {"t_s": float(k), "severity": 4, "text": f"warn {k}"} for k in range(12)
    ]
    table = format_table(r)
    assert "and 2 more (analyze --json has them all)" in table and "and 2 more warnings" in table
    assert "peak None" not in table and "silent 2.0 s" in table


def test_series_leaves_ours_empty_where_the_imu_is_too_slow_to_score(tmp_path):
    """A real telemetry log at 3 Hz of RAW_IMU: analyze says our attitude means nothing
    there, and the series has the autopilot's angles with our cells empty, not values."""
    import csv

    out = tmp_path / "slow.csv"
    log = shared_log("copter_real_cmac_dronekit_flight.tlog")
    res = mavkin("analyze", log, "--json", "--no-progress", "--series", str(out))
    assert res.returncode == 0, res.stderr
    att = json.loads(res.stdout)["vehicles"][0]["attitude"]
    assert att["vs_autopilot"] is None and "below 10 Hz" in att["reason"]
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) > 100
    assert all(r["own_roll"] == r["own_pitch"] == r["own_yaw"] == "" for r in rows)
    assert all(r["ap_roll"] != "" for r in rows)

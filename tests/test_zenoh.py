"""The zenoh outlet with real zenoh on loopback: a router in this process, mavkin as
real processes (an ingest node, a dashboard node fed from zenoh), subscribers here."""

import json
import math
import threading
import time
import urllib.error
import urllib.request

import pytest

from .conftest import require
from .live import Mavkin, try_json, wait_for
from .zenoh_peers import Collector, Router, start_ingest

zenoh = require("zenoh")

KEYS = (
    "estimate/attitude", "autopilot/attitude", "error/attitude", "truth/attitude",
    "estimate/position", "gps", "status", "event", "alert",
)  # fmt: skip


@pytest.fixture(scope="module")
def router():
    r = Router()
    yield r
    r.session.close()


@pytest.fixture(scope="module")
def ingest(router):
    # a low alert threshold, so that alerts start and end within seconds
    with start_ingest(router, "--zenoh-rate", "0", "--imu-rate", "50", "--alert-roll-pitch", "0.3",
                 "--alert-hold", "0.5", "--alert-sigmas", "0") as m:  # fmt: skip
        yield m


def test_every_key_with_si_payloads_and_every_imu_sample_at_rate_zero(router, ingest):
    s = router.client()
    try:
        col = Collector(s)
        wait_for(lambda: len(col.by_key("estimate/attitude")) >= 150 and col.by_key("status")
                 and col.by_key("alert"), 30, what="estimates, a status and an alert")  # fmt: skip
        with col.lock:
            keys = {k for k, _, _ in col.samples}
            encodings = {e for _, _, e in col.samples}
        assert {f"mavkin/vehicle/1/{k}" for k in KEYS} - keys <= {"mavkin/vehicle/1/event"}
        assert encodings == {"application/json"}
        est = col.by_key("estimate/attitude")
        for p in est:
            q = p["q"]
            assert abs(math.sqrt(sum(x * x for x in q)) - 1.0) < 1e-9 and q[0] >= 0
            assert abs(p["roll"]) <= math.pi and abs(p["pitch"]) <= math.pi / 2 + 1e-9
            assert abs(p["t_host"] - time.time()) < 3600 * 24 * 365 * 10
            # the angles are those of q (radians), independently of mavkin's own conversion
            w, x, y, z = q
            assert abs(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) - p["yaw"]) < 1e-9
        ts = [p["t"] for p in est]
        gaps = [b - a for a, b in zip(ts, ts[1:], strict=False)]
        # --zenoh-rate 0: every 50 Hz IMU sample, none missing on loopback
        assert all(abs(g - 0.02) < 1e-6 for g in gaps), sorted(set(round(g, 4) for g in gaps))
        gps = col.by_key("gps")[-1]
        assert -90 <= gps["lat"] <= 90 and len(gps["ned"]) == 3 and gps["fix_type"] >= 3
        truth = col.by_key("truth/attitude")[-1]
        assert set(truth) >= {"t", "t_host", "q", "roll", "pitch", "yaw"}
        err = col.by_key("error/attitude")[-1]
        assert abs(err["roll"] - math.radians(err["roll_deg"])) < 1e-12
        alert = col.by_key("alert")[0]
        assert alert["state"] == "start" and alert["axis"] in ("roll", "pitch")
        assert alert["peak_deg"] > 0.3 and alert["end_s"] is None
        status = col.by_key("status")
        assert status[-1]["imu_source"] == "RAW_IMU" and status[-1]["metrics"]["vs_autopilot"]
        # status at 1 Hz of vehicle time
        st = [p["t"] for p in status]
        assert all(0.9 < b - a < 1.1 for a, b in zip(st, st[1:], strict=False))
    finally:
        s.close()


def test_a_late_subscriber_gets_the_full_state_at_once(router, ingest):
    wait_for(lambda: (try_json(ingest.url + "/api/vehicles") or [None])[0], 20, what="a vehicle")
    s = router.client()
    try:
        replies = list(s.get("mavkin/vehicle/*/state", timeout=5.0))
        oks = [r.ok for r in replies if r.ok is not None]
        assert [str(o.key_expr) for o in oks] == ["mavkin/vehicle/1/state"]
        state = json.loads(oks[0].payload.to_string())
        assert state["online"] is True
        for kind in ("estimate", "autopilot", "error", "truth", "gps", "position", "status"):
            assert state[kind]["kind"] == kind and "t_host" in state[kind], kind
    finally:
        s.close()


@pytest.mark.parametrize("web", [[], ["--web-process"]], ids=["one process", "web process"])
def test_a_dashboard_fed_from_zenoh_shows_the_ingest_nodes_vehicle(router, ingest, web):
    with Mavkin(
        "run", "zenoh", "--zenoh-mode", "client", "--zenoh-connect", router.endpoint, *web
    ) as view:
        view.wait_up()
        state = wait_for(lambda: (try_json(view.url + "/api/vehicles/1/state") or {}).get("estimate"),
                         20, what="the vehicle on the zenoh-fed dashboard")  # fmt: skip
        # the same estimate as the ingest node's own history at that vehicle time
        hist = ingest.api("/api/vehicles/1/history?seconds=30")
        i = hist["t"].index(state["t"])
        assert hist["own_roll"][i] == state["roll"] and hist["own_yaw"][i] == state["yaw"]
        vehicles = view.api("/api/vehicles")
        assert vehicles[0]["sysid"] == 1 and vehicles[0]["online"] is True
        assert view.api("/api/health")["source"] == "zenoh"
        # an ingest node without --token acts on nothing from zenoh: the button says why
        req = urllib.request.Request(
            view.url + "/api/vehicles/1/gps-outage?seconds=5",
            method="POST",
            data=b"{}",
            headers={"Content-Type": "application/json"},
        )
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(req, timeout=10)
        assert info.value.code == 401 and "--token" in json.loads(info.value.read())["detail"]
        refused = ingest.api("/api/health")["zenoh"]["publisher"]["actions_refused"]
        assert refused.get("no token", 0) >= 1


def test_zenoh_actions_act_only_with_the_nodes_token_and_never_hold_zenoh(router):
    """An ingest node with --token T: a zenoh get without a token, or with another, is
    refused (401) and counted, and nothing happens; a dashboard node with the same token
    runs the drill on the ingest node's pipeline; 300 refused queries at once are all
    answered and the node keeps ingesting."""
    auth = {"Authorization": "Bearer T0k3n"}
    s = router.client()
    try:
        with start_ingest(router, "--sysid", "9", "--token", "T0k3n", headers=auth) as node:
            wait_for(lambda: list(s.get("mavkin/vehicle/9/state", timeout=2.0)), 20,
                     what="vehicle 9 on zenoh")  # fmt: skip
            for selector in ("mavkin/vehicle/9/action/gps-outage?seconds=5",
                             "mavkin/vehicle/9/action/gps-outage?seconds=5;token=wrong"):  # fmt: skip
                (reply,) = list(s.get(selector, timeout=5.0))
                assert reply.ok is None
                assert json.loads(reply.err.payload.to_string())["status"] == 401
            state = node.api("/api/vehicles/9/state", headers=auth)
            assert not (state.get("position") or {}).get("outage")  # no drill ran
            refused = node.api("/api/health", headers=auth)["zenoh"]["publisher"]["actions_refused"]
            assert refused == {"no token given": 1, "wrong token": 1}
            # a flood of refused queries: every one answered, none waits on another
            t0 = time.monotonic()
            handlers = [s.get("mavkin/vehicle/9/action/realign", timeout=10.0) for _ in range(300)]
            answered = sum(len(list(h)) for h in handlers)
            assert answered == 300 and time.monotonic() - t0 < 10.0
            f0 = node.api("/api/health", headers=auth)["ingest"]["framing"]["frames"]
            wait_for(lambda: node.api("/api/health", headers=auth)["ingest"]["framing"]["frames"] > f0 + 50,
                     5, what="ingestion going on")  # fmt: skip
            with Mavkin("run", "zenoh", "--zenoh-mode", "client", "--zenoh-connect",
                        router.endpoint, "--token", "T0k3n") as view:  # fmt: skip
                view.wait_up(headers=auth)
                wait_for(lambda: try_json(view.url + "/api/vehicles/9/state", headers=auth),
                         20, what="vehicle 9 on the dashboard")  # fmt: skip
                req = urllib.request.Request(
                    view.url + "/api/vehicles/9/gps-outage?seconds=5", method="POST",
                    data=b"{}", headers={**auth, "Content-Type": "application/json"},
                )  # fmt: skip
                with urllib.request.urlopen(req, timeout=10) as r:
                    assert "GPS hidden" in json.loads(r.read())["detail"]
            wait_for(
                lambda: (node.api("/api/vehicles/9/state", headers=auth).get("position") or {}).get("outage"),
                10, what="the drill on the ingest node",
            )  # fmt: skip
    finally:
        s.close()


def test_liveliness_goes_with_the_ingest_process_and_the_dashboard_marks_it_offline(router):
    s = router.client()
    alive = []
    sub = s.liveliness().declare_subscriber(
        "mavkin/vehicle/*/alive", lambda smp: alive.append((str(smp.key_expr), str(smp.kind)))
    )
    try:
        with Mavkin(
            "run", "zenoh", "--zenoh-mode", "client", "--zenoh-connect", router.endpoint
        ) as view:
            view.wait_up()
            node = start_ingest(router, "--sysid", "7")
            wait_for(
                lambda: ("mavkin/vehicle/7/alive", "SampleKind.PUT") in alive, 20, what="a token"
            )
            wait_for(lambda: [v for v in (try_json(view.url + "/api/vehicles") or []) if v["sysid"] == 7 and v["online"]],
                     20, what="the vehicle online")  # fmt: skip
            assert node.stop() == 0
            wait_for(
                lambda: ("mavkin/vehicle/7/alive", "SampleKind.DELETE") in alive,
                10,
                what="no token",
            )
            off = wait_for(lambda: [v for v in (try_json(view.url + "/api/vehicles") or []) if v["sysid"] == 7 and not v["online"]],
                           10, what="the vehicle offline")  # fmt: skip
            assert off[0]["sysid"] == 7
    finally:
        sub.undeclare()
        s.close()


def test_the_readme_subscriber_example_runs_against_a_live_service(router, ingest, capsys):
    import os
    import re

    readme = open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "README.md")).read()
    (block,) = [b for b in re.findall(r"```python\n(.*?)```", readme, re.S) if "zenoh" in b]
    assert "tcp/127.0.0.1:7447" in block
    exec(compile(block.replace("tcp/127.0.0.1:7447", router.endpoint), "README.md", "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("vehicle 1 yaw ")
    est = [ln for ln in lines if ln.startswith("mavkin/vehicle/1/estimate/attitude ")]
    assert len(est) == 50


def test_listen_with_a_zenoh_config_file_prints_json_lines(router, ingest, tmp_path):
    import subprocess
    import sys

    cfg = tmp_path / "client.json5"
    cfg.write_text(
        "{ mode: 'client', // a zenoh config, as zenoh documents it\n"
        f"  connect: {{ endpoints: ['{router.endpoint}'] }},\n"
        "  scouting: { multicast: { enabled: false } } }\n"
    )
    res = subprocess.run(
        [sys.executable, "-m", "mavkin", "listen", "mavkin/vehicle/1/estimate/attitude",
         "--zenoh-config", str(cfg), "--json", "--count", "5", "--duration", "20"],
        capture_output=True, text=True, timeout=40,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    lines = [json.loads(ln) for ln in res.stdout.splitlines()]
    assert len(lines) == 5
    assert {ln["key"] for ln in lines} == {"mavkin/vehicle/1/estimate/attitude"}
    assert all(set(ln["value"]) >= {"t", "q", "roll"} for ln in lines)


def test_listen_ends_cleanly_on_ctrl_c(router, ingest):
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "listen", "--zenoh-mode", "client",
         "--zenoh-connect", router.endpoint],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    guard = threading.Timer(30.0, proc.kill)  # readline below must not wait for ever
    guard.start()
    first = proc.stdout.readline()
    assert first.startswith("mavkin/vehicle/1/")
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=10)
    finally:
        guard.cancel()
    assert proc.returncode == 0 and "Traceback" not in err


def test_alerts_carry_their_cause_and_the_autopilots_messages_have_their_own_key(router):
    s = router.client()
    try:
        col = Collector(s, "mavkin/vehicle/7/**")
        with start_ingest(router, "--sysid", "7", "--fault", "vibration@3:60", "--speed", "4"):
            wait_for(
                lambda: [a for a in col.by_key("alert") if a.get("cause")]
                and col.by_key("autopilot/message"),
                40, what="an alert with its cause, and an autopilot message",
            )  # fmt: skip
        alert = next(a for a in col.by_key("alert") if a.get("cause"))
        assert alert["cause"].startswith("the autopilot's EKF is degraded by vibration"), alert
        assert any("Vibration compensation ON" in e["text"] for e in alert["evidence"])
        texts = [m["text"] for m in col.by_key("autopilot/message")]
        assert "Vibration compensation ON" in texts and "ArduPilot Ready" in texts
        m = next(m for m in col.by_key("autopilot/message") if m["text"] == "ArduPilot Ready")
        assert (
            m["source"] == "STATUSTEXT" and m["severity"] == 6 and m["kind"] == "autopilot_message"
        )
    finally:
        s.close()


def test_forged_samples_are_dropped_and_counted_and_the_viewer_keeps_answering(router, ingest):
    """Puts on mavkin's keys that are not what they claim ({"t": "abc"} as an estimate, an
    alert whose axis is an object, a status whose rate is a word): a zenoh-fed dashboard
    drops and counts each, and every endpoint still answers 200 with the real vehicle."""
    s = router.client()
    try:
        with Mavkin("run", "zenoh", "--zenoh-mode", "client", "--zenoh-connect",
                    router.endpoint) as view:  # fmt: skip
            view.wait_up()
            wait_for(lambda: (try_json(view.url + "/api/vehicles/1/state") or {}).get("estimate"),
                     20, what="the vehicle on the dashboard")  # fmt: skip
            forged = [
                ("mavkin/vehicle/1/estimate/attitude", {"t": "abc"}),
                ("mavkin/vehicle/1/alert", {"axis": {"x": 1}, "state": "start", "t": 1.0}),
                ("mavkin/vehicle/1/status", {"t": 1.0, "imu_rate_hz": "fast"}),
                ("mavkin/vehicle/3/gps", {"t": 1.0, "ned": "here"}),
            ]
            for key, value in forged:
                s.put(key, json.dumps(value))
            wait_for(lambda: view.api("/api/health")["zenoh"]["consumer"]["bad"] >= 4, 10,
                     what="the forged samples counted")  # fmt: skip
            for path in ("/api/vehicles", "/api/vehicles/1/state", "/api/vehicles/1/metrics",
                         "/api/vehicles/1/history?seconds=30"):  # fmt: skip
                with urllib.request.urlopen(view.url + path, timeout=5) as r:
                    assert r.status == 200, path
            assert [v["sysid"] for v in view.api("/api/vehicles")] == [1]  # no vehicle 3
            causes = view.api("/api/health")["zenoh"]["consumer"]["bad_causes"]
            assert any("t is not a number" in c for c in causes)
            assert any("axis" in c for c in causes) and any("imu_rate_hz" in c for c in causes)
    finally:
        s.close()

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
from .live import Mavkin, free_port, try_json, wait_for

zenoh = require("zenoh")

KEYS = (
    "estimate/attitude", "autopilot/attitude", "error/attitude", "truth/attitude",
    "estimate/position", "gps", "status", "event", "alert",
)  # fmt: skip


def _config(mode, listen=(), connect=()):
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")  # tests never announce themselves
    if listen:
        c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return c


class Router:
    def __init__(self):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.session = zenoh.open(_config("router", listen=[self.endpoint]))

    def restart(self):
        self.session.close()

    def client(self):
        return zenoh.open(_config("client", connect=[self.endpoint]))


class Collector:
    """Every sample under a key expression, with its key, JSON value and encoding."""

    def __init__(self, session, keyexpr="mavkin/**"):
        self.samples = []
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber(keyexpr, self._on)

    def _on(self, s):
        with self.lock:
            self.samples.append(
                (str(s.key_expr), json.loads(s.payload.to_string()), str(s.encoding))
            )

    def by_key(self, suffix):
        with self.lock:
            return [v for k, v, _ in self.samples if k.endswith(suffix)]


def _ingest(router, *extra, headers=None):
    return Mavkin(
        "run", "sim", "--zenoh-mode", "client", "--zenoh-connect", router.endpoint, *extra
    ).wait_up(headers=headers)


@pytest.fixture(scope="module")
def router():
    r = Router()
    yield r
    r.session.close()


@pytest.fixture(scope="module")
def ingest(router):
    # a low alert threshold, so that alerts start and end within seconds
    with _ingest(router, "--zenoh-rate", "0", "--imu-rate", "50", "--alert-roll-pitch", "0.3",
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
        with _ingest(router, "--sysid", "9", "--token", "T0k3n", headers=auth) as node:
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
            node = _ingest(router, "--sysid", "7")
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


def test_router_gone_does_not_slow_ingestion_and_publishing_resumes():
    r = Router()
    node = _ingest(r)
    try:

        def frames():
            return node.api("/api/health")["ingest"]["framing"]["frames"]

        wait_for(lambda: frames() > 200, 20, what="frames")
        t0, f0 = time.monotonic(), frames()
        time.sleep(2.0)  # a measurement window, not a wait for something to happen
        rate_before = (frames() - f0) / (time.monotonic() - t0)
        r.session.close()  # the router goes
        t1, f1 = time.monotonic(), frames()
        time.sleep(2.0)
        rate_during = (frames() - f1) / (time.monotonic() - t1)
        assert node.api("/api/vehicles/1/state")["estimate"] is not None
        assert rate_during > 0.8 * rate_before, (rate_before, rate_during)
        # visible while it lasts: the ingest node's health counts no router
        assert node.api("/api/health")["zenoh"]["session"]["routers"] == 0
        # the router comes back on the same endpoint: samples flow again within 2 s
        r.session = zenoh.open(_config("router", listen=[r.endpoint]))
        t_back = time.monotonic()
        col = Collector(r.session)
        wait_for(lambda: col.by_key("estimate/attitude"), 20, what="publishing again")
        assert time.monotonic() - t_back < 2.0
        assert node.api("/api/health")["zenoh"]["session"]["routers"] == 1
    finally:
        node.stop()
        r.session.close()


ROUTER_PROCESS = """
import json, sys, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"router"')
c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
c.insert_json5("transport/link/tcp/so_rcvbuf", "65536")  # small: congested at once
s = zenoh.open(c)
sub = s.declare_subscriber("mavkin/**", lambda sample: None)  # so that mavkin sends to it
print("up", flush=True)
sys.stdin.read()  # until killed
"""


def _unread_bytes(port: int) -> int:
    """Bytes waiting, unread, in the receive queues of the TCP sockets on local ``port``
    (Linux: /proc/net/tcp): how full the frozen router's side of the link is."""
    total = 0
    with open("/proc/net/tcp") as f:
        for line in f.readlines()[1:]:
            cols = line.split()
            if int(cols[1].split(":")[1], 16) == port:
                total += int(cols[4].split(":")[1], 16)
    return total


def test_a_router_that_stops_reading_does_not_slow_ingestion(tmp_path):
    """The router's process is frozen (SIGSTOP): mavkin's connection to it fills up (its
    receive queue, read from the kernel, is the proof). The best-effort keys are put from
    the ingestion loop itself and must drop, never wait; the reliable ones wait in their
    own thread. Ingestion keeps its rate and the API answers."""
    import signal
    import subprocess
    import sys

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = subprocess.Popen(
        [sys.executable, "-c", ROUTER_PROCESS, endpoint], stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    node = None
    try:
        assert router.stdout.readline().strip() == "up"
        # small socket buffers on both sides, so that the link fills within the router's
        # lease (10 s), before zenoh gives the frozen router up
        config = tmp_path / "zenoh.json5"
        config.write_text("{transport: {link: {tcp: {so_sndbuf: 65536}}}}")
        node = Mavkin(
            "run", "sim", "--speed", "4", "--imu-rate", "200", "--zenoh-rate", "0",
            "--zenoh-config", str(config), "--zenoh-mode", "client", "--zenoh-connect", endpoint,
        ).wait_up()  # fmt: skip

        def frames():
            return node.api("/api/health")["ingest"]["framing"]["frames"]

        def zenoh_health():
            return node.api("/api/health")["zenoh"]

        wait_for(lambda: zenoh_health()["publisher"]["published"].get("estimate", 0) > 500, 30,
                 what="publishing")  # fmt: skip
        t0, f0 = time.monotonic(), frames()
        time.sleep(2.0)  # a measurement window, not a wait for something to happen
        rate_before = (frames() - f0) / (time.monotonic() - t0)
        router.send_signal(signal.SIGSTOP)
        wait_for(lambda: _unread_bytes(port) > 32768, 8, what="a congested link")
        t1, f1 = time.monotonic(), frames()
        time.sleep(2.0)
        rate_during = (frames() - f1) / (time.monotonic() - t1)
        assert rate_during > 0.8 * rate_before, (rate_before, rate_during)
        assert zenoh_health()["publisher"]["errors"] == {}
    finally:
        router.send_signal(signal.SIGCONT)
        if node is not None:
            node.stop()
        router.kill()  # a zenoh router may take long to close; nothing of it is kept
        router.wait(10)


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


def test_an_access_controlled_router_serves_mavkin_nodes_and_refuses_outsiders(tmp_path):
    """docker/zenoh-acl.json5 (zenoh's user-password authentication and access control):
    mavkin's users get every key; an authenticated outsider gets nothing from mavkin and
    cannot trigger an action; a wrong password cannot even connect."""
    import os

    from .live import ROOT

    users = tmp_path / "users.txt"
    users.write_text("mavkin-ingest:ingest-pw\nmavkin-listen:listen-pw\noutsider:outsider-pw\n")
    cfg = zenoh.Config.from_file(os.path.join(ROOT, "docker", "zenoh-acl.json5"))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cfg.insert_json5("listen/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(users)))
    acl_router = zenoh.open(cfg)

    def client(user, password):
        c = _config("client", connect=[endpoint])
        c.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
        return zenoh.open(c)

    node_cfg = tmp_path / "node.json5"
    node_cfg.write_text(
        '{ transport: { auth: { usrpwd: { user: "mavkin-ingest", password: "ingest-pw" } } } }'
    )
    with pytest.raises(zenoh.ZError):
        client("mavkin-ingest", "wrong")  # authentication fails: no session at all
    insider, outsider = client("mavkin-listen", "listen-pw"), client("outsider", "outsider-pw")
    inside, outside = Collector(insider), Collector(outsider)
    outside_alive = []
    outsider.liveliness().declare_subscriber("mavkin/**", lambda s: outside_alive.append(s))
    try:
        with Mavkin("run", "sim", "--zenoh-mode", "client", "--zenoh-connect", endpoint,
                    "--zenoh-config", str(node_cfg)).wait_up():  # fmt: skip
            wait_for(
                lambda: any(e.get("kind") == "filter_ready" for e in inside.by_key("event")),
                20, what="our filter ready",
            )  # fmt: skip
            # the outsider asks for a realign and for the state: no reply reaches it
            replies = list(outsider.get("mavkin/vehicle/1/action/realign", timeout=2.0))
            assert not [r for r in replies if r.ok is not None]
            assert not list(outsider.get("mavkin/vehicle/*/state", timeout=2.0))
            # and a put of its own under mavkin/ never reaches the insider
            outsider.put("mavkin/vehicle/1/estimate/attitude", json.dumps({"forged": True}))
            n = len(inside.by_key("status"))
            wait_for(lambda: len(inside.by_key("status")) > n + 2, 10, what="more status")
            assert not [v for v in inside.by_key("estimate/attitude") if v.get("forged")]
            # no realign happened: the filter never went back to initialising
            assert not [v for v in inside.by_key("status")[n:] if v["filter"]["initialising"]]
            assert list(insider.get("mavkin/vehicle/*/state", timeout=5.0))  # insiders may
        with outside.lock:
            from_mavkin = [k for k, v, _ in outside.samples if not v.get("forged")]
        assert from_mavkin == [] and outside_alive == []
    finally:
        for s in (insider, outsider, acl_router):
            s.close()


def test_alerts_carry_their_cause_and_the_autopilots_messages_have_their_own_key(router):
    s = router.client()
    try:
        col = Collector(s, "mavkin/vehicle/7/**")
        with _ingest(router, "--sysid", "7", "--fault", "vibration@3:60", "--speed", "4"):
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


def _sockets(pid: int) -> dict[str, list[tuple[str, int]]]:
    """The process's listening TCP sockets and bound UDP sockets: (address, port) each,
    read from /proc (the kernel's own tables)."""
    import os

    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out: dict[str, list[tuple[str, int]]] = {"tcp": [], "udp": []}
    for table in ("tcp", "tcp6", "udp", "udp6"):
        with open(f"/proc/{pid}/net/{table}") as f:
            for line in f.readlines()[1:]:
                cols = line.split()
                if cols[9] not in inodes or (table.startswith("tcp") and cols[3] != "0A"):
                    continue
                addr, port = cols[1].split(":")
                raw = bytes.fromhex(addr)
                if len(raw) == 4:
                    host = ".".join(str(b) for b in raw[::-1])
                else:  # IPv6: four little-endian words
                    words = [raw[i : i + 4][::-1] for i in range(0, 16, 4)]
                    host = ":".join(w.hex() for w in words)
                out[table[:3]].append((host, int(port, 16)))
    return out


def _loopback(host: str) -> bool:
    return host.startswith("127.") or host in ("00000000:00000000:00000000:00000001",)


def test_told_nothing_a_node_stays_on_its_machine_and_the_local_nodes_find_each_other():
    """With no zenoh option: mavkin listens on loopback only (zenoh's port 7447 or, when
    that is taken, a free one, connected to the node there), binds no multicast scouting
    socket, and `mavkin listen` with no option hears both services."""
    import subprocess
    import sys

    with Mavkin("run", "sim", "--sysid", "11") as first:
        first.wait_up()
        with Mavkin("run", "sim", "--sysid", "12") as second:
            second.wait_up()
            for node in (first, second):
                socks = _sockets(node.proc.pid)
                zenoh_tcp = [s for s in socks["tcp"] if s[1] != node.port]
                assert zenoh_tcp and all(_loopback(h) for h, _ in zenoh_tcp), socks
                assert not [s for s in socks["udp"] if s[1] == 7446], socks  # no scouting
            held = [p for _, p in _sockets(first.proc.pid)["tcp"]]
            assert 7447 in held  # the first takes zenoh's port; the second connects to it
            res = subprocess.run(
                [sys.executable, "-m", "mavkin", "listen", "mavkin/vehicle/*/estimate/attitude",
                 "--json", "--count", "200", "--duration", "30"],
                capture_output=True, text=True, timeout=60,
            )  # fmt: skip
    assert res.returncode == 0, res.stderr
    heard = {json.loads(ln)["key"].split("/")[2] for ln in res.stdout.splitlines()}
    assert heard == {"11", "12"}, heard

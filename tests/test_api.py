"""The HTTP API and websocket against a real service (``mavkin run sim`` on a free loopback
port), with httpx and a real websocket client."""

import csv
import io
import json
import re
import threading
import time

import httpx
import pytest
from mavkin.view.store import COLUMNS

from .conftest import require
from .live import Mavkin, rss_kb, wait_for, ws_connect, ws_errors

require("websockets")
WS_ERRORS = ws_errors()


@pytest.fixture(scope="module", params=["one process", "web process"])
def service(request):
    """The service, and the same with --web-process: every test of it holds for both."""
    web = ["--web-process"] if request.param == "web process" else []
    # a low alert threshold, so that alerts start and end within seconds
    m = Mavkin("run", "sim", "--no-zenoh", "--alert-roll-pitch", "0.1", "--alert-hold", "0.2",
               "--alert-sigmas", "0", "--speed", "4", *web)  # fmt: skip
    m.wait_up()

    def seconds_of_history():
        h = httpx.get(m.url + "/api/vehicles/1/history?seconds=60")
        return (
            h.status_code == 200
            and len(h.json()["t"]) > 1
            and h.json()["t"][-1] - h.json()["t"][0] > 6
        )

    wait_for(seconds_of_history, 30, what="6 s of history")
    yield m
    assert m.stop() == 0, m.stderr


@pytest.fixture()
def http(service):
    with httpx.Client(base_url=service.url, timeout=5.0) as c:
        yield c


def test_every_endpoint_answers_in_its_documented_shape(http):
    health = http.get("/api/health").json()
    assert health["status"] == "ok" and health["vehicles"] == [1]
    assert health["ingest"]["framing"]["frames"] > 0
    (v,) = http.get("/api/vehicles").json()
    assert v["sysid"] == 1 and v["online"] is True and v["vehicle_type"] == 2
    st = wait_for(lambda: (s := http.get("/api/vehicles/1/state").json())["error"] and s, 10,
                  what="a comparison")  # fmt: skip
    for key in ("estimate", "autopilot", "error", "truth", "gps", "position", "status"):
        assert st[key] is not None, key
    assert set(st["estimate"]) >= {"t", "t_host", "q", "roll", "pitch", "yaw", "roll_deg"}
    assert set(st["autopilot"]) >= {"t", "t_host", "q", "roll", "pitch", "yaw"}
    assert abs(st["estimate"]["roll_deg"] - st["estimate"]["roll"] * 57.29577951308232) < 1e-9
    hist = http.get("/api/vehicles/1/history", params={"seconds": 5, "hz": 10}).json()
    assert set(COLUMNS) <= set(hist) and len(hist["t"]) >= 10
    assert all(0.099 < b - a < 0.2 for a, b in zip(hist["t"], hist["t"][1:], strict=False))
    assert hist["t"][-1] - hist["t"][0] <= 5.0
    m = wait_for(lambda: http.get("/api/vehicles/1/metrics"), 10, what="metrics")
    assert m.status_code == 200 and m.json()["vs_autopilot"]["samples"] > 0
    schema = http.get("/openapi.json").json()
    paths = set(schema["paths"])
    assert {
        "/api/health", "/api/vehicles", "/api/vehicles/{sysid}/state",
        "/api/vehicles/{sysid}/history", "/api/vehicles/{sysid}/export",
        "/api/vehicles/{sysid}/metrics", "/api/vehicles/{sysid}/realign",
        "/api/vehicles/{sysid}/gps-outage",
    } <= paths  # fmt: skip
    # typed responses: the schema names the fields, with their units
    est = schema["components"]["schemas"]["Estimate"]["properties"]
    assert "rad" in est["roll"]["description"] and "rad/s" in est["rates"]["description"]


def test_the_autopilots_messages_are_served_oldest_first_and_filter_by_severity(http):
    msgs = wait_for(lambda: http.get("/api/vehicles/1/messages").json(), 10, what="messages")
    # the simulated autopilot's boot messages (severity 6: info), in the order it sent them
    assert [m["text"] for m in msgs[:2]] == ["ArduPilot Ready", "EKF3 IMU0 initialised"]
    assert msgs[0]["source"] == "STATUSTEXT" and msgs[0]["t_s"] <= msgs[1]["t_s"]
    assert http.get("/api/vehicles/1/messages", params={"min_severity": 4}).json() == []
    assert http.get("/api/vehicles/1/messages", params={"min_severity": 9}).status_code == 422
    assert http.get("/api/vehicles/9/messages").status_code == 404


def test_alerts_in_the_api_carry_a_cause_and_evidence(http):
    # the calm simulator gives no evidence: the fields are there, null and empty
    def divergence():
        alerts = http.get("/api/vehicles/1/history", params={"seconds": 600}).json()["alerts"]
        return [a for a in alerts if a["axis"] in ("roll", "pitch", "yaw")]

    for a in wait_for(divergence, 20, what="a divergence alert"):
        assert "cause" in a and a["cause"] is None and a["evidence"] == [], a


def test_bad_parameters_get_422_and_unknown_vehicles_404(http):
    for path, params in (
        ("/api/vehicles/1/history", {"seconds": 1e9}),
        ("/api/vehicles/1/history", {"seconds": -1}),
        ("/api/vehicles/1/history", {"hz": 0}),
        ("/api/vehicles/1/export", {"format": "xml"}),
        ("/api/vehicles/1/export", {"start": 10, "end": 5}),
        ("/api/vehicles/abc/state", {}),
    ):
        r = http.get(path, params=params)
        assert r.status_code == 422, (path, params, r.text)
    for seconds in (0, -5, 1e6):
        assert (
            http.post(
                "/api/vehicles/1/gps-outage", params={"seconds": seconds}, json={}
            ).status_code
            == 422
        )
    r = http.get("/api/vehicles/42/state")
    assert r.status_code == 404 and "no vehicle with sysid 42" in r.json()["detail"]
    assert http.post("/api/vehicles/42/realign", json={}).status_code == 404


def test_export_of_a_range_as_csv_and_json_lines(http):
    t_end = http.get("/api/vehicles/1/state").json()["t"]
    start, end = t_end - 4.0, t_end - 1.0
    r = http.get("/api/vehicles/1/export", params={"start": start, "end": end, "format": "csv"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(r.text)))
    assert tuple(rows[0]) == COLUMNS
    ts = [float(row[0]) for row in rows[1:]]
    assert len(ts) > 50 and all(start <= t <= end for t in ts) and ts == sorted(ts)
    r = http.get("/api/vehicles/1/export", params={"start": start, "end": end, "format": "jsonl"})
    lines = [json.loads(ln) for ln in r.text.splitlines()]
    assert [ln["t"] for ln in lines] == ts
    assert all(isinstance(ln["own_roll"], float) for ln in lines)


def test_the_gps_outage_drill_and_realign_on_the_live_stream(http):
    r = http.post("/api/vehicles/1/gps-outage", params={"seconds": 3}, json={})
    assert r.status_code == 200 and "GPS hidden" in r.json()["detail"]
    wait_for(lambda: http.get("/api/vehicles/1/state").json()["position"]["outage"], 10,
             what="fixes hidden by the drill")  # fmt: skip
    out = wait_for(lambda: http.get("/api/vehicles/1/metrics").json()["dead_reckoning"]["outage"],
                   15, what="the drill's score")  # fmt: skip
    assert out["seconds"] == 3 and out["error_m"] is not None and out["distance_m"] >= 0
    r = http.post("/api/vehicles/1/realign", json={})
    assert r.status_code == 200 and "restarts alignment" in r.json()["detail"]
    # the filter goes through initialisation again, then is aligned
    wait_for(lambda: http.get("/api/vehicles/1/state").json()["status"]["filter"]["initialising"],
             5, every=0.02, what="re-initialisation")  # fmt: skip
    wait_for(lambda: not http.get("/api/vehicles/1/state").json()["status"]["filter"]["initialising"],
             20, what="alignment again")  # fmt: skip


def test_docs_and_redoc_are_served_with_no_internet(http):
    for page in ("/docs", "/redoc"):
        html = http.get(page).text
        refs = re.findall(r'(?:src|href)="([^"]+)"', html)
        assert refs, page
        for ref in refs:
            assert not ref.startswith(("http:", "https:", "//")), (page, ref)
            assert http.get(ref).status_code == 200, ref
        assert "fonts.googleapis" not in html and "cdn.jsdelivr" not in html


def test_static_files_cannot_escape_the_web_folder(service):
    assert httpx.get(service.url + "/static/app.js").status_code == 200
    for path in ("/static/../pyproject.toml", "/static/%2e%2e/pyproject.toml",
                 "/static/..%2fpyproject.toml", "/static/%2e%2e%2f%2e%2e%2fetc/passwd",
                 "/static//etc/passwd"):  # fmt: skip
        # raw paths, as an attacker sends them (no client-side normalisation)
        with httpx.Client(base_url=service.url) as c:
            r = c.send(c.build_request("GET", httpx.URL(service.url + path)))
        assert r.status_code in (400, 404), (path, r.status_code)
        assert "build-system" not in r.text and "root:" not in r.text


def test_cors_is_closed_by_default(http):
    r = http.get("/api/health", headers={"Origin": "http://evil.example"})
    assert "access-control-allow-origin" not in r.headers
    r = http.options(
        "/api/health",
        headers={"Origin": "http://evil.example", "Access-Control-Request-Method": "GET"},
    )
    assert "access-control-allow-origin" not in r.headers


def _ws_url(service, **params):
    q = "&".join(f"{k}={v}" for k, v in params.items())
    return f"ws://127.0.0.1:{service.port}/ws?{q}"


def test_websocket_rejects_bad_parameters(service):
    for params in (
        {"rate": 1000}, {"rate": 0}, {"rate": "fast"}, {"vehicle": "abc"}, {"rate": "1e-9"},
        {"rate": "5e-324"}, {"rate": 0.09}, {"vehicle": "%C2%B2"}, {"vehicle": "0"},
    ):  # fmt: skip
        with pytest.raises(WS_ERRORS) as info:
            ws_connect(_ws_url(service, **params)).close()
        assert "422" in str(info.value), params


def _clients(service) -> int:
    return httpx.get(service.url + "/api/health").json()["websocket_clients"]


def test_a_slow_websocket_client_that_closes_is_let_go_at_once(service):
    """At 0.1 Hz the next tick is 10 s away: the close must end the handler, not the
    tick. 20 such clients of a vehicle that sends nothing (no alert wakes them either)
    come and go; none is left counted."""
    before = _clients(service)
    for _ in range(20):
        ws = ws_connect(_ws_url(service, vehicle=7, rate=0.1))
        ws.recv(timeout=5)  # hello
        ws.close()
    wait_for(lambda: _clients(service) == before, 3, what="the closed clients let go")


def test_a_client_gone_mid_websocket_is_let_go_and_the_others_go_on(service):
    """A client that vanishes without a close frame (its socket reset) is dropped within
    2 s; another client's stream never stops."""
    import socket
    import struct

    with ws_connect(_ws_url(service, vehicle=1, rate=20)) as other:
        assert json.loads(other.recv(timeout=5))["type"] == "hello"
        base = _clients(service)
        raw = socket.create_connection(("127.0.0.1", service.port), timeout=5)
        raw.sendall(
            b"GET /ws?vehicle=1&rate=60 HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
            b"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
            b"Sec-WebSocket-Version: 13\r\n\r\n"
        )
        assert raw.recv(4096).startswith(b"HTTP/1.1 101")
        wait_for(lambda: _clients(service) == base + 1, 5, what="the raw client counted")
        # gone mid-stream: no close frame, the connection reset (SO_LINGER 0)
        raw.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        raw.close()
        t_gone = time.monotonic()
        wait_for(lambda: _clients(service) == base, 5, what="the vanished client let go")
        assert time.monotonic() - t_gone < 2.0
        # the other client kept getting state frames throughout
        end = time.monotonic() + 1.0
        states = 0
        while time.monotonic() < end:
            states += json.loads(other.recv(timeout=2))["type"] == "state"
        assert states >= 10


def test_an_oversized_websocket_message_closes_only_that_client(service):
    from mavkin.outlets.web.app import WS_MAX_BYTES

    with ws_connect(_ws_url(service, vehicle=1, rate=5), max_size=None) as big:
        assert json.loads(big.recv(timeout=5))["type"] == "hello"
        big.send("x" * (WS_MAX_BYTES + 1))
        with pytest.raises(WS_ERRORS) as info:
            for _ in range(100):
                big.recv(timeout=5)
        assert "1009" in str(info.value)  # "message too big"
    assert httpx.get(service.url + "/api/health").status_code == 200
    with ws_connect(_ws_url(service, vehicle=1, rate=5)) as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"


def test_a_slow_websocket_client_skips_frames_and_slows_nobody(service):
    """One client never reads, one reads in bursts every 2 s, one as fast as frames come:
    the fast one keeps its 20 Hz, both readers get every alert and event, memory and the
    API's answer time stay bounded."""
    stop = threading.Event()
    got = {"fast": [], "slow": []}
    ready = {"fast": threading.Event(), "slow": threading.Event()}

    def drain(ws, into, timeout, until=None, seconds=3.0):
        """What has come, until a gap of ``timeout``, ``until`` is set or ``seconds`` pass."""
        end = time.monotonic() + seconds
        while (until is None or not until.is_set()) and time.monotonic() < end:
            try:
                frame = json.loads(ws.recv(timeout=timeout))
                frame["_received"] = time.monotonic()
                into.append(frame)
            except TimeoutError:
                return

    def reader(name, pause):
        with ws_connect(_ws_url(service, vehicle=1, rate=20)) as ws:
            assert json.loads(ws.recv(timeout=5))["type"] == "hello"
            ready[name].set()
            while not stop.is_set():
                if pause:  # wakes now and then and takes what has come
                    stop.wait(pause)
                    drain(ws, got[name], 0.05, seconds=1.0)
                else:
                    drain(ws, got[name], 1.0, until=stop, seconds=60.0)
            if pause:
                drain(ws, got[name], 0.5, seconds=2.0)  # the rest: alerts are never skipped

    stuck_conn = ws_connect(_ws_url(service, vehicle=1, rate=60), close_timeout=1)
    stuck_conn.__enter__()  # connected, never reads
    rss0 = rss_kb(service.proc.pid)
    threads = [threading.Thread(target=reader, args=a) for a in (("fast", 0), ("slow", 2.0))]
    for t in threads:
        t.start()
    assert ready["fast"].wait(10) and ready["slow"].wait(10)
    # a realign now: the filter initialises again, and says so (an event) when it is ready
    assert httpx.post(service.url + "/api/vehicles/1/realign", json={}).status_code == 200
    t0 = time.monotonic()
    health_ms = []
    while time.monotonic() - t0 < 4.0:  # the API stays quick meanwhile
        h0 = time.monotonic()
        assert httpx.get(service.url + "/api/health", timeout=2.0).status_code == 200
        health_ms.append((time.monotonic() - h0) * 1e3)
        stop.wait(0.5)
    t1 = time.monotonic()
    stop.set()
    for t in threads:
        t.join(10)
        assert not t.is_alive()
    stuck_conn.__exit__(None, None, None)
    rss1 = rss_kb(service.proc.pid)
    states = [f for f in got["fast"] if f["type"] == "state"]
    in_window = [f for f in states if t0 <= f["_received"] <= t1]
    rate = len(in_window) / (t1 - t0)
    assert 16.0 <= rate <= 21.0, rate  # 20 Hz, whatever the other two do
    assert all(f["t"] is not None for f in states)

    def queued(name):  # alerts and events: each one matters
        return [
            (f["kind"], f.get("axis"), f.get("start_s"), f.get("state"), f.get("t"))
            for f in got[name]
            if f["type"] in ("alert", "event")
        ]

    assert ("filter_ready", None, None, None) in {q[:4] for q in queued("fast")}
    # every alert and event the fast reader saw (both were connected throughout), the slow one
    # saw too, although it skipped most state frames
    assert set(queued("fast")) <= set(queued("slow"))
    assert rss1 - rss0 < 30_000, (rss0, rss1)  # kB
    assert max(health_ms) < 1000.0


def _extensions(port: int) -> str:
    with ws_connect(f"ws://127.0.0.1:{port}/ws?vehicle=all") as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"
        return ws.response.headers.get("Sec-WebSocket-Extensions", "")


def test_websocket_compression_is_on_unless_switched_off(service):
    # the client offers per-message deflate: the service takes it by default
    assert "permessage-deflate" in _extensions(service.port)
    with Mavkin("run", "sim", "--no-zenoh", "--no-ws-compression") as m:
        m.wait_up()
        assert _extensions(m.port) == ""


def test_other_sites_in_the_users_browser_are_kept_out(service):
    """A page of another site (or a DNS-rebinding one) cannot act on a tokenless service
    on loopback: a text/plain POST (a CORS 'simple request', no preflight) is 415, a POST
    or websocket with another Origin 403, a Host that is not the service's 421; the
    service's own page (same Origin, JSON) acts, and so does a client with no Origin."""
    url = service.url + "/api/vehicles/1/realign"
    own = f"http://127.0.0.1:{service.port}"
    plain = httpx.post(
        url, content=b"x", headers={"Content-Type": "text/plain", "Origin": "http://evil.example"}
    )
    assert plain.status_code in (403, 415)
    assert httpx.post(url, content=b"x", headers={"Content-Type": "text/plain"}).status_code == 415
    assert httpx.post(url, json={}, headers={"Origin": "http://evil.example"}).status_code == 403
    assert httpx.post(url, json={}, headers={"Origin": own}).status_code == 200
    assert httpx.post(url, json={}).status_code == 200
    rebound = httpx.get(
        service.url + "/api/vehicles", headers={"Host": f"evil.example:{service.port}"}
    )
    assert rebound.status_code == 421 and "--allow-host" in rebound.json()["detail"]
    assert (
        httpx.get(
            service.url + "/api/vehicles", headers={"Host": f"localhost:{service.port}"}
        ).status_code
        == 200
    )
    with pytest.raises(WS_ERRORS):
        ws_connect(
            _ws_url(service, vehicle=1), additional_headers={"Origin": "http://evil.example"}
        ).close()
    with ws_connect(_ws_url(service, vehicle=1), additional_headers={"Origin": own}) as ws:
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"


def test_the_replay_controls_are_for_a_log(http):
    """The simulator is live, not a replay: its replay controls are a 409 that says so
    (whatever the command), and health's replay is null."""
    got = http.get("/api/replay")
    assert got.status_code == 409 and "not a replay" in got.json()["detail"], got.text
    post = http.post("/api/replay", json={"action": "pause"})
    assert post.status_code == 409 and "not a replay" in post.json()["detail"], post.text
    assert http.get("/api/health").json()["replay"] is None

"""Zenoh's network as mavkin meets it, with real zenoh on loopback: a router gone or no
longer reading, an access-controlled router, and what a node does when told nothing."""

import json
import time

import pytest

from .conftest import require
from .live import Mavkin, free_port, wait_for
from .zenoh_peers import Collector, Router, start_ingest, zenoh_config

zenoh = require("zenoh")


def test_router_gone_does_not_slow_ingestion_and_publishing_resumes():
    r = Router()
    node = start_ingest(r)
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
        r.session = zenoh.open(zenoh_config("router", listen=[r.endpoint]))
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
        c = zenoh_config("client", connect=[endpoint])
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

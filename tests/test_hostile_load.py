"""Hostile load beside a live vehicle: a sender making up system ids, floods of junk and of
another vehicle's frames, and a burst of history requests, each against the real
``mavkin run`` on loopback."""

import contextlib
import os
import socket
import subprocess
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .live import rss_kb as _rss_kb


@contextlib.contextmanager
def _vehicle_and_mavkin(*args: str):
    """A simulated vehicle served over UDP into ``mavkin run udpin:`` (with ``args``), up
    and estimating; yields (mavkin, its port). Both stopped by their PIDs."""
    from .live import Mavkin, free_port, wait_for

    port = free_port(socket.SOCK_DGRAM)
    sim = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "sim", "--serve", f"udpout:127.0.0.1:{port}",
         "--duration", "150"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        with Mavkin("run", f"udpin:127.0.0.1:{port}", "--no-zenoh", *args) as mk:
            mk.wait_up()
            wait_for(lambda: (mk.api("/api/vehicles/1/state") or {}).get("estimate"), 20,
                     what="vehicle 1's estimate")  # fmt: skip
            yield mk, port
    finally:
        sim.terminate()
        sim.wait(10)


# the bound docs/reliability.md and the README state for the default --max-vehicles (32)
MEMORY_BOUND_MB = 400
# MAVKIN_SOAK=1: the long forms (every flood 20 s, the made-up vehicles 60 s); the suite
# runs shorter ones, whose steady state is the same (a receive buffer fills in well under
# a second, and 32 pipelines are the most there can be from the first second on)
SOAK = os.environ.get("MAVKIN_SOAK") == "1"
MADE_UP_S = 60.0 if SOAK else 6.0


def test_made_up_system_ids_cannot_grow_the_service_past_its_stated_bound():
    """A sender making up system ids 2-255 (a heartbeat and an IMU sample each, over and
    over, for 6 s; 60 s with MAVKIN_SOAK=1) beside a simulated vehicle 1: mavkin follows
    at most --max-vehicles (the default, 32), counts the rest's events as refused, stays under its stated memory bound,
    and vehicle 1's estimate never goes stale; once the sender stops, the made-up vehicles
    are forgotten (--forget-after) and their slots free for a new vehicle."""
    from .live import wait_for

    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mavs = [mavlink.MAVLink(None, srcSystem=n, srcComponent=1) for n in range(2, 256)]

    def send(m, k):
        flood.sendto(m.heartbeat_encode(2, 3, 0, 0, 4).pack(m), ("127.0.0.1", port))
        imu = m.raw_imu_encode(k * 20_000 + 1, 0, 0, -1000, 0, 0, 0, 224, 80, -528, 0, 0)
        flood.sendto(imu.pack(m), ("127.0.0.1", port))

    try:
        with _vehicle_and_mavkin("--forget-after", "3") as (mk, port):
            stale, rss = 0.0, []
            end = time.monotonic() + MADE_UP_S
            k = 0
            while time.monotonic() < end:
                for m in mavs:  # 254 made-up vehicles, a heartbeat and a sample each
                    send(m, k)
                k += 1
                est = mk.api("/api/vehicles/1/state")["estimate"]
                stale = max(stale, time.time() - est["t_host"])
                rss.append(_rss_kb(mk.proc.pid) / 1024)
                time.sleep(0.1)
            health = mk.api("/api/health")
            followed = [v["sysid"] for v in mk.api("/api/vehicles")]
            # the sender stopped: its vehicles are forgotten, vehicle 1 (still talking) is not
            gone = wait_for(lambda: len(mk.api("/api/vehicles")) == 1 and mk.api("/api/vehicles"),
                            10, what="the made-up vehicles forgotten")  # fmt: skip
            forgotten = mk.api("/api/vehicles/forgotten")
            for _ in range(20):  # a new vehicle takes a freed slot
                send(mavs[-1], k)
                k += 1
            wait_for(lambda: 255 in [v["sysid"] for v in mk.api("/api/vehicles")], 10,
                     what="a new vehicle followed")  # fmt: skip
            fresh = time.time() - mk.api("/api/vehicles/1/state")["estimate"]["t_host"]
    finally:
        flood.close()
    print(f"\n254 made-up vehicles for {MADE_UP_S:g} s: RSS {rss[0]:.0f} -> {max(rss):.0f} MB (bound "
          f"{MEMORY_BOUND_MB} MB), worst staleness {stale:.2f} s")  # fmt: skip
    assert len(followed) == 32 and 1 in followed
    refused = health["ingest"]["vehicles_refused"]
    assert health["ingest"]["max_vehicles"] == 32 and len(refused) >= 200
    assert stale < 1.0, stale
    assert max(rss) < MEMORY_BOUND_MB
    assert [v["sysid"] for v in gone] == [1] and len(forgotten) == 31
    assert {f["sysid"] for f in forgotten} == set(followed) - {1}
    assert all(f["silent_s"] >= 3.0 and "flight" in f["summary"] for f in forgotten)
    assert fresh < 1.0


# each kind of flood, s: valid frames of another sysid, which cost a pipeline, 10 s (three
# heartbeat timeouts); bytes that never make a frame, whose cost is the framer's alone,
# 4 s each (all 20 s with MAVKIN_SOAK=1)
FLOOD_S = {"random bytes": 20.0 if SOAK else 4.0, "0xFD": 20.0 if SOAK else 4.0,
           "frames of sysid 77": 20.0 if SOAK else 6.0}  # fmt: skip


def _floods():
    """The three floods, each a list of datagrams sent round and round: random bytes,
    0xFD (every byte a candidate frame), and valid frames of another system id (a
    heartbeat and RAW_IMU, a made-up vehicle per datagram)."""
    import random

    rng = random.Random(7)
    noise = [rng.randbytes(rng.randrange(1, 1400)) for _ in range(200)]
    magic = [b"\xfd" * 1400]
    mav = mavlink.MAVLink(None, srcSystem=77, srcComponent=1)
    frames = []
    for k in range(200):
        hb = mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav)
        imu = mav.raw_imu_encode(k * 20_000, 0, 0, -1000, 0, 0, 0, 224, 80, -528, 0, 0).pack(mav)
        frames.append(hb + imu)
    return {"random bytes": noise, "0xFD": magic, "frames of sysid 77": frames}


def test_floods_from_another_sender_leave_the_vehicle_fresh_and_full_rate_at_once():
    """Beside a simulated vehicle on udpin, one sender floods as fast as it can, three
    times (random bytes and magic bytes 4 s each, valid frames of another system id 6 s,
    twice the link timeout; each 20 s with MAVKIN_SOAK=1): the vehicle's estimate is never 1 s stale, its link
    never reported lost (nor another claimant of its id, nor its streams asked for
    again), /api/health answers within 1 s, memory grows by less than 150 MB, the
    sender's excess is dropped unread and counted (over_budget), and 1 s after the flood
    the estimate is fresh and keeps pace with real time (no backlog to drain)."""
    import threading

    report = []
    with _vehicle_and_mavkin() as (mk, port):
        rss0 = _rss_kb(mk.proc.pid)
        for name, datagrams in _floods().items():
            stop = threading.Event()
            sent = [0]

            def flood(datagrams=datagrams, stop=stop, sent=sent):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.setblocking(False)
                while not stop.is_set():
                    for d in datagrams:
                        try:
                            s.sendto(d, ("127.0.0.1", port))
                            sent[0] += 1
                        except BlockingIOError:
                            time.sleep(0)
                s.close()

            ingest0 = mk.api("/api/health")["ingest"]
            before = ingest0["link"]["over_budget_datagrams"]
            sender = threading.Thread(target=flood)
            sender.start()
            stale = worst_health = 0.0
            links = set()
            end = time.monotonic() + FLOOD_S[name]
            try:
                while time.monotonic() < end:
                    h0 = time.monotonic()
                    mk.api("/api/health", timeout=5)
                    worst_health = max(worst_health, time.monotonic() - h0)
                    st = mk.api("/api/vehicles/1/state", timeout=5)
                    stale = max(stale, time.time() - st["estimate"]["t_host"])
                    links.add(st["status"]["link"])
                    time.sleep(0.1)
            finally:
                stop.set()
                sender.join(5)
            time.sleep(1.0)  # the flood is over: 1 s later the vehicle is at full rate
            a = mk.api("/api/vehicles/1/state")
            h1 = time.monotonic()
            time.sleep(1.0)
            b = mk.api("/api/vehicles/1/state")
            pace = (b["estimate"]["t"] - a["estimate"]["t"]) / (time.monotonic() - h1)
            lag = time.time() - b["estimate"]["t_host"]
            health = mk.api("/api/health")
            dropped = health["ingest"]["link"]["over_budget_datagrams"] - before
            rss = _rss_kb(mk.proc.pid)
            report.append((name, sent[0], dropped, stale, worst_health, pace, lag, rss))
            print(f"\nflood of {name}: {sent[0]:,} datagrams sent, {dropped:,} over budget, "
                  f"worst staleness {stale:.2f} s, health worst {worst_health * 1e3:.0f} ms, "
                  f"after: {pace:.2f} s of vehicle time a second, RSS +{(rss - rss0) / 1e3:.0f} MB")  # fmt: skip
            assert stale < 1.0 and links == {"up"}, (name, stale, links)
            assert worst_health < 1.0, (name, worst_health)
            assert dropped > sent[0] // 4 and sent[0] > 20_000, (name, sent[0], dropped)
            assert 0.9 < pace < 1.1 and lag < 0.5, (name, pace, lag)
            assert rss - rss0 < 150_000, (name, rss0, rss)
            # another system id's heartbeats, acks and reboots are not the vehicle's: no
            # second claimant of its id, its streams not asked for again
            ingest = health["ingest"]
            assert ingest["link"]["spoofed_sysid"] == 0, ingest["link"]
            if name == "frames of sysid 77":  # (the first flood starts as the asking ends)
                assert ingest["streams"]["sent"] == ingest0["streams"]["sent"], ingest["streams"]


def test_rest_load_never_holds_ingestion_and_one_client_cannot_take_it_all():
    """300 history requests of the whole 600 s at once (20 client addresses, 15 each, each
    at its own rate, 5-20 Hz, so that no answer is shared; the ring full, 36,000 rows), in
    one process beside a live vehicle: its
    reads never wait 100 ms for the loop meanwhile (the windows are made from a snapshot
    in worker threads, not on the loop that ingestion shares), and every request is
    answered. A 21st client asking 40 at once has some refused (429) at once."""
    import asyncio

    import httpx

    async def load(url: str) -> tuple[list[int], list[int], float]:
        async def ask(addr: str, n: int, k0: int) -> list[int]:
            transport = httpx.AsyncHTTPTransport(local_address=addr)
            async with httpx.AsyncClient(transport=transport, timeout=120) as c:
                rs = await asyncio.gather(*(
                    c.get(f"{url}/api/vehicles/1/history", params={"seconds": 600, "hz": 5 + (k0 + i) * 0.05})
                    for i in range(n)
                ))  # fmt: skip
                return [r.status_code for r in rs]

        stale, waited, done = 0.0, 0.0, False

        async def poll() -> None:
            # the service's own measure, the worst wait over the last 5-10 s, read every
            # 2 s covers the whole load
            nonlocal stale, waited
            async with httpx.AsyncClient(timeout=10) as c:
                n = 0
                while not done or n % 40:
                    st = (await c.get(f"{url}/api/vehicles/1/state")).json()
                    stale = max(stale, time.time() - st["estimate"]["t_host"])
                    if n % 40 == 0:
                        h = (await c.get(f"{url}/api/health")).json()
                        waited = max(waited, h["ingest"]["queue"]["wait_ms"])
                    n += 1
                    await asyncio.sleep(0.05)

        poller = asyncio.ensure_future(poll())
        await asyncio.sleep(0.5)
        many = asyncio.gather(*(ask(f"127.0.0.{2 + a}", 15, 15 * a) for a in range(20)))
        greedy = await ask("127.0.0.99", 40, 400)
        codes = [c for cs in await many for c in cs]
        done = True
        await poller
        return codes, greedy, stale, waited

    from .live import Mavkin, free_port, serve_sim_fast_then_real, try_json, wait_for

    # the vehicle's first 605 s at 60 times real time fill the 600 s ring in 10 s; then it
    # flies in real time, as a vehicle does, while the load comes
    port = free_port(socket.SOCK_DGRAM)
    sender = serve_sim_fast_then_real(port, 605.0, 60.0, 700.0)
    try:
        with Mavkin("run", f"udpin:127.0.0.1:{port}", "--no-zenoh") as mk:
            mk.wait_up()

            def full() -> bool:
                h = try_json(mk.url + "/api/vehicles/1/history?seconds=600&hz=1") or {}
                t = h.get("t") or []
                return len(t) > 1 and t[-1] - t[0] > 590

            wait_for(full, 60, every=0.5, what="600 s of history")
            t0 = time.monotonic()
            codes, greedy, stale, waited = asyncio.run(load(mk.url))
            took = time.monotonic() - t0
            health = mk.api("/api/health")
    finally:
        sender.kill()
        sender.wait(10)
    # ingestion's latency as the service measures it: the longest a read waited for the
    # loop; the age seen from here also holds this process's own time reading the answers,
    # on the same two cores: printed, not asserted
    print(f"\n300 history requests at once: answered in {took:.1f} s; a read waited at most "
          f"{waited:.0f} ms for the loop; the estimate seen from here at most "
          f"{stale * 1e3:.0f} ms old")  # fmt: skip
    assert codes == [200] * 300
    assert 429 in greedy and greedy.count(200) >= 16
    assert health["requests_refused"] == {"127.0.0.99": greedy.count(429)}
    assert waited < 100, waited

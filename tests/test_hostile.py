"""Hostile input from the link: frames that are valid on the wire but lie about their size."""

import contextlib
import json
import os
import socket
import subprocess
import sys
import time
import urllib.request

from mavkin.ingest import Ingestor
from mavkin.ingest.handlers import HANDLERS
from mavkin.mavlink.framing import CRC_EXTRA, PAYLOAD_LEN, crc_x25
from pymavlink.dialects.v20 import ardupilotmega as mavlink


def v2_frame(msgid: int, payload: bytes, sysid=1, compid=1, seq=0) -> bytes:
    """A CRC-valid, unsigned MAVLink 2 frame with any payload length (built by hand: pymavlink
    would never encode a wrong length)."""
    header = bytes(
        (len(payload), 0, 0, seq, sysid, compid, msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16)
    )
    crc = crc_x25(header + payload, CRC_EXTRA[msgid])
    return b"\xfd" + header + payload + bytes((crc & 0xFF, crc >> 8))


def heartbeat_payload() -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mav.heartbeat_encode(2, 3, 81, 4, 4)
    return msg.pack(mav)[10:-2]  # the 9-byte payload of a real heartbeat


def test_overlong_heartbeat_is_decoded_like_pymavlink():
    long_hb = v2_frame(0, heartbeat_payload() + bytes(range(1, 12)))  # 20 bytes, 9 expected
    ref = mavlink.MAVLink(None)
    ref.robust_parsing = True
    (msg,) = ref.parse_buffer(long_hb)
    assert msg.get_type() == "HEARTBEAT"

    ing = Ingestor()
    events = ing.feed(long_hb, 1.0)
    (hb,) = events
    assert (hb.vehicle_type, hb.autopilot, hb.base_mode, hb.custom_mode, hb.system_status) == (
        msg.type,
        msg.autopilot,
        msg.base_mode,
        msg.custom_mode,
        msg.system_status,
    )
    assert ing.framer.stats.long_payload == 1
    assert ing.stats.decode_errors == {}


def test_overlong_payload_of_every_handled_message_never_raises():
    ing = Ingestor()
    for msgid in sorted(HANDLERS):
        size = PAYLOAD_LEN[msgid]
        # all 0xFF bytes: NaN floats, extreme integers, then 40 bytes past the end
        ing.feed(v2_frame(msgid, b"\xff" * (size + 40)), 1.0)
    assert ing.framer.stats.long_payload == len(HANDLERS)
    assert ing.framer.stats.frames == len(HANDLERS)


def _free_port(kind) -> int:
    from .live import free_port

    return free_port(kind)


def _get(url: str, timeout=1.0):
    with urllib.request.urlopen(url, timeout=timeout) as r:
        return json.loads(r.read())


def test_overlong_heartbeat_datagram_does_not_kill_mavkin_run():
    udp = _free_port(socket.SOCK_DGRAM)
    http = _free_port(socket.SOCK_STREAM)
    proc = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "run", f"udpin:127.0.0.1:{udp}",
         "--http", f"127.0.0.1:{http}", "--status-every", "0", "--no-zenoh"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                _get(f"http://127.0.0.1:{http}/api/health")
                break
            except OSError:
                assert proc.poll() is None, proc.stderr.read().decode()
                assert time.monotonic() < deadline, "service did not come up"
                time.sleep(0.1)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        good = v2_frame(0, heartbeat_payload(), seq=1)
        deadline = time.monotonic() + 10
        health = {}
        while time.monotonic() < deadline:
            sock.sendto(v2_frame(0, heartbeat_payload() + b"\x01" * 30), ("127.0.0.1", udp))
            sock.sendto(good, ("127.0.0.1", udp))
            health = _get(f"http://127.0.0.1:{http}/api/health")
            if health["ingest"]["framing"]["long_payload"] >= 3 and health["vehicles"] == [1]:
                break
            time.sleep(0.05)
        sock.close()
        assert proc.poll() is None, proc.stderr.read().decode()
        assert health["ingest"]["framing"]["long_payload"] >= 3
        assert health["vehicles"] == [1]
    finally:
        proc.terminate()
        proc.wait(10)


def test_crafted_ids_cannot_grow_the_counters():
    """20,000 frames with different unknown 24-bit message ids, and as many heartbeats from
    random senders (half with a bad CRC): every table keyed by what a sender picks stays
    within its limit; the totals go on counting."""
    import random

    from mavkin.ingest.ingestor import MAX_SENDERS

    rng = random.Random(1)
    ok = [b for b in range(256) if b not in (0xFD, 0xFE)]  # no magic bytes inside a frame

    def byte():
        return rng.choice(ok)

    ing = Ingestor()
    n = 20_000
    for i in range(n):
        header = bytes((0, 0, 0, byte(), byte(), byte(), byte(), byte(), byte() | 0x40))
        ing.feed(b"\xfd" + header + b"\x00\x00", 0.0)  # an id no dialect knows
        hb = v2_frame(0, heartbeat_payload(), sysid=byte() or 1, compid=byte(), seq=byte())
        if i % 2:
            hb = hb[:-2] + bytes((hb[-2] ^ 0x55, hb[-1]))  # a bad CRC
        ing.feed(hb, 0.0)
    ing.flush(0.0)
    fs = ing.framer.stats
    assert len(fs.unknown_msgid) <= fs.unknown_msgid.limit + 1
    # counted, beyond the limit under "other" (a few crafted frames whose random CRC bytes
    # start a candidate frame are taken as one bad run with their neighbour)
    assert sum(fs.unknown_msgid.values()) > 0.98 * n and sum(fs.bad_crc.values()) > 0.95 * n / 2
    assert fs.frames == n // 2
    assert fs.unknown_msgid["other"] > 0
    assert len(ing.stats.seq) <= MAX_SENDERS and ing.stats.untracked_frames > 0
    assert len(ing.stats.other_senders) <= ing.stats.other_senders.limit + 1
    d = fs.as_dict()
    assert list(d["unknown_msgid_by_id"])[-1] == "other" and len(d["unknown_msgid_by_id"]) <= 65


def test_the_handoff_measures_how_long_reads_wait_for_the_loop(monkeypatch):
    import asyncio
    import threading

    from mavkin.handoff import Handoff

    async def main() -> tuple[float, float, float]:
        hand = Handoff(asyncio.get_running_loop(), 100, drop_oldest=True)
        put = threading.Thread(target=hand.put, args=([1, 2],))
        put.start()
        put.join()
        time.sleep(0.15)  # the loop busy elsewhere: the reads wait
        assert await hand.take() == [1, 2]
        first = hand.recent_wait_s
        hand.put([3])
        assert await hand.take() == [3]  # at once: the worst stands
        second = hand.recent_wait_s
        monkeypatch.setattr(Handoff, "WAIT_WINDOW_S", 0.05)
        time.sleep(0.12)  # two windows with nothing: forgotten
        return first, second, hand.recent_wait_s

    first, second, later = asyncio.run(main())
    assert 0.15 <= first < 0.5 and second == first and later == 0.0


def test_the_live_handoff_drops_the_oldest_and_counts_while_a_replay_waits():
    import asyncio
    import threading

    from mavkin.handoff import Handoff

    async def main():
        loop = asyncio.get_running_loop()
        live = Handoff(loop, capacity=100, drop_oldest=True)
        for i in range(25):
            assert live.put(list(range(i * 10, i * 10 + 10)))
        assert live.dropped == 150 and live.overloaded
        got = await live.take()
        assert got == list(range(150, 250))  # the newest 100, in order

        replay = Handoff(loop, capacity=10, drop_oldest=False)
        stop = threading.Event()
        done = []

        def writer():
            for i in range(5):
                done.append(replay.put([i] * 6, stop))
            replay.end()

        t = threading.Thread(target=writer)
        t.start()
        seen = []
        while True:
            batch = await replay.take()
            if not batch:
                break
            assert len(batch) <= 12
            seen.extend(batch)
        t.join(5)
        assert seen == [i for i in range(5) for _ in range(6)] and replay.dropped == 0
        assert done == [True] * 5

    asyncio.run(main())


def _rss_kb(pid: int) -> int:
    import re

    with open(f"/proc/{pid}/status") as f:
        return int(re.search(r"VmRSS:\s+(\d+)", f.read()).group(1))


def _try(fn):
    try:
        return fn()
    except OSError:
        return None


def test_a_burst_of_reads_never_holds_the_loop_from_its_other_tasks():
    """Thousands of reads queued at once (a TCP flood, a busy radio) are ingested in turns:
    between turns the loop runs its other tasks (the API, the websockets), where before it
    ran them only once the whole burst was in."""
    import asyncio

    from mavkin.handoff import Handoff
    from mavkin.runner import TURN_S, pump
    from mavkin.session import Session
    from mavkin.sim import Simulator
    from mavkin.sources.base import Source

    class Ended(Source):
        live = True

        def chunks(self):
            return iter(())

    session = Session()
    frames = list(Simulator(scenario="square", seed=1).frames(120.0))  # ~29,000 frames

    async def main():
        hand = Handoff(asyncio.get_running_loop(), 50_000, drop_oldest=True)
        hand.put(frames)  # one burst, taken by the loop as one batch
        ticks = 0
        done = False

        async def other_task():
            nonlocal ticks
            while not done:
                ticks += 1
                await asyncio.sleep(0)

        task = asyncio.ensure_future(other_task())
        await asyncio.sleep(0)
        start = ticks
        t0 = time.perf_counter()
        await pump(Ended(), session.ingestor, session.hub, handoff=hand)
        wall = time.perf_counter() - t0
        done = True
        await task
        return ticks - start, wall

    turns, wall = asyncio.run(main())
    assert session.ingestor.framer.stats.frames == len(frames)  # nothing lost
    # without turns the other task runs only at the awaits around the batch (a few times);
    # with them, once per TURN_S of ingestion (half of that: slack for the tick itself)
    assert turns >= max(10, 0.5 * wall / TURN_S - 3), (turns, wall)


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
MADE_UP_S = 60.0 if SOAK else 10.0


def test_made_up_system_ids_cannot_grow_the_service_past_its_stated_bound():
    """A sender making up system ids 2-255 (a heartbeat and an IMU sample each, over and
    over, for 10 s; 60 s with MAVKIN_SOAK=1) beside a simulated vehicle 1: mavkin follows at most --max-vehicles (the
    default, 32), counts the rest's events as refused, stays under its stated memory bound,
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
# 6 s each (all 20 s with MAVKIN_SOAK=1)
FLOOD_S = {"random bytes": 20.0 if SOAK else 6.0, "0xFD": 20.0 if SOAK else 6.0,
           "frames of sysid 77": 20.0 if SOAK else 10.0}  # fmt: skip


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
    times (random bytes and magic bytes 6 s each, valid frames of another system id 10 s;
    each 20 s with MAVKIN_SOAK=1):
    the
    vehicle's estimate is never 1 s stale, its link never reported lost (nor another
    claimant of its id, nor its streams asked for again), /api/health
    answers within 1 s, memory grows by less than 150 MB, the sender's excess is dropped
    unread and counted (over_budget), and 1 s after the flood the estimate is fresh and
    keeps pace with real time (no backlog to drain)."""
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

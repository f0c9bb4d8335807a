"""Hostile input from the link: frames that are valid on the wire but lie about their size."""

import contextlib
import json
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


FLOOD_S = 30.0


def test_a_udp_flood_neither_swells_nor_stalls_the_service_and_the_vehicle_goes_on():
    """A real vehicle (the simulator, real time) and, from another port, a flood of junk and
    crafted frames as fast as one process sends for 30 s: the health endpoint answers
    within 1 s throughout, memory stays bounded, and the estimate goes on afterwards."""
    import random
    import threading

    from .live import Mavkin, get_json, wait_for

    udp = _free_port(socket.SOCK_DGRAM)
    node = Mavkin("run", f"udpin:127.0.0.1:{udp}", "--no-zenoh").wait_up()
    sim = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "sim", "--serve", f"udpout:127.0.0.1:{udp}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        state = lambda: get_json(node.url + "/api/vehicles/1/state")  # noqa: E731
        wait_for(lambda: (s := _try(state)) and s["estimate"] and s["t"] > 3, 30, what="a vehicle")
        rng = random.Random(7)
        junk = [bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280))) for _ in range(200)]
        junk += [  # crafted frames with ids no dialect knows
            b"\xfd" + bytes((40, 0, 0, 0, 9, 9)) + rng.randrange(20000, 1 << 24).to_bytes(3, "little")
            + b"\x00" * 42
            for _ in range(200)
        ]  # fmt: skip
        stop = threading.Event()
        sent = [0]

        def flood():
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            while not stop.is_set():
                for d in junk:
                    s.sendto(d, ("127.0.0.1", udp))
                sent[0] += len(junk)
            s.close()

        rss0 = _rss_kb(node.proc.pid)
        t = threading.Thread(target=flood)
        t.start()
        worst, rss_max = 0.0, rss0
        t0 = time.monotonic()
        try:
            while time.monotonic() - t0 < FLOOD_S:
                h0 = time.monotonic()
                get_json(node.url + "/api/health", timeout=2.0)
                worst = max(worst, time.monotonic() - h0)
                rss_max = max(rss_max, _rss_kb(node.proc.pid))
                time.sleep(0.2)
        finally:
            stop.set()
            t.join(5)
        health = get_json(node.url + "/api/health")
        q = health["ingest"]["queue"]
        print(f"\nflood: {sent[0]} datagrams sent in {FLOOD_S:g} s, {health['ingest']['framing']['bytes_in'] / 1e6:.0f} MB "
              f"read by mavkin (the kernel drops the rest), {q['dropped']} dropped at the hand-over, "
              f"health worst {worst * 1e3:.0f} ms, RSS +{(rss_max - rss0) / 1e3:.1f} MB")  # fmt: skip
        assert worst < 1.0, worst
        assert rss_max - rss0 < 150_000, (
            rss0,
            rss_max,
        )  # kB: the hand-over and counters are bounded
        fr = health["ingest"]["framing"]
        assert fr["junk_bytes"] > 0 and fr["unknown_msgid"] > 0 and sent[0] > 10_000
        assert len(fr["unknown_msgid_by_id"]) <= 65
        t_after = state()["t"]
        wait_for(lambda: state()["t"] > t_after + 2.0, 10, what="the estimate to go on")
        assert node.proc.poll() is None
    finally:
        sim.terminate()
        sim.wait(10)
        node.stop()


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
         "--duration", "60"],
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


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


# the bound docs/reliability.md and the README state for the default --max-vehicles (32)
MEMORY_BOUND_MB = 400


def test_made_up_system_ids_cannot_grow_the_service_past_its_stated_bound():
    """A sender making up system ids 2-255 (a heartbeat and an IMU sample each, over and
    over, for 30 s) beside a simulated vehicle 1: mavkin follows at most --max-vehicles (the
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
            end = time.monotonic() + 30.0
            k = 0
            while time.monotonic() < end:
                for m in mavs:  # 254 made-up vehicles, a heartbeat and a sample each
                    send(m, k)
                k += 1
                est = mk.api("/api/vehicles/1/state")["estimate"]
                stale = max(stale, time.time() - est["t_host"])
                rss.append(_rss_mb(mk.proc.pid))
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
    print(f"\n254 made-up vehicles for 30 s: RSS {rss[0]:.0f} -> {max(rss):.0f} MB (bound "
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


def test_a_flood_of_magic_byte_datagrams_leaves_the_vehicle_fresh():
    """1,400-byte datagrams of 0xFD (every byte a candidate frame) as fast as one sender
    sends them, for 8 s, beside a simulated vehicle: its estimate is never 1 s stale and
    its link never reported lost (the scan in Python, MAVKIN_PURE_PYTHON=1, fails this)."""
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    flood.setblocking(False)
    junk = b"\xfd" * 1400
    sent = 0
    try:
        with _vehicle_and_mavkin() as (mk, port):
            stale, links = 0.0, set()
            end = time.monotonic() + 8.0
            next_poll = 0.0
            while time.monotonic() < end:
                for _ in range(200):
                    try:
                        flood.sendto(junk, ("127.0.0.1", port))
                        sent += 1
                    except BlockingIOError:
                        break
                if time.monotonic() >= next_poll:
                    state = mk.api("/api/vehicles/1/state", timeout=5)
                    stale = max(stale, time.time() - state["estimate"]["t_host"])
                    links.add(state["status"]["link"])
                    next_poll = time.monotonic() + 0.1
            health = mk.api("/api/health")
    finally:
        flood.close()
    read = health["ingest"]["framing"]["bytes_in"]
    print(f"\n0xFD flood: {sent:,} datagrams sent, {read:,} bytes read, worst staleness "
          f"{stale:.2f} s")  # fmt: skip
    assert read > 50_000_000  # a real flood reached the framer (the kernel drops the rest)
    assert stale < 1.0 and links == {"up"}

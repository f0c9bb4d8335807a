"""Hostile input from the link: frames that are valid on the wire but lie about their size."""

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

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
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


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

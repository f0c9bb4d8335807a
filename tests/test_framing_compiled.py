"""The framer's one-whole-frame path in C (service/mavlink/_framing.c) against its Python
reference, ``Framer._whole_reference``: the same frame, or the same None, and the same
counts, for every message of the dialect and for chunks that are not one good frame.

The frames are built here byte by byte, with pymavlink's own X.25 for the checksum."""

import random
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mavkin.mavlink import framing
from mavkin.mavlink.framing import CRC_EXTRA, PAYLOAD_LEN, Frame, Framer
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.conftest import assert_built_on_ci, skip_without_kernel

pytestmark = skip_without_kernel(framing.COMPILED)


def _crc(body: bytes, extra: int) -> bytes:
    c = mavlink.x25crc(body)
    c.accumulate(bytes((extra,)))
    return struct.pack("<H", c.crc)


def v1(msgid, payload, sysid=1, compid=1, seq=7, extra=None):
    body = bytes((len(payload), seq, sysid, compid, msgid)) + payload
    return b"\xfe" + body + _crc(body, CRC_EXTRA[msgid] if extra is None else extra)


def v2(msgid, payload, sysid=1, compid=1, seq=7, flags=0, signature=b"", extra=None):
    ids = bytes((msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16))
    body = bytes((len(payload), flags, 0, seq, sysid, compid)) + ids + payload
    return (
        b"\xfd" + body + _crc(body, CRC_EXTRA.get(msgid, 0) if extra is None else extra) + signature
    )


def both(data):
    """(C result, reference result, C stats, reference stats) for one chunk."""
    a, b = Framer(), Framer()
    return a._whole(data), b._whole_reference(data), a.stats, b.stats


def assert_same(data, expect_frame: bool | None = None):
    got, want, sa, sb = both(data)
    assert got == want
    assert sa == sb
    if expect_frame is not None:
        assert (got is not None) == expect_frame, data.hex()
    return got


def test_every_message_of_the_dialect_as_mavlink_1_and_2():
    rng = random.Random(1)
    seen = 0
    for msgid, size in sorted(PAYLOAD_LEN.items()):
        payload = bytes(rng.randrange(256) for _ in range(size))
        sysid, compid, seq = rng.randrange(256), rng.randrange(256), rng.randrange(256)
        f = assert_same(v2(msgid, payload, sysid, compid, seq), True)
        assert (f.msgid, f.sysid, f.compid, f.seq, f.version) == (msgid, sysid, compid, seq, 2)
        assert f.payload == payload
        if msgid < 256:
            f = assert_same(v1(msgid, payload, sysid, compid, seq), True)
            assert (f.msgid, f.version, f.payload) == (msgid, 1, payload)
        seen += 1
    assert seen == len(PAYLOAD_LEN) > 250


def test_a_real_pymavlink_frame_is_read_and_its_raw_bytes_kept():
    m = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    raw = bytes(m.attitude_encode(1234, 0.1, -0.2, 3.0, 0.01, 0.02, 0.03).pack(m))
    f = assert_same(raw, True)
    assert f.raw == raw and (f.msgid, f.sysid) == (mavlink.MAVLINK_MSG_ID_ATTITUDE, 3)
    for kind in (bytearray, memoryview):  # any buffer, its raw bytes as bytes
        f = assert_same(kind(raw), True)
        assert type(f.raw) is bytes and f.raw == raw


def test_short_and_long_payloads_padded_or_cut_and_counted():
    msgid, size = mavlink.MAVLINK_MSG_ID_RAW_IMU, PAYLOAD_LEN[mavlink.MAVLINK_MSG_ID_RAW_IMU]
    payload = bytes(range(1, size + 1))
    f = assert_same(v2(msgid, payload[:10]), True)  # MAVLink 2 drops trailing zeros
    assert f.payload == payload[:10] + bytes(size - 10)
    a = Framer()
    f = a._whole(v2(msgid, payload + b"\x07\x08"))  # a newer dialect's extension fields
    assert f.payload == payload and a.stats.long_payload == 1
    assert_same(v2(msgid, payload + b"\x07\x08"), True)
    assert_same(v2(msgid, b""), True)  # all zeros


def test_signed_frames_counted():
    msgid = mavlink.MAVLINK_MSG_ID_HEARTBEAT
    data = v2(msgid, bytes(PAYLOAD_LEN[msgid]), flags=1, signature=bytes(range(13)))
    a = Framer()
    assert a._whole(data) is not None and a.stats.signed_frames == 1
    assert_same(data, True)
    assert_same(data[:-1], False)  # the signature one byte short
    assert_same(v2(msgid, bytes(9), flags=1), False)  # the flag without a signature


def test_anything_but_one_good_frame_goes_to_the_scan():
    msgid = mavlink.MAVLINK_MSG_ID_ATTITUDE
    good = v2(msgid, bytes(range(PAYLOAD_LEN[msgid])))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0x01
    bad_payload = bytearray(good)
    bad_payload[12] ^= 0x80
    cases = [
        b"", good[:7], good[:-1], good + b"\x00", good + good, b"\x00" + good[1:],
        bytes(bad_crc), bytes(bad_payload),
        v2(msgid, bytes(28), flags=2),  # an unknown incompatibility flag
        v2(msgid, bytes(28), extra=CRC_EXTRA[msgid] ^ 1),  # another dialect's message
        # unknown ids, with any CRC_EXTRA (an unknown id is never checked as if known)
        *(v2(i, bytes(4), extra=e) for i in (60000, 70000) for e in (0, 0xFF)),
        v1(mavlink.MAVLINK_MSG_ID_ATTITUDE, bytes(28))[:-3] + b"\x00\x00\x00",
    ]  # fmt: skip
    for data in cases:
        assert_same(data, False)


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 2**24 - 1), st.binary(max_size=260), st.sampled_from([1, 2]),
    st.integers(0, 255), st.binary(max_size=3), st.integers(-1, 40),
)  # fmt: skip
def test_random_frames_and_their_damage(msgid, payload, version, flags, tail, flip):
    payload = payload[:255]
    if version == 1:
        data = v1(msgid & 0xFF, payload) if (msgid & 0xFF) in CRC_EXTRA else b"\xfe" + payload
    else:
        data = v2(msgid, payload, flags=flags)
    data = bytearray(data + tail)
    if 0 <= flip < len(data):
        data[flip] ^= 0x5A
    assert_same(bytes(data))


def test_a_whole_log_gives_the_same_frames_and_counts_with_either_path(monkeypatch):
    from mavkin.sim import Simulator

    chunks = [raw for _, raw in Simulator(scenario="square", seed=3).frames(5)]
    chunks += [b"\xfd\x01", b"junk", chunks[0] + chunks[1]]  # the scan's share too

    def run():
        fr = Framer()
        out = [f for c in chunks for f in fr.feed(c)] + fr.flush()
        return out, fr.stats

    compiled = run()
    monkeypatch.setattr(framing, "COMPILED", False)
    reference = run()
    assert compiled == reference
    # every simulator frame, the two of the last chunk again; the scrap is junk
    assert len(compiled[0]) == len(chunks) - 3 + 2
    assert compiled[1].junk_bytes == 2 + 4


def test_bad_tables_are_refused_and_the_good_ones_restored():
    with pytest.raises(TypeError, match="crc_extra"):
        framing._framing.configure([], PAYLOAD_LEN, Frame)
    with pytest.raises(ValueError, match="not a byte"):
        framing._framing.configure({0: 300}, PAYLOAD_LEN, Frame)
    with pytest.raises(RuntimeError, match="configure"):
        framing._framing.whole(b"\xfd" + bytes(20))  # refused tables leave it unconfigured
    framing._framing.configure(CRC_EXTRA, PAYLOAD_LEN, Frame)
    assert_same(v2(0, bytes(9)), True)


def test_the_extension_is_built_on_ci():
    assert_built_on_ci(framing.COMPILED, "service/mavlink/_framing.c")


# ------------------------------------------------------------------ the scan in C


def _pieces():
    """Good frames (MAVLink 1 and 2, signed), frames with a bad CRC or unknown id, runs of
    magic bytes, bad flags and random junk: what a dirty link carries."""
    hb = v2(0, bytes(9))
    good = st.sampled_from([hb, v1(0, bytes(9)), v2(30, bytes(28)), v2(0, bytes(9), flags=1,
                            signature=bytes(13)), v1(27, bytes(26))])  # fmt: skip
    bad = st.sampled_from([v2(0, bytes(9), extra=1), v1(0, bytes(9), extra=3),
                           v2(0xFFFF00 & 0x7FFF00, bytes(4)), b"\xfd\x09\x02" + bytes(20)])  # fmt: skip
    runs = st.integers(1, 300).flatmap(lambda k: st.sampled_from([b"\xfd" * k, b"\xfe" * k]))
    return st.lists(st.one_of(good, bad, runs, st.binary(max_size=64)), max_size=30)


@settings(max_examples=300)
@given(_pieces(), st.lists(st.integers(1, 400), max_size=20))
def test_the_scan_in_c_decides_as_its_reference_for_any_stream_in_any_chunks(pieces, cuts):
    """Both framers take the same stream in the same chunks: the same frames, the same
    counts of every kind, the same bytes held back, then the same at the end."""
    data = b"".join(pieces)
    a, b = Framer(compiled=True), Framer(compiled=False)
    pos = 0
    for cut in [*cuts, len(data)]:
        chunk = data[pos : pos + cut]
        pos += len(chunk)
        assert a.feed(chunk) == b.feed(chunk)
        assert a.buffered == b.buffered
    assert a.flush() == b.flush()
    assert a.stats == b.stats


def test_a_datagram_of_magic_bytes_costs_a_few_random_ones():
    """The flood that made resync an amplifier: 1,400 bytes of 0xFD, or of 0xFE (every
    byte a candidate; 0xFE's message 254 is known, so each is a checksum over 261 bytes)
    against 1,400 random bytes, through the scan in C, as bench/fuzz.py measures it. A
    ratio in one run, not a time: held under 10x (the scan in Python gives 21x for 0xFD)."""
    from bench.fuzz import magic_cost

    assert magic_cost(reps=300) < 10.0

"""The framer against pymavlink's own encoder and parser, and against dirty input."""

import random

from hypothesis import given, settings
from hypothesis import strategies as st
from mavkin.mavlink.framing import Framer
from mavkin.mavlink.messages import MSG_NAME
from mavkin.sim import Simulator
from pymavlink.dialects.v20 import ardupilotmega as mavlink


class _Sink:
    def __init__(self):
        self.buf = b""

    def write(self, b):
        self.buf = bytes(b)


def encoded(n=60, seed=0):
    """A mixed MAVLink 1 / 2 stream of real messages from two senders."""
    rng = random.Random(seed)
    a = mavlink.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    b = mavlink.MAVLink(_Sink(), srcSystem=255, srcComponent=190)
    frames = []
    for i in range(n):
        m = a if i % 3 else b
        kind = i % 4
        if kind == 0:
            msg = m.heartbeat_encode(2, 3, 0, 0, 4)
        elif kind == 1:
            msg = m.raw_imu_encode(i * 20000, 1, -2, -1000, 3, 4, 5, 100, 200, -300, 0, 0)
        elif kind == 2:
            msg = m.attitude_encode(i * 20, 0.1, -0.2, 3.0, 0.01, 0.02, 0.03)
        else:
            msg = m.gps_raw_int_encode(0, 3, -353632621, 1491652374, 584000, 80, 120, 500, 9000, 12)
        m.send(msg, force_mavlink1=rng.random() < 0.4)
        frames.append(m.file.buf)
    return frames


def test_clean_mixed_stream_matches_pymavlink():
    frames = encoded()
    data = b"".join(frames)
    fr = Framer()
    out = fr.feed(data) + fr.flush()
    assert [f.raw for f in out] == frames
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    ref = parser.parse_buffer(data)
    assert [MSG_NAME[f.msgid] for f in out] == [m.get_type() for m in ref]
    assert [(f.sysid, f.compid) for f in out] == [
        (m.get_srcSystem(), m.get_srcComponent()) for m in ref
    ]
    st_ = fr.stats
    assert st_.v1_frames + st_.v2_frames == len(frames) and st_.v1_frames > 0 and st_.v2_frames > 0
    assert st_.junk_bytes == 0 and st_.bad_crc == {} and st_.truncated_bytes == 0


def test_junk_between_frames_counted_and_survived():
    frames = encoded(40, seed=1)
    rng = random.Random(5)
    stream = b""
    junk = 0
    for f in frames:
        j = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 30)))
        stream += j + f
        junk += len(j)
    fr = Framer()
    out = fr.feed(stream) + fr.flush()
    assert [f.raw for f in out] == frames
    # junk that happens to look like a frame start is still junk, not a lost frame
    assert fr.stats.junk_bytes <= junk
    assert fr.stats.junk_bytes > 0


def test_junk_with_magic_byte_does_not_swallow_next_frame():
    frames = encoded(4, seed=2)
    # a fake v1 header claiming 200 bytes right before a real frame
    stream = frames[0] + b"\xfe\xc8\x00\x01\x01\x00" + frames[1] + frames[2] + frames[3]
    fr = Framer()
    out = fr.feed(stream) + fr.flush()
    assert [f.raw for f in out] == frames
    # pymavlink's parser loses frames here: it skips the claimed length
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    good = [m for m in (p.parse_buffer(stream) or []) if m.get_type() != "BAD_DATA"]
    assert len(good) < len(frames)


def test_bad_crc_counted_once_by_msgid_and_neighbours_kept():
    frames = encoded(9, seed=3)
    bad = bytearray(frames[4])
    bad[-3] ^= 0x55  # a payload byte
    stream = b"".join(frames[:4]) + bytes(bad) + b"".join(frames[5:])
    fr = Framer()
    out = fr.feed(stream) + fr.flush()
    assert [f.raw for f in out] == frames[:4] + frames[5:]
    assert sum(fr.stats.bad_crc.values()) == 1
    msgid = bad[5] if bad[0] == 0xFE else bad[7]
    assert fr.stats.bad_crc[msgid] == 1


def test_truncated_last_frame():
    frames = encoded(5, seed=4)
    stream = b"".join(frames) + frames[0][:7]
    fr = Framer()
    out = fr.feed(stream) + fr.flush()
    assert [f.raw for f in out] == frames
    assert fr.stats.truncated_bytes == 7


@settings(max_examples=60)
@given(st.lists(st.integers(1, 97), min_size=1, max_size=40))
def test_any_chunking_gives_the_same_frames(cuts):
    frames = encoded(30, seed=6)
    stream = b"".join(frames)
    fr = Framer()
    out = []
    i = 0
    for c in cuts:
        out += fr.feed(stream[i : i + c])
        i += c
    out += fr.feed(stream[i:])
    out += fr.flush()
    assert [f.raw for f in out] == frames


@settings(max_examples=60)
@given(st.binary(min_size=0, max_size=3000))
def test_random_bytes_never_crash(data):
    fr = Framer()
    out = fr.feed(data) + fr.flush()
    for f in out:  # anything accepted passed a real CRC
        assert f.raw[0] in (0xFE, 0xFD)
    assert fr.stats.bytes_in == len(data)


def test_bad_frame_then_junk_is_counted_exactly():
    m = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    for seq in range(256):  # a frame with no magic byte after its first
        m.seq = seq
        bad = bytearray(m.heartbeat_encode(2, 3, 0, 0, 4).pack(m))
        bad[-1] ^= 0x01  # break the CRC
        if 0xFD not in bad[1:] and 0xFE not in bad[1:]:
            break
    good = m.attitude_encode(10, 0.1, 0.2, 0.3, 0, 0, 0).pack(m)
    junk = bytes(range(10, 20))
    fr = Framer()
    out = fr.feed(bytes(bad) + junk + good) + fr.flush()
    assert [f.raw for f in out] == [good]
    assert sum(fr.stats.bad_crc.values()) == 1 and fr.stats.junk_bytes == len(junk)


def test_junk_after_a_bad_frame_is_not_held_in_memory():
    good = Simulator(scenario="hover").frames(0.1)
    first = next(iter(good))[1]
    bad = bytearray(first)
    bad[-1] ^= 0xFF  # a CRC failure: a candidate kept pending while its span is scanned
    fr = Framer()
    fr.feed(bytes(bad))
    for _ in range(1000):  # 1 MB without a magic byte
        fr.feed(b"\x00" * 1000)
        assert fr.buffered <= 280  # never more than one frame's span
    assert sum(fr.stats.bad_crc.values()) == 1
    assert fr.stats.junk_bytes == 1_000_000

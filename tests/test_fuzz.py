"""Differential fuzzing: mavkin's framer and decoder against pymavlink's parser.

20,000 seeded cases (``mavkin.sim.hostile``: bit flips, truncation, length lies,
MAVLink 1 and 2, signed frames with bad signatures, random bytes, over-long and
short payloads with valid CRCs, unknown ids and flags). The reference is
pymavlink's ``parse_buffer`` with ``robust_parsing``; the expected frames and
values come from it, never from mavkin.

One difference is by design: after a bad frame pymavlink skips the whole claimed
length, mavkin resynchronises byte by byte. So each case is compared alone (the
same frames, the same values, the same cause of rejection), and on the whole
stream mavkin must find every frame pymavlink finds, in order, and every frame
that is valid on its own.
"""

from __future__ import annotations

import math
import random

import pytest
from mavkin.ingest import Ingestor
from mavkin.mavlink.decode import field_positions
from mavkin.mavlink.framing import Framer
from mavkin.mavlink.signing import SignatureChecker, now_timestamp
from mavkin.sim.hostile import FUZZ_KEY, KINDS, fuzz_cases
from pymavlink.dialects.v20 import ardupilotmega as mavlink

N_CASES = 20_000
SEED = 20261216

# a fixed signing timestamp: the same bytes in every run (with the time now, the signed
# cases' bytes, and so the whole stream, changed from run to run: one run in a few made a
# CRC-valid frame across two cases that swallowed the next, and the stream test failed)
FIXED_STAMP = 36_000_000_000_000  # 2026-05 in signing units (10 us since 2015)
CASES = list(fuzz_cases(SEED, N_CASES, FIXED_STAMP))


def reference(data: bytes, key: bytes | None = None):
    """pymavlink's messages for ``data``, and whether bytes were left waiting at the end."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.timestamp = now_timestamp()
    msgs = mav.parse_buffer(data) or []
    return msgs, mav.buf_len() > 0


def their_causes(msgs, leftover: bool) -> list[str]:
    causes = []
    for m in msgs:
        if isinstance(m, mavlink.MAVLink_unknown):
            causes.append("unknown")
        elif m.get_type() == "BAD_DATA":
            r = m.reason
            if r == "Bad prefix":
                causes.append("junk")
            elif "CRC" in r:
                causes.append("crc")
            elif "incompat" in r:
                causes.append("header")
            else:
                causes.append(r)  # a cause mavkin has no name for: fails below
        else:
            causes.append("ok")
    if leftover:
        causes.append("truncated")
    return causes


def our_causes(stats, frames) -> set[str]:
    causes = set()
    if frames:
        causes.add("ok")
    if sum(stats.unknown_msgid.values()):
        causes.add("unknown")
    if sum(stats.bad_crc.values()):
        causes.add("crc")
    if stats.bad_header:
        causes.add("header")
    if stats.truncated_bytes:
        causes.add("truncated")
    if stats.junk_bytes:
        causes.add("junk")
    return causes


def frames_of(data: bytes):
    fr = Framer()
    return fr.feed(data) + fr.flush(), fr.stats


def good_messages(msgs):
    return [m for m in msgs if m.get_type() != "BAD_DATA" and not isinstance(m, mavlink.MAVLink_unknown)]  # fmt: skip


_POSITIONS: dict[int, tuple] = {}


def same_value(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def assert_same_fields(frame, msg) -> None:
    """Every field of our frame's payload, unpacked by position, equals pymavlink's."""
    cls = type(msg)
    if cls.id not in _POSITIONS:
        _, pos, unpack = field_positions(cls.msgname)
        # element counts in declared order (``lengths`` is in wire order), as pymavlink reads them
        lengths = {f: cls.lengths[cls.orders[j]] for j, f in enumerate(cls.fieldnames)}
        _POSITIONS[cls.id] = (pos, unpack, lengths)
    pos, unpack, lengths = _POSITIONS[cls.id]
    values = unpack(frame.payload)
    for name in cls.fieldnames:
        theirs = getattr(msg, name)
        i, n = pos[name], lengths[name]
        if isinstance(values[i], bytes):  # char[n]: one bytes item, NUL-terminated
            raw = getattr(msg, f"_{name}_raw", theirs)  # pymavlink keeps the bytes beside its str
            assert values[i].rstrip(b"\x00") == raw, (cls.msgname, name)
        elif n > 1:
            ours = list(values[i : i + n])
            assert len(ours) == len(theirs) and all(map(same_value, ours, theirs)), (cls.msgname, name)  # fmt: skip
        else:
            assert same_value(values[i], theirs), (cls.msgname, name, values[i], theirs)


def test_the_cases_cover_every_kind_of_damage():
    counts = {k: 0 for k in KINDS}
    for c in CASES:
        counts[c.kind] += 1
    assert min(counts.values()) > N_CASES // (2 * len(KINDS)), counts
    assert {c.version for c in CASES if c.kind == "good"} == {1, 2}


def test_each_case_alone_gives_pymavlinks_frames_values_and_cause():
    accepted = 0
    for c in CASES:
        ours, stats = frames_of(c.data)
        msgs, leftover = reference(c.data)
        theirs = good_messages(msgs)
        assert [f.raw for f in ours] == [bytes(m.get_msgbuf()) for m in theirs], c
        for f, m in zip(ours, theirs, strict=True):
            h = m.get_header()
            assert (f.msgid, f.sysid, f.compid, f.seq) == (h.msgId, h.srcSystem, h.srcComponent, h.seq)  # fmt: skip
            assert_same_fields(f, m)
        accepted += len(ours)
        # the first reason pymavlink gives for a bad case is one mavkin counted
        causes = their_causes(msgs, leftover)
        first = next((x for x in causes if x != "junk"), "junk")
        assert first in our_causes(stats, ours), (c, causes)
    # valid frames: good, signed (no key here), bad_signature, long and short payloads
    assert accepted > 4 * N_CASES // len(KINDS)


def test_long_and_short_payloads_are_cut_and_padded_and_counted():
    for c in CASES:
        if c.kind in ("long_payload", "short_payload"):
            (f,), stats = frames_of(c.data)
            assert stats.long_payload == (c.kind == "long_payload")


def test_signatures_are_judged_like_pymavlink_with_the_key():
    judged = {"signed": 0, "bad_signature": 0}
    # made now: a signature older than a minute is refused as a replay, by both
    for c in fuzz_cases(SEED, N_CASES):
        if c.kind not in judged:
            continue
        (f,), _ = frames_of(c.data)
        theirs = good_messages(reference(c.data, key=FUZZ_KEY)[0])
        ours = SignatureChecker(FUZZ_KEY).check(f)
        assert (ours is None) == bool(theirs), (c, ours)
        judged[c.kind] += ours is None
    assert judged["signed"] > 1000 and judged["bad_signature"] == 0, judged


def test_a_forged_signature_cannot_block_the_real_stream():
    """pymavlink stores a stream's timestamp before it checks the signature, so one forged
    frame with a far-future timestamp makes it refuse every genuine frame after it;
    mavkin stores it only once the signature is good."""
    from mavkin.sim.hostile import v2_frame

    stamp = now_timestamp()
    forged = bytearray(v2_frame(0, bytes(9), key=FUZZ_KEY, timestamp=stamp + 10**9))
    forged[-1] ^= 0xFF
    genuine = v2_frame(0, bytes(9), key=FUZZ_KEY, timestamp=stamp + 1)
    theirs = good_messages(reference(bytes(forged) + genuine, key=FUZZ_KEY)[0])
    assert theirs == []  # pymavlink's behaviour, documented here so a fix there is noticed
    checker = SignatureChecker(FUZZ_KEY)
    frames, _ = frames_of(bytes(forged) + genuine)
    assert [checker.check(f) for f in frames] == ["bad signature", None]


STREAM = b"".join(c.data for c in CASES)


def test_on_the_whole_stream_mavkin_finds_every_frame_pymavlink_finds():
    data = STREAM
    ours, stats = frames_of(data)
    mine = [f.raw for f in ours]
    theirs = [bytes(m.get_msgbuf()) for m in good_messages(reference(data)[0])]
    it = iter(mine)
    assert all(any(t == m for m in it) for t in theirs), "a pymavlink frame is missing"
    valid_alone = [c.data for c in CASES if frames_of(c.data)[0]]
    it = iter(mine)
    assert all(any(v == m for m in it) for v in valid_alone), "a valid frame was lost"
    # resynchronising byte by byte finds more than skipping whole claimed lengths does
    assert len(mine) > len(theirs)
    assert stats.bytes_in == len(data)


def test_the_whole_stream_through_ingestion_ends_cleanly():
    # ingestion with every handler and the end-of-stream flush (pending STATUSTEXT chunks):
    # the fuzz corpus replayed through analyze once raised at the end
    from mavkin.ingest import Ingestor

    ing = Ingestor()
    for i in range(0, len(STREAM), 4096):
        ing.feed(STREAM[i : i + 4096], 1000.0)
    ing.flush(1001.0)
    assert ing.stats.messages and sum(ing.stats.decode_errors.values()) == 0


@pytest.mark.parametrize("chunk_seed", [1, 2])
def test_chunk_boundaries_change_nothing(chunk_seed):
    data = STREAM
    whole, whole_stats = frames_of(data)
    rng = random.Random(chunk_seed)
    fr = Framer()
    pieces = []
    i = 0
    while i < len(data):
        n = rng.choice((1, 2, 7, 64, 300, 2048))
        pieces += fr.feed(data[i : i + n])
        i += n
    pieces += fr.flush()
    assert [f.raw for f in pieces] == [f.raw for f in whole]
    assert fr.stats.as_dict() == whole_stats.as_dict()


def test_ingesting_the_whole_stream_raises_nothing_and_counts_the_damage():
    data = STREAM
    ing = Ingestor()
    for i in range(0, len(data), 4096):
        ing.feed(data[i : i + 4096], 1.0 + i * 1e-6)
    ing.flush(100.0)
    st = ing.framer.stats
    assert ing.stats.decode_errors == {}, ing.stats.decode_errors
    assert st.frames > 0 and st.junk_bytes > 0
    bad = sum(st.bad_crc.values()) + sum(st.unknown_msgid.values()) + st.bad_header
    assert bad > N_CASES // len(KINDS)
    assert ing.stats.rejected, "random payloads include NaN and out-of-range values"

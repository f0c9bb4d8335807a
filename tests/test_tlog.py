"""Simulator -> tlog -> replay, recording, and damaged tlogs."""

import asyncio
import struct

import pytest
from mavkin.events import Event
from mavkin.session import Session
from mavkin.sim import Simulator
from mavkin.sim.simulator import EPOCH0
from mavkin.sources import open_source
from mavkin.sources.sim import SimSource
from mavkin.sources.tlog import _JUNK_TO_FRAMER as JUNK_TO_FRAMER
from mavkin.sources.tlog import TlogSource, TlogWriter

from .conftest import ingest_all, write_sim_tlog


def _key(ev: Event):
    d = {s: getattr(ev, s) for s in ev.__slots__ if s != "t_host"}
    return type(ev).__name__, tuple(sorted(d.items()))


def test_sim_to_tlog_to_replay_gives_the_same_events(tmp_path):
    path = write_sim_tlog(tmp_path / "a.tlog", 20, scenario="fixed-wing", seed=7)
    direct = [(EPOCH0 + t, b) for t, b in Simulator(scenario="fixed-wing", seed=7).frames(20)]
    _, ev_direct = ingest_all(direct)
    src = TlogSource(path)
    _, ev_replay = ingest_all(src.chunks())
    assert len(ev_direct) > 1000
    assert [_key(e) for e in ev_replay] == [_key(e) for e in ev_direct]
    # host time comes from the tlog stamps
    assert abs(ev_replay[-1].t_host - ev_direct[-1].t_host) < 1e-6
    assert src.progress() == (src.size, src.size)


def test_writer_reader_round_trip_and_framing(tmp_path):
    frames = [b for _, b in Simulator(scenario="hover").frames(2)]
    w = TlogWriter(str(tmp_path / "r.tlog"))
    for i, f in enumerate(frames):
        w.write(1000.0 + i * 0.01, f)
    w.close()
    data = (tmp_path / "r.tlog").read_bytes()
    assert struct.unpack(">Q", data[:8])[0] == 1_000_000_000
    got = list(TlogSource(str(tmp_path / "r.tlog")).chunks())
    assert [b for _, b in got] == frames
    assert abs(got[5][0] - 1000.05) < 1e-6


def test_damaged_tlog_resynchronises(tmp_path):
    path = write_sim_tlog(tmp_path / "d.tlog", 5, scenario="hover")
    data = bytearray(open(path, "rb").read())
    # garbage in the middle and a cut at the end
    mid = len(data) // 2
    damaged = bytes(data[:mid]) + b"\x00garbage\xfe\x01" + bytes(data[mid:-20])
    (tmp_path / "x.tlog").write_bytes(damaged)
    ing, events = ingest_all(TlogSource(str(tmp_path / "x.tlog")).chunks())
    _, clean = ingest_all(TlogSource(path).chunks())
    assert len(events) >= len(clean) - 3  # at most the frames the damage touched
    st = ing.framer.stats
    assert st.junk_bytes > 0 or sum(st.bad_crc.values()) > 0
    assert st.truncated_bytes > 0


def test_record_then_replay_is_byte_identical(tmp_path):
    rec = tmp_path / "rec.tlog"
    writer = TlogWriter(str(rec))
    session = Session()
    session.subscribe_frames(lambda frame, t_host: writer.write(t_host, frame.raw))
    hub = session.hub
    source = SimSource(Simulator(scenario="square", seed=2).cfg, speed=0.0, duration=15)
    asyncio.run(session.pump(source, speed=0.0))
    writer.close()
    expected = b"".join(b for _, b in Simulator(scenario="square", seed=2).frames(15))
    replayed = b"".join(b for _, b in TlogSource(str(rec)).chunks())
    assert replayed == expected
    # and replaying the recording through a fresh hub gives the same pipeline state
    session2 = Session()
    hub2 = session2.hub
    asyncio.run(session2.pump(open_source(str(rec)), speed=0.0))
    assert hub2.vehicles[1].counts == hub.vehicles[1].counts
    assert hub2.vehicles[1].vs_autopilot.own.summary() == hub.vehicles[1].vs_autopilot.own.summary()


def _plain_resync(data: bytes, start: int, n: int, last: float | None) -> int:
    """The next record start, a byte at a time: a magic byte 8 bytes on, a timestamp
    within a day of the last."""
    for j in range(start, n - 9):
        if data[j + 8] in (0xFE, 0xFD):
            ts = struct.unpack_from(">Q", data, j)[0] * 1e-6
            if last is None or abs(ts - last) < 24 * 3600.0:
                return j
    return n


def _records_one_by_one(data: bytes) -> tuple[list, int]:
    """A tlog read a record at a time, as plainly as it can be written: the reference for
    TlogSource.chunks (its runs, its inlined lengths); returns the chunks and resyncs."""
    out, i, n, last, resyncs = [], 0, len(data), None, 0
    while i + 8 < n:
        ts = struct.unpack_from(">Q", data, i)[0] * 1e-6
        m = data[i + 8] if i + 11 <= n else None
        plen = 8 + data[i + 9] if m == 0xFE else None
        if m == 0xFD:
            plen = 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        if plen is not None and last is not None and abs(ts - last) >= 24 * 3600.0:
            # a day from the last: a record only if another starts where it ends, with a
            # timestamp within a day of its own (the clock jumped), else junk
            nxt = i + 8 + plen
            chained = nxt == n or (
                nxt + 9 <= n and data[nxt + 8] in (0xFE, 0xFD)
                and abs(struct.unpack_from(">Q", data, nxt)[0] * 1e-6 - ts) < 24 * 3600.0
            )  # fmt: skip
            if not chained:
                plen = None
        if plen is None:
            j = _plain_resync(data, i + 1, n, last)
            if j - i <= JUNK_TO_FRAMER:  # a longer stretch is a hole: counted, not passed on
                out.append(((last or 0.0), data[i:j]))
            resyncs += 1
            i = j
            continue
        end = min(i + 8 + plen, n)
        last = ts
        out.append((ts, data[i + 8 : end]))
        i = end
    if i < n:
        out.append(((last or 0.0), data[i:n]))
    return out, resyncs


def test_chunks_are_the_records_one_by_one_in_damaged_logs(tmp_path):
    import random

    good = [raw for _, raw in Simulator(scenario="square", seed=3).frames(3.0)]
    rng = random.Random(11)
    for case in range(60):
        parts = []
        t = 1_700_000_000_000_000
        for _ in range(rng.randrange(1, 12_000 if case % 10 == 0 else 300)):
            t += rng.randrange(0, 40_000)
            r = rng.random()
            if r < 0.03:  # junk, a cut record, a timestamp with no packet after it
                parts.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 30))))
            elif r < 0.05:
                raw = rng.choice(good)
                parts.append(struct.pack(">Q", t) + raw[: rng.randrange(0, len(raw))])
            else:
                parts.append(struct.pack(">Q", t) + rng.choice(good))
        data = b"".join(parts)[: None if case % 3 else -rng.randrange(1, 12)]
        path = tmp_path / f"c{case}.tlog"
        path.write_bytes(data)
        src = TlogSource(str(path))
        got = list(src.chunks())
        want, resyncs = _records_one_by_one(data)
        assert got == want and src.resyncs == resyncs, case
        assert src.progress() == (float(len(data)), float(len(data)))
        src.close()
    # a log cut anywhere in its last record's timestamp or header
    v1 = next(raw for raw in good if raw[0] == 0xFE) if any(r[0] == 0xFE for r in good) else None
    for last in [good[0]] + ([v1] if v1 else []):
        whole = struct.pack(">Q", 10**15) + good[1] + struct.pack(">Q", 10**15 + 1) + last
        for cut in range(len(whole) - len(last) - 8, len(whole) + 1):
            path = tmp_path / "cut.tlog"
            path.write_bytes(whole[:cut])
            src = TlogSource(str(path))
            want, resyncs = _records_one_by_one(whole[:cut])
            assert list(src.chunks()) == want and src.resyncs == resyncs, cut
            src.close()


def test_progress_moves_while_a_long_log_is_read(tmp_path):
    path = write_sim_tlog(tmp_path / "long.tlog", 60.0)
    src = TlogSource(str(path))
    seen = []
    for k, _ in enumerate(src.chunks()):
        if k % 5000 == 0:
            seen.append(src.progress()[0])
    assert len(seen) >= 3 and seen[1] > 0 and seen == sorted(seen) and seen[-1] < src.size
    src.close()


@pytest.mark.serial  # paced in real time: the rest of this file has no clock in it
def test_a_paced_replay_of_a_slow_log_stops_at_once_on_sigterm():
    """The real copter tlog streams at 3.7 Hz: a batch of its records spans minutes of
    log time: a stop must end the pacer's wait, not wait out the batch; what was read is
    still ingested."""
    import time as _time

    from .conftest import shared_log
    from .live import Mavkin, wait_for

    with Mavkin("run", shared_log("copter_real_cmac_dronekit_flight.tlog"), "--no-zenoh") as m:
        m.wait_up()
        wait_for(lambda: m.api("/api/health")["ingest"]["framing"]["frames"] > 100, 20,
                 what="the replay under way")  # fmt: skip
        t0 = _time.monotonic()
        assert m.stop() == 0
        assert _time.monotonic() - t0 < 5.0


def test_a_hole_of_zeros_and_junk_is_skipped_whole_counted_and_never_copied(tmp_path, monkeypatch):
    """A log, a hole (1 MB of zeros, then junk with magic bytes whose timestamps are not
    plausible), the log again, read with a small search window so that the hole spans
    many: every record of both copies comes, in order, the hole is one skip of its size
    in the damage and none of it goes to the framer."""
    import random

    from mavkin.sources import tlog as T

    monkeypatch.setattr(T, "_SEARCH_BYTES", 4096)
    monkeypatch.setattr(T, "_RELEASE_BYTES", 4096)
    path = write_sim_tlog(tmp_path / "one.tlog", 5, scenario="hover")
    body = open(path, "rb").read()
    rng = random.Random(5)
    junk = bytes(rng.randrange(256) for _ in range(20_000))  # magic bytes after noise
    hole = bytes(1 << 20) + junk
    holed = tmp_path / "holed.tlog"
    holed.write_bytes(body + hole + body)
    want_one = list(TlogSource(path).chunks())
    src = TlogSource(str(holed))
    got = list(src.chunks())
    assert got == want_one + want_one
    d = src.damage()
    assert d["skips"] == 1 and d["first_skip_at"] == len(body)
    assert d["skipped_bytes"] == len(hole) and d["resyncs"] == 1
    assert got == _records_one_by_one(body + hole + body)[0]


def test_junk_read_as_a_record_loses_no_packet_after_it(tmp_path):
    """Fuzz cases (junk, damaged and valid frames) each written as a record: a record's
    junk may end where bytes that look like a record (a magic byte 8 bytes on) begin, with
    a timestamp years away; that is not taken as the log's time, so every valid frame after
    it is still framed, as many as the cases hold alone."""
    from mavkin.mavlink.framing import Framer
    from mavkin.sim.hostile import fuzz_cases

    cases = list(fuzz_cases(1, 3000))
    alone = 0
    for c in cases:
        fr = Framer()
        alone += len(fr.feed(c.data) + fr.flush())
    path = tmp_path / "fuzz.tlog"
    t_us = 1_700_000_000_000_000
    with open(path, "wb") as f:
        for c in cases:
            t_us += 1000
            f.write(t_us.to_bytes(8, "big") + c.data)
    fr = Framer()
    frames = 0
    for _, chunk in TlogSource(str(path)).chunks():
        frames += len(fr.feed(chunk))
    frames += len(fr.flush())
    assert alone > 1000 and frames >= alone, (frames, alone)


def test_a_clock_that_jumps_by_years_keeps_every_record(tmp_path):
    """A host clock set mid-log (1970 to 2026): the records after the jump follow one
    another, so they are records, not junk, and every one comes with its own time."""
    raws = [raw for _, raw in Simulator(scenario="square", seed=3).frames(2.0)]
    path = tmp_path / "jump.tlog"
    with open(path, "wb") as f:
        for k, raw in enumerate(raws):
            t_us = (k * 10_000) if k < len(raws) // 2 else 1_767_000_000_000_000 + k * 10_000
            f.write(t_us.to_bytes(8, "big") + raw)
    got = list(TlogSource(str(path)).chunks())
    assert [c for _, c in got] == raws
    assert got[-1][0] > 1.7e9 and got[0][0] < 1.0

"""The column decoder of DataFlash records against pymavlink's DFReader, record by
record, on every shared DataFlash log; and the source's windows, gaps and counts."""

from __future__ import annotations

import contextlib
import io
import math
import random

import numpy as np
import pytest
from mavkin.events import ImuSample
from mavkin.sources import dataflash as D
from mavkin.sources.dataflash_events import READ
from mavkin.sources.dataflash_records import FormatError, Layout, Records, index_log
from pymavlink import DFReader

from .conftest import shared_log
from .logwriters import write_dataflash

BINS = [
    "copter_guided_square.BIN",
    "copter_real_ardudiscuss_pixhawk_althold_fall.bin",
    "copter_real_ardudiscuss_pixhawk_althold_hover.bin",
    "copter_real_dronekit_la_log171.bin",
]


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("log", BINS)
def test_every_column_mavkin_reads_is_dfreaders_value_bit_for_bit(log):
    path = shared_log(log)
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        r = DFReader.DFReader_binary(path, zero_time_base=True)
        theirs: dict[str, list] = {t: [] for t in READ}
        while (m := r.recv_match(type=set(READ))) is not None:
            if m.get_type() in theirs:
                theirs[m.get_type()].append(m)
    ix = index_log(path)
    checked = 0
    for name, msgs in theirs.items():
        if not msgs:
            continue
        mtype = ix.name_to_id[name]
        rec = Records.read(Layout.of(ix.formats[mtype]), ix.data, np.asarray(ix.offsets[mtype]))
        assert len(rec) >= len(msgs) >= len(rec) - 1  # a last record cut short is not read
        for col in ix.formats[mtype].columns:
            ours = rec.column(col)[: len(msgs)]
            pairs = enumerate(zip(ours, msgs, strict=True))
            bad = [i for i, (a, m) in pairs if not _same(a, getattr(m, col))]
            assert not bad, (name, col, bad[:3], ours[bad[0]], getattr(msgs[bad[0]], col))
            checked += len(msgs)
    assert checked > 10_000


def test_a_format_the_decoder_cannot_lay_out_is_named():
    class Fmt:
        name, columns = "XYZ", ["TimeUS", "A"]

        def __init__(self, fmt, length):
            self.format, self.len = fmt, length

    assert Layout.of(Fmt("Qf", 3 + 12)).dtype.itemsize == 12
    with pytest.raises(FormatError, match="XYZ: its fields take 12 bytes, its FMT says 13"):
        Layout.of(Fmt("Qf", 3 + 13))
    with pytest.raises(FormatError, match="'j' is unknown"):
        Layout.of(Fmt("Qj", 3 + 12))


def test_the_windows_give_the_events_one_pass_gives(tmp_path, monkeypatch):
    """Decoded a small window at a time (records, and the magnetometer an IMU sample
    carries, straddling the windows' edges) or whole: the same events, in file order."""
    path = write_dataflash(tmp_path / "w.bin", seconds=20)
    whole = list(D.DataFlashSource(str(path)).events())
    monkeypatch.setattr(D, "WINDOW", 997)  # not a multiple of any record's length
    windowed = list(D.DataFlashSource(str(path)).events())
    assert len(windowed) == len(whole) > 2000
    assert windowed == whole
    # each IMU sample carries the MAG record written just before it, as DFReader reads it
    r = DFReader.DFReader_binary(str(path), zero_time_base=True)
    mags = []
    while (m := r.recv_match(type={"MAG"})) is not None:
        if m.get_type() == "MAG":
            mags.append((m.MagX * 1e-3, m.MagY * 1e-3, m.MagZ * 1e-3))
    assert [e.mag for e in whole if isinstance(e, ImuSample)] == mags


def test_a_stretch_of_damage_is_counted_where_it_is(tmp_path):
    path = write_dataflash(tmp_path / "w.bin", seconds=20)
    data = bytearray(open(path, "rb").read())
    whole = D.DataFlashSource(str(path))
    assert whole.damage() is None
    rng = random.Random(2)
    at = len(data) // 2
    data[at : at + 300] = bytes(rng.randrange(256) for _ in range(300))
    bad = tmp_path / "bad.bin"
    bad.write_bytes(bytes(data))
    src = D.DataFlashSource(str(bad))
    n = sum(1 for _ in src.events())
    d = src.damage()
    # the noise's bytes, give or take the records it broke (no record is over 60 bytes)
    assert d["skips"] >= 1 and abs(d["first_skip_at"] - at) <= 60
    assert abs(d["skipped_bytes"] - 300) <= 60 * d["skips"]
    assert n > 0.95 * sum(1 for _ in whole.events())


@pytest.mark.parametrize("log", BINS)
def test_the_array_walk_finds_the_records_pymavlinks_indexer_finds(log):
    from mavkin.sources.dataflash_records import record_starts
    from pymavlink import dfindexer

    ix = index_log(shared_log(log))  # a whole log: pymavlink's indexer's offsets
    theirs = sorted((o, t) for t in range(256) for o in ix.offsets[t])
    starts, kinds = record_starts(ix.data)
    assert list(zip(starts.tolist(), kinds.tolist(), strict=True)) == theirs
    assert dfindexer.available


def test_a_log_with_a_long_hole_is_read_past_it_without_the_indexer_line_by_line(
    tmp_path, capfd, monkeypatch
):
    """A log, 64 MB of zeros (a sparse file, as a card's unwritten blocks read), the same
    log again: both copies read, the hole one skip of its size, and pymavlink's
    indexer (a line on stderr for every byte it skips) not asked."""
    from pymavlink import dfindexer

    one = write_dataflash(tmp_path / "one.bin", seconds=10)
    body = open(one, "rb").read()
    hole = 64 << 20
    path = tmp_path / "holed.bin"
    with open(path, "wb") as f:
        f.write(body)
        f.seek(len(body) + hole)
        f.write(body)

    def refuse(*a, **k):
        raise AssertionError("the line-by-line indexer was asked")

    whole = sum(isinstance(e, ImuSample) for e in D.DataFlashSource(one).events())
    monkeypatch.setattr(dfindexer, "build_offsets", refuse)
    src = D.DataFlashSource(str(path))
    imu = sum(isinstance(e, ImuSample) for e in src.events())
    assert imu == 2 * whole
    d = src.damage()
    assert d["skips"] == 1 and d["skipped_bytes"] == hole and d["first_skip_at"] == len(body)
    out, err = capfd.readouterr()
    assert "bad header" not in out + err


def _imu_offsets(path) -> list[int]:
    ix = index_log(str(path))
    return ix.offsets[ix.name_to_id["IMU"]]


def test_a_flipped_type_byte_does_not_end_the_log_there(tmp_path):
    """pymavlink's indexer stops for good at a header of a type no FMT gave: one flipped
    bit there lost the rest of the log. The rest is read (the array walk takes over)."""
    path = write_dataflash(tmp_path / "w.bin", seconds=20)
    data = bytearray(open(path, "rb").read())
    ix = index_log(str(path))
    unused = next(k for k in range(1, 128) if not ix.offsets[k] and k not in ix.formats)
    at = _imu_offsets(path)[len(_imu_offsets(path)) // 5]  # a fifth of the way in
    data[at + 2] = unused
    bad = tmp_path / "flipped.bin"
    bad.write_bytes(bytes(data))
    whole = sum(isinstance(e, ImuSample) for e in D.DataFlashSource(str(path)).events())
    src = D.DataFlashSource(str(bad))
    imu = sum(isinstance(e, ImuSample) for e in src.events())
    assert imu >= whole - 2, (imu, whole)  # the flipped record and at most one more
    d = src.damage()  # the flipped record's bytes, skipped where they are
    assert d["skips"] == 1 and d["first_skip_at"] == at and d["skipped_bytes"] < 64


def test_the_outlier_rule_against_hand_made_times():
    from mavkin.sources.dataflash_events import time_outliers

    t = np.array([1.0, 1.01, 1.02, 9e6, 1.04, 1.05, 0.5, 1.07, 1.08])
    assert time_outliers(t, 0.99).tolist() == [False] * 3 + [True] + [False] * 5
    # a real reboot: the step back is followed by times that agree with it
    r = np.array([100.0, 100.01, 0.2, 0.21, 0.22])
    assert not time_outliers(r, 99.99).any()
    # the first record against the one before the window; the last is kept
    assert time_outliers(np.array([5e5, 1.0, 1.01]), 0.99).tolist() == [True, False, False]
    assert not time_outliers(np.array([1.0, 1.01, 7e5]), None).any()
    assert time_outliers(np.zeros(0), None).tolist() == []


def test_a_flipped_time_byte_is_dropped_not_a_reboot_nor_years_of_log(tmp_path):
    """A flipped high bit of one IMU record's TimeUS (12.7 days ahead), another's flipped
    the other way (a step back, which would read as a reboot): both records dropped and
    counted, the duration and the reboots those of the clean log."""
    from mavkin.commands.analyze import analyze

    path = write_dataflash(tmp_path / "w.bin", seconds=30)
    data = bytearray(open(path, "rb").read())
    imu = _imu_offsets(path)
    ahead, back = imu[len(imu) // 3], imu[2 * len(imu) // 3]
    data[ahead + 3 + 5] ^= 0x01  # TimeUS (uint64 us, the first field), bit 40: +2^40 us
    t_back = int.from_bytes(data[back + 3 : back + 11], "little")
    data[back + 3 : back + 11] = (t_back - 20_000_000).to_bytes(8, "little")  # 20 s back
    bad = tmp_path / "flipped.bin"
    bad.write_bytes(bytes(data))
    clean, r = analyze(str(path), progress=False), analyze(str(bad), progress=False)
    assert abs(r["duration_s"] - clean["duration_s"]) < 0.1, r["duration_s"]
    assert r["damage"]["time_outliers"] == 2
    assert r["vehicles"][0]["reboots"] == clean["vehicles"][0]["reboots"]

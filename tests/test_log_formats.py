"""DataFlash (.bin) and ULog (.ulg) replay onto the same events and analysis."""

import math
import random

import pytest
from mavkin.commands.analyze import analyze
from mavkin.events import AttitudeReport, GpsFix, ImuSample
from mavkin.sources import SourceError, open_source

from .logwriters import INNOVATIONS, write_dataflash, write_ulog


@pytest.mark.parametrize("writer, suffix", [(write_dataflash, "bin"), (write_ulog, "ulg")])
def test_replay_maps_onto_the_same_events(tmp_path, writer, suffix):
    path = writer(tmp_path / f"flight.{suffix}", seconds=20.0)
    src = open_source(path)
    assert src.kind == "events"
    events = list(src.events())
    imu = [e for e in events if isinstance(e, ImuSample)]
    att = [e for e in events if isinstance(e, AttitudeReport)]
    gps = [e for e in events if isinstance(e, GpsFix)]
    assert len(imu) == 1000 and len(att) == 500 and len(gps) == 100
    # on the ground at the start: level, 1 g up, field pointing up (southern hemisphere)
    assert imu[0].accel[2] == pytest.approx(-9.81, abs=0.3) and imu[0].mag[2] < -0.3
    assert abs(att[0].roll) < 0.01 and gps[0].fix_type == 3
    assert math.degrees(gps[0].lat) == pytest.approx(-35.3632621, abs=1e-6)
    # each record is a fix of its own: its log time tells it from the next
    assert [g.fix_time for g in gps] == [g.t for g in gps] and gps[1].fix_time > gps[0].fix_time
    times = [e.t for e in events[1:]]
    assert times == sorted(times)


@pytest.mark.parametrize("writer, suffix", [(write_dataflash, "bin"), (write_ulog, "ulg")])
def test_analyze_scores_a_non_mavlink_log(tmp_path, writer, suffix):
    path = writer(tmp_path / f"flight.{suffix}", seconds=90.0)
    r = analyze(path, progress=False)
    (v,) = r["vehicles"]
    a = v["attitude"]
    assert a["reason"] is None and a["vs_autopilot"]["samples"] > 2000
    # the log's attitude is the truth here: ours must be close to it
    assert a["vs_autopilot"]["roll_rms_deg"] < 1.5 and a["vs_autopilot"]["pitch_rms_deg"] < 1.5
    assert v["dead_reckoning"]["vs_gps"]["distance_m"] > 50


def test_a_bin_of_zeros_is_not_a_log_and_says_what_was_looked_for(tmp_path):
    """DFReader would open it and read nothing: no DataFlash format record starts it,
    so it is refused before it is read."""
    p = tmp_path / "x.bin"
    p.write_bytes(b"\x00" * 100)
    with pytest.raises(SourceError) as info:
        open_source(str(p))
    assert "not a log" in str(info.value) and "DataFlash format record" in str(info.value)


def _damaged(tmp_path, writer, suffix, how):
    p = tmp_path / f"whole{suffix}"
    writer(str(p), seconds=20)
    data = bytearray(p.read_bytes())
    if how == "truncated":
        cut = len(data) * 2 // 3 + 5
        data = data[:cut]
    else:  # 300 bytes of noise in the middle
        rng = random.Random(2)
        for i in range(len(data) // 2, len(data) // 2 + 300):
            data[i] = rng.randrange(256)
    bad = tmp_path / f"{how}{suffix}"
    bad.write_bytes(bytes(data))
    return str(p), str(bad), len(data)


@pytest.mark.parametrize("how", ["truncated", "corrupt"])
@pytest.mark.parametrize(("writer", "suffix"), [(write_dataflash, ".bin"), (write_ulog, ".ulg")])
def test_a_damaged_log_reports_where_reading_stopped(tmp_path, capfd, writer, suffix, how):
    whole, bad, size = _damaged(tmp_path, writer, suffix, how)
    assert analyze(whole, progress=False)["damage"] is None
    r = analyze(bad, progress=False)
    d = r["damage"]
    assert d["size"] == size
    if how == "truncated":
        # the end of the last whole record: before the cut, within one record of it
        assert size - 300 < d["stopped_at"] < size
    elif suffix == ".bin":  # DFReader skips the noise and reads on
        assert d["skips"] >= 1 and size // 2 - 300 < d["first_skip_at"] <= size // 2 + 300
        assert r["vehicles"][0]["attitude"]["vs_truth"]["samples"] > 500  # the rest was read
    else:  # pyulog stops at the first message it cannot place
        assert size // 2 - 300 < d["stopped_at"] <= size // 2 + 300
    out, err = capfd.readouterr()
    assert "bad header" not in out + err  # counted, not printed byte by byte
    # and the same in words, in the table
    from mavkin.commands.analyze import format_table

    assert "damaged log: " in format_table(r)


def test_a_ulog_magnetometer_is_read_wherever_the_px4_version_logs_it(tmp_path):
    """The same flight with its magnetometer in vehicle_magnetometer, in sensor_combined's
    own fields (older PX4) or in sensor_mag: the same heading, so the same scores; without
    any magnetometer the yaw is not that good."""
    from mavkin.commands.analyze import analyze

    from .logwriters import write_ulog

    scores = {}
    for where in ("vehicle_magnetometer", "sensor_combined", "sensor_mag", "none"):
        path = write_ulog(tmp_path / f"{where}.ulg", seconds=40, mag_in=where)
        (v,) = analyze(path, progress=False)["vehicles"]
        scores[where] = v["attitude"]["vs_autopilot"]["settled"]["yaw_rms_deg"]
    with_mag = {scores[w] for w in ("vehicle_magnetometer", "sensor_combined", "sensor_mag")}
    # (without it the GPS velocity gives the heading: measured 0.47 against 0.26 deg)
    assert len(with_mag) == 1 and scores["none"] > 1.5 * with_mag.pop(), scores


def test_a_ulog_whose_tail_is_a_hole_is_read_to_the_hole_and_says_so(tmp_path, monkeypatch):
    """A ULog, then 8 MB of zeros (a card's unwritten blocks) with no sync sequence in
    them: the log's records all read, the hole named in the damage with its size; pyulog
    is given the log up to the hole, where it stepped through it a byte at a time (four
    seconds for these 8 MB, four minutes for 200 MB)."""
    from mavkin.sources import ulog as U
    from mavkin.sources import ulog_extent as X

    path = write_ulog(tmp_path / "w.ulg", seconds=20)
    body = open(path, "rb").read()
    holed = tmp_path / "holed.ulg"
    with open(holed, "wb") as f:
        f.write(body)
        f.truncate(len(body) + (8 << 20))
    clean, src = U.ULogSource(str(path)), U.ULogSource(str(holed))
    assert src.records() == clean.records() and sum(clean.records().values()) > 1000
    d = src.damage()
    assert d["stopped_at"] == len(body) and d["skipped_bytes"] == 8 << 20
    # where a sync sequence follows the damage, pyulog is given the whole file: it finds it
    synced = tmp_path / "synced.ulg"
    synced.write_bytes(body + bytes(1000) + X._SYNC + bytes(10))
    assert not X.junk_after(str(synced), len(body)) and X.junk_after(str(holed), len(body))


@pytest.mark.parametrize("topic", ["estimator_innovations", "ekf2_innovations"])
def test_a_ulogs_ekf_innovations_are_read_under_either_px4_versions_names(tmp_path, topic):
    """EKF2's innovations as PX4 1.11 on logs them (estimator_innovations: gps_hvel,
    mag_field, heading) and as 1.10 and before did (ekf2_innovations: vel_pos_innov[6],
    mag_innov, heading_innov): the same values, so the same sizes. The writer logs one set
    of values, doubled on every other record, so each channel's RMS is its size times
    sqrt(5 / 2) and its largest twice the size."""
    path = write_ulog(tmp_path / f"{topic}.ulg", seconds=20, innovations=topic)
    (v,) = analyze(path, progress=False)["vehicles"]
    got = v["autopilot_health"]["innovations"]
    vn, ve, vd, pn, pe, pd, mx, my, mz, hdg = INNOVATIONS
    sizes = {
        "velocity_horizontal_mps": math.hypot(vn, ve),
        "velocity_vertical_mps": abs(vd),
        "position_horizontal_m": math.hypot(pn, pe),
        "position_vertical_m": abs(pd),
        "magnetometer_gauss": math.sqrt(mx * mx + my * my + mz * mz),
        "heading_deg": math.degrees(abs(hdg)),
    }
    assert set(got) == set(sizes)
    for k, size in sizes.items():
        assert got[k]["reports"] == 100, k  # 5 Hz over 20 s
        assert got[k]["rms"] == pytest.approx(size * math.sqrt(2.5), abs=2e-3), k
        assert got[k]["max"] == pytest.approx(2 * size, abs=2e-3), k

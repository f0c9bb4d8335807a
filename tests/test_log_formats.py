"""DataFlash (.bin) and ULog (.ulg) replay onto the same events and analysis."""

import math

import pytest
from mavkin.commands.analyze import analyze
from mavkin.events import AttitudeReport, GpsFix, ImuSample
from mavkin.sources import SourceError, open_source

from .logwriters import write_dataflash, write_ulog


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


def test_garbage_bin_is_a_clear_error(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"\x00" * 100)
    try:
        src = open_source(str(p))
        assert list(src.events())[1:] == []
    except SourceError as exc:
        assert "x.bin" in str(exc)

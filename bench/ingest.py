"""Ingestion throughput against bare pymavlink parsing of the same bytes, in the same run.

A 10-minute simulator tlog (square, RAW_IMU at 50 Hz plus ATTITUDE,
ATTITUDE_QUATERNION, SIM_STATE, GPS, VFR_HUD) is replayed as fast as
possible through mavkin's ingestion (tlog records -> framer -> SI events) and,
as the baseline, through pymavlink's ``parse_buffer`` (frames -> message
objects, no unit conversion). Prints messages per second and the ratio.
"""

from __future__ import annotations

import os
import sys
import tempfile

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from mavkin.ingest import Ingestor  # noqa: E402
from mavkin.mavlink import framing  # noqa: E402
from mavkin.sim import Simulator  # noqa: E402
from mavkin.sim.simulator import EPOCH0  # noqa: E402
from mavkin.sources.tlog import TlogSource, TlogWriter  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from bench._timing import median_times, record  # noqa: E402

MINUTES = float(os.environ.get("MAVKIN_BENCH_MINUTES", 10))


def main() -> None:
    path = os.path.join(tempfile.mkdtemp(), "bench.tlog")
    w = TlogWriter(path)
    for t, raw in Simulator(scenario="square", seed=1).frames(MINUTES * 60):
        w.write(EPOCH0 + t, raw)
    w.close()
    records = list(TlogSource(path).chunks())
    n = len(records)
    blob = b"".join(b for _, b in records)

    def ours():
        ing = Ingestor()
        feed = ing.feed
        for t, b in records:
            feed(b, t)
        ing.flush(0.0)
        return ing

    def ours_python_framer():
        # the same ingestion with the framer's Python (a Framer takes COMPILED when made)
        was, framing.COMPILED = framing.COMPILED, False
        try:
            return ours()
        finally:
            framing.COMPILED = was

    def bare():
        p = mavlink.MAVLink(None)
        p.robust_parsing = True
        return p.parse_buffer(blob)

    def bare_per_record():
        p = mavlink.MAVLink(None)
        p.robust_parsing = True
        for _, b in records:
            p.parse_buffer(b)

    try:
        import fastcrc  # noqa: F401

        crc = "fastcrc"
    except ImportError:
        crc = "pure-Python CRC"
    m = median_times({"ours": ours, "bare": bare, "per record": bare_per_record}, repeat=5)
    a, b, c = m["ours"], m["bare"], m["per record"]
    events = ours().stats.events
    print(
        f"ingestion of a {MINUTES:g}-minute simulator tlog: {n:,} frames, {len(blob) / 1e6:.1f} MB ({crc}); median of 5, timed in turns"
    )
    print(
        f"  mavkin ingestion (frames -> SI events): {a * 1e3:8.1f} ms  {n / a:10,.0f} msg/s  ({events:,} events)"
    )
    print(f"  pymavlink parse_buffer, one buffer   : {b * 1e3:8.1f} ms  {n / b:10,.0f} msg/s")
    print(f"  pymavlink parse_buffer, per record   : {c * 1e3:8.1f} ms  {n / c:10,.0f} msg/s")
    print(
        f"  ratio ingestion / bare parse: {b / a:.2f}x (per record: {c / a:.2f}x)  (goal >= 0.8x)"
    )
    record("ingest, msg/s", n / a, "msg/s", ratio=b / a, baseline="pymavlink parse_buffer",
           goal=">= 0.8x")  # fmt: skip
    if framing.COMPILED:
        # the C framer's gain end to end: an extension is kept only where this is beyond noise
        m = median_times({"ours": ours, "python framer": ours_python_framer}, repeat=5)
        gain = m["python framer"] / m["ours"]
        print(f"  with the framer's Python instead of its C: {gain:.2f}x the time")
        record("ingest with the framer's C kernel, msg/s", n / m["ours"], "msg/s", ratio=gain,
               baseline="the same ingestion with the framer's Python")  # fmt: skip


if __name__ == "__main__":
    main()

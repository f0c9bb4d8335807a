"""Whole-log analysis against bare pymavlink parsing of the same bytes, in the same run,
and a one-hour log's wall time and peak memory.

1. What gathering one truth row costs (analyze's statistics append some thirty floats a
   sample and sum them a block at a time): the compiled buffer
   (``mavkin.vehicle.rows.Rows``) against ``array('d').extend``, the plain Python way,
   in the same row's shape (time, flag, three tuples of 3-4 floats, a list of 4,
   16 floats), medians of 5.
2. A 10-minute simulator tlog (square, RAW_IMU and attitude at 50 Hz, truth, GPS):
   ``mavkin analyze`` (ingestion, our filter, every comparison, the report object) and,
   as the baseline, pymavlink's ``parse_buffer`` of the same frames. Medians of 5, the three timed in turns (a slow spell falls on all alike).
   analyze runs as ``mavkin analyze`` does, with ``jobs`` the core count: on two cores
   the log is read and ingested in a second process (``mavkin.split``); the row with
   ``jobs=1`` is everything in one process, for comparison. The garbage collector is
   tuned as ``mavkin analyze`` tunes it (``tune_gc``): this measures the command.
3. ArduPilot's own DataFlash log of the SITL square (``copter_guided_square.BIN`` in
   ``../shared/data``, or the file ``MAVKIN_BENCH_BIN`` names): ``analyze`` in one
   process and as the command runs it, against a bare pymavlink pass over the same
   record types (``DFReader_binary`` opened, then ``recv_match`` of the types mavkin
   reads until the end), medians of 5 timed in turns. Goal: >= 1.0x.
   A log with a 500 MB hole of zeros (a sparse file, as a card's unwritten blocks
   read) against the same log without it, for each kind: the square's .BIN and tlog
   twice with the hole between, a PX4 ULog with the hole after it: what the hole costs.
4. A one-hour 50 Hz simulator tlog through ``mavkin analyze --json`` in a child process:
   wall time and peak RSS (the child's VmHWM plus its ingestion process's). Goal:
   <= 10 s and <= 300 MB.

    .venv/bin/python bench/analyze.py
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from array import array

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from mavkin.commands.analyze import analyze  # noqa: E402
from mavkin.commands.tuning import tune_gc  # noqa: E402
from mavkin.sim import Simulator  # noqa: E402
from mavkin.sim.simulator import EPOCH0  # noqa: E402
from mavkin.sources.tlog import TlogSource, TlogWriter  # noqa: E402
from mavkin.vehicle import rows as _rows  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from bench._timing import median_times, record  # noqa: E402

MINUTES = float(os.environ.get("MAVKIN_BENCH_MINUTES", 10))
HOUR_S = float(os.environ.get("MAVKIN_BENCH_LONG_S", 3600))


def write(path: str, seconds: float) -> str:
    w = TlogWriter(path)
    for t, raw in Simulator(scenario="square", seed=1).frames(seconds):
        w.write(EPOCH0 + t, raw)
    w.close()
    return path


def gathering() -> None:
    """One truth row (32 floats) into the compiled buffer and into array('d'), medians of 5."""
    parts = (1.0, 1, (0.1, 0.2, 0.3), (1.0, 0.0, 0.0, 0.0), [1.0, 0.0, 0.0, 0.0],
             (0.1, 0.2, 0.3), tuple(0.5 + i for i in range(16)))  # fmt: skip
    n = 20_000

    buf = _rows.Rows()

    def into_rows():
        for _ in range(n):
            buf.add(*parts)
        buf.take()

    def into_array():
        v = array("d")
        for _ in range(n):
            v.append(parts[0])
            v.append(parts[1])
            for p in parts[2:]:
                v.extend(p)

    def per_row(fn) -> float:
        return statistics.median(timeit.repeat(fn, number=1, repeat=5)) / n

    c, a = per_row(into_rows), per_row(into_array)
    kind = "compiled" if _rows.COMPILED else "the Python reference"
    print(
        f"  gathering a truth row of 32 floats: Rows ({kind}) {1e6 * c:.2f} us, "
        f"array('d') {1e6 * a:.2f} us ({1e9 * a / 32:.0f} ns a float; {a / c:.1f}x)"
    )


BIN = os.environ.get(
    "MAVKIN_BENCH_BIN",
    os.path.join(os.path.dirname(_HERE), "..", "shared", "data", "copter_guided_square.BIN"),
)


def against(path: str, bare) -> tuple[float, float, float, int]:
    """Median seconds of ``analyze`` as the command runs it, of ``analyze`` in one
    process and of ``bare()``, timed in turns; and how many processes the first used."""
    jobs = os.cpu_count() or 1
    m = median_times(
        {
            "analyze": lambda: analyze(path, progress=False, jobs=jobs),
            "one process": lambda: analyze(path, progress=False, jobs=1),
            "bare": bare,
        },
        repeat=5,
    )
    procs = analyze(path, progress=False, jobs=jobs)["timing"]["processes"]
    return m["analyze"], m["one process"], m["bare"], procs


def dataflash() -> None:
    """analyze of a DataFlash log against a bare DFReader pass over the types it reads."""
    import contextlib
    import io

    from mavkin.sources.dataflash_events import READ
    from pymavlink import DFReader

    if not os.path.isfile(BIN):
        print(f"  no DataFlash log at {BIN}: the DataFlash row is not measured")
        return
    types = set(READ)

    def bare():
        with contextlib.redirect_stderr(io.StringIO()):  # its notes on the cut last record
            r = DFReader.DFReader_binary(BIN, zero_time_base=True)
            n = 0
            while r.recv_match(type=types) is not None:
                n += 1
        return n

    n = bare()
    a, a1, b, procs = against(BIN, bare)
    size = os.path.getsize(BIN) / 1e6
    print(f"  {os.path.basename(BIN)} ({size:.1f} MB, {n:,} records of the types read):")
    what = f"{procs} process{'es' if procs > 1 else ''}"
    print(f"    mavkin analyze ({what}): {a:6.3f} s;  one process {a1:6.3f} s")
    print(f"    pymavlink DFReader recv_match (bare): {b:6.3f} s")
    print(f"    ratio analyze / bare pass: {b / a:.2f}x (goal >= 1.0x); one process {b / a1:.2f}x")
    record(f"analyze of a DataFlash log ({what}), MB/s", size / a, "MB/s",
           ratio=b / a, baseline="pymavlink DFReader recv_match", goal=">= 1.0x")  # fmt: skip
    record("analyze of a DataFlash log in one process, MB/s", size / a1, "MB/s",
           ratio=b / a1, baseline="pymavlink DFReader recv_match")  # fmt: skip


HOLE = int(os.environ.get("MAVKIN_BENCH_HOLE_MB", 500)) << 20


_DATA = os.path.join(os.path.dirname(_HERE), "..", "shared", "data")
# a log of each kind with a hole: (path, the hole between two copies, or at the end)
HOLED = (
    ("DataFlash", BIN, "between"),
    ("tlog", os.path.join(_DATA, "copter_guided_square.tlog"), "between"),
    ("ULog", os.path.join(_DATA, "copter_real_px4_fmuv6c_stabilized_nogps.ulg"), "end"),
)


def holed() -> None:
    """analyze of a log with a long hole against the same log without it, each kind."""
    tmp = tempfile.mkdtemp()
    for kind, path, where in HOLED:
        if not os.path.isfile(path):
            continue
        body = open(path, "rb").read()
        ext = os.path.splitext(path)[1]
        plain, holey = os.path.join(tmp, "plain" + ext), os.path.join(tmp, "holed" + ext)
        twice = where == "between"
        with open(plain, "wb") as f:
            f.write(body + body if twice else body)
        with open(holey, "wb") as f:
            f.write(body)
            if twice:
                f.seek(len(body) + HOLE)
                f.write(body)
            else:
                f.truncate(len(body) + HOLE)
        m = median_times(
            {
                "holed": lambda holey=holey: analyze(holey, progress=False, jobs=1),
                "plain": lambda plain=plain: analyze(plain, progress=False, jobs=1),
            },
            repeat=3,
        )
        h, p = m["holed"], m["plain"]
        shape = "twice, the hole between" if twice else "the hole after it"
        print(f"  {kind} ({os.path.basename(path)}) {shape}, {HOLE >> 20} MB of zeros: "
              f"{h:.2f} s; without: {p:.2f} s")  # fmt: skip
        record(f"analyze of a {kind} log with a {HOLE >> 20} MB hole, s", h, "s", ratio=p / h,
               baseline="the same log without the hole")  # fmt: skip
        os.remove(plain)
        os.remove(holey)


def rows_end_to_end(path: str, n: int) -> None:
    """analyze in one process with the statistics buffer's C kernel and with its Python
    (``PyRows`` in every module that gathers rows): an extension is kept only where its
    gain end to end is beyond the machine's noise."""
    from mavkin.vehicle import deferred, deferred_angles, deferred_groups, truth

    users = (deferred, deferred_angles, deferred_groups, truth)

    def python_rows():
        for m in users:
            m.Rows = _rows.PyRows
        try:
            return analyze(path, progress=False, jobs=1)
        finally:
            for m in users:
                m.Rows = _rows.Rows

    m = median_times(
        {"c": lambda: analyze(path, progress=False, jobs=1), "python": python_rows}, repeat=3
    )
    gain = m["python"] / m["c"]
    print(
        f"  analyze in one process with the rows' Python instead of their C: {gain:.2f}x the time"
    )
    record("analyze with the statistics buffer's C kernel, msg/s", n / m["c"], "msg/s",
           ratio=gain, baseline="the same analyze with its Python (PyRows)")  # fmt: skip


def main() -> None:
    gathering()
    dataflash()
    holed()
    tmp = tempfile.mkdtemp()
    path = write(os.path.join(tmp, "ten.tlog"), MINUTES * 60)
    blob = b"".join(b for _, b in TlogSource(path).chunks())

    def bare():
        p = mavlink.MAVLink(None)
        p.robust_parsing = True
        return p.parse_buffer(blob)

    n = len(bare())
    tune_gc()  # as cmd_analyze does (the bare parse after it runs with it too)
    jobs = os.cpu_count() or 1
    a, a1, b, procs = against(path, bare)
    print(
        f"{jobs} cores; a {MINUTES:g}-minute simulator tlog, {n:,} frames, median of 5, timed in turns"
    )
    print(f"  mavkin analyze ({procs} processes)  : {a:6.2f} s  {n / a:9,.0f} msg/s")
    print(f"  mavkin analyze (one process) : {a1:6.2f} s  {n / a1:9,.0f} msg/s")
    print(f"  pymavlink parse_buffer (bare): {b:6.2f} s  {n / b:9,.0f} msg/s")
    print(f"  ratio analyze / bare parse: {b / a:.2f}x  (goal >= 1.0x); one process {b / a1:.2f}x")
    record(f"analyze, msg/s ({procs} processes, {jobs} cores)", n / a, "msg/s", ratio=b / a,
           baseline="pymavlink parse_buffer", goal=">= 1.0x")  # fmt: skip
    record("analyze in one process, msg/s", n / a1, "msg/s", ratio=b / a1,
           baseline="pymavlink parse_buffer")  # fmt: skip
    if _rows.COMPILED:
        rows_end_to_end(path, n)

    long = write(os.path.join(tmp, "hour.tlog"), HOUR_S)
    size = os.path.getsize(long)
    t0 = time.perf_counter()
    # the child's own peak (VmHWM): ru_maxrss would carry this process's peak over the fork
    r = subprocess.run(
        [sys.executable, "-c",
         "import sys; from mavkin.commands.cli import main; rc = main();"
         "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0];"
         "print(hwm.split()[1], file=sys.stderr); sys.exit(rc)",
         "analyze", "--json", "--no-progress", long],
        capture_output=True, text=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    rss_kb = int(r.stderr.strip().splitlines()[-1]) if r.returncode == 0 else -1
    if r.returncode == 0:  # the two processes' peaks together (they need not coincide)
        rss_kb += 1e3 * (json.loads(r.stdout)["timing"]["ingest_peak_rss_mb"] or 0.0)
    print(
        f"  one hour at 50 Hz ({size / 1e6:.0f} MB): wall {wall:.1f} s, peak RSS {rss_kb / 1e3:.0f} MB"
        f"  (goal <= 10 s, <= 300 MB); exit {r.returncode}"
    )
    record("analyze one hour at 50 Hz, wall", wall, "s", goal="<= 10 s")
    record("analyze one hour at 50 Hz, peak RSS", rss_kb / 1e3, "MB", goal="<= 300 MB")


if __name__ == "__main__":
    main()

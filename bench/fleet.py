"""Fleet throughput: many logs through ``analyze_many`` on 1 local process and on one per
core, in the same run (logs per second and the ratio).

Eight 2-minute simulator tlogs (square, RAW_IMU at 50 Hz; seeds 0-7), made beforehand.
Medians of 3. On 2 cores the ideal is 2x; process start-up and pickling cost the rest.

    .venv/bin/python bench/fleet.py
"""

from __future__ import annotations

import os
import sys
import tempfile

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from mavkin.commands.fleet import analyze_many  # noqa: E402
from mavkin.sim import Simulator  # noqa: E402
from mavkin.sim.simulator import EPOCH0  # noqa: E402
from mavkin.sources.tlog import TlogWriter  # noqa: E402
from mavkin.vehicle.settings import PipelineSettings  # noqa: E402

from bench._timing import median_time, record  # noqa: E402

LOGS = int(os.environ.get("MAVKIN_BENCH_LOGS", 8))
SECONDS = 120.0


def main() -> None:
    tmp = tempfile.mkdtemp()
    paths = []
    for i in range(LOGS):
        p = os.path.join(tmp, f"f{i}.tlog")
        w = TlogWriter(p)
        for t, raw in Simulator(scenario="square", seed=i).frames(SECONDS, block=10.0):
            w.write(EPOCH0 + t, raw)
        w.close()
        paths.append(p)
    cores = os.cpu_count() or 1

    def run(jobs: int):
        r = analyze_many(paths, PipelineSettings(), jobs=jobs, progress=False)
        assert all("error" not in log for log in r["logs"])

    one = median_time(lambda: run(1), repeat=3, warmup=0)
    many = median_time(lambda: run(cores), repeat=3, warmup=0)
    print(f"{cores} cores; {LOGS} logs of {SECONDS:g} s each; median of 3")
    print(f"  --jobs 1     : {one:6.2f} s  {LOGS / one:5.2f} logs/s")
    print(f"  --jobs {cores:<6}: {many:6.2f} s  {LOGS / many:5.2f} logs/s  ({one / many:.2f}x)")
    record(f"fleet, {LOGS} logs, --jobs {cores}", LOGS / many, "logs/s", ratio=one / many,
           baseline="--jobs 1")  # fmt: skip


if __name__ == "__main__":
    main()

"""What one followed vehicle costs in memory, as docs/reliability.md states it.

Traced with tracemalloc (Python's own allocations, numpy's included), one at a time:

1. a dashboard view (``VehicleStore``) with every ring and list full: 36,000 history
   rows, 6,000 track points, 200 alerts, 500 autopilot messages, 100 events;
2. a vehicle's pipeline (a second vehicle of a ``Session``, so that the first paid for
   the modules), the square simulator fed at once, after each of the given seconds of
   flight: what it holds grows until the diagnosis's health measures (one row a second,
   1,800 s) are full.

    .venv/bin/python bench/memory.py              # the pipeline after 60, 300, 600 s
    MAVKIN_BENCH_MEMORY_S=60,1800,2400 .venv/bin/python bench/memory.py
"""

from __future__ import annotations

import gc
import os
import sys
import tracemalloc

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]

from mavkin.session import Session  # noqa: E402
from mavkin.sim import Simulator  # noqa: E402
from mavkin.vehicle.updates import (  # noqa: E402
    AlertUpdate,
    AutopilotMessageUpdate,
    EstimateUpdate,
    RebootUpdate,
)
from mavkin.view.store import (  # noqa: E402
    ALERTS_KEPT,
    EVENTS_KEPT,
    MESSAGES_KEPT,
    TRACK_POINTS,
    VehicleStore,
)

MARKS = [float(s) for s in os.environ.get("MAVKIN_BENCH_MEMORY_S", "60,300,600").split(",")]


def traced(fn) -> float:
    """MB that ``fn()`` leaves allocated."""
    gc.collect()
    tracemalloc.start()
    try:
        keep = fn()
        gc.collect()
        used = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    del keep
    return used / 1e6


def full_view():
    store = VehicleStore()
    v = store.view(1)
    store.apply(1, {"kind": "gps", "t": 1.0, "t_host": 0.0, "ned": [5.0, 6.0, 0.0]})
    for i in range(v.history.maxlen + 10):  # distinct values: no float is shared
        store.apply(1, EstimateUpdate(i / 60.0, 0.0, roll=i * 1e-5).payload())
    for i in range(TRACK_POINTS + 5):
        store.apply(1, {"kind": "position", "t": i * 0.2, "t_host": 0.0, "planar": [1.0 * i, 2.0],
                        "strapdown": [1.0, 2.0 * i, 3.0], "outage": False})  # fmt: skip
    for i in range(ALERTS_KEPT + 5):
        store.apply(1, AlertUpdate(float(i), 0.0, "start",
                                   {"axis": "roll", "start_s": float(i), "cause": "x" * 120})
                    .payload())  # fmt: skip
    for i in range(MESSAGES_KEPT + 5):
        store.apply(1, AutopilotMessageUpdate(float(i), 0.0, float(i), "statustext", 6, "y" * 50)
                    .payload())  # fmt: skip
    for i in range(EVENTS_KEPT + 5):
        store.apply(1, RebootUpdate(float(i), 0.0, i, 300.0).payload())
    return store


def pipeline_growth() -> list[tuple[float, float]]:
    session = Session()
    session.feed(Simulator(scenario="hover", seed=1, sysid=1).frames(5))  # modules paid for
    frames = Simulator(scenario="square", seed=2, sysid=2).frames(max(MARKS) + 30)
    out, marks = [], sorted(MARKS)
    gc.collect()
    tracemalloc.start()
    batch = []
    for item in frames:
        batch.append(item)
        if len(batch) >= 5000:
            session.feed(batch)
            batch = []
            t = session.hub.vehicles[2].imu.t or 0.0
            while marks and t >= marks[0]:
                gc.collect()
                out.append((marks.pop(0), tracemalloc.get_traced_memory()[0] / 1e6))
                print(f"  pipeline after {out[-1][0]:.0f} s of flight: {out[-1][1]:.2f} MB",
                      flush=True)  # fmt: skip
    tracemalloc.stop()
    return out


def main() -> None:
    print(f"a full dashboard view: {traced(full_view):.2f} MB")
    pipeline_growth()


if __name__ == "__main__":
    main()

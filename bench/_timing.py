"""Timing helpers for the benchmarks: medians of repeated runs (the machines are noisy)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_time(fn: Callable[[], object], repeat: int = 7, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeat`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def median_times(
    fns: dict[str, Callable[[], object]], repeat: int = 5, warmup: int = 1
) -> dict[str, float]:
    """Median wall times (s) of several functions timed in turns, one of each a round:
    a slow spell of the machine then falls on all of them alike, not on whichever ran
    during it (the ratios between them are what the benchmarks report)."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(ts) for name, ts in times.items()}


def record(
    figure: str,
    value: float,
    unit: str,
    *,
    ratio: float | None = None,
    baseline: str | None = None,
    goal: str | None = None,
) -> None:
    """A headline figure for ``bench/suite.py``'s table (``make bench``): appended as one
    JSON line to the file ``MAVKIN_BENCH_RECORD`` names; nothing when it is not set.
    ``ratio`` is against ``baseline``, measured in the same run (above 1: mavkin faster)."""
    import json
    import os

    path = os.environ.get("MAVKIN_BENCH_RECORD")
    if not path:
        return
    row = {"figure": figure, "value": value, "unit": unit, "ratio": ratio,
           "baseline": baseline, "goal": goal}  # fmt: skip
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(row) + "\n")

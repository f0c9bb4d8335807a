"""Process-wide tuning for the long-running commands (``run``, ``analyze``)."""

from __future__ import annotations

import gc


def tune_gc() -> None:
    """Fewer garbage collections for a stream of short-lived objects: a young collection
    every 10,000 net allocations instead of 700 (per-sample objects die by reference
    count; the few cycles wait a little longer), and what start-up made (modules, the
    app) moved out of the collector's sight for good. Measured with gc.callbacks: 5 % of
    the live loop (100 vehicles replayed) and 2 % of analyze went to collections, 1.6 %
    and 0 % after."""
    gc.freeze()
    gc.set_threshold(10_000, 10, 10)

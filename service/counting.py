"""Counters whose keys come from the outside (message ids, sender ids, causes), bounded:
a sender picks the keys, so it must not pick how much memory we use."""

from __future__ import annotations

from collections import Counter
from collections.abc import Hashable

OTHER = "other"


class BoundedCounter(Counter):
    """A Counter with at most ``limit`` keys; later new keys are counted under ``"other"``
    (and how many distinct keys went there, in ``overflow_keys``, approximately: a key is
    counted each time it is first seen after the limit)."""

    def __init__(self, limit: int = 64) -> None:
        super().__init__()
        self.limit = limit
        self.overflow_keys = 0

    def __missing__(self, key: Hashable) -> int:
        return 0

    def __reduce__(self):
        # Counter's own reduce rebuilds with the counts as the constructor's argument,
        # which here is the limit: the counts would be lost crossing to another process
        return (type(self), (self.limit,), dict(vars(self)), None, iter(self.items()))

    def add(self, key: Hashable, n: int = 1) -> None:
        if key in self or len(self) < self.limit:
            self[key] = self[key] + n
        else:
            self[OTHER] = self[OTHER] + n
            self.overflow_keys += 1

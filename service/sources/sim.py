"""The built-in simulator as a source: frames in real time (or faster with ``speed``)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

from mavkin.sim import SimConfig, Simulator
from mavkin.sim.serve import SERVE_BLOCK_S
from mavkin.sim.simulator import BLOCK_S
from mavkin.sources.base import Source


class SimSource(Source):
    name = "sim"
    kind = "mavlink"
    live = True

    def __init__(
        self, config: SimConfig, speed: float = 1.0, duration: float | None = None
    ) -> None:
        self.sim = Simulator(config)
        self.speed = speed
        self.duration = duration
        self._closed = threading.Event()

    def chunks(self) -> Iterator[tuple[float, bytes]]:
        start = time.time()
        # in real time, a block of frames made at once holds this thread (and the GIL)
        # for its making: served blocks are short
        block = SERVE_BLOCK_S if self.speed > 0 else BLOCK_S
        for t, raw in self.sim.frames(self.duration, block=block):
            if self._closed.is_set():
                return
            if self.speed > 0:
                delay = start + t / self.speed - time.time()
                if delay > 0 and self._closed.wait(delay):
                    return
            yield (time.time() if self.speed > 0 else start + t), raw

    def close(self) -> None:
        self._closed.set()

"""The bounded hand-over of a source's items from its reader thread to the event loop.

:func:`~mavkin.runner.pump` reads a source in a thread (blocking reads never reach the
loop) and takes what it read here, a batch at a time.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import deque

LIVE_CAPACITY = 50_000  # datagrams or reads (at most ~15 MB of MAVLink)
REPLAY_CAPACITY = 16_384


class Handoff:
    """Items from a source's reader thread to the event loop, bounded by ``capacity``.

    A live source never waits: when the loop falls behind and the buffer is full, the
    oldest items are dropped and counted (``dropped``; ``overloaded`` while that happened
    in the last ``OVERLOAD_S``), so memory and latency stay bounded whatever a sender
    does. A replay waits for room instead: a file can wait, a radio cannot.
    """

    OVERLOAD_S = 5.0
    WAIT_WINDOW_S = 5.0  # the worst wait is that of the last one or two of these windows

    def __init__(self, loop: asyncio.AbstractEventLoop, capacity: int, drop_oldest: bool) -> None:
        self._loop = loop
        self.capacity = capacity
        self.drop_oldest = drop_oldest
        self._items: deque = deque()
        self._room = threading.Condition()
        # the loop's waiter in take(): one future, resolved by one callback from the thread
        # (an asyncio.Event plus asyncio.wait cost a task and several loop turns a wake-up)
        self._waiter: asyncio.Future | None = None
        self._interrupted = False
        self._woken = False
        self.ended = False
        self.dropped = 0
        self._last_drop: float | None = None
        # how long reads wait for the loop: when the oldest queued came, and the worst
        # wait of this window and of the one before
        self._since = 0.0
        self._wait = [0.0, 0.0, time.monotonic()]  # this window's, the last one's, start

    @property
    def queued(self) -> int:
        return len(self._items)

    @property
    def overloaded(self) -> bool:
        t = self._last_drop
        return t is not None and time.monotonic() - t < self.OVERLOAD_S

    @property
    def recent_wait_s(self) -> float:
        """The longest a read waited here for the loop, over the last 5-10 s: ingestion's
        latency, whatever else the loop was doing (the API, websockets)."""
        now, (cur, last, start) = time.monotonic(), self._wait
        age = now - start
        w = self.WAIT_WINDOW_S
        return max(cur, last) if age <= w else cur if age <= 2 * w else 0.0

    def _waited(self, now: float) -> None:
        cur, last, start = self._wait
        w = self.WAIT_WINDOW_S
        if now - start > w:
            cur, last, start = 0.0, (cur if now - start <= 2 * w else 0.0), now
        self._wait = [max(cur, now - self._since), last, start]

    def put(self, items: list, stop: threading.Event | asyncio.Event | None = None) -> bool:
        """From the reader thread. False when ``stop`` was set while waiting for room."""
        with self._room:
            q = self._items
            if not q:
                self._since = time.monotonic()
            if self.drop_oldest:
                extra = len(q) + len(items) - self.capacity
                if extra > 0:
                    for _ in range(min(extra, len(q))):
                        q.popleft()
                    self.dropped += extra
                    self._last_drop = time.monotonic()
                    items = items[-self.capacity :]
            else:
                while len(q) + len(items) > self.capacity and q:
                    if not self._room.wait(0.5) and stop is not None and stop.is_set():
                        return False
            q.extend(items)
            wake = not self._woken
            self._woken = True
        if wake:
            self._wake()
        return True

    def count_dropped(self, n: int) -> None:
        """``n`` items lost before they reached this hand-over (a full UDP receive buffer):
        counted with ours."""
        if n > 0:
            with self._room:
                self.dropped += n
                self._last_drop = time.monotonic()

    def end(self) -> None:
        """From the reader thread: nothing more will come."""
        with self._room:
            self.ended = True
            self._woken = True
        self._wake()

    def _wake(self) -> None:
        try:
            self._loop.call_soon_threadsafe(self._resolve)
        except RuntimeError:
            pass  # the loop is already closed

    def _resolve(self) -> None:
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)

    def interrupt(self) -> None:
        """On the loop: a waiting (or the next) :meth:`take` returns None."""
        self._interrupted = True
        self._resolve()

    async def take(self) -> list | None:
        """On the loop: everything queued (waits while nothing is); [] once ended and empty;
        None once interrupted (:meth:`interrupt`)."""
        while True:
            if self._interrupted:
                return None
            with self._room:
                if self._items:
                    out = list(self._items)
                    self._items.clear()
                    self._room.notify_all()
                    self._waited(time.monotonic())
                    return out
                if self.ended:
                    return []
                self._woken = False
            # a put() from now on wakes us: its callback runs after this future exists
            self._waiter = self._loop.create_future()
            try:
                await self._waiter
            finally:
                self._waiter = None

    def take_nowait(self) -> list:
        with self._room:
            out = list(self._items)
            self._items.clear()
            self._room.notify_all()
            return out

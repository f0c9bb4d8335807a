"""A replayed log's controls: pause, resume, speed and seek, from the dashboard and
``POST /api/replay``.

The position is the fraction of the log the pipelines have had (0 to 1), counted by
what the loop took from the reader thread, not by what the thread read ahead. Seeking
forward runs the log as fast as it reads up to the position sought, every sample
through the pipelines as in a plain replay; seeking back starts the log again
(the vehicles' state is dropped, :meth:`mavkin.session.Session.rewind`) and runs to
the position the same way. A seek goes to a position (unambiguous) or to a vehicle
time (the first time the log's clock reaches it: the clock starts again at each
reboot).
"""

from __future__ import annotations

import asyncio
import math
from collections import deque
from typing import Any

MAX_SPEED = 100.0  # x real time; 0 is "as fast as it reads"
COMMANDS = ("pause", "resume", "speed", "seek", "seek_t")


class ReplayError(ValueError):
    """A replay command that cannot be done (the message says why and what to give)."""


class ReplayControl:
    """The controls of one replay, changed on the event loop and read by the pump."""

    def __init__(self, speed: float) -> None:
        self.speed = speed
        # what every status says of the replay (PipelineSettings.replay): kept current
        self.said: dict[str, Any] = {"speed": speed}
        self.paused = False
        self.position = 0.0  # fraction of the log through the pipelines
        self.t: float | None = None  # vehicle time of the latest event, s
        self.target: float | None = None  # a position being sought
        self.target_t: float | None = None  # a vehicle time being sought, s
        self.rewinds = 0
        self.ended = False
        self.error: str | None = None  # why the log could not be read again, if it could not
        self._changed = asyncio.Event()
        self.halt = asyncio.Event()  # set when a seek back needs the log started again
        # (items handed over in all, the log's fraction read then): the first of each
        self._marks: deque[tuple[int, float]] = deque([(0, 0.0)])
        self._taken = 0

    # ------------------------------------------------------------- commands

    def command(self, name: str, value: float | None = None) -> dict[str, Any]:
        """Do ``name`` (pause, resume, speed with ``value`` x real time, 0 for as fast as
        it reads; seek to ``value``, a fraction of the log 0-1; seek_t to ``value``, a
        vehicle time, s: the first time the log's clock reaches it, reboots and all;
        state: nothing); the new state."""
        if name == "state":
            return self.report()
        if name == "pause":
            self.paused = True
        elif name == "resume":
            self.paused = False
        elif name == "speed":
            if value is None or not 0 <= value <= MAX_SPEED:
                raise ReplayError(f"speed must be 0 (as fast as it reads) to {MAX_SPEED:g}, "
                                  f"got {value!r}")  # fmt: skip
            self.speed = self.said["speed"] = float(value)
        elif name == "seek":
            if value is None or not 0 <= value <= 1:
                raise ReplayError(f"seek takes a position in the log from 0 to 1, got {value!r}")
            if value < self.position:
                self.ended = False
                self.target = float(value)
                self.halt.set()  # the pump stops; the log starts again
            elif not self.ended:  # (past the end of a log that ended: nothing to run)
                self.target = float(value)
        elif name == "seek_t":
            if value is None or not math.isfinite(value) or value < 0:
                raise ReplayError(f"seek takes t, a vehicle time in s (0 or more), got {value!r}")
            if self.t is not None and value < self.t:
                self.ended = False
                self.target_t = float(value)
                self.halt.set()
            elif not self.ended:
                self.target_t = float(value)
        else:
            raise ReplayError(f"no replay command {name!r}: one of {', '.join(COMMANDS)}")
        self._changed.set()
        return self.report()

    def report(self) -> dict[str, Any]:
        """``speed``, ``paused``, ``position`` (0-1), ``t`` (vehicle time, s), ``seeking``
        (the position sought, or None), ``rewinds`` (times the log started again),
        ``seeking_t`` (the vehicle time sought, or None), ``ended``, ``error`` (why a seek back could not read the log again)."""
        return {
            "speed": self.speed, "paused": self.paused, "position": round(self.position, 4),
            "t": None if self.t is None else round(self.t, 3), "seeking": self.target,
            "seeking_t": self.target_t,
            "rewinds": self.rewinds, "ended": self.ended, "error": self.error,
        }  # fmt: skip

    # ------------------------------------------------------------- the pump's side

    def end(self) -> None:
        """The log has been read to its end (the last state stays served)."""
        self.ended = True
        self.target = self.target_t = None
        self.position = 1.0

    async def wait_rewind(self, stop: asyncio.Event) -> bool:
        """After the end: wait for a seek back (True) or ``stop`` (False)."""
        waits = {asyncio.ensure_future(stop.wait()), asyncio.ensure_future(self.halt.wait())}
        await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
        for w in waits:
            w.cancel()
        return not stop.is_set()

    @property
    def rewind_wanted(self) -> bool:
        return self.halt.is_set()

    def rewound(self) -> None:
        """The log starts again (from the pump's owner, before it runs the source anew)."""
        self.halt.clear()
        self.error = None
        self.rewinds += 1
        self.position, self.t = 0.0, None
        self._marks.clear()  # (the reader thread of the last pass has stopped)
        self._marks.append((0, 0.0))
        self._taken = 0

    def handed(self, total: int, progress: tuple[float, float] | None) -> None:
        """From the reader thread: ``total`` items handed over so far, the log's
        ``(done, size)`` then."""
        if progress is not None and progress[1] > 0:
            f = min(1.0, progress[0] / progress[1])
            if f > self._marks[-1][1]:  # (a source's position moves a block at a time)
                self._marks.append((total, f))

    def took(self, t: float | None) -> None:
        """On the loop: one more item went through the pipelines, its latest event at
        vehicle time ``t`` (None: it made none). Once an item at a time, so that a seek
        stops where it was asked, not a whole hand-over later."""
        self._taken += 1
        if t is not None:
            self.t = t
        # the position between the marks around this item, in proportion: a source's
        # position moves a block at a time (the deque is appended there, popped here)
        n, marks = self._taken, self._marks
        while len(marks) > 1 and marks[1][0] <= n:
            marks.popleft()
        (n0, f0), nxt = marks[0], (marks[1] if len(marks) > 1 else None)
        self.position = f0 if nxt is None else f0 + (n - n0) / (nxt[0] - n0) * (nxt[1] - f0)
        if self.halt.is_set():
            return  # (a seek back waits for the log to start again: this is not there)
        if self.target is not None and self.position >= self.target:
            self.target = None  # there: paced again
        if self.target_t is not None and t is not None and t >= self.target_t:
            self.target_t = None

    @property
    def pace(self) -> float:
        """The speed the pacer keeps now: 0 while seeking."""
        return 0.0 if self.seeking else self.speed

    @property
    def seeking(self) -> bool:
        return self.target is not None or self.target_t is not None

    async def hold(self, stop: asyncio.Future | None) -> None:
        """While paused (and not seeking): wait for a command, ``stop`` or a rewind."""
        while self.paused and not self.seeking and not self.halt.is_set():
            if stop is not None and stop.done():
                return
            self._changed.clear()
            changed = asyncio.ensure_future(self._changed.wait())
            waits = {changed} if stop is None else {changed, stop}
            await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
            changed.cancel()

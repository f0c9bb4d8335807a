"""Driving a source through ingestion into the hub.

:func:`pump` is the live service's loop (asyncio): the source is read in a
thread that hands chunks over (:mod:`mavkin.handoff`), ingestion and the hub run on
the loop, and replays are paced by the vehicle clock. :func:`run_sync` is the same path
without threads or pacing, for ``analyze`` and tests.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable

from mavkin.events import CommandAck, Event, Heartbeat, LinkStatus, LinkWarning, Reboot
from mavkin.handoff import LIVE_CAPACITY, REPLAY_CAPACITY, Handoff
from mavkin.hub import Hub
from mavkin.ingest import Ingestor
from mavkin.replay import ReplayControl
from mavkin.sources.base import Source

log = logging.getLogger("mavkin.runner")

_CONTROL = (Heartbeat, CommandAck, Reboot)
_LINK_OWN = (LinkStatus, LinkWarning)


def route(
    events: list[Event], ingestor: Ingestor, source: Source, hub: Hub, status_now: bool = True
) -> None:
    """Hand control events back to the source, with the system ids whose frames came,
    and vehicle events to the hub (which makes the statuses that fell due at once unless
    ``status_now`` is False)."""
    if not events:
        return
    vehicles = ingestor.vehicles
    keep = []
    # a live link keeps its vehicles up by their frames (not the link's own word of them);
    # a log needs no such count
    heard = {ev.sysid for ev in events if not isinstance(ev, _LINK_OWN)} if source.live else None
    for ev in events:
        if isinstance(ev, _CONTROL):
            source.on_event(ev)
            if isinstance(ev, CommandAck):
                continue
        veh = vehicles.get(ev.sysid)
        if veh is None:
            continue
        if isinstance(ev, Heartbeat) and veh.autopilot_compid != ev.compid:
            continue
        keep.append(ev)
    if heard:
        source.heard(heard)
    if keep:
        hub.publish(keep, status_now=status_now)


def process(item, ingestor: Ingestor, out: list[Event]) -> None:
    """Ingest one item a source produced: ``(t_host, bytes)`` or an Event."""
    if isinstance(item, tuple):
        t_host, data = item
        out.extend(ingestor.feed(data, t_host))
    elif isinstance(item, LinkStatus | LinkWarning):  # the link's own word: no clock
        out.append(item)
    else:
        ingestor.ingest_event(item, out)


def run_sync(
    source: Source,
    ingestor: Ingestor,
    hub: Hub,
    progress: Callable[[], None] | None = None,
    batch: int = 2048,
) -> None:
    """Ingest a whole (log) source as fast as possible, on this thread."""
    items = source.chunks() if source.kind == "mavlink" else source.events()
    out: list[Event] = []
    n = 0
    t_last = 0.0
    for item in items:
        process(item, ingestor, out)
        if isinstance(item, tuple):
            t_last = item[0]
        n += 1
        if len(out) >= batch:
            route(out, ingestor, source, hub)
            out = []
        if progress is not None and n % 4096 == 0:
            progress()
    route(out, ingestor, source, hub)
    route(ingestor.flush(t_last), ingestor, source, hub)
    if progress is not None:
        progress()


class Pacer:
    """Paces a replay by the vehicle clock: ``speed`` 1 = as recorded, 0 = no waiting.

    A clock that jumps back (a reboot) or forward by more than ``max_gap``
    rebases instead of waiting out the gap.
    """

    def __init__(self, speed: float, max_gap: float = 5.0) -> None:
        self.speed = speed
        self.max_gap = max_gap
        self._t0: float | None = None
        self._w0 = 0.0
        self._last = 0.0

    def set_speed(self, speed: float) -> None:
        """A new speed from the next sample on (the clock rebases there, no catching up)."""
        self.speed = speed
        self._t0 = None

    def delay(self, t: float) -> float:
        if self.speed <= 0 or t <= 0:
            return 0.0
        now = time.monotonic()
        if self._t0 is None or t < self._last - 1.0 or t > self._last + self.max_gap:
            self._t0, self._w0 = t, now
        self._last = t
        d = self._w0 + (t - self._t0) / self.speed - now
        if d < -0.5:  # we fell behind: do not rush to catch up
            self._t0, self._w0 = t, now
            return 0.0
        return d


async def _count_os_drops(source: Source, hand: Handoff, every_s: float = 1.0) -> None:
    """What a live source loses before its reader thread gets to it (a UDP socket's full
    receive buffer, since it opened) is counted as the hand-over's drops: no datagram is
    lost unseen."""
    base = 0
    while True:
        await asyncio.sleep(every_s)
        n = source.dropped_before_reading()
        if n is not None and n > base:
            hand.count_dropped(n - base)
            base = n


async def _forget_silent(hub: Hub, every_s: float = 1.0) -> None:
    """A live source's vehicles that went silent are forgotten (host time: a live
    vehicle's events are stamped with it)."""
    while True:
        await asyncio.sleep(every_s)
        hub.forget_silent(time.time())


MARK_EVERY = 16  # items of a controlled replay between two marks of its position
TURN_S = 0.02  # s of ingestion before the loop lets its other tasks run
# the statuses that fell due in a batch are made this long after it: time enough for the
# outlets' threads to take the interpreter and send the batch's estimates first
STATUS_AFTER_S = 0.001
# then this long of them at a time, the loop's other tasks between: a hundred vehicles'
# statuses (most of a millisecond each) fall due together when their clocks are in step,
# and made at once they held the loop for a tenth of a second (websocket ticks skipped,
# estimates late)
STATUS_SLICE_S = 0.005


class StatusMaker:
    """Makes the hub's pending statuses on the loop: ``after_s`` after :meth:`schedule`,
    then ``slice_s`` at a time, each slice a callback of its own, until none is pending."""

    def __init__(
        self,
        hub: Hub,
        loop: asyncio.AbstractEventLoop,
        after_s: float = STATUS_AFTER_S,
        slice_s: float = STATUS_SLICE_S,
    ) -> None:
        self._hub = hub
        self._loop = loop
        self.after_s = after_s
        self.slice_s = slice_s
        self._timer: asyncio.Handle | None = None
        self.slices = 0  # callbacks that made statuses (the tests count them)

    def schedule(self) -> None:
        """After a batch: make what fell due, unless that is already on its way."""
        if self._hub.status_pending and self._timer is None:
            self._timer = self._loop.call_later(self.after_s, self._slice)

    def _slice(self) -> None:
        self._timer = None
        self.slices += 1
        self._hub.publish_status(budget_s=self.slice_s)
        if self._hub.status_pending:
            # call_soon: behind whatever is ready already (the websockets, the API)
            self._timer = self._loop.call_soon(self._slice)

    def cancel(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None


async def pump(
    source: Source,
    ingestor: Ingestor,
    hub: Hub,
    *,
    speed: float = 1.0,
    stop: asyncio.Event | None = None,
    on_progress: Callable[[], None] | None = None,
    handoff: Handoff | None = None,
    control: ReplayControl | None = None,
) -> None:
    """Run ``source`` until it ends or ``stop`` is set. A replay loses nothing; a live
    source that outruns ingestion loses its oldest chunks, counted in ``handoff``. A
    replay with ``control`` is paced, paused and sought by it (``speed`` is then its)."""
    loop = asyncio.get_running_loop()
    hand = handoff or Handoff(
        loop, LIVE_CAPACITY if source.live else REPLAY_CAPACITY, drop_oldest=source.live
    )
    failure: list[BaseException] = []
    stopped = threading.Event()  # the reader thread cannot wait on an asyncio.Event

    def reader() -> None:
        items = source.chunks() if source.kind == "mavlink" else source.events()
        batch: list = []
        last = time.monotonic()
        total = 0
        try:
            for item in items:
                batch.append(item)
                if control is not None:
                    total += 1
                    if total % MARK_EVERY == 0:  # where in the log this item ends
                        control.handed(total, source.progress())
                now = time.monotonic()
                # live: hand over once nothing more is already here (under load, a burst
                # at a time, one wake-up of the loop for it); replay: in batches
                if len(batch) >= 256 or (
                    not source.pending() if source.live else now - last > 0.05
                ):
                    if not hand.put(batch, stopped):
                        return
                    batch = []
                    last = now
        except Exception as exc:  # reported on the loop, never silently
            failure.append(exc)
        finally:
            if control is not None:
                control.handed(total, source.progress())
            if batch:
                hand.put(batch, stopped)
            hand.end()

    # what the OS drops before our reader gets to it is counted too, where it can be known
    drops_task = None
    if source.live and source.dropped_before_reading() is not None:
        drops_task = asyncio.ensure_future(_count_os_drops(source, hand))
    forget_task = None
    if source.live and hub.forget_after_s:
        forget_task = asyncio.ensure_future(_forget_silent(hub))
    thread = threading.Thread(target=reader, name=f"mavkin-{source.name}", daemon=True)
    thread.start()
    pacer = None if source.live else Pacer(speed if control is None else control.pace)
    waiter = asyncio.ensure_future(stop.wait()) if stop is not None else None
    if waiter is not None:
        waiter.add_done_callback(lambda _: hand.interrupt())
    t_last = 0.0
    statuses = StatusMaker(hub, loop)

    try:
        while True:
            batch = await hand.take()
            if not batch:  # ended (or stopped: None)
                break
            turn_end = time.monotonic() + TURN_S
            for item in batch:
                out: list[Event] = []
                process(item, ingestor, out)
                if isinstance(item, tuple):
                    t_last = item[0]
                route(out, ingestor, source, hub, status_now=False)
                if control is not None:
                    control.took(out[-1].t if out else None)
                if control is not None and out:
                    if control.paused:
                        if hub.status_pending:  # the page shows where it stopped
                            hub.publish_status()
                        await control.hold(waiter)
                        turn_end = time.monotonic() + TURN_S
                    if pacer is not None and control.pace != pacer.speed:
                        pacer.set_speed(control.pace)
                if pacer is not None and out:
                    d = pacer.delay(out[-1].t)
                    if d > 0.001:
                        if hub.status_pending:  # a paced replay has the time before it waits
                            hub.publish_status()
                        if waiter is None:
                            await asyncio.sleep(d)
                        else:  # a stop ends the wait: a batch of a slow log spans minutes
                            await asyncio.wait({waiter}, timeout=d)
                            if waiter.done():
                                pacer = None  # the rest of what came, in order, unpaced
                        turn_end = time.monotonic() + TURN_S
                if time.monotonic() > turn_end:
                    # a burst can hold thousands of reads: the API and websockets get
                    # their turn meanwhile, so /api/health answers under any load
                    await asyncio.sleep(0)
                    turn_end = time.monotonic() + TURN_S
            statuses.schedule()
            if on_progress is not None:
                on_progress()
            if waiter is not None and waiter.done():
                break
    finally:
        statuses.cancel()
        for task in (drops_task, forget_task):
            if task is not None:
                task.cancel()
        stopped.set()
        source.close()
        if waiter is not None:
            waiter.cancel()
        # whatever the thread still hands over is ingested, then the tail of the framer
        for item in hand.take_nowait():
            out = []
            process(item, ingestor, out)
            route(out, ingestor, source, hub)
        route(ingestor.flush(t_last), ingestor, source, hub)
        hub.publish_status()
        if hasattr(source, "shutdown"):
            await asyncio.to_thread(thread.join, 2.0)
            source.shutdown()
    if failure:
        raise failure[0]

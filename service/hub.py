"""The hub: one pipeline per vehicle, fed by ingestion, watched by subscribers.

The session calls :meth:`Hub.publish` with the events of each chunk.
Subscribers (zenoh, the web API) register callbacks; a callback must return
at once (hand the update to its own queue or keep the latest, e.g. a
:class:`Mailbox`) because it runs on the ingestion path. A subscriber that
raises is counted and dropped from that call, never allowed to stop
ingestion. Subscribers never reach back into the sources.
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter, deque
from collections.abc import Callable
from typing import TYPE_CHECKING

from mavkin.events import Event
from mavkin.vehicle.pipeline import VehiclePipeline
from mavkin.vehicle.updates import Update

if TYPE_CHECKING:  # the hub reads the ingestor's counters for status; it never calls it
    from mavkin.ingest import Ingestor

log = logging.getLogger("mavkin.hub")

Subscriber = Callable[[int, Update], None]


class Hub:
    """Vehicles by sysid; ``ingest`` is the Ingestor feeding this hub (read for status)."""

    def __init__(
        self, pipeline_factory: Callable[[int], VehiclePipeline], ingest: Ingestor | None = None
    ) -> None:
        self._factory = pipeline_factory
        self.ingest = ingest
        self.vehicles: dict[int, VehiclePipeline] = {}
        self._subs: list[Subscriber] = []
        self.subscriber_errors: Counter = Counter()

    def subscribe(self, callback: Subscriber) -> None:
        """``callback(sysid, update)`` for every pipeline update."""
        self._subs.append(callback)

    def unsubscribe(self, callback: Subscriber) -> None:
        if callback in self._subs:
            self._subs.remove(callback)

    def pipeline(self, sysid: int) -> VehiclePipeline:
        p = self.vehicles.get(sysid)
        if p is None:
            p = self.vehicles[sysid] = self._factory(sysid)
        return p

    def publish(self, events: list[Event]) -> None:
        subs = self._subs
        for ev in events:
            updates = self.pipeline(ev.sysid).handle(ev)
            if not updates or not subs:
                continue
            for update in updates:
                for cb in subs:
                    try:
                        cb(ev.sysid, update)
                    except Exception:
                        self.subscriber_errors[getattr(cb, "__qualname__", repr(cb))] += 1
                        log.exception("update subscriber failed")


class Mailbox:
    """A subscriber that can never slow the hub down, for outlets that send at their own pace.

    Keeps the latest state update per ``(sysid, kind)`` (counting the ones a
    newer update replaced before anybody took them) and, for event updates
    (``Update.queued``: alerts, reboots, link changes...), a bounded queue that
    drops its oldest entry, counted, when full. Memory is bounded whatever the
    consumer does. A consumer on the hub's loop may await :meth:`wait`.
    """

    def __init__(self, maxlen: int = 1024) -> None:
        self.latest: dict[tuple[int, str], Update] = {}
        self.queue: deque[tuple[int, Update]] = deque(maxlen=maxlen)
        self.replaced = 0
        self.dropped = 0
        self._event: asyncio.Event | None = None

    def __call__(self, sysid: int, update: Update) -> None:
        if update.queued:
            if len(self.queue) == self.queue.maxlen:
                self.dropped += 1
            self.queue.append((sysid, update))
        else:
            key = (sysid, update.kind)
            if key in self.latest:
                self.replaced += 1
            self.latest[key] = update
        if self._event is not None:
            self._event.set()

    def take(self) -> tuple[dict[tuple[int, str], Update], list[tuple[int, Update]]]:
        """Everything new since the last call: ``(latest per key, queued in order)``."""
        latest, self.latest = self.latest, {}
        queued = list(self.queue)
        self.queue.clear()
        if self._event is not None:
            self._event.clear()
        return latest, queued

    async def wait(self, timeout: float | None = None) -> bool:
        """Wait until something new arrives (True) or ``timeout`` passes (False)."""
        if self._event is None:
            self._event = asyncio.Event()
        if self.latest or self.queue:
            return True
        try:
            await asyncio.wait_for(self._event.wait(), timeout)
            return True
        except TimeoutError:
            return False

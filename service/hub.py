"""The hub: one pipeline per vehicle, fed by ingestion, watched by subscribers.

The session calls :meth:`Hub.publish` with the events of each chunk.
Subscribers (zenoh, the web view) register callbacks; a callback must return
at once (hand the update to its own bounded queue, or keep the latest, as
:class:`~mavkin.view.store.VehicleStore` does) because it runs on the
ingestion path. A subscriber that
raises is counted and dropped from that call, never allowed to stop
ingestion. Subscribers never reach back into the sources.
"""

from __future__ import annotations

import logging
from collections import Counter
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

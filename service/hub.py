"""The hub: one pipeline per vehicle, fed by ingestion, watched by subscribers.

The session calls :meth:`Hub.publish` with the events of each chunk.
Subscribers (zenoh, the web view) register callbacks; a callback must return
at once (hand the update to its own bounded queue, or keep the latest, as
:class:`~mavkin.view.store.VehicleStore` does) because it runs on the
ingestion path. A subscriber that
raises is counted and dropped from that call, never allowed to stop
ingestion. Subscribers never reach back into the sources.

The 1 Hz status is the heaviest update (every running score, most of a
millisecond): a pipeline only marks it due, and :meth:`Hub.publish_status` makes
it, at the end of each :meth:`Hub.publish` or, live, once the loop has let the
outlets send the samples' own updates (``publish(..., status_now=False)``), so no
sample's estimate waits for the status that fell due with it; live, a few at a
time (``budget_s``), with the loop's other tasks between.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING

from mavkin.counting import BoundedCounter
from mavkin.events import Event
from mavkin.vehicle.pipeline import VehiclePipeline
from mavkin.vehicle.status import vehicle_metrics
from mavkin.vehicle.updates import ForgottenUpdate, Update

if TYPE_CHECKING:  # the hub reads the ingestor's counters for status; it never calls it
    from mavkin.ingest import Ingestor

log = logging.getLogger("mavkin.hub")

Subscriber = Callable[[int, Update], None]
MAX_VEHICLES = 255  # MAVLink system ids; ``mavkin run`` sets its own (--max-vehicles)


class Hub:
    """Vehicles by sysid; ``ingest`` is the Ingestor feeding this hub (read for status)."""

    def __init__(
        self,
        pipeline_factory: Callable[[int], VehiclePipeline],
        ingest: Ingestor | None = None,
        max_vehicles: int = MAX_VEHICLES,
        forget_after_s: float | None = None,
    ) -> None:
        """``max_vehicles``: pipelines at most; the events of a vehicle beyond them are
        dropped and counted by sysid in ``refused`` (any sender on a link picks sysids:
        this number, not the 255 there are, is what bounds the memory).
        ``forget_after_s``: a vehicle silent this long (host time) is dropped by
        :meth:`forget_silent` (None: never)."""
        self._factory = pipeline_factory
        self.ingest = ingest
        self.max_vehicles = max_vehicles
        self.forget_after_s = forget_after_s
        self.refused: BoundedCounter = BoundedCounter(limit=256)
        self.vehicles: dict[int, VehiclePipeline] = {}
        self._subs: list[Subscriber] = []
        self.subscriber_errors: Counter = Counter()
        self._status_due: dict[int, VehiclePipeline] = {}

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

    def publish(self, events: list[Event], *, status_now: bool = True) -> None:
        """Each event through its vehicle's pipeline, the updates to every subscriber;
        then the statuses that fell due, unless ``status_now`` is False (the caller
        calls :meth:`publish_status` soon)."""
        subs, vehicles = self._subs, self.vehicles
        for ev in events:
            p = vehicles.get(ev.sysid)
            if p is None:  # new: the call only then
                if len(vehicles) >= self.max_vehicles:
                    self.refused.add(ev.sysid)
                    continue
                p = self.pipeline(ev.sysid)
            p.heard = ev.t_host
            updates = p.handle(ev)
            if p.status_due:
                p.status_due = False
                if ev.sysid in self._status_due and subs:
                    # due again before the last was made (a long batch): one status each
                    self._send(ev.sysid, p.status_update())
                self._status_due[ev.sysid] = p
            if updates and subs:
                for update in updates:
                    self._send(ev.sysid, update)
        if status_now and self._status_due:
            self.publish_status()

    def forget_silent(self, now: float) -> list[int]:
        """Drop the vehicles that sent nothing for ``forget_after_s`` before ``now`` (host
        time, s since the epoch): each subscriber hears a ``forgotten`` update with its
        summary (the web store keeps that and frees its history, zenoh its keys); the
        slot is free for another vehicle, and one that talks again starts afresh.
        Returns their sysids."""
        after = self.forget_after_s
        if not after:
            return []
        gone = [s for s, p in self.vehicles.items() if now - p.heard > after]
        for sysid in gone:
            p = self.vehicles.pop(sysid)
            self._status_due.pop(sysid, None)
            summary = {"flight": p.flight.as_dict(p.session_time()), "metrics": vehicle_metrics(p)}
            self._send(sysid, ForgottenUpdate(p.imu.t, now, round(now - p.heard, 3), summary))
            log.info("vehicle %d silent %.0f s: forgotten", sysid, now - p.heard)
        return gone

    def rewind(self) -> None:
        """A replayed log starts again: every vehicle is dropped, each subscriber hearing
        a ``forgotten`` update with reason "rewind" (the store and zenoh free their
        state), and the refusals are counted afresh."""
        for sysid in list(self.vehicles):
            p = self.vehicles.pop(sysid)
            self._send(sysid, ForgottenUpdate(p.imu.t, p.heard, reason="rewind"))
        self._status_due.clear()
        self.refused.clear()

    @property
    def status_pending(self) -> bool:
        """A vehicle's status fell due and :meth:`publish_status` has not made it yet."""
        return bool(self._status_due)

    def publish_status(self, budget_s: float | None = None) -> None:
        """The status of every vehicle whose status fell due since the last call, in the
        order they fell due. With ``budget_s``, only until that much time is spent (at
        least one status): the rest stay pending for the next call, so that a fleet's
        statuses, which fall due together when the vehicles' clocks are in step, never
        hold the loop for all of them at once."""
        due = self._status_due
        end = None if budget_s is None else time.perf_counter() + budget_s
        while due:
            sysid = next(iter(due))
            p = due.pop(sysid)
            if self._subs and self.vehicles.get(sysid) is p:
                self._send(sysid, p.status_update())
            if end is not None and time.perf_counter() >= end:
                return

    def _send(self, sysid: int, update: Update) -> None:
        for cb in self._subs:
            try:
                cb(sysid, update)
            except Exception:
                self.subscriber_errors[getattr(cb, "__qualname__", repr(cb))] += 1
                log.exception("update subscriber failed")

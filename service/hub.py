"""The hub: one pipeline per vehicle, fed by ingestion, watched by subscribers.

Ingestion calls :meth:`Hub.publish` with the events of each chunk and
:meth:`Hub.frame` with every good raw frame. Subscribers (recording, zenoh,
the web API) register callbacks; a callback must return at once (hand the
update to its own queue or keep the latest) because it runs on the
ingestion path. A subscriber that raises is counted and dropped from that
call, never allowed to stop ingestion. Subscribers never reach back into the
sources.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from typing import Any

from mavkin.events import Event
from mavkin.mavlink.framing import Frame

log = logging.getLogger("mavkin.hub")

Update = dict[str, Any]


class Hub:
    def __init__(self, pipeline_factory: Callable[[int], Any]) -> None:
        self._factory = pipeline_factory
        self.vehicles: dict[int, Any] = {}
        self._frame_subs: list[Callable[[Frame, float], None]] = []
        self._update_subs: list[Callable[[int, Update], None]] = []
        self.subscriber_errors: Counter = Counter()
        self.ingest = None  # the Ingestor feeding this hub, for status

    # --------------------------------------------------------------- wiring

    def subscribe_frames(self, callback: Callable[[Frame, float], None]) -> None:
        self._frame_subs.append(callback)

    def subscribe(self, callback: Callable[[int, Update], None]) -> None:
        """``callback(sysid, update)`` for every pipeline update (a dict with a ``kind``)."""
        self._update_subs.append(callback)

    def unsubscribe(self, callback) -> None:
        for subs in (self._update_subs, self._frame_subs):
            if callback in subs:
                subs.remove(callback)

    # ---------------------------------------------------------------- input

    def frame(self, frame: Frame, t_host: float) -> None:
        for cb in self._frame_subs:
            try:
                cb(frame, t_host)
            except Exception:  # a subscriber must never stop ingestion
                self.subscriber_errors[getattr(cb, "__qualname__", repr(cb))] += 1
                log.exception("frame subscriber failed")

    def pipeline(self, sysid: int):
        p = self.vehicles.get(sysid)
        if p is None:
            p = self.vehicles[sysid] = self._factory(sysid)
        return p

    def publish(self, events: list[Event]) -> None:
        subs = self._update_subs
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

    Keeps the latest update per ``(sysid, kind)`` (counting the ones a newer
    update replaced before anybody took them) and, for kinds that must not be
    coalesced (alerts by default), a bounded queue that drops its oldest entry,
    counted, when full. Memory is bounded whatever the consumer does. A
    consumer on the hub's loop may await :meth:`wait`.
    """

    def __init__(self, queued_kinds: tuple[str, ...] = ("alert",), maxlen: int = 1024) -> None:
        from collections import deque

        self.latest: dict[tuple[int, str], Update] = {}
        self.queue: deque = deque(maxlen=maxlen)
        self.queued_kinds = frozenset(queued_kinds)
        self.replaced = 0
        self.dropped = 0
        self._event = None

    def __call__(self, sysid: int, update: Update) -> None:
        kind = update.get("kind", "")
        if kind in self.queued_kinds:
            if len(self.queue) == self.queue.maxlen:
                self.dropped += 1
            self.queue.append((sysid, update))
        else:
            key = (sysid, kind)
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
        import asyncio

        if self._event is None:
            self._event = asyncio.Event()
        if self.latest or self.queue:
            return True
        try:
            await asyncio.wait_for(self._event.wait(), timeout)
            return True
        except TimeoutError:
            return False

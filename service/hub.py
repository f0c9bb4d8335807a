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

from .events import Event
from .framing import Frame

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

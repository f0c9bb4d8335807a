"""One stream's wiring, the same for ``run``, ``analyze`` and the tests.

A :class:`Session` owns an :class:`~mavkin.ingest.Ingestor`, a
:class:`~mavkin.hub.Hub` of :class:`~mavkin.vehicle.pipeline.VehiclePipeline`
(one per vehicle, all with the same settings) and the subscribers of raw
frames (the recorder). Drive it with :meth:`run_sync` (a log, as fast as
possible, on this thread), :meth:`pump` (the live asyncio loop) or
:meth:`feed` (items already in hand).
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter
from collections.abc import Callable, Iterable

from mavkin.handoff import LIVE_CAPACITY, REPLAY_CAPACITY, Handoff
from mavkin.hub import MAX_VEHICLES, Hub
from mavkin.ingest import Ingestor
from mavkin.mavlink.framing import Frame
from mavkin.replay import ReplayControl
from mavkin.runner import process, pump, route, run_sync
from mavkin.sources.base import Source
from mavkin.vehicle.pipeline import PipelineSettings, VehiclePipeline

log = logging.getLogger("mavkin.session")

FrameSubscriber = Callable[[Frame, float], None]


class Session:
    def __init__(
        self,
        settings: PipelineSettings | None = None,
        signed_only: bytes | None = None,
        max_vehicles: int = MAX_VEHICLES,
        forget_after_s: float | None = None,
    ) -> None:
        """``signed_only``: accept only frames signed with this MAVLink 2 key;
        ``max_vehicles``: pipelines at most; ``forget_after_s``: a live vehicle silent
        this long is dropped (:class:`~mavkin.hub.Hub`)."""
        self.settings = settings or PipelineSettings()
        self.ingestor = Ingestor(signed_only=signed_only)
        self.hub = Hub(
            self._new_pipeline, self.ingestor, max_vehicles=max_vehicles,
            forget_after_s=forget_after_s,
        )  # fmt: skip
        self._frame_subs: list[FrameSubscriber] = []
        self.handoff: Handoff | None = None
        self.frame_subscriber_errors: Counter = Counter()

    def _new_pipeline(self, sysid: int) -> VehiclePipeline:
        return VehiclePipeline(sysid, self.settings, lambda: self.ingestor.link_report(sysid))

    def subscribe_frames(self, callback: FrameSubscriber) -> None:
        """``callback(frame, t_host)`` for every good frame, before it is decoded."""
        self._frame_subs.append(callback)
        self.ingestor.on_frame = self._frame  # only then: analyze pays nothing per frame

    def _frame(self, frame: Frame, t_host: float) -> None:
        for cb in self._frame_subs:
            try:
                cb(frame, t_host)
            except Exception:  # a subscriber must never stop ingestion
                self.frame_subscriber_errors[getattr(cb, "__qualname__", repr(cb))] += 1
                log.exception("frame subscriber failed")

    def feed(self, items: Iterable, source: Source | None = None) -> None:
        """Ingest items a source produced (``(t_host, bytes)`` or events) on this thread."""
        src = source or Source()
        for item in items:
            out: list = []
            process(item, self.ingestor, out)
            route(out, self.ingestor, src, self.hub)

    def run_sync(self, source: Source, progress: Callable[[], None] | None = None) -> None:
        """A whole log through ingestion and the pipelines as fast as possible."""
        run_sync(source, self.ingestor, self.hub, progress=progress)

    async def pump(
        self,
        source: Source,
        *,
        speed: float = 1.0,
        stop: asyncio.Event | None = None,
        on_progress: Callable[[], None] | None = None,
        control: ReplayControl | None = None,
    ) -> None:
        """The live loop: ``source`` until it ends or ``stop`` is set (a replay with
        ``control``: paced, paused and sought by it)."""
        self.handoff = Handoff(
            asyncio.get_running_loop(),
            LIVE_CAPACITY if source.live else REPLAY_CAPACITY,
            drop_oldest=source.live,
        )
        await pump(
            source, self.ingestor, self.hub, speed=speed, stop=stop, on_progress=on_progress,
            handoff=self.handoff, control=control,
        )  # fmt: skip

    async def replay(
        self,
        source: Source,
        reopen: Callable[[], Source],
        control: ReplayControl,
        stop: asyncio.Event,
        *,
        on_progress: Callable[[], None] | None = None,
        on_end: Callable[[], None] | None = None,
    ) -> None:
        """A log paced, paused and sought by ``control`` until ``stop``: a seek back
        drops its vehicles and reads it again (``reopen``) from its start; after its end
        (``on_end`` is told) the last state stays until a seek back or ``stop``."""
        while True:
            # the pump stops at a seek back (control.halt) and at the user's stop
            link = asyncio.ensure_future(stop.wait())
            link.add_done_callback(lambda f: None if f.cancelled() else control.halt.set())
            try:
                await self.pump(source, stop=control.halt, on_progress=on_progress,
                                control=control)  # fmt: skip
            finally:
                link.cancel()
            if stop.is_set():
                return
            if not control.rewind_wanted:
                control.end()
                if on_end is not None:
                    on_end()
                if not await control.wait_rewind(stop):
                    return
            while True:
                self.rewind()
                control.rewound()
                try:
                    source = reopen()
                    break
                except Exception as exc:  # the log went meanwhile: say so, wait for another
                    log.error("cannot read the log again: %s", exc)
                    control.error = f"cannot read the log again: {exc}"
                    control.end()
                    if not await control.wait_rewind(stop):
                        return

    def rewind(self) -> None:
        """A replayed log starts again: its vehicles dropped (subscribers hear each
        ``forgotten``, reason "rewind") and ingestion as new."""
        self.hub.rewind()
        self.ingestor.rewind()

    def queue_report(self) -> dict | None:
        """The hand-over from the source's thread: queued, dropped (live only), overloaded."""
        h = self.handoff
        if h is None:
            return None
        return {"queued": h.queued, "capacity": h.capacity, "dropped": h.dropped,
                "overloaded": h.overloaded, "wait_ms": round(h.recent_wait_s * 1e3, 1)}  # fmt: skip

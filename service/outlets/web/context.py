"""What the web outlet is given: the store it reads, the actions it may take, and
facts for /api/health. One object, passed in (no globals)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from mavkin.counting import BoundedCounter
from mavkin.view.store import VehicleStore


class ActionError(Exception):
    """An action that cannot be done; ``status`` is the HTTP status to answer with."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


class Actions(Protocol):
    """What the dashboard's buttons do. Implemented on the vehicle pipelines (local) or
    over zenoh (the ingest node's pipelines). Each returns a sentence saying what was done,
    or raises :class:`ActionError`."""

    async def realign(self, sysid: int) -> str: ...

    async def gps_outage(self, sysid: int, seconds: float) -> str: ...

    async def replay(self, command: str, value: float | None) -> dict[str, Any]:
        """A replayed log's ``command`` (pause, resume, speed, seek); its new state."""
        ...


@dataclass
class WebContext:
    store: VehicleStore
    source: str
    actions: Actions | None = None
    health: Callable[[], dict[str, Any]] | None = None  # extra counts (ingest, zenoh)
    token: str | None = None
    started: float = field(default_factory=time.time)
    ws_clients: int = 0
    # HTTP requests refused (429) by client address: more than PER_CLIENT at once
    requests_refused: BoundedCounter = field(default_factory=lambda: BoundedCounter(limit=64))
    # a log replayed: {"speed": X} (0: as fast as it reads). Its host times are the log's
    # wall clock, not now: no age or delay against this machine's clock means anything
    replay: dict | None = None
    tiles: str | None = None  # --tiles: a folder of map tiles (Z/X/Y.png), served at /tiles

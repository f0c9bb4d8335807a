"""How much of the service one client may hold at once.

:class:`ClientLimit` lets each client address have at most ``per_client`` HTTP requests in
flight; one more is answered 429 at once (``Retry-After: 1``) and counted, never queued;
and at most ``ADMITTED`` history and export requests of all clients go on into the app at
once (the rest wait their turn at no cost to the loop; other requests pass).
A browser opens six connections to a host at most, so a dashboard never meets the limit;
a script firing hundreds of requests at once gets its excess refused instead of holding
the loop that ingestion shares (with the history served from a snapshot in a worker
thread, :mod:`mavkin.outlets.web.routes.vehicles`). Websockets are not counted: each is
one long request with its own bounds (rate, queue).
"""

from __future__ import annotations

import asyncio
import json
from collections import Counter

from mavkin.counting import BoundedCounter

PER_CLIENT = 16  # HTTP requests in flight from one address
# requests for history windows and exports (HEAVY) let into the app at once, all clients
# together; the rest wait here, before routing and validation: a burst of hundreds, each a
# fraction of a millisecond of the framework's work, held the loop that ingestion shares
# for a tenth of a second. Other requests (health, state) never wait behind them.
ADMITTED = 32
HEAVY = ("/history", "/export")


class ClientLimit:
    """ASGI middleware; ``refused`` counts the requests refused, by client address (the
    caller's counter: the health endpoint reads it)."""

    def __init__(
        self, app, refused: BoundedCounter, per_client: int = PER_CLIENT, admitted: int = ADMITTED
    ) -> None:
        self.app = app
        self.per_client = per_client
        self.admitted = admitted
        self.in_flight: Counter = Counter()
        self.refused = refused
        self._gate: asyncio.Semaphore | None = None  # made on the loop, at first use

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        client = (scope.get("client") or ("?", 0))[0]
        if self.in_flight[client] >= self.per_client:
            self.refused.add(client)
            body = json.dumps({"detail": f"more than {self.per_client} requests at once from "
                               f"{client}: wait for the answers, then ask again"}).encode()  # fmt: skip
            await send({"type": "http.response.start", "status": 429, "headers": [
                (b"content-type", b"application/json"), (b"retry-after", b"1"),
                (b"content-length", str(len(body)).encode()),
            ]})  # fmt: skip
            return await send({"type": "http.response.body", "body": body})
        self.in_flight[client] += 1
        if self._gate is None:
            self._gate = asyncio.Semaphore(self.admitted)
        try:
            if scope.get("path", "").endswith(HEAVY):
                async with self._gate:
                    return await self.app(scope, receive, send)
            return await self.app(scope, receive, send)
        finally:
            self.in_flight[client] -= 1
            if not self.in_flight[client]:
                del self.in_flight[client]

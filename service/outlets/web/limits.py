"""How much of the service one client may hold at once.

:class:`ClientLimit` lets each client address have at most ``per_client`` HTTP requests in
flight; one more is answered 429 at once (``Retry-After: 1``) and counted, never queued.
A browser opens six connections to a host at most, so a dashboard never meets the limit;
a script firing hundreds of requests at once gets its excess refused instead of holding
the loop that ingestion shares (with the history served from a snapshot in a worker
thread, :mod:`mavkin.outlets.web.routes.vehicles`). Websockets are not counted: each is
one long request with its own bounds (rate, queue).
"""

from __future__ import annotations

import json
from collections import Counter

from mavkin.counting import BoundedCounter

PER_CLIENT = 16  # HTTP requests in flight from one address


class ClientLimit:
    """ASGI middleware; ``refused`` counts the requests refused, by client address (the
    caller's counter: the health endpoint reads it)."""

    def __init__(self, app, refused: BoundedCounter, per_client: int = PER_CLIENT) -> None:
        self.app = app
        self.per_client = per_client
        self.in_flight: Counter = Counter()
        self.refused = refused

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
        try:
            return await self.app(scope, receive, send)
        finally:
            self.in_flight[client] -= 1
            if not self.in_flight[client]:
                del self.in_flight[client]

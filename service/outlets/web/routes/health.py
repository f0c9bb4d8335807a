"""GET /api/health: is it up, what does it read, what has it counted."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request
from mavkin import __version__
from mavkin.outlets.web.answers import Health
from mavkin.outlets.web.context import WebContext

router = APIRouter()


@router.get("/api/health", response_model=Health)
async def health(request: Request) -> Health:
    ctx: WebContext = request.app.state.ctx
    extra = ctx.health() if ctx.health is not None else {}
    return Health(
        version=__version__,
        source=ctx.source,
        uptime_s=round(time.time() - ctx.started, 3),
        vehicles=sorted(ctx.store.vehicles),
        vehicles_dropped=ctx.store.dropped_vehicles,
        ingest=extra.get("ingest"),
        zenoh=extra.get("zenoh"),
        web_process=extra.get("web_process"),
        forwarding=extra.get("forwarding"),
        recording=extra.get("recording"),
        replay=extra.get("replay", ctx.replay),
        websocket_clients=ctx.ws_clients,
        tiles=ctx.tiles is not None,
        requests_refused=dict(ctx.requests_refused),
    )

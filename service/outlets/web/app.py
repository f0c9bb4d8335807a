"""The web outlet: FastAPI REST + websocket over a :class:`~mavkin.view.store.VehicleStore`,
and the dashboard (``mavkin.dashboard``, the folder web/) as static files. ``/docs`` and ``/redoc`` are
served from a pip-installed package (fastapi-offline): they work with no internet."""

from __future__ import annotations

import os

import mavkin.dashboard
from fastapi import Depends
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from fastapi_offline import FastAPIOffline
from mavkin import __version__
from mavkin.outlets.web.answers import problems
from mavkin.outlets.web.context import WebContext
from mavkin.outlets.web.limits import ClientLimit
from mavkin.outlets.web.routes import actions, health, replay, vehicles, ws
from mavkin.outlets.web.security import BrowserRules, require_token

WEB_DIR = os.path.dirname(os.path.abspath(mavkin.dashboard.__file__))
WS_MAX_BYTES = 64 * 1024  # a dashboard sends nothing big


def web_server(app, *, ws_compression: bool = True):
    """The uvicorn server for ``app``, as ``mavkin run`` serves it (in its own process or
    beside ingestion): quiet, no lifespan, websocket pings, ``ws_compression`` for
    per-message deflate. Serve it with ``server.serve(sockets=[sock])``."""
    import uvicorn

    server = uvicorn.Server(
        uvicorn.Config(
            app, log_level="warning", lifespan="off", ws_max_size=WS_MAX_BYTES,
            ws_ping_interval=10.0, ws_ping_timeout=10.0, ws_per_message_deflate=ws_compression,
        )
    )  # fmt: skip
    server.install_signal_handlers = lambda: None  # the command owns SIGINT/SIGTERM
    return server


def create_app(ctx: WebContext, cors: list[str] | None = None, hosts: frozenset | None = None):
    """The app. ``cors``: web origins allowed to call the API; ``hosts``: the names a
    request's Host may carry (:func:`~mavkin.outlets.web.security.allowed_hosts`; None:
    any)."""
    app = FastAPIOffline(
        title="mavkin",
        version=__version__,
        description=(
            "Attitude monitoring and dead reckoning over MAVLink: our own estimate beside the "
            "autopilot's. Angles in rad unless named *_deg; positions in m (NED about home); "
            "`t` is vehicle time (s since boot), `t_host` host time (s since the epoch)."
        ),
    )
    app.state.ctx = ctx
    guarded = [Depends(require_token)]
    denied = problems(c401="a token is required (mavkin run --token) and was missing or wrong")
    for r in (health.router, vehicles.router, actions.router, replay.router):
        app.include_router(r, dependencies=guarded, responses=denied)
    app.include_router(ws.router)  # checks its own token (query parameter)
    if cors:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=cors,
            allow_methods=["GET", "POST"],
            allow_headers=["Authorization"],
        )
    app.add_middleware(ClientLimit, refused=ctx.requests_refused)
    app.add_middleware(BrowserRules, hosts=hosts, origins=cors)  # outermost: first to see
    # StaticFiles resolves every path inside WEB_DIR: nothing outside it is served
    app.mount("/static", StaticFiles(directory=WEB_DIR), name="static")
    if ctx.tiles is not None:  # the user's own map tiles, nothing outside their folder
        app.mount("/tiles", StaticFiles(directory=ctx.tiles), name="tiles")

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(os.path.join(WEB_DIR, "index.html"))

    @app.get("/fleet", include_in_schema=False)
    async def fleet() -> FileResponse:
        return FileResponse(os.path.join(WEB_DIR, "fleet.html"))

    return app

"""Access to the API: a bearer token when one is set, nothing else.

REST takes ``Authorization: Bearer TOKEN``; the websocket also takes
``?token=TOKEN`` (browsers cannot set headers on a websocket). The dashboard
page and its static files need no token: they hold no data.
"""

from __future__ import annotations

import hmac

from fastapi import HTTPException, Request, WebSocket
from mavkin.outlets.web.context import WebContext


def _bearer(header: str | None) -> str | None:
    if header and header[:7].lower() == "bearer ":
        return header[7:].strip()
    return None


def _same(given: str | None, token: str) -> bool:
    return given is not None and hmac.compare_digest(given.encode(), token.encode())


def require_token(request: Request) -> None:
    ctx: WebContext = request.app.state.ctx
    if ctx.token is None:
        return
    if not _same(_bearer(request.headers.get("authorization")), ctx.token):
        raise HTTPException(
            401,
            "missing or wrong token: send the header 'Authorization: Bearer TOKEN'",
            headers={"WWW-Authenticate": "Bearer"},
        )


def websocket_allowed(ws: WebSocket) -> bool:
    ctx: WebContext = ws.app.state.ctx
    if ctx.token is None:
        return True
    given = ws.query_params.get("token") or _bearer(ws.headers.get("authorization"))
    return _same(given, ctx.token)


def is_loopback(host: str) -> bool:
    return host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")

"""Access to the API: a bearer token when one is set, and the browser rules.

REST takes ``Authorization: Bearer TOKEN``; the websocket also takes
``?token=TOKEN`` (browsers cannot set headers on a websocket). The dashboard
page and its static files need no token: they hold no data; nor do ``/docs`` and
``/openapi.json``, which describe the API every mavkin serves, not a vehicle.

:class:`BrowserRules` keeps other web pages in the user's browser out, token or not:
a ``Host`` that is not this service's (a DNS-rebinding page) is refused; a websocket or
a POST whose ``Origin`` is another site (and not one ``--cors`` allows) is refused; a
POST must say it carries JSON, which a page can send cross-site only after a CORS
preflight that mavkin does not grant.
"""

from __future__ import annotations

import hmac
import json
from urllib.parse import urlsplit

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


WILDCARDS = ("0.0.0.0", "::", "")
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def allowed_hosts(bind_host: str, extra: list[str] | tuple[str, ...] = ()) -> frozenset | None:
    """The host names a request's ``Host`` may carry: the bound address (and the loopback
    names when it is one) and ``extra`` (``--allow-host``); None (any) when bound to every
    interface, where the names it is reached by cannot be known."""
    if bind_host in WILDCARDS:
        return None
    names = {bind_host.strip("[]"), *extra}
    if is_loopback(bind_host):
        names.update(LOOPBACK_NAMES)
    return frozenset(n.lower() for n in names)


def _hostname(host: str) -> str:
    """``"127.0.0.1:8000"`` -> ``"127.0.0.1"``; ``"[::1]:8000"`` -> ``"::1"``."""
    if host.startswith("["):
        return host[1 : host.find("]")].lower() if "]" in host else host.lower()
    return host.rsplit(":", 1)[0].lower() if host.count(":") == 1 else host.lower()


class BrowserRules:
    """ASGI middleware for the rules above. ``hosts``: from :func:`allowed_hosts`;
    ``origins``: the ``--cors`` origins, allowed besides the page's own."""

    def __init__(self, app, hosts: frozenset | None, origins: list[str] | None = None):
        self.app = app
        self.hosts = hosts
        self.origins = frozenset(origins or ())

    async def __call__(self, scope, receive, send):
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = {k: v.decode("latin-1") for k, v in scope["headers"]}
        host = headers.get(b"host", "")
        problem = None
        if self.hosts is not None and _hostname(host) not in self.hosts:
            problem = (
                421,
                f"Host {host!r} is not this service's: reach it by its address, or start it "
                "with --allow-host NAME",
            )
        method = scope.get("method", "GET")
        unsafe = kind == "websocket" or method not in ("GET", "HEAD", "OPTIONS")
        origin = headers.get(b"origin")
        if problem is None and unsafe and origin is not None and not self._same(origin, host):
            problem = (
                403,
                f"Origin {origin!r} is another site: a page of it may not act here (allow it "
                "with --cors ORIGIN)",
            )
        if problem is None and kind == "http" and method == "POST":
            ctype = headers.get(b"content-type", "").split(";")[0].strip().lower()
            if ctype != "application/json":
                problem = (415, "a POST must be sent as Content-Type: application/json")
        if problem is None:
            return await self.app(scope, receive, send)
        if kind == "websocket":
            return await send({"type": "websocket.close", "code": 1008})
        status, detail = problem
        body = json.dumps({"detail": detail}).encode()
        await send(
            {
                "type": "http.response.start",
                "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode())],
            }
        )  # fmt: skip
        await send({"type": "http.response.body", "body": body})

    def _same(self, origin: str, host: str) -> bool:
        if origin in self.origins:
            return True
        parts = urlsplit(origin)
        return parts.scheme in ("http", "https") and parts.netloc.lower() == host.lower()

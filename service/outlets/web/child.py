"""The web process itself (``mavkin run --web-process``; :mod:`mavkin.outlets.web.process`
starts it): the web app on the ingest process's socket, over a mirror of its store that
:class:`ParentLink` keeps from the deltas it is sent.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import os
import signal
import socket
import time
from dataclasses import dataclass, field
from typing import Any

from mavkin.outlets.web.context import ActionError
from mavkin.outlets.web.pipe import FrameReader
from mavkin.view.mirror import apply_delta
from mavkin.view.store import VehicleStore

ACTION_TIMEOUT_S = 10.0


@dataclass
class WebConfig:
    """What the web process serves with (pickled to it)."""

    source: str
    token: str | None = None
    cors: list[str] = field(default_factory=list)
    ws_compression: bool = True
    started: float = field(default_factory=time.time)
    actions: bool = True  # whether the ingest process takes the dashboard's actions
    hosts: frozenset | None = None  # the Host names allowed (security.allowed_hosts)
    replay: dict | None = None  # WebContext.replay
    tiles: str | None = None  # WebContext.tiles


class ParentLink:
    """The web process's side of the pipes: reads the deltas on the loop (a non-blocking
    pipe, ``loop.add_reader``: no thread to wait for the interpreter at every message) and
    applies them to the mirror store, keeps the latest health counts, and asks the ingest
    process for the dashboard's actions (an ``Actions``)."""

    READ_BYTES = 1 << 18

    def __init__(self, down, up, store: VehicleStore, loop: asyncio.AbstractEventLoop) -> None:
        self.down = down
        self.up = up
        self.store = store
        self.loop = loop
        self.gone = asyncio.Event()
        self._fd = down.fileno()
        self._frames = FrameReader()
        self._health: dict[str, Any] = {}
        self._health_at = time.monotonic()
        self._asks: dict[int, asyncio.Future] = {}
        self._ids = itertools.count(1)

    def start(self) -> None:
        os.set_blocking(self._fd, False)
        self.loop.add_reader(self._fd, self._read)

    def _read(self) -> None:
        # all the pipe holds, a turn of the loop: the ingest process keeps at most
        # IN_FLIGHT deltas unacknowledged, so that is never much
        data = bytearray()
        while True:
            try:
                chunk = os.read(self._fd, self.READ_BYTES)
            except BlockingIOError:
                break
            except OSError:
                chunk = b""
            if not chunk:  # the ingest process closed its end, or is gone
                self.close()
                self._parent_gone()
                return
            data += chunk
            if len(chunk) < self.READ_BYTES:
                break
        for msg in self._frames.feed(data):
            self._take(msg)

    def _take(self, msg: tuple) -> None:
        if msg[0] == "delta":
            apply_delta(self.store, msg[1])
            if msg[2] is not None:
                self._health, self._health_at = msg[2], time.monotonic()
            with contextlib.suppress(OSError):  # gone: the read says so
                self.up.send(("ack",))
        elif msg[0] == "answer":
            fut = self._asks.pop(msg[1], None)
            if fut is not None and not fut.done():
                fut.set_result((msg[2], msg[3]))

    def _parent_gone(self) -> None:
        for fut in self._asks.values():
            if not fut.done():
                fut.set_exception(ActionError(503, "the ingest process is gone"))
        self.gone.set()

    def health(self) -> dict[str, Any]:
        out = dict(self._health)
        web = dict(out.get("web_process") or {})
        web["health_age_s"] = round(time.monotonic() - self._health_at, 3)
        out["web_process"] = web
        return out

    async def _ask(self, sysid: int, name: str, arg) -> Any:
        if self.gone.is_set():
            raise ActionError(503, "the ingest process is gone")
        rid = next(self._ids)
        fut = self.loop.create_future()
        self._asks[rid] = fut
        try:
            self.up.send(("action", rid, sysid, name, arg))  # a few bytes: never blocks
            status, detail = await asyncio.wait_for(fut, ACTION_TIMEOUT_S)
        except OSError:
            raise ActionError(503, "the ingest process is gone") from None
        except TimeoutError:
            raise ActionError(
                504, f"the ingest process did not answer within {ACTION_TIMEOUT_S:g} s"
            ) from None
        finally:
            self._asks.pop(rid, None)
        if status is not None:
            raise ActionError(status, detail)
        return detail

    async def realign(self, sysid: int) -> str:
        return await self._ask(sysid, "realign", None)

    async def gps_outage(self, sysid: int, seconds: float) -> str:
        return await self._ask(sysid, "gps_outage", seconds)

    async def replay(self, command: str, value: float | None) -> dict:
        return await self._ask(0, "replay", (command, value))

    def close(self) -> None:
        with contextlib.suppress(ValueError, OSError):
            self.loop.remove_reader(self._fd)


def serve(down, up, sock: socket.socket, config: WebConfig) -> None:
    """The web process's whole job (spawned: its arguments come pickled)."""
    # Ctrl-C reaches the whole process group: the ingest process handles it, and we go
    # when it closes our pipe
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    asyncio.run(_serve(down, up, sock, config))


async def _serve(down, up, sock: socket.socket, config: WebConfig) -> None:
    from mavkin.outlets.web.app import create_app, web_server
    from mavkin.outlets.web.context import WebContext

    loop = asyncio.get_running_loop()
    store = VehicleStore()
    link = ParentLink(down, up, store, loop)
    ctx = WebContext(
        store=store, source=config.source, actions=link if config.actions else None,
        health=link.health, token=config.token, started=config.started, replay=config.replay,
        tiles=config.tiles,
    )  # fmt: skip
    app = create_app(ctx, cors=config.cors, hosts=config.hosts)
    server = web_server(app, ws_compression=config.ws_compression)
    sock.setblocking(False)
    web = asyncio.create_task(server.serve(sockets=[sock]))
    link.start()
    gone = asyncio.create_task(link.gone.wait())
    await asyncio.wait({web, gone}, return_when=asyncio.FIRST_COMPLETED)
    link.close()
    server.should_exit = True
    with contextlib.suppress(Exception):
        await asyncio.wait_for(web, 5.0)
    gone.cancel()

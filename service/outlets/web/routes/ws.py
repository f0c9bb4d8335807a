"""WS /ws?vehicle={sysid|all}&rate={hz}: live frames for the dashboard.

Each client has its own latest-value slot: a timer at ``rate`` (default 20 Hz,
0.1 to 60) sends the newest state of each vehicle that changed since the last
frame (a tick that finds nothing new sends at the next change instead), so a slow
client skips frames and never builds a queue, and nothing it
does reaches ingestion or the other clients. Alerts and events are never
skipped: each client keeps them in a bounded queue (overflow counted in the
next frame's ``dropped``) and they go out before the state.

Frames are JSON objects with a ``type``: ``hello`` (once), ``state`` (own,
autopilot, error, truth, position, GPS; ``t`` is vehicle time), ``status`` (at
about 1 Hz), ``alert`` (start or end), ``event`` (reboot, link, ...).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import deque
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from mavkin.outlets.web.context import WebContext
from mavkin.outlets.web.routes.vehicles import state_of
from mavkin.outlets.web.security import websocket_allowed
from mavkin.vehicle.updates import to_json
from starlette.responses import PlainTextResponse

router = APIRouter()

DEFAULT_RATE = 20.0
MIN_RATE = 0.1  # a slower tick would put the next one past any timeout (1e-9: never)
MAX_RATE = 60.0
QUEUE_MAX = 256  # alerts and events waiting for one client


class Client:
    """One websocket client's slot: what it was last sent of each vehicle, and the queued
    alerts and events."""

    def __init__(self, want: int | None) -> None:
        self.want = want
        # sysid -> the VehicleView.state_version / status_version last sent
        self.sent_state: dict[int, int] = {}
        self.sent_status: dict[int, int] = {}
        self.queue: deque[tuple[int, dict[str, Any]]] = deque(maxlen=QUEUE_MAX)
        self.dropped = 0
        self.wake = asyncio.Event()
        self._parked: list = []  # the views whose next state change wakes us

    def park(self, views: list) -> None:
        """Be woken at the next state change of any of ``views``."""
        for v in views:
            v.waiting.append(self.wake.set)
        self._parked = views

    def unpark(self) -> None:
        for v in self._parked:
            try:
                v.waiting.remove(self.wake.set)
            except ValueError:  # it woke us, and forgot us then
                pass
        self._parked = []

    def on_payload(self, sysid: int, p: dict[str, Any]) -> None:
        """An alert or event (the store tells of no state): queued, and sent at once."""
        if self.want is not None and sysid != self.want:
            return
        if len(self.queue) == QUEUE_MAX:
            self.dropped += 1
        self.queue.append((sysid, p))
        self.wake.set()


def _parse(ws: WebSocket) -> tuple[int | None, float] | str:
    vehicle = ws.query_params.get("vehicle", "all")
    rate_s = ws.query_params.get("rate", str(DEFAULT_RATE))
    want = None
    if vehicle != "all":
        # isdigit alone takes "²" (and int() then fails): ASCII digits only
        if not (vehicle.isascii() and vehicle.isdigit()) or not 0 < int(vehicle) < 256:
            return f"vehicle must be a sysid (1-255) or 'all', got {vehicle!r}"
        want = int(vehicle)
    try:
        rate = float(rate_s)
    except ValueError:
        return f"rate must be a number of Hz, got {rate_s!r}"
    if not (math.isfinite(rate) and MIN_RATE <= rate <= MAX_RATE):
        return f"rate must be {MIN_RATE:g} to {MAX_RATE:g} Hz, got {rate_s}"
    return want, rate


@router.websocket("/ws")
async def websocket(ws: WebSocket) -> None:
    ctx: WebContext = ws.app.state.ctx
    if not websocket_allowed(ws):
        await ws.send_denial_response(
            PlainTextResponse("missing or wrong token: add ?token=TOKEN", status_code=401)
        )
        return
    parsed = _parse(ws)
    if isinstance(parsed, str):
        await ws.send_denial_response(PlainTextResponse(parsed, status_code=422))
        return
    want, rate = parsed
    await ws.accept()
    client = Client(want)
    store = ctx.store
    store.listeners.append(client.on_payload)
    ctx.ws_clients += 1
    receiver = asyncio.create_task(_receive(ws))
    # a close wakes the handler at once, whatever its tick (else it waits for the tick)
    receiver.add_done_callback(lambda _: client.wake.set())
    try:
        await ws.send_text(
            to_json(
                {
                    "type": "hello",
                    "rate": rate,
                    "vehicle": want,
                    "vehicles": sorted(store.vehicles),
                    "replay": ctx.replay,
                }  # fmt: skip
            )
        )
        period = 1.0 / rate
        loop = asyncio.get_running_loop()
        next_state = loop.time()
        owed = False  # the last tick found nothing new: the next change is sent when it comes
        while not receiver.done():
            # alerts and events wake us at once; the state waits for its tick (a timer
            # handle, not wait_for, which makes a task and a future a tick), or if owed for
            # its next change (updates that come unevenly, as a web process's deltas and
            # zenoh's samples do, would otherwise miss a tick and lose a frame)
            if next_state > loop.time() and not client.wake.is_set():
                tick = loop.call_at(next_state, client.wake.set)
                if owed:
                    client.park(_views(client, store))
                try:
                    await client.wake.wait()
                finally:
                    tick.cancel()
                    client.unpark()
            client.wake.clear()
            await _send_queued(ws, client)
            now = loop.time()
            if now >= next_state:
                owed = await _send_state(ws, client, store) == 0
                next_state = next_tick(next_state, now, period)
            elif owed:
                owed = await _send_state(ws, client, store) == 0
    except (WebSocketDisconnect, RuntimeError, OSError):
        pass
    finally:
        receiver.cancel()
        store.listeners.remove(client.on_payload)
        ctx.ws_clients -= 1


def next_tick(tick: float, now: float, period: float) -> float:
    """The state tick after ``tick`` (s, loop time), sent at ``now``: on the same phase, so
    that a frame sent late by less than a period costs none (the next one comes sooner);
    the ticks more than a period late are skipped, never sent in a burst."""
    tick += period
    if tick < now:
        tick += period * math.floor((now - tick) / period)
    return tick


async def _send_queued(ws: WebSocket, client: Client) -> None:
    while client.queue:
        sysid, p = client.queue.popleft()
        kind = p.get("kind")
        frame_type = "alert" if kind == "alert" else "event"
        await ws.send_text(to_json({"type": frame_type, "sysid": sysid, **p, "kind": kind}))


def _views(client: Client, store) -> list:
    if client.want is None:
        return [store.vehicles[s] for s in sorted(store.vehicles)]
    v = store.vehicles.get(client.want)
    return [] if v is None else [v]


async def _send_state(ws: WebSocket, client: Client, store) -> int:
    """The status, then the state, of each vehicle whose newest changed since sent; returns
    the state frames sent (-1: no vehicle to send of yet)."""
    views = _views(client, store)
    if not views:
        return -1
    sent = client.sent_status
    for v in views:
        if sent.get(v.sysid) != v.status_version:
            sent[v.sysid] = v.status_version
            frame = _status_frame(v)
            if frame is not None:
                await ws.send_text(frame)
    sent = client.sent_state
    n = 0
    for v in views:
        if sent.get(v.sysid) != v.state_version:
            sent[v.sysid] = v.state_version
            # sent_host with estimate.t_host gives our own delay
            head = f'{{"type":"state","dropped":{client.dropped},"sent_host":{time.time()!r},'
            await ws.send_text(head + _state_body(v))
            n += 1
    return n


def _status_frame(v) -> str | None:
    """The status frame (every running score: the largest frame), made once per status and
    shared by every client like the state's body; None before the first status."""
    status = v.latest.get("status")
    if status is None:
        return None
    cached = v.cache.get("ws_status")
    if cached is not None and cached[0] == v.status_version:
        return cached[1]
    frame = to_json({"type": "status", "sysid": v.sysid, "online": v.online, **status})
    v.cache["ws_status"] = (v.status_version, frame)
    return frame


def _state_body(v) -> str:
    """The state frame's JSON without its opening brace, made once per vehicle update and
    shared by every client (a hundred dashboards cost one encoding, not a hundred)."""
    cached = v.cache.get("ws_state")
    if cached is not None and cached[0] == v.state_version:
        return cached[1]
    frame = state_of(v)
    frame.pop("status", None)
    body = to_json(frame)[1:]
    v.cache["ws_state"] = (v.state_version, body)
    return body


async def _receive(ws: WebSocket) -> None:
    """Read (and ignore) what the client sends, so that a close is seen at once."""
    try:
        while True:
            await ws.receive_text()
    except (WebSocketDisconnect, RuntimeError, KeyError):
        return

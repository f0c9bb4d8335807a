"""The HTTP and websocket outlets as their options make them: a token, a refused address, a
busy port, and the websocket's ticks on a busy loop, each on a service of its own or on the
outlet's parts alone."""

import itertools
import json
import subprocess
import sys
import time

import httpx
import pytest

from .conftest import require
from .live import ROOT, Mavkin, free_port, listening, ws_connect, ws_errors

require("websockets")
WS_ERRORS = ws_errors()


def test_state_ticks_keep_their_phase_on_a_busy_loop():
    """A loop that now and then sends a frame late (by up to 1.4 periods here) still gives
    20 Hz: a late tick is made up at once, ticks more than a period late are skipped."""
    from mavkin.outlets.web.routes.ws import next_tick

    p = 0.05
    assert next_tick(1.0, 1.0, p) == pytest.approx(1.05)  # on time
    assert next_tick(1.0, 1.04, p) == pytest.approx(1.05)  # late, within a period
    assert next_tick(1.0, 1.13, p) == pytest.approx(1.10)  # 1.05 skipped, 1.10 due at once
    lateness = itertools.cycle([0.0, 0.07, 0.0, 0.02])  # s, of the loop's turn at each tick
    tick = now = 0.0
    sent = []
    while now <= 10.0:
        now = max(tick, now) + next(lateness)  # the loop's turn: never before the tick
        sent.append(now)
        tick = next_tick(tick, now, p)
    assert len(sent) == pytest.approx(200, abs=2)  # 20 Hz over 10 s (re-phasing gave 15)
    gaps = [b - a for a, b in itertools.pairwise(sent)]
    assert min(gaps) >= 0.0 and max(gaps) <= 2.5 * p  # no burst, no long gap


def test_updates_that_come_in_pairs_still_give_every_client_its_rate():
    """A vehicle's state changing twice in 2 ms every 100 ms (as a web process's deltas or
    zenoh's samples can come: unevenly) at 20 changes a second: a tick that finds nothing
    new sends at the next change, so every client still gets 20 frames a second, whatever
    its phase (a tick that simply passed would give 10 to most). A real uvicorn on a free
    port, the store fed on its loop, three clients connected at different phases."""
    import asyncio

    from mavkin.outlets.web.app import create_app, web_server
    from mavkin.outlets.web.context import WebContext
    from mavkin.vehicle.updates import EstimateUpdate
    from mavkin.view.store import VehicleStore
    from websockets.asyncio.client import connect as aconnect

    async def main():
        store = VehicleStore()
        server = web_server(create_app(WebContext(store=store, source="test")))
        sock, port = listening()
        web = asyncio.create_task(server.serve(sockets=[sock]))
        t = [0.0]

        async def feed():
            while True:
                for _ in range(2):
                    t[0] += 0.05
                    store.apply(1, EstimateUpdate(t[0], time.time()).payload())
                    await asyncio.sleep(0.002)
                await asyncio.sleep(0.098)

        feeder = asyncio.create_task(feed())

        async def client(delay: float) -> float:
            await asyncio.sleep(delay)  # a phase of its own
            url = f"ws://127.0.0.1:{port}/ws?vehicle=1&rate=20"
            async with aconnect(url, proxy=None, open_timeout=10) as ws:
                assert json.loads(await ws.recv())["type"] == "hello"
                start = time.monotonic() + 0.5  # settled
                n = 0
                while time.monotonic() < start + 3.0:
                    frame = json.loads(await asyncio.wait_for(ws.recv(), 2.0))
                    if frame["type"] == "state" and time.monotonic() >= start:
                        n += 1
                return n / 3.0

        try:
            return await asyncio.gather(*(client(d) for d in (0.0, 0.017, 0.033)))
        finally:
            feeder.cancel()
            server.should_exit = True
            await asyncio.wait_for(web, 10)
            sock.close()

    rates = asyncio.run(main())
    assert all(17.0 <= r <= 21.0 for r in rates), rates


def test_with_a_token_rest_and_websocket_answer_401_without_it():
    token = "s3cret-token"
    with Mavkin("run", "sim", "--no-zenoh", "--token", token) as m:
        m.wait_up(headers={"Authorization": f"Bearer {token}"})
        assert httpx.get(m.url + "/api/health").status_code == 401
        assert (
            httpx.get(m.url + "/api/health", headers={"Authorization": "Bearer wrong"}).status_code
            == 401
        )
        # the token in the wrong place (a query parameter on REST) is not accepted
        assert httpx.get(m.url + "/api/health", params={"token": token}).status_code == 401
        assert httpx.get(m.url + "/api/vehicles/1/state").status_code == 401
        assert httpx.post(m.url + "/api/vehicles/1/realign", json={}).status_code == 401
        assert httpx.get(m.url + "/").status_code == 200  # the page holds no data
        with pytest.raises(WS_ERRORS) as info:
            ws_connect(f"ws://127.0.0.1:{m.port}/ws?vehicle=all").close()
        assert "401" in str(info.value)
        with pytest.raises(WS_ERRORS):
            ws_connect(f"ws://127.0.0.1:{m.port}/ws?token=nope").close()
        with ws_connect(f"ws://127.0.0.1:{m.port}/ws?token={token}") as ws:
            assert json.loads(ws.recv(timeout=5))["type"] == "hello"


def test_a_non_loopback_http_without_a_token_refuses_to_start():
    res = subprocess.run(
        [sys.executable, "-m", "mavkin", "run", "sim", "--no-zenoh", "--http", f"0.0.0.0:{free_port()}"],
        cwd=ROOT, capture_output=True, text=True, timeout=60, env={"PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert res.returncode == 2
    assert "--token" in res.stderr and "--insecure" in res.stderr and "Traceback" not in res.stderr


def test_a_busy_http_port_is_a_clear_error():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = s.getsockname()[1]
    try:
        res = subprocess.run(
            [sys.executable, "-m", "mavkin", "run", "sim", "--no-zenoh", "--http", f"127.0.0.1:{port}"],
            cwd=ROOT, capture_output=True, text=True, timeout=60,
        )  # fmt: skip
    finally:
        s.close()
    assert res.returncode == 2 and f"cannot serve HTTP on 127.0.0.1:{port}" in res.stderr
    assert "Traceback" not in res.stderr

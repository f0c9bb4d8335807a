"""One client address holds at most 16 HTTP requests at once; more are refused at once."""

import asyncio

from mavkin.counting import BoundedCounter
from mavkin.outlets.web.limits import PER_CLIENT, ClientLimit


def test_a_client_past_its_share_is_refused_at_once_and_others_are_not():
    release = asyncio.Event()
    entered = []

    async def slow_app(scope, receive, send):
        entered.append(scope["client"][0])
        await release.wait()
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})

    refused = BoundedCounter()
    limit = ClientLimit(slow_app, refused=refused)

    async def call(client: str, kind: str = "http") -> int:
        sent = []

        async def send(msg):
            sent.append(msg)

        scope = {"type": kind, "client": (client, 1234), "path": "/api/health"}
        await limit(scope, None, send)
        return sent[0]["status"] if sent else 0

    async def main():
        greedy = [asyncio.ensure_future(call("10.0.0.1")) for _ in range(PER_CLIENT + 4)]
        other = asyncio.ensure_future(call("10.0.0.2"))
        ws = [asyncio.ensure_future(call("10.0.0.1", "websocket")) for _ in range(3)]
        for _ in range(5):
            await asyncio.sleep(0)
        refused_now = [t.result() for t in greedy if t.done()]
        assert refused_now == [429] * 4  # answered at once, before any slow answer
        assert entered.count("10.0.0.1") == PER_CLIENT + 3  # the 16, and the websockets
        assert "10.0.0.2" in entered
        release.set()
        codes = [await t for t in greedy]
        await other
        await asyncio.gather(*ws)
        assert codes.count(200) == PER_CLIENT and codes.count(429) == 4
        assert limit.in_flight == {}  # every slot given back
        assert await call("10.0.0.1") == 200  # and usable again

    asyncio.run(main())
    assert dict(refused) == {"10.0.0.1": 4}

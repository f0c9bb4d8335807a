"""``mavkin run --web-process``: the web outlet in a child process, fed from the ingest
process's store. What the API answers is tested in test_api (every test there runs with and
without it); here, the two processes' lives: a child that dies is started again with the
whole picture, a child never outlives the ingest process, actions' answers (refusals too)
come back over the pipe."""

import asyncio
import multiprocessing
import os
import signal
import socket
import time

import httpx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mavkin.outlets.web.context import ActionError
from mavkin.outlets.web.process import WebConfig, WebProcess
from mavkin.vehicle.updates import EstimateUpdate
from mavkin.view.store import VehicleStore

from .live import Mavkin, listening, try_json, wait_for


def _gone(pid: int) -> bool:
    """The process has exited (reaped, or a zombie nobody reaps in a container)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_a_web_process_that_dies_is_started_again_with_the_whole_picture():
    with Mavkin("run", "sim", "--no-zenoh", "--web-process") as m:
        m.wait_up()
        h = wait_for(lambda: (h := m.api("/api/health"))["vehicles"] and h, what="a vehicle")
        web = h["web_process"]
        assert web["pid"] not in (None, m.proc.pid) and web["restarts"] == 0
        assert 0 <= web["health_age_s"] < 1.0
        wait_for(lambda: len(m.api("/api/vehicles/1/history?seconds=600")["t"]) > 150)
        first_t = m.api("/api/vehicles/1/history?seconds=600")["t"][0]
        frames = h["ingest"]["framing"]["frames"]
        os.kill(web["pid"], signal.SIGKILL)

        def back():
            h = try_json(m.url + "/api/health")
            return h if h and h["web_process"]["restarts"] == 1 else None

        h = wait_for(back, 20, what="the web process started again")
        assert h["web_process"]["pid"] != web["pid"]
        # ingestion went on meanwhile, and the new process has the history from the start
        assert h["ingest"]["framing"]["frames"] > frames
        assert m.api("/api/vehicles/1/history?seconds=600")["t"][0] == first_t
        assert m.api("/api/vehicles/1/state")["estimate"] is not None
        assert m.stop() == 0
        assert "the web process exited" in m.stderr
        wait_for(lambda: _gone(h["web_process"]["pid"]), 10, what="the web process to exit")


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_the_web_process_never_outlives_the_ingest_process(how):
    m = Mavkin("run", "sim", "--no-zenoh", "--web-process").wait_up()
    pid = wait_for(lambda: m.api("/api/health")["web_process"]["pid"])
    if how == "SIGTERM":
        assert m.stop() == 0
    else:  # no clean-up at all: the child sees its pipe close
        m.proc.kill()
        m.proc.wait(10)
    wait_for(lambda: _gone(pid), 15, what=f"the web process to exit after the parent's {how}")
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", m.port), timeout=1).close()


class _Actions:
    """Actions as the ingest process holds them: one refuses, one answers."""

    def __init__(self) -> None:
        self.calls = []

    async def realign(self, sysid: int) -> str:
        self.calls.append(("realign", sysid))
        raise ActionError(409, f"vehicle {sysid} is not flying")

    async def gps_outage(self, sysid: int, seconds: float) -> str:
        self.calls.append(("gps_outage", sysid, seconds))
        return f"vehicle {sysid}: GPS hidden for {seconds:g} s"


def test_actions_and_their_refusals_cross_to_the_ingest_process_and_back():
    async def main():
        store = VehicleStore()
        store.apply(7, EstimateUpdate(1.0, time.time()).payload())
        sock, port = listening()
        actions = _Actions()
        proc = WebProcess(
            store, sock, WebConfig(source="test"), actions=actions, health=dict, say=print
        )
        proc.start()
        feeder = asyncio.create_task(proc.run())
        try:
            async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=5) as c:
                deadline = time.monotonic() + 30
                while True:  # the child imports and serves; the first delta brings vehicle 7
                    try:
                        if (await c.get("/api/vehicles")).json():
                            break
                    except httpx.TransportError:
                        pass
                    assert time.monotonic() < deadline, "the web process did not serve"
                    await asyncio.sleep(0.1)
                r = await c.post("/api/vehicles/7/realign", json={})
                assert r.status_code == 409 and "not flying" in r.json()["detail"]
                r = await c.post("/api/vehicles/7/gps-outage?seconds=12", json={})
                assert r.status_code == 200
                assert r.json()["detail"] == "vehicle 7: GPS hidden for 12 s"
                # a vehicle the mirror has not got is refused there, never asked for
                assert (await c.post("/api/vehicles/8/realign", json={})).status_code == 404
            assert actions.calls == [("realign", 7), ("gps_outage", 7, 12.0)]
            pid = proc.pid
        finally:
            feeder.cancel()
            proc.close()
            sock.close()
        assert _gone(pid)

    asyncio.run(main())


class _Unstartable(WebConfig):
    """A config the child cannot take (it fails as it unpickles its arguments)."""

    def __setstate__(self, state):
        raise RuntimeError("this web process cannot start")


def test_a_web_process_that_cannot_stay_up_is_started_less_and_less_often():
    async def main():
        sock, _ = listening()
        said = []
        proc = WebProcess(
            VehicleStore(), sock, _Unstartable(source="test"), actions=None,
            health=lambda: {}, say=lambda text: said.append((time.monotonic(), text)),
        )  # fmt: skip
        proc.start()
        feeder = asyncio.create_task(proc.run())
        try:
            deadline = time.monotonic() + 30
            while proc.restarts < 3:
                assert time.monotonic() < deadline, said
                await asyncio.sleep(0.05)
        finally:
            feeder.cancel()
            proc.close()
            sock.close()
        times = [t for t, text in said if "the web process exited (code 1)" in text]
        assert len(times) == 3, said
        gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
        assert 1.8 < gaps[0] < gaps[1] and gaps[1] > 3.8, gaps  # 2 s, then 4 s

    asyncio.run(main())


def test_a_stopped_web_process_costs_nothing_and_shows_the_newest_state_after():
    """SIGSTOP the web process while the store keeps changing: at most IN_FLIGHT deltas go
    out unapplied, the rest of the ticks are coalesced (nothing queues: what waits for the
    pipe stays under one delta), and once it runs again it shows the newest state."""
    from mavkin.outlets.web.process import IN_FLIGHT

    async def main():
        store = VehicleStore()
        sock, port = listening()
        proc = WebProcess(
            store, sock, WebConfig(source="test"), actions=None, health=dict, say=print
        )
        proc.start()
        feeder = asyncio.create_task(proc.run())
        t = 0.0

        async def fly(seconds: float) -> None:
            nonlocal t
            for _ in range(int(seconds * 50)):
                t += 0.02
                for sysid in range(1, 51):  # 50 vehicles: deltas of some size
                    store.apply(sysid, EstimateUpdate(t, time.time()).payload())
                await asyncio.sleep(0.02)

        async def shown(c) -> float | None:
            try:
                r = await c.get("/api/vehicles/50/state")
            except httpx.TransportError:
                return None
            return r.json()["t"] if r.status_code == 200 else None

        try:
            async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=5) as c:
                deadline = time.monotonic() + 30
                while await shown(c) is None:
                    assert time.monotonic() < deadline, "the web process did not serve"
                    await fly(0.1)
                os.kill(proc.pid, signal.SIGSTOP)
                try:
                    await fly(0.2)  # what was already under way lands
                    deltas, coalesced = proc.deltas, proc.coalesced
                    await fly(2.0)
                    assert proc.deltas <= deltas + IN_FLIGHT
                    assert proc.coalesced > coalesced + 50  # about 60 ticks a second passed
                    assert len(proc._out._buf) < 200_000  # never more than a delta waiting
                finally:
                    os.kill(proc.pid, signal.SIGCONT)
                newest = t
                deadline = time.monotonic() + 10
                while (await shown(c)) != newest:
                    assert time.monotonic() < deadline, (await shown(c), newest)
                    await asyncio.sleep(0.05)
        finally:
            feeder.cancel()
            proc.close()
            sock.close()

    asyncio.run(main())


@settings(max_examples=40, deadline=None)
@given(
    sizes=st.lists(st.integers(0, 3_000_000), min_size=1, max_size=4),
    cuts=st.lists(st.integers(1, 1 << 18), min_size=1, max_size=8),
)
def test_messages_cross_a_pipe_whole_and_in_order_however_the_reads_cut_them(sizes, cuts):
    """What the writer could not write at once (a message of up to 3 MB through a pipe of
    1 MB) it writes as the pipe drains, without blocking its loop; the reader rebuilds
    every message from reads cut anywhere."""
    import itertools

    from mavkin.outlets.web.pipe import FrameReader, PipeWriter

    async def main():
        loop = asyncio.get_running_loop()
        r, w = multiprocessing.Pipe(duplex=False)
        out = PipeWriter(w, loop)
        sent = [("delta", k, b"x" * n) for k, n in enumerate(sizes)]
        for msg in sent:
            out.send(msg)  # returns at once, whatever the pipe takes
        os.set_blocking(r.fileno(), False)
        frames, got, cut = FrameReader(), [], itertools.cycle(cuts)
        deadline = time.monotonic() + 30
        while len(got) < len(sent):
            assert time.monotonic() < deadline, (len(got), len(sent))
            try:
                got += frames.feed(os.read(r.fileno(), next(cut)))
            except BlockingIOError:
                await asyncio.sleep(0)  # the writer's turn: it writes as the pipe drains
        assert got == sent and not out.busy
        out.close()
        r.close()

    asyncio.run(main())

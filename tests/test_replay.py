"""A replayed log's controls: pause, resume, speed, seek forward and back, on a real
Session and the simulator's tlog, then through the HTTP API of the running service."""

import asyncio
import time

import httpx
import pytest
from mavkin.replay import ReplayControl, ReplayError
from mavkin.session import Session
from mavkin.sources import open_source
from mavkin.vehicle.updates import ForgottenUpdate

from .live import Mavkin, wait_for


async def _until(cond, timeout: float = 30.0, what: str = "condition") -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        await asyncio.sleep(0.02)


def test_commands_are_checked_and_say_what_to_give():
    c = ReplayControl(1.0)
    for name, value, says in (
        ("speed", -1.0, "speed must be 0"),
        ("speed", 1000.0, "to 100"),
        ("speed", None, "speed must be"),
        ("seek", 1.5, "from 0 to 1"),
        ("seek", None, "from 0 to 1"),
        ("seek_t", -1.0, "vehicle time"),
        ("seek_t", float("nan"), "vehicle time"),
        ("jump", None, "pause, resume, speed, seek"),
    ):
        with pytest.raises(ReplayError, match=says):
            c.command(name, value)
    assert c.report() == {"speed": 1.0, "paused": False, "position": 0.0, "t": None,
                          "seeking": None, "seeking_t": None, "rewinds": 0, "ended": False,
                          "error": None}  # fmt: skip
    assert c.command("speed", 0)["speed"] == 0.0 and c.command("pause")["paused"] is True
    # a seek back halts the pump (the log is read again); forward is run to, fast
    c.position = 0.5
    assert c.command("seek", 0.7)["seeking"] == 0.7 and not c.rewind_wanted
    assert c.command("seek", 0.2)["seeking"] == 0.2 and c.rewind_wanted
    c.end()
    assert c.command("seek", 1.0)["seeking"] is None  # past the end: nothing to run


def test_a_replay_seeks_forward_and_back_pauses_and_resumes(square_log):
    """Paced at 1x, a 120 s log: a seek to half way runs there at once (every sample
    through the pipelines); a pause holds it; a seek back drops the vehicle (a
    "rewind" forgotten update), reads the log again and runs to the position sought,
    paused still; resumed as fast as it reads, it ends with the whole log's time."""

    async def main():
        session = Session()
        gone = []
        session.hub.subscribe(
            lambda sysid, u: gone.append(u.reason) if isinstance(u, ForgottenUpdate) else None
        )
        control = ReplayControl(1.0)
        stop = asyncio.Event()
        reads = []

        def reopen():
            reads.append(1)
            return open_source(square_log)

        task = asyncio.create_task(session.replay(open_source(square_log), reopen, control, stop))
        await _until(lambda: control.t is not None, what="the first samples")
        t0 = time.monotonic()
        control.command("seek", 0.5)
        await _until(lambda: control.target is None, what="half way")
        took = time.monotonic() - t0
        assert 0.5 <= control.position < 0.56 and 55 < control.t < 68, control.report()
        assert took < 30  # not 60 s paced: run as fast as it reads
        first = session.hub.vehicles[1]
        frames = session.ingestor.framer.stats.frames

        control.command("pause")
        t_paused = control.t
        await asyncio.sleep(1.0)  # nothing to wait for: a pause is nothing happening
        assert control.t - t_paused < 0.1 and not task.done()

        control.command("seek", 0.2)
        await _until(lambda: control.rewinds == 1 and control.target is None, what="back")
        assert 0.2 <= control.position < 0.26 and 22 < control.t < 33, control.report()
        assert gone == ["rewind"] and reads == [1]
        again = session.hub.vehicles[1]
        assert again is not first  # the pipeline started afresh
        assert abs(again.imu.t - control.t) < 1.0
        assert session.ingestor.framer.stats.frames < frames  # counts started again too
        assert control.paused
        t_paused = control.t
        await asyncio.sleep(0.5)
        assert control.t - t_paused < 0.1

        control.command("speed", 0)
        control.command("resume")
        await _until(lambda: control.ended, what="the end of the log")
        assert control.position == 1.0 and control.t > 119
        assert not task.done()  # the last state stays served until the stop
        stop.set()
        await asyncio.wait_for(task, 10)

    asyncio.run(main())


@pytest.mark.parametrize("web", [[], ["--web-process"]], ids=["one process", "web process"])
def test_the_service_is_controlled_over_http(square_log, web):
    """``mavkin run LOG``: GET and POST /api/replay pause it, seek it forward and back
    (the history then is the new replay's only, nothing listed forgotten), and a bad
    command or value is a 422 that says what to give."""
    with Mavkin("run", square_log, "--no-zenoh", *web) as mk:
        mk.wait_up()
        url = mk.url + "/api/replay"
        wait_for(lambda: (mk.api("/api/replay") or {}).get("t"), 20, what="the replay")

        def post(**body):
            return httpx.post(url, json=body, timeout=10)

        assert post(action="seek", position=0.5).status_code == 200
        wait_for(lambda: mk.api("/api/replay")["seeking"] is None, 30, what="half way")
        st = post(action="pause").json()
        assert st["paused"] and st["position"] >= 0.5 and st["t"] > 55, st
        # health says so too (with --web-process, once its mirrored copy comes, about 1 Hz)
        wait_for(lambda: mk.api("/api/health")["replay"]["paused"] is True, 5,
                 what="health's replay paused")  # fmt: skip

        assert post(action="seek", position=0.1).status_code == 200
        wait_for(lambda: mk.api("/api/replay")["rewinds"] == 1
                 and mk.api("/api/replay")["seeking"] is None, 30, what="back")  # fmt: skip
        st = mk.api("/api/replay")
        assert 0.1 <= st["position"] < 0.16 and st["paused"], st
        hist = mk.api("/api/vehicles/1/history?seconds=600")
        assert hist["t"] and hist["t"][-1] < st["t"] + 1 and hist["t"][-1] < 20, hist["t"][-3:]
        assert mk.api("/api/vehicles/forgotten") == []

        # by vehicle time, as the design's {"action": "seek", "t": S}: forward, then back
        assert post(action="seek", t=80.0).status_code == 200
        wait_for(lambda: mk.api("/api/replay")["seeking_t"] is None, 30, what="t = 80 s")
        assert 80.0 <= mk.api("/api/replay")["t"] < 81.0
        assert post(action="seek", t=40.0).status_code == 200
        wait_for(lambda: mk.api("/api/replay")["rewinds"] == 2
                 and mk.api("/api/replay")["seeking_t"] is None, 30, what="t = 40 s")  # fmt: skip
        assert 40.0 <= mk.api("/api/replay")["t"] < 41.0

        bad = post(speed=500)
        assert bad.status_code == 422 and "less than or equal to 100" in bad.text, bad.text
        assert post(action="jump").status_code == 422
        assert post(action="seek").status_code == 422  # neither t nor position
        assert post(action="seek", t=-1.0).status_code == 422
        assert post(action="seek", t=1.0, position=0.5).status_code == 422  # which?
        assert post().json() == mk.api("/api/replay")  # nothing asked: the state
        st = post(action="resume", speed=2).json()
        assert not st["paused"] and st["speed"] == 2.0
        wait_for(lambda: mk.api("/api/replay")["t"] > st["t"] + 0.5, 10, what="playing again")

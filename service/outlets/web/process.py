"""The web API and dashboard in a child process (``mavkin run --web-process``).

Beside a hundred vehicles, a hundred dashboards' websocket frames (every client's own
sends, 20 a second each) compete with ingestion for one interpreter. With
``--web-process`` the ingest process keeps its store and its outlets, and a child process
serves the HTTP socket from a mirror of that store (:mod:`mavkin.view.mirror`), fed a
delta ``MIRROR_HZ`` times a second over a pipe; the dashboard's actions come back over a
second pipe, and ``/api/health``'s counts ride on the deltas (at most ``HEALTH_EVERY_S``
old; ``web_process.health_age_s`` says how old).

Ingestion never waits for the child: the loop writes to a non-blocking pipe, and while
the pipe has not yet taken one delta, or the child has not yet applied ``IN_FLIGHT``, the
next is not made (the one after carries both: the latest values are coalesced, alerts and
events queued). If the child exits it is
started again, at once and then less and less often while it keeps dying, with the whole
picture (the history in instalments of ``ROWS_PER_DELTA``). If the ingest process goes,
the child sees its pipe close and exits.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import socket
import time
from collections.abc import Callable
from typing import Any

from mavkin.outlets.web.child import WebConfig, serve
from mavkin.outlets.web.context import ActionError, Actions
from mavkin.outlets.web.pipe import PipeWriter
from mavkin.outlets.web.routes.ws import next_tick
from mavkin.view.mirror import StoreMirror
from mavkin.view.store import VehicleStore

__all__ = ["WebConfig", "WebProcess"]

MIRROR_HZ = 60.0  # deltas a second at most: the websocket's own highest rate
HEALTH_EVERY_S = 0.1
RESTART_EVERY_S = 1.0  # doubled, to 30 s, while the child dies within STEADY_S of a start
STEADY_S = 10.0
# deltas sent and not yet applied: the next waits (and carries the changes since) rather
# than queue behind them, so the web process shows the newest state, never a backlog
IN_FLIGHT = 2


class WebProcess:
    """The ingest process's side: starts the child on ``sock`` (bound and listening),
    feeds it ``store``'s deltas, answers its actions with ``actions`` and gives it
    ``health()``'s counts; ``say`` tells the user of restarts (the command's own voice). :meth:`run` on the loop that writes the store; :meth:`close`
    at the end."""

    def __init__(
        self,
        store: VehicleStore,
        sock: socket.socket,
        config: WebConfig,
        *,
        actions: Actions | None,
        health: Callable[[], dict[str, Any]],
        say: Callable[[str], None],
    ) -> None:
        self.store = store
        self.sock = sock
        self.config = config
        self.actions = actions
        self.health = health
        self.say = say
        self.restarts = 0
        self.deltas = 0
        self.coalesced = 0  # ticks passed over while the child was still being sent one
        self._mp = multiprocessing.get_context("spawn")  # no fork of a threaded process
        self._proc = None
        self._out: PipeWriter | None = None
        self._up = None
        self._mirror: StoreMirror | None = None
        self._tasks: set[asyncio.Task] = set()
        self._dropped_before = 0
        self._bytes_before = 0
        self._unacked = 0  # deltas sent and not yet applied by the child
        self._closed = False

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def start(self) -> None:
        down_r, down_w = self._mp.Pipe(duplex=False)
        up_r, up_w = self._mp.Pipe(duplex=False)
        proc = self._mp.Process(
            target=serve, args=(down_r, up_w, self.sock, self.config), name="mavkin-web",
            daemon=True,  # never outlives us, whatever the exit
        )  # fmt: skip
        try:
            proc.start()
        except BaseException:
            for end in (down_r, down_w, up_r, up_w):
                end.close()
            raise
        finally:
            down_r.close()  # the child's ends: the child has its own copies
            up_w.close()
        self._proc = proc
        self._mirror = StoreMirror(self.store)
        self._out = PipeWriter(down_w, asyncio.get_running_loop())
        self._unacked = 0
        self._up = up_r
        asyncio.get_running_loop().add_reader(up_r.fileno(), self._on_request)

    def _stop_child(self, graceful: bool = True) -> None:
        """Close the pipes and wait for the child: it exits on its own (``graceful``, at
        the end: it closes its connections first) or is killed (before a restart: it
        is already gone, or broke its pipe)."""
        loop = asyncio.get_running_loop()
        if self._proc is None:
            return
        if self._up is not None:
            loop.remove_reader(self._up.fileno())
            self._up.close()
            self._up = None
        if self._out is not None:
            self._bytes_before += self._out.bytes
            self._out.close()  # the child sees its pipe close and exits
            self._out = None
        if self._mirror is not None:
            self._dropped_before += self._mirror.dropped_payloads
            self._mirror.close()
            self._mirror = None
        # a child that broke its pipe is most often exiting already: a moment for that,
        # then it is killed (nothing of it is worth waiting for)
        self._proc.join(5.0 if graceful else 0.5)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(1.0)

    async def run(self) -> None:
        """Deltas to the child until cancelled; the child started again if it exits."""
        period = 1.0 / MIRROR_HZ
        next_health = 0.0
        started = next_start = time.monotonic()
        wait = RESTART_EVERY_S
        loop = asyncio.get_running_loop()
        tick = loop.time()
        while True:
            # on a fixed phase: a sleep of a period after each delta would add every late
            # turn of the loop (ingestion's bursts take 20 ms turns) to the next gap, and
            # make 40 deltas a second of the 60
            tick = next_tick(tick, loop.time(), period)
            await asyncio.sleep(tick - loop.time())
            if self._proc is None or not self._proc.is_alive() or self._out.broken:
                now = time.monotonic()
                if now < next_start:
                    continue
                proc = self._proc
                self._stop_child(graceful=False)
                # after the stop: a child that broke its pipe may not have been reaped yet
                code = proc.exitcode if proc is not None else None
                # a child that cannot stay up is started less and less often (and said so)
                wait = RESTART_EVERY_S if now - started > STEADY_S else min(2 * wait, 30.0)
                next_start = now + wait
                self.restarts += 1
                self.say(f"the web process exited (code {code}): starting it again")
                try:
                    self.start()
                except OSError as exc:
                    self._proc = None
                    self.say(f"cannot start the web process: {exc} (trying again in {wait:g} s)")
                started = now
                next_health = 0.0
                continue
            if self._out.busy or self._unacked >= IN_FLIGHT:
                self.coalesced += 1  # the next delta carries this tick's changes too
                continue
            delta = self._mirror.delta()
            now = time.monotonic()
            health = None
            if now >= next_health:
                health = self.health()
                next_health = now + HEALTH_EVERY_S
            if delta.vehicles or delta.payloads or health is not None:
                self._out.send(("delta", delta, health))
                self._unacked += 1
                self.deltas += 1

    def _on_request(self) -> None:
        try:
            while self._up.poll():
                msg = self._up.recv()
                if msg[0] == "ack":
                    self._unacked -= 1
                elif msg[0] == "action":
                    task = asyncio.ensure_future(self._act(self._out, *msg[1:]))
                    self._tasks.add(task)
                    task.add_done_callback(self._tasks.discard)
        except (EOFError, OSError):  # the child is gone: run() starts it again
            asyncio.get_running_loop().remove_reader(self._up.fileno())

    async def _act(self, writer: PipeWriter, rid: int, sysid: int, name: str, arg) -> None:
        try:
            if self.actions is None:
                raise ActionError(409, "this service only views vehicles")
            if name == "realign":
                detail = await self.actions.realign(sysid)
            elif name == "replay":
                detail = await self.actions.replay(*arg)
            else:
                detail = await self.actions.gps_outage(sysid, arg)
            writer.send(("answer", rid, None, detail))
        except ActionError as exc:
            writer.send(("answer", rid, exc.status, str(exc)))
        except Exception as exc:  # an action's bug must not stop the service
            writer.send(("answer", rid, 500, f"the action failed: {exc}"))

    def stats(self) -> dict[str, Any]:
        dropped = self._dropped_before + (self._mirror.dropped_payloads if self._mirror else 0)
        return {
            "pid": self.pid, "restarts": self.restarts, "deltas": self.deltas,
            "coalesced": self.coalesced, "dropped_payloads": dropped,
            "bytes": self._bytes_before + (self._out.bytes if self._out else 0),
        }  # fmt: skip

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for task in self._tasks:
            task.cancel()
        self._stop_child()

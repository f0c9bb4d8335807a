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
import contextlib
import fcntl
import itertools
import multiprocessing
import os
import pickle
import signal
import socket
import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mavkin.outlets.web.context import ActionError, Actions
from mavkin.outlets.web.routes.ws import next_tick
from mavkin.view.mirror import StoreMirror, apply_delta
from mavkin.view.store import VehicleStore

MIRROR_HZ = 60.0  # deltas a second at most: the websocket's own highest rate
HEALTH_EVERY_S = 0.1
RESTART_EVERY_S = 1.0  # doubled, to 30 s, while the child dies within STEADY_S of a start
STEADY_S = 10.0
ACTION_TIMEOUT_S = 10.0
# deltas sent and not yet applied: the next waits (and carries the changes since) rather
# than queue behind them, so the web process shows the newest state, never a backlog
IN_FLIGHT = 2
PIPE_BYTES = 1 << 20  # room for a delta or two of a hundred vehicles (about 65 kB each)


@dataclass
class WebConfig:
    """What the child serves with (pickled to it)."""

    source: str
    token: str | None = None
    cors: list[str] = field(default_factory=list)
    ws_compression: bool = True
    started: float = field(default_factory=time.time)
    actions: bool = True  # whether the ingest process takes the dashboard's actions


def _say(text: str) -> None:
    print(f"mavkin: {text}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------- the ingest process


class _PipeOut:
    """Messages to the child, written from the loop without ever blocking it: the pipe is
    non-blocking, and what it does not take at once is kept and written as it drains
    (``loop.add_writer``). Frames as ``multiprocessing.Connection`` reads them (a 4-byte
    length, then the pickle), so the child reads with ``recv()``. A thread would do the
    same but wait for the interpreter at every write, several times a delta on a busy
    loop."""

    def __init__(self, conn, loop: asyncio.AbstractEventLoop) -> None:
        self.conn = conn
        self.fd = conn.fileno()
        os.set_blocking(self.fd, False)
        with contextlib.suppress(AttributeError, OSError):  # Linux only; a default is fine
            fcntl.fcntl(self.fd, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        self.loop = loop
        self._buf = bytearray()
        self._watching = False
        self.broken = False
        self.bytes = 0  # handed to the pipe so far

    @property
    def busy(self) -> bool:
        """Something is still waiting for the pipe to take it."""
        return bool(self._buf)

    def send(self, msg: tuple) -> None:
        if self.broken:
            return
        data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
        self.bytes += 4 + len(data)
        self._buf += struct.pack("!i", len(data))
        self._buf += data
        self._write()

    def _write(self) -> None:
        try:
            n = os.write(self.fd, self._buf)
        except BlockingIOError:
            n = 0
        except OSError:  # the child is gone (it is started again)
            self.broken = True
            self._buf.clear()
            n = 0
        if n:
            del self._buf[:n]
        self._watch(bool(self._buf))

    def _watch(self, want: bool) -> None:
        if want != self._watching:
            if want:
                self.loop.add_writer(self.fd, self._write)
            else:
                self.loop.remove_writer(self.fd)
            self._watching = want

    def close(self) -> None:
        """Close the pipe (the child then exits); what it had not taken is dropped."""
        self._watch(False)
        self._buf.clear()
        with contextlib.suppress(OSError):
            self.conn.close()


class WebProcess:
    """The ingest process's side: starts the child on ``sock`` (bound and listening),
    feeds it ``store``'s deltas, answers its actions with ``actions`` and gives it
    ``health()``'s counts. :meth:`run` on the loop that writes the store; :meth:`close`
    at the end."""

    def __init__(
        self,
        store: VehicleStore,
        sock: socket.socket,
        config: WebConfig,
        *,
        actions: Actions | None,
        health: Callable[[], dict[str, Any]],
        say: Callable[[str], None] = _say,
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
        self._out: _PipeOut | None = None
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
        self._out = _PipeOut(down_w, asyncio.get_running_loop())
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

    async def _act(self, writer: _PipeOut, rid: int, sysid: int, name: str, arg) -> None:
        try:
            if self.actions is None:
                raise ActionError(409, "this service only views vehicles")
            if name == "realign":
                detail = await self.actions.realign(sysid)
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


# ---------------------------------------------------------------- the web process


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
        self._buf = bytearray()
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
        buf = self._buf
        while True:
            try:
                data = os.read(self._fd, self.READ_BYTES)
            except BlockingIOError:
                break
            except OSError:
                data = b""
            if not data:  # the ingest process closed its end, or is gone
                self.close()
                self._parent_gone()
                return
            buf += data
            if len(data) < self.READ_BYTES:
                break
        while len(buf) >= 4:
            (size,) = struct.unpack_from("!i", buf)
            if len(buf) < 4 + size:
                break
            msg = pickle.loads(buf[4 : 4 + size])
            del buf[: 4 + size]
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

    async def _ask(self, sysid: int, name: str, arg) -> str:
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
        health=link.health, token=config.token, started=config.started,
    )  # fmt: skip
    server = web_server(create_app(ctx, cors=config.cors), ws_compression=config.ws_compression)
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

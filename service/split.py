"""A log read and ingested in a second process, its events estimated in this one.

``analyze`` of one log is two halves of about the same weight: reading, framing,
decoding and checking the log (the :class:`~mavkin.ingest.Ingestor`), and our
estimators and comparisons (the hub's pipelines). :func:`run_split` runs the first in
a child process and the second here, so that a log takes the time of its larger half
on two cores instead of both. The events cross a pipe in batches, as plain tuples
(cheaper both ways than pickling the dataclasses), in the order
ingestion made them: the pipelines see exactly what :func:`~mavkin.runner.run_sync`
would have given them, and the analysis is the same to the bit (tests/test_split.py).

The pipe is the bound on memory: the child waits while a few batches are unread. At
the end the child sends its Ingestor (counters, clocks, link statistics) and what the
source says of itself; :func:`run_split` returns them for the report.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import pickle
import threading
from collections.abc import Callable
from dataclasses import dataclass
from operator import attrgetter

from mavkin import events as _events
from mavkin.events import Event
from mavkin.hub import Hub
from mavkin.ingest import Ingestor
from mavkin.runner import run_sync
from mavkin.sources import SourceError, open_source

BATCH = 2048  # events a message across the pipe (run_sync hands the hub the same)
_WAIT_S = 0.5  # how often the parent looks whether the child still lives

# every event type, by a small index, with the fields its constructor takes, in order
_TYPES: tuple[type, ...] = tuple(
    c for c in vars(_events).values() if isinstance(c, type) and dataclasses.is_dataclass(c)
)
# per type: its index and a getter of the fields its constructor takes, in their order
_WIRE = {
    c: (i, attrgetter(*(f.name for f in dataclasses.fields(c) if f.init)))
    for i, c in enumerate(_TYPES)
}


def encode(events: list[Event]) -> list[tuple]:
    """Events as ``(type index, (field, ...))`` pairs."""
    wire = _WIRE
    out = []
    for ev in events:
        i, fields = wire[type(ev)]
        out.append((i, fields(ev)))
    return out


def decode(rows: list[tuple]) -> list[Event]:
    """:func:`encode`'s events again."""
    types = _TYPES
    return [types[i](*fields) for i, fields in rows]


class IngestionProcessError(RuntimeError):
    """The ingestion process failed or died (not the log: that is a SourceError)."""


@dataclass
class Ingested:
    """What the child's side of a log ends with, for the report."""

    ingestor: Ingestor
    records: dict[str, int] | None  # Source.records()
    damage: dict | None  # Source.damage()
    peak_rss_kb: int | None  # the child's VmHWM


class _Outbox:
    """Stands in for the hub in :func:`~mavkin.runner.run_sync`: the events it is given
    go into the pipe instead of the pipelines."""

    def __init__(self, conn, source) -> None:
        self.conn = conn
        self.source = source
        self.rows: list[tuple] = []

    def publish(self, events: list[Event], *, status_now: bool = True) -> None:
        self.rows.extend(encode(events))
        if len(self.rows) >= BATCH:
            self.send()

    def send(self) -> None:
        if self.rows:
            msg = ("events", self.source.progress(), self.rows)
            self.conn.send_bytes(pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL))
            self.rows = []


def _peak_rss_kb() -> int | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def _child(path: str, conn) -> None:
    """The child: :func:`~mavkin.runner.run_sync`, with the pipe where the hub was."""
    try:
        source = open_source(path)
        try:
            ingestor = Ingestor()
            box = _Outbox(conn, source)
            run_sync(source, ingestor, box, batch=BATCH)  # publish() is all it asks of a hub
            box.send()
            done = Ingested(ingestor, source.records(), source.damage(), _peak_rss_kb())
        finally:
            source.close()
        conn.send_bytes(pickle.dumps(("end", done), protocol=pickle.HIGHEST_PROTOCOL))
    except BaseException as exc:  # every failure reaches the parent, named
        kind = "source" if isinstance(exc, SourceError) else type(exc).__name__
        try:
            conn.send_bytes(pickle.dumps(("error", kind, str(exc))))
        except Exception:
            pass
    finally:
        conn.close()


def can_split() -> bool:
    """Two processes pay only where there are two cores."""
    return (os.cpu_count() or 1) >= 2


def run_split(
    path: str, hub: Hub, progress: Callable[[float, float], None] | None = None
) -> Ingested:
    """The log at ``path`` ingested in a child process, its events through ``hub`` here;
    ``progress(done, total)`` as the source reports it. Raises SourceError when the log
    cannot be read, IngestionProcessError when the child fails or dies otherwise."""
    # a fork copies the locks other threads may hold (a server's, in a test): with any
    # thread running, the child starts afresh instead (slower by its imports)
    fork = threading.active_count() == 1 and "fork" in multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if fork else "spawn")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_child, args=(path, send), name="mavkin-ingest", daemon=True)
    child.start()
    send.close()  # ours: only the child writes; its end closing is our end of stream
    finished = False
    try:
        while True:
            if not recv.poll(_WAIT_S):
                if not child.is_alive() and not recv.poll(0):
                    raise IngestionProcessError(f"the ingestion process ended ({child.exitcode})")
                continue
            try:
                msg = pickle.loads(recv.recv_bytes())
            except (EOFError, OSError):  # closed, or cut off in a message: it died
                raise IngestionProcessError(
                    f"the ingestion process ended before the log did ({child.exitcode})"
                ) from None
            if msg[0] == "events":
                hub.publish(decode(msg[2]))
                if progress is not None and msg[1] is not None:
                    progress(*msg[1])
            elif msg[0] == "end":
                finished = True
                return msg[1]
            else:
                _, kind, text = msg
                if kind == "source":
                    raise SourceError(text)
                raise IngestionProcessError(f"ingestion failed: {kind}: {text}")
    finally:
        recv.close()
        if not finished:  # we stopped early (an error here, ^C): it must not linger
            child.kill()
        child.join(5.0)
        if child.is_alive():
            child.kill()
            child.join()

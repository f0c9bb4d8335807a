"""Telemetry logs (``.tlog``): each record is an 8-byte big-endian microsecond
UNIX timestamp followed by one MAVLink packet.

:class:`TlogSource` replays one; records whose packet start is not where the
previous record said are resynchronised on the next plausible
``timestamp + magic`` pair, and the skipped bytes go to the framer (which
counts them as junk). :class:`TlogWriter` records a live session.
"""

from __future__ import annotations

import mmap
import os
import struct
import threading
import time
from collections.abc import Iterator

from mavkin.sources.base import Source, SourceError

_TS = struct.Struct(">Q")
_RUN = 4096  # records read between two checks of close()
_MAGICS = (0xFE, 0xFD)
# A record timestamp must lie within this many seconds of the previous one to
# count as a resynchronisation point (real files have gaps of minutes).
_RESYNC_WINDOW_S = 24 * 3600.0


class TlogSource(Source):
    name = "tlog"
    kind = "mavlink"
    live = False

    def __init__(self, path: str) -> None:
        self.path = path
        try:
            self._f = open(path, "rb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise SourceError(f"cannot open log {path!r}: {exc.strerror}") from None
        self.size = os.fstat(self._f.fileno()).st_size
        self.pos = 0
        self.resyncs = 0
        self._closed = threading.Event()

    def chunks(self) -> Iterator[tuple[float, bytes]]:
        if self.size == 0:
            return
        with mmap.mmap(self._f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            n = self.size
            i = 0
            last_ts: float | None = None
            unpack, closed = _TS.unpack_from, self._closed.is_set
            while not closed():
                # records a run at a time between the checks of close() and the position,
                # the packet's length read inline: a call and a check a record cost more
                # than the slicing
                for _ in range(_RUN):
                    if i + 8 >= n:
                        break  # no record left, at most a timestamp's bytes
                    m = buf[i + 8] if i + 11 <= n else None
                    if m == 0xFE:
                        end = i + 16 + buf[i + 9]
                    elif m == 0xFD:
                        end = i + 20 + buf[i + 9] + (13 if buf[i + 10] & 1 else 0)
                    else:  # not a packet's start, or too short for its header
                        j = self._resync(buf, i + 1, n, last_ts)
                        # the skipped bytes still go to the framer, which counts them
                        yield (last_ts or 0.0), bytes(buf[i:j])
                        self.resyncs += 1
                        i = j
                        continue
                    last_ts = unpack(buf, i)[0] * 1e-6
                    end = min(end, n)
                    yield last_ts, buf[i + 8 : end]  # an mmap's slice is bytes
                    i = end
                else:
                    self.pos = i
                    continue
                break
            if i < n and not closed():
                yield (last_ts or 0.0), bytes(buf[i:n])
            self.pos = n

    @staticmethod
    def _resync(buf, start: int, n: int, last_ts: float | None) -> int:
        for j in range(start, n - 9):
            if buf[j + 8] in _MAGICS:
                ts = _TS.unpack_from(buf, j)[0] * 1e-6
                if last_ts is None or abs(ts - last_ts) < _RESYNC_WINDOW_S:
                    return j
        return n

    def damage(self) -> dict | None:
        # the bytes themselves are judged by the framer (junk, truncated): counted there
        if not self.resyncs:
            return None
        return {"size": self.size, "resyncs": self.resyncs,
                "reason": f"{self.resyncs} records did not start where the previous one ended"}  # fmt: skip

    def progress(self) -> tuple[float, float]:
        return float(self.pos), float(self.size)

    def close(self) -> None:
        self._closed.set()
        try:
            self._f.close()
        except OSError:
            pass


class TlogWriter:
    """Appends frames as tlog records; flushed every ``flush_s`` and on close.

    Safe to call from one thread (the service's loop). A write error (the disk full, the
    device gone) ends the recording, never ingestion: ``failed`` then says why in words,
    ``on_fail`` (if given) hears it once, and later frames are counted in ``lost``.
    """

    def __init__(self, path: str, flush_s: float = 0.5, on_fail=None) -> None:
        try:
            self._f = open(path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise SourceError(f"cannot write recording {path!r}: {exc.strerror}") from None
        self.path = path
        self.frames = 0
        self.lost = 0
        self.failed: str | None = None
        self.on_fail = on_fail
        self._flush_s = flush_s
        self._last_flush = time.monotonic()

    def write(self, t_host: float, raw: bytes) -> None:
        if self.failed is not None:
            self.lost += 1
            return
        try:
            self._f.write(_TS.pack(int(t_host * 1e6)) + raw)
            self.frames += 1
            now = time.monotonic()
            if now - self._last_flush >= self._flush_s:
                self._f.flush()
                self._last_flush = now
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        self.failed = (
            f"recording to {self.path!r} stopped after {self.frames} frames: {exc.strerror or exc}"
        )
        try:
            self._f.close()
        except OSError:
            pass  # what was buffered is lost with the disk that refused it
        if self.on_fail is not None:
            self.on_fail(self.failed)

    def stats(self) -> dict:
        return {"path": self.path, "frames": self.frames, "lost": self.lost, "failed": self.failed}

    def close(self) -> None:
        if self.failed is not None or self._f.closed:
            return
        try:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
        except OSError as exc:
            self._fail(exc)

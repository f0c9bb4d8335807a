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
# skipped bytes up to this go to the framer (its junk count); a longer stretch is a hole,
# counted in the log's damage (skipped_bytes), so that its bytes are never copied
_JUNK_TO_FRAMER = 4096
_RELEASE_BYTES = 16 << 20  # pages given back this many bytes at a time
_SEARCH_BYTES = 16 << 20  # a resync searches this much at once


def _chained(buf, j: int, n: int) -> bool:
    """The record at ``j`` (its magic 8 bytes on) ends where the log ends, or where
    another record begins whose timestamp is within a day of its own."""
    m = buf[j + 8]
    end = j + 16 + buf[j + 9] if m == 0xFE else j + 20 + buf[j + 9] + (13 if buf[j + 10] & 1 else 0)
    if end >= n:
        return end == n
    if end + 9 > n or buf[end + 8] not in _MAGICS:
        return False
    gap = _TS.unpack_from(buf, end)[0] - _TS.unpack_from(buf, j)[0]
    return abs(gap) * 1e-6 < _RESYNC_WINDOW_S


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
        self._holes = [0, 0, None]  # bytes, stretches, where the first began
        self._closed = threading.Event()

    def chunks(self) -> Iterator[tuple[float, bytes]]:
        if self.size == 0:
            return
        with mmap.mmap(self._f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            n = self.size
            i = 0
            last_ts: float | None = None
            self._released = 0  # pages before this are given back (read again if needed)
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
                    if m == 0xFE or m == 0xFD:
                        ts = unpack(buf, i)[0] * 1e-6
                        # a timestamp a day from the last is a record only if another
                        # follows it (the clock jumped); else junk that looks like one,
                        # whose time would make every real record after it implausible
                        if (last_ts is not None and abs(ts - last_ts) >= _RESYNC_WINDOW_S
                                and not _chained(buf, i, n)):  # fmt: skip
                            m = None
                    if m != 0xFE and m != 0xFD:  # not a packet's start, or too short for one
                        j = self._resync(buf, i + 1, n, last_ts)
                        self.resyncs += 1
                        if j - i <= _JUNK_TO_FRAMER:
                            # the skipped bytes still go to the framer, which counts them
                            yield (last_ts or 0.0), bytes(buf[i:j])
                        else:  # a hole (a card's unwritten blocks): counted here
                            self._skipped(i, j - i)
                        i = j
                        continue
                    last_ts = ts
                    end = min(end, n)
                    yield last_ts, buf[i + 8 : end]  # an mmap's slice is bytes
                    i = end
                else:
                    self.pos = i
                    self._release(buf, i)
                    continue
                break
            if i < n and not closed():
                yield (last_ts or 0.0), bytes(buf[i:n])
            self.pos = n

    def _resync(self, buf, start: int, n: int, last_ts: float | None) -> int:
        """The next record start at or after ``start``: a magic byte 8 bytes on, after a
        plausible timestamp (``n``: none). The magic bytes are found by ``find`` (C), a
        chunk of the file at a time, the next of each kept, and each chunk searched is
        given back: a stretch of zeros or junk costs a search, not a Python step a byte,
        nor its size in memory."""
        lo = start + 8
        while lo < n:
            hi = min(lo + _SEARCH_BYTES, n)
            nxt = {m: buf.find(bytes((m,)), lo, hi) for m in _MAGICS}
            while True:
                found = [p for p in nxt.values() if p >= 0]
                if not found:
                    break
                p = min(found)
                j = p - 8
                if j + 9 < n:
                    ts = _TS.unpack_from(buf, j)[0] * 1e-6
                    if last_ts is None or abs(ts - last_ts) < _RESYNC_WINDOW_S:
                        return j
                nxt[buf[p]] = buf.find(bytes((buf[p],)), p + 1, hi)
            self._release(buf, hi - 8)
            lo = hi
        return n

    def _release(self, buf, upto: int) -> None:
        """Give back the mapping's pages below ``upto`` (whole pages): what is read stays
        out of memory, so a log of gigabytes (or a hole of them) costs a window of it."""
        end = upto - upto % mmap.PAGESIZE
        if end - self._released >= _RELEASE_BYTES:
            buf.madvise(mmap.MADV_DONTNEED, self._released, end - self._released)
            self._released = end

    def _skipped(self, at: int, length: int) -> None:
        h = self._holes
        h[0] += length
        h[1] += 1
        if h[2] is None:
            h[2] = at

    def damage(self) -> dict | None:
        # the bytes themselves are judged by the framer (junk, truncated): counted there,
        # but for holes longer than _JUNK_TO_FRAMER, counted here
        if not self.resyncs:
            return None
        out = {"size": self.size, "resyncs": self.resyncs,
               "reason": f"{self.resyncs} records did not start where the previous one ended"}  # fmt: skip
        skipped, skips, first = self._holes
        if skips:
            out["skipped_bytes"], out["skips"], out["first_skip_at"] = skipped, skips, first
        return out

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

"""ArduPilot DataFlash logs (``.bin``), indexed by pymavlink and decoded a column at a
time (:mod:`mavkin.sources.dataflash_records`), mapped onto the same events as MAVLink:
IMU -> ImuSample (with the latest MAG), ATT / AHR2 -> AttitudeReport, GPS -> GpsFix,
SIM -> Truth, MSG / VIBE / XKF4 (NKF4, EKF4) -> the autopilot's reports. Times from each record's
own ``TimeUS`` (``TimeMS`` in older logs)."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import sys
import threading
from collections.abc import Iterator

import numpy as np
from mavkin.events import Event, Heartbeat
from mavkin.sources.base import Source, SourceError
from mavkin.sources.dataflash_events import (
    COMPID,
    EKF_INNOVATIONS,
    EKF_STATUS,
    READ,
    SYSID,
    Carry,
    window_events,
)  # fmt: skip
from mavkin.sources.dataflash_facts import began_armed
from mavkin.sources.dataflash_records import FormatError, Layout, LogIndex, Records, index_log

log = logging.getLogger("mavkin.dataflash")
WINDOW = 1 << 20  # bytes of log decoded at once: the bound on what is held decoded


class _ReaderNoise(io.TextIOBase):
    """What pymavlink prints while it indexes a log (a "bad header" line per byte where
    no record starts, format warnings): caught here, so that it neither floods the
    terminal nor reaches ``analyze --json``'s output, and counted."""

    def __init__(self) -> None:
        self.bad_headers = 0

    def write(self, text: str) -> int:
        self.bad_headers += text.count("bad header")
        return len(text)


def _end_of_whole_records(ix: LogIndex, size: int) -> int:
    """Where the last whole record ends, from the index of record starts."""
    try:
        start, mtype = max((ix.offsets[t][-1], t) for t in range(256) if ix.count(t))
        length = ix.formats[mtype].len
    except (KeyError, ValueError):
        return size  # no index to judge by: say nothing
    return start + length if start + length <= size else start


@contextlib.contextmanager
def _fd2_to(sink: _ReaderNoise):
    """pymavlink's compiled indexer writes "bad header" lines to file descriptor 2 itself: while
    it runs (once, when the log is opened), fd 2 goes to a file whose lines are counted."""
    import tempfile

    sys_err = sys.stderr
    with tempfile.TemporaryFile("w+b") as tmp:
        sys_err.flush()
        saved = os.dup(2)
        try:
            os.dup2(tmp.fileno(), 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        sink.write(tmp.read(1 << 20).decode(errors="replace"))


class DataFlashSource(Source):
    """A DataFlash log's records of the types in ``READ``, as events in file order.

    DFReader indexes the log when it is opened; each ``WINDOW`` of the file is then
    decoded a column at a time (:mod:`mavkin.sources.dataflash_records`), its events
    made per type and put back in file order."""

    name = "dataflash"
    kind = "events"
    live = False
    splits = False  # decoded a column at a time: cheaper here than sent over a pipe

    def __init__(self, path: str) -> None:
        self.path = path
        self.size = os.path.getsize(path)
        self._noise = _ReaderNoise()
        try:
            with (
                _fd2_to(self._noise),
                contextlib.redirect_stdout(self._noise),
                contextlib.redirect_stderr(self._noise),
            ):
                self._index = index_log(path)
        except Exception as exc:  # the indexer and DFReader raise many kinds on garbage
            raise SourceError(f"cannot read DataFlash log {path!r}: {exc}") from None
        ix = self._index
        self._closed = threading.Event()
        self.pos = 0
        self._bad_formats: list[str] = []
        self._layouts: dict[str, Layout] = {}
        self._offsets: dict[str, np.ndarray] = {}
        for name in READ:
            mtype = ix.name_to_id.get(name)
            if mtype is None or not ix.count(mtype):
                continue
            try:
                self._layouts[name] = Layout.of(ix.formats[mtype])
            except FormatError as exc:  # that type is lost, the rest of the log is not
                self._bad_formats.append(str(exc))
                continue
            self._offsets[name] = np.asarray(ix.offsets[mtype], dtype=np.int64)
        # one EKF's reports: a log that runs two EKFs (EKF2 and EKF3) gives the newest's
        for group in (EKF_STATUS, EKF_INNOVATIONS):
            for name in [name for name in group if name in self._layouts][1:]:
                del self._layouts[name], self._offsets[name]
        self._records = {}
        for t in range(256):
            if ix.count(t) and t in ix.formats:
                fmt = ix.formats[t]
                # a record cut short by the end of the file is indexed, not read
                n = ix.count(t) - (ix.offsets[t][-1] + fmt.len > self.size)
                if n:
                    self._records[fmt.name] = n
        self._stopped: tuple[int, str] | None = None
        self._skips = _gaps(ix, self.size)
        self._carry: Carry | None = None

    def records(self) -> dict[str, int]:
        """Records in the log by type, most first (DFReader's index counts them all)."""
        return dict(sorted(self._records.items(), key=lambda kv: -kv[1]))

    def damage(self) -> dict | None:
        skipped, skips, first_at = self._skips
        bad_headers = self._noise.bad_headers
        outliers = self._carry.time_outliers if self._carry is not None else 0
        if (
            self._stopped is None and not skips and not bad_headers and not self._bad_formats
            and not outliers
        ):  # fmt: skip
            return None
        out: dict = {"size": self.size}
        if self._stopped is not None:
            out["stopped_at"], out["reason"] = self._stopped
        if skips:
            out["skipped_bytes"], out["skips"], out["first_skip_at"] = skipped, skips, first_at
        if bad_headers:
            out["bad_headers"] = bad_headers  # bytes where no record could start
        if self._bad_formats:
            out["bad_formats"] = list(self._bad_formats)
        if outliers:
            out["time_outliers"] = outliers  # records dropped: a time far from both neighbours
        return out

    def _stop(self, at: int, reason: str, level: int = logging.WARNING) -> None:
        self._stopped = (at, reason)
        log.log(level, "DataFlash %s: reading stopped at byte %s of %s: %s",
                self.path, at, self.size, reason)  # fmt: skip

    def events(self) -> Iterator[Event]:
        yield Heartbeat(SYSID, COMPID, 0.0, 0.0, 0, 3, 0, 0, 0, 3)
        data = self._index.data
        state = self._carry = Carry(self._began_armed())
        for lo in range(0, self.size, WINDOW):
            if self._closed.is_set():
                break
            hi = lo + WINDOW
            window = {}
            for name, offs in self._offsets.items():
                a, b = np.searchsorted(offs, (lo, hi))
                if b > a:
                    window[name] = Records.read(self._layouts[name], data, offs[a:b])
            for ev in window_events(window, state):
                if self._closed.is_set():
                    break
                yield ev
            self.pos = min(hi, self.size)
        end = _end_of_whole_records(self._index, self.size)
        if end < self.size and not self._closed.is_set():
            # the last record cut short, as a log stopped by a power-off is: said, not
            # warned about
            self._stop(
                end, f"the log ends inside a record (the last {self.size - end} bytes)",
                logging.INFO,
            )  # fmt: skip
        self.pos = self.size

    def _began_armed(self) -> bool:
        data = self._index.data
        ev, arm = (
            Records.read(self._layouts[n], data, self._offsets[n]) if n in self._layouts else None
            for n in ("EV", "ARM")
        )
        return began_armed(ev, arm)

    def progress(self) -> tuple[float, float]:
        return float(self.pos), float(self.size)

    def close(self) -> None:
        self._closed.set()


def _gaps(ix: LogIndex, size: int) -> tuple[int, int, int | None]:
    """Bytes between indexed records (damage passed over): how many, in how many places,
    where the first is. Garbage in the last 528 bytes is not counted, as DFReader does
    not count it (APM logs often end in it)."""
    kinds = [t for t in range(256) if ix.count(t) and t in ix.formats]
    whole = sum(ix.count(t) * ix.formats[t].len for t in kinds)
    first = min((ix.offsets[t][0] for t in kinds), default=0)
    last = max((ix.offsets[t][-1] + ix.formats[t].len for t in kinds), default=0)
    if first == 0 and whole == last:
        return 0, 0, None  # the records follow one another from the first byte: no gap
    starts, ends = [], []
    for t in range(256):
        if ix.count(t) and t in ix.formats:
            o = np.asarray(ix.offsets[t], dtype=np.int64)
            starts.append(o)
            ends.append(o + ix.formats[t].len)
    if not starts:
        return 0, 0, None
    s = np.concatenate(starts)
    order = np.argsort(s, kind="stable")
    s, e = s[order], np.concatenate(ends)[order]
    gap = s[1:] - e[:-1]
    where = (gap > 0) & (size - s[1:] >= 528)
    first = s[0] if s[0] > 0 else None  # bytes before the first record
    n, skipped = int(where.sum()) + (first is not None), int(gap[where].sum()) + int(first or 0)
    first_at = 0 if first is not None else (int(e[:-1][where][0]) if n else None)
    return skipped, n, first_at

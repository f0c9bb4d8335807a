"""Where a ULog's readable part ends: a walk of its message headers, and whether
anything after a corrupt byte can be read again (a sync sequence follows), so that pyulog
is never left to step through a hole a byte at a time."""

from __future__ import annotations

import io
import mmap
import os

_HEADER_LEN = 16  # "ULog" magic, version, start timestamp
_TYPES = frozenset(b"ABCDFILMOPQRS")  # the message types of the ULog format


def ulog_extent(path: str) -> tuple[int, int | None]:
    """Walk a ULog's message headers (uint16 size, uint8 type): ``(end, bad)``, the end of
    the last whole message and the offset of the first message of no known type (None)."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size <= _HEADER_LEN:
            return min(size, _HEADER_LEN), None
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            i = _HEADER_LEN
            while i + 3 <= size:
                if buf[i + 2] not in _TYPES:
                    return i, i
                end = i + 3 + (buf[i] | (buf[i + 1] << 8))
                if end > size:
                    break
                i = end
            return i, None


_SYNC = b"\x2f\x73\x13\x20\x25\x0c\xbb\x12"  # ULog's sync message body


def junk_after(path: str, bad: int) -> bool:
    """Whether nothing after a corrupt byte at ``bad`` can be read again: no sync
    sequence follows. pyulog then walks the rest a byte at a time (a 200 MB hole of
    zeros took it four minutes); it is given the log up to ``bad`` instead."""
    chunk = 16 << 20
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        lo = bad - bad % mmap.PAGESIZE
        while lo < len(buf):
            hi = min(lo + chunk, len(buf))
            if buf.find(_SYNC, max(lo, bad), min(hi + len(_SYNC) - 1, len(buf))) >= 0:
                return False
            buf.madvise(mmap.MADV_DONTNEED, lo, hi - lo)  # searched: out of memory again
            lo = hi
        return True


class ReadUpTo(io.RawIOBase):
    """A file read as if it ended at ``end`` (what pyulog is given of a log whose tail
    cannot be read again)."""

    def __init__(self, path: str, end: int) -> None:
        self._f = open(path, "rb")  # noqa: SIM115 - closed with this object
        self._end = end

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        n = max(0, min(len(b), self._end - self._f.tell()))
        data = self._f.read(n)
        b[: len(data)] = data
        return len(data)

    def seek(self, offset: int, whence: int = 0) -> int:
        if whence == 2:
            offset, whence = self._end + offset, 0
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._f.tell()

    def close(self) -> None:
        self._f.close()
        super().close()


__all__ = ["ReadUpTo", "junk_after", "ulog_extent"]

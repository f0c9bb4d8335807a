"""Pickled messages over a pipe between two event loops, neither ever blocked by it
(``mavkin run --web-process``): :class:`PipeWriter` writes from one loop, :class:`FrameReader`
takes what the other loop read and gives back whole messages. A frame is a 4-byte
big-endian length, then the pickle (as ``multiprocessing.Connection`` frames them).
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import os
import pickle
import struct

PIPE_BYTES = 1 << 20  # room for a delta or two of a hundred vehicles (about 65 kB each)
_HEADER = struct.Struct("!i")


class PipeWriter:
    """Messages written from the loop without ever blocking it: the pipe is non-blocking,
    and what it does not take at once is kept and written as it drains
    (``loop.add_writer``). A thread would do the same but wait for the interpreter at
    every write, several times a delta on a busy loop."""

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
        self._buf += _HEADER.pack(len(data))
        self._buf += data
        self._write()

    def _write(self) -> None:
        try:
            n = os.write(self.fd, self._buf)
        except BlockingIOError:
            n = 0
        except OSError:  # the reader is gone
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
        """Close the pipe (the reader then sees its end); what it had not taken is dropped."""
        self._watch(False)
        self._buf.clear()
        with contextlib.suppress(OSError):
            self.conn.close()


class FrameReader:
    """Whole messages out of what was read, in order; a part of one waits for the rest."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list:
        buf = self._buf
        buf += data
        out = []
        while len(buf) >= 4:
            (size,) = _HEADER.unpack_from(buf)
            if len(buf) < 4 + size:
                break
            out.append(pickle.loads(buf[4 : 4 + size]))
            del buf[: 4 + size]
        return out

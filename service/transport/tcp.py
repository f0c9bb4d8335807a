"""TCP transports: ``tcp:HOST:PORT`` connects (and reconnects by itself when the
peer restarts), ``tcpin:HOST:PORT`` accepts one connection at a time."""

from __future__ import annotations

import select
import socket
import time

SEND_TIMEOUT_S = 1.0  # a peer that takes nothing for this long is gone


def send_all(sock: socket.socket, data: bytes, timeout: float = SEND_TIMEOUT_S) -> None:
    """All of ``data`` on a non-blocking socket (``sendall`` there may stop part-way, which
    would cut a MAVLink frame in two); raises TimeoutError if the peer takes nothing for
    ``timeout`` s, OSError if the connection fails."""
    view = memoryview(data)
    deadline = time.monotonic() + timeout
    while view:
        try:
            n = sock.send(view)
        except BlockingIOError:
            n = 0
        view = view[n:]
        if view:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"peer took no data for {timeout:g} s")
            select.select([], [sock], [], left)


class TcpClientTransport:
    """A TCP client that never gives up: on refusal or EOF it retries every
    ``retry_s`` (doubling to ``max_retry_s``); ``status`` is "up" or "reconnecting"."""

    def __init__(
        self, host: str, port: int, retry_s: float = 0.2, max_retry_s: float = 1.0
    ) -> None:
        self.addr = (host, port)
        self.sock: socket.socket | None = None
        self.status = "reconnecting"
        self.reconnects = 0
        self._retry = self._retry0 = retry_s
        self._max_retry = max_retry_s
        self._next_try = 0.0
        self.describe = f"tcp:{host}:{port}"
        self._connect()

    def _connect(self) -> None:
        now = time.monotonic()
        if now < self._next_try:
            return
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.settimeout(1.0)
        try:
            s.connect(self.addr)
        except OSError:
            s.close()
            self._next_try = now + self._retry
            self._retry = min(self._retry * 2, self._max_retry)
            self.status = "reconnecting"
            return
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.setblocking(False)
        if self.sock is None and self.status == "reconnecting" and self._next_try:
            self.reconnects += 1
        self.sock = s
        self.status = "up"
        self._retry = self._retry0

    def _drop(self) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock = None
        self.status = "reconnecting"
        self._next_try = time.monotonic() + self._retry

    def recv(self, timeout: float) -> bytes:
        if self.sock is None:
            self._connect()
            if self.sock is None:
                time.sleep(min(timeout, max(0.0, self._next_try - time.monotonic())))
                return b""
        r, _, _ = select.select([self.sock], [], [], timeout)
        if not r:
            return b""
        try:
            data = self.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            self._drop()
            return b""
        if not data:  # EOF: the peer went away
            self._drop()
        return data

    def send(self, data: bytes) -> None:
        if self.sock is None:
            return
        try:
            send_all(self.sock, data)
        except OSError:  # TimeoutError included: the peer is gone, reconnect
            self._drop()

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class TcpServerTransport:
    def __init__(self, host: str, port: int) -> None:
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(1)
        self.conn: socket.socket | None = None
        self.status = "waiting"
        self.describe = f"tcpin:{host}:{port}"

    def recv(self, timeout: float) -> bytes:
        sock = self.conn or self.server
        r, _, _ = select.select([sock], [], [], timeout)
        if not r:
            return b""
        if self.conn is None:
            self.conn, _ = self.server.accept()
            self.conn.setblocking(False)
            self.status = "up"
            return b""
        try:
            data = self.conn.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:
            self.conn.close()
            self.conn = None
            self.status = "waiting"
        return data

    def send(self, data: bytes) -> None:
        if self.conn is not None:
            try:
                send_all(self.conn, data)
            except OSError:  # the client is gone: wait for the next one
                self.conn.close()
                self.conn = None
                self.status = "waiting"

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.server.close()

"""Forwarding, as mavlink-router's endpoints do: what the vehicle sends goes to every
``--out`` endpoint unchanged, and what an endpoint sends goes to the vehicle unchanged,
so that QGroundControl or Mission Planner connects to mavkin as if to the vehicle.

Bytes are forwarded as they came (a UDP datagram, a TCP or serial read), never re-framed:
sequence numbers, signatures and the frames' order are the sender's. Each endpoint has
its own thread and a bounded queue: a slow or dead endpoint loses what does not fit
(counted in ``dropped_chunks``), and never slows the vehicle's link or ingestion.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from collections.abc import Callable

from mavkin.transport import TransportError, open_transport, parse_link

QUEUE_BYTES = 1 << 20  # per endpoint: about 20 s of a 50 Hz SITL link's telemetry
POLL_S = 0.005  # an endpoint's thread looks for its queue this often while it reads
# what the kernel may hold for an endpoint: telemetry seconds old is no use to a ground
# station, and Linux lets a loopback TCP socket buffer 4 MB, which would hide a stalled
# client for minutes
SNDBUF_BYTES = 64 * 1024


class Endpoint:
    """One ``--out`` endpoint (``udpout:``, ``udpin:``, ``tcp:``, ``tcpin:``, serial).

    :meth:`put` queues bytes from the vehicle (never blocks); the endpoint's thread
    writes them and hands what the endpoint sends to ``to_vehicle``. A ``udpin``
    endpoint answers the address that last sent to it (the ground station)."""

    def __init__(self, spec: str, to_vehicle: Callable[[bytes], None], transport=None):
        try:
            self.transport = transport or open_transport(parse_link(spec))
        except TransportError as exc:
            raise TransportError(f"--out {spec}: {exc}") from None
        self.name = self.transport.describe
        self.to_vehicle = to_vehicle
        self._queue: deque[bytes] = deque()
        self._queued_bytes = 0
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self.sent_chunks = self.sent_bytes = 0
        self.received_chunks = self.received_bytes = 0
        self.dropped_chunks = 0
        self.errors = 0
        self._thread = threading.Thread(target=self._run, name=f"out {self.name}", daemon=True)
        self._thread.start()

    def put(self, data: bytes) -> None:
        with self._lock:
            if self._queued_bytes + len(data) > QUEUE_BYTES:
                self.dropped_chunks += 1
                return
            self._queue.append(data)
            self._queued_bytes += len(data)

    def _take(self) -> list[bytes]:
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
            self._queued_bytes = 0
        return out

    def _limit_kernel_buffer(self) -> None:
        sock = getattr(self.transport, "conn", None) or getattr(self.transport, "sock", None)
        if sock is not None and sock is not self._tuned:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SNDBUF_BYTES)
            except OSError:
                pass
            self._tuned = sock

    def _run(self) -> None:
        t = self.transport
        answers = getattr(t, "listen", False)  # udpin: reply to the last sender
        self._tuned = None
        while not self._closed.is_set():
            self._limit_kernel_buffer()  # a TCP endpoint's socket is new at each client
            for data in self._take():
                try:
                    t.send(data)
                    self.sent_chunks += 1
                    self.sent_bytes += len(data)
                except OSError:
                    self.errors += 1
            try:
                data = t.recv(POLL_S)
            except OSError:
                self.errors += 1
                time.sleep(POLL_S)
                continue
            if data:
                if answers and t.last_addr is not None and t.peers != [t.last_addr]:
                    t.lock(t.last_addr)
                self.received_chunks += 1
                self.received_bytes += len(data)
                self.to_vehicle(data)

    def stats(self) -> dict:
        return {
            "endpoint": self.name,
            "status": getattr(self.transport, "status", "up"),
            "to_endpoint": {"chunks": self.sent_chunks, "bytes": self.sent_bytes},
            "from_endpoint": {"chunks": self.received_chunks, "bytes": self.received_bytes},
            "dropped_chunks": self.dropped_chunks,
            "errors": self.errors,
        }

    def close(self) -> None:
        self._closed.set()
        self._thread.join(2.0)
        self.transport.close()

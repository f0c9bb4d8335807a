r"""UDP transports: ``udpin:HOST:PORT`` listens, ``udpout:HOST:PORT`` sends to a fixed
address and reads the replies.

A listening transport answers one peer only: the one its user :meth:`UdpTransport.lock`\ s
onto (the link locks onto the peer that sends the autopilot's HEARTBEAT). Datagrams from
other peers are delivered and counted in ``foreign``, never answered, so no host on the
network can redirect our heartbeats and stream requests to itself. The lock moves only
after the peer has been silent for ``silence_s``.

Every sender but the locked peer has a budget (``SENDER_RATE`` bytes a second, a token
bucket of ``SENDER_BURST``, a datagram costing at least ``SENDER_MIN_COST``): what it
sends beyond that is dropped before any parsing and counted (``over_budget``), so one
flooding host costs ingestion a bounded share, whatever its bytes, and the vehicle's
own datagrams are never what is dropped.
"""

from __future__ import annotations

import os
import select
import socket
import time
from collections import deque

RCVBUF_BYTES = 4 << 20  # asked for; Linux caps it at net.core.rmem_max (x2)
# datagrams taken from the socket per wake-up: one select for a burst instead of one each
DRAIN = 256
# bytes a second one sender other than the peer may cost us: ten times what a vehicle's
# link carries at its fastest (SITL at 400 Hz IMU and every stream: about 100 kB/s)
SENDER_RATE = 1 << 20
SENDER_BURST = 256 << 10
# what a datagram costs at least: a flood of small valid frames (each an IMU sample for
# a pipeline to run) is held to 2,048 datagrams a second, more than a vehicle sends
SENDER_MIN_COST = 512
SENDERS_TRACKED = 256  # budgets kept; past that the oldest sender's is dropped (a new one
# starts with a full burst)


class UdpTransport:
    def __init__(self, host: str, port: int, listen: bool) -> None:
        self.listen = listen
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        # room for bursts (many vehicles, a reader thread descheduled for a moment): the
        # kernel drops what does not fit, unseen by anyone
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        self.peers: list[tuple[str, int]] = []
        if listen:
            self.sock.bind((host, port))
        else:
            self.peers = [(socket.gethostbyname(host), port)]
            self.sock.bind(
                ("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0)
            )
        self.status = "up"
        self.describe = f"udp{'in' if listen else 'out'}:{host}:{port}"
        self.silence_s = 3.0
        self.last_addr: tuple[str, int] | None = None
        self.foreign = 0  # datagrams from peers other than the locked one
        self._peer_seen = 0.0
        self._ready: deque[tuple[bytes, tuple[str, int]]] = deque()
        self._budgets: dict[tuple[str, int], list[float]] = {}  # addr -> [tokens, when]
        self.over_budget = 0  # datagrams dropped: their sender was past its budget
        self.over_budget_bytes = 0

    @property
    def pending(self) -> bool:
        """Datagrams already read from the socket and not yet returned by :meth:`recv`."""
        return bool(self._ready)

    def _drain(self) -> None:
        for _ in range(DRAIN):
            try:
                self._ready.append(self.sock.recvfrom(65535, socket.MSG_DONTWAIT))
            except OSError:  # empty (EAGAIN), or ICMP port unreachable on udpout
                return

    def recv(self, timeout: float) -> bytes:
        """One datagram (b"" when none came within ``timeout`` s)."""
        while True:
            if not self._ready:
                r, _, _ = select.select([self.sock], [], [], timeout)
                if not r:
                    return b""
                self._drain()
                if not self._ready:
                    return b""
            data, addr = self._ready.popleft()
            if not self.listen:
                self.last_addr = addr
                return data
            peer = self.peers[0] if self.peers else None
            if addr == peer:
                self._peer_seen = time.monotonic()
            elif not self._afford(addr, max(len(data), SENDER_MIN_COST)):
                self.over_budget += 1
                self.over_budget_bytes += len(data)
                continue
            elif peer is not None:
                self.foreign += 1
            self.last_addr = addr
            return data

    def _afford(self, addr: tuple[str, int], n: int) -> bool:
        """Whether ``addr``'s budget has ``n`` bytes left (and spend them)."""
        now = time.monotonic()
        b = self._budgets.get(addr)
        if b is None:
            if len(self._budgets) >= SENDERS_TRACKED:
                self._budgets.pop(next(iter(self._budgets)))
            b = self._budgets[addr] = [float(SENDER_BURST), now]
        else:
            b[0] = min(float(SENDER_BURST), b[0] + (now - b[1]) * SENDER_RATE)
            b[1] = now
        if b[0] < n:
            return False
        b[0] -= n
        return True

    def kernel_drops(self) -> int | None:
        """Datagrams the kernel dropped because the receive buffer was full (Linux: the
        socket's ``drops`` in /proc/net/udp); None where that cannot be read."""
        try:
            inode = str(os.fstat(self.sock.fileno()).st_ino)
            with open("/proc/net/udp") as f:
                for line in f:
                    cols = line.split()
                    if len(cols) > 12 and cols[9] == inode:
                        return int(cols[12])
        except (OSError, ValueError):
            pass
        return None

    @property
    def wants_peer(self) -> bool:
        """Listening, and no peer yet, or the peer has been silent for ``silence_s``."""
        return self.listen and (
            not self.peers or time.monotonic() - self._peer_seen > self.silence_s
        )

    def lock(self, addr: tuple[str, int]) -> None:
        """Answer ``addr`` only, from now on."""
        self.peers = [addr]
        self._peer_seen = time.monotonic()

    def send(self, data: bytes) -> None:
        for peer in self.peers:
            try:
                self.sock.sendto(data, peer)
            except OSError:
                pass

    def close(self) -> None:
        self.sock.close()

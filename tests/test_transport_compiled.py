"""The UDP burst read (service/transport/_datagrams.c) against socket.recvfrom: the same
datagrams, bytes and senders, in the same order, and the transport the same with it and
without it. Loopback only."""

import mmap
import random
import select
import socket
import time

import pytest
from mavkin.transport import udp

from tests.conftest import assert_built_on_ci, skip_without_kernel

# not built: skipped, except on CI, where every test here then fails on the None
pytestmark = skip_without_kernel(udp.recv_many is not None)
recv_many = udp.recv_many


def test_the_burst_read_is_built_on_ci():
    assert_built_on_ci(udp.recv_many is not None, "service/transport/_datagrams.c")


def _socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def _collect(read, sock: socket.socket, n: int, timeout: float = 10.0) -> list:
    """What ``read(sock)`` returns (a list each call) until ``n`` datagrams came; waits on
    the socket's readiness between calls, never sleeps a fixed time."""
    out: list = []
    deadline = time.monotonic() + timeout
    while len(out) < n:
        got = read(sock)
        out.extend(got)
        if not got:
            left = deadline - time.monotonic()
            assert left > 0, f"{len(out)} of {n} datagrams came"
            select.select([sock], [], [], left)
    return out


def _one_recvfrom(s: socket.socket) -> list:
    try:
        return [s.recvfrom(65535, socket.MSG_DONTWAIT)]
    except BlockingIOError:
        return []


def _bursts(buf, slot: int = 65536, sizes: list | None = None):
    def read(s: socket.socket) -> list:
        got = recv_many(s.fileno(), buf, slot)
        assert len(got) <= len(buf) // slot
        if sizes is not None and got:
            sizes.append(len(got))
        return got

    return read


@pytest.mark.parametrize("seed", range(4))
def test_a_burst_is_what_recvfrom_reads_datagram_by_datagram(seed):
    rng = random.Random(seed)
    a, b = _socket(), _socket()
    senders = [_socket(), _socket()]
    sizes = [0, 1, 65507, *[rng.choice([rng.randrange(1, 300), rng.randrange(1, 65507)])
                            for _ in range(rng.randrange(50, 300))]]  # fmt: skip
    buf = mmap.mmap(-1, 65536 * 64)
    # in rounds of at most 100 kB, which any receive buffer holds (Linux's default
    # rmem_max is 208 kB): what the kernel drops no reader can be held to
    while sizes:
        round_, room = [], 100_000
        while sizes and (not round_ or sizes[0] <= room):
            room -= sizes[0]
            round_.append(sizes.pop(0))
        sent = []
        for n in round_:
            data = rng.randbytes(n)
            who = rng.choice(senders)
            for dest in (a, b):
                who.sendto(data, dest.getsockname())
            sent.append((data, who.getsockname()))
        got = _collect(_bursts(buf), a, len(sent))
        ref = _collect(_one_recvfrom, b, len(sent))
        assert got == ref == sent  # bytes, sender and order; nothing lost or cut
    assert recv_many(a.fileno(), buf, 65536) == []  # nothing queued: no wait, no error
    for s in (a, b, *senders):
        s.close()


def test_a_burst_takes_at_most_its_slots_and_leaves_the_rest_queued():
    a, tx = _socket(), _socket()
    for i in range(150):
        tx.sendto(i.to_bytes(2, "big"), a.getsockname())
    buf = mmap.mmap(-1, 1024 * 64)
    sizes: list[int] = []
    first = _collect(_bursts(buf, 1024, sizes), a, 1)  # at most 64 of the 150
    rest = _collect(_one_recvfrom, a, 150 - len(first))  # the rest, still queued
    assert [int.from_bytes(d, "big") for d, _ in first + rest] == list(range(150))
    assert sizes == [len(first)] and 1 <= len(first) <= 64
    a.close()
    tx.close()


def test_bad_arguments_and_a_datagram_longer_than_its_slot_are_errors():
    a, tx = _socket(), _socket()
    buf = mmap.mmap(-1, 4096)
    with pytest.raises(ValueError, match="slot"):
        recv_many(a.fileno(), buf, 0)
    with pytest.raises(ValueError, match="slot"):
        recv_many(a.fileno(), buf, 8192)  # a buffer smaller than one slot
    with pytest.raises(TypeError):
        recv_many(a.fileno(), b"read-only", 4)
    tx.sendto(b"x" * 3000, a.getsockname())
    select.select([a], [], [], 10)
    with pytest.raises(OSError, match="longer than the 1024-byte slot"):
        recv_many(a.fileno(), buf, 1024)
    fd = a.fileno()
    a.close()
    with pytest.raises(OSError):  # EBADF: a closed socket is an error, not "nothing"
        recv_many(fd, buf, 1024)
    tx.close()


def _transport_reads(compiled: bool, monkeypatch, frames: list[tuple[bytes, int]]):
    monkeypatch.setattr(udp, "COMPILED", compiled)
    t = udp.UdpTransport("127.0.0.1", 0, listen=True)
    port = t.sock.getsockname()[1]
    txs = [_socket(), _socket()]
    t.lock(txs[0].getsockname())
    got = []
    deadline = time.monotonic() + 10
    for i in range(0, len(frames), 100):  # rounds a default receive buffer holds
        for data, who in frames[i : i + 100]:
            txs[who].sendto(data, ("127.0.0.1", port))
        while len(got) < min(i + 100, len(frames)) and time.monotonic() < deadline:
            d = t.recv(0.05)
            if d:
                got.append((d, t.last_addr == txs[1].getsockname()))
    foreign = t.foreign
    assert (t._slots is not None) == compiled
    t.close()
    for s in txs:
        s.close()
    return got, foreign


def test_the_transport_reads_the_same_with_and_without_the_burst_read(monkeypatch):
    rng = random.Random(7)
    # no empty datagram: recv() says "nothing came" with b""
    frames = [(rng.randbytes(rng.randrange(1, 400)), rng.randrange(2)) for _ in range(700)]
    with_c = _transport_reads(True, monkeypatch, frames)
    without = _transport_reads(False, monkeypatch, frames)
    assert with_c == without
    assert [d for d, _ in with_c[0]] == [d for d, _ in frames]
    assert with_c[1] == sum(who for _, who in frames)  # the other peer's, counted


def _refused() -> socket.socket:
    """A UDP socket with a refusal pending: connected to a port nobody listens on, so the
    kernel's ICMP port unreachable comes back as ECONNREFUSED on the next read (Linux
    reports it to connected sockets only)."""
    closed = _socket()
    addr = closed.getsockname()
    closed.close()
    s = _socket()
    s.connect(addr)
    s.send(b"hello")
    select.select([s], [], [], 10)  # readable: the error is pending
    return s


def test_a_refusal_is_an_error_of_the_burst_read_not_nothing():
    s = _refused()
    with pytest.raises(ConnectionRefusedError):
        recv_many(s.fileno(), mmap.mmap(-1, 65536), 65536)
    assert recv_many(s.fileno(), mmap.mmap(-1, 65536), 65536) == []  # read once, gone
    s.close()


@pytest.mark.parametrize("compiled", [True, False])
def test_the_transport_reads_nothing_from_a_refusal_with_either_read(compiled, monkeypatch):
    monkeypatch.setattr(udp, "COMPILED", compiled)
    t = udp.UdpTransport("127.0.0.1", 0, listen=True)
    t.sock.close()
    t.sock = _refused()  # what udpout meets when nobody listens, on a reporting socket
    assert t.recv(1.0) == b""  # the refusal is swallowed, as recvfrom's always was
    assert not t.pending
    t.close()

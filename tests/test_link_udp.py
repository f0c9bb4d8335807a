"""Live UDP links on loopback with a fake autopilot built with real pymavlink: whom udpin
answers and when its lock moves, bursts and kernel drops, TCP sends, a refused rate, and
several vehicles on one link."""

import asyncio
import socket
import threading
import time

import pytest
from mavkin.mavlink.messages import MAV_CMD_SET_MESSAGE_INTERVAL
from mavkin.session import Session
from mavkin.sim import Simulator
from mavkin.sources.link import LinkSource
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .fake_autopilot import FakeAutopilot, free_port, run_until


def test_udpin_answers_only_the_autopilot_and_never_a_stranger():
    """A stranger on the network speaks first (a ground station's heartbeat, junk) and keeps
    sending: our heartbeats and stream requests go to the autopilot only."""
    port = free_port()
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    stranger.settimeout(0.05)
    stranger_addr = stranger.getsockname()
    gcs = mavlink.MAVLink(None, srcSystem=200, srcComponent=190)
    fake_gcs = gcs.heartbeat_encode(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4
    ).pack(gcs)
    source = LinkSource(f"udpin:127.0.0.1:{port}", ack_timeout=0.3)
    ap = FakeAutopilot(mode="ack")
    ap.port = port
    heard = []

    def cond(hub):
        stranger.sendto(fake_gcs, ("127.0.0.1", port))
        stranger.sendto(b"\xfe\x05junk", ("127.0.0.1", port))
        try:
            heard.append(stranger.recv(4096))
        except TimeoutError:
            pass
        if hub.vehicles.get(1) is None and not ap.is_alive():
            ap.start()  # the autopilot comes after the stranger
        return len(ap.types("COMMAND_LONG")) >= 3 and len(ap.types("HEARTBEAT")) >= 2

    ok, hub = asyncio.run(run_until(source, cond, timeout=15))
    ap.stop.set()
    ap.join(2)
    source.shutdown()
    stranger.close()
    assert ok, "the autopilot got no heartbeats or stream requests"
    assert heard == []  # nothing was ever sent to the stranger
    assert source.transport.foreign > 0 and source.transport.peers != [stranger_addr]


def test_tcp_sends_are_finished_or_fail_never_cut_short():
    from mavkin.transport.tcp import send_all

    a, b = socket.socketpair()
    a.setblocking(False)
    a.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    data = bytes(range(256)) * 8192  # 2 MB: far more than the socket buffers hold
    got = bytearray()

    def read():
        while len(got) < len(data):
            chunk = b.recv(65536)
            if not chunk:
                break
            got.extend(chunk)

    r = threading.Thread(target=read)
    r.start()
    send_all(a, data, timeout=10.0)
    r.join(10)
    assert bytes(got) == data  # whole, in order: no frame cut in two
    # a peer that reads nothing: the send gives up after its timeout, it does not hang
    c, d = socket.socketpair()
    c.setblocking(False)
    t0 = time.monotonic()
    with pytest.raises(TimeoutError):
        send_all(c, data, timeout=0.3)
    assert time.monotonic() - t0 < 2.0
    for s in (a, b, c, d):
        s.close()


def test_the_udpin_lock_moves_only_after_the_peer_is_silent():
    from mavkin.transport.udp import UdpTransport

    from .live import wait_for

    port = free_port()
    t = UdpTransport("127.0.0.1", port, listen=True)
    t.silence_s = 0.3
    a, b = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    try:
        assert t.wants_peer  # nobody yet: nothing is sent anywhere
        a.sendto(b"x", ("127.0.0.1", port))
        assert t.recv(1.0) == b"x"
        t.lock(t.last_addr)
        assert not t.wants_peer
        b.sendto(b"y", ("127.0.0.1", port))
        assert t.recv(1.0) == b"y" and t.foreign == 1
        assert [p[1] for p in t.peers] == [a.getsockname()[1]]
        a.sendto(b"z", ("127.0.0.1", port))  # the peer speaks: the lock holds
        assert t.recv(1.0) == b"z" and not t.wants_peer
        wait_for(lambda: t.wants_peer, 5.0, what="the peer's silence to free the lock")
        t.lock(("127.0.0.1", b.getsockname()[1]))
        t.send(b"hello")
        b.settimeout(2.0)
        assert b.recv(100) == b"hello"
    finally:
        a.close()
        b.close()
        t.close()


def test_a_udp_burst_is_read_in_one_go_and_each_datagram_keeps_its_sender():
    """Under load the transport takes what the socket holds at one wake-up (``pending``
    says more is here, so the reader hands a burst to the loop at once), and still
    returns datagram by datagram with its own sender: foreign ones are counted one each."""
    from mavkin.transport.udp import DRAIN, UdpTransport

    port = free_port()
    t = UdpTransport("127.0.0.1", port, listen=True)
    a, b = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    try:
        a.sendto(b"hello", ("127.0.0.1", port))
        assert t.recv(1.0) == b"hello" and not t.pending
        t.lock(t.last_addr)
        sent = []
        for i in range(DRAIN + 44):  # more than one wake-up takes
            s = b if i % 3 == 0 else a
            data = f"{i}".encode()
            s.sendto(data, ("127.0.0.1", port))
            sent.append((data, s.getsockname()[1]))
        got = [(t.recv(1.0), t.last_addr[1])]  # waits for the first, then drains
        assert t.pending
        while len(got) < len(sent):
            data = t.recv(1.0)
            assert data, f"datagram {len(got)} of {len(sent)} never came"
            got.append((data, t.last_addr[1]))
        assert got == sent
        assert t.foreign == sum(1 for _, p in sent if p == b.getsockname()[1])
        assert not t.pending and t.recv(0.05) == b""
    finally:
        a.close()
        b.close()
        t.close()


def test_datagrams_the_kernel_drops_are_counted_as_dropped():
    """A burst that overflows the UDP socket's receive buffer before the reader gets to it
    is lost in the kernel, where no one sees it: the hand-over counts those too, so every
    datagram sent is either framed or counted in ``dropped`` (and ``overloaded`` says so)."""
    from mavkin.handoff import Handoff
    from mavkin.runner import pump

    port = free_port()
    source = LinkSource(f"udpin:127.0.0.1:{port}")
    # room for a few dozen datagrams only
    source.transport.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16384)
    frames = [raw for _, raw in Simulator(scenario="square", seed=1).frames(10.0)]
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for raw in frames:  # all of it before anyone reads
        sender.sendto(raw, ("127.0.0.1", port))
    sender.close()
    session = Session()

    async def main():
        stop = asyncio.Event()
        hand = Handoff(asyncio.get_running_loop(), 50_000, drop_oldest=True)
        task = asyncio.ensure_future(
            pump(source, session.ingestor, session.hub, stop=stop, handoff=hand)
        )
        stats = session.ingestor.framer.stats
        deadline = time.monotonic() + 10.0
        while stats.frames + hand.dropped < len(frames) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        framed, dropped, overloaded = stats.frames, hand.dropped, hand.overloaded
        stop.set()
        await task
        return framed, dropped, overloaded

    try:
        framed, dropped, overloaded = asyncio.run(main())
    finally:
        source.shutdown()
    assert framed + dropped == len(frames), (framed, dropped, len(frames))
    assert dropped > 0 and framed > 0 and overloaded


def test_a_rate_the_autopilot_refuses_is_asked_again_lower():
    """ArduPlane SITL denies 45 and 50 Hz and accepts 40: each stream is asked again at
    0.8 of the refused rate, with no fall-back to REQUEST_DATA_STREAM."""
    ap = FakeAutopilot(mode="capped")
    port = free_port()
    ap.port = port
    source = LinkSource(f"udpin:127.0.0.1:{port}", imu_rate=50.0, ack_timeout=0.5)
    ap.start()

    def cond(_hub):
        return "ATTITUDE" in source.lowered

    ok, _ = asyncio.run(run_until(source, cond, timeout=10))
    ap.stop.set()
    ap.join(2)
    source.shutdown()
    assert ok
    raw = [c.param2 for c in ap.types("COMMAND_LONG")
           if c.command == MAV_CMD_SET_MESSAGE_INTERVAL and int(c.param1) == mavlink.MAVLINK_MSG_ID_RAW_IMU]  # fmt: skip
    assert raw == [pytest.approx(20_000), pytest.approx(25_000)]
    assert source.lowered["RAW_IMU"] == 40.0 and source.stream_mode == "interval"
    assert not ap.types("REQUEST_DATA_STREAM") and source.refused == []


def test_each_vehicle_on_one_link_is_lost_by_its_own_frames():
    """Three vehicles on one UDP link; vehicle 2 goes quiet: it is lost within the link
    timeout (3 s), offline in the API with link 'lost', while 1 (the link's first) and 3
    stay up on their IMU frames alone, their heartbeats missing (as when a congested link
    or a full receive buffer drops three in a row)."""
    from .live import Mavkin

    port = free_port(socket.SOCK_DGRAM)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    mavs = {n: mavlink.MAVLink(None, srcSystem=n, srcComponent=1) for n in (1, 2, 3)}
    with Mavkin("run", f"udpin:127.0.0.1:{port}", "--no-zenoh") as mk:
        mk.wait_up()

        def beat(sysids, k, heartbeat=True):
            for n in sysids:
                m = mavs[n]
                if heartbeat:
                    hb = m.heartbeat_encode(2, 3, 0, 0, 4).pack(m)
                    sock.sendto(hb, ("127.0.0.1", port))
                imu = m.raw_imu_encode(k * 20_000, 0, 0, -1000, 0, 0, 0, 224, 80, -528, 0, 0)
                sock.sendto(imu.pack(m), ("127.0.0.1", port))

        def summary():
            return {v["sysid"]: v for v in mk.api("/api/vehicles")}

        k = 0
        deadline = time.monotonic() + 15
        while not all(s.get("online") for s in summary().values()) or len(summary()) < 3:
            assert time.monotonic() < deadline, summary()
            beat((1, 2, 3), k)
            k += 1
            time.sleep(0.1)
        t_quiet = time.monotonic()
        lost_at = None
        while time.monotonic() < t_quiet + 5.0:
            beat((1, 3), k, heartbeat=False)
            k += 1
            s = summary()
            if lost_at is None and not s[2]["online"]:
                lost_at = time.monotonic()
            assert s[1]["online"] and s[3]["online"], s
            time.sleep(0.1)
        s = summary()
    sock.close()
    assert lost_at is not None and lost_at - t_quiet <= 3.0 + 0.5
    assert s[2]["online"] is False and s[2]["link"] == "lost"
    assert s[1]["link"] == "up" and s[3]["link"] == "up"


def test_the_vehicles_own_address_takes_the_udpin_link_back_and_a_second_claimant_is_counted():
    """Vehicle 1 talks from address A; it falls silent past the link timeout and B, also
    claiming sysid 1, takes the link; when A talks again it takes the link back, and B's
    heartbeats from then on are counted as spoofed_sysid."""
    from .live import Mavkin

    port = free_port(socket.SOCK_DGRAM)
    a, b = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for s in (a, b):
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.02)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def hb():
        return mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav)

    def heard(s):
        got = []
        try:
            while True:
                got.append(s.recv(65535))
        except TimeoutError:
            return got

    def talk(senders, seconds, until=None):
        """Heartbeats from ``senders`` at 10 Hz for ``seconds`` (or until ``until(got_a,
        got_b)`` holds); what A and B heard meanwhile."""
        out = {id(s): [] for s in (a, b)}
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for s in senders:
                s.sendto(hb(), ("127.0.0.1", port))
            for s in (a, b):
                out[id(s)] += heard(s)
            if until is not None and until(len(out[id(a)]), len(out[id(b)])):
                break
            time.sleep(0.1)
        return len(out[id(a)]), len(out[id(b)])

    with Mavkin("run", f"udpin:127.0.0.1:{port}", "--no-zenoh") as mk:
        mk.wait_up()
        got_a, got_b = talk([a], 2.0, until=lambda got_a, _: got_a > 0)
        assert got_a > 0 and got_b == 0  # A is the peer
        # A silent past the 3 s timeout: B takes the link (not before)
        t0 = time.monotonic()
        got_a, got_b = talk([b], 5.0, until=lambda _, got_b: got_b > 0)
        assert got_b > 0 and time.monotonic() - t0 > 2.5
        talk([a, b], 1.0)  # A is back: it takes the link back
        got_a, got_b = talk([a, b], 2.0)
        link = mk.api("/api/health")["ingest"]["link"]
        alerts = mk.api("/api/vehicles/1/state")["alerts_active"]
    assert got_a > 0 and got_b == 0
    assert link["peer_returns"] >= 1 and link["spoofed_sysid"] >= 10
    assert link["peer"] == f"127.0.0.1:{a.getsockname()[1]}"
    (spoof,) = [al for al in alerts if al["axis"] == "spoofed_sysid"]
    assert f"127.0.0.1:{b.getsockname()[1]}" in spoof["cause"]

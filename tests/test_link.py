"""Live links on loopback: the simulator endpoint, a fake autopilot built with
real pymavlink, stream requests with their fallback, TCP reconnects, link loss."""

import asyncio
import socket
import threading
import time

import pytest
from mavkin.mavlink.messages import MAV_CMD_SET_MESSAGE_INTERVAL
from mavkin.session import Session
from mavkin.sim import Simulator
from mavkin.sim.serve import serve
from mavkin.sources.link import LinkSource
from mavkin.transport import TransportError, parse_link
from mavkin.vehicle.updates import LinkUpdate
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import live


def free_port(kind=socket.SOCK_DGRAM) -> int:
    return live.free_port(kind)


async def run_until(source, cond, timeout=15.0, session=None):
    """Pump ``source`` until ``cond(hub)`` holds; fail after ``timeout`` s."""
    session = session or Session()
    hub = session.hub
    stop = asyncio.Event()
    task = asyncio.create_task(session.pump(source, stop=stop))
    t0 = time.monotonic()
    ok = False
    while time.monotonic() - t0 < timeout and not task.done():
        if cond(hub):
            ok = True
            break
        await asyncio.sleep(0.05)
    stop.set()
    await asyncio.wait_for(task, 5.0)
    return ok, hub


class FakeAutopilot(threading.Thread):
    """A tiny autopilot on UDP or TCP: heartbeats, an IMU stream, answers commands per ``mode``."""

    def __init__(self, mode="ack", transport="udp", port=None, send_heartbeats=True):
        super().__init__(daemon=True)
        self.mode = mode
        self.transport = transport
        self.port = port
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.received = []
        self.stop = threading.Event()
        self.heartbeats = threading.Event()
        self.heartbeats.set() if send_heartbeats else None
        self.talking = threading.Event()  # cleared: the vehicle sends nothing at all
        self.talking.set()
        self.sock = None
        self.conn = None

    def _send(self, msg):
        if not self.talking.is_set():
            return
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        try:
            if self.transport == "udp":
                self.sock.sendto(data, ("127.0.0.1", self.port))
            elif self.conn is not None:
                self.conn.sendall(data)
        except OSError:
            pass

    def _handle(self, data):
        for m in self.parser.parse_buffer(data) or []:
            if m.get_type() == "BAD_DATA":
                continue
            self.received.append(m)
            if m.get_type() == "COMMAND_LONG" and m.command == MAV_CMD_SET_MESSAGE_INTERVAL:
                if self.mode == "ack":
                    self._send(
                        self.mav.command_ack_encode(
                            m.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190
                        )
                    )
                elif self.mode == "capped":  # ArduPlane: no rate above its loop allows
                    ok = m.param2 >= 25_000
                    result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED
                    self._send(self.mav.command_ack_encode(m.command, result, 0, 0, 255, 190))
                elif self.mode == "unsupported":
                    self._send(
                        self.mav.command_ack_encode(
                            m.command, mavlink.MAV_RESULT_UNSUPPORTED, 0, 0, 255, 190
                        )
                    )

    def run(self):
        if self.transport == "udp":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
        else:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind(("127.0.0.1", self.port))
            self.sock.listen(1)
        self.sock.settimeout(0.05)
        t_boot = time.monotonic()
        next_hb = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if self.transport == "tcp" and self.conn is None:
                try:
                    self.conn, _ = self.sock.accept()
                    self.conn.settimeout(0.02)
                except OSError:
                    continue
            if now >= next_hb and self.heartbeats.is_set():
                self._send(self.mav.heartbeat_encode(2, 3, 0, 0, 4))
                next_hb = now + 0.2
            self._send(
                self.mav.attitude_encode(int((now - t_boot) * 1000) + 1000, 0.1, 0.0, 0.0, 0, 0, 0)
            )
            try:
                data = self.sock.recv(4096) if self.transport == "udp" else self.conn.recv(4096)
                if self.transport == "tcp" and not data:
                    self.conn.close()
                    self.conn = None
                    continue
                self._handle(data)
            except (TimeoutError, BlockingIOError):
                pass
            except OSError:
                if self.transport == "tcp" and self.conn is not None:
                    self.conn.close()
                    self.conn = None
        for s in (self.conn, self.sock):
            if s is not None:
                s.close()

    def types(self, name):
        return [m for m in self.received if m.get_type() == name]


def test_live_udp_session_with_the_simulator_endpoint():
    port = free_port()
    sim = Simulator(scenario="hover", seed=1)
    done = threading.Event()
    th = threading.Thread(
        target=serve,
        args=(sim, f"udpout:127.0.0.1:{port}"),
        kwargs={"duration": 30.0, "stop": done},
        daemon=True,
    )
    source = LinkSource(f"udpin:127.0.0.1:{port}", imu_rate=25.0)
    th.start()

    def cond(hub):
        p = hub.vehicles.get(1)
        return p is not None and p.counts.get("ImuSample", 0) > 40 and source.accepted >= 3

    ok, hub = asyncio.run(run_until(source, cond))
    source.shutdown()
    done.set()
    th.join(5)
    assert not th.is_alive()
    assert ok, f"no session: {hub.vehicles}"
    # the simulator honoured our SET_MESSAGE_INTERVAL for RAW_IMU (25 Hz)
    assert sim.interval_overrides.get("RAW_IMU") == pytest.approx(0.04)
    assert source.stream_mode == "interval"
    assert hub.vehicles[1].counts["AttitudeReport"] > 0


@pytest.mark.parametrize("mode", ["ack", "silent", "unsupported"])
def test_gcs_heartbeat_stream_requests_and_fallback(mode):
    ap = FakeAutopilot(mode=mode)
    port = free_port()
    ap.port = port
    source = LinkSource(f"udpin:127.0.0.1:{port}", imu_rate=40.0, ack_timeout=0.5)
    ap.start()

    def cond(_hub):
        if not [m for m in ap.types("HEARTBEAT") if m.get_srcSystem() == 255]:
            return False
        if mode == "ack":
            return len(ap.types("COMMAND_LONG")) >= 10
        return len(ap.types("REQUEST_DATA_STREAM")) >= 5

    ok, _ = asyncio.run(run_until(source, cond, timeout=10))
    ap.stop.set()
    ap.join(2)
    source.shutdown()
    assert ok
    hbs = [m for m in ap.types("HEARTBEAT") if m.get_srcSystem() == 255]
    assert hbs and all(
        m.type == mavlink.MAV_TYPE_GCS and m.autopilot == mavlink.MAV_AUTOPILOT_INVALID for m in hbs
    )
    every = ap.types("COMMAND_LONG")
    # the firmware first, once, then the streams one at a time
    assert every[0].command == mavlink.MAV_CMD_REQUEST_MESSAGE
    assert int(every[0].param1) == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    cmds = [c for c in every if c.command != mavlink.MAV_CMD_REQUEST_MESSAGE]
    assert cmds and cmds[0].command == MAV_CMD_SET_MESSAGE_INTERVAL and cmds[0].target_system == 1
    if mode == "ack":
        ids = {int(c.param1) for c in cmds}
        assert mavlink.MAVLINK_MSG_ID_RAW_IMU in ids and mavlink.MAVLINK_MSG_ID_ATTITUDE in ids
        # an ArduPilot heartbeat: its HIGHRES_IMU is not the sample stream, not asked for
        assert mavlink.MAVLINK_MSG_ID_HIGHRES_IMU not in ids
        raw = next(c for c in cmds if int(c.param1) == mavlink.MAVLINK_MSG_ID_RAW_IMU)
        assert raw.param2 == pytest.approx(25_000)  # 40 Hz
        assert not ap.types("REQUEST_DATA_STREAM")
    else:
        assert source.stream_mode == "data_stream"
        rds = ap.types("REQUEST_DATA_STREAM")
        assert {m.req_stream_id for m in rds} >= {1, 2, 6, 10, 11}
        assert all(m.start_stop == 1 for m in rds)


def test_link_loss_is_reported_and_streams_are_asked_again():
    ap = FakeAutopilot(mode="ack")
    port = free_port()
    ap.port = port
    source = LinkSource(f"udpin:127.0.0.1:{port}", link_timeout=0.5, ack_timeout=0.3)
    statuses = []
    session = Session()
    session.hub.subscribe(
        lambda sysid, u: statuses.append(u.state) if isinstance(u, LinkUpdate) else None
    )
    ap.start()
    phase = {"n": 0}

    def cond(h):
        if phase["n"] == 0 and "up" in statuses and source.requests_sent >= 3:
            ap.talking.clear()  # the vehicle goes quiet
            phase["n"] = 1
            phase["sent"] = source.requests_sent
        elif phase["n"] == 1 and "lost" in statuses:
            assert h.vehicles[1].status()["link"] == "lost"  # visible while it lasts
            ap.talking.set()
            phase["n"] = 2
            phase["resumed"] = time.monotonic()
        elif phase["n"] == 2 and statuses.count("up") >= 2 and "up_again" not in phase:
            phase["up_again"] = time.monotonic()
        elif "up_again" in phase and source.requests_sent > phase["sent"]:
            return True
        return False

    ok, hub = asyncio.run(run_until(source, cond, timeout=15, session=session))
    ap.stop.set()
    ap.join(2)
    source.shutdown()
    assert ok, statuses
    assert hub.vehicles[1].link_state == "up"
    # recovery within 2 s of the vehicle speaking again (the cond loop polls every 50 ms)
    assert phase["up_again"] - phase["resumed"] < 2.0


def test_tcp_client_reconnects_after_the_peer_restarts():
    port = free_port(socket.SOCK_STREAM)
    ap = FakeAutopilot(mode="ack", transport="tcp", port=port)
    ap.start()
    source = LinkSource(f"tcp:127.0.0.1:{port}")
    seen = {}

    def cond(hub):
        p = hub.vehicles.get(1)
        n = p.counts.get("AttitudeReport", 0) if p else 0
        if "restarted" not in seen and n > 20:
            ap.stop.set()
            ap.join(2)  # the peer closes: our side sees the reset
            seen["before"] = n
            new = FakeAutopilot(mode="ack", transport="tcp", port=port)
            new.start()
            seen["restarted"] = new
            seen["t_restart"] = time.monotonic()
        if "restarted" in seen and "t_back" not in seen and n > seen["before"]:
            seen["t_back"] = time.monotonic()
        return "restarted" in seen and n > seen["before"] + 20

    ok, _ = asyncio.run(run_until(source, cond, timeout=20))
    seen.get("restarted") and seen["restarted"].stop.set()
    source.shutdown()
    assert ok
    assert source.transport.reconnects >= 1
    # data flows again within 2 s of the peer's restart (retries back off to at most 1 s)
    assert seen["t_back"] - seen["t_restart"] < 2.0


def test_bad_connection_strings_are_explained():
    for bad in ("udpin:nowhere", "tcp:host:99999", "foo:1:2", "ttyUSB0"):
        with pytest.raises(TransportError) as info:
            parse_link(bad)
        assert repr(bad) in str(info.value) and "udpin:HOST:PORT" in str(info.value)
    assert parse_link("/dev/ttyACM0,57600").baud == 57600
    assert parse_link("udp:0.0.0.0:14550").kind == "udpin"


def test_serial_link_over_a_pseudo_terminal():
    import os
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    device = os.ttyname(slave)
    sim = Simulator(scenario="hover", seed=3)
    frames = [b for _, b in sim.frames(3)]
    stop = threading.Event()
    got_from_gcs = bytearray()

    def autopilot():
        # a serial autopilot: writes its stream to the line and reads what the GCS sends
        os.set_blocking(master, False)
        for f in frames:
            if stop.is_set():
                break
            os.write(master, f)
            try:
                got_from_gcs.extend(os.read(master, 4096))
            except BlockingIOError:
                pass
            time.sleep(0.001)

    th = threading.Thread(target=autopilot, daemon=True)
    source = LinkSource(f"{device},57600")
    th.start()

    def cond(hub):
        p = hub.vehicles.get(1)
        return p is not None and p.counts.get("ImuSample", 0) >= 100 and len(got_from_gcs) > 0

    ok, hub = asyncio.run(run_until(source, cond, timeout=15))
    stop.set()
    th.join(5)
    source.shutdown()
    os.close(master)
    os.close(slave)
    assert ok
    assert hub.vehicles[1].counts["AttitudeReport"] > 50
    # the ground station's heartbeat went down the serial line
    from mavkin.mavlink.framing import Framer
    from mavkin.mavlink.messages import MSG_NAME

    sent = Framer().feed(bytes(got_from_gcs))
    assert "HEARTBEAT" in {MSG_NAME[f.msgid] for f in sent}


def test_tcp_server_link_with_the_simulator_connecting_to_it():
    port = free_port(socket.SOCK_STREAM)
    source = LinkSource(f"tcpin:127.0.0.1:{port}")  # mavkin listens
    done = threading.Event()
    sim = Simulator(scenario="rover", seed=4)
    th = threading.Thread(
        target=serve,
        args=(sim, f"tcp:127.0.0.1:{port}"),
        kwargs={"duration": 30.0, "stop": done},
        daemon=True,
    )
    th.start()

    def cond(hub):
        p = hub.vehicles.get(1)
        return p is not None and p.counts.get("ImuSample", 0) > 40 and source.accepted >= 2

    ok, hub = asyncio.run(run_until(source, cond))
    done.set()
    th.join(5)
    source.shutdown()
    assert ok
    assert hub.vehicles[1].vehicle_type == 10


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

    def talk(senders, seconds):
        out = {id(s): [] for s in (a, b)}
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for s in senders:
                s.sendto(hb(), ("127.0.0.1", port))
            for s in (a, b):
                out[id(s)] += heard(s)
            time.sleep(0.1)
        return len(out[id(a)]), len(out[id(b)])

    with Mavkin("run", f"udpin:127.0.0.1:{port}", "--no-zenoh") as mk:
        mk.wait_up()
        got_a, got_b = talk([a], 2.0)
        assert got_a > 0 and got_b == 0  # A is the peer
        got_a, got_b = talk([b], 5.0)  # A silent past the 3 s timeout: B takes the link
        assert got_b > 0
        talk([a, b], 1.0)  # A is back: it takes the link back
        got_a, got_b = talk([a, b], 2.0)
        link = mk.api("/api/health")["ingest"]["link"]
        alerts = mk.api("/api/vehicles/1/state")["alerts_active"]
    assert got_a > 0 and got_b == 0
    assert link["peer_returns"] >= 1 and link["spoofed_sysid"] >= 10
    assert link["peer"] == f"127.0.0.1:{a.getsockname()[1]}"
    (spoof,) = [al for al in alerts if al["axis"] == "spoofed_sysid"]
    assert f"127.0.0.1:{b.getsockname()[1]}" in spoof["cause"]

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

from .fake_autopilot import FakeAutopilot, free_port, run_until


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
    # and the parameters mavkin uses, by name, once (an ArduPilot heartbeat: its names)
    asked = sorted(m.param_id for m in ap.types("PARAM_REQUEST_READ"))
    assert asked == ["AHRS_TRIM_X", "AHRS_TRIM_Y", "INS_GYRO_FILTER"], asked
    assert all(m.param_index == -1 and m.target_system == 1 for m in ap.types("PARAM_REQUEST_READ"))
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

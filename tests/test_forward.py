"""Forwarding (``mavkin run LINK --out ENDPOINT``) with real sockets on loopback: a vehicle
the test plays with pymavlink bytes, mavkin as a real process, a pymavlink "GCS" on the
endpoint; and a client that stops reading while a simulated vehicle streams."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .live import ROOT, Mavkin, free_port, wait_for


def _udp(port: int | None = None) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", port or 0))
    s.settimeout(0.05)
    return s


def _drain(sock: socket.socket, seconds: float) -> list[bytes]:
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            out.append(sock.recv(65535))
        except TimeoutError:
            pass
    return out


def _msgs(datagrams: list[bytes]) -> list:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = []
    for d in datagrams:
        out += [m for m in parser.parse_buffer(d) or [] if m.get_type() != "BAD_DATA"]
    return out


def test_every_byte_goes_both_ways_and_a_command_is_answered():
    vport, gport = free_port(socket.SOCK_DGRAM), free_port(socket.SOCK_DGRAM)
    vehicle, gcs = _udp(), _udp()
    vmav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    gmav = mavlink.MAVLink(None, srcSystem=250, srcComponent=190)
    with Mavkin(
        "run", f"udpin:127.0.0.1:{vport}", "--out", f"udpin:127.0.0.1:{gport}", "--no-zenoh"
    ) as mk:
        mk.wait_up()
        hb = vmav.heartbeat_encode(2, 3, 0, 0, 4).pack(vmav)
        vehicle.sendto(hb, ("127.0.0.1", vport))  # mavkin locks onto the vehicle
        wait_for(lambda: 1 in mk.api("/api/health")["vehicles"], 10, what="the vehicle")
        # the GCS speaks first: the endpoint answers whoever last sent to it
        gcs_hb = gmav.heartbeat_encode(6, 8, 0, 0, 4).pack(gmav)
        gcs.sendto(gcs_hb, ("127.0.0.1", gport))
        got = wait_for(
            lambda: [d for d in _drain(vehicle, 0.1) if d == gcs_hb], 10, what="the GCS's heartbeat"
        )
        assert got == [gcs_hb]  # byte for byte, sequence number and all
        # the vehicle's frames, MAVLink 1 and 2 and a signed-looking mix of sizes
        sent = []
        for k in range(300):
            m = vmav.raw_imu_encode(k * 20_000, k, -k, -1000, 1, 2, 3, 224, 80, -528, 0, 0)
            sent.append(m.pack(vmav, force_mavlink1=k % 3 == 0))
            vehicle.sendto(sent[-1], ("127.0.0.1", vport))
            if k % 50 == 0:
                time.sleep(0.01)  # no burst beyond a socket buffer
        received = []
        wait_for(
            lambda: received.extend(_drain(gcs, 0.1)) or len([d for d in received if d in sent]) >= 300,
            10,
            what="the vehicle's frames at the GCS",
        )  # fmt: skip
        assert [d for d in received if d in set(sent)] == sent  # every one, in order
        # a COMMAND_LONG from the GCS reaches the vehicle, its ACK comes back
        cmd = gmav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gmav)
        gcs.sendto(cmd, ("127.0.0.1", gport))
        wait_for(lambda: cmd in _drain(vehicle, 0.1), 10, what="the GCS's command at the vehicle")
        ack = vmav.command_ack_encode(400, 0, 0, 0, 250, 190).pack(vmav)
        vehicle.sendto(ack, ("127.0.0.1", vport))
        wait_for(lambda: ack in _drain(gcs, 0.1), 10, what="the ACK at the GCS")
        fwd = mk.api("/api/health")["forwarding"]
    (ep,) = fwd
    assert ep["endpoint"] == f"udpin:127.0.0.1:{gport}" and ep["dropped_chunks"] == 0
    assert ep["to_endpoint"]["chunks"] >= 302 and ep["from_endpoint"]["chunks"] == 2


def test_a_client_that_stops_reading_slows_nobody():
    """A TCP client of ``--out tcpin:`` that never reads, while a simulated vehicle
    streams at 8x: ingestion keeps the vehicle's rate; the endpoint loses what does not
    fit (counted), or drops the client."""
    vport, gport = free_port(socket.SOCK_DGRAM), free_port()
    sim = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "sim", "--serve", f"udpout:127.0.0.1:{vport}",
         "--speed", "8", "--duration", "120"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        with Mavkin(
            "run", f"udpin:127.0.0.1:{vport}", "--out", f"tcpin:127.0.0.1:{gport}", "--no-zenoh"
        ) as mk:
            mk.wait_up()

            def vehicle_t():
                return (mk.api("/api/vehicles/1/state").get("status") or {}).get("t") or 0.0

            def endpoint():
                return mk.api("/api/health")["forwarding"][0]

            wait_for(lambda: vehicle_t() > 20.0, 30, what="the simulated vehicle's stream")
            lost0 = mk.api("/api/health")["ingest"]["sequence"]["1/1"]["lost"]
            client = socket.socket()
            client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            client.connect(("127.0.0.1", gport))  # and never reads
            # how far ingestion falls behind the simulator's clock, from the connection
            # until the endpoint has been full for 2 s (polled every 50 ms)
            v0, t0 = vehicle_t(), time.monotonic()
            lag, full_at = 0.0, None
            deadline = t0 + 60
            while full_at is None or time.monotonic() < full_at + 2.0:
                assert time.monotonic() < deadline, f"the endpoint never filled: {endpoint()}"
                behind = (time.monotonic() - t0) - (vehicle_t() - v0) / 8.0
                lag = max(lag, behind)
                e = endpoint()
                if full_at is None and (e["dropped_chunks"] > 0 or e["status"] != "up"):
                    full_at = time.monotonic()
                time.sleep(0.05)
            status = mk.api("/api/vehicles/1/state")["status"]
            health = mk.api("/api/health")
            client.close()
        (ep,) = health["forwarding"]
        # the vehicle's clock as mavkin ingests it keeps the simulator's 8x: nothing waits
        # (a status every 1/8 s of host time, so 0.3 s is two statuses and some)
        assert lag < 0.3, lag
        assert status["imu_rate_hz"] == pytest.approx(50.0, rel=0.05)
        assert health["ingest"]["sequence"]["1/1"]["lost"] == lost0  # none while it drops
        assert ep["dropped_chunks"] > 0 or ep["status"] != "up", ep
    finally:
        sim.terminate()
        sim.wait(10)


def _kinds(datagrams) -> set[str]:
    return {m.get_type() for m in _msgs(datagrams)}


def test_passive_sends_the_vehicle_not_one_byte_and_names_what_it_lacks():
    """With --passive mavkin only listens: over 4 s of a vehicle's heartbeats and a 10 Hz
    RAW_IMU, the vehicle's socket receives nothing, and status names RAW_IMU among the
    streams under the rate mavkin would ask. The same without --passive gets heartbeats."""
    for passive in (True, False):
        vport = free_port(socket.SOCK_DGRAM)
        vehicle = _udp()
        vmav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        args = ["run", f"udpin:127.0.0.1:{vport}", "--no-zenoh"] + (
            ["--passive"] if passive else []
        )
        with Mavkin(*args) as mk:
            mk.wait_up()
            heard = []
            for k in range(40):  # 4 s: heartbeats at 1 Hz, RAW_IMU at 10 Hz
                if k % 10 == 0:
                    vehicle.sendto(
                        vmav.heartbeat_encode(2, 3, 0, 0, 4).pack(vmav), ("127.0.0.1", vport)
                    )
                m = vmav.raw_imu_encode(k * 100_000, 0, 0, -1000, 0, 0, 0, 224, 80, -528, 0, 0)
                vehicle.sendto(m.pack(vmav), ("127.0.0.1", vport))
                heard += _drain(vehicle, 0.1)
                if not passive and {"HEARTBEAT", "COMMAND_LONG"} <= _kinds(heard):
                    break  # what the vehicle was to hear has come: no need of the 4 s
            link = mk.api("/api/vehicles/1/state")["status"]["link_stats"]
        if passive:
            assert heard == []
            lacking = {x["message"]: x for x in link["streams_lacking"]}
            assert lacking["RAW_IMU"]["rate_hz"] == pytest.approx(10.0, rel=0.1)
            assert lacking["RAW_IMU"]["wanted_hz"] == 50.0 and "ATTITUDE" in lacking
            assert "SIM_STATE" not in lacking  # only a simulator has it
        else:
            kinds = _kinds(heard)
            assert "HEARTBEAT" in kinds and "COMMAND_LONG" in kinds

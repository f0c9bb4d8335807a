"""``mavkin run --record`` under load: a 400 Hz IMU stream over UDP for a sustained run, the
service stopped by SIGTERM while the stream still flows; the recording holds every frame
mavkin received, byte for byte, in order."""

from __future__ import annotations

import re
import socket
import threading
import time

from mavkin.sim import SimConfig, Simulator

from .live import Mavkin, free_port, get_json, wait_for

SECONDS = 4.0  # of real time at 400 Hz IMU, 50 Hz attitude and truth, 5 Hz GPS


def tlog_packets(path) -> list[bytes]:
    """The packets of a tlog, read here with the format's own rule (8-byte big-endian
    timestamp, then one MAVLink packet whose length its header gives)."""
    data = open(path, "rb").read()
    out, i = [], 0
    while i < len(data):
        p = i + 8
        n = (
            8 + data[p + 1]
            if data[p] == 0xFE
            else 12 + data[p + 1] + (13 if data[p + 2] & 1 else 0)
        )
        out.append(data[p : p + n])
        i = p + n
    assert i == len(data), "the recording ends inside a record"
    return out


def test_a_400_hz_recording_holds_every_frame_received_across_sigterm(tmp_path):
    sim = Simulator(SimConfig(scenario="square", imu_rate=400.0, seed=4))
    frames = [raw for _, raw in sim.frames(SECONDS + 5.0)]
    udp = free_port(socket.SOCK_DGRAM)
    rec = tmp_path / "load.tlog"
    m = Mavkin("run", f"udpin:127.0.0.1:{udp}", "--record", str(rec), "--no-zenoh").wait_up()
    sent = []
    stop = threading.Event()

    def sender():
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.monotonic()
        rate = len(frames) / (SECONDS + 5.0)  # frames per second of the stream
        for i, raw in enumerate(frames):
            if stop.is_set():
                break
            lag = t0 + i / rate - time.monotonic()
            if lag > 0:
                time.sleep(lag)
            sock.sendto(raw, ("127.0.0.1", udp))
            sent.append(raw)
        sock.close()

    th = threading.Thread(target=sender)
    th.start()
    try:
        time.sleep(SECONDS)  # the stream is real time: this is its pace, not a wait
        framed = get_json(m.url + "/api/health")["ingest"]["framing"]["frames"]
        assert m.stop() == 0, m.stderr  # SIGTERM while the stream still flows
    finally:
        stop.set()
        th.join(10)
    n_sent = len(sent)
    got = tlog_packets(rec)
    said = int(re.search(r"recorded (\d+) frames", m.stderr).group(1))
    assert said == len(got)  # what it says it wrote is what is in the file
    assert framed <= len(got) <= n_sent  # everything framed before SIGTERM is in it
    assert got == sent[: len(got)]  # byte for byte, in order, nothing lost or duplicated
    imu = sum(1 for p in got if p[7] == 27)
    assert imu > 0.9 * 400 * (SECONDS - 1.0)  # the IMU really ran at 400 Hz throughout


def test_a_full_disk_stops_the_recording_with_one_line_and_ingestion_goes_on():
    """/dev/full refuses every write with ENOSPC, as a full disk does: one line says the
    recording stopped, health says so too, ingestion goes on, no traceback, exit 0."""
    with Mavkin("run", "sim", "--no-zenoh", "--record", "/dev/full") as mk:
        mk.wait_up()

        def failed():
            return get_json(mk.url + "/api/health")["recording"]["failed"]

        why = wait_for(failed, 20, what="the recording's failure")
        assert "No space left on device" in why and "/dev/full" in why
        f0 = get_json(mk.url + "/api/health")["ingest"]["framing"]["frames"]
        wait_for(lambda: get_json(mk.url + "/api/health")["ingest"]["framing"]["frames"] > f0 + 100,
                 10, what="ingestion going on")  # fmt: skip
        rec = get_json(mk.url + "/api/health")["recording"]
        assert rec["lost"] > 0
    assert mk.proc.returncode == 0
    assert "Traceback" not in mk.stderr
    assert [ln for ln in mk.stderr.splitlines() if "No space left" in ln] == [f"mavkin: {why}"]

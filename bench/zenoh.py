"""Zenoh outlet: latency and cost, measured on loopback in one run.

1. Latency: a simulated vehicle (RAW_IMU at 200 Hz) is sent as UDP datagrams,
   in real time, to ``mavkin run udpin:...`` (a real process, zenoh client of a
   router in this process, ``--zenoh-rate 0``); a subscriber here times each
   estimate sample from the moment the datagram carrying its IMU sample was
   sent. Prints p50 / p99 / max (goal: p99 <= 2 ms).
2. Cost: the same simulator frames through a Session in this process, with
   the zenoh publisher attached (rate 0, nobody listening, and the router
   gone) vs not attached: wall time per IMU sample and the ratio.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from importlib.metadata import version

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from mavkin.outlets.zenoh.options import ZenohOptions, open_session  # noqa: E402
from mavkin.outlets.zenoh.publisher import ZenohPublisher  # noqa: E402
from mavkin.session import Session  # noqa: E402
from mavkin.sim import Simulator  # noqa: E402
from mavkin.vehicle.pipeline import PipelineSettings  # noqa: E402

from bench._live import LatencyProbe, LiveNode, free_port, raw_imu_time_usec  # noqa: E402
from bench._timing import median_time, record  # noqa: E402

SECONDS = float(os.environ.get("MAVKIN_BENCH_ZENOH_S", 15))
RAW_IMU = 27


def latency() -> list[float]:
    node = LiveNode(zenoh_rate=0)
    udp, sub_session = node.udp, node.session
    probe = LatencyProbe(sub_session)
    time.sleep(2.0)  # the service starts (imports, zenoh session)
    sim = Simulator(scenario="square", seed=1, imu_rate=200.0)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    start = time.perf_counter()
    for t, raw in sim.frames(SECONDS + 5.0):
        delay = start + t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        t_usec = raw_imu_time_usec(raw)
        if t_usec is not None and t > 5.0:  # after the filter has aligned
            probe.sent(t_usec)
        sock.sendto(raw, ("127.0.0.1", udp))
    time.sleep(0.5)
    lat = probe.close()
    node.close()
    return lat


def cost() -> tuple[float, float, float, int]:
    frames = list(Simulator(scenario="square", seed=1, imu_rate=200.0).frames(60.0))
    n_imu = sum(1 for _, raw in frames if raw[7] == RAW_IMU)

    def run(with_zenoh: bool, gone: bool = False) -> None:
        s = Session(PipelineSettings(publish_rate_hz=0.0))
        pub = zs = None
        if with_zenoh:
            # nobody listening; with ``gone``, the peer it is told to reach is not there
            connect = [f"tcp/127.0.0.1:{free_port()}"] if gone else []
            zs = open_session(ZenohOptions(mode="peer", connect=connect, scouting=False))
            pub = ZenohPublisher(zs, "mavkin-bench")
            s.hub.subscribe(pub)
        s.feed(frames)
        if pub is not None:
            pub.flush(30.0)
            pub.close()
            zs.close()

    off = median_time(lambda: run(False), repeat=3)
    on = median_time(lambda: run(True), repeat=3)
    gone = median_time(lambda: run(True, gone=True), repeat=3)
    return off, on, gone, n_imu


def main() -> None:
    print(f"eclipse-zenoh {version('eclipse-zenoh')}, {os.cpu_count()} cores")
    lat = sorted(latency())
    if lat:
        p = lambda q: lat[min(len(lat) - 1, int(q * len(lat)))] * 1e3  # noqa: E731
        print(
            f"datagram -> zenoh subscriber, 200 Hz IMU, {len(lat)} samples: p50 {p(0.5):.2f} ms, "
            f"p99 {p(0.99):.2f} ms, max {lat[-1] * 1e3:.2f} ms (goal p99 <= 2 ms)"
        )
        record("zenoh latency, datagram to subscriber, p99", p(0.99), "ms", goal="<= 2 ms")
    else:
        print("no latency samples (the service did not publish)")
    off, on, gone, n = cost()
    print(
        f"pipeline per IMU sample: zenoh off {off / n * 1e6:.1f} us, on (every sample) "
        f"{on / n * 1e6:.1f} us ({on / off:.2f}x), peers unreachable {gone / n * 1e6:.1f} us "
        f"({gone / off:.2f}x); medians of 3 over {n} samples"
    )
    record("zenoh publishing every sample, per IMU sample", on / n * 1e6, "us", ratio=off / on,
           baseline="the same pipeline, zenoh off")  # fmt: skip


if __name__ == "__main__":
    main()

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

from bench._live import (  # noqa: E402
    LatencyProbe,
    LiveNode,
    RelayNode,
    free_port,
    raw_imu_time_usec,
)
from bench._timing import median_time, record  # noqa: E402

SECONDS = float(os.environ.get("MAVKIN_BENCH_ZENOH_S", 15))
RAW_IMU = 27


def latency(node) -> list[float]:
    """Seconds from each RAW_IMU datagram's sending to its estimate on zenoh, through
    ``node`` (a :class:`LiveNode` running ``mavkin run``, or the bare :class:`RelayNode`)."""
    # made before the clock starts: the simulator makes a second of frames at a time, and
    # making them while sending held back each second's first frames, then sent them in
    # a burst that waited in the service's queue (this bench's p99 was 8-12 ms so)
    frames = list(Simulator(scenario="square", seed=1, imu_rate=200.0).frames(SECONDS + 5.0))
    probe = LatencyProbe(node.session)
    time.sleep(2.0)  # the service starts (imports, zenoh session)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    start = time.perf_counter()
    for t, raw in frames:
        delay = start + t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        t_usec = raw_imu_time_usec(raw)
        if t_usec is not None and t > 5.0:  # after the filter has aligned
            probe.sent(t_usec)
        sock.sendto(raw, ("127.0.0.1", node.udp))
    time.sleep(0.5)
    lat = probe.close()
    node.close()
    return sorted(lat)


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
    lat = latency(LiveNode(zenoh_rate=0))
    base = latency(RelayNode())
    if lat and base:
        p = lambda x, q: x[min(len(x) - 1, int(q * len(x)))] * 1e3  # noqa: E731
        print(
            f"datagram -> zenoh subscriber, 200 Hz IMU, {len(lat)} samples: p50 {p(lat, 0.5):.2f} "
            f"ms, p99 {p(lat, 0.99):.2f} ms, max {lat[-1] * 1e3:.2f} ms (goal p99 <= 2 ms)"
        )
        print(
            f"  baseline, a bare relay (datagram straight to zenoh, bench/_relay.py): p50 "
            f"{p(base, 0.5):.2f} ms, p99 {p(base, 0.99):.2f} ms; mavkin's p99 "
            f"{p(lat, 0.99) / p(base, 0.99):.2f}x the relay's"
        )
        record("zenoh latency, datagram to subscriber, p99", p(lat, 0.99), "ms",
               ratio=p(base, 0.99) / p(lat, 0.99), baseline="a bare datagram-to-zenoh relay",
               goal="<= 2 ms")  # fmt: skip
    else:
        print("no latency samples (the service or the relay did not publish)")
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

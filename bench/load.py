"""Vehicles per core: N simulated vehicles over UDP loopback into one ``mavkin run``.

For each N: the frames of N simulated vehicles are made beforehand and sent in real time
from this process to ``mavkin run udpin:...`` (zenoh client of a router here, estimates at
10 Hz). Printed: datagrams sent vs framed by mavkin, datagrams dropped before ingestion
(at mavkin's hand-over, or in the kernel's full UDP buffer: both are counted),
mavkin's CPU share (of one core), and the latency of vehicle 1's published estimates from
the datagram that carried their IMU sample (p50 / p99). Goal: 100 vehicles on one core
with no drops.

Then the same frames of the largest N replayed as fast as possible through ``mavkin run
FILE.tlog --speed 0`` (same zenoh settings): its CPU per vehicle-second gives the
vehicles one core holds with no real-time sender beside it and no drop dynamics, as a
ratio to pymavlink's bare ``parse_buffer`` of the same bytes in this run (so a slow spell
of the machine moves both). It is an upper bound of the live figure: a tlog is read in
large chunks, not a datagram a system call.

Each vehicle sends what a real one's link carries (``mavkin sim --telemetry vehicle``):
RAW_IMU and ATTITUDE at 50 Hz, AHRS2, GLOBAL_POSITION_INT and VFR_HUD at 10 Hz, GPS_RAW_INT
at 5 Hz, health at 1-2 Hz. ``MAVKIN_BENCH_TELEMETRY=sitl`` adds SIM_STATE truth and
ATTITUDE_QUATERNION at 50 Hz (as SITL sends them), which more than double the messages.
"""

from __future__ import annotations

import os
import socket
import sys
import tempfile
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from mavkin.sim import Simulator  # noqa: E402
from mavkin.sim.serve import merged_frames  # noqa: E402
from mavkin.sim.simulator import EPOCH0  # noqa: E402
from mavkin.sources.tlog import TlogWriter  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from bench._live import LatencyProbe, LiveNode, cpu_seconds, health, raw_imu_time_usec  # noqa: E402
from bench._timing import record  # noqa: E402

SECONDS = float(os.environ.get("MAVKIN_BENCH_LOAD_S", 15))
TELEMETRY = os.environ.get("MAVKIN_BENCH_TELEMETRY", "vehicle")
COUNTS = [int(n) for n in os.environ.get("MAVKIN_BENCH_VEHICLES", "10,50,100").split(",")]


def fleet_frames(n: int, seconds: float) -> list[tuple[float, bytes]]:
    sitl = TELEMETRY == "sitl"
    sims = [
        Simulator(scenario="square", seed=i, sysid=i + 1, truth=sitl, attitude_quaternion=sitl)
        for i in range(n)
    ]
    return list(merged_frames(sims, seconds, block=10.0))


def replayed(n: int, frames: list[tuple[float, bytes]]) -> str:
    """Vehicles a core holds, from the CPU of a replay of ``frames`` as fast as possible."""
    seconds = frames[-1][0] - frames[0][0]
    path = os.path.join(tempfile.mkdtemp(), "fleet.tlog")
    w = TlogWriter(path)
    for t, raw in frames:
        w.write(EPOCH0 + t, raw)
    w.close()
    blob = b"".join(raw for _, raw in frames)
    t0 = time.process_time()
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    p.parse_buffer(blob)
    bare = time.process_time() - t0
    node = LiveNode(zenoh_rate=10, source=path)
    cpu0 = f0 = cpu1 = None
    last = -1
    for _ in range(1200):  # at most 10 minutes; ends when the frame count stops
        time.sleep(0.5)
        try:
            f = health(node.http)["ingest"]["framing"]["frames"]
        except OSError:
            continue
        if cpu0 is None:
            if f > 0:
                cpu0, f0 = cpu_seconds(node.proc.pid), f
            continue
        if f == last:
            break
        last, cpu1 = f, cpu_seconds(node.proc.pid)
    node.close()
    if cpu1 is None:
        raise SystemExit("bench/load.py: the replay never started (see mavkin run's stderr)")
    cpu = cpu1 - cpu0
    if cpu <= 0.0 or last <= f0:
        raise SystemExit(
            "bench/load.py: the replay was over before it could be measured (it polls every "
            "0.5 s); give it more vehicles or seconds (MAVKIN_BENCH_VEHICLES, MAVKIN_BENCH_LOAD_S)"
        )
    per_vehicle_s = cpu / ((last - f0) / len(frames) * seconds * n)  # CPU s per vehicle-s
    ratio = (bare / len(frames)) / (cpu / (last - f0))
    record(f"{n} vehicles replayed: vehicles a core holds", 1.0 / per_vehicle_s, "vehicles",
           ratio=ratio, baseline="pymavlink parse_buffer per frame", goal=">= 100")  # fmt: skip
    return (
        f"{n:4d} vehicles replayed (--speed 0): {last - f0} frames in {cpu:.2f} s of CPU, "
        f"{1e6 * cpu / (last - f0):.1f} us a frame ({ratio:.2f}x a bare parse's "
        f"{1e6 * bare / len(frames):.1f} us): one core holds {1.0 / per_vehicle_s:.0f} vehicles"
    )


def run(n: int) -> str:
    frames = fleet_frames(n, SECONDS + 8.0)
    node = LiveNode(zenoh_rate=10)
    proc, udp, http, sub_s = node.proc, node.udp, node.http, node.session
    probe = LatencyProbe(sub_s)
    for _ in range(100):
        try:
            health(http)
            break
        except OSError:
            time.sleep(0.1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 22)
    start = time.perf_counter()
    sent = 0
    cpu0 = w0 = None
    for t, raw in frames:
        if cpu0 is None and t > 8.0:  # measure after the filters have settled
            cpu0, w0 = cpu_seconds(proc.pid), time.perf_counter()
            frames0 = health(http)["ingest"]["framing"]["frames"]
            sent0 = sent
        delay = start + t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        t_usec = raw_imu_time_usec(raw, sysid=1) if cpu0 is not None else None
        if t_usec is not None:
            probe.sent(t_usec)
        sock.sendto(raw, ("127.0.0.1", udp))
        sent += 1
    time.sleep(1.0)
    wall = time.perf_counter() - w0
    cpu = cpu_seconds(proc.pid) - cpu0
    h = health(http)
    framed = h["ingest"]["framing"]["frames"] - frames0
    dropped = h["ingest"]["queue"]["dropped"]
    lat = probe.close()
    node.close()
    share = cpu / wall
    record(f"{n} live vehicles: mavkin CPU", 100 * share, "% of a core",
           goal="100 vehicles <= 100 %, no drops")  # fmt: skip
    record(f"{n} live vehicles: datagrams framed", 100 * framed / max(1, sent - sent0), "%")
    p = (
        (lambda q: lat[min(len(lat) - 1, int(q * len(lat)))] * 1e3)
        if lat
        else (lambda q: float("nan"))
    )
    return (
        f"{n:4d} vehicles: {sent - sent0:7d} datagrams sent, {framed:7d} framed "
        f"({100 * framed / max(1, sent - sent0):5.1f} %), {dropped} dropped (hand-over or kernel), "
        f"mavkin CPU {100 * cpu / wall:5.1f} % of one core, vehicle 1 latency "
        f"p50 {p(0.5):.1f} ms p99 {p(0.99):.1f} ms ({len(lat)} samples)"
    )


def status_cost(n: int) -> str:
    """What a vehicle's 1 Hz status costs to make (every running score), a minute into a
    square with this load's telemetry: the median of 60, one a simulated second. The
    simulated vehicles start together, so ``n`` of them fall due in one batch."""
    import statistics

    from mavkin import runner
    from mavkin.session import Session

    sitl = TELEMETRY == "sitl"
    frames = list(
        Simulator(scenario="square", seed=0, truth=sitl, attitude_quaternion=sitl).frames(120)
    )
    session = Session()
    half = len(frames) // 2
    session.feed(frames[:half])
    p = session.hub.vehicles[1]
    step = (len(frames) - half) // 60
    times = []
    for k in range(60):
        session.feed(frames[half + k * step : half + (k + 1) * step])
        t0 = time.perf_counter()
        p.status_update()
        times.append(time.perf_counter() - t0)
    ms = 1e3 * statistics.median(times)
    slice_s = getattr(runner, "STATUS_SLICE_S", None)  # None: older code on PYTHONPATH
    made = "at once" if slice_s is None else f"in slices of {1e3 * slice_s:.0f} ms"
    return (
        f"a status: {ms:.2f} ms a vehicle (median of 60); {n} vehicles in step fall due "
        f"together, {n * ms:.0f} ms of the loop, made {made}"
    )


def main() -> None:
    print(f"{os.cpu_count()} cores, {SECONDS:g} s measured per run, {TELEMETRY} telemetry")
    print(status_cost(max(COUNTS)), flush=True)
    for n in COUNTS:
        print(run(n), flush=True)
    n = max(COUNTS)
    print(replayed(n, fleet_frames(n, SECONDS + 8.0)), flush=True)


if __name__ == "__main__":
    main()

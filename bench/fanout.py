"""Websocket fan-out: N dashboard clients at 20 Hz on one ``mavkin run``.

N simulated vehicles stream over UDP loopback into ``mavkin run udpin:``, with
``bench/load.py``'s load: what a real vehicle's link carries (``mavkin sim --telemetry
vehicle``: RAW_IMU and ATTITUDE at 50 Hz, GPS at 5 Hz, ...; ``MAVKIN_BENCH_TELEMETRY=sitl``
adds SIM_STATE truth and ATTITUDE_QUATERNION at 50 Hz). By default their frames are made
beforehand and sent in real time from a child process (``MAVKIN_BENCH_SENDER=frames``, as
``bench/load.py`` does), so that the load costs the cores little besides mavkin;
``MAVKIN_BENCH_SENDER=sim`` runs ``mavkin sim --serve`` instead, which simulates them as
it sends (most of a core at 30 vehicles). First ingestion alone is measured for a window, then with
N websocket clients (tasks of one event loop in this process, each asking for 20 Hz of one
vehicle's state)
for the same window. Printed: each client's received state rate (median and worst), and
ingestion's frame rate with the clients as a ratio to without. Goal: every
client keeps its rate, ingestion within 5 %. Then the same clients beside one vehicle,
where nothing saturates: mavkin's CPU with them less without, a state frame sent (the
fan-out's own cost, which the saturated run cannot show).

    .venv/bin/python bench/fanout.py            # 100 clients, 100 vehicles (the goal's)
    MAVKIN_BENCH_VEHICLES=30 .venv/bin/python bench/fanout.py    # a lighter load
    MAVKIN_BENCH_CLIENTS=20 MAVKIN_BENCH_VEHICLES=1 .venv/bin/python bench/fanout.py
    MAVKIN_BENCH_WS_COMPRESSION=off .venv/bin/python bench/fanout.py   # --no-ws-compression

First, in this process: what a payload costs the store (the hub's subscriber that feeds
the API and the websocket) with the N clients' slots listening, against none (each
client of one vehicle, the payloads of 100 vehicles): a client's cost must not grow
with every vehicle's updates.

Printed too: mavkin's CPU share alone and with the clients, and the CPU of the clients'
own process (the clients are tasks of one event loop) and of the sender over the same
window: the three share the two cores.
"""

from __future__ import annotations

import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

from bench._live import cpu_seconds, free_port, health  # noqa: E402
from bench._timing import record  # noqa: E402
from bench.load import TELEMETRY, fleet_frames  # noqa: E402

CLIENTS = int(os.environ.get("MAVKIN_BENCH_CLIENTS", 100))
VEHICLES = int(os.environ.get("MAVKIN_BENCH_VEHICLES", 100))  # the goal's load
WINDOW_S = float(os.environ.get("MAVKIN_BENCH_WINDOW_S", 10))
# "off": mavkin run --no-ws-compression (frames sent uncompressed)
COMPRESSION = os.environ.get("MAVKIN_BENCH_WS_COMPRESSION", "on") != "off"
# "both" (the default): one process, then mavkin run --web-process (the clients served by a
# second process); "off" or "on": only the one
WEB_PROCESS = os.environ.get("MAVKIN_BENCH_WEB_PROCESS", "both")
SENDER = os.environ.get("MAVKIN_BENCH_SENDER", "frames")
# the recorded load's length: the start, both windows and the clients' connecting
SPAN_S = 2 * WINDOW_S + 30.0


def _send(frames: list[tuple[float, bytes]], port: int) -> None:
    """The frames in real time to the UDP port (a child process's whole job)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 22)
    start = time.perf_counter()
    for t, raw in frames:
        delay = start + t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        sock.sendto(raw, ("127.0.0.1", port))


def _sender(port: int, vehicles: int):
    """The vehicles' sender: a child process replaying frames made now, or the simulator."""
    if SENDER == "sim":
        return subprocess.Popen(
            [sys.executable, "-m", "mavkin", "sim", "--serve", f"udpout:127.0.0.1:{port}",
             "--vehicles", str(vehicles), "--telemetry", TELEMETRY],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
    import multiprocessing

    frames = fleet_frames(vehicles, SPAN_S)
    # forked before any thread of this process starts (the clients' loop comes later)
    proc = multiprocessing.get_context("fork").Process(target=_send, args=(frames, port))
    proc.start()
    return proc


def _frames(port: int) -> tuple[int, float]:
    """Frames framed so far, and when (monotonic s): with --web-process the counts are
    the ingest process's, up to a tenth of a second old (``health_age_s`` says how old)."""
    now = time.monotonic()
    h = health(port)
    return h["ingest"]["framing"]["frames"], now - (h.get("web_process") or {}).get("health_age_s", 0.0)  # fmt: skip


def _rate(port: int, pids: list[int], seconds: float) -> tuple[float, list[float]]:
    """Frames a second and the CPU share (of one core) of each of ``pids`` over a window."""
    (f0, t0), c0, w0 = _frames(port), [cpu_seconds(p) for p in pids], time.monotonic()
    time.sleep(seconds)  # a measurement window
    (f1, t1), c1 = _frames(port), [cpu_seconds(p) for p in pids]
    dt = time.monotonic() - w0
    return (f1 - f0) / (t1 - t0), [(b - a) / dt for a, b in zip(c0, c1, strict=True)]


async def _clients(http: int, counts: list[int], window: dict, loop) -> None:
    """The clients, as tasks of one event loop (a thread each would spend the benchmark's
    own CPU on switching between a hundred threads): each counts the state frames it
    receives inside the window."""
    from websockets.asyncio.client import connect

    ready = window.setdefault("ready", threading.Event())
    stop = window["stop"] = asyncio.Event()
    delays = window["delays"] = []
    connected = 0

    async def client(i: int) -> None:
        nonlocal connected
        url = f"ws://127.0.0.1:{http}/ws?vehicle=1&rate=20"
        async with connect(url, proxy=None, open_timeout=30, max_size=None) as ws:
            await asyncio.wait_for(ws.recv(), 30)  # hello
            connected += 1
            if connected == len(counts):
                ready.set()
            while not stop.is_set():
                try:
                    frame = json.loads(await asyncio.wait_for(ws.recv(), 1.0))
                except TimeoutError:
                    continue
                t = time.monotonic()
                if frame.get("type") == "state" and window.get("t0", 1e18) <= t <= window.get("t1", 1e18):  # fmt: skip
                    counts[i] += 1
                    # from mavkin's send to here: a backlog at the clients shows as a delay
                    delays.append(time.time() - frame["sent_host"])

    await asyncio.gather(*(client(i) for i in range(len(counts))))


def _payload_rate() -> float:
    """Payloads a second one vehicle sends the store: a simulated minute of this load's
    telemetry through a session, counted at a hub subscriber."""
    from mavkin.session import Session
    from mavkin.sim import Simulator

    sitl = TELEMETRY == "sitl"
    session = Session()
    n = [0]
    session.hub.subscribe(lambda sysid, u: n.__setitem__(0, n[0] + 1))
    sim = Simulator(scenario="square", seed=0, truth=sitl, attitude_quaternion=sitl)
    session.feed(sim.frames(60))
    return n[0] / 60.0


def history_memory() -> None:
    """What a vehicle's history costs each process that holds the store (one, or two with
    --web-process): two simulated minutes of this load's payloads into a store, measured
    with tracemalloc, scaled to the 600 s the ring keeps."""
    import gc
    import tracemalloc

    from mavkin.session import Session
    from mavkin.sim import Simulator
    from mavkin.view.store import HISTORY_S, VehicleStore

    sitl = TELEMETRY == "sitl"
    session = Session()
    payloads = []
    session.hub.subscribe(lambda sysid, u: payloads.append(u.payload()))
    session.feed(
        Simulator(scenario="square", seed=0, truth=sitl, attitude_quaternion=sitl).frames(120)
    )
    store = VehicleStore()
    gc.collect()
    tracemalloc.start()
    for p in payloads:
        store.apply(1, p)
    gc.collect()
    held, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rows = len(store.vehicles[1].history)
    full = held * HISTORY_S / 120.0
    print(f"  a vehicle's history: {held / rows:.0f} bytes a row with its share of the track and latest "
          f"({rows} rows in 120 s); its {HISTORY_S:g} s {full / 1e6:.1f} MB, so {VEHICLES} vehicles' "
          f"{VEHICLES * full / 1e6:,.0f} MB in each process that holds the store")  # fmt: skip


def store_cost() -> None:
    """The store's time a payload with CLIENTS websocket slots listening, against none."""
    from mavkin.outlets.web.routes.ws import Client
    from mavkin.vehicle.updates import EstimateUpdate
    from mavkin.view.store import VehicleStore

    from bench._timing import median_times

    payloads = [(s, EstimateUpdate(k / 50, 0.0).payload()) for k in range(100) for s in range(1, 101)]  # fmt: skip

    def feed(clients: int):
        store = VehicleStore()
        for _ in range(clients):
            store.listeners.append(Client(1).on_payload)

        def run() -> None:
            for sysid, p in payloads:
                store.apply(sysid, p)

        return run

    loop = asyncio.new_event_loop()  # a Client's wake-up event wants one
    asyncio.set_event_loop(loop)
    t = median_times({"none": feed(0), "clients": feed(CLIENTS)}, repeat=7)
    asyncio.set_event_loop(None)
    loop.close()
    with_us, none_us = (1e6 * t[k] / len(payloads) for k in ("clients", "none"))
    rate = _payload_rate()
    share = max(0.0, with_us - none_us) * 1e-6 * rate * VEHICLES
    print(f"  the store a payload: {with_us:.2f} us with {CLIENTS} clients listening, "
          f"{none_us:.2f} us with none ({none_us / with_us:.2f}x); a vehicle makes {rate:.0f} "
          f"payloads a second, so the clients cost {100 * share:.1f} % of a core at "
          f"{VEHICLES} vehicles")  # fmt: skip
    record(f"the store a payload, {CLIENTS} websocket clients listening", with_us, "us",
           ratio=none_us / with_us, baseline="no client listening")  # fmt: skip


def fan_out(vehicles: int, web_process: bool = False) -> dict | None:
    """One measurement: ingestion alone, then with the clients (None, said why, if it
    could not be made)."""
    udp, http = free_port(socket.SOCK_DGRAM), free_port()
    node = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "run", f"udpin:127.0.0.1:{udp}", "--http",
         f"127.0.0.1:{http}", "--status-every", "0", "--no-zenoh", "--max-vehicles", "255",
         *([] if COMPRESSION else ["--no-ws-compression"]),
         *(["--web-process"] if web_process else [])],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    sim = _sender(udp, vehicles)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                if 1 in health(http)["vehicles"]:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                print("the service did not see the simulated vehicle")
                return None
            time.sleep(0.2)
        time.sleep(2.0)  # the filter initialises
        pids = [node.pid]
        if web_process:
            pids.append(health(http)["web_process"]["pid"])
        alone, cpu_alone = _rate(http, pids, WINDOW_S)

        counts = [0] * CLIENTS
        window: dict = {}
        loop = asyncio.new_event_loop()
        clients = threading.Thread(
            target=loop.run_until_complete, args=(_clients(http, counts, window, loop),),
            daemon=True,
        )  # fmt: skip
        clients.start()
        if not window.setdefault("ready", threading.Event()).wait(60):
            print("the websocket clients did not connect")
            return None
        time.sleep(1.0)  # let every client settle into its rate
        window["t0"] = time.monotonic()
        window["t1"] = window["t0"] + WINDOW_S
        # the clients' own process and the simulator share the cores with mavkin: if the
        # clients take a whole core, they, not mavkin, set the rate
        own0, sim0 = time.process_time(), cpu_seconds(sim.pid)
        w0 = health(http).get("web_process") or {}
        loaded, cpu_loaded = _rate(http, pids, WINDOW_S)
        w1 = health(http).get("web_process") or {}
        deltas = {k: (w1[k] - w0[k]) / WINDOW_S for k in ("deltas", "coalesced", "bytes")} if w0 else {}  # fmt: skip
        cpu_clients = (time.process_time() - own0) / WINDOW_S
        cpu_sim = (cpu_seconds(sim.pid) - sim0) / WINDOW_S
        ran_out = SENDER != "sim" and not sim.is_alive()
        loop.call_soon_threadsafe(window["stop"].set)
        clients.join(10)
        if ran_out:
            print(f"the recorded load ({SPAN_S:g} s) ended before the window did: the clients "
                  "took too long to connect")  # fmt: skip
            return None
        return {"rates": sorted(c / WINDOW_S for c in counts), "alone": alone, "loaded": loaded,
                "cpu_alone": cpu_alone, "cpu_loaded": cpu_loaded, "cpu_clients": cpu_clients,
                "cpu_sim": cpu_sim, "deltas": deltas, "delays": sorted(window["delays"])}  # fmt: skip
    finally:
        sim.terminate()
        node.terminate()
        if SENDER == "sim":
            sim.wait(10)
        else:
            sim.join(10)
        node.wait(10)


def _report(r: dict, web_process: bool) -> None:
    rates, alone, loaded = r["rates"], r["alone"], r["loaded"]
    ok = rates[0] >= 18.0 and loaded >= 0.95 * alone
    how = "mavkin run --web-process (the web outlet in a second process)" if web_process else (
        "one mavkin run process")  # fmt: skip
    print(f"{os.cpu_count()} cores; {CLIENTS} websocket clients at 20 Hz on {how} ingesting "
          f"{VEHICLES} simulated vehicle(s), {TELEMETRY} telemetry; per-message deflate "
          f"{'on' if COMPRESSION else 'off'}")  # fmt: skip
    print(f"  client state rate: median {statistics.median(rates):.1f} Hz, worst {rates[0]:.1f} Hz")
    d = r["delays"]
    if d:
        print(f"  a state frame from mavkin's send to a client: median {1e3 * statistics.median(d):.1f} "
              f"ms, p99 {1e3 * d[int(0.99 * (len(d) - 1))]:.1f} ms, max {1e3 * d[-1]:.0f} ms")  # fmt: skip
    print(f"  ingestion: alone {alone:,.0f} frames/s, with the clients {loaded:,.0f} frames/s "
          f"({loaded / alone:.2f}x; goal >= 0.95x)")  # fmt: skip
    cpu_a, cpu_l = r["cpu_alone"], r["cpu_loaded"]
    cpu = f"alone {100 * cpu_a[0]:.0f} %, with the clients {100 * cpu_l[0]:.0f} %"
    if web_process:
        cpu = (f"ingest process {cpu}; web process alone {100 * cpu_a[1]:.0f} %, with the "
               f"clients {100 * cpu_l[1]:.0f} %")  # fmt: skip
    print(f"  mavkin's CPU (of one core): {cpu}; the clients' process "
          f"{100 * r['cpu_clients']:.0f} %, the {'simulator' if SENDER == 'sim' else 'sender'} "
          f"{100 * r['cpu_sim']:.0f} %")  # fmt: skip
    if web_process:
        d = r["deltas"]
        print(f"  the web process's deltas: {d['deltas']:.1f} a second of {d['bytes'] / max(d['deltas'], 1) / 1e3:.1f} kB "
              f"each, {d['coalesced']:.1f} ticks a second coalesced (the web process still busy with those before)")  # fmt: skip
    print(f"  {'goal met' if ok else 'goal NOT met'}")
    what = f"{CLIENTS} websocket clients, {VEHICLES} vehicles" + (
        ", --web-process" if web_process else "")  # fmt: skip
    record(f"{what}, worst client rate", rates[0], "Hz", goal=">= 18 Hz")
    record(f"{what}, ingestion", loaded, "frames/s", ratio=loaded / alone,
           baseline="ingestion alone", goal=">= 0.95x")  # fmt: skip


def main() -> int:
    store_cost()
    history_memory()
    for web_process in {"off": [False], "on": [True]}.get(WEB_PROCESS, [False, True]):
        r = fan_out(VEHICLES, web_process)
        if r is None:
            return 1
        _report(r, web_process)
    if VEHICLES == 1:
        return 0
    # the fan-out's own cost, where nothing saturates: the same clients beside one vehicle,
    # mavkin's CPU with them less without, a state frame sent (with the 1 Hz status frames)
    one = fan_out(1)
    if one is None:
        return 1
    sent = sum(one["rates"])
    cpu_a, cpu_l = one["cpu_alone"][0], one["cpu_loaded"][0]
    us = 1e6 * (cpu_l - cpu_a) / sent
    print(f"  the fan-out's own cost, beside 1 vehicle: {us:.0f} us of mavkin's CPU a state "
          f"frame ({sent:,.0f} frames/s to {CLIENTS} clients, worst {one['rates'][0]:.1f} Hz; "
          f"mavkin {100 * cpu_a:.0f} % alone, {100 * cpu_l:.0f} % with them)")  # fmt: skip
    record(f"{CLIENTS} websocket clients, 1 vehicle: mavkin's CPU a frame", us, "us")
    return 0


if __name__ == "__main__":
    sys.exit(main())

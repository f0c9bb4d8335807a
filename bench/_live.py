"""A ``mavkin run`` process publishing to a zenoh router in this process, for benchmarks,
and what the benchmarks read of a running service (its health, a process's CPU)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

from mavkin.outlets.zenoh.options import ZenohOptions, open_session


def cpu_seconds(pid: int) -> float:
    """User and system CPU (s) of process ``pid`` so far, threads included."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def health(port: int) -> dict:
    """``/api/health`` of the service on loopback ``port``."""
    import urllib.request

    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=5) as r:
        return json.loads(r.read())


def free_port(kind=socket.SOCK_STREAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


class RelayNode:
    """A router here, ``bench/_relay.py`` as its client (the latency baseline: datagram
    straight to zenoh), and a subscriber session; the same face as :class:`LiveNode`."""

    def __init__(self) -> None:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router = open_session(ZenohOptions(mode="router", listen=[endpoint], scouting=False))
        self.udp = free_port(socket.SOCK_DGRAM)
        relay = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_relay.py")
        self.proc = subprocess.Popen(
            [sys.executable, relay, str(self.udp), endpoint], stdout=subprocess.PIPE, text=True
        )
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError("bench/_relay.py did not start")
        self.session = open_session(ZenohOptions(mode="client", connect=[endpoint]))

    def close(self) -> None:
        self.proc.send_signal(signal.SIGINT)
        _stop(self.proc)
        self.session.close()
        self.router.close()


def _stop(proc: subprocess.Popen) -> None:
    """Wait for a child asked to stop; kill it after 10 s. A zenoh session can take
    longer than that to close while its router goes away, and the figures are taken."""
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)


class LiveNode:
    """A router here, ``mavkin run udpin:...`` (or ``source``, e.g. a log replayed with
    ``--speed 0``) as its client, and a subscriber session."""

    def __init__(self, zenoh_rate: float, source: str | None = None) -> None:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router = open_session(ZenohOptions(mode="router", listen=[endpoint], scouting=False))
        self.udp, self.http = free_port(socket.SOCK_DGRAM), free_port()
        src = [f"udpin:127.0.0.1:{self.udp}"] if source is None else [source, "--speed", "0"]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mavkin", "run", *src, "--http",
             f"127.0.0.1:{self.http}", "--status-every", "0", "--zenoh-mode", "client",
             "--zenoh-connect", endpoint, "--zenoh-rate", f"{zenoh_rate:g}",
             "--max-vehicles", "255"],
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        self.session = open_session(ZenohOptions(mode="client", connect=[endpoint]))

    def close(self) -> None:
        self.proc.terminate()
        _stop(self.proc)
        self.session.close()
        self.router.close()


class LatencyProbe:
    """Times vehicle 1's estimates on zenoh from the moment the datagram that carried
    their IMU sample was sent (``sent(t_usec)`` just before sending it)."""

    def __init__(self, session, key: str = "mavkin/vehicle/1/estimate/attitude") -> None:
        self._sent: dict[float, float] = {}
        self.latencies: list[float] = []
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber(key, self._on)

    def sent(self, time_usec: int) -> None:
        with self._lock:
            self._sent[round(time_usec * 1e-6, 6)] = time.perf_counter()

    def _on(self, sample) -> None:
        now = time.perf_counter()
        t = json.loads(sample.payload.to_string())["t"]
        with self._lock:
            t0 = self._sent.pop(round(t, 6), None)
        if t0 is not None:
            self.latencies.append(now - t0)

    def close(self) -> list[float]:
        self._sub.undeclare()
        return sorted(self.latencies)


def raw_imu_time_usec(raw: bytes, sysid: int | None = None) -> int | None:
    """``time_usec`` of a MAVLink 2 RAW_IMU frame (from ``sysid`` if given), else None."""
    if (
        raw[0] != 0xFD
        or raw[7] != 27
        or raw[8]
        or raw[9]
        or (sysid is not None and raw[5] != sysid)
    ):
        return None
    return int.from_bytes(raw[10:18], "little")  # the first field of the payload, uint64

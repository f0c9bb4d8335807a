"""Helpers for tests that run mavkin as a real process on loopback, with bounded waits."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def mavkin(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """``mavkin ARGS`` run to its end as a user runs it, from the repository's root; its
    output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "mavkin", *args], capture_output=True, text=True,
        timeout=timeout, cwd=ROOT,
    )  # fmt: skip


def rss_kb(pid: int) -> int:
    """A process's resident memory, kB (Linux /proc)."""
    import re

    with open(f"/proc/{pid}/status") as f:
        return int(re.search(r"VmRSS:\s+(\d+)", f.read()).group(1))


def ws_connect(url: str, **kw):
    """An open websocket connection to the service (a context manager too); the errors a
    refused or broken one raises are ``ws_errors()``."""
    from websockets.sync.client import connect

    return connect(url, proxy=None, open_timeout=5, **kw)


def ws_errors() -> tuple[type[BaseException], ...]:
    from websockets.exceptions import WebSocketException

    return (OSError, TimeoutError, WebSocketException)


def free_port(kind=socket.SOCK_STREAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def listening() -> tuple[socket.socket, int]:
    """A TCP socket bound to a free loopback port and listening, and its port."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(16)
    return s, s.getsockname()[1]


def wait_for(cond, timeout: float = 20.0, every: float = 0.05, what: str = "condition"):
    """Poll ``cond()`` until it returns something true; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(every)


def get_json(url: str, timeout: float = 2.0, headers: dict | None = None):
    req = urllib.request.Request(url, headers=headers or {})
    with urllib.request.urlopen(req, timeout=timeout) as r:
        return json.loads(r.read())


def try_json(url: str, **kw):
    try:
        return get_json(url, **kw)
    except (OSError, ValueError):
        return None


class Mavkin:
    """``mavkin ARGS`` as a subprocess with its HTTP API on a free loopback port."""

    def __init__(self, *args: str, http: bool = True, port: int | None = None) -> None:
        self.port = (port or free_port()) if http else None
        extra = ["--http", f"127.0.0.1:{self.port}", "--status-every", "0"] if http else []
        self.cmd = [sys.executable, "-m", "mavkin", *args, *extra]
        # stderr to a file: a pipe nobody reads would block the process once full
        self._err = tempfile.TemporaryFile("w+")
        self.proc = subprocess.Popen(
            self.cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=self._err, text=True
        )
        self.stderr = ""

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def api(self, path: str, **kw):
        return get_json(self.url + path, **kw)

    def wait_up(self, timeout: float = 30.0, headers: dict | None = None) -> Mavkin:
        def up():
            if self.proc.poll() is not None:
                raise AssertionError(f"mavkin exited: {self.read_stderr()}")
            return try_json(self.url + "/api/health", headers=headers)

        wait_for(up, timeout, what=f"{' '.join(self.cmd[3:])} to serve")
        return self

    def stop(self, timeout: float = 20.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"mavkin did not stop on SIGTERM: {self.read_stderr()}") from None
        self.stderr = self.read_stderr()
        return self.proc.returncode

    def read_stderr(self) -> str:
        self._err.seek(0)
        return self._err.read()

    def __enter__(self) -> Mavkin:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


_FAST_THEN_REAL = """
import socket, sys, time
from mavkin.sim import Simulator
port, fast, speed, total = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
start, base = time.monotonic(), None
for t, raw in Simulator(scenario="square", seed=1).frames(total):
    base = t if base is None else base
    vt = t - base
    wall = vt / speed if vt < fast else fast / speed + (vt - fast)
    d = start + wall - time.monotonic()
    if d > 0.001:
        time.sleep(d)
    s.sendto(raw, ("127.0.0.1", port))
"""


def serve_sim_fast_then_real(port: int, fast_s: float, speed: float, total_s: float):
    """The simulator's frames to ``udpout:127.0.0.1:port`` from a child process: its first
    ``fast_s`` seconds at ``speed`` times real time (a dashboard's ten minutes of history
    in seconds), then real time, until ``total_s`` of vehicle time. Stop it by its PID."""
    return subprocess.Popen(
        [sys.executable, "-c", _FAST_THEN_REAL, str(port), str(fast_s), str(speed), str(total_s)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip

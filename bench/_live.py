"""A ``mavkin run`` process publishing to a zenoh router in this process, for benchmarks."""

from __future__ import annotations

import socket
import subprocess
import sys

from mavkin.outlets.zenoh.options import ZenohOptions, open_session


def free_port(kind=socket.SOCK_STREAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


class LiveNode:
    """A router here, ``mavkin run udpin:...`` as its client, and a subscriber session."""

    def __init__(self, zenoh_rate: float) -> None:
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router = open_session(ZenohOptions(mode="router", listen=[endpoint], scouting=False))
        self.udp, self.http = free_port(socket.SOCK_DGRAM), free_port()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "mavkin", "run", f"udpin:127.0.0.1:{self.udp}", "--http",
             f"127.0.0.1:{self.http}", "--status-every", "0", "--zenoh-mode", "client",
             "--zenoh-connect", endpoint, "--zenoh-rate", f"{zenoh_rate:g}"],
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        self.session = open_session(ZenohOptions(mode="client", connect=[endpoint]))

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)
        self.session.close()
        self.router.close()

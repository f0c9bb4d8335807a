"""Byte transports of live links: UDP, TCP and serial. Bytes only: framing,
MAVLink and ground-station behaviour live above (``mavlink/``, ``sources/link``).

Every transport has ``recv(timeout) -> bytes`` (b"" when nothing came),
``send(bytes)``, ``close()``, a ``describe`` string and a ``status``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass


class TransportError(Exception):
    """A link could not be parsed or opened; the message says what to do."""


@dataclass
class LinkSpec:
    kind: str  # udpin, udpout, tcp, tcpin, serial
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 115200


_HOSTPORT = re.compile(r"^(?P<host>[^:]+):(?P<port>\d{1,5})$")


def parse_link(spec: str) -> LinkSpec:
    """Parse a pymavlink-style connection string; TransportError explains a bad one."""
    hint = (
        "use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT "
        "or a serial device such as /dev/ttyACM0,115200"
    )
    s = spec.strip()
    for prefix, kind in (
        ("udpin:", "udpin"),
        ("udp:", "udpin"),
        ("udpout:", "udpout"),
        ("tcpin:", "tcpin"),
        ("tcp:", "tcp"),
    ):
        if s.startswith(prefix):
            m = _HOSTPORT.match(s[len(prefix) :])
            if not m or not 0 < int(m["port"]) < 65536:
                raise TransportError(
                    f"bad connection string {spec!r}: expected {prefix}HOST:PORT; {hint}"
                )
            return LinkSpec(kind, m["host"], int(m["port"]))
    if s.startswith("serial:"):
        s = s[len("serial:") :].replace(":", ",", 1) if s.count(":") == 2 else s[len("serial:") :]
    if s.startswith("/dev/") or re.match(r"^COM\d+", s, re.I):
        device, _, baud = s.partition(",")
        try:
            rate = int(baud) if baud else 115200
        except ValueError:
            raise TransportError(f"bad baud rate in {spec!r}; {hint}") from None
        return LinkSpec("serial", device=device, baud=rate)
    raise TransportError(f"not a log file, 'sim' or a connection string: {spec!r}; {hint}")


def open_transport(spec: LinkSpec):
    try:
        if spec.kind in ("udpin", "udpout"):
            from mavkin.transport.udp import UdpTransport

            return UdpTransport(spec.host, spec.port, listen=spec.kind == "udpin")
        if spec.kind == "tcp":
            from mavkin.transport.tcp import TcpClientTransport

            return TcpClientTransport(spec.host, spec.port)
        if spec.kind == "tcpin":
            from mavkin.transport.tcp import TcpServerTransport

            return TcpServerTransport(spec.host, spec.port)
        from mavkin.transport.serial import SerialTransport

        return SerialTransport(spec.device, spec.baud)
    except OSError as exc:
        where = f"{spec.host}:{spec.port}" if spec.host else spec.device
        raise TransportError(
            f"cannot open {spec.kind} link on {where}: {exc.strerror or exc}"
        ) from None

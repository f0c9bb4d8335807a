"""UDP transports: ``udpin:HOST:PORT`` listens (replies go to whoever sent last),
``udpout:HOST:PORT`` sends to a fixed address and reads the replies."""

from __future__ import annotations

import select
import socket


class UdpTransport:
    def __init__(self, host: str, port: int, listen: bool) -> None:
        self.listen = listen
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.peers: list[tuple[str, int]] = []
        if listen:
            self.sock.bind((host, port))
        else:
            self.peers = [(socket.gethostbyname(host), port)]
            self.sock.bind(
                ("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0)
            )
        self.status = "up"
        self.describe = f"udp{'in' if listen else 'out'}:{host}:{port}"

    def recv(self, timeout: float) -> bytes:
        r, _, _ = select.select([self.sock], [], [], timeout)
        if not r:
            return b""
        try:
            data, addr = self.sock.recvfrom(65535)
        except OSError:  # e.g. ICMP port unreachable on udpout before the peer starts
            return b""
        if self.listen and addr not in self.peers:
            self.peers = [addr]  # reply to the latest sender, like other ground stations
        return data

    def send(self, data: bytes) -> None:
        for peer in self.peers:
            try:
                self.sock.sendto(data, peer)
            except OSError:
                pass

    def close(self) -> None:
        self.sock.close()

"""A tiny autopilot for link tests, built with real pymavlink, and a pump that runs a
source through a session until a condition holds."""

import asyncio
import socket
import threading
import time

from mavkin.mavlink.messages import MAV_CMD_SET_MESSAGE_INTERVAL
from mavkin.session import Session
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import live


def free_port(kind=socket.SOCK_DGRAM) -> int:
    return live.free_port(kind)


async def run_until(source, cond, timeout=15.0, session=None):
    """Pump ``source`` until ``cond(hub)`` holds; fail after ``timeout`` s."""
    session = session or Session()
    hub = session.hub
    stop = asyncio.Event()
    task = asyncio.create_task(session.pump(source, stop=stop))
    t0 = time.monotonic()
    ok = False
    while time.monotonic() - t0 < timeout and not task.done():
        if cond(hub):
            ok = True
            break
        await asyncio.sleep(0.05)
    stop.set()
    await asyncio.wait_for(task, 5.0)
    return ok, hub


class FakeAutopilot(threading.Thread):
    """A tiny autopilot on UDP or TCP: heartbeats, an IMU stream, answers commands per ``mode``."""

    def __init__(self, mode="ack", transport="udp", port=None, send_heartbeats=True):
        super().__init__(daemon=True)
        self.mode = mode
        self.transport = transport
        self.port = port
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.received = []
        self.stop = threading.Event()
        self.heartbeats = threading.Event()
        self.heartbeats.set() if send_heartbeats else None
        self.talking = threading.Event()  # cleared: the vehicle sends nothing at all
        self.talking.set()
        self.sock = None
        self.conn = None

    def _send(self, msg):
        if not self.talking.is_set():
            return
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        try:
            if self.transport == "udp":
                self.sock.sendto(data, ("127.0.0.1", self.port))
            elif self.conn is not None:
                self.conn.sendall(data)
        except OSError:
            pass

    def _handle(self, data):
        for m in self.parser.parse_buffer(data) or []:
            if m.get_type() == "BAD_DATA":
                continue
            self.received.append(m)
            if m.get_type() == "COMMAND_LONG" and m.command == MAV_CMD_SET_MESSAGE_INTERVAL:
                if self.mode == "ack":
                    self._send(
                        self.mav.command_ack_encode(
                            m.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190
                        )
                    )
                elif self.mode == "capped":  # ArduPlane: no rate above its loop allows
                    ok = m.param2 >= 25_000
                    result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED
                    self._send(self.mav.command_ack_encode(m.command, result, 0, 0, 255, 190))
                elif self.mode == "unsupported":
                    self._send(
                        self.mav.command_ack_encode(
                            m.command, mavlink.MAV_RESULT_UNSUPPORTED, 0, 0, 255, 190
                        )
                    )

    def run(self):
        if self.transport == "udp":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
        else:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind(("127.0.0.1", self.port))
            self.sock.listen(1)
        self.sock.settimeout(0.05)
        t_boot = time.monotonic()
        next_hb = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if self.transport == "tcp" and self.conn is None:
                try:
                    self.conn, _ = self.sock.accept()
                    self.conn.settimeout(0.02)
                except OSError:
                    continue
            if now >= next_hb and self.heartbeats.is_set():
                self._send(self.mav.heartbeat_encode(2, 3, 0, 0, 4))
                next_hb = now + 0.2
            self._send(
                self.mav.attitude_encode(int((now - t_boot) * 1000) + 1000, 0.1, 0.0, 0.0, 0, 0, 0)
            )
            try:
                data = self.sock.recv(4096) if self.transport == "udp" else self.conn.recv(4096)
                if self.transport == "tcp" and not data:
                    self.conn.close()
                    self.conn = None
                    continue
                self._handle(data)
            except (TimeoutError, BlockingIOError):
                pass
            except OSError:
                if self.transport == "tcp" and self.conn is not None:
                    self.conn.close()
                    self.conn = None
        for s in (self.conn, self.sock):
            if s is not None:
                s.close()

    def types(self, name):
        return [m for m in self.received if m.get_type() == name]

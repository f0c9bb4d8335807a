"""A live MAVLink link, behaving as a ground station.

- Sends HEARTBEAT at 1 Hz as MAV_TYPE_GCS / MAV_AUTOPILOT_INVALID (sysid 255
  and compid 190 by default).
- When it first hears a vehicle's autopilot, after a reboot, after the link
  comes back and after the transport connects again, asks for the streams (the IMU
  messages the autopilot family samples in, :mod:`mavkin.mavlink.quirks`) with
  MAV_CMD_SET_MESSAGE_INTERVAL, one command at a time; if a command is refused
  or not acknowledged within ``ack_timeout`` it falls back to
  REQUEST_DATA_STREAM for the whole set.
- A vehicle is up from its first heartbeat and lost (a LinkStatus event) when no frame
  of its system id came for ``link_timeout`` (3 s). Any frame counts, as in
  QGroundControl: three 1 Hz heartbeats lost in a row to a full receive buffer are not
  a lost vehicle whose 50 Hz IMU still comes. The TCP client reconnects by itself.
- With ``out`` endpoints, forwards every byte both ways (:mod:`mavkin.sources.forward`).

All link I/O happens in the reader thread that runs :meth:`chunks`; the
ingestion loop only hands control events back through :meth:`on_event`.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Iterator

from mavkin.events import CommandAck, Event, Heartbeat, LinkStatus, LinkWarning, Reboot
from mavkin.mavlink.messages import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_TYPE_GCS,
    MSG_ID,
)
from mavkin.mavlink.quirks import quirks_for
from mavkin.mavlink.signing import now_timestamp
from mavkin.sources.base import Source, SourceError
from mavkin.sources.forward import Endpoint
from mavkin.sources.peers import OtherVehicles, UdpPeer
from mavkin.transport import LinkSpec, TransportError, open_transport, parse_link
from pymavlink.dialects.v20 import ardupilotmega as mavlink

# (message, default rate key) mavkin asks for besides the IMU messages, which are the
# autopilot family's (mavkin.mavlink.quirks); "imu" streams use imu_rate. SIM_STATE (the
# simulator's truth) comes last: only SITL has it, and a refusal of the first request
# would read as an autopilot that knows no SET_MESSAGE_INTERVAL.
WANTED = (
    ("ATTITUDE", "imu"),
    ("ATTITUDE_QUATERNION", "imu"),
    ("GLOBAL_POSITION_INT", "other"),
    ("GPS_RAW_INT", "other"),
    ("VFR_HUD", "other"),
    ("LOCAL_POSITION_NED", "other"),
    ("SIM_STATE", "imu"),
)
RATE_REFUSED = (MAV_RESULT_DENIED, MAV_RESULT_TEMPORARILY_REJECTED)
# a refused rate is asked again at RATE_STEP of it, down to MIN_RATE_HZ (50, 40, 32, ...)
RATE_STEP = 0.8
MIN_RATE_HZ = 10.0
KEEP_S = 0.01  # s: control replies, heartbeat, stream requests and loss checks at most this often
# REQUEST_DATA_STREAM fallback: (MAV_DATA_STREAM id, rate key)
FALLBACK_STREAMS = ((1, "imu"), (10, "imu"), (2, "other"), (6, "other"), (11, "other"))


class LinkSource(Source):
    name = "link"
    kind = "mavlink"
    live = True

    def __init__(
        self,
        spec: str | LinkSpec,
        *,
        gcs_sysid: int = 255,
        gcs_compid: int = 190,
        imu_rate: float = 50.0,
        other_rate: float = 10.0,
        link_timeout: float = 3.0,
        ack_timeout: float = 1.0,
        transport=None,
        signing_key: bytes | None = None,
        out: tuple[str, ...] | list[str] = (),
        passive: bool = False,
        signed_only: bool = False,
    ) -> None:
        """``out``: endpoints (connection strings) that get every byte from the vehicle
        and whose bytes go to the vehicle (:mod:`mavkin.sources.forward`). ``passive``:
        send the vehicle nothing of ours (no heartbeat, no stream request, no command),
        for a link another ground station owns; endpoints' bytes still go through."""
        self.passive = passive
        # --signed-only: a udpin link locks onto a peer only for a HEARTBEAT signed with
        # the key, so that an unsigned sender never receives what we send the vehicle
        self.peer = UdpPeer(signing_key if signed_only else None)
        try:
            self.spec = parse_link(spec) if isinstance(spec, str) else spec
            self.transport = transport or open_transport(self.spec)
        except TransportError as exc:
            raise SourceError(str(exc)) from None
        self.name = self.transport.describe
        self.mav = mavlink.MAVLink(None, srcSystem=gcs_sysid, srcComponent=gcs_compid)
        if signing_key is not None:  # MAVLink 2 signing of everything we send
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = now_timestamp()
        self.rates = {"imu": imu_rate, "other": other_rate}
        self.link_timeout = link_timeout
        if hasattr(self.transport, "silence_s"):
            self.transport.silence_s = link_timeout
        self.ack_timeout = ack_timeout
        self._control: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = threading.Event()
        self.target: tuple[int, int] | None = None
        self.autopilot: int | None = None  # MAV_AUTOPILOT of the target's heartbeat
        self.last_vehicle_heartbeat = 0.0
        # system id -> time.monotonic() of its last frame, from the ingestion loop (heard())
        self._heard: dict[int, float] = {}
        self.link_up = False
        self.others = OtherVehicles(self.name, link_timeout)
        # stream request state
        self._to_request: list[tuple[str, float]] = []
        self._awaiting: tuple[str, float] | None = None
        self.stream_mode: str | None = None  # "interval" or "data_stream"
        self.requests_sent = 0
        self.fallbacks = 0
        self.accepted = 0
        self.refused: list[str] = []
        self.lowered: dict[str, float] = {}  # message -> the rate accepted, below the asked
        self._asked: dict[str, float] = {}
        self._last_requested = ""
        self._last_rate = 0.0
        # our sends and the endpoints' come from different threads: one frame at a time
        self._send_lock = threading.Lock()
        self.endpoints: list[Endpoint] = []
        try:
            for spec in out:
                self.endpoints.append(Endpoint(spec, self.send_raw))
        except TransportError as exc:
            self.shutdown()
            raise SourceError(str(exc)) from None

    # ------------------------------------------------------------ control in

    def on_event(self, event: Event) -> None:
        if isinstance(event, Heartbeat | CommandAck | Reboot):
            self._control.put(event)

    def heard(self, sysids: set[int]) -> None:
        """From ingestion: frames of these system ids just came (thread-safe)."""
        now = time.monotonic()
        for sysid in sysids:
            self._heard[sysid] = now

    def _silent_for(self, sysid: int, heartbeat: float, now: float) -> float:
        """s since the last frame of ``sysid`` (its last heartbeat at ``heartbeat``)."""
        return now - max(heartbeat, self._heard.get(sysid, 0.0))

    # -------------------------------------------------------------- sending

    def _send(self, msg) -> None:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.send_raw(data)

    def send_raw(self, data: bytes) -> None:
        """Bytes to the vehicle as they are (ours, or a forwarding endpoint's)."""
        with self._send_lock:
            self.transport.send(data)

    def forward_stats(self) -> list[dict]:
        """Each ``--out`` endpoint's counts, both ways."""
        return [ep.stats() for ep in self.endpoints]

    def _heartbeat(self) -> None:
        self._send(
            self.mav.heartbeat_encode(
                MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )
        )

    def wanted(self, autopilot: int | None, truth: bool = True) -> list[tuple[str, float]]:
        """The streams mavkin asks of (or, passive, would ask of) this autopilot family,
        with their rates (Hz); ``truth=False`` leaves out SIM_STATE, which only a
        simulator sends."""
        imu = [(name, self.rates["imu"]) for name in quirks_for(autopilot).imu_requests]
        rest = [(n, self.rates[key]) for n, key in WANTED if truth or n != "SIM_STATE"]
        return imu + rest

    def _start_requests(self, autopilot: int | None) -> None:
        """Ask for the streams: the IMU messages this autopilot family samples in
        (:func:`~mavkin.mavlink.quirks.quirks_for`), then the rest of :data:`WANTED`; and
        once, unacknowledged, for AUTOPILOT_VERSION (the firmware, for status and quirks)
        and the family's parameters mavkin uses, by name (PARAM_REQUEST_READ; the answer,
        PARAM_VALUE, is read as a ground station's fetch is)."""
        self._to_request = self.wanted(autopilot)
        if self.target is not None and not self.passive:
            sysid, compid = self.target
            self._send(
                self.mav.command_long_encode(
                    sysid, compid, MAV_CMD_REQUEST_MESSAGE, 0, MSG_ID["AUTOPILOT_VERSION"],
                    0, 0, 0, 0, 0, 0,
                )
            )  # fmt: skip
            for name in quirks_for(autopilot).parameters:
                self._send(self.mav.param_request_read_encode(sysid, compid, name.encode(), -1))
        self._awaiting = None
        self.stream_mode = "interval"
        self.accepted = 0
        self.refused = []
        self.lowered = {}
        self._asked = {}

    def _next_request(self, now: float) -> None:
        if self.target is None:
            return
        if self._awaiting is not None:
            if now - self._awaiting[1] > self.ack_timeout:
                if self.accepted == 0:
                    self._fallback()  # the command is not understood at all
                else:
                    self._awaiting = None  # one lost ACK: go on with the next
            return
        if not self._to_request:
            return
        name, rate = self._to_request.pop(0)
        self._asked.setdefault(name, rate)
        sysid, compid = self.target
        interval_us = 1e6 / rate if rate > 0 else -1
        self._send(
            self.mav.command_long_encode(
                sysid,
                compid,
                MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                MSG_ID[name],
                interval_us,
                0,
                0,
                0,
                0,
                0,
            )
        )
        self.requests_sent += 1
        self._awaiting = (name, now)
        self._last_requested = name
        self._last_rate = rate

    def _fallback(self) -> None:
        """The autopilot does not know SET_MESSAGE_INTERVAL: ask by data stream."""
        self._to_request = []
        self._awaiting = None
        self.stream_mode = "data_stream"
        self.fallbacks += 1
        sysid, compid = self.target
        for stream, key in FALLBACK_STREAMS:
            self._send(
                self.mav.request_data_stream_encode(
                    sysid, compid, stream, max(1, int(round(self.rates[key]))), 1
                )
            )

    def _handle_control(self, ev: Event, now: float, out: list) -> None:
        if isinstance(ev, Heartbeat):
            if ev.autopilot == MAV_AUTOPILOT_INVALID or ev.vehicle_type == MAV_TYPE_GCS:
                return
            if self.target is not None and self.target[0] != ev.sysid:
                self.others.heard(ev, now, out)
                return
            if self.target is None or self.target[0] == ev.sysid:
                first = self.target is None or not self.link_up
                self.target = (ev.sysid, ev.compid)
                self.last_vehicle_heartbeat = now
                if first:
                    self.link_up = True
                    out.append(LinkStatus(ev.sysid, ev.compid, ev.t, time.time(), "up", self.name))
                    self.autopilot = ev.autopilot
                    self._start_requests(ev.autopilot)
        elif self.target is None or ev.sysid != self.target[0]:
            return  # another vehicle's ack or reboot: not about our requests
        elif isinstance(ev, CommandAck):
            if ev.command == MAV_CMD_SET_MESSAGE_INTERVAL and self._awaiting is not None:
                self._awaiting = None
                name, rate = self._last_requested, self._last_rate
                if ev.result == MAV_RESULT_ACCEPTED:
                    self.accepted += 1
                    if rate < self._asked.get(name, rate):
                        self.lowered[name] = round(rate, 2)
                elif ev.result in RATE_REFUSED and rate * RATE_STEP >= MIN_RATE_HZ:
                    # ArduPilot refuses a rate its loop cannot keep (ArduPlane's 50 Hz
                    # loop: 40 Hz and below); ask again a step lower
                    self._to_request.insert(0, (name, rate * RATE_STEP))
                elif self.accepted == 0 and ev.result == MAV_RESULT_UNSUPPORTED:
                    self._fallback()  # the command itself is unknown
                else:
                    self.refused.append(name)
        elif isinstance(ev, Reboot):
            self._start_requests(self.autopilot)

    # ------------------------------------------------------------- the loop

    def chunks(self) -> Iterator[tuple[float, bytes] | Event]:
        next_hb = next_keep = 0.0
        t = self.transport
        status = getattr(t, "status", "up")
        may_lock = hasattr(t, "wants_peer")
        while not self._closed.is_set():
            now = time.monotonic()
            if now >= next_keep:
                # the link's own work, at most every KEEP_S: under load it ran per datagram
                next_keep = now + KEEP_S
                out: list = []
                while True:
                    try:
                        self._handle_control(self._control.get_nowait(), now, out)
                    except queue.Empty:
                        break
                if now >= next_hb and not self.passive:
                    self._heartbeat()
                    next_hb = now + 1.0
                if not self.passive:
                    self._next_request(now)
                if self.others.seen:
                    self.others.check(now, out, self._heard)
                if (
                    self.link_up
                    and self._silent_for(self.target[0], self.last_vehicle_heartbeat, now)
                    > self.link_timeout
                ):
                    self.link_up = False
                    out.append(LinkStatus(*self.target, 0.0, time.time(), "lost",
                                          f"nothing heard for {self.link_timeout:g} s"))  # fmt: skip
                st = getattr(t, "status", "up")
                if st != status:
                    if st == "up" and self.target is not None:
                        # a new connection may be to an autopilot that restarted (SITL
                        # rebooted, a TCP bridge): it streams nothing until asked, and
                        # without a timed message no reboot can be seen
                        self._start_requests(self.autopilot)
                        if self.link_up:  # heartbeats came on before the timeout
                            out.append(LinkStatus(*self.target, 0.0, time.time(), "up", self.name))
                    status = st
                    if self.target is not None and st == "reconnecting":
                        out.append(
                            LinkStatus(
                                self.target[0],
                                self.target[1],
                                0.0,
                                time.time(),
                                "reconnecting",
                                self.name,
                            )
                        )
                if self.target is not None:  # a second sender claiming the vehicle
                    for active, detail in self.peer.news(now):
                        out.append(LinkWarning(*self.target, 0.0, time.time(), "spoofed_sysid",
                                               detail, active))  # fmt: skip
                yield from out
            data = t.recv(0.05)
            if data:
                for ep in self.endpoints:
                    ep.put(data)
                if may_lock:
                    self.peer.watch(t, data)
                yield time.time(), data

    def requests_report(self) -> dict:
        """What came of the stream requests: how they were made (``interval`` or
        ``data_stream``), how many were accepted, the messages refused, and those taken
        at a lower rate than asked (message -> Hz)."""
        return {
            "mode": self.stream_mode, "sent": self.requests_sent, "accepted": self.accepted,
            "refused": list(self.refused), "lowered_hz": dict(self.lowered),
        }  # fmt: skip

    def peer_report(self) -> dict | None:
        """On ``udpin``: the peer, datagrams from others, HEARTBEATs of a second claimant
        and the times the vehicle's address took the link back; else None."""
        t = self.transport
        return self.peer.report(t) if hasattr(t, "wants_peer") else None

    def pending(self) -> bool:
        return getattr(self.transport, "pending", False)

    def dropped_before_reading(self) -> int | None:
        drops = getattr(self.transport, "kernel_drops", None)
        return drops() if drops is not None else None

    def close(self) -> None:
        self._closed.set()

    def shutdown(self) -> None:
        for ep in self.endpoints:
            ep.close()
        self.transport.close()

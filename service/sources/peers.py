"""Who a live link hears besides the vehicle it asks streams of: the other vehicles on it
(each up or lost by its own heartbeats) and, on ``udpin``, which address is the peer."""

from __future__ import annotations

import time

from mavkin.events import Heartbeat, LinkStatus
from mavkin.mavlink.heartbeat import autopilot_heartbeat

HEARTBEAT_DATAGRAM = 64  # bytes: a datagram this small may be a lone HEARTBEAT (signed: 34)
SPOOF_QUIET_S = 10.0  # s without a second claimant's HEARTBEAT: its episode is over


class OtherVehicles:
    """The vehicles heard on a link besides the first (a fleet on one radio or router):
    each reported up at its first heartbeat and lost after ``timeout`` s without a frame
    of its system id, as its own :class:`~mavkin.events.LinkStatus`. Bounded by the 255 system ids."""

    def __init__(self, name: str, timeout: float) -> None:
        self.name = name
        self.timeout = timeout
        self.seen: dict[int, tuple[int, float, bool]] = {}  # sysid -> (compid, last, up)

    def heard(self, ev: Heartbeat, now: float, out: list) -> None:
        known = self.seen.get(ev.sysid)
        self.seen[ev.sysid] = (ev.compid, now, True)
        if known is None or not known[2]:
            out.append(LinkStatus(ev.sysid, ev.compid, ev.t, time.time(), "up", self.name))

    def check(self, now: float, out: list, heard: dict[int, float]) -> None:
        """Each vehicle nothing of which was heard for ``timeout`` s (its heartbeats, or
        in ``heard``, when a frame of its system id last came) is lost."""
        for sysid, (compid, seen, up) in list(self.seen.items()):
            if up and now - max(seen, heard.get(sysid, 0.0)) > self.timeout:
                self.seen[sysid] = (compid, seen, False)
                out.append(LinkStatus(sysid, compid, 0.0, time.time(), "lost",
                                      f"nothing heard for {self.timeout:g} s"))  # fmt: skip


class UdpPeer:
    """A ``udpin`` link's peer: the first sender of an autopilot HEARTBEAT (with ``key``,
    one signed with it), until it is silent for the link timeout. Another address's
    HEARTBEAT of the same system id while it talks is counted (``spoofed_sysid``: a second
    sender claiming the vehicle; another system id is another vehicle, followed as such);
    the first peer coming back takes the link back from whoever took it in its silence
    (``returns``). :meth:`news` tells when a second claimant's episode starts and ends."""

    def __init__(self, key: bytes | None = None) -> None:
        self.key = key
        self.first: tuple[str, int] | None = None
        self.sysid: int | None = None  # the system id the first peer's HEARTBEAT gave
        self.spoofed_sysid = 0
        self.returns = 0
        self._spoof: tuple[str, float] | None = None  # the claimant, when it was last heard
        self._news: list[tuple[bool, str]] = []

    def watch(self, t, data: bytes) -> tuple[str, int] | None:
        """A datagram just read from the udpin transport ``t``; the address, when it was a
        second sender's HEARTBEAT (counted in ``spoofed_sysid``)."""
        addr = t.last_addr
        if t.wants_peer:
            sysid = autopilot_heartbeat(data, self.key)
            if sysid is not None:
                t.lock(addr)
                if self.first is None:
                    self.first, self.sysid = addr, sysid
            return None
        if addr == t.peers[0] or len(data) > HEARTBEAT_DATAGRAM:
            return None  # the peer's own, or more than a lone heartbeat: not looked into
        sysid = autopilot_heartbeat(data, self.key)
        if sysid is not None:
            if addr == self.first:
                t.lock(addr)  # the vehicle's own address is back
                self.returns += 1
            elif sysid == self.sysid:
                self.spoofed_sysid += 1
                who = f"{addr[0]}:{addr[1]}"
                if self._spoof is None:
                    self._news.append((True, f"HEARTBEATs of the vehicle's system id from {who}, "
                                             "not the link's peer"))  # fmt: skip
                self._spoof = (who, time.monotonic())
                return addr
        return None

    def news(self, now: float) -> list[tuple[bool, str]]:
        """``(active, detail)`` of each start and end of a second claimant's episode since
        the last call; an episode ends :data:`SPOOF_QUIET_S` after its last HEARTBEAT."""
        if self._spoof is not None and now - self._spoof[1] > SPOOF_QUIET_S:
            self._news.append(
                (False, f"no HEARTBEAT from {self._spoof[0]} for {SPOOF_QUIET_S:g} s")
            )
            self._spoof = None
        out, self._news = self._news, []
        return out

    def report(self, t) -> dict:
        peer = t.peers[0] if t.peers else None
        return {
            "peer": None if peer is None else f"{peer[0]}:{peer[1]}",
            "foreign_datagrams": t.foreign,
            # datagrams (and bytes) dropped unread: their sender was past its budget
            "over_budget_datagrams": t.over_budget,
            "over_budget_bytes": t.over_budget_bytes,
            "spoofed_sysid": self.spoofed_sysid,
            "peer_returns": self.returns,
        }

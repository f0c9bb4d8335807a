"""Session time of one vehicle: seconds since its first message, across reboots."""

from __future__ import annotations

from collections import deque

from mavkin.events import Event, Reboot

MAX_SEGMENTS = 256  # a sender can fake a reboot with any 2 s step back: keep the latest only


class SegmentClock:
    """Maps vehicle boot time to session time. A reboot closes the current segment and
    the next one starts where it ended plus the host-time gap between them."""

    def __init__(self) -> None:
        self.segment = 0
        self.reboots = 0
        self.segments: deque[dict] = deque(maxlen=MAX_SEGMENTS)
        self._base = 0.0
        self._t0: float | None = None
        self._last = 0.0
        self.last_t_host: float | None = None

    def of(self, ev: Event) -> float:
        """Session time (s) of an event; the first event of a segment opens it."""
        if self._t0 is None:
            self._t0 = ev.t
            self.segments.append(
                {"segment": self.segment, "start_s": round(self._base, 3), "end_s": None}
            )
        ts = self._base + (ev.t - self._t0)
        if ts > self._last:
            self._last = ts
        return ts

    def at(self, t: float) -> float:
        """Session time of vehicle time ``t`` in the current segment (0 before it opens)."""
        return self._base + (t - self._t0) if self._t0 is not None else 0.0

    @property
    def now(self) -> float:
        """The latest session time seen."""
        return self._last

    def reboot(self, ev: Reboot) -> None:
        end = self._last
        if self.segments:
            self.segments[-1]["end_s"] = round(end, 3)
        gap = 0.0
        if self.last_t_host is not None:
            gap = max(0.0, ev.t_host - self.last_t_host)
        self._base = end + gap
        self._t0 = None
        self.segment += 1
        self.reboots += 1

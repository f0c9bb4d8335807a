"""Samples in order: a duplicated or reordered datagram gives a sample no newer than the last
of its stream; it is dropped and counted by type."""

from __future__ import annotations

from mavkin.events import Event


class StreamOrder:
    """Streams are (event type, message, instance): a sender picks at most 256 instances."""

    def __init__(self) -> None:
        self.stale: dict[str, int] = {}  # dropped, by event type
        self.reset()

    def reset(self) -> None:
        """A reboot: the boot clock starts again from zero."""
        self._last: dict[tuple, float] = {}

    def fresh(self, name: str, ev: Event) -> bool:
        key = (name, getattr(ev, "source", None), getattr(ev, "instance", 0))
        last = self._last.get(key)
        if last is not None and ev.t <= last:
            self.stale[name] = self.stale.get(name, 0) + 1
            return False
        self._last[key] = ev.t
        return True

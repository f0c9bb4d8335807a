"""Samples in order: a duplicated or reordered datagram gives a sample no newer than the last
of its stream; it is dropped and counted by type."""

from __future__ import annotations


class StreamOrder:
    """Streams are (event type, message, instance): a sender picks at most 256 instances."""

    def __init__(self) -> None:
        self.stale: dict[str, int] = {}  # dropped, by event type
        self.reset()

    def reset(self) -> None:
        """A reboot: the boot clock starts again from zero."""
        self._last: dict[tuple, float] = {}

    def fresh(self, stream: tuple[str, str, int], t: float) -> bool:
        """Whether a sample at ``t`` (s, boot clock) is newer than the last of its
        ``stream``: (event type name, message, instance)."""
        last = self._last.get(stream)
        if last is not None and t <= last:
            name = stream[0]
            self.stale[name] = self.stale.get(name, 0) + 1
            return False
        self._last[stream] = t
        return True

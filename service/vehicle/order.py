"""Samples in order: a duplicated or reordered datagram gives a sample no newer than the last
of its stream; it is dropped and counted by type.

A stream whose samples keep coming well behind its latest has two senders: a second
sender with the vehicle's system id whose clock runs ahead holds the stream (the real
samples all look stale), so that is reported (``conflict``), not only counted."""

from __future__ import annotations

from collections import deque

BEHIND_S = 0.1  # a sample this much older than its stream's latest: not reordering
CONFLICT_N = 5  # that many such samples within CONFLICT_WINDOW_S: two senders
CONFLICT_WINDOW_S = 2.0
CONFLICT_QUIET_S = 10.0  # s (boot clock) without one: the conflict is over


class StreamOrder:
    """Streams are (event type, message, instance): a sender picks at most 256 instances."""

    def __init__(self) -> None:
        self.stale: dict[str, int] = {}  # dropped, by event type
        self._behind: deque[float] = deque(maxlen=CONFLICT_N)
        # (message, seconds behind, boot time of the latest such sample) while two
        # senders' samples interleave; ``news``: it just started
        self.conflict: tuple[str, float, float] | None = None
        self.news = False
        self.reset()

    def reset(self) -> None:
        """A reboot: the boot clock starts again from zero."""
        self._last: dict[tuple, float] = {}
        self._behind.clear()
        self.conflict = None

    def fresh(self, stream: tuple[str, str, int], t: float) -> bool:
        """Whether a sample at ``t`` (s, boot clock) is newer than the last of its
        ``stream``: (event type name, message, instance)."""
        last = self._last.get(stream)
        if last is not None and t <= last:
            name = stream[0]
            self.stale[name] = self.stale.get(name, 0) + 1
            if last - t > BEHIND_S:
                self._behind_by(stream[1], last, last - t)
            return False
        self._last[stream] = t
        return True

    def _behind_by(self, message: str, last: float, lag: float) -> None:
        b = self._behind
        b.append(last)
        if self.conflict is not None:
            self.conflict = (message, lag, last)
        elif len(b) == CONFLICT_N and b[-1] - b[0] <= CONFLICT_WINDOW_S:
            self.conflict, self.news = (message, lag, last), True

    def conflict_over(self, t: float) -> bool:
        """Whether a conflict, at boot time ``t``, has had no sample behind for
        :data:`CONFLICT_QUIET_S` (it is then over)."""
        c = self.conflict
        if c is not None and t - c[2] > CONFLICT_QUIET_S:
            self.conflict = None
            self._behind.clear()
            return True
        return False

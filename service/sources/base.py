"""What every source gives the ingestion step.

A source is a driver: it produces MAVLink bytes with their host receive time
(``chunks``), or, for logs that are not MAVLink (DataFlash, ULog), ready
events (``events``). The runner reads it in a thread for live links, paces
replays by the vehicle clock, and feeds one :class:`~mavkin.ingest.Ingestor`.
Sources never see the hub or its subscribers; a live link only hears back
the control events of its own stream (``on_event``: heartbeats, command
acks, reboots) so that it can behave as a ground station.
"""

from __future__ import annotations

from collections.abc import Iterator

from mavkin.events import Event


class SourceError(Exception):
    """A source could not be opened or read; the message says what to do."""


class Source:
    """Base class. ``kind`` is ``"mavlink"`` (``chunks``) or ``"events"`` (``events``)."""

    name: str = "source"
    kind: str = "mavlink"
    live: bool = False
    # whether reading this log in a second process (``analyze --jobs``) pays: not where
    # reading costs less than handing its events over a pipe
    splits: bool = True

    def chunks(self) -> Iterator[tuple[float, bytes] | Event]:
        """``(t_host, bytes)`` as received; a live link may interleave LinkStatus events."""
        raise NotImplementedError

    def events(self) -> Iterator[Event]:
        raise NotImplementedError

    def pending(self) -> bool:
        """More input is already here (a live link under load): the reader may gather it
        before handing over, instead of waking the loop once per datagram."""
        return False

    def dropped_before_reading(self) -> int | None:
        """Input the operating system dropped before we read it (a full UDP receive
        buffer), counted since the source opened; None where that is not known."""
        return None

    def progress(self) -> tuple[float, float] | None:
        """``(done, total)`` (e.g. bytes of a file) for a progress bar, or None."""
        return None

    def records(self) -> dict[str, int] | None:
        """Records read by type, for a log that is not MAVLink (DataFlash types, ULog topics);
        None for MAVLink sources, whose frames ingestion counts."""
        return None

    def damage(self) -> dict | None:
        """What reading a log found damaged, once it has been read: ``stopped_at`` (the byte
        where reading ended before the file's end, and ``size``), ``skipped_bytes`` and
        ``skips`` (damaged stretches passed over), ``reason``; None when nothing was."""
        return None

    def on_event(self, event: Event) -> None:
        """Control feedback from ingestion of this source's own stream (thread-safe)."""

    def heard(self, sysids: set[int]) -> None:
        """From ingestion: frames of these system ids just came (thread-safe); a live link
        keeps a vehicle up by them."""

    def close(self) -> None:
        """Stop producing; safe to call from another thread and more than once."""

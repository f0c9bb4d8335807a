"""A :class:`~mavkin.view.store.VehicleStore` copied into another process, a delta at a time
(``mavkin run --web-process``: the dashboard's process keeps a mirror of the ingest
process's store).

:class:`StoreMirror` (the store's side) says what changed since its last delta: per vehicle
the latest payload of each kind that was replaced (the newest only: a kind updated ten
times between two deltas is sent once), the history rows and track points added, and every
alert, event and autopilot message in order (never skipped). :func:`apply_delta` (the
mirror's side) makes a second store read the same through every view the API and the
websocket use. The first delta carries everything the store holds, so a mirror started
late, or again, needs nothing else.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mavkin.view.store import VehicleStore

PAYLOADS_MAX = 10_000  # alerts and events waiting for the next delta
# history rows and track points a delta carries at most, all vehicles together: a mirror
# started beside a hundred vehicles' 600 s of history gets it in instalments, each a
# pickle of about half a megabyte, not one of a gigabyte that would stall the loop
ROWS_PER_DELTA = 4_000


@dataclass
class VehicleDelta:
    """What changed in one vehicle's view. ``latest``: the kinds replaced, newest payload
    each; ``rows``/``track``: history rows and track points added, oldest first."""

    sysid: int
    online: bool
    last_host: float
    latest: dict[str, dict[str, Any]]
    rows: np.ndarray  # (rows, columns): the store's ring rows, NaN where none was recorded
    track: np.ndarray
    # the first delta of a vehicle: its alerts, active alerts, events and messages so far
    kept: tuple[list, dict, list, list] | None = None


@dataclass
class StoreDelta:
    vehicles: list[VehicleDelta] = field(default_factory=list)
    payloads: list[tuple[int, dict[str, Any]]] = field(default_factory=list)  # in order
    dropped_vehicles: int = 0
    dropped_payloads: int = 0  # alerts and events the mirror never got (it fell behind)


@dataclass
class _Sent:
    state_version: int = -1
    status_version: int = -1
    rows_added: int = 0
    track_added: int = 0
    last_host: float = 0.0
    latest: dict[str, dict[str, Any]] = field(default_factory=dict)


class StoreMirror:
    """The store's side: call :meth:`delta` on the loop that writes the store."""

    def __init__(self, store: VehicleStore) -> None:
        self.store = store
        self._sent: dict[int, _Sent] = {}
        self._payloads: deque[tuple[int, dict[str, Any]]] = deque()
        self.dropped_payloads = 0
        store.listeners.append(self._on_payload)

    def close(self) -> None:
        self.store.listeners.remove(self._on_payload)

    def _on_payload(self, sysid: int, p: dict[str, Any]) -> None:
        if p.get("kind") == "forgotten":
            # the mirror frees the view too; should the vehicle come back, its first
            # delta carries everything again
            self._sent.pop(sysid, None)
        elif sysid not in self._sent:
            return  # a vehicle's first delta carries what it kept, this too
        if len(self._payloads) >= PAYLOADS_MAX:
            self._payloads.popleft()
            self.dropped_payloads += 1
        self._payloads.append((sysid, p))

    def delta(self, rows_max: int = ROWS_PER_DELTA) -> StoreDelta:
        """What changed since the last call (the first: everything, but at most
        ``rows_max`` history rows and track points: the oldest not yet sent)."""
        out = StoreDelta(dropped_vehicles=self.store.dropped_vehicles)
        budget = rows_max
        for sysid, v in self.store.vehicles.items():
            s = self._sent.get(sysid)
            first = s is None
            if first:
                s = self._sent[sysid] = _Sent()
            elif (
                # every payload the store takes moves its last_host; the online flag
                # moves with a version
                s.last_host == v.last_host
                and s.state_version == v.state_version
                and s.status_version == v.status_version
                and s.rows_added == v.rows_added  # an earlier delta's budget ran out
                and s.track_added == v.track_added
            ):
                continue
            latest = {k: p for k, p in v.latest.items() if s.latest.get(k) is not p}
            rows, n = v.history.unsent(v.rows_added - s.rows_added, budget)
            s.rows_added += n
            budget -= len(rows)
            track, n = v.track.unsent(v.track_added - s.track_added, budget)
            s.track_added += n
            budget -= len(track)
            kept = None
            if first:
                kept = (list(v.alerts), dict(v.active_alerts), list(v.events), list(v.messages))
            out.vehicles.append(
                VehicleDelta(sysid, v.online, v.last_host, latest, rows, track, kept)
            )
            s.state_version, s.status_version = v.state_version, v.status_version
            s.last_host = v.last_host
            s.latest = dict(v.latest)
        out.payloads = list(self._payloads)
        self._payloads.clear()
        out.dropped_payloads = self.dropped_payloads
        return out


def apply_delta(store: VehicleStore, delta: StoreDelta) -> None:
    """Make ``store`` (the mirror) read as the store the delta came from."""
    # alerts and events first, through the store's own path: its listeners (the websocket
    # clients' queues) hear of each, as they would in one process
    for sysid, p in delta.payloads:
        store.apply(sysid, p)
    for d in delta.vehicles:
        v = store.view(d.sysid)
        if v is None:
            continue
        state_before = v.state_version
        if d.kept is not None:
            alerts, active, events, messages = d.kept
            v.alerts.extend(alerts)
            v.active_alerts.update(active)
            v.events.extend(events)
            v.messages.extend(messages)
            v.state_version += 1
            v.status_version += 1
        v.latest.update(d.latest)
        if "status" in d.latest:
            v.status_version += 1
        if len(d.latest) > ("status" in d.latest):
            v.state_version += 1
        v.history.extend(d.rows)
        v.track.extend(d.track)
        if v.online != d.online:
            v.online = d.online
            v.state_version += 1
            v.status_version += 1
        v.last_host = d.last_host
        if v.waiting and v.state_version != state_before:
            v.wake_waiting()
    store.dropped_vehicles = delta.dropped_vehicles

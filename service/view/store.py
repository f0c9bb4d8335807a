"""What a dashboard sees of each vehicle, the same whether the vehicles are local or
come from zenoh: the latest payload of each kind, a bounded history, the track,
alerts and events.

The store takes update *payloads* (the JSON objects of
:mod:`mavkin.vehicle.updates`, as zenoh carries them): a local service feeds it
by subscribing to the hub (:meth:`VehicleStore.subscriber`), ``mavkin run
zenoh`` from zenoh samples. Everything in it is bounded: vehicles, history,
track, alerts, events. It lives on the event loop: only the loop writes it,
and the API reads it from async endpoints, so nothing races.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from mavkin.vehicle.updates import STATE_KINDS, Update
from mavkin.view.ring import Ring

MAX_VEHICLES = 255  # MAVLink system ids
HISTORY_S = 600.0  # seconds of history kept per vehicle
HISTORY_HZ = 60.0  # at most this many rows a second are kept
TRACK_POINTS = 6000  # GPS fixes with dead reckoning (20 min at 5 Hz)
ALERTS_KEPT = 200
EVENTS_KEPT = 100
FORGOTTEN_KEPT = 64  # vehicles no longer followed, what is kept of each (the latest)
MESSAGES_KEPT = 500  # the autopilot's timeline (STATUSTEXT, EKF flags, sensor health)

COLUMNS = (
    "t", "own_roll", "own_pitch", "own_yaw", "ap_roll", "ap_pitch", "ap_yaw",
    "truth_roll", "truth_pitch", "truth_yaw", "err_roll_deg", "err_pitch_deg", "err_yaw_deg",
)  # fmt: skip
TRACK_COLUMNS = ("t", "n", "e", "planar_n", "planar_e", "strapdown_n", "strapdown_e", "outage")
# what a vehicle's rings hold when full (the rest of a view is a few hundred small dicts)
HISTORY_BYTES = int(HISTORY_S * HISTORY_HZ) * len(COLUMNS) * 8
TRACK_BYTES = TRACK_POINTS * len(TRACK_COLUMNS) * 8
FRESH_S = 0.5  # autopilot/truth/error older than this (vehicle time) are not put in a row

Listener = Callable[[int, dict[str, Any]], None]


class VehicleView:
    """One vehicle as the dashboard sees it. ``t`` is vehicle time (s)."""

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.online = True
        self.latest: dict[str, dict[str, Any]] = {}
        self.history = Ring(len(COLUMNS), int(HISTORY_S * HISTORY_HZ))
        self.track = Ring(len(TRACK_COLUMNS), TRACK_POINTS)
        self.alerts: deque[dict[str, Any]] = deque(maxlen=ALERTS_KEPT)
        self.active_alerts: dict[str, dict[str, Any]] = {}
        self.events: deque[dict[str, Any]] = deque(maxlen=EVENTS_KEPT)
        self.messages: deque[dict[str, Any]] = deque(maxlen=MESSAGES_KEPT)
        self.last_host = 0.0
        self._last_row_t: float | None = None
        # bumped by whatever changes what an outlet makes of the state (the state kinds'
        # updates, status apart; an alert; a link change) and of the status (a status; a
        # link change): an outlet sends or re-encodes only when its version moved, and
        # never needs to hear of every update
        self.state_version = 0
        self.status_version = 0
        self.cache: dict[str, tuple[int, Any]] = {}  # an outlet's encodings, by version
        # woken at the state's next change: websocket clients whose tick found nothing new
        # (they send at once when it comes, not a tick later)
        self.waiting: list[Callable[[], None]] = []

    def wake_waiting(self) -> None:
        """The state changed: wake whoever waits for that (each once)."""
        waiting, self.waiting = self.waiting, []
        for wake in waiting:
            wake()

    def apply(self, p: dict[str, Any]) -> None:
        kind = p.get("kind")
        self.last_host = time.time()
        if kind in STATE_KINDS:
            self.latest[kind] = p
            if kind == "status":
                self.status_version += 1
            else:
                self.state_version += 1
                if self.waiting:
                    self.wake_waiting()
            if kind == "estimate":
                self._row(p)
            elif kind == "position":
                self._track(p)
        elif kind == "alert":
            self.state_version += 1  # the active alerts are in the state
            if self.waiting:
                self.wake_waiting()
            self.alerts.append(p)
            key = p.get("axis", "?")
            if p.get("state") == "start":
                self.active_alerts[key] = p
            else:
                self.active_alerts.pop(key, None)
        elif kind == "autopilot_message":
            self.messages.append(p)
        else:
            self.events.append(p)
            if kind == "link":  # online is in the state and the status
                self.state_version += 1
                self.status_version += 1
                if self.waiting:
                    self.wake_waiting()
            elif kind == "reboot":
                self._last_row_t = None  # the boot clock starts again

    def _near(self, kind: str, t: float) -> dict[str, Any] | None:
        p = self.latest.get(kind)
        if p is None or p.get("t") is None or abs(p["t"] - t) > FRESH_S:
            return None
        return p

    def _row(self, est: dict[str, Any]) -> None:
        t = est.get("t")
        if t is None:
            return
        last = self._last_row_t
        if last is not None and 0 <= t - last < 1.0 / HISTORY_HZ * 0.999:
            return
        self._last_row_t = t
        ap, tr, er = self._near("autopilot", t), self._near("truth", t), self._near("error", t)
        self.history.append(
            (
                t, est["roll"], est["pitch"], est["yaw"],
                *((ap["roll"], ap["pitch"], ap["yaw"]) if ap else (None, None, None)),
                *((tr["roll"], tr["pitch"], tr["yaw"]) if tr else (None, None, None)),
                *((er["roll_deg"], er["pitch_deg"], er["yaw_deg"]) if er else (None, None, None)),
            )
        )  # fmt: skip

    def _track(self, pos: dict[str, Any]) -> None:
        gps = self.latest.get("gps")
        if gps is None:
            return
        n, e = gps["ned"][0], gps["ned"][1]
        pl = pos.get("planar") or (None, None)
        sd = pos.get("strapdown") or (None, None)
        self.track.append((pos.get("t"), n, e, pl[0], pl[1], sd[0], sd[1], bool(pos.get("outage"))))

    # --------------------------------------------------------------- views

    @property
    def rows_added(self) -> int:
        """History rows ever added (the ring drops the oldest): what a mirror has not had."""
        return self.history.added

    @property
    def track_added(self) -> int:
        return self.track.added

    def history_arrays(self, seconds: float, hz: float | None) -> dict[str, np.ndarray]:
        """The last ``seconds`` of history (vehicle time), at most ``hz`` rows a second: a
        column each, NaN where nothing was recorded (a copy: the ring moves on)."""
        return history_window(self.history.tail(), seconds, hz)

    def history_columns(self, seconds: float, hz: float | None) -> dict[str, list]:
        """:meth:`history_arrays` as lists, None where nothing was recorded."""
        return {
            c: [None if v != v else v for v in a.tolist()]
            for c, a in self.history_arrays(seconds, hz).items()
        }

    def track_since(self, t0: float | None, every: int = 1) -> list[list]:
        """Track points (:data:`TRACK_COLUMNS`) from vehicle time ``t0`` on (all without),
        every ``every``-th; ``outage`` a bool, NaN where a position was not recorded."""
        return track_window(self.track.tail(), t0, every)

    def rows_between(self, start: float, end: float) -> Iterator[tuple]:
        """History rows with ``start <= t <= end`` (vehicle time), oldest first, None where
        nothing was recorded."""
        return rows_in(self.history.tail(), start, end)


def history_window(rows: np.ndarray, seconds: float, hz: float | None) -> dict[str, np.ndarray]:
    """:meth:`VehicleView.history_arrays` of a snapshot of the ring (``Ring.tail()``): it
    touches nothing of the view, so it may run off the loop."""
    if len(rows):
        t = rows[:, 0]
        start = t[-1] - seconds
        # back only as far as time runs in order: a reboot's earlier segment is not in it
        out = np.flatnonzero((t < start) | (t > t[-1]))
        if len(out):
            rows = rows[out[-1] + 1 :]
        if hz and len(rows):
            rows = rows[_every(rows[:, 0].tolist(), 1.0 / hz * 0.999)]
    cols = np.ascontiguousarray(rows.T)  # each column contiguous: orjson writes it as is
    return {c: cols[i] for i, c in enumerate(COLUMNS)}


def rows_in(rows: np.ndarray, start: float, end: float) -> Iterator[tuple]:
    """The rows of a history snapshot with ``start <= t <= end``, None for NaN."""
    for r in rows[(rows[:, 0] >= start) & (rows[:, 0] <= end)].tolist():
        yield tuple(None if v != v else v for v in r)


def track_window(pts: np.ndarray, t0: float | None, every: int = 1) -> list[list]:
    """:meth:`VehicleView.track_since` of a snapshot of the track ring."""
    if t0 is not None:
        pts = pts[pts[:, 0] >= t0]  # a NaN time compares false: left out
    out = pts[::every].tolist()
    for p in out:
        p[7] = p[7] == 1.0
    return out


def _every(t: list[float], step: float) -> list[int]:
    """Indexes of the rows kept when no two kept are closer than ``step`` in time."""
    keep, next_t = [], -math.inf
    for i, ti in enumerate(t):
        if ti >= next_t:
            keep.append(i)
            next_t = ti + step
    return keep


class VehicleStore:
    """All vehicles. ``listeners`` are told of every payload that is not of a state kind
    (alerts, events, the autopilot's messages: the websocket's feed of what is never
    skipped); the state is read when wanted, by :attr:`VehicleView.state_version`, so a
    hundred dashboards cost the ingestion nothing per update."""

    def __init__(self) -> None:
        self.vehicles: dict[int, VehicleView] = {}
        # vehicles no longer followed (silent past --forget-after): what is kept of each
        self.forgotten: dict[int, dict[str, Any]] = {}
        self.dropped_vehicles = 0
        self.listeners: list[Listener] = []

    def view(self, sysid: int) -> VehicleView | None:
        v = self.vehicles.get(sysid)
        if v is None:
            if len(self.vehicles) >= MAX_VEHICLES or not 0 < sysid < 256:
                self.dropped_vehicles += 1
                return None
            v = self.vehicles[sysid] = VehicleView(sysid)
        return v

    def apply(self, sysid: int, payload: dict[str, Any]) -> None:
        kind = payload.get("kind")
        if kind == "forgotten":
            self._forget(sysid, payload)
            return
        v = self.view(sysid)
        if v is None:
            return
        if kind == "link":
            v.online = payload.get("state") == "up"
        v.apply(payload)
        if kind not in STATE_KINDS:
            for cb in self.listeners:
                cb(sysid, payload)

    def _forget(self, sysid: int, payload: dict[str, Any]) -> None:
        """Free the vehicle's view (its rings are most of the store's memory); keep the
        payload of a silent one, the latest ``FORGOTTEN_KEPT``; tell the listeners (a websocket client of
        the vehicle hears of it)."""
        v = self.vehicles.pop(sysid, None)
        if v is not None:
            v.online = False
            v.wake_waiting()
        self.forgotten.pop(sysid, None)
        if payload.get("reason") != "rewind":  # a log replayed again forgets nothing
            self.forgotten[sysid] = payload
        while len(self.forgotten) > FORGOTTEN_KEPT:
            self.forgotten.pop(next(iter(self.forgotten)))
        for cb in self.listeners:
            cb(sysid, payload)

    def set_online(self, sysid: int, online: bool) -> None:
        # an end never makes a view: a forgotten vehicle's liveliness ending must not
        # bring it back
        v = self.view(sysid) if online else self.vehicles.get(sysid)
        if v is not None and v.online != online:
            v.online = online
            self.apply(
                sysid,
                {"kind": "link", "t": None, "t_host": time.time(),
                 "state": "up" if online else "lost", "detail": "liveliness"},
            )  # fmt: skip

    def subscriber(self) -> Callable[[int, Update], None]:
        """A hub subscriber that keeps this store up to date (local vehicles)."""

        def on_update(sysid: int, update: Update) -> None:
            self.apply(sysid, update.payload())

        return on_update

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
from collections.abc import Callable
from typing import Any

from mavkin.vehicle.updates import STATE_KINDS, Update

MAX_VEHICLES = 255  # MAVLink system ids
HISTORY_S = 600.0  # seconds of history kept per vehicle
HISTORY_HZ = 60.0  # at most this many rows a second are kept
TRACK_POINTS = 6000  # GPS fixes with dead reckoning (20 min at 5 Hz)
ALERTS_KEPT = 200
EVENTS_KEPT = 100
MESSAGES_KEPT = 500  # the autopilot's timeline (STATUSTEXT, EKF flags, sensor health)

COLUMNS = (
    "t", "own_roll", "own_pitch", "own_yaw", "ap_roll", "ap_pitch", "ap_yaw",
    "truth_roll", "truth_pitch", "truth_yaw", "err_roll_deg", "err_pitch_deg", "err_yaw_deg",
)  # fmt: skip
FRESH_S = 0.5  # autopilot/truth/error older than this (vehicle time) are not put in a row

Listener = Callable[[int, dict[str, Any]], None]


class VehicleView:
    """One vehicle as the dashboard sees it. ``t`` is vehicle time (s)."""

    def __init__(self, sysid: int) -> None:
        self.sysid = sysid
        self.online = True
        self.latest: dict[str, dict[str, Any]] = {}
        self.history: deque[tuple] = deque(maxlen=int(HISTORY_S * HISTORY_HZ))
        self.track: deque[tuple] = deque(maxlen=TRACK_POINTS)
        self.alerts: deque[dict[str, Any]] = deque(maxlen=ALERTS_KEPT)
        self.active_alerts: dict[str, dict[str, Any]] = {}
        self.events: deque[dict[str, Any]] = deque(maxlen=EVENTS_KEPT)
        self.messages: deque[dict[str, Any]] = deque(maxlen=MESSAGES_KEPT)
        self.last_host = 0.0
        self._last_row_t: float | None = None
        # rows and points ever added (the rings drop the oldest): what a mirror has not had
        self.rows_added = 0
        self.track_added = 0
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
        self.rows_added += 1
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
        self.track_added += 1
        self.track.append((pos.get("t"), n, e, pl[0], pl[1], sd[0], sd[1], bool(pos.get("outage"))))

    # --------------------------------------------------------------- views

    def history_columns(self, seconds: float, hz: float | None) -> dict[str, list]:
        """The last ``seconds`` of history (vehicle time), at most ``hz`` rows a second."""
        rows = self.history
        out: dict[str, list] = {c: [] for c in COLUMNS}
        if not rows:
            return out
        t_end = rows[-1][0]
        start = t_end - seconds
        picked = []
        next_t = -math.inf
        step = 1.0 / hz if hz else 0.0
        # walk back only as far as needed: the ring is in time order within a segment
        for r in reversed(rows):
            if r[0] < start or r[0] > t_end:
                break
            picked.append(r)
        picked.reverse()
        for r in picked:
            if r[0] >= next_t:
                for c, v in zip(COLUMNS, r, strict=True):
                    out[c].append(v)
                next_t = r[0] + step * 0.999
        return out

    def rows_between(self, start: float, end: float):
        """History rows with ``start <= t <= end`` (vehicle time), oldest first."""
        for r in list(self.history):
            if start <= r[0] <= end:
                yield r


class VehicleStore:
    """All vehicles. ``listeners`` are told of every payload that is not of a state kind
    (alerts, events, the autopilot's messages: the websocket's feed of what is never
    skipped); the state is read when wanted, by :attr:`VehicleView.state_version`, so a
    hundred dashboards cost the ingestion nothing per update."""

    def __init__(self) -> None:
        self.vehicles: dict[int, VehicleView] = {}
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
        v = self.view(sysid)
        if v is None:
            return
        kind = payload.get("kind")
        if kind == "link":
            v.online = payload.get("state") == "up"
        v.apply(payload)
        if kind not in STATE_KINDS:
            for cb in self.listeners:
                cb(sysid, payload)

    def set_online(self, sysid: int, online: bool) -> None:
        v = self.view(sysid)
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

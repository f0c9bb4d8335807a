"""The store's mirror (``mavkin run --web-process``): a second store fed deltas through
pickle, as the web process is, reads the same as the store through every view the API and
the websocket use."""

import pickle
import random

from mavkin.outlets.web.routes.vehicles import state_of
from mavkin.session import Session
from mavkin.sim import Simulator
from mavkin.vehicle.updates import (
    AlertUpdate,
    AutopilotMessageUpdate,
    EstimateUpdate,
    LinkUpdate,
)
from mavkin.view.mirror import PAYLOADS_MAX, StoreMirror, apply_delta
from mavkin.view.ring import Ring
from mavkin.view.store import VehicleStore


def _ship(mirror: StoreMirror, twin: VehicleStore):
    """One delta across a process boundary's worth of pickling; returns it."""
    delta = pickle.loads(pickle.dumps(mirror.delta(), protocol=pickle.HIGHEST_PROTOCOL))
    apply_delta(twin, delta)
    return delta


def _seen(store: VehicleStore) -> dict:
    """Everything the API and the websocket read of each vehicle."""
    out = {"dropped": store.dropped_vehicles}
    for sysid, v in sorted(store.vehicles.items()):
        out[sysid] = {
            "state": state_of(v),
            "history": v.history_columns(600.0, None),
            "history_10hz": v.history_columns(30.0, 10.0),
            "track": list(v.track),
            "alerts": list(v.alerts),
            "events": list(v.events),
            "messages": list(v.messages),
            "last_host": v.last_host,
        }
    return out


def _extras(store: VehicleStore, sysid: int, k: int) -> None:
    """Alerts, a link loss and return, and an autopilot message between the samples."""
    t = float(k)
    alert = {"axis": "roll", "start_s": t, "cause": "test"}
    store.apply(sysid, AlertUpdate(t, 0.0, "start", alert).payload())
    store.apply(sysid, AutopilotMessageUpdate(t, 0.0, t, "statustext", 4, f"line {k}").payload())
    if k % 3 == 0:
        store.apply(sysid, AlertUpdate(t + 0.5, 0.0, "end", alert).payload())
    if k % 4 == 1:
        store.apply(sysid, LinkUpdate(t, 0.0, "lost", "no heartbeat").payload())
        store.apply(sysid, LinkUpdate(t, 0.0, "up", "heartbeat").payload())
    if k % 5 == 2:
        store.set_online(sysid, False)


def test_a_mirror_fed_deltas_reads_as_the_store_throughout_a_flight():
    store, twin = VehicleStore(), VehicleStore()
    session = Session()
    session.hub.subscribe(store.subscriber())
    sim = Simulator(scenario="square", seed=3)
    rng = random.Random(1)
    session.feed(sim.frames(3.0))  # the mirror starts late: its first delta carries all
    _extras(store, 1, 0)
    mirror = StoreMirror(store)
    for k in range(1, 25):
        # deltas at uneven intervals, from a twentieth of a second to two seconds
        session.feed(sim.frames(rng.choice([0.05, 0.3, 1.0, 2.0])))
        if k % 2:
            _extras(store, 1, k)
        if k == 7:
            _extras(store, 2, k)  # a second vehicle appears between two deltas
        _ship(mirror, twin)
        assert _seen(twin) == _seen(store), k
    assert len(store.vehicles[1].history) > 1000 and len(store.vehicles[1].track) > 50
    assert any(a["state"] == "end" for a in twin.vehicles[1].alerts)
    assert twin.vehicles[2].online is False  # set_online's link event, then the flag


def test_the_twins_versions_move_only_when_the_stores_do():
    """A websocket client sends a vehicle's state when its version moved: the mirror must
    move the twin's exactly then (a status moves only the status's)."""
    store, twin = VehicleStore(), VehicleStore()
    session = Session()
    session.hub.subscribe(store.subscriber())
    sim = Simulator(scenario="hover", seed=2)
    session.feed(sim.frames(2.0))
    mirror = StoreMirror(store)
    _ship(mirror, twin)
    v, w = store.vehicles[1], twin.vehicles[1]
    state, status = w.state_version, w.status_version
    assert not _ship(mirror, twin).vehicles  # nothing changed: nothing sent
    assert (w.state_version, w.status_version) == (state, status)
    store.apply(1, {**v.latest["estimate"], "t": v.latest["estimate"]["t"] + 0.02})
    d = _ship(mirror, twin)
    assert set(d.vehicles[0].latest) == {"estimate"}
    assert w.state_version == state + 1 and w.status_version == status
    woken = []
    w.waiting.append(lambda: woken.append("twin"))
    v.waiting.append(lambda: woken.append("store"))
    store.apply(1, {**v.latest["status"]})
    d = _ship(mirror, twin)
    assert set(d.vehicles[0].latest) == {"status"}
    assert w.state_version == state + 1 and w.status_version == status + 1
    assert woken == []  # a status is not the state: a client waiting for it sleeps on
    # ten estimates between two deltas: the newest only, one version step
    t0 = v.latest["estimate"]["t"]
    for i in range(10):
        store.apply(1, {**v.latest["estimate"], "t": t0 + 0.02 * (i + 1)})
    d = _ship(mirror, twin)
    assert d.vehicles[0].latest["estimate"]["t"] == t0 + 0.2
    assert w.state_version == state + 2
    # whoever waited for the state's next change was woken once, and forgotten
    assert woken == ["store", "twin"] and v.waiting == [] and w.waiting == []


def test_alerts_and_events_are_never_coalesced_and_their_overflow_is_counted():
    store, twin = VehicleStore(), VehicleStore()
    store.apply(1, LinkUpdate(0.0, 0.0, "up", "heartbeat").payload())
    mirror = StoreMirror(store)
    _ship(mirror, twin)
    heard = []
    twin.listeners.append(lambda sysid, p: heard.append((sysid, p["kind"], p.get("text"))))
    for k in range(PAYLOADS_MAX + 7):
        store.apply(1, AutopilotMessageUpdate(k, 0.0, k, "statustext", 6, f"m{k}").payload())
    d = _ship(mirror, twin)
    assert d.dropped_payloads == 7 and mirror.dropped_payloads == 7
    # the twin's listeners (the websocket clients' queues) hear each one kept, in order
    assert [h[2] for h in heard] == [f"m{k}" for k in range(7, PAYLOADS_MAX + 7)]
    assert list(twin.vehicles[1].messages) == list(store.vehicles[1].messages)
    # messages move no version, but the vehicle's last word (the API's age_s) is theirs
    assert twin.vehicles[1].last_host == store.vehicles[1].last_host


def test_rows_go_oldest_first_within_the_budget_and_those_dropped_count_as_sent():
    def unsent(ring, n, most):
        rows, k = ring.unsent(n, most)
        return rows.ravel().tolist(), k

    ring = Ring(1, 10)
    ring.extend(range(10))
    assert unsent(ring, 0, 5) == ([], 0) and unsent(ring, -3, 5) == ([], 0)
    assert unsent(ring, 3, 100) == ([7, 8, 9], 3)
    assert unsent(ring, 10, 100) == (list(range(10)), 10)
    assert unsent(ring, 10, 4) == ([0, 1, 2, 3], 4)  # the oldest unsent first
    assert unsent(ring, 10, 0) == ([], 0)
    ring.extend(range(10, 25))  # 15 added since, 10 kept: 5 are gone
    assert unsent(ring, 15, 100) == (list(range(15, 25)), 15)
    assert unsent(ring, 15, 3) == ([15, 16, 17], 8)
    assert unsent(ring, 15, 0) == ([], 5)
    big = Ring(1, 1000)
    big.extend(range(1000))
    assert unsent(big, 100, 1000) == (list(range(900, 1000)), 100)
    assert unsent(big, 100, 70) == (list(range(900, 970)), 70)


def test_a_mirror_started_late_gets_the_history_in_instalments_in_order():
    store, twin = VehicleStore(), VehicleStore()
    t = {1: 0.0, 2: 0.0}

    def fly(seconds: float) -> None:
        for sysid in (1, 2):
            for _ in range(int(seconds * 50)):
                t[sysid] += 0.02
                store.apply(sysid, EstimateUpdate(t[sysid], 0.0).payload())

    fly(60.0)  # 3,000 rows each before the mirror starts
    mirror = StoreMirror(store)
    sizes = []
    for k in range(40):
        d = mirror.delta(rows_max=700)
        apply_delta(twin, pickle.loads(pickle.dumps(d)))
        sizes.append(sum(len(v.rows) for v in d.vehicles))
        if _seen(twin) == _seen(store):
            break
        if k % 2:  # 10 rows each meanwhile, every other delta; between, nothing new
            fly(0.2)
    assert _seen(twin) == _seen(store)
    assert max(sizes) == 700 and 9 <= len(sizes) <= 12, sizes
    # in time order throughout, each vehicle's from its first row
    for sysid in (1, 2):
        ts = [r[0] for r in twin.vehicles[sysid].history]
        assert ts == sorted(ts) and ts[0] == store.vehicles[sysid].history[0][0]


def test_a_mirror_that_is_closed_stops_listening():
    store = VehicleStore()
    mirror = StoreMirror(store)
    assert mirror._on_payload in store.listeners
    mirror.close()
    assert store.listeners == []

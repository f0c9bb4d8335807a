"""Vehicles that went silent are forgotten: memory and the --max-vehicles slot freed, the
summary kept, the same on the web store, its mirror and zenoh's viewer."""

from mavkin.session import Session
from mavkin.sim import Simulator
from mavkin.view.mirror import StoreMirror, apply_delta
from mavkin.view.store import VehicleStore


def _fly(session: Session, sysid: int, seconds: float, t0: float = 0.0) -> None:
    """``seconds`` of a simulated vehicle, stamped from host time ``t0`` on."""
    frames = Simulator(scenario="hover", seed=sysid, sysid=sysid).frames(seconds)
    session.feed((t0 + t, raw) for t, raw in frames)


def test_a_silent_vehicle_is_forgotten_its_summary_kept_and_its_slot_free():
    session = Session(max_vehicles=2, forget_after_s=60.0)
    store, twin = VehicleStore(), VehicleStore()
    mirror = StoreMirror(store)
    heard = []
    session.hub.subscribe(store.subscriber())
    session.hub.subscribe(lambda s, u: heard.append((s, u.kind, u.payload())))
    _fly(session, 1, 20.0, t0=1000.0)
    _fly(session, 2, 20.0, t0=1000.0)
    apply_delta(twin, mirror.delta())
    assert sorted(twin.vehicles) == [1, 2] and len(store.vehicles[2].history) > 500
    _fly(session, 3, 2.0, t0=1020.0)  # no slot: refused
    assert 3 not in session.hub.vehicles and session.hub.refused[3] > 0
    last_heard = session.hub.vehicles[2].heard
    assert 1019.0 < last_heard <= 1020.0

    assert session.hub.forget_silent(last_heard + 59.0) == []  # not yet
    _fly(session, 1, 1.0, t0=last_heard + 50.0)  # vehicle 1 talks again: it stays
    assert session.hub.forget_silent(last_heard + 60.5) == [2]
    gone = [p for s, kind, p in heard if kind == "forgotten"]
    assert sorted(session.hub.vehicles) == [1] and len(gone) == 1
    kept = gone[0]
    assert kept["silent_s"] >= 60.0 and kept["summary"]["flight"]["armed_s"] is not None
    assert kept["summary"]["metrics"]["vs_autopilot"]["samples"] > 500

    # the web store frees the view and keeps the summary; so does its mirror
    assert sorted(store.vehicles) == [1] and store.forgotten[2]["silent_s"] == kept["silent_s"]
    apply_delta(twin, mirror.delta())
    assert sorted(twin.vehicles) == [1] and 2 in twin.forgotten
    store.set_online(2, False)  # its liveliness ending (zenoh) brings no view back
    assert 2 not in store.vehicles

    # the slot is free: vehicle 3 is followed now; vehicle 2, back, starts afresh
    _fly(session, 3, 2.0, t0=last_heard + 61.0)
    assert 3 in session.hub.vehicles
    _fly(session, 2, 2.0, t0=last_heard + 62.0)
    assert 2 not in session.hub.vehicles  # the two slots are 1 and 3's
    assert session.hub.forget_silent(last_heard + 200.0) == [1, 3]
    _fly(session, 2, 2.0, t0=last_heard + 201.0)
    assert session.hub.vehicles[2].counts["ImuSample"] <= 2 * 50 + 1
    apply_delta(twin, mirror.delta())
    assert sorted(twin.vehicles) == [2] and len(twin.vehicles[2].history) < 200


def test_without_a_timeout_no_vehicle_is_ever_forgotten():
    session = Session()
    _fly(session, 1, 2.0)
    assert session.hub.forget_silent(1e12) == [] and 1 in session.hub.vehicles


def test_a_forgotten_vehicle_leaves_zenoh_its_token_and_state_gone_the_event_sent():
    import json

    from mavkin.outlets.zenoh.publisher import ZenohPublisher

    from .conftest import require
    from .live import free_port, wait_for

    zenoh = require("zenoh")

    def config(mode, **eps):
        c = zenoh.Config()
        c.insert_json5("mode", json.dumps(mode))
        c.insert_json5("scouting/multicast/enabled", "false")
        for k, v in eps.items():
            c.insert_json5(f"{k}/endpoints", json.dumps(v))
        return c

    ep = f"tcp/127.0.0.1:{free_port()}"
    node = zenoh.open(config("router", listen=[ep]))
    viewer = zenoh.open(config("client", connect=[ep]))
    events = []
    sub = viewer.declare_subscriber(
        "mavkin/vehicle/*/event", lambda s: events.append(json.loads(s.payload.to_string()))
    )
    publisher = ZenohPublisher(node, "mavkin")
    session = Session(forget_after_s=10.0)
    session.hub.subscribe(publisher)

    def alive() -> list[str]:
        return [str(r.ok.key_expr) for r in viewer.liveliness().get("mavkin/vehicle/*/alive")]

    def states() -> list[str]:
        return [str(r.ok.key_expr) for r in viewer.get("mavkin/vehicle/*/state") if r.ok]

    try:
        _fly(session, 4, 5.0, t0=100.0)
        assert publisher.flush()
        wait_for(lambda: alive() == ["mavkin/vehicle/4/alive"], 10, what="the vehicle's token")
        assert states() == ["mavkin/vehicle/4/state"]
        assert session.hub.forget_silent(200.0) == [4]
        assert publisher.flush()
        wait_for(lambda: alive() == [], 10, what="no token")
        assert states() == []
        wait_for(lambda: [e for e in events if e["kind"] == "forgotten"], 10, what="the event")
        gone = [e for e in events if e["kind"] == "forgotten"][0]
        assert gone["silent_s"] >= 95.0 and gone["summary"]["flight"] is not None
    finally:
        publisher.close()
        sub.undeclare()
        viewer.close()
        node.close()

"""The hub: pipelines per vehicle, subscribers that cannot stop or slow ingestion."""

from mavkin.session import Session
from mavkin.sim import Simulator
from mavkin.vehicle.pipeline import PipelineSettings
from mavkin.vehicle.updates import (
    AlertUpdate,
    EstimateUpdate,
    LinkUpdate,
    RebootUpdate,
    StatusUpdate,
)
from mavkin.view.store import ALERTS_KEPT, VehicleStore

HISTORY_ROWS = VehicleStore().view(1).history.maxlen


def test_the_view_keeps_the_latest_state_and_bounded_rings():
    store = VehicleStore()
    on_update = store.subscriber()
    for i in range(HISTORY_ROWS + 5_000):
        t = i / 50.0
        on_update(1, EstimateUpdate(t, 0.0))
        on_update(2, EstimateUpdate(-1.0 - t, 0.0))  # never in a row: t goes back
    for i in range(ALERTS_KEPT + 50):
        on_update(1, AlertUpdate(float(i), 0.0, "start", {"axis": "roll", "start_s": float(i)}))
    v1, v2 = store.vehicles[1], store.vehicles[2]
    assert v1.latest["estimate"]["t"] == (HISTORY_ROWS + 4_999) / 50.0
    assert len(v1.history) == HISTORY_ROWS and v1.history[-1][0] == v1.latest["estimate"]["t"]
    assert len(v1.alerts) == ALERTS_KEPT and v1.alerts[-1]["start_s"] == ALERTS_KEPT + 49
    assert v2.latest["estimate"]["t"] < 0


def test_a_reboot_or_link_change_is_never_overwritten_by_a_status_snapshot():
    store = VehicleStore()
    on_update = store.subscriber()
    on_update(1, RebootUpdate(1.0, 0.0, 1, 300.0))
    on_update(1, LinkUpdate(1.0, 0.0, "lost", "no heartbeat"))
    for i in range(5):
        on_update(1, StatusUpdate(float(i), 0.0, {"link": "up"}))
    v = store.vehicles[1]
    assert [e["kind"] for e in v.events] == ["reboot", "link"]
    assert v.latest["status"]["t"] == 4.0 and v.online is False


def test_a_failing_subscriber_is_counted_and_never_stops_ingestion():
    calls = []

    def broken(sysid, update):
        raise RuntimeError("subscriber bug")

    session = Session()
    session.hub.subscribe(broken)
    session.hub.subscribe(lambda sysid, u: calls.append(u.kind))
    session.feed(Simulator(scenario="hover", seed=1).frames(10))
    assert sum(session.hub.subscriber_errors.values()) > 0
    assert "estimate" in calls and "status" in calls
    assert session.hub.vehicles[1].counts["ImuSample"] == 500


def test_pipeline_updates_reach_the_view_decimated_to_the_publish_rate():
    store = VehicleStore()
    estimates = []
    session = Session(PipelineSettings(publish_rate_hz=10.0))
    session.hub.subscribe(store.subscriber())
    session.hub.subscribe(lambda s, u: estimates.append(u.t) if u.kind == "estimate" else None)
    session.feed(Simulator(scenario="square", seed=1).frames(30))
    latest = store.vehicles[1].latest
    assert {"estimate", "autopilot", "error", "gps", "position", "status", "truth"} <= set(latest)
    est = latest["estimate"]
    assert set(est) >= {"kind", "t", "t_host", "q", "roll", "pitch", "yaw"}
    # 50 Hz IMU decimated to 10 Hz: one estimate every 0.1 s of vehicle time
    gaps = [b - a for a, b in zip(estimates, estimates[1:], strict=False)]
    assert len(gaps) > 100 and all(abs(g - 0.1) < 1e-6 for g in gaps[1:])


def test_publish_rate_zero_gives_every_imu_sample():
    ts = []
    session = Session(PipelineSettings(publish_rate_hz=0.0))
    session.hub.subscribe(lambda s, u: ts.append(u.t) if u.kind == "estimate" else None)
    session.feed(Simulator(scenario="hover", seed=1, imu_rate=50.0).frames(10))
    # from alignment on, one estimate per 50 Hz IMU sample, the last one included
    gaps = [b - a for a, b in zip(ts, ts[1:], strict=False)]
    assert len(ts) > 400 and all(abs(g - 0.02) < 1e-6 for g in gaps)
    assert ts[-1] == session.hub.vehicles[1].t_imu


def test_two_vehicles_in_one_stream_get_their_own_pipelines(tmp_path):
    from mavkin.commands.analyze import analyze
    from mavkin.sim.simulator import EPOCH0
    from mavkin.sources.tlog import TlogWriter

    a = Simulator(scenario="square", seed=1, sysid=1).frames(60)
    b = Simulator(scenario="rover", seed=2, sysid=7).frames(60)
    merged = sorted(list(a) + list(b), key=lambda x: x[0])
    path = str(tmp_path / "two.tlog")
    w = TlogWriter(path)
    for t, raw in merged:
        w.write(EPOCH0 + t, raw)
    w.close()
    r = analyze(path, progress=False)
    by_id = {v["sysid"]: v for v in r["vehicles"]}
    assert set(by_id) == {1, 7}
    assert by_id[1]["vehicle_type"] == 2 and by_id[7]["vehicle_type"] == 10
    for v in by_id.values():
        assert v["attitude"]["vs_truth"]["roll_rms_deg"] < 2.0
        assert v["dead_reckoning"]["vs_gps"]["fixes"] > 200


def test_the_websocket_state_is_encoded_once_per_update_for_every_client():
    import json

    from mavkin.outlets.web.routes.ws import _state_body

    store = VehicleStore()
    on_update = store.subscriber()
    on_update(1, EstimateUpdate(1.0, 0.0))
    v = store.vehicles[1]
    a = _state_body(v)
    assert _state_body(v) is a  # the same vehicle state: one encoding, shared
    on_update(1, EstimateUpdate(1.02, 0.0))
    b = _state_body(v)
    assert b is not a and json.loads("{" + b)["t"] == 1.02
    store.set_online(1, False)  # not a pipeline update, but it changes the frame
    assert json.loads("{" + _state_body(v))["online"] is False


def test_the_websocket_status_frame_is_encoded_once_per_status_for_every_client():
    import json

    from mavkin.outlets.web.routes.ws import _status_frame

    store = VehicleStore()
    on_update = store.subscriber()
    on_update(1, EstimateUpdate(1.0, 0.0))
    v = store.vehicles[1]
    assert _status_frame(v) is None  # no status yet: nothing to send
    on_update(1, StatusUpdate(1.0, 0.0, {"link": "up"}))
    a = _status_frame(v)
    on_update(1, EstimateUpdate(1.02, 0.0))  # a state update: the status frame stands
    assert _status_frame(v) is a
    assert json.loads(a) == {"type": "status", "sysid": 1, "online": True, "kind": "status",
                             "t": 1.0, "t_host": 0.0, "link": "up"}  # fmt: skip
    on_update(1, StatusUpdate(2.0, 0.0, {"link": "up"}))
    b = _status_frame(v)
    assert b is not a and json.loads(b)["t"] == 2.0
    store.set_online(1, False)  # the same status, but online is in the frame
    assert json.loads(_status_frame(v))["online"] is False


def test_the_store_tells_of_alerts_and_events_and_versions_the_state_for_the_rest():
    # a websocket client listens for what it must never skip; the state it reads when it
    # sends, so that its cost does not grow with the updates of every vehicle
    store = VehicleStore()
    heard = []
    store.listeners.append(lambda sysid, p: heard.append((sysid, p["kind"])))
    on_update = store.subscriber()
    on_update(1, EstimateUpdate(1.0, 0.0))
    on_update(2, EstimateUpdate(1.0, 0.0))
    on_update(1, StatusUpdate(1.0, 0.0, {"link": "up"}))
    v = store.vehicles[1]
    assert heard == [] and (v.state_version, v.status_version) == (1, 1)
    on_update(1, AlertUpdate(2.0, 0.0, "start", {"axis": "roll", "start_s": 2.0}))
    on_update(1, RebootUpdate(3.0, 0.0, 1, 300.0))
    store.set_online(1, False)
    assert heard == [(1, "alert"), (1, "reboot"), (1, "link")]
    # the alert (alerts_active) and the link (online) change the state frame, the link the
    # status frame too; a reboot neither
    assert (v.state_version, v.status_version) == (3, 2)
    assert store.vehicles[2].state_version == 1


def test_a_samples_estimate_goes_out_before_the_status_that_fell_due_with_it_is_made():
    # the status (every running score) is the heaviest update: an outlet must have the
    # sample's estimate before the hub spends its time making it
    log: list[tuple[str, float]] = []
    session = Session(PipelineSettings(publish_rate_hz=0.0))
    session.hub.subscribe(lambda s, u: log.append((u.kind, u.t)))
    frames = list(Simulator(scenario="hover", seed=1, imu_rate=50.0).frames(12))
    session.feed(frames[:200])  # the vehicle's pipeline exists from here
    p = session.hub.vehicles[1]
    make = p.status_update

    def status_update():
        log.append(("made", p.imu.t))
        return make()

    p.status_update = status_update
    session.feed(frames[200:])
    made = [i for i, (kind, _) in enumerate(log) if kind == "made"]
    assert len(made) >= 8  # 1 Hz over the remaining ~11 s
    for i in made:
        t = log[i][1]
        assert ("estimate", t) in log[:i], f"the status at {t} s was made before its estimate"
        assert log[i + 1] == ("status", t)


def test_one_status_a_second_even_when_many_seconds_are_published_at_once():
    from mavkin.runner import process

    frames = list(Simulator(scenario="hover", seed=1, imu_rate=50.0).frames(20))
    one_by_one = Session()
    counted = []
    one_by_one.hub.subscribe(lambda s, u: counted.append(u.t) if u.kind == "status" else None)
    one_by_one.feed(frames)
    at_once = Session()
    events: list = []
    for item in frames:
        process(item, at_once.ingestor, events)
    statuses = []
    at_once.hub.subscribe(lambda s, u: statuses.append(u.t) if u.kind == "status" else None)
    at_once.hub.publish(events, status_now=False)  # 20 s of events, statuses held back
    assert at_once.hub.status_pending and len(statuses) == len(counted) - 1
    at_once.hub.publish_status()
    assert not at_once.hub.status_pending
    assert len(counted) >= 19 and len(statuses) == len(counted)


def _fleet_due(n: int):
    """A session with ``n`` vehicles whose statuses all fell due in one batch (their
    clocks in step, as simulated vehicles started together are), none made yet."""
    from mavkin.runner import process

    session = Session()
    events: list = []
    for sysid in range(1, n + 1):
        for item in Simulator(scenario="hover", seed=sysid, sysid=sysid).frames(2):
            process(item, session.ingestor, events)
    made: list[int] = []
    session.hub.subscribe(lambda s, u: made.append(s) if u.kind == "status" else None)
    session.hub.publish(events, status_now=False)
    made.clear()  # any made early (a vehicle due twice in the batch): only what is pending
    return session, made


def test_a_fleets_statuses_are_made_a_slice_at_a_time_each_once_in_the_order_due():
    session, made = _fleet_due(6)
    hub = session.hub
    due = list(hub._status_due)
    assert sorted(due) == [1, 2, 3, 4, 5, 6]
    calls = 0
    while hub.status_pending:
        before = len(made)
        hub.publish_status(budget_s=0.0)  # no time at all: still one status a call
        assert len(made) == before + 1
        calls += 1
    assert made == due and calls == 6
    session2, made2 = _fleet_due(6)
    session2.hub.publish_status()  # no budget: all at once, the same order
    assert made2 == due and not session2.hub.status_pending


def test_the_live_loop_runs_its_other_tasks_between_the_slices_of_statuses():
    import asyncio

    from mavkin.runner import StatusMaker

    session, made = _fleet_due(5)
    order: list = []
    session.hub.subscribe(lambda s, u: order.append(("status", s)) if u.kind == "status" else None)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        maker = StatusMaker(session.hub, loop, after_s=0.0, slice_s=0.0)
        maker.schedule()
        maker.schedule()  # already on its way: not twice
        # another task of the loop (a websocket client, the API): a turn each iteration
        deadline = loop.time() + 10
        while session.hub.status_pending and loop.time() < deadline:
            order.append(("other",))
            await asyncio.sleep(0)
        assert maker.slices == 5

    asyncio.run(main())
    statuses = [i for i, e in enumerate(order) if e[0] == "status"]
    assert [order[i][1] for i in statuses] == [1, 2, 3, 4, 5]
    # between any two statuses the other task had its turn
    for a, b in zip(statuses, statuses[1:], strict=False):
        assert ("other",) in order[a + 1 : b]

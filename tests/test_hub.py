"""The hub: pipelines per vehicle, subscribers that cannot stop or slow ingestion."""

import asyncio

from mavkin.hub import Hub, Mailbox
from mavkin.sim import Simulator
from mavkin.vehicle.pipeline import PipelineSettings, VehiclePipeline


def test_mailbox_keeps_the_latest_and_every_alert_with_bounded_memory():
    box = Mailbox(maxlen=4)
    for i in range(10_000):
        box(1, {"kind": "estimate", "i": i})
        box(2, {"kind": "estimate", "i": -i})
    for i in range(6):
        box(1, {"kind": "alert", "i": i})
    latest, queued = box.take()
    assert latest[(1, "estimate")]["i"] == 9999 and latest[(2, "estimate")]["i"] == -9999
    assert len(latest) == 2 and box.replaced == 2 * 9999
    assert [u["i"] for _, u in queued] == [2, 3, 4, 5] and box.dropped == 2
    assert box.take() == ({}, [])


def test_a_failing_subscriber_is_counted_and_never_stops_ingestion():
    calls = []

    def broken(sysid, update):
        raise RuntimeError("subscriber bug")

    sim = Simulator(scenario="hover", seed=1)
    hub = Hub(lambda sysid: VehiclePipeline(sysid, PipelineSettings()))
    hub.subscribe(broken)
    hub.subscribe(lambda sysid, u: calls.append(u["kind"]))
    from mavkin.ingest import Ingestor
    from mavkin.runner import process, route
    from mavkin.sources.base import Source

    ing, src = Ingestor(), Source()
    for item in sim.frames(10):
        out = []
        process(item, ing, out)
        route(out, ing, src, hub)
    assert sum(hub.subscriber_errors.values()) > 0
    assert "estimate" in calls and "status" in calls
    assert hub.vehicles[1].counts["ImuSample"] == 500


def test_mailbox_wakes_a_consumer_on_the_loop():
    async def main():
        box = Mailbox()
        assert not await box.wait(0.01)
        asyncio.get_running_loop().call_later(0.01, box, 1, {"kind": "status"})
        assert await box.wait(2.0)
        latest, _ = box.take()
        return latest

    assert (1, "status") in asyncio.run(main())


def test_pipeline_updates_reach_a_mailbox():
    from mavkin.ingest import Ingestor
    from mavkin.runner import process, route
    from mavkin.sources.base import Source

    box = Mailbox()
    hub = Hub(lambda sysid: VehiclePipeline(sysid, PipelineSettings()))
    hub.subscribe(box)
    ing, src = Ingestor(), Source()
    for item in Simulator(scenario="square", seed=1).frames(30):
        out = []
        process(item, ing, out)
        route(out, ing, src, hub)
    latest, _ = box.take()
    kinds = {k for _, k in latest}
    assert {"estimate", "autopilot", "error", "gps", "position", "status"} <= kinds
    est = latest[(1, "estimate")]
    assert set(est) >= {"t", "t_host", "q", "roll", "pitch", "yaw"}
    assert box.replaced > 100  # decimated to publish_rate_hz, still many per key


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

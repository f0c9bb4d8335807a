"""The dashboard's rings: one numpy block each, read as the deque of rows they replace."""

import json
from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from mavkin.vehicle.updates import EstimateUpdate, to_json_bytes
from mavkin.view.ring import Ring
from mavkin.view.store import HISTORY_BYTES, TRACK_BYTES, VehicleStore

values = st.one_of(st.none(), st.floats(-1e9, 1e9, allow_nan=False))
row = st.tuples(values, values, values)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 12), st.lists(st.one_of(row, st.lists(row, max_size=30)), max_size=40))
def test_a_ring_reads_as_a_deque_of_the_same_rows(capacity, ops):
    ring, ref = Ring(3, capacity), deque(maxlen=capacity)
    added = 0
    for op in ops:
        if isinstance(op, tuple):
            ring.append(op)
            ref.append(op)
            added += 1
        else:
            ring.extend(np.array(op, dtype=float).reshape(-1, 3))
            ref.extend(op)
            added += len(op)
        assert list(ring) == list(ref) and len(ring) == len(ref) and ring.added == added
        if ref:
            assert ring[-1] == ref[-1] and ring[0] == ref[0]
        for n in (1, capacity, added):
            rows, k = ring.unsent(n, 2)
            want = list(ref)[-min(n, len(ref)) :][:2] if n <= len(ref) else list(ref)[:2]
            got = [tuple(None if v != v else v for v in r) for r in rows.tolist()]
            assert got == want
            assert k == max(0, n - len(ref)) + len(want)


def test_a_full_views_rings_hold_the_bytes_stated_and_no_more():
    store = VehicleStore()
    v = store.view(1)
    assert v.history.nbytes == HISTORY_BYTES == 36_000 * 13 * 8
    assert v.track.nbytes == TRACK_BYTES == 6_000 * 8 * 8
    for i in range(v.history.maxlen + 100):
        store.apply(1, EstimateUpdate(i / 60.0, 0.0).payload())
    assert len(v.history) == v.history.maxlen and v.history.nbytes == HISTORY_BYTES
    assert v.history[-1][0] == (v.history.maxlen + 99) / 60.0


def test_history_and_track_views_give_none_where_nothing_was_recorded():
    store = VehicleStore()
    store.apply(1, {"kind": "gps", "t": 1.0, "t_host": 0.0, "ned": [5.0, 6.0, 0.0]})
    for i in range(120):
        store.apply(1, EstimateUpdate(i / 60.0, 0.0).payload())
    store.apply(1, {"kind": "position", "t": 1.0, "t_host": 0.0, "planar": [1.0, 2.0],
                    "strapdown": None, "outage": True})  # fmt: skip
    v = store.vehicles[1]
    cols = v.history_columns(1.005, None)
    assert cols["t"][0] == 59 / 60.0 and len(cols["t"]) == 61
    assert cols["ap_roll"] == [None] * 61 and cols["own_roll"] == [0.0] * 61
    # NaN where nothing was recorded: null in the API's JSON
    assert json.loads(to_json_bytes({"track": v.track_since(None)})) == {
        "track": [[1.0, 5.0, 6.0, 1.0, 2.0, None, None, True]]
    }
    assert v.track_since(1.5) == []
    rows = list(v.rows_between(0.5, 0.52))
    assert [r[0] for r in rows] == [30 / 60.0, 31 / 60.0] and rows[0][4] is None


def test_the_history_columns_are_written_by_orjson_itself():
    # a strided column would make orjson refuse it and the slow json path take over
    import orjson

    store = VehicleStore()
    for i in range(10):
        store.apply(1, EstimateUpdate(i / 60.0, 0.0).payload())
    cols = store.vehicles[1].history_arrays(600.0, None)
    out = json.loads(orjson.dumps(cols, option=orjson.OPT_SERIALIZE_NUMPY))
    assert out["t"] == [i / 60.0 for i in range(10)] and out["ap_yaw"] == [None] * 10


def test_a_full_view_costs_what_the_docs_say_a_vehicle_costs_the_dashboard():
    """Every ring and list of one vehicle's view full (bench/memory.py's view, the one
    docs/reliability.md's figure comes from): under 4.6 MB (a deque of tuples of floats
    held about 15 MB more)."""
    from mavkin.view.store import TRACK_POINTS

    from bench.memory import full_view, traced

    views = []
    used = traced(lambda: views.append(full_view()) or views[-1])
    v = views[0].vehicles[1]
    assert len(v.history) == v.history.maxlen and len(v.track) == TRACK_POINTS
    assert len(v.alerts) == v.alerts.maxlen and len(v.messages) == v.messages.maxlen
    assert used < 4.6, used

"""The JSON of every update: orjson's text means what json.dumps' would."""

import json
import math

import numpy as np
import pytest
from mavkin.session import Session
from mavkin.sim import SimConfig, Simulator
from mavkin.sim.faults import parse_fault
from mavkin.vehicle.updates import EVENT_KINDS, STATE_KINDS, to_json


def _std(v):
    """The reference: json.dumps after NaN and infinities are made None, by hand."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _std(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_std(x) for x in v]
    return v


def test_every_update_of_a_flight_encodes_to_what_json_dumps_would_say():
    session = Session()
    seen = []
    session.hub.subscribe(lambda sysid, u: seen.append(u.payload()))
    cfg = SimConfig(scenario="square", seed=3, faults=(parse_fault("imu-stuck@30:10"),))
    session.feed(Simulator(config=cfg).frames(60))
    kinds = {p["kind"] for p in seen}
    # the states and events a flight makes, alerts among them: a real spread of payloads
    assert {"estimate", "autopilot", "error", "gps", "status", "alert"} <= kinds
    assert kinds <= set(STATE_KINDS) | set(EVENT_KINDS)
    for p in seen:
        text = to_json(p)
        assert json.loads(text) == json.loads(json.dumps(_std(p))), p["kind"]


def test_nan_and_infinity_go_out_as_null_and_numpy_scalars_as_numbers():
    p = {"a": math.nan, "b": [1.0, -math.inf], "c": np.float64(0.25), "d": np.int64(7), 3: "x"}
    assert json.loads(to_json(p)) == {"a": None, "b": [1.0, None], "c": 0.25, "d": 7, "3": "x"}


def test_what_orjson_cannot_encode_takes_json_dumps_way():
    assert json.loads(to_json({"big": 2**70, "n": math.nan})) == {"big": 2**70, "n": None}
    with pytest.raises(TypeError):
        to_json({"x": object()})

"""mavkin as the ground station of real ArduPlane SITL (``../shared/sitl``): a mission
uploaded by the test (take-off, a 500 m square circuit at 80 m) flown in AUTO, mavkin's
attitude scored airborne against the simulator's truth the test reads on its own link,
as tests/test_sitl_copter.py scores the copter, and the stream rates ArduPlane's slower
loop allows."""

from __future__ import annotations

import pytest

from .live import Mavkin
from .sitl import Pilot, Sitl, airborne_scores

pytestmark = pytest.mark.sitl


def test_an_auto_circuit_scored_against_truth():
    sitl = Sitl("plane").start()
    mk = Mavkin("run", f"tcp:127.0.0.1:{sitl.port}", "--no-zenoh")
    pilot = None
    try:
        mk.wait_up(30)
        pilot = Pilot(sitl)
        up, down = pilot.fly_plane_circuit()
        h = mk.api("/api/vehicles/1/history?seconds=600", timeout=20)
        streams = mk.api("/api/health")["ingest"]["streams"]
        status = mk.api("/api/vehicles/1/state")["status"]
        metrics = mk.api("/api/vehicles/1/metrics", timeout=10)
    finally:
        mk.stop()
        if pilot is not None:
            pilot.close()
        sitl.stop()
    assert status["vehicle_type"] == 1 and status["imu_source"] == "RAW_IMU"
    assert status["link_stats"]["field_checks"] == {}
    # ArduPlane refuses 50 Hz: mavkin asks again at 40, by message interval (SIM_STATE is
    # in no data stream, so a fall-back to REQUEST_DATA_STREAM would not have it)
    assert streams["mode"] == "interval" and streams["lowered_hz"]["RAW_IMU"] == 40.0
    rates = status["link_stats"]["rates_hz"]
    for name in ("RAW_IMU", "ATTITUDE", "SIM_STATE"):
        assert rates[name] == pytest.approx(40.0, rel=0.05), (name, rates)
    ours, ap = airborne_scores(h, pilot.truth, pilot.attitude, (up, down))
    print(f"plane airborne RMS deg: ours {ours}, autopilot {ap}")
    assert ours["n"] > 1000 and ap["n"] > 1000
    # Over six runs ours is 0.94-1.00x the EKF's error in roll and 0.85-0.90x in pitch
    # (0.089-0.093 and 0.147-0.155 deg RMS against 0.093-0.094 and 0.17), yaw 0.30-0.33
    # deg against 0.44-0.45
    for axis in ("roll", "pitch"):
        assert ours[axis] <= 1.2 * ap[axis] and ours[axis] <= 0.3, (axis, ours, ap)
    assert ours["yaw"] <= 3.0
    assert metrics["alerts_total"] == 0, metrics["alerts"]

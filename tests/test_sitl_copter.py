"""mavkin as the ground station of real ArduCopter SITL (``../shared/sitl``).

One flight serves most tests: SITL on free loopback ports, ``mavkin run tcp:...`` on its
first port with ``--record``, and the test's own pymavlink ground station on the second
(tests/sitl.py), which flies GUIDED: take-off to 10 m, a 40 m square facing each leg (a
yaw turn at every corner), land. The test scores mavkin's attitude against the
simulator's truth that it reads itself (SIM_STATE on its own link), not against what
mavkin says of truth. The reboot and the kill of SITL each have a SITL of their own.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass

import pytest

from .live import ROOT, Mavkin, free_port, wait_for
from .sitl import Pilot, Sitl, airborne_scores

pytestmark = pytest.mark.sitl


@dataclass
class Flight:
    status: dict  # the vehicle's status once the EKF used GPS, before take-off
    history: dict
    metrics: dict
    truth: list
    attitude: list
    window: tuple[float, float]
    record: str
    recorded_frames: int
    stderr: str


def status_of(mk: Mavkin, sysid: int = 1) -> dict | None:
    try:
        return mk.api(f"/api/vehicles/{sysid}/state")["status"]
    except Exception:  # not there yet
        return None


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    record = str(tmp_path_factory.mktemp("sitl") / "flight.tlog")
    sitl = Sitl("copter").start()
    mk = Mavkin("run", f"tcp:127.0.0.1:{sitl.port}", "--no-zenoh", "--record", record)
    pilot = None
    try:
        mk.wait_up(30)
        pilot = Pilot(sitl)
        pilot.wait_gps()
        pilot.pump(2.0)  # two seconds of SITL at the asked rates
        status = wait_for(lambda: status_of(mk), 10, what="mavkin's status of vehicle 1")
        window = pilot.fly_copter_square()
        history = mk.api("/api/vehicles/1/history?seconds=600", timeout=20)
        metrics = mk.api("/api/vehicles/1/metrics", timeout=10)
    finally:
        code = mk.stop()
        if pilot is not None:
            pilot.close()
        sitl.stop()
    assert code == 0, mk.stderr
    (line,) = [x for x in mk.stderr.splitlines() if "recorded" in x]
    frames = int(line.split("recorded ")[1].split()[0])
    return Flight(
        status, history, metrics, pilot.truth, pilot.attitude, window, record, frames, mk.stderr
    )


def test_the_streams_asked_arrive_at_their_rates_with_no_loss(flight):
    st = flight.status
    link = st["link_stats"]
    rates = link["rates_hz"]
    for name in ("RAW_IMU", "SCALED_IMU2", "ATTITUDE", "SIM_STATE"):
        assert rates[name] == pytest.approx(50.0, rel=0.05), (name, rates)
    for name in ("GPS_RAW_INT", "GLOBAL_POSITION_INT", "VFR_HUD"):
        assert rates[name] == pytest.approx(10.0, rel=0.1), (name, rates)
    # ArduPilot's HIGHRES_IMU is not its sample stream: not asked for, not used
    assert "HIGHRES_IMU" not in rates
    assert st["imu_source"] == "RAW_IMU" and st["imu_rate_hz"] == pytest.approx(50.0, rel=0.05)
    assert link["lost"] == 0 and link["received"] > 1000
    assert link["bad_frames"]["bad_crc"] == 0 and link["decode_errors"] == 0
    assert link["field_checks"] == {}  # every IMU field as physics allows
    ap = link["autopilot"]
    assert ap["name"] == "ArduPilot 4.7.0-dev" and ap["imu_stamp"] == "send"
    # the parameters mavkin asked for by name came back: the low-pass is the vehicle's
    # own (INS_GYRO_FILTER, 20 Hz in SITL), and the board is level (no trim)
    assert st["imu_lag"] == {"ms": 11.25, "lowpass_hz": 20.0, "from": "INS_GYRO_FILTER"}, st
    assert st["trim"] is None


def test_attitude_against_truth_airborne(flight):
    """Roll and pitch against SIM_STATE within 1.2x the autopilot's own EKF3's error over
    the same samples, yaw within 3 deg RMS; no divergence alert."""
    ours, ap = airborne_scores(flight.history, flight.truth, flight.attitude, flight.window)
    print(f"airborne RMS deg: ours {ours}, autopilot {ap}")
    assert ours["n"] > 1000 and ap["n"] > 1000
    # Over five runs ours is 0.53-0.67x the EKF's error in roll and 0.47-0.51x in pitch
    # (0.059-0.072 and 0.059-0.063 deg RMS against 0.10-0.11 and 0.12-0.13), yaw 0.28-0.32
    # deg against 0.81-0.88. Held at 1.2x and 0.3 deg. Fixes timed by their arrival instead of
    # their stamp put pitch at 1.2-1.6x in half of the runs; ArduPilot's HIGHRES_IMU taken
    # as the spec says puts the flight at 1.2, 0.7 and 10 deg.
    for axis in ("roll", "pitch"):
        assert ours[axis] <= 1.2 * ap[axis] and ours[axis] <= 0.3, (axis, ours, ap)
    assert ours["yaw"] <= 3.0
    assert flight.metrics["alerts_total"] == 0, flight.metrics["alerts"]


def test_the_recording_replays_byte_exact_and_analyze_gives_the_live_scores(flight, tmp_path):
    from pymavlink import mavutil

    # pymavlink reads every recorded frame, none bad
    log = mavutil.mavlink_connection(flight.record, dialect="ardupilotmega")
    packets, bad = [], 0
    while (msg := log.recv_msg()) is not None:
        if msg.get_type() == "BAD_DATA":
            bad += 1
        else:
            packets.append(bytes(msg.get_msgbuf()))
    assert bad == 0 and len(packets) == flight.recorded_frames
    # a replay of it, recorded again, holds the same frames in the same order
    again = str(tmp_path / "again.tlog")
    with Mavkin("run", flight.record, "--speed", "0", "--no-zenoh", "--record", again) as mk:
        mk.wait_up()
        wait_for(
            lambda: mk.api("/api/health")["ingest"]["framing"]["frames"] == len(packets),
            60,
            what="the replay's last frame",
        )
    log2 = mavutil.mavlink_connection(again, dialect="ardupilotmega")
    packets2 = []
    while (msg := log2.recv_msg()) is not None:
        packets2.append(bytes(msg.get_msgbuf()))
    assert packets2 == packets
    # analyze of the recording scores as the live session did (the live metrics were read
    # before the last seconds of the landing, hence the tolerance)
    res = subprocess.run(
        [sys.executable, "-m", "mavkin", "analyze", flight.record, "--json", "--no-progress"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    import json

    (veh,) = json.loads(res.stdout)["vehicles"]
    live = flight.metrics["vs_autopilot"]["settled"]
    offline = veh["attitude"]["vs_autopilot"]["settled"]
    for axis in ("roll", "pitch", "yaw"):
        key = f"{axis}_rms_deg"
        assert offline[key] == pytest.approx(live[key], rel=0.03, abs=0.005), axis
    assert veh["attitude"]["vs_truth"]["settled"]["samples"] > 1000


@pytest.fixture
def sitl_and_mavkin():
    sitl = Sitl("copter", speedup=1).start()
    mk = Mavkin("run", f"tcp:127.0.0.1:{sitl.port}", "--no-zenoh")
    try:
        mk.wait_up(30)
        wait_for(
            lambda: (s := status_of(mk)) and s["imu_rate_hz"] > 45 and s["filter"]["aligned"],
            60,
            what="vehicle 1 aligned at the IMU rate asked",
        )
        yield sitl, mk
    finally:
        mk.stop()
        sitl.stop()


def test_a_commanded_reboot_starts_a_segment_and_the_streams_are_asked_again(sitl_and_mavkin):
    sitl, mk = sitl_and_mavkin
    pilot = Pilot(sitl)
    pid = mk.proc.pid
    # a reboot is the boot clock going back by more than the jitter between streams (2 s)
    wait_for(lambda: status_of(mk)["t"] > 12.0, 30, what="12 s of boot time")
    pilot.command(pilot.mavutil.mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
    pilot.wait(lambda: "COMMAND_ACK" in pilot.m.messages, 10, "the reboot's ACK")
    pilot.close()
    st = wait_for(lambda: (s := status_of(mk)) and s["reboots"] >= 1 and s, 60, what="the reboot")
    t_reboot = time.monotonic()
    assert st["segment"] == 1
    # SITL's defaults send no RAW_IMU at all: 50 Hz again means mavkin asked again
    wait_for(
        lambda: (s := status_of(mk)) and s["imu_rate_hz"] > 45 and s["filter"]["aligned"],
        20,
        what="the estimate in the new segment",
    )
    assert time.monotonic() - t_reboot <= 5.0
    state = mk.api("/api/vehicles/1/state")
    assert state["estimate"] is not None and state["status"]["segment"] == 1
    assert mk.proc.pid == pid and mk.proc.poll() is None


def test_sitl_killed_and_started_again_is_a_lost_link_then_up_again(sitl_and_mavkin):
    sitl, mk = sitl_and_mavkin
    sitl.kill()  # SIGKILL: no goodbye on the socket
    t_kill = time.monotonic()
    wait_for(lambda: status_of(mk)["link"] != "up", 10, what="the link lost")
    assert time.monotonic() - t_kill <= 3.0 + 1.0  # the heartbeat timeout, and a poll
    restarted = Sitl("copter", speedup=1, instance=sitl.instance)
    restarted.cwd = sitl.cwd
    restarted.start()
    try:
        t_start = time.monotonic()
        wait_for(lambda: status_of(mk)["link"] == "up", 15, what="the link up again")
        # SITL's first heartbeat comes once a client connects; mavkin retries every 1 s
        assert time.monotonic() - t_start <= 1.0 + 2.0
        assert mk.proc.poll() is None
    finally:
        restarted.stop()
    os.makedirs(sitl.cwd, exist_ok=True)  # for the fixture's own stop


PARAMS = (
    "RTL_ALT", "FRAME_CLASS", "ATC_RAT_RLL_P", "INS_GYRO_FILTER", "WPNAV_SPEED",
    "PILOT_SPEED_UP", "ARMING_CHECK", "SERIAL0_BAUD", "EK3_ENABLE", "LOG_BITMASK",
)  # fmt: skip


def _fetch_params(conn, names, timeout: float = 20.0) -> dict[str, float]:
    """PARAM_REQUEST_READ of each name, until every one is answered (asked again every
    second)."""
    got: dict[str, float] = {}
    deadline = time.monotonic() + timeout
    next_ask = 0.0
    while len(got) < len(names):
        now = time.monotonic()
        assert now < deadline, f"parameters unanswered: {set(names) - set(got)}"
        if now >= next_ask:
            for n in set(names) - set(got):
                conn.mav.param_request_read_send(1, 1, n.encode(), -1)
            next_ask = now + 1.0
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if msg is not None and msg.param_id in names:
            got[msg.param_id] = msg.param_value
    return got


def test_a_ground_station_on_out_sees_the_autopilot_as_a_direct_link_does():
    from pymavlink import mavutil

    sitl = Sitl("copter").start()
    gport = free_port(socket.SOCK_DGRAM)
    mk = Mavkin(
        "run", f"tcp:127.0.0.1:{sitl.port}", "--no-zenoh", "--out", f"udpin:127.0.0.1:{gport}"
    )
    gcs = None
    pilot = None
    try:
        mk.wait_up(30)
        pilot = Pilot(sitl)  # the direct link: SITL's second port
        gcs = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{gport}", source_system=251, source_component=190
        )
        deadline = time.monotonic() + 20
        hb = None
        while hb is None:  # the endpoint answers whoever sent to it last: say hello
            assert time.monotonic() < deadline, "no vehicle heartbeat through --out"
            gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
            msg = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if msg is not None and msg.get_srcComponent() == 1:
                hb = msg
        assert (hb.get_srcSystem(), hb.type, hb.autopilot) == (1, 2, 3)
        assert (hb.type, hb.autopilot) == (pilot.hb.type, pilot.hb.autopilot)
        through = _fetch_params(gcs, PARAMS)
        direct = _fetch_params(pilot.m, PARAMS)
        assert through == direct and len(through) == 10
        fwd = mk.api("/api/health")["forwarding"][0]
        assert fwd["from_endpoint"]["chunks"] >= 11 and fwd["dropped_chunks"] == 0
    finally:
        mk.stop()
        for c in (gcs, pilot):
            if c is not None:
                c.close()
        sitl.stop()

"""Faults and bad values in a stream, through ingestion and the vehicle pipeline.

Each test cuts or damages the simulator's real frames, replays them through a
:class:`~mavkin.session.Session` (host time = simulation time) and checks the documented
outcome (docs/reliability.md): the fault is visible in status while it lasts, and
within 2 s of its end the estimate is flowing again and agrees with the simulator's
truth (computed here with scipy, not with mavkin's quaternion code).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from mavkin.mavlink.messages import MSG_ID
from mavkin.session import Session
from mavkin.sim import SimConfig, Simulator
from mavkin.vehicle.updates import (
    AlertUpdate,
    ErrorUpdate,
    EstimateUpdate,
    RebootUpdate,
    StatusUpdate,
)
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from scipy.spatial.transform import Rotation

T0, T1 = 40.0, 50.0  # the fault, in simulation (= host) time
RECOVERY_S = 2.0
DURATION = 80.0


def sim(**cfg) -> Simulator:
    return Simulator(SimConfig(scenario="square", seed=3, **cfg))


def msgid(raw: bytes) -> int:
    return raw[5] if raw[0] == 0xFE else raw[7] | (raw[8] << 8) | (raw[9] << 16)


def without(frames, names, t0=T0, t1=T1):
    ids = {MSG_ID[n] for n in names}
    return [(t, raw) for t, raw in frames if not (t0 <= t < t1 and msgid(raw) in ids)]


def replay(items):
    session = Session()
    updates = []
    session.hub.subscribe(lambda sysid, u: updates.append(u))
    session.feed(items)
    return updates, session


def of(updates, cls):
    return [u for u in updates if isinstance(u, cls)]


def worst_tilt_error_deg(simulator, estimates, t_from, t_to) -> float:
    """Largest roll or pitch difference (deg) between our estimates and the truth."""
    est = [u for u in estimates if t_from <= u.t_host <= t_to]
    assert est, f"no estimate between {t_from} and {t_to} s"
    q = simulator.truth(np.array([u.t_host for u in est]))["q"]  # scalar first
    truth = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("ZYX", degrees=True)
    ours = np.degrees([[u.roll, u.pitch] for u in est])
    return float(np.max(np.abs(ours - truth[:, [2, 1]])))


def active_axes(status: StatusUpdate) -> set[str]:
    return {a["axis"] for a in status.status["alerts_active"]}


def check_silence_fault(updates, axis: str) -> None:
    """The alert is active in every status snapshot from when it starts until the fault
    ends, and ends within RECOVERY_S of the fault's end."""
    (start,) = [u for u in of(updates, AlertUpdate) if u.alert["axis"] == axis and u.state == "start"]  # fmt: skip
    (end,) = [u for u in of(updates, AlertUpdate) if u.alert["axis"] == axis and u.state == "end"]  # fmt: skip
    assert T0 < start.t_host < T0 + 4.0
    assert T1 <= end.t_host <= T1 + RECOVERY_S
    during = [s for s in of(updates, StatusUpdate) if start.t_host < s.t_host < T1]
    assert len(during) >= (T1 - start.t_host) - 2, "status snapshots stopped during the fault"
    assert all(axis in active_axes(s) for s in during)
    after = [s for s in of(updates, StatusUpdate) if s.t_host > T1 + RECOVERY_S]
    assert after and not any(axis in active_axes(s) for s in after)


@pytest.fixture(scope="module")
def square():
    s = sim()
    return s, list(s.frames(DURATION))


def test_gps_lost_and_regained(square):
    s, frames = square
    updates, _ = replay(without(frames, ("GPS_RAW_INT", "GLOBAL_POSITION_INT")))
    check_silence_fault(updates, "gps_missing")
    est = of(updates, EstimateUpdate)
    assert worst_tilt_error_deg(s, est, T1 + RECOVERY_S, DURATION) < 3.0


def test_imu_stalled_while_the_autopilot_attitude_continues(square):
    s, frames = square
    updates, _ = replay(without(frames, ("RAW_IMU",)))
    check_silence_fault(updates, "imu_missing")
    est = of(updates, EstimateUpdate)
    assert not [u for u in est if T0 + 0.1 < u.t_host < T1]  # nothing to estimate from
    assert min(u.t_host for u in est if u.t_host >= T1) < T1 + 0.5
    assert worst_tilt_error_deg(s, est, T1 + RECOVERY_S, DURATION) < 3.0


def test_autopilot_attitude_stalled_while_the_imu_continues(square):
    s, frames = square
    updates, _ = replay(without(frames, ("ATTITUDE", "ATTITUDE_QUATERNION")))
    check_silence_fault(updates, "autopilot_attitude_missing")
    errors = of(updates, ErrorUpdate)
    assert min(u.t_host for u in errors if u.t_host >= T1) < T1 + RECOVERY_S
    # our own estimate never needed the autopilot's
    est = of(updates, EstimateUpdate)
    assert worst_tilt_error_deg(s, est, T0, DURATION) < 3.0


def test_autopilot_reboot_mid_stream():
    s = sim(reboot_at=T0)
    frames = list(s.frames(DURATION))
    updates, session = replay(frames)
    (reboot,) = of(updates, RebootUpdate)
    resumed = min(t for t, _ in frames if t > T0)  # the first message after the silence
    assert reboot.t_host == pytest.approx(resumed, abs=0.05)
    assert reboot.segment == 1
    after = [u for u in of(updates, StatusUpdate) if u.t_host > resumed]
    assert after and all(u.status["segment"] == 1 and u.status["reboots"] == 1 for u in after)
    est = of(updates, EstimateUpdate)
    assert min(u.t_host for u in est if u.t_host > resumed) < resumed + 0.5
    # the filter re-aligns in flight from the accelerometer, which on an accelerating copter
    # reads thrust, not gravity (16 deg off here); the tilt is then taken whole from two
    # GPS velocities 0.8 s apart, each 0.2 m/s off (coarse_span), and the fixes after
    # take it under 3 deg within 3 s (1.68 deg; 3.35 at 2 s)
    assert worst_tilt_error_deg(s, est, resumed + 3.0, DURATION) < 3.0
    assert worst_tilt_error_deg(s, est, resumed + 4.0, DURATION) < 2.0


def test_duplicated_and_reordered_datagrams_are_dropped_and_counted(square):
    s, frames = square
    dirty = []
    for i, item in enumerate(frames):
        dirty.append(item)
        if i % 7 == 0:
            dirty.append(item)  # a datagram delivered twice
    n_swaps = 0
    for i in range(0, len(dirty) - 1, 11):
        if dirty[i][1] != dirty[i + 1][1]:
            dirty[i], dirty[i + 1] = dirty[i + 1], dirty[i]  # and out of order
            n_swaps += 1
    # a GPS fix overtaken by the next one (GPS_RAW_INT is sent once a fix here)
    gps = [i for i, (_, raw) in enumerate(dirty) if msgid(raw) == 24]
    a, b = gps[len(gps) // 2], gps[len(gps) // 2 + 1]
    dirty.insert(b, dirty.pop(a))
    clean_updates, clean = replay(frames)
    dirty_updates, session = replay(dirty)
    p = session.hub.vehicles[1]
    assert p.stale_samples()["GpsFix"] == 1 and p.gps.late == 1
    n_imu_dup = sum(1 for i, (_, raw) in enumerate(frames) if i % 7 == 0 and msgid(raw) == 27)
    assert p.order.stale["ImuSample"] >= n_imu_dup
    assert p.order.stale["AttitudeReport"] > 0
    shown = of(dirty_updates, StatusUpdate)[-1].status["stale_samples"]  # a second earlier
    assert 0 < shown["ImuSample"] <= p.order.stale["ImuSample"]
    ours = p.metrics()["vs_truth"]
    theirs = clean.hub.vehicles[1].metrics()["vs_truth"]
    for axis in ("roll", "pitch"):
        assert ours[f"{axis}_rms_deg"] == pytest.approx(theirs[f"{axis}_rms_deg"], abs=0.05)
    assert not of(dirty_updates, RebootUpdate)


def test_a_small_step_back_in_time_is_stale_and_a_large_one_is_a_reboot(square):
    _, frames = square
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    stepped = {}
    for t, raw in frames:
        if msgid(raw) == 27 and t >= 30.0 and not stepped:
            m = mav.decode(bytearray(raw))
            m.time_usec -= 1_000_000  # 1 s back: a late datagram, not a reboot
            raw = m.pack(mav)
            stepped["at"] = t
        out.append((t, raw))
    updates, session = replay(out)
    assert session.hub.vehicles[1].order.stale == {"ImuSample": 1}
    assert not of(updates, RebootUpdate)
    assert session.ingestor.vehicles[1].segment == 0


def repack(frames, name: str, every: int, change) -> tuple[list, int]:
    """Every ``every``-th ``name`` frame decoded with pymavlink, changed, re-encoded."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = 0
    out, n, changed = [], 0, 0
    for t, raw in frames:
        if msgid(raw) == MSG_ID[name]:
            n += 1
            if n % every == 0:
                m = mav.decode(bytearray(raw))
                change(m)
                mav.seq = raw[4]
                raw = bytes(m.pack(mav))
                changed += 1
        out.append((t, raw))
    return out, changed


def test_nan_infinite_and_out_of_range_values_are_rejected_and_counted():
    s = sim(imu_message="HIGHRES_IMU")
    frames = list(s.frames(60))
    bad, n_nan = repack(frames, "HIGHRES_IMU", 10, lambda m: setattr(m, "xgyro", math.nan))
    bad, n_inf = repack(bad, "HIGHRES_IMU", 13, lambda m: setattr(m, "zacc", math.inf))
    bad, n_fast = repack(bad, "HIGHRES_IMU", 17, lambda m: setattr(m, "ygyro", 100.0))
    bad, n_roll = repack(bad, "ATTITUDE", 10, lambda m: setattr(m, "roll", math.nan))
    bad, n_lat = repack(bad, "GLOBAL_POSITION_INT", 10, lambda m: setattr(m, "lat", 1_000_000_000))  # fmt: skip
    updates, session = replay(bad)
    rejected = dict(session.ingestor.stats.rejected)
    # a sample picked twice is rejected once, for the first problem found
    n_highres = sum(1 for _, raw in frames if msgid(raw) == MSG_ID["HIGHRES_IMU"])
    picked = {i for i in range(1, n_highres + 1) if i % 10 == 0 or i % 13 == 0 or i % 17 == 0}
    assert n_nan + n_inf + n_fast > len(picked) > 0
    assert rejected["HIGHRES_IMU: non-finite"] + rejected["HIGHRES_IMU: out of range"] == len(picked)  # fmt: skip
    assert rejected["HIGHRES_IMU: out of range"] == len({i for i in picked if i % 17 == 0 and i % 10 and i % 13})  # fmt: skip
    assert rejected["ATTITUDE: out of range"] == n_roll
    assert rejected["GLOBAL_POSITION_INT: out of range"] == n_lat
    # a rejected message is as if it never came: the same stream without those frames
    # gives exactly the same estimate
    changed = {i for i, (a, b) in enumerate(zip(frames, bad, strict=True)) if a[1] != b[1]}
    assert len(changed) == len(picked) + n_roll + n_lat
    _, without_them = replay([f for i, f in enumerate(frames) if i not in changed])
    ours = session.hub.vehicles[1].metrics()["vs_truth"]
    assert ours == without_them.hub.vehicles[1].metrics()["vs_truth"]
    est = of(updates, EstimateUpdate)
    assert est and all(math.isfinite(u.roll) and math.isfinite(u.pitch) for u in est)


def test_a_second_autopilot_on_another_component_is_counted_never_mixed(square):
    _, frames = square
    other = list(Simulator(SimConfig(scenario="hover", seed=9, compid=2)).frames(DURATION))
    merged = sorted(frames + other, key=lambda x: x[0])
    updates, session = replay(merged)
    alone_updates, alone = replay(frames)
    assert session.ingestor.vehicles[1].autopilot_compid == 1
    assert session.ingestor.stats.other_senders["1/2"] > 1000
    ours = session.hub.vehicles[1].metrics()["vs_truth"]
    ref = alone.hub.vehicles[1].metrics()["vs_truth"]
    assert ours == ref  # the second autopilot changed nothing


def test_two_autopilots_with_one_identity_are_reported_as_reboots_and_stale_samples(square):
    _, frames = square
    # the same sysid and compid, a boot clock 24 s ahead: a misconfigured fleet
    twin = list(Simulator(SimConfig(scenario="hover", seed=9, boot_offset=25.0)).frames(DURATION))
    merged = sorted(frames + twin, key=lambda x: x[0])
    updates, session = replay(merged)
    p = session.hub.vehicles[1]
    assert p.reboots > 10  # each jump back of the boot clock looks like a reboot
    assert len(p.segments) <= 256  # and the segment list stays bounded
    # status goes on through the storm (the last snapshot is a moment old)
    statuses = of(updates, StatusUpdate)
    assert statuses[-1].t_host > DURATION - 1.5
    assert p.reboots - 100 < statuses[-1].status["reboots"] <= p.reboots


def test_a_vehicle_changing_autopilot_and_type_is_followed(square):
    _, frames = square
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    changed = []
    for t, raw in frames:
        if msgid(raw) == 0 and t >= T0:
            m = mav.decode(bytearray(raw))
            m.type, m.autopilot = mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_PX4
            mav.seq = raw[4]
            raw = bytes(m.pack(mav))
        changed.append((t, raw))
    updates, session = replay(changed)
    veh = session.ingestor.vehicles[1]
    assert (veh.vehicle_type, veh.autopilot) == (1, mavlink.MAV_AUTOPILOT_PX4)
    first = min(u.t_host for u in of(updates, StatusUpdate) if u.status["vehicle_type"] == 1)
    assert T0 <= first < T0 + 1.1  # news at once, at the first changed heartbeat
    est = of(updates, EstimateUpdate)
    assert max(u.t_host for u in est) > DURATION - 1  # our estimate goes on


def test_no_divergence_alert_before_our_heading_has_a_reference():
    """Without a compass or GPS our heading is learnt from the autopilot's; until then (and
    while the filter initialises) divergence alerts are held, and status says why."""
    s = Simulator(SimConfig(scenario="hover", seed=2))
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    items = []
    for t, raw in s.frames(40.0):
        mid = msgid(raw)
        if mid in (MSG_ID["GPS_RAW_INT"], MSG_ID["GLOBAL_POSITION_INT"]):
            continue  # no GPS: no model declination, no course
        if mid == MSG_ID["ATTITUDE_QUATERNION"]:
            continue
        if mid in (MSG_ID["RAW_IMU"], MSG_ID["ATTITUDE"]):
            m = mav.decode(bytearray(raw))
            if mid == MSG_ID["RAW_IMU"]:
                m.xmag = m.ymag = m.zmag = 0  # no magnetometer
            else:  # the vehicle points 40 deg away from where our unreferenced yaw starts
                m.yaw += math.radians(40.0)
            mav.seq = raw[4]
            raw = bytes(m.pack(mav))
        items.append((t, raw))
    updates, session = replay(items)
    p = session.hub.vehicles[1]
    assert p.heading.source is not None  # learnt in the end
    assert not [u for u in of(updates, AlertUpdate) if u.alert["axis"] in ("roll", "pitch", "yaw")]
    held = [u.status["alerts_held"] for u in of(updates, StatusUpdate)]
    assert any("initialising" in (h or "") for h in held)
    assert any("being learnt" in (h or "") for h in held)
    assert held[-1] is None  # armed once the reference is there


def test_a_gps_teleport_is_dropped_alerted_and_the_dead_reckoning_stays(square):
    """GPS_RAW_INT and GLOBAL_POSITION_INT 9 deg of latitude (1,000 km) away for 3 s: the
    fixes are dropped as no vehicle could make them, counted, and alerted once for the
    episode; the dead reckoning after it is as good as without the teleport."""
    s, frames = square

    def teleport(name, field):
        def change(m):
            setattr(m, field, getattr(m, field) + 90_000_000)

        out, n = [], 0
        for t, raw in frames:
            if T0 <= t < T0 + 3.0 and msgid(raw) == MSG_ID[name]:
                ((t2, raw2),) = repack([(t, raw)], name, 1, change)[0]
                out.append((t2, raw2))
                n += 1
            else:
                out.append((t, raw))
        return out, n

    bad, n = teleport("GPS_RAW_INT", "lat")
    updates, _ = replay(bad)
    clean, _ = replay(frames)
    assert n > 10
    starts = [
        u
        for u in of(updates, AlertUpdate)
        if u.state == "start" and u.alert["axis"] == "gps_impossible"
    ]
    assert len(starts) == 1 and T0 - 1 <= starts[0].alert["start_s"] <= T0 + 1
    assert "jump of" in starts[0].alert["cause"]
    status = [u for u in of(updates, StatusUpdate)][-1].payload()
    assert status["gps_impossible"] > 0 and "gps_impossible" not in active_axes(
        of(updates, StatusUpdate)[-1]
    )

    def farthest(us):  # the dead reckoning's farthest point from home after it (m)
        from mavkin.vehicle.updates import PositionUpdate

        ps = [u for u in of(us, PositionUpdate) if u.t > T0 + 5]
        return max(math.hypot(*u.planar) for u in ps)

    assert farthest(updates) < farthest(clean) + 5.0  # the square's, not 1,000 km

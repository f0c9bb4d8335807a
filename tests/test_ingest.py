"""Ingestion: units, senders, validation, clocks and reboots."""

import math

import pytest
from mavkin.events import AttitudeReport, GpsFix, Heartbeat, ImuSample, Reboot, Speed, Truth
from mavkin.ingest import Ingestor
from mavkin.sim import Simulator
from pymavlink.dialects.v20 import ardupilotmega as mavlink


def pack(msg, sysid=1, compid=1, v1=False):
    m = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return msg.pack(m, force_mavlink1=v1)


def enc():
    return mavlink.MAVLink(None)


def test_raw_imu_units_are_converted_once_to_si():
    ing = Ingestor()
    data = pack(
        enc().raw_imu_encode(5_000_000, 100, -200, -1000, 10, -20, 30, 250, -100, 400, 0, 0)
    )
    (ev,) = ing.feed(data, 1.0)
    assert isinstance(ev, ImuSample)
    assert ev.t == pytest.approx(5.0)
    g = 9.80665
    assert ev.accel == pytest.approx((0.1 * g, -0.2 * g, -1.0 * g))
    assert ev.gyro == pytest.approx((0.010, -0.020, 0.030))
    assert ev.mag == pytest.approx((0.25, -0.1, 0.4))
    assert ev.instance == 0 and ev.source == "RAW_IMU"


def test_highres_imu_is_already_si_and_nan_is_rejected():
    ing = Ingestor()
    good = pack(
        enc().highres_imu_encode(
            1_000_000, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4, 1000, 0, 0, 20, 0x1FF, 0
        )
    )
    bad = pack(
        enc().highres_imu_encode(
            1_020_000,
            float("nan"),
            0.2,
            -9.8,
            0.01,
            0.02,
            0.03,
            0.2,
            0.0,
            0.4,
            1000,
            0,
            0,
            20,
            0x1FF,
            0,
        )
    )
    wild = pack(
        enc().highres_imu_encode(
            1_040_000, 0.1, 0.2, -9.8, 100.0, 0.0, 0.0, 0.2, 0.0, 0.4, 1000, 0, 0, 20, 0x1FF, 0
        )
    )
    out = ing.feed(good + bad + wild, 1.0)
    assert len(out) == 1 and out[0].accel == pytest.approx((0.1, 0.2, -9.8), rel=1e-6)
    assert ing.stats.rejected["HIGHRES_IMU: non-finite"] == 1
    assert ing.stats.rejected["HIGHRES_IMU: out of range"] == 1


def test_attitude_quaternion_gives_mavlink_euler():
    ing = Ingestor()
    # 30 deg yaw, body to NED
    q = (math.cos(math.radians(15)), 0.0, 0.0, math.sin(math.radians(15)))
    (ev,) = ing.feed(pack(enc().attitude_quaternion_encode(2000, *q, 0, 0, 0, [0, 0, 0, 0])), 0.0)
    assert isinstance(ev, AttitudeReport)
    assert ev.yaw == pytest.approx(math.radians(30), abs=1e-6)
    assert ev.roll == pytest.approx(0, abs=1e-7) and ev.q[0] > 0


def test_attitude_quaternion_beside_attitude_is_superseded_until_a_reboot():
    ing = Ingestor()
    q = (math.cos(math.radians(15)), 0.0, 0.0, math.sin(math.radians(15)))

    def quat(ms, qq=q):
        return pack(enc().attitude_quaternion_encode(ms, *qq, 0, 0, 0, [0, 0, 0, 0]))

    def att(ms):
        return pack(enc().attitude_encode(ms, 0, 0, math.radians(30), 0, 0, 0))

    # alone, the quaternion is the autopilot's attitude
    (ev,) = ing.feed(quat(10_000), 0.0)
    assert ev.source == "ATTITUDE_QUATERNION"
    # once ATTITUDE comes, the quaternion is its copy: counted, clocked, not an event
    evs = ing.feed(att(10_020) + quat(10_020) + att(10_040) + quat(10_040), 0.1)
    assert [e.source for e in evs] == ["ATTITUDE", "ATTITUDE"]
    assert ing.stats.superseded == {"ATTITUDE_QUATERNION": 2}
    veh = ing.vehicles[1]
    assert veh.rates["ATTITUDE_QUATERNION"].count == 3 and veh.last_host == 0.1
    # a superseded message is still checked first, and still moves the boot clock
    assert ing.feed(quat(10_060, (0.5, 0.0, 0.0, 0.0)), 0.2) == []
    assert ing.stats.rejected["ATTITUDE_QUATERNION: not a unit quaternion"] == 1
    assert ing.stats.superseded["ATTITUDE_QUATERNION"] == 2
    assert ing.feed(quat(12_000), 0.3) == [] and veh.t == pytest.approx(12.0)
    # a reboot: ATTITUDE has not come yet in the new boot, so the quaternion counts again
    evs = ing.feed(quat(1_000), 0.4)
    assert [type(e).__name__ for e in evs] == ["Reboot", "AttitudeReport"]
    assert evs[1].source == "ATTITUDE_QUATERNION" and evs[1].yaw == pytest.approx(math.radians(30))
    assert ing.stats.as_dict()["superseded"] == {"ATTITUDE_QUATERNION": 3}


def test_gps_and_speed_units():
    ing = Ingestor()
    d = pack(
        enc().gps_raw_int_encode(
            0, 3, -353632621, 1491652374, 584000, 80, 120, 500, 9000, 12, 0, 800, 1200, 0, 0, 0
        )
    )
    d += pack(enc().vfr_hud_encode(12.5, 5.0, 90, 50, 600.0, 1.5))
    gps, spd = ing.feed(d, 0.0)
    assert isinstance(gps, GpsFix) and isinstance(spd, Speed)
    assert gps.lat == pytest.approx(math.radians(-35.3632621)) and gps.alt == pytest.approx(584.0)
    assert gps.ground_speed == pytest.approx(5.0) and gps.course == pytest.approx(math.radians(90))
    assert gps.vel_ned[0] == pytest.approx(0, abs=1e-9) and gps.vel_ned[1] == pytest.approx(5.0)
    assert gps.vel_ned[2] is None and gps.h_acc == pytest.approx(0.8)
    assert gps.fix_time is None  # time_usec 0: not sent
    d = pack(enc().gps_raw_int_encode(1_700_000_000_250_000, 3, 1, 1, 0, 80, 120, 0, 0, 12))
    (gps2,) = ing.feed(d, 0.1)
    assert gps2.fix_time == pytest.approx(1_700_000_000.25)  # the receiver's clock, s
    assert spd.heading == pytest.approx(math.pi / 2) and spd.climb == 1.5


def test_a_fix_is_timed_by_its_own_boot_clock_stamp_where_it_can_be():
    """ArduPilot stamps GPS_RAW_INT with the fix's arrival from the receiver (boot ms),
    and sends it at the stream's rate: the fix is timed by that stamp, not by when the
    message came. A stamp that is UNIX time, ahead of the vehicle's clock or more than
    1 s behind it (a receiver's time that stopped) leaves the message's arrival, and no
    stamp moves the clock or makes a reboot."""
    ing = Ingestor()

    def fix_at(imu_us, stamp_us):
        d = pack(enc().raw_imu_encode(imu_us, 0, 0, -1000, 0, 0, 0, 250, 0, 400, 0, 0))
        d += pack(enc().gps_raw_int_encode(stamp_us, 3, 1, 1, 0, 80, 120, 0, 0, 12))
        return [e for e in ing.feed(d, 0.0) if isinstance(e, GpsFix)][0]

    assert fix_at(50_000_000, 49_830_000).t == pytest.approx(49.83)
    assert fix_at(50_100_000, 50_030_000).t == pytest.approx(50.03)
    assert fix_at(50_200_000, 50_200_000).t == pytest.approx(50.2)  # not before its fix
    assert fix_at(50_300_000, 50_400_000).t == pytest.approx(50.3)  # ahead: not the clock's
    assert fix_at(50_400_000, 1_700_000_000_000_000).t == pytest.approx(50.4)  # UNIX time
    assert fix_at(54_000_000, 50_030_000).t == pytest.approx(54.0)  # stopped 4 s ago
    assert ing.vehicles[1].t == pytest.approx(54.0) and ing.vehicles[1].reboots == 0


def test_only_the_autopilot_feeds_the_vehicle():
    ing = Ingestor()
    hb_ap = pack(enc().heartbeat_encode(12, 3, 0, 0, 4), sysid=1, compid=1)
    hb_cam = pack(enc().heartbeat_encode(30, 8, 0, 0, 4), sysid=1, compid=100)
    hb_gcs = pack(enc().heartbeat_encode(6, 8, 0, 0, 4), sysid=255, compid=190)
    att_cam = pack(enc().attitude_encode(1000, 1.0, 0, 0, 0, 0, 0), sysid=1, compid=100)
    att_gcs = pack(enc().attitude_encode(1000, 1.0, 0, 0, 0, 0, 0), sysid=255, compid=190)
    att_ap = pack(enc().attitude_encode(1000, 0.1, 0, 0, 0, 0, 0), sysid=1, compid=1)
    out = ing.feed(hb_ap + hb_cam + hb_gcs + att_cam + att_gcs + att_ap, 0.0)
    atts = [e for e in out if isinstance(e, AttitudeReport)]
    assert [(e.sysid, e.compid, e.roll) for e in atts] == [(1, 1, pytest.approx(0.1))]
    assert set(ing.vehicles) == {1}
    assert ing.vehicles[1].autopilot_compid == 1 and ing.vehicles[1].vehicle_type == 12
    assert ing.stats.other_senders["1/100"] == 2 and ing.stats.other_senders["255/190"] == 2
    assert (
        sum(isinstance(e, Heartbeat) for e in out) == 3
    )  # every heartbeat is seen (links need them)


def test_autopilot_on_another_component_is_chosen_from_its_heartbeat():
    ing = Ingestor()
    d = pack(enc().heartbeat_encode(2, 12, 0, 0, 4), sysid=7, compid=50)
    d += pack(enc().attitude_encode(1000, 0.3, 0, 0, 0, 0, 0), sysid=7, compid=50)
    out = ing.feed(d, 0.0)
    assert any(isinstance(e, AttitudeReport) and e.sysid == 7 for e in out)


def test_reboot_starts_a_new_segment_and_gps_time_zero_does_not():
    sim = Simulator(scenario="hover", reboot_at=20.0)
    ing = Ingestor()
    reboots = []
    for t, b in sim.frames(40):
        reboots += [e for e in ing.feed(b, t) if isinstance(e, Reboot)]
    assert len(reboots) == 1
    r = reboots[0]
    assert r.t_before > 18 and r.t < 5 and r.segment == 1
    assert ing.vehicles[1].segment == 1
    # GPS_RAW_INT with time_usec 0 (no fix time yet) is not a clock jump
    ing2 = Ingestor()
    d = pack(enc().attitude_encode(100_000, 0, 0, 0, 0, 0, 0))
    d += pack(enc().gps_raw_int_encode(0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    d += pack(enc().attitude_encode(100_020, 0, 0, 0, 0, 0, 0))
    assert not [e for e in ing2.feed(d, 0.0) if isinstance(e, Reboot)]


def test_simstate_takes_the_time_of_the_imu_sample_before_it():
    out = []
    ing = Ingestor()
    for t, b in Simulator(scenario="hover").frames(1):
        out += ing.feed(b, t)
    imu_t = None
    for ev in out:
        if isinstance(ev, ImuSample):
            imu_t = ev.t
        elif isinstance(ev, Truth):
            assert ev.t == imu_t


def test_malformed_payload_never_stops_ingestion():
    ing = Ingestor()
    # a correctly framed message with a valid CRC but a nonsense quaternion
    d = pack(enc().attitude_quaternion_encode(2000, 0, 0, 0, 0, 0, 0, 0, [0, 0, 0, 0]))
    d += pack(enc().attitude_encode(2000, 0.1, 0, 0, 0, 0, 0))
    out = ing.feed(d, 0.0)
    assert len([e for e in out if isinstance(e, AttitudeReport)]) == 1
    assert ing.stats.rejected["ATTITUDE_QUATERNION: not a unit quaternion"] == 1


def test_lost_frames_counted_from_sequence_numbers():
    frames = [b for _, b in Simulator(scenario="hover").frames(2)]
    kept = [f for i, f in enumerate(frames) if i % 10 != 3]  # drop one frame in ten
    ing = Ingestor()
    for f in kept:
        ing.feed(f, 0.0)
    seq = ing.stats.as_dict()["sequence"]["1/1"]
    assert seq["received"] == len(kept)
    assert seq["lost"] == len(frames) - len(kept) - (1 if (len(frames) - 1) % 10 == 3 else 0)


def test_pre_decoded_events_pass_the_same_checks():
    ing = Ingestor()
    out = []
    ing.ingest_event(
        ImuSample(1, 1, 1.0, 1.0, (0.0, 0.0, 0.0), (0.0, 0.0, -9.8), None, 0, "IMU"), out
    )
    ing.ingest_event(
        ImuSample(1, 1, 1.01, 1.0, (float("nan"), 0.0, 0.0), (0.0, 0.0, -9.8), None, 0, "IMU"), out
    )
    ing.ingest_event(
        ImuSample(1, 1, 1.02, 1.0, (99.0, 0.0, 0.0), (0.0, 0.0, -9.8), None, 0, "IMU"), out
    )
    assert len(out) == 1
    assert (
        ing.stats.rejected["ImuSample: non-finite"] == 1
        and ing.stats.rejected["ImuSample: out of range"] == 1
    )


def test_rate_meter():
    from mavkin.ingest.rates import RateMeter

    m = RateMeter()
    for i in range(101):
        m.seen(10.0 + i * 0.02)
    m.seen(12.5)  # a 0.5 s gap
    m.seen(0.3)  # a reboot: no interval
    m.seen(0.32)
    d = m.as_dict()
    assert d["count"] == 104 and d["max_gap_s"] == pytest.approx(0.5)
    assert d["mean_rate_hz"] == pytest.approx(103 / (2.0 + 0.5 + 0.02))
    assert m.rate_hz > 20  # the recent intervals, not the gap, dominate

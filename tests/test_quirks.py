"""Autopilot quirks and the physics checks of IMU fields, with real pymavlink bytes.

The ArduPilot values are the ones its SITL sends (tests/test_sitl_copter.py meets them
live): RAW_IMU ``xmag 224, ymag 80, zmag -528`` (mgauss) beside HIGHRES_IMU ``224015.5,
80639.2, -528911.7`` in the same loop; AUTOPILOT_VERSION ``flight_sw_version 67567616``.
"""

import math

import numpy as np
import pytest
from mavkin.events import ImuSample
from mavkin.ingest import Ingestor
from mavkin.ingest.checks import REST_WINDOW
from mavkin.mavlink.quirks import ARDUPILOT, GENERIC, PX4, describe, firmware_version, quirks_for
from mavkin.vehicle.imu import ImuSelector
from pymavlink.dialects.v20 import ardupilotmega as mavlink

AP, PX = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_AUTOPILOT_PX4
SITL_HIGHRES_MAG = (224015.5, 80639.2109375, -528911.6875)  # ArduPilot SITL, as sent
SITL_RAW_MAG_GAUSS = (0.224, 0.080, -0.528)  # RAW_IMU of the same loop, in gauss


def pack(msg, sysid=1, compid=1):
    return msg.pack(mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid))


def enc():
    return mavlink.MAVLink(None)


def heartbeat(autopilot):
    return pack(enc().heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, autopilot, 0, 0, 4))


def highres(us, mag, acc=(0.0, 0.0, -9.81), gyro=(0.0, 0.0, 0.0)):
    return pack(enc().highres_imu_encode(us, *acc, *gyro, *mag, 945.0, 0, 0, 26, 0x1FFF, 0))


def raw(us, acc_mg=(0, 0, -1001), mag=(224, 80, -528)):
    return pack(enc().raw_imu_encode(us, *acc_mg, 0, 0, 0, *mag, 0, 0))


def imu_events(ing, data, t=1.0):
    return [e for e in ing.feed(data, t) if isinstance(e, ImuSample)]


def test_ardupilot_highres_imu_magnetometer_is_scaled_to_gauss():
    ing = Ingestor()
    ing.feed(heartbeat(AP), 1.0)
    (ev,) = imu_events(ing, highres(9_109_688, SITL_HIGHRES_MAG))
    # the same field as RAW_IMU of the same loop says in mgauss (its integers truncate)
    assert ev.mag == pytest.approx(SITL_RAW_MAG_GAUSS, abs=1e-3)
    assert ing.vehicles[1].field_checks == {}


@pytest.mark.parametrize("autopilot", [PX, mavlink.MAV_AUTOPILOT_GENERIC, None])
def test_the_same_bytes_from_another_autopilot_fail_the_field_check(autopilot):
    """For PX4 and the spec HIGHRES_IMU is gauss: 0.58 million gauss is no Earth field.
    The sample's gyro and accelerometer still come; its magnetometer does not."""
    ing = Ingestor()
    if autopilot is not None:
        ing.feed(heartbeat(autopilot), 1.0)
    (ev,) = imu_events(ing, highres(9_109_688, SITL_HIGHRES_MAG))
    assert ev.mag is None and ev.accel[2] == pytest.approx(-9.81)
    count, problem = ing.vehicles[1].field_checks["HIGHRES_IMU.mag"]
    assert count == 1 and "outside 0.1-1.0" in problem and "5.8" in problem
    assert ing.stats.rejected["HIGHRES_IMU: magnetometer"] == 1
    report = ing.link_report(1)
    assert report["field_checks"]["HIGHRES_IMU.mag"]["count"] == 1


def test_px4_highres_imu_in_gauss_is_taken_as_it_is():
    ing = Ingestor()
    ing.feed(heartbeat(PX), 1.0)
    (ev,) = imu_events(ing, highres(2_000_000, (0.21, 0.02, 0.43)))
    assert ev.mag == pytest.approx((0.21, 0.02, 0.43))
    assert ing.link_report(1)["autopilot"]["family"] == "PX4"


@pytest.mark.parametrize(
    ("mag", "ok"),
    [((0.0999, 0, 0), False), ((0.1001, 0, 0), True), ((0, 0.9999, 0), True),
     ((0, 0, -1.0001), False), ((0.6, 0.6, 0.6), False), ((math.nan, 0.2, 0.2), False)],
)  # fmt: skip
def test_magnetometer_norm_bounds(mag, ok):
    ing = Ingestor()
    ing.feed(heartbeat(PX), 1.0)
    (ev,) = imu_events(ing, highres(2_000_000, mag))
    assert (ev.mag is not None) == ok


def test_no_magnetometer_is_not_a_bad_one():
    ing = Ingestor()
    (ev,) = imu_events(ing, raw(1_000_000, mag=(0, 0, 0)))
    assert ev.mag is None and ing.vehicles[1].field_checks == {}


def test_an_accelerometer_off_scale_at_rest_is_not_fed():
    """A stream whose accelerometer reads 0.1 g at rest (g mistaken for m/s^2) is dropped
    from the first full window at rest on, and taken again once it reads 1 g."""
    ing = Ingestor()
    ing.feed(heartbeat(AP), 1.0)
    n = 2 * REST_WINDOW
    wrong = [imu_events(ing, raw(1_000_000 + k * 20_000, acc_mg=(0, 0, -100))) for k in range(n)]
    taken = [k for k, evs in enumerate(wrong) if evs]
    assert taken == list(range(REST_WINDOW - 1))  # the verdict comes with the window's last
    count, problem = ing.vehicles[1].field_checks["RAW_IMU.accel"]
    assert count == n - (REST_WINDOW - 1) and "0.1 g" in problem
    right = [imu_events(ing, raw(3_000_000 + k * 20_000)) for k in range(n)]
    assert not any(right[: REST_WINDOW - 1]) and all(right[REST_WINDOW - 1 :])


def test_an_accelerometer_far_from_1_g_while_rotating_is_flight_not_a_unit_error():
    ing = Ingestor()
    for k in range(3 * REST_WINDOW):  # a 3 g pull-up at 0.5 rad/s of pitch rate
        ev = imu_events(
            ing,
            pack(enc().raw_imu_encode(1_000_000 + k * 20_000, 0, 0, -3000, 0, 500, 0, 224, 80, -528, 0, 0)),
        )  # fmt: skip
        assert ev
    assert ing.vehicles[1].field_checks == {}


def test_imu_priority_follows_the_autopilot():
    def sample(src, t):
        return ImuSample(1, 1, t, t, (0, 0, 0), (0, 0, -9.8), None, 0, src)

    s = ImuSelector()
    s.prefer(ARDUPILOT, 2)
    assert s.accept(sample("HIGHRES_IMU", 0.0))  # alone, it is taken
    assert s.accept(sample("RAW_IMU", 0.01))  # then RAW_IMU takes over
    assert not s.accept(sample("HIGHRES_IMU", 0.02))
    s = ImuSelector()
    s.prefer(PX4, 2)
    assert s.accept(sample("RAW_IMU", 0.0))
    assert s.accept(sample("HIGHRES_IMU", 0.01)) and not s.accept(sample("RAW_IMU", 0.02))


def test_quirks_by_heartbeat_and_version():
    assert quirks_for(AP) is ARDUPILOT and quirks_for(PX) is PX4 and quirks_for(None) is GENERIC
    assert ARDUPILOT.highres_mag_gauss == 1e-6 and PX4.highres_mag_gauss == 1.0
    assert "HIGHRES_IMU" not in ARDUPILOT.imu_requests and PX4.imu_requests == ("HIGHRES_IMU",)
    # ArduPilot SITL's AUTOPILOT_VERSION: 0x04070000, 4.7.0 of type 0 (dev)
    assert firmware_version(67567616) == ((4, 7, 0), "dev")
    assert firmware_version(0x010E03FF) == ((1, 14, 3), "official")
    assert firmware_version(0x040600C0) == ((4, 6, 0), "rc")
    assert describe(AP, (4, 7, 0), "dev") == "ArduPilot 4.7.0-dev"
    assert describe(PX, (1, 14, 3), "official") == "PX4 1.14.3"


def test_autopilot_version_sets_the_firmware_in_the_link_report():
    ing = Ingestor()
    ing.feed(heartbeat(AP), 1.0)
    version = enc().autopilot_version_encode(
        64495, 67567616, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0
    )
    ing.feed(pack(version), 1.1)
    report = ing.link_report(1)["autopilot"]
    assert report["name"] == "ArduPilot 4.7.0-dev" and report["firmware"] == "4.7.0"
    assert any("milligauss x 1000" in q for q in report["quirks"])


def test_a_compass_only_scaled_imu_is_no_sample_and_no_fault():
    """ArduPlane SITL's SCALED_IMU3: a third compass, no third IMU (zero accel and gyro)."""
    ing = Ingestor()
    ing.feed(heartbeat(AP), 1.0)
    msg = enc().scaled_imu3_encode(5000, 0, 0, 0, 0, 0, 0, 224, 80, -528, 0)
    assert [e for e in ing.feed(pack(msg), 1.1) if isinstance(e, ImuSample)] == []
    assert ing.vehicles[1].field_checks == {}
    assert ing.stats.rejected["SCALED_IMU3: no accelerometer or gyro (all zero)"] == 1


def test_ardupilots_imu_lag_is_its_low_pass_group_delay_and_our_attitude_is_led_by_it():
    """ArduPilot's IMU samples come through a second-order Butterworth low-pass (20 Hz; 10
    on a rover): the lag is the filter's group delay well below its cutoff, checked
    against scipy's for the digital filter at a 1 kHz raw rate; PX4's and others' none.
    The selector leads our attitude by that lag at the last sample's body rate, as
    scipy's rotation of the same rate vector does."""
    from mavkin.mavlink.quirks import lowpass_lag_s
    from scipy.signal import butter, freqs, group_delay
    from scipy.spatial.transform import Rotation

    for hz in (20.0, 10.0):
        # the analog prototype's phase slope at 0.01 Hz, and the digital filter's delay
        b, a = butter(2, 2 * math.pi * hz, analog=True)
        w = 2 * math.pi * np.array([0.01, 0.02])
        phase = np.unwrap(np.angle(freqs(b, a, worN=w)[1]))
        assert lowpass_lag_s(hz) == pytest.approx(-(phase[1] - phase[0]) / (w[1] - w[0]), rel=1e-5)
        b, a = butter(2, hz, fs=1000.0)
        _, gd = group_delay((b, a), w=[0.5], fs=1000.0)
        assert lowpass_lag_s(hz) == pytest.approx(gd[0] / 1000.0, rel=5e-3), hz
    assert ARDUPILOT.imu_lag_s(2) == pytest.approx(math.sqrt(2) / (2 * math.pi * 20.0))
    assert ARDUPILOT.imu_lag_s(10) == pytest.approx(2 * ARDUPILOT.imu_lag_s(2))  # a rover
    assert PX4.imu_lag_s(2) == 0.0 and GENERIC.imu_lag_s(2) == 0.0

    s = ImuSelector()
    s.prefer(ARDUPILOT, 2)
    w = (0.8, -1.5, 2.5)  # rad/s
    s.advance(ImuSample(1, 1, 1.0, 1.0, w, (0, 0, -9.8), None, 0, "RAW_IMU"))
    q = Rotation.from_euler("ZYX", [40, 10, -20], degrees=True)
    x, y, z, w0 = q.as_quat()
    led = s.lead([w0, x, y, z])
    want = (q * Rotation.from_rotvec(np.array(w) * s.lag)).as_quat()
    assert np.allclose([led[1], led[2], led[3], led[0]], want, atol=1e-12)
    s.prefer(PX4, 2)
    assert s.lead([w0, x, y, z]) == [w0, x, y, z]


@pytest.mark.parametrize("cutoff, lag_ms", [(40.0, 5.63), (0.0, 0.0)])
def test_the_vehicles_own_imu_low_pass_cutoff_sets_the_lead(tmp_path, cutoff, lag_ms):
    """A vehicle whose INS_GYRO_FILTER says another cutoff (PARAM_VALUE, as a ground
    station's fetch brings it into a tlog; 0: no low-pass) is led by that cutoff's lag,
    not the default's; said in analyze's JSON and its table."""
    from mavkin.commands.analyze import analyze, format_table
    from mavkin.sim import Simulator
    from mavkin.sim.simulator import EPOCH0
    from mavkin.sources.tlog import TlogWriter

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    param = mav.param_value_encode(
        b"INS_GYRO_FILTER", cutoff, mavlink.MAV_PARAM_TYPE_REAL32, 900, 7
    )
    path = str(tmp_path / "p.tlog")
    w = TlogWriter(path)
    for i, (t, raw) in enumerate(Simulator(scenario="square", seed=2).frames(40.0)):
        w.write(EPOCH0 + t, raw)
        if i == 50:
            w.write(EPOCH0 + t, param.pack(mav))
    w.close()
    r = analyze(path, progress=False)
    lag = r["vehicles"][0]["attitude"]["imu_lag"]
    assert lag == {"ms": lag_ms, "lowpass_hz": cutoff, "from": "INS_GYRO_FILTER"}, lag
    assert (
        f"ours led {lag_ms:.1f} ms (the {cutoff:g} Hz IMU low-pass, INS_GYRO_FILTER)"
        in format_table(r)
    )


def test_a_dataflash_logs_parameters_give_the_low_pass_even_before_any_timed_record():
    """ArduCopter 3.3's log171 writes its PARM records untimed at the start: its
    INS_GYRO_FILTER (20 Hz, read again here with pymavlink) is taken, not the default."""
    from mavkin.commands.analyze import analyze
    from pymavlink import DFReader

    from .conftest import shared_log

    path = shared_log("copter_real_dronekit_la_log171.bin")
    r = DFReader.DFReader_binary(path)
    while (m := r.recv_match(type="PARM")) is not None and m.Name != "INS_GYRO_FILTER":
        pass
    lag = analyze(path, progress=False)["vehicles"][0]["attitude"]["imu_lag"]
    assert lag["from"] == "INS_GYRO_FILTER" and lag["lowpass_hz"] == m.Value == 20.0, lag

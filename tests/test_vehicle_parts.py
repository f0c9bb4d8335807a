"""The parts of the vehicle pipeline, each on its own, with hand-made events."""

import math

import pytest
from mavkin.events import AttitudeReport, GpsFix, ImuSample, Reboot, Speed, Truth
from mavkin.kinematics.complementary import ComplementaryFilter, ComplementarySettings
from mavkin.kinematics.navigation import StrapdownSettings
from mavkin.vehicle.autopilot import AutopilotComparator
from mavkin.vehicle.clock import MAX_SEGMENTS, SegmentClock
from mavkin.vehicle.dead_reckoning_monitor import DeadReckoningMonitor
from mavkin.vehicle.divergence import AlertSettings, DivergenceMonitor
from mavkin.vehicle.gps import GpsTrack
from mavkin.vehicle.heading import GIVEN, LEARNT, MODEL, HeadingReference, model_declination_deg
from mavkin.vehicle.imu import ImuSelector
from mavkin.vehicle.series import SeriesRecorder
from mavkin.vehicle.silence import AP_MISSING, GPS_MISSING, IMU_MISSING, SilenceWatch
from mavkin.vehicle.truth import TruthScorer
from mavkin.vehicle.updates import Decimator
from scipy.spatial.transform import Rotation

from .conftest import scipy_to_quat

G = (0.0, 0.0, -9.80665)


def imu(t, source="RAW_IMU", instance=0, t_host=None):
    return ImuSample(1, 1, t, t_host or 1000.0 + t, (0.0, 0.0, 0.0), G, None, instance, source)


def fix(
    t, lat=-0.6172, lon=2.6034, alt=584.0, vel=(1.0, 0.0, None), gs=1.0, fix_type=3, fix_time=None
):
    return GpsFix(
        1, 1, t, 1000.0 + t, lat, lon, alt, vel, gs, 0.0, fix_type, 1.0, 1.0, 10, "GPS_RAW_INT",
        fix_time,
    )  # fmt: skip


def attitude(t, roll=0.0, pitch=0.0, yaw=0.0, source="ATTITUDE", q=None):
    return AttitudeReport(1, 1, t, 1000.0 + t, roll, pitch, yaw, (0.0, 0.0, 0.0), q, source)


# ----------------------------------------------------------------- SegmentClock


def test_segment_clock_continues_across_a_reboot_with_the_host_gap():
    c = SegmentClock()
    assert c.of(imu(100.0)) == 0.0 and c.of(imu(130.0)) == 30.0
    c.last_t_host = 1130.0
    c.reboot(Reboot(1, 1, 2.0, 1140.0, 130.0, 1))  # 10 s of host time without messages
    assert c.segment == 1 and c.reboots == 1 and c.segments[0]["end_s"] == 30.0
    assert c.of(imu(2.0)) == 40.0 and c.at(5.0) == 43.0
    assert c.segments[1] == {"segment": 1, "start_s": 40.0, "end_s": None}


def test_segment_clock_keeps_only_the_latest_segments():
    c = SegmentClock()
    for i in range(MAX_SEGMENTS + 50):
        c.of(imu(10.0))
        c.reboot(Reboot(1, 1, 1.0, 1000.0 + i, 10.0, i + 1))
    assert len(c.segments) == MAX_SEGMENTS and c.reboots == MAX_SEGMENTS + 50


# ----------------------------------------------------------------- ImuSelector


def test_imu_selector_prefers_highres_then_keeps_one_instance_and_measures_the_rate():
    s = ImuSelector()
    assert s.accept(imu(0.0, "SCALED_IMU2", 1))
    assert s.accept(imu(0.0, "RAW_IMU", 0))  # preferred over SCALED_IMU2: takes over
    assert not s.accept(imu(0.01, "SCALED_IMU2", 1))
    assert s.accept(imu(0.01, "HIGHRES_IMU", 0))
    assert not s.accept(imu(0.02, "RAW_IMU", 0))
    assert not s.accept(imu(0.02, "HIGHRES_IMU", 1))  # another HIGHRES_IMU instance
    for k in range(200):
        ev = imu(k * 0.005, "HIGHRES_IMU", 0)
        assert s.accept(ev)
        s.advance(ev)
    assert s.rate_hz == pytest.approx(200.0, rel=1e-6)
    s.reset()
    assert s.source is None and s.t is None and s.rate_hz == pytest.approx(200.0)


# ------------------------------------------------------------- HeadingReference


def test_heading_given_wins_over_the_model():
    h = HeadingReference(declination_deg=3.0, learn_s=10.0)
    fs = ComplementarySettings()
    h.configure(fs)
    assert fs.declination == pytest.approx(math.radians(3.0)) and h.source == GIVEN
    assert not h.at_home(-0.6172, 2.6034, ComplementaryFilter(fs))
    assert h.source == GIVEN and fs.declination == pytest.approx(math.radians(3.0))


def test_heading_from_the_model_at_home_survives_a_reset():
    h = HeadingReference(None, 10.0)
    assert h.learning
    f = ComplementaryFilter(ComplementarySettings())
    h.at_home(math.radians(-35.36), math.radians(149.17), f)
    decl = model_declination_deg(math.radians(-35.36), math.radians(149.17))
    assert h.source == MODEL and f.settings.declination == pytest.approx(math.radians(decl))
    assert 11.0 < decl < 14.0  # Canberra: about 12.5 deg east (the shared SITL logs)
    h.reset()
    fs = ComplementarySettings()
    h.configure(fs)
    assert h.source == MODEL and fs.declination == pytest.approx(math.radians(decl))


def test_heading_learnt_from_the_autopilot_turns_the_filter_by_the_mean_offset():
    h = HeadingReference(None, learn_s=2.0)
    f = ComplementaryFilter(ComplementarySettings())
    f.q = [1.0, 0.0, 0.0, 0.0]
    out = None
    for k in range(31):  # 3 s at 10 Hz, the autopilot 0.2 rad east of us
        out = h.learn(k * 0.1, 0.0, 0.2, 0.0, f) or out
        if out:
            break
    assert out is not None and h.source == LEARNT
    assert f.settings.declination == pytest.approx(0.2)
    yaw = Rotation.from_quat([*f.q[1:], f.q[0]]).as_euler("ZYX")[0]
    assert yaw == pytest.approx(0.2, abs=1e-9)  # the filter's heading turned by as much


# -------------------------------------------------------------------- GpsTrack


def test_gps_track_takes_new_3d_fixes_only_and_measures_the_distance():
    g = GpsTrack()
    assert not g.is_new(fix(1.0, fix_type=2))
    assert g.is_new(fix(1.0))
    assert not g.is_new(fix(1.02))  # the same fix again (GPS_RAW_INT at 50 Hz)
    assert g.place(fix(1.0)) == (0.0, 0.0, 0.0) and g.home is not None
    north = fix(1.2, lat=-0.6172 + 10.0 / 6378137.0)  # about 10 m north
    assert g.is_new(north)
    n, e, d = g.place(north)
    assert n == pytest.approx(10.0, rel=0.01) and abs(e) < 1e-6
    assert g.distance == pytest.approx(10.0, rel=0.01)


def test_a_vehicle_standing_still_gives_new_fixes_by_their_fix_time():
    """On the ground every field of GPS_RAW_INT repeats: only its time_usec tells the
    fixes apart (before, the landed vibration SITL log lost its velocity matching)."""
    g = GpsTrack()
    still = {"vel": (0.0, 0.0, None), "gs": 0.0}
    assert g.is_new(fix(1.0, fix_time=100.0, **still))
    assert not g.is_new(fix(1.02, fix_time=100.0, **still))  # the same fix, re-sent
    assert g.is_new(fix(1.2, fix_time=100.2, **still))  # the next fix, nothing moved
    assert not g.is_new(fix(1.22, fix_time=100.2, **still))
    # without a fix time the same fields can only be taken for a repeat
    g = GpsTrack()
    assert g.is_new(fix(1.0, **still)) and not g.is_new(fix(1.2, **still))
    # in motion the same position twice is a repeat, whatever time a sender stamps on it
    g = GpsTrack()
    assert g.is_new(fix(1.0, fix_time=100.0)) and not g.is_new(fix(1.1, fix_time=100.1))
    assert g.is_new(fix(1.2, lat=-0.6172 + 1e-7, fix_time=100.2))


def test_a_fix_that_comes_late_is_dropped_and_a_reset_clock_is_not():
    g = GpsTrack()
    moving = {"lat": -0.6172}
    assert g.is_new(fix(1.0, fix_time=100.0, **moving))
    assert g.is_new(fix(1.2, lat=-0.6172 + 1e-7, fix_time=100.2))
    # the fix of 100.1 s, from a datagram that was overtaken: it says something new, but late
    assert not g.is_new(fix(1.25, lat=-0.6172 + 5e-8, fix_time=100.1)) and g.late == 1
    assert g.is_new(fix(1.4, lat=-0.6172 + 2e-7, fix_time=100.4))
    # the receiver restarted: its clock went far back, and its fixes are taken again
    assert g.is_new(fix(1.6, lat=-0.6172 + 3e-7, fix_time=5.0)) and g.late == 1
    assert g.is_new(fix(1.8, lat=-0.6172 + 4e-7, fix_time=5.2))


def test_gps_track_velocity_difference_and_climb_interpolation():
    g = GpsTrack()
    g.use(fix(1.0, vel=(1.0, 0.0, -0.5)))
    g.use(fix(1.2, vel=(2.0, 1.0, -0.5)))
    assert g.acc == pytest.approx((5.0, 5.0, 0.0))
    assert g.fresh_velocity(1.5, 1.0) == ((2.0, 1.0, -0.5), g.acc)
    assert g.fresh_velocity(3.0, 1.0) == (None, None)
    g.take_speed(Speed(1, 1, 1.0, 1001.0, 5.0, 6.0, 0.0, 1.0))
    g.take_speed(Speed(1, 1, 2.0, 1002.0, 5.0, 6.0, 0.0, 3.0))
    assert g.climb_at(1.25) == pytest.approx(1.5) and g.climb_at(5.0) == 3.0
    assert g.forward_speed(2.5, 2.0) == 5.0


# -------------------------------------------------------- DeadReckoningMonitor


def test_the_drill_hides_gps_and_scores_free_running_dr_at_its_end():
    series = SeriesRecorder()
    dr = DeadReckoningMonitor(StrapdownSettings(), None, series)
    assert not dr.hidden(10.0)
    dr.fix(fix(0.0), 0.0, (0.0, 0.0, 0.0), 0.0)
    dr.drill(5.0, 10.0)
    assert dr.hidden(5.0) and dr.hidden(14.9) and not dr.hidden(15.0)
    # 1 m/s north for 15 s by dead reckoning; the hidden GPS says the same but ends 3 m east
    t = 0.0
    for k in range(1, 1501):
        t = k * 0.01
        dr.imu(t, [1.0, 0.0, 0.0, 0.0], G, 0.0, 0.0, 0.01, 1.0, (0.0, 0.0, 0.0))
        if k % 100 == 0 and dr.hidden(t):
            dr.hidden_fix(t, (t, 0.0, 0.0))
    dr.fix(fix(15.0), 15.0, (15.0, 3.0, 0.0), 15.0)
    out = dr.outage_result
    assert out["start_s"] == 5.0 and out["seconds"] == 10.0
    assert out["error_m"] == pytest.approx(3.0, abs=0.05)
    assert out["distance_m"] == pytest.approx(9.0 + math.hypot(1.0, 3.0), abs=0.05)
    assert series["dr_t"] == [0.0, 15.0]


# --------------------------------------------------------- AutopilotComparator


def test_the_autopilot_is_interpolated_to_our_imu_time_once_per_sample():
    c = AutopilotComparator()
    assert c.accept(attitude(0.0, source="ATTITUDE_QUATERNION", q=(1.0, 0.0, 0.0, 0.0)))
    assert c.accept(attitude(0.0))
    assert not c.accept(attitude(0.02, source="ATTITUDE_QUATERNION", q=(1.0, 0.0, 0.0, 0.0)))
    e0, e1 = attitude(1.0, roll=0.0), attitude(1.1, roll=0.2)
    q0, q1 = c.quat_of(e0), c.quat_of(e1)
    assert c.bracket(e0, q0) is None  # the first report: nothing to interpolate with yet
    prev = c.bracket(e1, q1)
    assert prev[0] == 1.0
    qa = c.at_imu(prev, e1, q1, 1.05)
    roll = Rotation.from_quat([*qa[1:], qa[0]]).as_euler("ZYX")[2]
    assert roll == pytest.approx(0.1, abs=1e-4)  # halfway (nlerp, 0.2 rad apart)
    assert c.at_imu(prev, e1, q1, 1.05) is None  # the same sample is compared once
    assert c.at_imu(prev, e1, q1, 1.2) is None  # outside the bracket
    assert c.bracket(attitude(3.0), q1) is None  # after a 1.9 s silence: no interpolation


# ----------------------------------------------------------------- TruthScorer


def test_truth_between_imu_samples_is_scored_against_our_interpolated_estimate():
    s = TruthScorer(None)
    r = Rotation.from_euler("ZYX", [0.0, 0.0, 0.1])  # truth: roll 0.1 rad
    tr = Truth(1, 1, 1.005, 1001.0, 0.1, 0.0, 0.0, None, None, None, 0.0, 0.0, None, None, "SIM")
    truth_e, q_true = s.take(tr, 1.005)
    assert q_true == pytest.approx(list(scipy_to_quat(r)), abs=1e-12)
    own0 = [1.0, 0.0, 0.0, 0.0]
    s.score_own(tr, 1.005, truth_e, q_true, 1.0, own0, None, G)
    assert s.waiting and s.own.n == 0
    own1 = list(scipy_to_quat(Rotation.from_euler("ZYX", [0.0, 0.0, 0.2])))
    s.imu(1.01, own1, None, G)  # halfway: ours interpolates to roll 0.1 rad, as truth
    assert not s.waiting and s.own.n == 1
    assert abs(s.own.last[0]) < 1e-3 and s.angle.summary()["angle_max_deg"] < 1e-3


# ---------------------------------------------------- alert thresholds from sigma


def _diverge(mon, err, sigmas, seconds=3.0):
    """``err`` held for ``seconds`` at 10 Hz; the alerts that started."""
    out = []
    for k in range(int(seconds * 10) + 1):
        out += [a for s, a in mon.update(k * 0.1, err, None, sigmas) if s == "start"]
    return out


def test_a_divergence_alert_needs_the_difference_beyond_what_both_believe():
    calls = []

    def sure():
        calls.append(1)
        return (0.2, 0.2, 0.5), (0.3, 0.3, 1.5)

    # below every floor: the sigmas are not even read (they can only hold an alert back)
    assert _diverge(DivergenceMonitor(AlertSettings()), (4.9, 0.0, 0.0), sure) == []
    assert calls == []
    # 6 deg of roll: above the 5 deg floor, and above 3 sigmas of two confident estimates
    (a,) = _diverge(DivergenceMonitor(AlertSettings()), (6.0, 0.0, 0.0), sure)
    assert a["axis"] == "roll" and a["threshold_deg"] == 5.0 and a["floor_deg"] == 5.0
    assert (a["our_sigma_deg"], a["autopilot_sigma_deg"]) == (0.2, 0.3)
    # the same 6 deg while ours believes itself to 2 deg: 3 sqrt(2^2 + 0.3^2) = 6.07 holds it
    unsure = lambda: ((2.0, 0.2, 0.5), (0.3, 0.3, 1.5))  # noqa: E731
    assert _diverge(DivergenceMonitor(AlertSettings()), (6.0, 0.0, 0.0), unsure) == []
    (b,) = _diverge(DivergenceMonitor(AlertSettings()), (6.2, 0.0, 0.0), unsure)
    assert b["threshold_deg"] == pytest.approx(3 * math.hypot(2.0, 0.3), abs=1e-3)
    # a scale of 0 is the fixed threshold alone; no sigma (the complementary filter): too
    fixed = DivergenceMonitor(AlertSettings(sigma_scale=0.0))
    assert len(_diverge(fixed, (6.0, 0.0, 0.0), unsure)) == 1
    assert (
        len(_diverge(DivergenceMonitor(AlertSettings()), (6.0, 0.0, 0.0), lambda: (None, None)))
        == 1
    )


# ----------------------------------------------------------------- SilenceWatch


def test_silence_alerts_start_and_end():
    mon = DivergenceMonitor(AlertSettings(silence_s=2.0))
    w = SilenceWatch(mon, 2.0, 3.0)
    assert w.attitude(0.0, 0.0, 0.0) == []
    assert w.imu(1.0, 1.0) == []
    (a,) = w.imu(2.5, 2.5)  # the autopilot's attitude has been quiet for 2.5 s
    assert a[0] == "start" and a[1]["axis"] == AP_MISSING and a[1]["start_s"] == 0.0
    states = [x[0] for x in w.attitude(3.0, 3.0, 2.5)]
    assert states == ["end"]
    (b,) = w.attitude(6.0, 6.0, 2.5)  # now the IMU has stopped
    assert b[0] == "start" and b[1]["axis"] == IMU_MISSING
    assert [x[0] for x in w.attitude(6.1, 6.1, 6.05)] == ["end"]
    assert mon.closed_total == 2


def test_gps_silence_only_after_a_first_fix_and_ends_with_the_next():
    mon = DivergenceMonitor(AlertSettings(silence_s=2.0))
    w = SilenceWatch(mon, 2.0, 3.0)
    assert w.imu(10.0, 10.0) == []  # no fix ever: a log without GPS raises nothing
    assert w.gps(10.0, 10.0) == []
    assert w.imu(12.9, 12.9) == []
    (a,) = w.imu(13.1, 13.1)
    assert a[0] == "start" and a[1]["axis"] == GPS_MISSING and a[1]["start_s"] == 10.0
    assert w.imu(14.0, 14.0) == []  # raised once
    (b,) = w.gps(15.0, 15.0)
    assert b[0] == "end" and b[1]["silent_s"] == 5.0


# ------------------------------------------------------------------- Decimator


@pytest.mark.parametrize(("imu_hz", "rate"), [(200, 50), (50, 20), (100, 0), (50, 10)])
def test_the_decimator_keeps_the_rate_on_a_grid(imu_hz, rate):
    d = Decimator(rate)
    ts = [k / imu_hz for k in range(imu_hz * 10) if d.due(k / imu_hz)]
    # the grid keeps the mean rate even when it does not divide the IMU rate (20 of 50 Hz:
    # gaps of 0.04 and 0.06 s in turn, not 0.06 s every time, which would be 16.7 Hz)
    assert len(ts) == pytest.approx((rate or imu_hz) * 10, abs=1)
    gaps = [b - a for a, b in zip(ts, ts[1:], strict=False)]
    assert max(gaps) <= (1.0 / rate if rate else 0) + 1.0 / imu_hz + 1e-9


def test_gps_velocity_for_the_filter_takes_the_climb_at_the_time_the_fix_describes():
    g = GpsTrack()
    g.take_speed(Speed(1, 1, 9.8, 1009.8, 5.0, 6.0, 0.0, 1.0))
    g.take_speed(Speed(1, 1, 10.0, 1010.0, 5.0, 6.0, 0.0, 3.0))
    ev = fix(10.0, vel=(4.0, 3.0, None))
    # 0.1 s of GPS delay: the climb at 9.9 s (2 m/s up) is 2 m/s down-negative in NED
    assert g.velocity_for_filter(ev, 2.0, 0.1) == pytest.approx((4.0, 3.0, -2.0))
    assert g.velocity_for_filter(fix(10.0, vel=(1.0, 2.0, 0.5)), 2.0, 0.1) == (1.0, 2.0, 0.5)
    assert g.velocity_for_filter(fix(20.0, vel=(1.0, 2.0, None)), 2.0, 0.1) == (1.0, 2.0, None)
    assert g.velocity_for_filter(fix(10.0, vel=None), 2.0, 0.1) is None


def test_an_imu_too_slow_to_integrate_is_said_in_words():
    s = ImuSelector()
    assert "no IMU messages" in s.unusable_reason(10.0)
    for k in range(20):  # 4 Hz, as telemetry radios give
        ev = imu(k * 0.25)
        s.accept(ev)
        s.advance(ev)
    reason = s.unusable_reason(10.0)
    assert "RAW_IMU arrives at 4.0 Hz, below 10 Hz" in reason
    assert s.unusable_reason(2.0) is None

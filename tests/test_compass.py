"""The compass guard: the field's inclination from our attitude (checked with scipy), the
strength and dip checks, the innovation gate's three ways out, and a step disturbance
through the whole pipeline."""

import math
import re

import numpy as np
from hypothesis import given
from mavkin.kinematics.compass import CompassGuard
from mavkin.session import Session
from mavkin.sim import SimConfig, Simulator
from mavkin.vehicle.updates import EstimateUpdate, StatusUpdate
from scipy.spatial.transform import Rotation

from .conftest import unit_quaternions

FIELD_NED = np.array([0.24, 0.05, 0.53])  # gauss: about CMAC's, pointing down 65.8 deg


def guard(**kw):
    args = dict(reject=0.25, dip_reject=math.radians(10.0), rate=0.001, gate=math.radians(25.0),
                gate_gps_s=5.0, gate_timeout=60.0)  # fmt: skip
    args.update(kw)
    return CompassGuard(**args)


def body(field_ned, q):
    """The field in body axes for attitude q (scalar first, [NB] = R(q)), with scipy."""
    r = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    return r.inv().apply(field_ned)


@given(unit_quaternions())
def test_the_usual_inclination_is_the_fields_whatever_the_attitude(q):
    g = guard()
    assert g.check(body(FIELD_NED, q), q, aligned=False) is False
    dip = math.atan2(FIELD_NED[2], math.hypot(FIELD_NED[0], FIELD_NED[1]))
    assert abs(g.dip - dip) < 1e-9 and abs(g.norm - np.linalg.norm(FIELD_NED)) < 1e-12


def test_a_field_off_in_strength_or_dip_is_refused_and_the_usual_one_is_not():
    q = [math.cos(0.3), 0.0, 0.0, math.sin(0.3)]  # yawed 34 deg
    g = guard()
    g.check(body(FIELD_NED, q), q, aligned=True)  # the first sample sets the usual values
    assert g.check(body(FIELD_NED * 1.1, q), q, aligned=True) is False
    assert abs(g.deviation - 0.1) < 1e-9
    assert g.check(body(FIELD_NED * 1.3, q), q, aligned=True) is True
    # the same strength, tilted 15 deg towards the horizontal: the dip is off
    tilted = Rotation.from_euler("y", 15, degrees=True).apply(FIELD_NED)
    assert g.check(body(tilted, q), q, aligned=True) is True
    assert g.check(body(FIELD_NED, q), q, aligned=True) is False


def test_the_gate_holds_a_jump_until_the_gps_or_the_timeout_opens_it():
    big, dt = math.radians(40.0), 0.1
    g = guard()
    assert g.gate(big, dt, initialising=True, ours_wrong=None) is False  # start-up: followed
    assert g.gate(math.radians(5.0), dt, False, None) is False  # inside the gate
    assert g.gate(big, dt, False, None) is True  # a jump: held
    assert g.gate(big, dt, False, math.radians(-20.0)) is True  # the GPS says the compass lies
    assert g.gate(big, dt, False, math.radians(5.0)) is True  # too little to say ours is wrong
    assert g.gate(big, dt, False, math.radians(20.0)) is False  # the GPS says ours is wrong
    held = [g.gate(big, dt, False, None) for _ in range(int(60.0 / dt) + 5)]
    assert held[0] is True and held[-1] is False  # after 60 s, followed anyway


def _observed(lag, rate, he, dt=0.01):
    for r, e in zip(rate, he, strict=True):
        lag.observe(float(e), float(r), dt)
    return lag.delay


def test_the_compass_delay_is_the_slope_of_the_heading_error_on_the_yaw_rate():
    """Heading errors as a compass 80 ms behind makes them, with noise and a constant
    offset of ours, in turns one way only: the learnt delay is 80 ms (the offset is not
    taken for lag); nothing before the turns weigh enough; clamped; the past fades."""
    from mavkin.kinematics.compass import CompassDelay

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 30.0, 0.01)
    rate = 0.6 * (1.0 + np.sin(2 * math.pi * 0.25 * t))  # rad/s, 0..69 deg/s, never back
    noise = rng.normal(0.0, math.radians(0.5), t.size)
    offset = math.radians(2.0)  # ours off by as much, turning or not
    lag = CompassDelay(min_turn=1.0, max_delay=0.25)
    assert _observed(lag, np.zeros(500), offset + noise[:500]) == 0.0  # straight: nothing learnt
    assert abs(_observed(lag, rate, offset - 0.08 * rate + noise) - 0.08) < 0.005
    # a regression through the origin would take the offset for 40 ms less lag:
    slope0 = -np.sum((offset - 0.08 * rate) * rate) / np.sum(rate * rate)
    assert abs(slope0 - 0.08) > 0.03
    for slope, expect in ((+0.08, 0.0), (-0.8, 0.25)):  # a compass ahead of the gyro; far behind
        c = CompassDelay(min_turn=1.0, max_delay=0.25)
        assert _observed(c, rate, slope * rate + noise) == expect
    # a minute at 150 ms, then three at 50: the old delay has faded (tau 60 s)
    c = CompassDelay(min_turn=1.0, max_delay=0.25, tau=60.0)
    t4 = np.arange(0.0, 240.0, 0.01)
    r4 = 0.6 * (1.0 + np.sin(2 * math.pi * 0.25 * t4))
    d4 = np.where(t4 < 60.0, 0.15, 0.05)
    assert abs(_observed(c, r4, -d4 * r4) - 0.05) < 0.01


def _yawing_flight(lag_s: float, seconds: float = 60.0, rate_hz: float = 100.0):
    """Level flight yawing +-60 deg at 0.2 Hz (up to 75 deg/s): perfect gyro and
    accelerometer, a magnetometer that reads the attitude of ``lag_s`` before (scipy)."""
    t = np.arange(0.0, seconds, 1.0 / rate_hz)

    def yaw(tt):
        return math.radians(60.0) * np.sin(2 * math.pi * 0.2 * tt)

    yaw_rate = math.radians(60.0) * 2 * math.pi * 0.2 * np.cos(2 * math.pi * 0.2 * t)
    field = Rotation.from_euler("z", yaw(t - lag_s)[:, None]).inv().apply(FIELD_NED)
    return t, yaw(t), yaw_rate, field


def _heading_errors(settings, t, yaw, yaw_rate, field) -> np.ndarray:
    from mavkin.kinematics.complementary import ComplementaryFilter

    f = ComplementaryFilter(settings)
    err = []
    for i in range(t.size):
        d = f.update(float(t[i]), (0.0, 0.0, float(yaw_rate[i])), (0.0, 0.0, -9.80665),
                     tuple(map(float, field[i])))  # fmt: skip
        if t[i] > 20.0:  # initialised, delay learnt
            e = f.euler()[2] - yaw[i]
            err.append(math.degrees(math.atan2(math.sin(e), math.cos(e))))
    return np.array(err), d


def test_a_compass_80_ms_behind_is_learnt_and_its_cost_to_the_heading_halves():
    """Without compensation a compass 80 ms late pulls the heading behind in every turn;
    with the delay learnt, the heading error is under half as large (what is left: the gyro
    bias about the vertical, learnt wrong from the late compass before the delay was)."""
    from mavkin.kinematics.complementary import ComplementarySettings

    east = math.atan2(FIELD_NED[1], FIELD_NED[0])  # the field's declination
    flight = _yawing_flight(0.08)
    naive = ComplementarySettings(declination=east, mag_delay=0.0)
    err_naive, _ = _heading_errors(naive, *flight)
    err, d = _heading_errors(ComplementarySettings(declination=east), *flight)
    assert abs(d.mag_delay - 0.08) < 0.01
    rms_naive, rms = np.sqrt(np.mean(err_naive**2)), np.sqrt(np.mean(err**2))
    assert rms_naive > 0.5, rms_naive  # deg: the lag costs something
    assert rms < 0.5 * rms_naive, (rms, rms_naive)
    # a compass on time: nothing learnt, nothing lost
    err0, d0 = _heading_errors(ComplementarySettings(declination=east), *_yawing_flight(0.0))
    assert d0.mag_delay < 0.005 and np.sqrt(np.mean(err0**2)) < 0.01


def _yaw_error_deg(simulator, estimates, t_from, t_to) -> float:
    est = [u for u in estimates if t_from <= u.t_host <= t_to]
    assert est, f"no estimate between {t_from} and {t_to} s"
    q = simulator.truth(np.array([u.t_host for u in est]))["q"]
    truth = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("ZYX", degrees=True)[:, 0]
    ours = np.degrees([u.yaw for u in est])
    return float(np.max(np.abs((ours - truth + 180.0) % 360.0 - 180.0)))


def test_a_sudden_magnetic_disturbance_is_not_followed(monkeypatch):
    """A step of 0.4 gauss on the magnetometer (a motor current, a steel hangar door) turns
    its heading by tens of degrees at once: our filter's innovation gate holds the heading
    on the gyro; without the compass's gate and field-strength check and the Kalman
    filter's innovation gate, trusting the compass to 0.02 rad, it follows the compass."""
    from mavkin.kinematics.error_state import ErrorStateSettings
    from mavkin.sim import faults
    from mavkin.vehicle.settings import PipelineSettings

    monkeypatch.setattr(faults, "COMPASS_RAMP_S", 0.0)
    s = Simulator(
        SimConfig(scenario="square", seed=3, faults=(faults.parse_fault("compass@60:30"),))
    )
    frames = list(s.frames(100.0))

    def run(settings, kind=EstimateUpdate):
        session = Session(settings)
        ups = []
        session.hub.subscribe(lambda sysid, u: ups.append(u))
        session.feed(frames)
        return [u for u in ups if isinstance(u, kind)]

    guarded = _yaw_error_deg(s, run(PipelineSettings()), 60.0, 90.0)
    gated = [
        u.t_host for u in run(PipelineSettings(), StatusUpdate) if u.status["filter"]["mag_gated"]
    ]
    assert gated and 60.0 <= min(gated) <= 62.0 and max(gated) <= 91.0, gated
    blind = ErrorStateSettings(
        mag_gate=math.pi, mag_reject=1e9, mag_dip_reject=math.pi, heading_noise=0.02, gate=1e9
    )
    followed = _yaw_error_deg(s, run(PipelineSettings(filter=blind)), 60.0, 90.0)
    print(f"yaw error in the disturbance: gated {guarded:.1f} deg, followed {followed:.1f} deg")
    # gated, the heading coasts on the gyro: its bias, not the compass, sets the error
    assert guarded < 10.0 and followed > 30.0, (guarded, followed)


def test_a_compass_the_motors_turn_is_refused_and_the_alert_says_by_how_much():
    """The ArduDiscuss hover log (a real Pixhawk over Argentina): the field the
    magnetometer reads points down 42 deg on the ground and 32-33 deg in flight (the motors'
    currents' field), which the guard refuses; the alert names the interference and the
    inclination's shift, checked against the dip the test computes itself from the log's
    MAG (the first compass) turned by the autopilot's ATT with pymavlink."""
    import statistics

    from mavkin.commands.analyze import analyze
    from pymavlink import DFReader

    from .conftest import shared_log

    path = shared_log("copter_real_ardudiscuss_pixhawk_althold_hover.bin")
    r, att, dips, t0 = DFReader.DFReader_binary(path), None, [], None
    while (m := r.recv_match(type=["ATT", "MAG"])) is not None:
        t0 = m.TimeUS * 1e-6 if t0 is None else t0
        if m.get_type() == "ATT":
            att = Rotation.from_euler("ZYX", [m.Yaw, m.Pitch, m.Roll], degrees=True)
        elif att is not None and getattr(m, "I", 0) == 0:  # older logs: one compass, no I
            down = att.apply([m.MagX, m.MagY, m.MagZ])
            dips.append(
                (m.TimeUS * 1e-6 - t0, math.degrees(math.asin(down[2] / np.linalg.norm(down))))
            )
    ground = statistics.median(d for t, d in dips if t < 4.0)
    flight = statistics.median(d for t, d in dips if 10.0 < t < 85.0)

    (v,) = analyze(path, progress=False)["vehicles"]
    (alert,) = [a for a in v["alerts"] if a["axis"] == "compass_refused"]
    assert "compass interference" in alert["cause"]
    (text,) = [e["text"] for e in alert["evidence"] if "inclination" in e["text"]]
    off, usual = (float(x) for x in re.findall(r"(-?\d+) deg", text)[:2])
    assert abs(usual - ground) <= 2.0, (text, ground)
    # the median of each second's worst sample: somewhat above the samples' own median
    assert abs(flight - ground) <= off <= abs(flight - ground) + 4.0, (text, ground, flight)

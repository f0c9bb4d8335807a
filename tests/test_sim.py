"""The built-in simulator: deterministic, kinematically consistent, ArduPilot-like."""

import numpy as np
import pytest
from mavkin import kinematics as k
from mavkin.mavlink.framing import Framer
from mavkin.mavlink.messages import MSG_NAME
from mavkin.sim import SCENARIOS, SimConfig, Simulator
from scipy.spatial.transform import Rotation


def test_same_seed_same_bytes_other_seed_other_bytes():
    a = b"".join(b for _, b in Simulator(scenario="square", seed=4).frames(5))
    b = b"".join(b for _, b in Simulator(scenario="square", seed=4).frames(5))
    c = b"".join(b for _, b in Simulator(scenario="square", seed=5).frames(5))
    assert a == b and a != c


@pytest.mark.parametrize("options", [
    {"scenario": "rover"},
    # faults whose windows start on a block's first sample (a stuck IMU holds the sample
    # before it, which is in the block before) and inside one; a second IMU; HIGHRES_IMU
    {"scenario": "square", "imus": 2, "faults": ("imu-stuck@4:2", "vibration@6.3:1")},
    {"scenario": "fixed-wing", "imu_message": "HIGHRES_IMU", "faults": ("imu-stuck@5.5:3",)},
])  # fmt: skip
def test_block_size_does_not_change_the_output(options):
    from mavkin.sim.faults import parse_fault

    options = {**options, "faults": tuple(parse_fault(f) for f in options.get("faults", ()))}
    made = [[raw for _, raw in Simulator(seed=1, **options).frames(12, block=block)]
            for block in (10.0, 1.0, 0.25)]  # fmt: skip
    assert made[0] == made[1] == made[2]


def test_served_vehicles_are_staggered_in_blocks_and_lose_or_repeat_no_frame():
    """``sim --serve --vehicles N`` makes each vehicle's frames a second at a time, vehicle i
    starting with (i + 1) / N of a block: every frame of each vehicle, once, in order."""
    from mavkin.sim.serve import merged_frames

    def sims():
        return [Simulator(scenario="square", seed=i, sysid=i + 1) for i in range(3)]

    merged = list(merged_frames(sims(), 4.5))
    times = [t for t, _ in merged]
    assert times == sorted(times)
    for i, alone in enumerate(sims()):
        own = [raw for _, raw in alone.frames(4.5)]
        assert [raw for _, raw in merged if raw[5] == i + 1] == own, i
    # for ever (no duration) as --serve runs: the stagger holds past the first block
    endless = merged_frames(sims(), None)
    head = [next(endless) for _ in range(len(merged))]
    assert [raw for _, raw in head] == [raw for _, raw in merged]


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_truth_is_kinematically_consistent(name):
    sim = Simulator(scenario=name)
    t = np.arange(0.0, 200.0, 0.01)
    tr = sim.truth(t)
    # body rates integrate to the attitude (independent check with kinematics.propagate)
    q = k.propagate(tr["gyro"], t, tr["q"][0])
    assert np.degrees(k.quat_angle_between(q, tr["q"])).max() < 0.02
    # velocity integrates to position
    dp = np.cumsum(0.5 * (tr["vel"][1:] + tr["vel"][:-1]) * 0.01, axis=0)
    assert np.abs(tr["pos"][1:] - tr["pos"][0] - dp).max() < 0.01
    # independently of mavkin's quaternion code (scipy, scalar last): body rates from the
    # attitude's finite differences, R(t)^T R(t + h) = exp([w h]), and the specific force
    # f = R^T (a - g) with R body to NED
    R = Rotation.from_quat(tr["q"][:, [1, 2, 3, 0]])
    h = 0.01
    w = (R[:-2].inv() * R[2:]).as_rotvec() / (2 * h)  # central difference, at t[1:-1]
    assert np.abs(w - tr["gyro"][1:-1]).max() < 1e-3  # rad/s
    a = np.gradient(tr["vel"], h, axis=0)
    f = R.inv().apply(a - np.array([0.0, 0.0, 9.80665]))
    assert np.abs(f[2:-2] - tr["accel"][2:-2]).max() < 0.02  # m/s^2


def test_aerobatic_goes_through_pitch_90():
    tr = Simulator(scenario="aerobatic").truth(np.arange(0, 60, 0.01))
    pitch = k.quat_to_euler(tr["q"], "321")[:, 1]
    assert np.degrees(pitch).max() > 89.5 and np.degrees(pitch).min() < -89.5


def test_streams_rates_and_raw_imu_scaling():
    sim = Simulator(scenario="hover", imu_rate=100)
    fr = Framer()
    frames = []
    for _, b in sim.frames(10):
        frames += fr.feed(b)
    names = [MSG_NAME[f.msgid] for f in frames]
    assert names.count("RAW_IMU") == 1000 and names.count("SIM_STATE") == 1000
    assert names.count("ATTITUDE") == 500 and names.count("GPS_RAW_INT") == 50
    assert names.count("HEARTBEAT") == 10 and names.count("VFR_HUD") == 100
    from mavkin.mavlink.decode import decoder

    msgid, dec = decoder("RAW_IMU", "zacc", "zmag")
    z = [dec(f.payload) for f in frames if f.msgid == msgid]
    # hovering: about -1000 mG on z, the field points up (negative z) in the southern hemisphere
    assert all(-1100 < v[0] < -900 for v in z) and all(v[1] < -400 for v in z)


def test_bad_options_are_named():
    with pytest.raises(ValueError, match="unknown scenario 'loop'"):
        Simulator(scenario="loop")
    with pytest.raises(TypeError, match="colour"):
        Simulator(colour="red")
    with pytest.raises(ValueError, match="imu_rate"):
        Simulator(imu_rate=0)


def test_sim_vehicles_gives_distinct_sysids_on_one_stream(tmp_path):
    import subprocess
    import sys

    from mavkin.sources.tlog import TlogSource

    from .conftest import ingest_all

    out = tmp_path / "three.tlog"
    res = subprocess.run(
        [sys.executable, "-m", "mavkin", "sim", "--out", str(out), "--vehicles", "3",
         "--sysid", "7", "--duration", "5"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    ing, events = ingest_all(TlogSource(str(out)).chunks())
    assert sorted(ing.vehicles) == [7, 8, 9]
    ts = [e.t_host for e in events]
    assert ts == sorted(ts)  # one stream in time order
    per = {
        s: sum(1 for e in events if e.sysid == s and type(e).__name__ == "ImuSample")
        for s in (7, 8, 9)
    }
    assert all(240 <= n <= 260 for n in per.values()), per  # 50 Hz each for 5 s
    bad = subprocess.run(
        [sys.executable, "-m", "mavkin", "sim", "--out", str(out), "--vehicles", "0"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert bad.returncode == 2 and "--vehicles" in bad.stderr


def test_heavy_vibration_has_its_levels_and_the_motor_tone_stays_at_its_frequency():
    """The noise levels the issue names (about 2 m/s^2 and 5 deg/s RMS at the IMU rate), the
    motor tone at 80 Hz +- 2 % and nothing slow: vibration must not fake a real motion."""
    from mavkin.sim.sensors import ImuErrors, ImuModel

    rate, n = 1000.0, 20_000
    e = ImuErrors.heavy_vibration()
    quiet = ImuErrors(**{**vars(e), "gyro_bias": 0.0, "gyro_drift": 0.0, "accel_bias": 0.0})
    m = ImuModel(quiet, np.random.default_rng(1))
    zeros = np.zeros((n, 3))
    g, a, _, _ = m.measure(zeros, zeros + [0.0, 0.0, -9.80665], zeros, 1.0 / rate)
    assert 1.7 < np.sqrt(((a - [0.0, 0.0, -9.80665]) ** 2).mean(axis=0)).mean() < 2.3  # m/s^2
    assert 4.0 < np.degrees(np.sqrt((g**2).mean(axis=0))).mean() < 6.0  # deg/s
    tone = ImuModel(ImuErrors(**{**vars(ImuErrors.ideal()), "motor_gyro": 0.1}), np.random.default_rng(2))  # fmt: skip
    g, _, _, _ = tone.measure(zeros, zeros, zeros, 1.0 / rate)
    spec = np.abs(np.fft.rfft(g[:, 0]))
    f = np.fft.rfftfreq(n, 1.0 / rate)
    assert 78.0 < f[spec.argmax()] < 82.0
    assert spec[f < 60.0].max() < 0.01 * spec.max()  # no slow motion from the vibration
    assert np.abs(g).max() <= 0.1 + 1e-12


def test_sim_telemetry_vehicle_sends_what_a_real_link_carries(tmp_path):
    """``--telemetry vehicle``: no SIM_STATE truth and no ATTITUDE_QUATERNION; the rest at
    the rates of the default (SITL) telemetry."""
    import subprocess
    import sys

    from mavkin.sources.tlog import TlogSource

    from .conftest import ingest_all

    counts = {}
    for telemetry in ("sitl", "vehicle"):
        out = tmp_path / f"{telemetry}.tlog"
        res = subprocess.run(
            [sys.executable, "-m", "mavkin", "sim", "--out", str(out), "--duration", "10",
             "--telemetry", telemetry],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
        ing, _ = ingest_all(TlogSource(str(out)).chunks())
        counts[telemetry] = dict(ing.stats.messages)
    sitl, vehicle = counts["sitl"], counts["vehicle"]
    assert sitl["SIM_STATE"] >= 490 and sitl["ATTITUDE_QUATERNION"] >= 490  # 50 Hz
    assert "SIM_STATE" not in vehicle and "ATTITUDE_QUATERNION" not in vehicle
    for name in ("RAW_IMU", "ATTITUDE", "GPS_RAW_INT", "AHRS2", "GLOBAL_POSITION_INT"):
        assert vehicle[name] == sitl[name], name
    assert vehicle["RAW_IMU"] >= 490 and vehicle["GPS_RAW_INT"] >= 45


def test_a_compass_behind_the_imu_reads_the_attitude_of_that_long_before():
    """``mag_delay``: RAW_IMU's field at t is the one an on-time compass read at t - 80 ms
    (ideal sensors, the square's turns), and not the one at t."""
    from mavkin.mavlink.decode import decoder
    from mavkin.sim.sensors import ImuErrors

    msgid, dec = decoder("RAW_IMU", "time_usec", "xmag", "ymag", "zmag")

    def mags(lag):
        cfg = SimConfig(scenario="square", seed=2, imu_rate=50.0, imu_errors=ImuErrors.ideal(),
                        mag_delay=lag)  # fmt: skip
        fr = Framer()
        out = {}
        for _, b in Simulator(cfg).frames(60.0):
            for f in fr.feed(b):
                if f.msgid == msgid:
                    v = dec(f.payload)
                    out[round(v[0] / 20_000)] = np.array(v[1:], dtype=float)  # 20 ms steps
        return out

    late, on_time = mags(0.08), mags(0.0)
    keys = sorted(k for k in late if k - 4 in on_time)
    assert len(keys) > 2500
    behind = max(np.abs(late[k] - on_time[k - 4]).max() for k in keys)  # 4 samples: 80 ms
    same_time = max(np.abs(late[k] - on_time[k]).max() for k in keys)
    assert behind <= 1.0  # mgauss: the integer rounding
    assert same_time >= 10.0  # the turns move the field by more in 80 ms


def test_the_imu_samples_lag_the_motion_by_the_autopilots_low_pass():
    """As ArduPilot's low-passed samples do, the simulator's IMU samples carry the motion
    of ``imu_lag`` (11 ms) before their stamp, while SIM_STATE is the truth at it: each
    HIGHRES_IMU gyro (an ideal IMU, 200 Hz) matches SIM_STATE's rate interpolated 11 ms
    earlier, far better than at its own stamp."""
    from mavkin.sim.sensors import ImuErrors
    from mavkin.sim.simulator import IMU_LAG_S
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    assert IMU_LAG_S == pytest.approx(np.sqrt(2) / (2 * np.pi * 20.0))
    cfg = SimConfig(scenario="aerobatic", seed=1, imu_message="HIGHRES_IMU", imu_rate=200.0,
                    imu_errors=ImuErrors.ideal())  # fmt: skip
    mav = mavlink.MAVLink(None)
    imu, truth = [], []
    for t, raw in Simulator(cfg).frames(20.0):
        m = mav.parse_char(raw)
        if m.get_type() == "HIGHRES_IMU":
            imu.append((t, m.xgyro, m.ygyro, m.zgyro))
        elif m.get_type() == "SIM_STATE":
            truth.append((t, m.xgyro, m.ygyro, m.zgyro))
    imu, truth = np.array(imu), np.array(truth)

    def misfit(lag):
        at = imu[:, 0] - lag
        ref = np.stack([np.interp(at, truth[:, 0], truth[:, i]) for i in (1, 2, 3)], axis=1)
        return np.sqrt(np.mean((imu[:, 1:] - ref) ** 2))

    assert misfit(IMU_LAG_S) < 0.05 * misfit(0.0), (misfit(IMU_LAG_S), misfit(0.0))

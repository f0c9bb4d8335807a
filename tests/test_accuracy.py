"""Accuracy of our own estimation on the deterministic simulator (docs/accuracy.md)."""

import numpy as np
import pytest
from mavkin.commands.analyze import analyze
from mavkin.sim import SimConfig, Simulator
from mavkin.sim.sensors import ImuErrors
from mavkin.vehicle.pipeline import PipelineSettings

from .conftest import run_pipeline, write_sim_tlog


def five_minutes(scenario):
    sim = Simulator(scenario=scenario, seed=11, imu_rate=50.0)
    return run_pipeline(sim.frames(300.0), PipelineSettings()).vehicles[1]


@pytest.mark.parametrize("scenario", ["square", "fixed-wing"])
def test_our_estimator_vs_truth(scenario):
    p = five_minutes(scenario)
    s = p.vs_truth.own.summary()
    assert s["samples"] > 12_000
    # the simulator's accelerometer bias at seed 11 is (0.028, 0.078, 0.001) m/s^2: its y
    # alone tilts a filter that trusts the accelerometer by 0.078 / g = 0.46 deg of roll
    # unless the bias is learnt and subtracted
    assert s["roll_rms_deg"] <= 0.38 and s["pitch_rms_deg"] <= 0.45
    assert s["yaw_rms_deg"] <= 3.0
    true_bias = np.array(Simulator(scenario=scenario, seed=11, imu_rate=50.0).accel_bias)
    est, sd = np.array(p.filter.diag.accel_bias), np.array(p.filter.diag.accel_bias_sigma)
    assert np.all(sd < 0.03) and np.all(np.abs(est - true_bias) < 3 * sd), (est, sd)
    # and the autopilot model we compare with is the small error we simulate
    ap = p.vs_truth.autopilot.summary()
    assert ap["roll_rms_deg"] < 0.4 and ap["yaw_rms_deg"] < 2.0


def coverage_counts(pipe) -> dict[str, tuple[int, int]]:
    """Per axis, (truth samples where our error is within our 2-sigma, truth samples)."""
    from mavkin.vehicle.series import SERIES_COLUMNS, series_rows

    rows = np.array(
        [[np.nan if v is None else v for v in r] for r in series_rows(pipe.series)], float
    )
    col = {n: rows[:, i] for i, n in enumerate(SERIES_COLUMNS)}
    have = ~np.isnan(col["truth_roll"]) & ~np.isnan(col["own_sigma_roll"])
    out = {}
    for ax in ("roll", "pitch", "yaw"):
        err = (col[f"own_{ax}"][have] - col[f"truth_{ax}"][have] + np.pi) % (2 * np.pi) - np.pi
        out[ax] = (int(np.sum(np.abs(err) <= 2 * col[f"own_sigma_{ax}"][have])), int(have.sum()))
    return out


def test_our_sigma_is_honest_on_the_simulator(tmp_path):
    """Our 2-sigma holds the true error 90-98 % of the time (calibrated, not just wide),
    over twelve simulated flights (square and fixed-wing, six seeds each): one flight's
    errors are dominated by what its few minutes leave unlearnt (one seed's roll 76 %,
    another's 100 %), so the claim is of the flights together. The simulator's field is
    the magnetic model's own, so the declination's term of the yaw sigma (the model's
    error on a real flight) is not in the test."""
    from mavkin.kinematics.error_state import ErrorStateSettings

    settings = PipelineSettings(filter=ErrorStateSettings(declination_sigma=0.0))
    inside = dict.fromkeys(("roll", "pitch", "yaw"), 0)
    total = 0
    for scenario in ("square", "fixed-wing"):
        for seed in range(1, 7):
            path = write_sim_tlog(tmp_path / "s.tlog", 150.0, scenario=scenario, seed=seed)
            r = analyze(path, progress=False, keep_pipelines=True, settings=settings)
            c = coverage_counts(r["_pipelines"][1])
            for ax in inside:
                inside[ax] += c[ax][0]
            total += c["roll"][1]
    assert total > 60_000
    share = {ax: n / total for ax, n in inside.items()}
    print("2-sigma coverage:", {ax: round(100 * v, 1) for ax, v in share.items()})
    for v in share.values():
        assert 0.90 <= v <= 0.98, share


@pytest.mark.parametrize(
    ("scenario", "seed", "bound"), [("square", 11, 2.0), ("fixed-wing", 12, 2.0)]
)
def test_a_60_s_gps_outage_keeps_the_tilt_within_2_deg(tmp_path, scenario, seed, bound):
    """The issue's drill: GPS hidden from 120 s for 60 s of a 5-minute flight: the worst
    tilt (hypot of roll and pitch against truth) inside the outage, measured 1.66 deg
    (the square, seed 11) and 1.43 (the fixed wing, seed 12, its hardest of seeds 11-13;
    2.36 without its airspeed's turn taken off the up reference, ``use_airspeed``)."""
    from mavkin.vehicle.series import SERIES_COLUMNS, series_rows

    path = write_sim_tlog(tmp_path / "s.tlog", 300.0, scenario=scenario, seed=seed)
    r = analyze(path, progress=False, keep_pipelines=True,
                settings=PipelineSettings(gps_outage=(120.0, 60.0)))  # fmt: skip
    rows = np.array(
        [
            [np.nan if v is None else v for v in row]
            for row in series_rows(r["_pipelines"][1].series)
        ]
    )
    col = {n: rows[:, i] for i, n in enumerate(SERIES_COLUMNS)}
    t = col["t"]  # the simulator's vehicle time is its session time
    inside = (t >= 120.0) & (t <= 180.0) & ~np.isnan(col["truth_roll"])
    droll = (col["own_roll"] - col["truth_roll"] + np.pi) % (2 * np.pi) - np.pi
    tilt = np.degrees(np.hypot(droll, col["own_pitch"] - col["truth_pitch"]))[inside]
    assert inside.sum() > 2500 and np.nanmax(tilt) <= bound, np.nanmax(tilt)
    alerts = r["vehicles"][0]["alerts"]
    assert [a for a in alerts if a["axis"] in ("roll", "pitch", "yaw")] == [], alerts


@pytest.fixture(scope="module")
def aerobatic_ideal():
    cfg = SimConfig(
        scenario="aerobatic",
        seed=1,
        imu_message="HIGHRES_IMU",
        imu_rate=200.0,
        imu_errors=ImuErrors.ideal(),
        # the gyro-only propagators integrate the samples as they come, not led by the
        # low-pass's lag as our estimate is: in loops at 3 rad/s a lag would add its 2 deg
        imu_lag=0.0,
    )
    return run_pipeline(Simulator(cfg).frames(120.0), PipelineSettings(record=True)).vehicles[1]


def test_aerobatic_propagators_stay_bounded_and_euler_flags_its_singularity(aerobatic_ideal):
    p = aerobatic_ideal
    e = p.props.euler
    assert e.singular_events >= 4 and e.reinits >= 4  # two loops a minute, each through +90 and -90
    angles = p.series["gyro_angle"]
    first, last = angles[0], angles[-1]
    for name in ("quat", "dcm", "mrp"):
        # bounded: what they carry at the end is their seed error, not growth
        assert abs(last[name] - first[name]) < 0.5, name
        assert max(a[name] for a in angles) < first[name] + 1.0
    # quaternion, DCM and MRP integrate the same samples to the same attitude
    assert abs(last["quat"] - last["dcm"]) < 1e-4 and abs(last["quat"] - last["mrp"]) < 1e-4


def test_aerobatic_filter_recovers_within_5_s():
    cfg = SimConfig(scenario="aerobatic", seed=1)
    p = run_pipeline(Simulator(cfg).frames(125.0), PipelineSettings(record=True)).vehicles[1]
    t = np.array(p.series["angle_t"])
    a = np.array(p.series["angle"])
    from mavkin.sim.scenarios import Aerobatic

    ends = [
        b + k * Aerobatic.period for k in range(2) for _, b in Aerobatic.loops + Aerobatic.rolls
    ]
    for end in ends:
        m = (t >= end + 5.0) & (t < end + 6.0)
        assert m.any() and a[m].max() < 3.0, (
            f"not recovered 5 s after the manoeuvre ending at {end} s"
        )
    # docs/accuracy.md's "within 6 deg of truth through loops at 3 g and full rolls"
    flying = t > 10.0  # after alignment and initialisation
    assert a[flying].max() < 6.0, a[flying].max()


def test_gyro_only_quaternion_integration_error_alone():
    cfg = SimConfig(
        scenario="square",
        seed=2,
        imu_message="HIGHRES_IMU",
        imu_rate=200.0,
        imu_errors=ImuErrors.ideal(),
    )
    sim = Simulator(cfg)
    from mavkin import kinematics as k

    t = np.arange(0.0, 60.0 + 1e-9, 1 / 200.0)
    tr = sim.truth(t)
    q = k.propagate(tr["gyro"], t, tr["q"][0])
    assert np.degrees(k.quat_angle_between(q[-1], tr["q"][-1])) <= 0.1
    # the same through MAVLink (float HIGHRES_IMU), ingestion and the per-sample propagator
    from mavkin.kinematics.propagators import QuaternionPropagator

    from .conftest import ingest_all

    _, events = ingest_all(sim.frames(60.0))
    imu = [e for e in events if type(e).__name__ == "ImuSample"]
    prop = QuaternionPropagator(list(tr["q"][0]))
    prev = imu[0]
    for ev in imu[1:]:
        w = [(a + b) / 2 for a, b in zip(prev.gyro, ev.gyro, strict=True)]
        prop.step(*w, ev.t - prev.t)
        prev = ev
    end = sim.truth(np.array([imu[-1].t - cfg.boot_offset]))["q"][0]
    assert np.degrees(k.quat_angle_between(prop.quat(), end)) <= 0.1


def test_planar_dead_reckoning_through_a_30_s_gps_outage(tmp_path):
    path = write_sim_tlog(tmp_path / "sq.tlog", 180.0, scenario="square", seed=4)
    r = analyze(path, settings=PipelineSettings(gps_outage=(100.0, 30.0)), progress=False)
    o = r["vehicles"][0]["dead_reckoning"]["outage"]
    assert o["start_s"] == 100.0 and o["seconds"] == 30.0
    assert o["distance_m"] > 5.0 * 30 * 0.8  # flown at about 5 m/s and more
    assert o["error_m"] <= 0.05 * o["distance_m"]


def test_a_compass_behind_the_imu_is_learnt_from_the_turns():
    """The simulator's compass 80 ms behind its IMU (SITL's is 80-95 ms): the filter learns
    the delay from the square's turns; from a compass on time it learns none."""
    for lag, lo, hi in ((0.08, 0.07, 0.09), (0.0, 0.0, 0.005)):
        cfg = SimConfig(scenario="square", seed=3, mag_delay=lag)
        p = run_pipeline(Simulator(cfg).frames(200.0), PipelineSettings()).vehicles[1]
        assert lo <= p.filter.diag.mag_delay <= hi, (lag, p.filter.diag.mag_delay)

"""Accuracy of mavkin's own attitude estimate, the autopilot's two and imufusion's.

For the simulator's square and fixed-wing flights (5 minutes, RAW_IMU at 50 Hz; and the
same at 200 Hz under heavy vibration) and the three ArduPilot SITL tlogs of
../shared/data (SIMSTATE truth), prints the RMS error against truth, over the whole log
and over the settled window (the same for every row: docs/accuracy.md), of: mavkin's
error-state filter (the service's pipeline) and its complementary filter, the
autopilot's ATTITUDE (its EKF), its onboard DCM (AHRS2), imufusion (x-io's C AHRS on the
same samples, magnetic heading turned by the same declination) and a plain
accelerometer tilt. Then, for the real flown logs of ../shared/data, which have no
truth, ours against the autopilot's EKF; heavy vibration against calm with the
white-noise floor; a 60 s GPS outage; our sigma's 2-sigma coverage; and the alerts: how
many on flights without a fault, how soon after each simulator fault.

    .venv/bin/python bench/accuracy.py
"""

from __future__ import annotations

import math
import os
import sys
import tempfile

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

import numpy as np  # noqa: E402
from mavkin.commands.analyze import analyze  # noqa: E402
from mavkin.commands.cli import write_series  # noqa: E402, F401
from mavkin.events import ImuSample, Truth  # noqa: E402
from mavkin.ingest import Ingestor  # noqa: E402
from mavkin.sim import SimConfig, Simulator  # noqa: E402
from mavkin.sim.faults import KINDS, parse_fault  # noqa: E402
from mavkin.sim.sensors import ImuErrors  # noqa: E402
from mavkin.sim.simulator import EPOCH0  # noqa: E402
from mavkin.sources.tlog import TlogSource, TlogWriter  # noqa: E402
from mavkin.vehicle.divergence import AlertSettings  # noqa: E402
from mavkin.vehicle.series import SERIES_COLUMNS, series_rows  # noqa: E402
from mavkin.vehicle.settings import PipelineSettings  # noqa: E402

from bench._timing import record  # noqa: E402

COMPLEMENTARY = "complementary"

DATA = os.path.join(os.path.dirname(_HERE), "..", "shared", "data")
SITL_LOGS = (
    "copter_guided_square.tlog", "plane_sitl_figure8.tlog", "copter_vibe_motor_guided_loops.tlog",
)  # fmt: skip
REAL_LOGS = (
    "copter_guided_square.BIN", "copter_real_ardudiscuss_pixhawk_althold_hover.bin",
    "copter_real_ardudiscuss_pixhawk_althold_fall.bin", "copter_real_dronekit_la_log171.bin",
    "copter_real_px4_cubeorange_takeoff_land.ulg", "copter_real_px4_fmuv6c_stabilized_nogps.ulg",
    "copter_real_cmac_dronekit_flight.tlog", "sub_real_ardusub_small.tlog",
)  # fmt: skip


def imufusion_errors(path: str, declination: float, settled_after: float | None):
    """``(whole, settled)`` RMS (roll, pitch, yaw) of imufusion against truth; settled from
    ``settled_after`` s after the first IMU sample (the pipeline's session time)."""
    try:
        import imufusion
    except ImportError:
        return None
    ahrs = imufusion.Ahrs()
    st = imufusion.AhrsSettings()
    st.convention = imufusion.CONVENTION_NED
    ahrs.set_settings(st)
    ing = Ingestor()
    t_prev = None
    t_first = None
    source = None
    errs = []
    late = []
    c, s = math.cos(declination / 2), math.sin(declination / 2)
    for t_host, data in TlogSource(path).chunks():
        for ev in ing.feed(data, t_host):
            if isinstance(ev, ImuSample) and ev.sysid == 1:
                source = source or ev.source
                if ev.source != source:
                    continue
                dt = ev.t - t_prev if t_prev is not None else 0.0
                t_prev = ev.t
                t_first = ev.t if t_first is None else t_first
                if not 0 < dt < 0.5:
                    continue
                ahrs.set_sample_period(dt)
                g = np.degrees(ev.gyro)
                a = np.array(ev.accel) / 9.80665
                if ev.mag is not None:
                    ahrs.update(g, a, np.array(ev.mag))
                else:
                    ahrs.update_no_magnetometer(g, a)
            elif isinstance(ev, Truth) and t_prev is not None and ev.t > 5.0:
                w, x, y, z = ahrs.get_quaternion()
                # magnetic to true heading: turn about the navigation down axis
                w, x, y, z = c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w
                roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
                pitch = math.asin(max(-1, min(1, 2 * (w * y - z * x))))
                yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
                e = np.degrees([roll - ev.roll, pitch - ev.pitch, yaw - ev.yaw])
                errs.append((e + 180) % 360 - 180)
                late.append(settled_after is not None and ev.t - t_first >= settled_after)
    e = np.array(errs)
    k = np.array(late)
    whole = tuple(np.sqrt((e**2).mean(axis=0)))
    settled = tuple(np.sqrt((e[k] ** 2).mean(axis=0))) if k.any() else None
    return whole, settled


def _cells(s) -> str:
    if s is None:
        return f"{'-':>7}{'-':>7}{'-':>7}"
    if isinstance(s, dict):
        s = (s["roll_rms_deg"], s["pitch_rms_deg"], s["yaw_rms_deg"])
    return "".join(f"{v:>7.2f}" if v is not None else f"{'-':>7}" for v in s)


def row(label, whole, settled) -> None:
    print(f"  {label:<30}{_cells(whole)}   |{_cells(settled)}")


def write_sim(path: str, scenario: str, rate: float, heavy: bool) -> str:
    errors = ImuErrors.heavy_vibration() if heavy else ImuErrors()
    w = TlogWriter(path)
    cfg = SimConfig(scenario=scenario, seed=11, imu_rate=rate, imu_errors=errors)
    for t, raw in Simulator(cfg).frames(300.0):
        w.write(EPOCH0 + t, raw)
    w.close()
    return path


def white_noise_floor(errors: ImuErrors, rate: float) -> float:
    """deg: the RMS tilt error per axis that the IMU's white noise alone leaves to the best
    linear estimator (steady-state Kalman filter), whatever its gains.

    Per axis the tilt error integrates the gyro's white noise (PSD ``q = sigma_g^2 dt``,
    rad^2/s) and every tilt reference (the accelerometer, or its integral matched against
    the GPS velocity: the same white noise, integrated) measures it with PSD
    ``r = (sigma_a / g)^2 dt`` (rad^2 s). The continuous Riccati equation ``0 = q - P^2/r``
    gives ``P = sqrt(q r)``. The motor tone is left out: a sinusoid can be filtered out."""
    dt = 1.0 / rate
    q = (math.hypot(errors.gyro_noise, errors.gyro_vibration) ** 2) * dt
    r = (math.hypot(errors.accel_noise, errors.vibration) / 9.80665) ** 2 * dt
    return math.degrees(math.sqrt(math.sqrt(q * r)))


def vibration_goal(tmp: str) -> None:
    """Heavy against calm at 200 Hz (same scenario and seed), settled roll/pitch, against
    the goal (<= 1.5x calm) and the white-noise floor (no linear estimator's heavy RMS is
    below it, whatever its gains)."""
    floor = white_noise_floor(ImuErrors.heavy_vibration(), 200.0)
    print(f"heavy vibration against calm, 200 Hz, settled; white-noise floor {floor:.2f} deg")
    for scenario in ("square", "fixed-wing"):
        out = []
        for h in (False, True):
            p = write_sim(os.path.join(tmp, f"{scenario}-200-{h}.tlog"), scenario, 200.0, h)
            s = analyze(p, progress=False)["vehicles"][0]["attitude"]["vs_truth"]["settled"]
            out.append((s["roll_rms_deg"], s["pitch_rms_deg"]))
        (cr, cp), (hr, hp) = out
        # what calm error and the floor add up to, if independent
        br, bp = math.hypot(cr, floor), math.hypot(cp, floor)
        print(
            f"  {scenario:<11} calm {cr:.2f}/{cp:.2f}  heavy {hr:.2f}/{hp:.2f}"
            f"  ratio {hr / cr:.2f}/{hp / cp:.2f}  goal 1.5x: {1.5 * cr:.2f}/{1.5 * cp:.2f}"
            f"  against sqrt(calm^2 + floor^2) {hr / br:.2f}/{hp / bp:.2f}"
        )
        for axis, h, c in (("roll", hr, cr), ("pitch", hp, cp)):
            record(f"heavy vibration / calm, {scenario} {axis} (accuracy)", h / c, "x",
                   goal="<= 1.5x")  # fmt: skip


def _columns(pipe) -> dict:
    rows = np.array(
        [[np.nan if v is None else v for v in r] for r in series_rows(pipe.series)], float
    )
    return {n: rows[:, i] for i, n in enumerate(SERIES_COLUMNS)}


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def outage_goal(tmp: str) -> None:
    """A 60 s GPS outage from 120 s of the 5-minute flights (50 Hz): the worst tilt error
    inside it (ours against truth, the hypot of roll and pitch), the divergence alerts,
    and the floor the simulator's own gyro bias walk sets for any estimator that has
    nothing but the gyro: ``sigma_w sqrt(T^3 / 3)`` per axis after ``T`` s."""
    drift = ImuErrors().gyro_drift
    floor = math.degrees(drift * math.sqrt(60.0**3 / 3.0))
    print(
        f"a 60 s GPS outage at 120 s, 50 Hz; the gyro bias walk alone: {floor:.2f} deg 1-sigma per axis at its end"
    )
    for scenario in ("square", "fixed-wing"):
        p = os.path.join(tmp, f"{scenario}.tlog")
        # the fixed wing's airspeed turn off the up reference, and without it (use_airspeed)
        variants = ["eskf", COMPLEMENTARY] + (
            ["eskf, no airspeed"] if scenario == "fixed-wing" else []
        )
        for est in variants:
            st = PipelineSettings(estimator=est.split(",")[0], gps_outage=(120.0, 60.0))
            st.filter.use_airspeed = est != "eskf, no airspeed"
            r = analyze(p, progress=False, settings=st, keep_pipelines=True)
            c = _columns(r["_pipelines"][1])
            t = c["t"]
            m = ~np.isnan(c["truth_roll"]) & ~np.isnan(c["own_roll"])
            # the simulator's vehicle time is its session time: both start at 0
            inside = m & (t >= 120.0) & (t <= 180.0)
            tilt = np.degrees(np.hypot(_wrap(c["own_roll"] - c["truth_roll"]),
                                       c["own_pitch"] - c["truth_pitch"]))  # fmt: skip
            alerts = [a for a in r["vehicles"][0]["alerts"] if a["axis"] in ("roll", "pitch")]
            print(f"  {scenario:<11} {est:<17} worst tilt {np.nanmax(tilt[inside]):5.2f} deg,"
                  f" RMS {np.sqrt(np.nanmean(tilt[inside] ** 2)):.2f}; divergence alerts {len(alerts)}")  # fmt: skip
            if est == "eskf":
                record(f"60 s GPS outage, {scenario}: worst tilt (accuracy)",
                       float(np.nanmax(tilt[inside])), "deg", goal="<= 2 deg")  # fmt: skip


def _coverage(path: str, settings: PipelineSettings | None = None) -> tuple[np.ndarray, int]:
    """Truth samples whose error is within our 2-sigma, per axis, and the samples."""
    c = _columns(analyze(path, progress=False, keep_pipelines=True,
                         settings=settings)["_pipelines"][1])  # fmt: skip
    have = ~np.isnan(c["truth_roll"]) & ~np.isnan(c["own_sigma_roll"])
    k = []
    for ax in ("roll", "pitch", "yaw"):
        err = _wrap(c[f"own_{ax}"][have] - c[f"truth_{ax}"][have])
        k.append(int(np.sum(np.abs(err) <= 2 * c[f"own_sigma_{ax}"][have])))
    return np.array(k, float), int(have.sum())


def coverage_goal(tmp: str) -> None:
    """The share of truth samples whose error is within our 2-sigma, per axis, over twelve
    flights (square and fixed-wing, seeds 1-6, 150 s), without the declination's term of
    the yaw sigma (the simulator's field is the model's): tests/test_accuracy.py asserts
    it. Then the SITL logs with truth, as the filter runs on them."""
    from mavkin.kinematics.error_state import ErrorStateSettings

    no_declination = PipelineSettings(filter=ErrorStateSettings(declination_sigma=0.0))
    inside = np.zeros(3)
    total = 0
    print("2-sigma coverage of our sigma (goal 90-98 %), roll pitch yaw, per flight and together")
    for scenario in ("square", "fixed-wing"):
        for seed in range(1, 7):
            p = os.path.join(tmp, f"cov-{scenario}-{seed}.tlog")
            w = TlogWriter(p)
            for t, raw in Simulator(SimConfig(scenario=scenario, seed=seed)).frames(150.0):
                w.write(EPOCH0 + t, raw)
            w.close()
            k, n = _coverage(p, no_declination)
            inside += k
            total += n
            share = 100.0 * k / n
            print(f"  {scenario:<11} seed {seed}: "
                  f"{share[0]:5.1f} {share[1]:5.1f} {share[2]:5.1f} %")  # fmt: skip
    share = 100.0 * inside / total
    print(f"  together ({total} samples): {share[0]:.1f} {share[1]:.1f} {share[2]:.1f} %")
    print("  ArduPilot SITL logs, the declination's term in:")
    for name in SITL_LOGS:
        path = os.path.join(DATA, name)
        if os.path.exists(path):
            k, n = _coverage(path)
            share = 100.0 * k / n
            print(f"  {name:<38} {share[0]:5.1f} {share[1]:5.1f} {share[2]:5.1f} %")


def alerts_goal(tmp: str, calm: list[str]) -> None:
    """Divergence alerts on flights without a fault (goal 0), and on the simulator's
    square (seed 4, 130 s) with each fault from 60 s, the first alert's delay (goal 5 s)."""
    print("alerts on flights without a fault (goal 0)")
    for p in calm + [os.path.join(DATA, n) for n in REAL_LOGS]:
        if not os.path.exists(p):
            continue
        v = analyze(p, progress=False)["vehicles"]
        if not v:
            continue
        kinds = [a["axis"] for a in v[0]["alerts"] if a["axis"] in ("roll", "pitch", "yaw")]
        print(f"  {os.path.basename(p):<52} divergence alerts {len(kinds)} {kinds or ''}")
    print("the first alert after each simulator fault at 60 s (goal within 5 s)")
    for kind in KINDS:
        seconds = 10.0 if kind == "imu-stuck" else 30.0
        p = os.path.join(tmp, f"fault-{kind}.tlog")
        w = TlogWriter(p)
        cfg = SimConfig(scenario="square", seed=4, faults=(parse_fault(f"{kind}@60:{seconds}"),))
        for t, raw in Simulator(cfg).frames(130.0):
            w.write(EPOCH0 + t, raw)
        w.close()
        for est in ("eskf", COMPLEMENTARY):
            st = PipelineSettings(estimator=est, alerts=AlertSettings())
            al = analyze(p, progress=False, settings=st)["vehicles"][0]["alerts"]
            first = min(al, key=lambda a: a["start_s"], default=None)
            said = (
                "none" if first is None else f"+{first['start_s'] - 60.0:.1f} s ({first['axis']})"
            )
            print(f"  {kind:<11} {est:<14} {len(al)} alerts, first {said}")


def real_logs() -> None:
    """Ours against the autopilot's EKF on the logs without truth: the autopilot's own log
    of the SITL square, and the real flights."""
    print("logs without truth: ours against the autopilot's EKF (ATTITUDE, ATT, vehicle_attitude)")
    print(f"  {'':<66}{'whole log':^21}   |{'settled':^21}")
    for name in REAL_LOGS:
        p = os.path.join(DATA, name)
        if not os.path.exists(p):
            continue
        for est in ("eskf", COMPLEMENTARY):
            st = PipelineSettings(estimator=est)
            a = analyze(p, progress=False, settings=st)["vehicles"][0]["attitude"]
            vs = a["vs_autopilot"]
            label = f"{name} ({est})"
            if vs is None or vs.get("roll_rms_deg") is None:
                print(f"  {label:<66}{a.get('reason') or 'no comparison'}")
                break
            print(f"  {label:<66}{_cells(vs)}   |{_cells(vs.get('settled'))}")


def main() -> None:
    print(f"{os.cpu_count()} cores; RMS against truth, deg: roll, pitch, yaw")
    tmp = tempfile.mkdtemp()
    cases = []
    for scenario in ("square", "fixed-wing"):
        p = write_sim(os.path.join(tmp, f"{scenario}.tlog"), scenario, 50.0, False)
        cases.append((f"simulator {scenario}, 5 min, RAW_IMU 50 Hz", p))
    for scenario in ("square", "fixed-wing"):
        p = write_sim(os.path.join(tmp, f"{scenario}-vibe.tlog"), scenario, 200.0, True)
        cases.append((f"simulator {scenario}, 5 min, 200 Hz, heavy vibration", p))
    for name in SITL_LOGS:
        p = os.path.join(DATA, name)
        if os.path.exists(p):
            cases.append((f"ArduPilot SITL {name}", p))
    for label, path in cases:
        r = analyze(path, progress=False)
        a = r["vehicles"][0]["attitude"]
        start = a["settled"]["start_s"]

        def both(s):
            return s, (s or {}).get("settled")

        print(f"{label} (settled from {start} s)")
        print(f"  {'':<30}{'whole log':^21}   |{'settled':^21}")
        row("mavkin error-state filter", *both(a["vs_truth"]))
        c = analyze(path, progress=False, settings=PipelineSettings(estimator=COMPLEMENTARY))
        row("mavkin complementary filter", *both(c["vehicles"][0]["attitude"]["vs_truth"]))
        row("autopilot EKF (ATTITUDE)", *both(a["autopilot_vs_truth"]))
        row("autopilot onboard DCM (AHRS2)", *both(a["onboard_dcm_vs_truth"]))
        imf = imufusion_errors(path, math.radians(a["declination_deg"]), start)
        row("imufusion (same samples)", *(imf or (None, None)))
        row("accelerometer tilt only", *both(a["accel_tilt_vs_truth"]))
    real_logs()
    vibration_goal(tmp)
    outage_goal(tmp)
    coverage_goal(tmp)
    alerts_goal(tmp, [p for _, p in cases[:2]] + [os.path.join(DATA, n) for n in SITL_LOGS[:2]])


if __name__ == "__main__":
    main()

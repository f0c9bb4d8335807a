"""Accuracy of mavkin's own attitude estimate and of imufusion on the same samples.

For the simulator's square and fixed-wing flights (5 minutes, RAW_IMU at 50 Hz)
and ArduPilot SITL's copter_guided_square.tlog (200 Hz RAW_IMU, SIMSTATE truth),
prints the RMS error against truth of: mavkin's complementary filter (the
service's pipeline), imufusion (x-io's C AHRS, magnetic heading turned by the
same declination), the autopilot's own ATTITUDE, and a plain accelerometer tilt.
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
from mavkin.events import ImuSample, Truth  # noqa: E402
from mavkin.ingest import Ingestor  # noqa: E402
from mavkin.sim import Simulator  # noqa: E402
from mavkin.sim.simulator import EPOCH0  # noqa: E402
from mavkin.sources.tlog import TlogSource, TlogWriter  # noqa: E402

SITL = os.path.join(os.path.dirname(_HERE), "..", "shared", "data", "copter_guided_square.tlog")


def imufusion_errors(path: str, declination: float) -> tuple | None:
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
    source = None
    errs = []
    c, s = math.cos(declination / 2), math.sin(declination / 2)
    for t_host, data in TlogSource(path).chunks():
        for ev in ing.feed(data, t_host):
            if isinstance(ev, ImuSample) and ev.sysid == 1:
                source = source or ev.source
                if ev.source != source:
                    continue
                dt = ev.t - t_prev if t_prev is not None else 0.0
                t_prev = ev.t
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
    e = np.array(errs)
    return tuple(np.sqrt((e**2).mean(axis=0)))


def row(label, s):
    if s is None:
        print(f"  {label:<34}{'n/a':>8}")
    elif isinstance(s, dict):
        print(
            f"  {label:<34}{s['roll_rms_deg']:>8.2f}{s['pitch_rms_deg']:>8.2f}{s['yaw_rms_deg']:>8.2f}"
        )
    else:
        print(f"  {label:<34}{s[0]:>8.2f}{s[1]:>8.2f}{s[2]:>8.2f}")


def main() -> None:
    tmp = tempfile.mkdtemp()
    cases = []
    for scenario in ("square", "fixed-wing"):
        path = os.path.join(tmp, f"{scenario}.tlog")
        w = TlogWriter(path)
        for t, raw in Simulator(scenario=scenario, seed=11, imu_rate=50.0).frames(300.0):
            w.write(EPOCH0 + t, raw)
        w.close()
        cases.append((f"simulator {scenario}, 5 min, RAW_IMU 50 Hz", path))
    if os.path.exists(SITL):
        cases.append(("ArduPilot SITL copter_guided_square.tlog", SITL))
    for label, path in cases:
        r = analyze(path, progress=False)
        a = r["vehicles"][0]["attitude"]
        print(f"{label}: RMS vs truth (deg)          roll   pitch     yaw")
        row("mavkin complementary filter", a["vs_truth"])
        row("imufusion (same samples)", imufusion_errors(path, math.radians(a["declination_deg"])))
        row("autopilot ATTITUDE", a["autopilot_vs_truth"])
        row("accelerometer tilt only", a["accel_tilt_vs_truth"])


if __name__ == "__main__":
    main()

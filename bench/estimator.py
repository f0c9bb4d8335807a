"""Per-sample cost of our estimators, next to imufusion (x-io's C AHRS) on the same samples.

All run on 60 s of the simulator's square flight at 200 Hz (gyro, accelerometer,
magnetometer); the same Python loop drives each, so the loop overhead is in every
figure. The error-state Kalman filter (mavkin's estimate; its kernel compiled from
``kinematics/eskf.py`` where built) with and without GPS velocity and position at 5 Hz,
and the same file run as Python; the complementary filter (``--estimator complementary``,
Python only). Also the four gyro-only propagators' cost (step and quaternions, as the
pipeline calls them), compiled against the Python reference on the same samples.
"""

from __future__ import annotations

import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

import numpy as np  # noqa: E402
from mavkin.kinematics import eskf  # noqa: E402
from mavkin.kinematics.complementary import (  # noqa: E402
    ComplementaryFilter,
    ComplementarySettings,
)
from mavkin.kinematics.error_state import ErrorStateFilter  # noqa: E402
from mavkin.kinematics.propagators import (  # noqa: E402
    COMPILED,
    CompiledGyroPropagators,
    GyroPropagators,
)
from mavkin.sim import Simulator  # noqa: E402

from bench._timing import median_time, record  # noqa: E402


def samples(seconds=60.0, rate=200.0):
    sim = Simulator(scenario="square", seed=1, imu_rate=rate)
    t = np.arange(0, seconds, 1 / rate)
    tr = sim.truth(t)
    from mavkin.sim.sensors import EARTH_FIELD_NED

    mag = np.einsum("nij,j->ni", tr["dcm"], EARTH_FIELD_NED)
    g, a, m, _ = sim._imu.measure(tr["gyro"], tr["accel"], mag, 1 / rate)
    return t, g, a, m


def main() -> None:
    t, g, a, m = samples()
    n = t.size
    rows = list(
        zip(
            t.tolist(),
            map(tuple, g.tolist()),
            map(tuple, a.tolist()),
            map(tuple, m.tolist()),
            strict=True,
        )
    )

    def ours(cls=ComplementaryFilter):
        f = cls()
        up = f.update
        for ti, gi, ai, mi in rows:
            up(ti, gi, ai, mi)

    vel = [tuple(v) for v in Simulator(scenario="square", seed=1).truth(t)["vel"].tolist()]

    def ours_gps(settings=None, cls=ComplementaryFilter):
        f = cls(settings)
        up = f.update
        for i, (ti, gi, ai, mi) in enumerate(rows):
            up(ti, gi, ai, mi, vel[i])
            if i % 40 == 0:
                f.gps_velocity(ti, vel[i])

    pos = [tuple(p) for p in Simulator(scenario="square", seed=1).truth(t)["pos"].tolist()]

    def eskf_run(gps: bool = True):
        f = ErrorStateFilter()
        up = f.update
        for i, (ti, gi, ai, mi) in enumerate(rows):
            up(ti, gi, ai, mi)
            if gps and i % 40 == 0:
                f.gps_velocity(ti, vel[i])
                f.gps_position(ti, pos[i])

    def propagators(cls=GyroPropagators):
        p = cls([1.0, 0.0, 0.0, 0.0])
        step, quats = p.step, p.quats
        for _, gi, _, _ in rows:
            step(gi[0], gi[1], gi[2], 0.005)
            quats()

    def empty_loop():
        for _row in rows:
            pass

    base = median_time(empty_loop, repeat=7)
    print(
        f"per-sample cost on {n:,} samples at 200 Hz (median of 7; loop overhead {base / n * 1e6:.2f} us included)"
    )
    t_e = median_time(eskf_run, repeat=7)
    t_e0 = median_time(lambda: eskf_run(False), repeat=7)
    kind = "kernel compiled" if eskf.COMPILED else "the Python: no kernel built"
    print(
        f"  mavkin error-state filter   : {t_e / n * 1e6:6.2f} us/sample with GPS at 5 Hz, "
        f"{t_e0 / n * 1e6:.2f} without ({kind})"
    )
    if eskf.COMPILED:
        eskf.COMPILED = False  # the same file as Python
        try:
            t_ep = median_time(eskf_run, repeat=3)
        finally:
            eskf.COMPILED = True
        print(f"    as Python (the same file)  : {t_ep / n * 1e6:6.2f} us/sample with GPS "
              f"({t_ep / t_e:.1f}x the compiled kernel's time)")  # fmt: skip
        record("the error-state filter per sample, compiled, with GPS", t_e / n * 1e6, "us",
               ratio=t_ep / t_e, baseline="the same file run as Python, same loop")  # fmt: skip
    t_ours = median_time(ours, repeat=7)
    print(f"  mavkin complementary filter : {t_ours / n * 1e6:6.2f} us/sample  (Python)")
    t_gps = median_time(ours_gps, repeat=7)
    print(f"    with GPS velocity at 5 Hz : {t_gps / n * 1e6:6.2f} us/sample")
    record("the complementary filter per sample (Python), with GPS", t_gps / n * 1e6, "us",
           ratio=t_gps / t_e, baseline="the error-state filter compiled, with GPS, same loop")  # fmt: skip
    # the accelerometer-bias estimate (kinematics/accelbias.py) is the difference
    t_nob = median_time(lambda: ours_gps(ComplementarySettings(accel_bias=False)), repeat=7)
    print(
        f"      without the accelerometer-bias estimate: {t_nob / n * 1e6:6.2f} us/sample "
        f"(the estimate: {(t_gps - t_nob) / n * 1e6:+.2f} us/sample, {t_gps / t_nob:.2f}x)"
    )
    try:
        import imufusion
    except ImportError:
        print("  imufusion not installed (pip install imufusion): no comparison")
        imufusion = None
    if imufusion is not None:
        g_deg = np.degrees(g)
        a_g = a / 9.80665  # imufusion: g units; with its NED convention, FRD specific force as is
        rows_f = list(zip(g_deg, a_g, m, strict=True))

        def theirs():
            ahrs = imufusion.Ahrs()
            st = imufusion.AhrsSettings()
            st.convention = imufusion.CONVENTION_NED
            ahrs.set_settings(st)
            ahrs.set_sample_period(0.005)
            upd = ahrs.update
            for gi, ai, mi in rows_f:
                upd(gi, ai, mi)

        t_f = median_time(theirs, repeat=7)
        print(
            f"  imufusion Ahrs.update (C)   : {t_f / n * 1e6:6.2f} us/sample  (ratio ours/imufusion {t_ours / t_f:.2f})"
        )
        print(f"    (ratio error-state filter without GPS / imufusion {t_e0 / t_f:.2f})")
    record("our filter per sample (error-state, no GPS)", t_e0 / n * 1e6, "us",
           ratio=None if imufusion is None else t_f / t_e0,
           baseline="imufusion Ahrs.update (C), same loop", goal="<= 6 us")  # fmt: skip
    record("the complementary filter per sample", t_ours / n * 1e6, "us",
           ratio=None if imufusion is None else t_f / t_ours,
           baseline="imufusion Ahrs.update (C), same loop")  # fmt: skip
    t_p = median_time(propagators, repeat=7)
    print(f"  four gyro-only propagators  : {t_p / n * 1e6:6.2f} us/sample (Python reference)")
    if COMPILED:
        t_c = median_time(lambda: propagators(CompiledGyroPropagators), repeat=7)
        print(f"    compiled (_propagators.c) : {t_c / n * 1e6:6.2f} us/sample")
        record("gyro-only propagators per sample, compiled", t_c / n * 1e6, "us",
               ratio=t_p / t_c, baseline="the Python reference, same loop")  # fmt: skip


if __name__ == "__main__":
    main()

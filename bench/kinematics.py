"""Benchmark of the kinematics library against scipy's Rotation, in the same run.

Prints, for 1,000,000 random rotations, each stage of the chain
Euler 3-2-1 -> quaternion -> DCM -> MRP -> Euler 3-2-1 timed against the
scipy equivalent, their ratio (scipy time / ours: above 1 means we are
faster) and the largest disagreement; then `propagate` on a 100,000-sample
gyro series and the per-call cost of one single-rotation conversion.
"""

from __future__ import annotations

import os
import sys

import numpy as np

# Run as `python bench/kinematics.py`: this file's folder must not shadow the package.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != _HERE]
sys.path.insert(0, os.path.dirname(_HERE))

import kinematics as k  # noqa: E402
from bench._timing import median_time, record  # noqa: E402

try:
    from scipy.spatial.transform import Rotation as R
except ImportError:  # pragma: no cover
    sys.exit("bench/kinematics.py needs scipy (pip install -e '.[dev]')")

N = int(os.environ.get("MAVKIN_BENCH_N", 1_000_000))


def main() -> None:
    rng = np.random.default_rng(0)
    euler = np.stack(
        [rng.uniform(-np.pi, np.pi, N), rng.uniform(-1.5, 1.5, N), rng.uniform(-np.pi, np.pi, N)],
        axis=-1,
    )  # (yaw, pitch, roll)

    q = k.euler_to_quat(euler, "321")
    c = k.quat_to_dcm(q)
    s = k.dcm_to_mrp(c)
    e_back = k.mrp_to_euler(s, "321")

    ours = [
        ("euler321 -> quat", lambda: k.euler_to_quat(euler, "321")),
        ("quat -> dcm", lambda: k.quat_to_dcm(q)),
        ("dcm -> mrp", lambda: k.dcm_to_mrp(c)),
        ("mrp -> euler321", lambda: k.mrp_to_euler(s, "321")),
    ]
    # scipy: active rotations, scalar-last quaternions, [NB] matrices; the
    # transposes and reorderings to our conventions are not timed.
    q_sp = np.roll(q, -1, axis=-1)
    c_sp = np.ascontiguousarray(np.swapaxes(c, -1, -2))
    theirs = [
        lambda: R.from_euler("ZYX", euler).as_quat(),
        lambda: R.from_quat(q_sp).as_matrix(),
        lambda: R.from_matrix(c_sp).as_mrp(),
        lambda: R.from_mrp(s).as_euler("ZYX"),
    ]
    # Agreement of each stage with scipy.
    ref_q = R.from_euler("ZYX", euler).as_quat()
    ref_q = np.concatenate([ref_q[:, 3:], ref_q[:, :3]], axis=1)
    agree = [
        np.minimum(np.abs(q - ref_q).max(-1), np.abs(q + ref_q).max(-1)).max(),
        np.abs(np.swapaxes(c, -1, -2) - R.from_quat(q_sp).as_matrix()).max(),
        np.abs(s - R.from_matrix(c_sp).as_mrp()).max(),
        np.abs(np.angle(np.exp(1j * (e_back - R.from_mrp(s).as_euler("ZYX"))))).max(),
    ]

    print(f"kinematics chain on {N:,} rotations (median of 5 runs each)")
    print(f"{'stage':<20}{'mavkin ms':>11}{'scipy ms':>11}{'ratio':>8}{'max diff':>11}")
    total_ours = total_theirs = 0.0
    for (name, fn), ref, d in zip(ours, theirs, agree, strict=True):
        a = median_time(fn, repeat=5)
        b = median_time(ref, repeat=5)
        total_ours += a
        total_theirs += b
        print(f"{name:<20}{a * 1e3:>11.1f}{b * 1e3:>11.1f}{b / a:>7.2f}x{d:>11.1e}")
    print(
        f"{'chain':<20}{total_ours * 1e3:>11.1f}{total_theirs * 1e3:>11.1f}"
        f"{total_theirs / total_ours:>7.2f}x"
    )
    record("kinematics chain, 1M rotations", total_ours * 1e3, "ms",
           ratio=total_theirs / total_ours, baseline="scipy Rotation")  # fmt: skip
    rt = np.abs(np.angle(np.exp(1j * (e_back - euler)))).max()
    print(f"round trip euler -> ... -> euler: max error {rt:.1e} rad")

    # propagate on a 100,000-sample gyro series
    n = 100_000
    gyro = rng.normal(0, 0.5, size=(n, 3))
    t = np.arange(n) / 200.0
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    print()
    for rep, init in (("quat", q0), ("mrp", np.zeros(3)), ("dcm", np.eye(3))):
        tp = median_time(lambda rep=rep, init=init: k.propagate(gyro, t, init, rep), repeat=7)
        print(f"propagate {n:,} samples ({rep:<4}): {tp * 1e3:7.1f} ms")
        if rep == "quat":
            tq = tp
    # A Python loop of per-sample quaternion steps, the baseline the scan replaces.
    m = 10_000

    def loop():
        qq = q0
        inc = k.rotation_increments(gyro[: m + 1], t[: m + 1])
        for i in range(m):
            qq = k.quat_multiply(qq, k.quat_exp(inc[i]))

    tl = median_time(loop, repeat=3) * n / m
    print(f"python loop of numpy quat steps, scaled to {n:,}: {tl * 1e3:7.1f} ms")
    record("propagate 100k samples (quat)", tq * 1e3, "ms", ratio=tl / tq,
           baseline="a Python loop of numpy quaternion steps")  # fmt: skip

    # per-call cost of one single-rotation conversion
    one_e = euler[0]
    one_c = c[0]
    reps = 20_000
    for name, fn in (
        ("euler_to_dcm(1)", lambda: k.euler_to_dcm(one_e, "321")),
        ("dcm_to_quat(1)", lambda: k.dcm_to_quat(one_c)),
        ("scipy from_euler(1)", lambda: R.from_euler("ZYX", one_e).as_matrix()),
    ):
        tc = median_time(lambda fn=fn: [fn() for _ in range(reps)], repeat=3) / reps
        print(f"per call {name:<22}: {tc * 1e6:6.1f} us")


if __name__ == "__main__":
    main()

"""The per-sample conversions of mavkin.kinematics.scalar: the module as Python and the
same file compiled by Cython (``_scalar``) against scipy's Rotation, and the compiled
against the Python to the bit, with the same errors, on any floats."""

from __future__ import annotations

import math
import random
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mavkin.kinematics import scalar
from scipy.spatial.transform import Rotation, Slerp

from .conftest import assert_built_on_ci, skip_without_kernel

C = scalar._scalar
PAIRS = [
    (scalar.py_quat_to_attitude, getattr(C, "quat_to_attitude", None)),
    (scalar.py_attitude_to_quat, getattr(C, "attitude_to_quat", None)),
    (scalar.py_nlerp, getattr(C, "nlerp", None)),
]
IMPLS = ["python"] + (["c"] if C is not None else [])


def _impl(i: int, which: str):
    return PAIRS[i][0] if which == "python" else PAIRS[i][1]


def _outcome(fn, *args):
    """The result's exact bits (-0.0 included), or the error's type. A NaN is only a NaN:
    which of two NaN operands an IEEE operation passes on is not fixed (the compiler may
    swap a product's operands), so neither is its sign."""
    try:
        return [b"NaN" if math.isnan(v) else struct.pack("<d", v) for v in fn(*args)]
    except Exception as e:  # noqa: BLE001 (the type is what is compared)
        return type(e)


def _unit(rng: random.Random) -> list[float]:
    q = [rng.gauss(0, 1) for _ in range(4)]
    n = math.sqrt(sum(v * v for v in q))
    return [v / n for v in q]


def _scipy(q) -> Rotation:
    return Rotation.from_quat([q[1], q[2], q[3], q[0]])  # scipy: scalar last


@pytest.mark.parametrize("which", IMPLS)
def test_attitude_round_trip_is_scipys_zyx(which):
    to_att, to_q = _impl(0, which), _impl(1, which)
    rng = random.Random(3)
    for _ in range(300):
        q = _unit(rng)
        yaw, pitch, roll = _scipy(q).as_euler("ZYX")
        assert to_att(*q) == pytest.approx((roll, pitch, yaw), abs=1e-9)
        # the canonical quaternion (w >= 0) of the same rotation
        qc = to_q(roll, pitch, yaw)
        s = 1.0 if q[0] >= 0 else -1.0
        assert qc == pytest.approx([s * v for v in q], abs=1e-9) and qc[0] >= 0
    # pitch at +-90 deg: rounding can put sin(pitch) past 1; the angle is clamped
    q = [math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0]
    assert to_att(*q)[1] == pytest.approx(math.pi / 2)
    assert to_att(*[-v for v in q])[1] == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("which", IMPLS)
def test_nlerp_ends_and_middle_are_scipys_slerp_the_shortest_way(which):
    nlerp = _impl(2, which)
    rng = random.Random(4)
    for _ in range(200):
        q0, q1 = _unit(rng), _unit(rng)
        slerp = Slerp([0.0, 1.0], Rotation.concatenate([_scipy(q0), _scipy(q1)]))
        for a in (0.0, 0.5, 1.0):  # nlerp's path is slerp's; only its pace differs
            got = _scipy(nlerp(q0, q1, a))
            assert (got.inv() * slerp([a])[0]).magnitude() < 1e-9
        # the shortest way: -q1 is the same rotation, and gives the same quaternion
        assert nlerp(q0, [-v for v in q1], 0.3) == pytest.approx(nlerp(q0, q1, 0.3), abs=1e-12)
        assert sum(v * v for v in nlerp(q0, q1, rng.random())) == pytest.approx(1.0)


@skip_without_kernel(scalar.COMPILED)
def test_the_c_gives_the_references_bits_on_random_and_special_inputs():
    rng = random.Random(5)
    special = [0.0, -0.0, 1.0, -1.0, 1e-300, 1e300, math.inf, -math.inf, math.nan]
    for n in range(3000):
        pick = (lambda: rng.choice(special)) if n % 3 == 0 else (lambda: rng.gauss(0, 2))
        q, e = [pick() for _ in range(4)], [pick() for _ in range(3)]
        q1, a = [pick() for _ in range(4)], rng.choice([0.0, 0.5, 1.0, rng.random(), pick()])
        for i, args in ((0, q), (1, e), (2, (q, q1, a))):
            ref, c = PAIRS[i]
            assert _outcome(ref, *args) == _outcome(c, *args), (ref.__name__, args)
    # gimbal lock reached by rounding, and a zero interpolation (0/0 in the reference)
    q = [math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0]
    assert _outcome(C.quat_to_attitude, *q) == _outcome(scalar.py_quat_to_attitude, *q)
    z = [0.0] * 4
    assert _outcome(C.nlerp, z, z, 0.5) is ZeroDivisionError
    assert _outcome(scalar.py_nlerp, z, z, 0.5) is ZeroDivisionError
    assert _outcome(C.attitude_to_quat, math.inf, 0, 0) is ValueError


@skip_without_kernel(scalar.COMPILED)
@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=12, max_size=12))
def test_any_floats_give_the_same_bits_or_the_same_error(v):
    for i, args in ((0, v[:4]), (1, v[4:7]), (2, (v[:4], v[4:8], v[8]))):
        ref, c = PAIRS[i]
        assert _outcome(ref, *args) == _outcome(c, *args)


@skip_without_kernel(scalar.COMPILED)
def test_the_c_takes_what_the_reference_takes():
    q = (0.5, 0.5, 0.5, 0.5)
    assert C.quat_to_attitude(*np.array(q)) == scalar.py_quat_to_attitude(*np.array(q))
    assert C.nlerp(np.array(q), list(q), 1) == scalar.py_nlerp(np.array(q), list(q), 1)
    assert C.attitude_to_quat(0, 1, 2) == scalar.py_attitude_to_quat(0, 1, 2)
    assert type(C.quat_to_attitude(*q)) is tuple and type(C.attitude_to_quat(0, 0, 0)) is list
    for i, args in ((0, (1.0, 0.0, 0.0)), (2, (q, q[:3], 0.5)), (1, ("0", 0.0, 0.0))):
        ref, c = PAIRS[i]
        assert isinstance(_outcome(ref, *args), type) and _outcome(ref, *args) == _outcome(c, *args)


def test_the_module_binds_the_c_where_built():
    if scalar.COMPILED:
        assert scalar.quat_to_attitude is C.quat_to_attitude and scalar.nlerp is C.nlerp
    else:
        assert scalar.quat_to_attitude is scalar.py_quat_to_attitude


def test_the_c_is_built_on_ci():
    assert_built_on_ci(C is not None, "kinematics/scalar.py (Cython)")


@skip_without_kernel(scalar.COMPILED)
def test_analyze_with_every_kernel_says_what_every_reference_says(tmp_path):
    """The whole analysis with the C kernels and with ``MAVKIN_PURE_PYTHON=1`` (every
    reference, these conversions among them, which are bound at import): the same JSON."""
    import json
    import os
    import subprocess
    import sys

    from .conftest import write_sim_tlog

    path = write_sim_tlog(tmp_path / "a.tlog", 60.0, scenario="aerobatic", seed=5)
    out = []
    for pure in ("0", "1"):
        env = {**os.environ, "MAVKIN_PURE_PYTHON": pure}
        r = subprocess.run(
            [sys.executable, "-m", "mavkin", "analyze", "--json", "--no-progress", "--jobs", "1",
             path],
            capture_output=True, text=True, env=env, timeout=120, check=True,
        )  # fmt: skip
        report = json.loads(r.stdout)
        report.pop("timing")
        out.append(report)
    assert out[0]["vehicles"][0]["attitude"]["vs_truth"] is not None
    assert out[0] == out[1]


@skip_without_kernel(scalar.COMPILED)
@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=7, max_size=7))
def test_the_rotations_give_the_same_bits_or_the_same_error(v):
    q, vec = v[:4], v[4:7]
    for py, c, args in (
        (scalar.py_body_to_nav, C.body_to_nav, (q, vec)),
        (scalar.py_nav_to_body, C.nav_to_body, (q, vec)),
    ):
        assert _outcome(py, *args) == _outcome(c, *args)

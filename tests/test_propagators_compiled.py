"""The gyro-only propagators compiled by Cython (``_propagators``) against the same file
run as Python, step for step; and that file runs as Python without Cython installed."""

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mavkin.commands.analyze import analyze
from mavkin.kinematics import propagators
from mavkin.kinematics.propagators import (
    COMPILED,
    CompiledGyroPropagators,
    GyroPropagators,
    gyro_propagators,
    quaternion_propagator,
)
from mavkin.vehicle.pipeline import VehiclePipeline

from tests.conftest import assert_built_on_ci, skip_without_kernel, write_sim_tlog

needs_kernel = skip_without_kernel(COMPILED)


def _step_outcome(cls, q, w, dt):
    """The quaternion after one step, or the error raised."""
    try:
        p = cls(q)
        p.step(*w, dt)
        return [v if v == v else "nan" for v in p.q]
    except ValueError as e:
        return ("ValueError", str(e))
    except ZeroDivisionError:  # a zero quaternion (Cython words it otherwise)
        return "ZeroDivisionError"


@needs_kernel
@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=8, max_size=8))
def test_the_quaternion_step_gives_the_same_bits_or_the_same_error(v):
    """Any floats, infinite rates among them (Python's cos raises, C's gives NaN: the step
    raises as Python does, compiled too)."""
    q, w, dt = v[:4], v[4:7], v[7]
    py = _step_outcome(propagators.QuaternionPropagator, q, w, dt)
    assert py == _step_outcome(propagators._twin.QuaternionPropagator, q, w, dt)


def test_an_infinite_rate_is_a_domain_error():
    with pytest.raises(ValueError, match="math domain error"):
        propagators.QuaternionPropagator([1.0, 0.0, 0.0, 0.0]).step(math.inf, 0.0, 0.0, 0.01)


def test_the_quaternion_propagator_handed_out_is_the_compiled_one_where_built():
    """What leads our attitude every IMU sample (``ImuSelector.lead``): the Python
    class there is 4x the time of the compiled one."""
    want = propagators._twin.QuaternionPropagator if COMPILED else propagators.QuaternionPropagator
    assert type(quaternion_propagator([1.0, 0.0, 0.0, 0.0])) is want


def test_ci_runs_the_compiled_kernel():
    assert_built_on_ci(COMPILED, "kinematics/propagators.py (Cython)")


def _state(p):
    e = p.euler
    return (
        list(p.quaternion.q), list(p.dcm.c), list(p.mrp.s), p.mrp.switches,
        e.singular, e.singular_events, e.reinits, e.roll, e.pitch, e.yaw,
    )  # fmt: skip


def _flat(x):
    for v in x:
        if isinstance(v, list):
            yield from v
        else:
            yield v


def _assert_same(a, b, where):
    fa, fb = list(_flat(a)), list(_flat(b))
    assert len(fa) == len(fb)
    for u, v in zip(fa, fb, strict=True):
        # the same operations in the same order, no fused multiply-adds, the same libm:
        # the same bits (a difference of one rounding fails this)
        assert u == v, where


@needs_kernel
@pytest.mark.parametrize("seed", range(6))
def test_the_kernel_follows_the_reference_through_flips_singularities_and_bad_intervals(seed):
    rng = random.Random(seed)
    q0 = [rng.gauss(0, 1) for _ in range(4)]
    n = math.sqrt(sum(v * v for v in q0))
    q0 = [v / n for v in q0]  # any sign: the MRP seed takes the short way
    ref, ker = GyroPropagators(q0), CompiledGyroPropagators(q0)
    _assert_same(_state(ref), _state(ker), "seed")
    for i in range(6000):
        if i % 1500 < 300:  # pitch up hard: the Euler set stops and restarts, the MRP flips
            g = (rng.gauss(0, 0.1), 3.0 + rng.gauss(0, 0.1), rng.gauss(0, 0.1))
        else:
            g = (rng.gauss(0, 1.0), rng.gauss(0, 1.0), rng.gauss(0, 1.0))
        dt = rng.choice((0.005, 0.02, 0.0, -0.01, 0.3))  # repeats, steps back, a gap
        ref.step(*g, dt)
        ker.step(*g, dt)
        if i % 7 == 0:
            qa, qb = ref.quats(), ker.quats()
            assert qa.keys() == qb.keys()
            for name in qa:
                assert (qa[name] is None) == (qb[name] is None), (i, name)
                if qa[name] is not None:
                    _assert_same(qa[name], qb[name], (i, name))
        if i % 5 == 0:  # the row: the same bits, NaN where the dict has None
            ra, rb = ref.row(), ker.row()
            assert type(ra) is type(rb) is tuple and len(rb) == 16
            assert [math.isnan(v) for v in ra] == [math.isnan(v) for v in rb], i
            _assert_same([v for v in ra if v == v], [v for v in rb if v == v], i)
        _assert_same(_state(ref), _state(ker), i)
    assert ref.mrp.switches > 0 and ref.euler.singular_events > 0 and ref.euler.reinits > 0


@pytest.mark.parametrize("cls", [GyroPropagators, CompiledGyroPropagators])
def test_the_row_is_quats_flattened_in_the_order_the_scores_gather(cls):
    from mavkin.vehicle.truth import PROPAGATORS

    if cls is CompiledGyroPropagators and not COMPILED:
        pytest.skip("mavkin was installed without a C compiler")
    p = cls([math.cos(0.3), 0.0, math.sin(0.3), 0.0])  # pitched up 34 deg
    for _ in range(31):  # on past the Euler set's stop at 85 deg: its quaternion is None
        p.step(0.0, 3.0, 0.0, 0.01)
    q, row = p.quats(), p.row()
    assert tuple(q) == PROPAGATORS and q["euler321"] is None and q["quat"] is not None
    for i, name in enumerate(PROPAGATORS):
        got = row[4 * i : 4 * i + 4]
        if q[name] is None:
            assert all(math.isnan(v) for v in got)
        else:
            assert list(got) == q[name]
    assert p.row() is row  # the same until the next step
    p.step(0.0, 3.0, 0.0, 0.01)
    assert p.row() is not row and p.row() != row[:4]


@needs_kernel
def test_quats_is_the_same_object_until_the_next_step_and_reset_reseeds():
    ker = CompiledGyroPropagators([1.0, 0.0, 0.0, 0.0])
    ker.step(0.1, 0.0, 0.0, 0.0)
    ker.step(0.1, 0.0, 0.0, 0.02)
    a = ker.quats()
    assert ker.quats() is a
    ker.step(0.1, 0.0, 0.0, 0.0)  # no interval: nothing moved
    assert ker.quats() is a
    ker.step(0.1, 0.0, 0.0, 0.02)
    assert ker.quats() is not a and ker.quats()["quat"] != a["quat"]
    ker.reset([0.0, 1.0, 0.0, 0.0])
    assert ker.quats()["quat"] == [0.0, 1.0, 0.0, 0.0] and ker.mrp.switches == 0
    with pytest.raises(ValueError):
        CompiledGyroPropagators([1.0, 0.0, 0.0])
    with pytest.raises(TypeError):
        ker.step(1.0, 2.0, 3.0)


@needs_kernel
def test_the_pipeline_runs_the_kernel_and_analyze_says_the_same_with_the_reference(
    tmp_path, monkeypatch
):
    path = write_sim_tlog(tmp_path / "a.tlog", 90.0, scenario="aerobatic", seed=2)
    compiled = analyze(path, progress=False, keep_pipelines=True)
    pipe: VehiclePipeline = compiled["_pipelines"][1]
    assert isinstance(pipe.props, CompiledGyroPropagators)
    monkeypatch.setattr(propagators, "COMPILED", False)
    assert isinstance(gyro_propagators([1.0, 0.0, 0.0, 0.0]), GyroPropagators)
    reference = analyze(path, progress=False)
    for r in (compiled, reference):
        r.pop("timing", None)
        r.pop("_pipelines", None)
    # loops and rolls through pitch 90 deg: the Euler propagator stops and restarts
    att = compiled["vehicles"][0]["attitude"]
    assert att["euler321_singular_events"] >= 2 and att["gyro_only"]["euler321"]["vs_truth"]
    assert compiled == reference


def test_the_module_runs_as_python_without_cython_installed():
    """pip builds in an environment of its own: where it found no compiler, Cython is not
    installed beside mavkin and the kernels' ``cython`` is mavkin's own stand-in (the
    propagators, the conversions, the dead reckoning and the bias filter's arithmetic)."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['cython'] = None\n"
        "from mavkin.kinematics import propagators as p, scalar\n"
        "assert p.cython.__name__ == 'mavkin.kinematics._cython' and not p.cython.compiled\n"
        "g = p.GyroPropagators([1.0, 0.0, 0.0, 0.0])\n"
        "for _ in range(55): g.step(0.0, 3.0, 0.0, 0.01)\n"
        "assert g.euler.singular and g.quats()['euler321'] is None and len(g.row()) == 16\n"
        "print(scalar.py_quat_to_attitude(*g.quats()['quat']))\n"
        "from mavkin.kinematics import accelbias_kf as kf, navigation as nav\n"
        "s = nav.StrapdownNavigator(); s.start((0, 0, 0), (0, 0, 0), 0.0)\n"
        "s.step(0.1, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -9.80665)); assert s.p == [0, 0, 0]\n"
        "P = [1.0 if i % 10 == 0 else 0.0 for i in range(81)]\n"
        "kf.py_propagate([0.0] * 9, P, [0.0] * 9, (0.0,) * 3, 1e-6, 0.0, 0.0)\n"
        "assert P[0] == 1.0 + 1e-6\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr

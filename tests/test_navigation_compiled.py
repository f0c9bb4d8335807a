"""The per-sample dead reckoning (mavkin.kinematics.navigation): the module as Python
against the batch formulas with scipy's rotations, and the same file compiled by Cython
(``_navigation``) against the Python, to the bit, over random runs with every branch."""

from __future__ import annotations

import math
import random
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mavkin import kinematics as k
from mavkin.kinematics import navigation as nav
from scipy.spatial.transform import Rotation

from .conftest import assert_built_on_ci, skip_without_kernel

SETTINGS = nav.StrapdownSettings(k_pos=0.25, k_vel=0.35, k_pos_vel=0.12, k_bias=0.003)


def _unit(rng: random.Random) -> tuple[float, float, float, float]:
    q = [rng.gauss(0, 1) for _ in range(4)]
    n = math.sqrt(sum(v * v for v in q))
    return tuple(v / n for v in q)


def _strap_state(s) -> tuple:
    return (list(s.p), list(s.v), list(s.bias), s.t, s.started)


def _run_strapdown(rng: random.Random, both: list) -> Iterator[list]:
    """One random flight through every strapdown in ``both``, their states compared (by
    the caller) after each call: steps of every kind of interval, fixes with and without
    velocity, a fix before the start."""
    t = rng.uniform(0, 100)
    if rng.random() < 0.3:  # corrected before started: the fix starts it
        v = rng.choice([None, (rng.gauss(0, 3), rng.gauss(0, 3), rng.gauss(0, 1))])
        p = (rng.gauss(0, 50), rng.gauss(0, 50), rng.gauss(0, 5))
        yield [s.correct(p, v, 0.0) for s in both]
    else:
        p, v = (rng.gauss(0, 50),) * 3, (rng.gauss(0, 3), 0.5, -0.2)
        yield [s.start(p, v, t) for s in both]
    for _ in range(300):
        r = rng.random()
        if r < 0.05:
            dt = rng.choice([0.0, -0.01, SETTINGS.max_dt, SETTINGS.max_dt * 1.01, 3.0])
        else:
            dt = rng.uniform(0.001, 0.05)
        t += dt
        q = _unit(rng)
        f = (rng.gauss(0, 2), rng.gauss(0, 2), rng.gauss(-9.8, 2))
        yield [s.step(t, q, f) for s in both]
        if rng.random() < 0.05:
            p = (rng.gauss(0, 50), rng.gauss(0, 50), rng.gauss(0, 5))
            v = rng.choice([None, (rng.gauss(0, 3), rng.gauss(0, 3), rng.gauss(0, 1))])
            yield [s.correct(p, v, dt) for s in both]
        elif rng.random() < 0.02:  # started again: the next step has no previous acceleration
            p, v = (rng.gauss(0, 50), 0.0, 1.0), (rng.gauss(0, 3), 0.0, 0.0)
            t0 = t + rng.uniform(-0.01, 0.01)
            yield [s.start(p, v, t0) for s in both]


@skip_without_kernel(nav.COMPILED)
@pytest.mark.parametrize("seed", range(30))
def test_the_c_strapdown_gives_the_references_bits(seed):
    rng = random.Random(seed)
    ref, c = nav.StrapdownNavigator(SETTINGS), nav._Strapdown(SETTINGS)
    assert _strap_state(ref) == _strap_state(c)  # not started, no time
    for _ in _run_strapdown(rng, [ref, c]):
        assert _strap_state(ref) == _strap_state(c)
    assert c.started and c.settings is SETTINGS


@skip_without_kernel(nav.COMPILED)
@pytest.mark.parametrize("seed", range(30))
def test_the_c_planar_gives_the_references_bits(seed):
    rng = random.Random(1000 + seed)
    ref, c = nav.PlanarDeadReckoner(), nav._Planar()
    t = rng.uniform(0, 50)
    for impl in (ref, c):
        impl.step(t, 0.1, 3.0)  # not started: nothing
        assert (impl.x, impl.y, impl.t, impl.started) == (0.0, 0.0, None, False)
    for i in range(400):
        if i == 0 or rng.random() < 0.02:
            n, e = rng.gauss(0, 100), rng.gauss(0, 100)
            ref.restart(n, e, t)
            c.restart(n, e, t)
        dt = rng.choice([0.0, -0.02, 5.0, 5.01]) if rng.random() < 0.05 else rng.uniform(0, 0.2)
        t += dt
        # rates from none (the short-arc branch) to fast turns; lateral speed sometimes
        rate = rng.choice([0.0, 1e-9, rng.gauss(0, 0.02), rng.gauss(0, 1.5)])
        args = (t, rng.uniform(-math.pi, math.pi), rng.uniform(0, 30))
        if rng.random() < 0.5:
            args += (rng.gauss(0, 2), rate)
        ref.step(*args)
        c.step(*args)
        assert (ref.x, ref.y, ref.t, ref.started) == (c.x, c.y, c.t, c.started)


@skip_without_kernel(nav.COMPILED)
@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4).filter(
        lambda q: sum(v * v for v in q) > 1e-6
    ),
    st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
    st.floats(-1.0, 1.0),
    st.floats(-10.0, 10.0),
    st.floats(-100.0, 100.0),
)
def test_one_step_of_any_inputs_is_the_same_in_both(q, f, dt, heading, rate):
    # not normalised on purpose: the step takes q as given
    ref, c = nav.StrapdownNavigator(SETTINGS), nav._Strapdown(SETTINGS)
    for s in (ref, c):
        s.start((1.0, 2.0, 3.0), (0.5, -0.5, 0.1), 10.0)
        s.step(10.0 + abs(dt) / 2, q, f)
        s.step(10.0 + dt, q, f)
    assert _strap_state(ref) == _strap_state(c)
    pr, pc = nav.PlanarDeadReckoner(), nav._Planar()
    for p in (pr, pc):
        p.restart(0.0, 0.0, 10.0)
        p.step(10.0 + dt, heading, 7.0, 0.5, rate)
    assert (pr.x, pr.y, pr.t) == (pc.x, pc.y, pc.t)


def test_the_reference_strapdown_is_the_batch_integration_with_scipys_rotations():
    """With no fix and no bias, the per-sample strapdown is ``kinematics.strapdown`` (the
    trapezoidal batch), here with each [BN] from scipy, not from the step's own formula."""
    rng = random.Random(5)
    n = 400
    t = np.cumsum([0.0] + [rng.uniform(0.005, 0.03) for _ in range(n - 1)])
    qs = np.array([_unit(rng) for _ in range(n)])
    f = np.array([[rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(-9.8, 1)] for _ in range(n)])
    # scipy's quaternions are scalar last; as_matrix() is [NB]; [BN] its transpose
    dcm_bn = Rotation.from_quat(qs[:, [1, 2, 3, 0]]).as_matrix().transpose(0, 2, 1)
    p0, v0 = (10.0, -5.0, 2.0), (1.0, 0.5, 0.0)
    p, v = k.strapdown(t, f, dcm_bn, p0=p0, v0=v0)
    impls = [nav.StrapdownNavigator()] + ([nav._Strapdown(nav.StrapdownSettings())]
                                          if nav._Strapdown else [])  # fmt: skip
    for s in impls:
        s.start(p0, v0, t[0])
        s.step(t[0], tuple(qs[0]), tuple(f[0]))  # the acceleration at the start
        for i in range(1, n):
            s.step(t[i], tuple(qs[i]), tuple(f[i]))
        assert s.p == pytest.approx(p[-1].tolist(), rel=1e-9, abs=1e-9)
        assert s.v == pytest.approx(v[-1].tolist(), rel=1e-9, abs=1e-9)


def test_the_reference_planar_is_the_exact_arc_from_the_start_of_step_heading():
    """A constant turn: each step ends on the circle whose closed form is in
    test_deadreckoning (the heading given is the one at the end of the step)."""
    u, r, dt = 5.0, 0.2, 0.05
    impls = [nav.PlanarDeadReckoner()] + ([nav._Planar()] if nav._Planar else [])
    for p in impls:
        p.restart(0.0, 0.0, 0.0)
        for i in range(1, 201):
            p.step(i * dt, r * i * dt, u, 0.0, r)
        tt = 200 * dt
        assert p.x == pytest.approx(u / r * math.sin(r * tt), abs=1e-9)
        assert p.y == pytest.approx(u / r * (1 - math.cos(r * tt)), abs=1e-9)


def test_a_fix_corrects_position_velocity_and_bias_by_the_gains():
    """The correction's arithmetic, written out from the settings' meanings."""
    s0 = nav.StrapdownSettings(k_pos=0.5, k_vel=0.25, k_pos_vel=0.1, k_bias=0.01)
    impls = [nav.StrapdownNavigator(s0)] + ([nav._Strapdown(s0)] if nav._Strapdown else [])
    for s in impls:
        s.start((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.0)
        s.correct((4.0, -2.0, 0.0), (3.0, 0.0, 0.0), 1.0)
        assert s.p == [2.0, -1.0, 0.0]  # half the position error
        # 0.1 of the position error into v, then a quarter of what is left to the fix's v
        assert s.v == pytest.approx([1.4 + 0.25 * (3.0 - 1.4), -0.2 + 0.25 * 0.2, 0.0])
        assert s.bias == pytest.approx([-0.04, 0.02, 0.0])
        v0 = s.v[0]
        s.correct((4.0, -1.0, 0.0), None, 1.0)  # no velocity: only the position's part
        assert s.p[0] == 3.0 and s.v[0] == pytest.approx(v0 + 0.2)
        assert s.bias[0] == pytest.approx(-0.06)


@skip_without_kernel(nav.COMPILED)
def test_compiled_they_refuse_what_the_python_refuses_and_change_nothing():
    bad = (
        ("start", ((0.0, 0.0), (0.0, 0.0, 0.0), 0.0)),
        ("step", (0.1, None, (0.0, 0.0, -9.8))),
        ("step", (0.1, (1.0, 0.0, 0.0, 0.0), (0.0, -9.8))),
        ("step", ("now", (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -9.8))),
    )
    for name, args in bad:
        errors = []
        for cls in (nav.StrapdownNavigator, nav._Strapdown):
            s = cls(SETTINGS)
            s.start((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
            with pytest.raises((TypeError, IndexError, ValueError)) as err:
                getattr(s, name)(*args)
            errors.append(err.type)
            assert _strap_state(s) == ([0.0] * 3, [0.0] * 3, [0.0] * 3, 0.0, True)  # untouched
        assert errors[0] is errors[1], (name, errors)
    for cls in (nav.PlanarDeadReckoner, nav._Planar):
        with pytest.raises(TypeError):
            cls().step(1.0, 2.0)
        with pytest.raises(AttributeError):
            nav._Strapdown(object())  # settings without the gains
    s = nav._Strapdown(SETTINGS)
    p = s.p
    p[0] = 99.0  # a copy: the state is not changed through it
    assert s.p[0] == 0.0


def test_the_factories_give_the_compiled_twins_where_built():
    planar, strap = nav.planar_dead_reckoner(), nav.strapdown_navigator()
    if nav.COMPILED:
        assert type(planar) is nav._Planar and type(strap) is nav._Strapdown
    else:
        assert type(planar) is nav.PlanarDeadReckoner
        assert type(strap) is nav.StrapdownNavigator
    assert strap.settings == nav.StrapdownSettings()


def test_they_are_compiled_on_ci():
    assert_built_on_ci(nav._Planar is not None, "kinematics/navigation.py (Cython)")


@skip_without_kernel(nav.COMPILED)
def test_analyze_says_the_same_with_the_c_and_with_the_reference(tmp_path, monkeypatch):
    from mavkin.commands.analyze import analyze
    from mavkin.vehicle.settings import PipelineSettings

    from .conftest import write_sim_tlog

    path = write_sim_tlog(tmp_path / "a.tlog", 90.0, scenario="square", seed=4)

    def settings():  # GPS hidden for 20 s: both run free, then a fix scores and corrects
        return PipelineSettings(gps_outage=(50.0, 20.0))

    compiled = analyze(path, progress=False, keep_pipelines=True, settings=settings())
    dr = compiled.pop("_pipelines")[1].dead_reckoning
    assert type(dr.strap) is nav._Strapdown and type(dr.planar) is nav._Planar
    monkeypatch.setattr(nav, "COMPILED", False)
    reference = analyze(path, progress=False, keep_pipelines=True, settings=settings())
    assert type(reference.pop("_pipelines")[1].dead_reckoning.strap) is nav.StrapdownNavigator
    for r in (compiled, reference):
        r.pop("timing")
    v = compiled["vehicles"][0]["dead_reckoning"]
    assert v["vs_gps"]["fixes"] > 100 and v["strapdown_vs_gps"]["fixes"] > 100
    assert v["outage"]["error_m"] > 0 and v["outage"]["strapdown_error_m"] > 0
    assert compiled == reference

"""The accelerometer-bias Kalman filter's arithmetic (mavkin.kinematics.accelbias_kf):
the module as Python against the textbook equations in numpy, and the same file compiled
by Cython (``_accelbias``) against the Python, to the bit."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavkin.kinematics import accelbias_kf

from .conftest import assert_built_on_ci, skip_without_kernel

_C = accelbias_kf._accelbias  # the compiled module, or None


class _Python:
    propagate = staticmethod(accelbias_kf.py_propagate)
    measure = staticmethod(accelbias_kf.py_measure)


def _case(rng: random.Random, scale: float = 1.0):
    """A random state, an SPD covariance, an M (a rotation times a span) and a match."""
    x = [rng.gauss(0, 0.05) for _ in range(9)]
    A = np.array([[rng.gauss(0, 0.1) for _ in range(9)] for _ in range(9)])
    P = A @ A.T + np.diag([rng.uniform(1e-4, 1e-2) for _ in range(9)])
    q = np.array([rng.gauss(0, 1) for _ in range(4)])
    w, a, b, c = q / np.linalg.norm(q)
    R = np.array([
        [1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b)],
        [2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a)],
        [2 * (a * c - w * b), 2 * (b * c + w * a), 1 - 2 * (a * a + b * b)],
    ])  # fmt: skip
    M = R * rng.uniform(0.1, 0.3)
    e = [rng.gauss(0, 3) * scale for _ in range(3)]
    e[2] -= 9.81 * 0.2
    measured = [v + rng.gauss(0, 0.05) for v in e]
    applied = [rng.gauss(0, 0.02) for _ in range(3)]
    return x, P.ravel().tolist(), M, e, measured, applied


def _textbook(x, P, M, e, measured, applied, noise_var, hold):
    """The Kalman update in numpy, written from the equations, not from the reference."""
    x, P = np.array(x), np.array(P).reshape(9, 9)
    ex = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    H = np.hstack([-ex, M, np.zeros((3, 3))])
    z = np.array(measured) - np.array(e) + M @ np.array(applied)
    y = z - H @ x
    S = H @ P @ H.T + noise_var * np.eye(3)
    K = P @ H.T @ np.linalg.inv(S)
    nis = float(y @ np.linalg.solve(S, y))
    if hold:
        K[3:6] = 0.0
    x = x + K @ y
    IKH = np.eye(9) - K @ H
    P = IKH @ P @ IKH.T + noise_var * K @ K.T  # Joseph: right for any gain
    return x, P, nis, y, H


@pytest.mark.parametrize("hold", [False, True])
@pytest.mark.parametrize("seed", range(12))
def test_the_reference_is_the_kalman_update(seed, hold):
    rng = random.Random(seed)
    x, P, M, e, measured, applied = _case(rng)
    noise_var = rng.uniform(1e-4, 1e-2)
    want_x, want_P, want_nis, y, H = _textbook(x, P, M, e, measured, applied, noise_var, hold)
    hph = H @ np.array(P).reshape(9, 9) @ H.T
    nis, excess = _Python.measure(
        x, P, M.ravel().tolist(), measured, e, applied, noise_var, 1e9, hold
    )
    assert nis == pytest.approx(want_nis, rel=1e-9)
    assert np.allclose(x, want_x, rtol=1e-9, atol=1e-13)
    assert np.allclose(np.array(P).reshape(9, 9), want_P, rtol=1e-8, atol=1e-13)
    assert excess == pytest.approx(float(y @ y) - float(np.trace(hph)), rel=1e-9, abs=1e-12)
    Pm = np.array(P).reshape(9, 9)
    assert np.array_equal(Pm, Pm.T)  # made exactly symmetric


def test_a_gated_innovation_changes_nothing():
    x, P, M, e, measured, applied = _case(random.Random(3))
    measured = [v + 50.0 for v in measured]  # a glitch
    x0, P0 = list(x), list(P)
    nis, excess = _Python.measure(x, P, M.ravel().tolist(), measured, e, applied, 1e-3,
                                       100.0, False)  # fmt: skip
    assert nis > 100.0 and excess is None
    assert (x, P) == (x0, P0)


@given(st.floats(0.0, 1e-3), st.floats(0.0, 1e-4), st.floats(0.0, 1e-6), st.integers(0, 99))
def test_propagation_is_f_p_f_transposed_plus_the_noise(q_phi, walk_a, walk_g, seed):
    rng = random.Random(seed)
    x, P, M, *_ = _case(rng)
    dphi = [rng.gauss(0, 1e-3) for _ in range(3)]
    F = np.eye(9)
    F[0:3, 6:9] = M
    Q = np.diag([q_phi] * 3 + [walk_a] * 3 + [walk_g] * 3)
    want_x = F @ np.array(x) + np.concatenate([dphi, np.zeros(6)])
    want_P = F @ np.array(P).reshape(9, 9) @ F.T + Q
    _Python.propagate(x, P, M.ravel().tolist(), dphi, q_phi, walk_a, walk_g)
    assert np.allclose(x, want_x, rtol=1e-12, atol=1e-15)
    assert np.allclose(np.array(P).reshape(9, 9), want_P, rtol=1e-10, atol=1e-15)


# ----------------------------------------------------------------- compiled


def _both(fn: str, args: tuple):
    """The Python and the compiled on copies of the same lists: results and lists after."""
    out = []
    for impl in (_Python, _C):
        a = [list(v) if isinstance(v, list) else v for v in args]
        out.append((getattr(impl, fn)(*a), a[0], a[1]))
    return out


@skip_without_kernel(accelbias_kf.COMPILED)
@pytest.mark.parametrize("seed", range(40))
def test_compiled_it_gives_the_pythons_bits(seed):
    rng = random.Random(100 + seed)
    x, P, M, e, measured, applied = _case(rng, scale=rng.choice([0.01, 1.0, 30.0]))
    Mf = M.ravel().tolist()
    dphi = [rng.gauss(0, 1e-3) for _ in range(3)]
    ref, c = _both("propagate", (x, P, Mf, dphi, 1e-6, 2e-7, 3e-9))
    assert ref == c
    x, P = ref[1], ref[2]
    gate = rng.choice([1e9, 100.0, 1.0])  # some are gated out
    hold = seed % 3 == 0
    ref, c = _both("measure", (x, P, Mf, measured, e, applied, rng.uniform(1e-5, 1e-2), gate, hold))
    assert ref[0] == c[0]  # (nis, excess or None), to the bit
    assert ref[1] == c[1] and ref[2] == c[2]  # x and P
    if seed in (0, 1, 2):
        assert ref[0][1] is not None  # these reach the update (with and without hold)


@skip_without_kernel(accelbias_kf.COMPILED)
def test_compiled_it_refuses_what_the_python_refuses_and_leaves_the_lists_alone():
    x, P, M, e, measured, applied = _case(random.Random(1))
    Mf = M.ravel().tolist()
    bad = list(P)
    bad[5] = "x"
    for fn, args in (
        ("measure", (tuple(x), P, Mf, measured, e, applied, 1e-3, 1e9, False)),
        ("propagate", (x, P[:80], Mf, [0.0] * 3, 0.0, 0.0, 0.0)),
        ("propagate", (x, bad, Mf, [0.0] * 3, 0.0, 0.0, 0.0)),
        ("propagate", (x, P, Mf[:8], [0.0] * 3, 0.0, 0.0, 0.0)),
    ):
        errors = []
        for impl in (_Python, _C):
            a = [list(v) if isinstance(v, list) else v for v in args]
            with pytest.raises(Exception) as err:
                getattr(impl, fn)(*a)
            errors.append(err.type)
        assert errors[0] in (TypeError, IndexError) and errors[0] is errors[1], (fn, errors)
        assert a[0] == args[0] and a[1] == args[1]  # the compiled changed nothing
    zero = [0.0] * 81
    for impl in (_Python, _C):  # no covariance and no noise: S is singular
        with pytest.raises(ZeroDivisionError):
            impl.measure(list(x), list(zero), [0.0] * 9, measured, [0.0] * 3, applied, 0.0,
                         1e9, False)  # fmt: skip
    nan = list(x)
    nan[0] = math.nan
    ref, c = _both("measure", (nan, P, Mf, measured, e, applied, 1e-3, 1e9, False))
    assert math.isnan(ref[0][0]) and math.isnan(c[0][0])
    assert [math.isnan(v) for v in ref[1]] == [math.isnan(v) for v in c[1]]


def test_it_is_compiled_on_ci():
    assert_built_on_ci(accelbias_kf.COMPILED, "kinematics/accelbias_kf.py (Cython)")


@skip_without_kernel(accelbias_kf.COMPILED)
def test_compiled_it_gates_where_the_python_does():
    x, P, M, e, measured, applied = _case(random.Random(7))
    Mf = M.ravel().tolist()
    nis, _ = _Python.measure(list(x), list(P), Mf, measured, e, applied, 1e-3, 1e9, False)
    for gate, gated in ((nis, False), (0.75 * nis, True), (math.nextafter(nis, 0.0), True)):
        ref, c = _both("measure", (x, P, Mf, measured, e, applied, 1e-3, gate, False))
        assert (ref[0][1] is None) == gated
        assert ref == c

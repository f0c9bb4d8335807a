"""The deferred statistics' gathering buffer (mavkin.vehicle.rows): the Python reference
and its C twin (service/vehicle/_rows.c) against struct's packing of the same numbers, and
against each other, with the same errors and nothing added by a call that fails."""

from __future__ import annotations

import os
import struct
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mavkin.vehicle import rows
from mavkin.vehicle.deferred_groups import gather_quats

from .conftest import assert_built_on_ci, skip_without_kernel

IMPLS = [rows.PyRows] + ([rows.CompiledRows] if rows.CompiledRows is not None else [])
IDS = ["python", "c"][: len(IMPLS)]

FLOATS = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
NUMBER = st.one_of(
    FLOATS,
    st.integers(-(2**60), 2**60),
    st.booleans(),
    FLOATS.map(np.float64),
    st.floats(width=32).map(np.float32),
)
PART = st.one_of(
    NUMBER,
    st.lists(NUMBER, max_size=20),
    st.lists(NUMBER, max_size=20).map(tuple),
    st.lists(FLOATS, max_size=20).map(lambda v: np.array(v, dtype=float)),
)


def _packed(parts) -> bytes:
    """The parts as native doubles, flattened, by struct (independent of both)."""
    flat = []
    for p in parts:
        if isinstance(p, (tuple, list, np.ndarray)):
            flat.extend(float(x) for x in p)
        else:
            flat.append(float(p))
    return struct.pack(f"={len(flat)}d", *flat)


def test_the_build_is_there_on_ci():
    assert_built_on_ci(rows.CompiledRows is not None, "service/vehicle/_rows.c")


@pytest.mark.parametrize("make", IMPLS, ids=IDS)
@settings(max_examples=300, deadline=None)
@given(calls=st.lists(st.lists(PART, max_size=6), max_size=8))
def test_what_is_added_is_what_struct_packs(make, calls):
    r = make()
    for parts in calls:
        r.add(*parts)
    every = [p for parts in calls for p in parts]
    want = _packed(every)
    assert len(r) == len(want) // 8
    n = min(len(r), 5)
    tail = r.tail(n)
    assert struct.pack(f"={n}d", *tail) == want[len(want) - 8 * n :]
    got = r.take()
    assert isinstance(got, bytearray) and bytes(got) == want
    assert len(r) == 0 and bytes(r.take()) == b""  # empty after, and usable again
    r.add(1.5, (2.5,))
    assert r.tail(2) == (1.5, 2.5)


@skip_without_kernel(rows.CompiledRows is not None)
@settings(max_examples=300, deadline=None)
@given(calls=st.lists(st.lists(PART, max_size=6), max_size=8))
def test_c_and_python_hold_the_same_bytes(calls):
    a, b = rows.PyRows(), rows.CompiledRows()
    for parts in calls:
        a.add(*parts)
        b.add(*parts)
        assert len(a) == len(b)
    assert bytes(a.take()) == bytes(b.take())


BAD = [
    ((1.0, (2.0, "x")), TypeError, "item 1 of part 1 is not a number"),
    (("ab",), TypeError, "item 0 of part 0 is not a number"),
    ((1.0, {1: 2.0}), TypeError, "part 1 is not a number or a sequence"),
    ((object(),), TypeError, "part 0 is not a number or a sequence"),
    ((None,), TypeError, "part 0 is not a number or a sequence"),
    ((1.0, [2.0, None]), TypeError, "item 1 of part 1 is not a number"),
    ((2.0, 10**400), OverflowError, "too large"),
]


@pytest.mark.parametrize("make", IMPLS, ids=IDS)
@pytest.mark.parametrize(("parts", "error", "words"), BAD)
def test_a_bad_part_is_named_and_adds_nothing(make, parts, error, words):
    r = make()
    r.add(7.0, (8.0, 9.0))
    with pytest.raises(error, match=words):
        r.add(*parts)
    assert len(r) == 3 and r.tail(3) == (7.0, 8.0, 9.0)


@pytest.mark.parametrize("make", IMPLS, ids=IDS)
def test_tail_and_growth(make):
    r = make()
    with pytest.raises(ValueError, match="tail"):
        r.tail(1)
    with pytest.raises(ValueError, match="tail"):
        r.tail(-1)
    assert r.tail(0) == ()
    row = tuple(float(i) for i in range(32))
    for _ in range(40_000):  # far past any first allocation: 1.28 M doubles
        r.add(row)
    assert len(r) == 1_280_000
    v = rows.block(r, 40_000, 32)
    assert v.shape == (40_000, 32) and (v == np.arange(32.0)).all()
    assert v.flags.writeable and len(r) == 0
    r.add(row, 1.0)  # a row one float too long: no block of 32-wide rows
    with pytest.raises(ValueError):
        rows.block(r, 1, 32)
    with pytest.raises(TypeError):
        make(5)


def test_gather_quats_gives_nan_for_a_missing_member():
    q = (1.0, 0.0, 0.0, 0.0)
    parts = gather_quats(("a", "b", "c"), {"a": q, "c": [0.5, 0.5, 0.5, 0.5]})
    r = rows.Rows()
    r.add(*parts)
    v = rows.block(r, 1, 12)[0]
    assert v[:4].tolist() == [1.0, 0.0, 0.0, 0.0] and np.isnan(v[4:8]).all()
    assert v[8:].tolist() == [0.5] * 4


def test_pure_python_is_chosen_by_the_environment():
    code = "from mavkin.vehicle import rows; print(rows.COMPILED, rows.Rows.__name__)"
    env = dict(os.environ, MAVKIN_PURE_PYTHON="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.split() == ["False", "PyRows"]

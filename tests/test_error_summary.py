"""The error summary (``compare.error_summary``), the dict every score of the status and
of ``analyze --json`` is given as, against an oracle written here over the axes: the same
values, in the same key order."""

import math

from hypothesis import example, given
from hypothesis import strategies as st

_pos = st.floats(0.0, 1e9, allow_nan=False)
_three = st.lists(_pos, min_size=3, max_size=3)


def _summary_reference(n, sq, mx, m, recent_sq, settled, yaw):
    """compare.error_summary written again by comprehension over the axes."""
    axes = ("roll", "pitch", "yaw")

    def settled_of(n, sq, mx):
        if not n:
            return None
        out = {f"{ax}_rms_deg": round(math.sqrt(sq[i] / n), 4) for i, ax in enumerate(axes)}
        out["samples"] = n
        out.update({f"{ax}_max_deg": round(mx[i], 4) for i, ax in enumerate(axes)})
        if not yaw:
            out["yaw_rms_deg"] = out["yaw_max_deg"] = None
        return out

    rms = [math.sqrt(s / n) for s in sq]
    recent = [math.sqrt(max(0.0, s) / m) if m else None for s in recent_sq]
    out = {f"{ax}_rms_deg": round(rms[i], 4) for i, ax in enumerate(axes)}
    out["samples"] = n
    out.update({f"{ax}_max_deg": round(mx[i], 4) for i, ax in enumerate(axes)})
    out.update({f"{ax}_recent_rms_deg": (round(recent[i], 4) if recent[i] is not None else None)
                for i, ax in enumerate(axes)})  # fmt: skip
    if settled is not None:
        out["settled"] = settled_of(*settled)
    if not yaw:
        for k in ("yaw_rms_deg", "yaw_max_deg", "yaw_recent_rms_deg"):
            out[k] = None
    return out


@given(
    n=st.integers(1, 10**7), sq=_three, mx=_three, m=st.integers(0, 10**6),
    # a recent sum is a difference of sums, a little below zero at times: the guard holds
    recent_sq=st.lists(st.floats(-1.0, 1e9, allow_nan=False), min_size=3, max_size=3),
    settled=st.none() | st.tuples(st.integers(0, 10**6), _three, _three), yaw=st.booleans(),
)  # fmt: skip
@example(n=10, sq=[1.0] * 3, mx=[1.0] * 3, m=1, recent_sq=[-0.5] * 3, settled=None, yaw=True)
@example(
    n=10,
    sq=[1.0] * 3,
    mx=[1.0] * 3,
    m=0,
    recent_sq=[0.0] * 3,
    settled=(0, [0.0] * 3, [0.0] * 3),
    yaw=False,
)
def test_the_error_summary_is_the_same_dict_in_the_same_key_order_as_its_first_form(
    n, sq, mx, m, recent_sq, settled, yaw
):
    from mavkin.vehicle.compare import error_summary

    got = error_summary(n, sq, mx, m, recent_sq, settled, yaw)
    want = _summary_reference(n, sq, mx, m, recent_sq, settled, yaw)
    assert got == want
    assert list(got) == list(want)  # the JSON's key order too
    if got.get("settled") is not None:
        assert list(got["settled"]) == list(want["settled"])

"""The statistics (mavkin.vehicle.deferred, .deferred_angles, .deferred_groups) against
their definitions summed sample by sample (:class:`Running`, :class:`RunningAngles`,
written here from the definitions: RMS, max, the recent window's rule, the settled
window), in blocks of any size; and ``analyze`` with analyze's blocks against the live
service's (``batch=False``): per statistic to 1e-9 relative before rounding, and the same
``analyze --json`` after it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mavkin.commands.analyze import analyze
from mavkin.sim.faults import Fault
from mavkin.vehicle.compare import SettledWindow
from mavkin.vehicle.deferred import (
    BLOCK,
    LIVE_BLOCK,
    DeferredErrorStats,
    quats_to_attitudes,
    recent_start,
)
from mavkin.vehicle.deferred_angles import DeferredAngleGroup, DeferredAngleStats
from mavkin.vehicle.deferred_groups import DeferredQuatGroup
from mavkin.vehicle.truth import PROPAGATORS
from scipy.spatial.transform import Rotation

from .conftest import shared_log, write_sim_tlog

angles = st.floats(-400.0, 400.0, allow_nan=False)
steps = st.floats(-3.0, 5.0, allow_nan=False)  # some samples go back in time


def _close(a, b, rel=1e-9) -> bool:
    return all(math.isclose(x, y, rel_tol=rel, abs_tol=1e-12) for x, y in zip(a, b, strict=True))


def _wrap(a: float) -> float:
    """Degrees into (-180, 180]."""
    a %= 360.0
    return a - 360.0 if a > 180.0 else a


class Running:
    """The error statistics by their definitions, a sample at a time: the oracle."""

    def __init__(self, settled: SettledWindow | None = None, window_s: float = 10.0) -> None:
        self.settled, self.window_s = settled, window_s
        self.errs: list = []  # every error added (deg)
        self.inside: list = []  # in the settled window as it was added
        self.recent: list = []  # (t, err) still in the recent window
        self.last = None

    def add(self, t: float, err) -> None:
        sw = self.settled
        self.errs.append(tuple(err))
        self.inside.append(sw is not None and sw.start is not None and t >= sw.start)
        self.last = tuple(err)
        # the recent window: its front leaves while older than window_s before, or later
        # than, the sample just added
        self.recent.append((t, tuple(err)))
        while self.recent and (self.recent[0][0] < t - self.window_s or self.recent[0][0] > t):
            self.recent.pop(0)

    def add_attitudes(self, t: float, est, ref) -> None:
        d = [math.degrees(a - b) for a, b in zip(est, ref, strict=True)]
        self.add(t, (_wrap(d[0]), d[1], _wrap(d[2])))

    def add_quat(self, t: float, q, ref) -> None:
        w, x, y, z = q  # MAVLink's 3-2-1 angles, as ArduPilot takes them from a quaternion
        est = (math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
               math.asin(max(-1.0, min(1.0, 2 * (w * y - x * z)))),
               math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))  # fmt: skip
        self.add_attitudes(t, est, ref)

    @property
    def n(self) -> int:
        return len(self.errs)

    def sq(self, sel=None) -> list[float]:
        es = [e for e, i in zip(self.errs, self.inside, strict=True) if sel is None or i]
        return [sum(e[k] ** 2 for e in es) for k in range(3)]

    def rms(self):
        return tuple(math.sqrt(s / self.n) for s in self.sq()) if self.n else None

    def summary(self, yaw: bool = True) -> dict | None:
        if not self.n:
            return None

        def figures(es):
            if not es:
                return None
            sq = [sum(e[k] ** 2 for e in es) for k in range(3)]
            mx = [max(abs(e[k]) for e in es) for k in range(3)]
            n = len(es)
            return {
                "roll_rms_deg": round(math.sqrt(sq[0] / n), 4),
                "pitch_rms_deg": round(math.sqrt(sq[1] / n), 4),
                "yaw_rms_deg": round(math.sqrt(sq[2] / n), 4) if yaw else None,
                "samples": n, "roll_max_deg": round(mx[0], 4),
                "pitch_max_deg": round(mx[1], 4), "yaw_max_deg": round(mx[2], 4) if yaw else None,
            }  # fmt: skip

        out = figures(self.errs)
        m = len(self.recent)
        rsq = [sum(e[k] ** 2 for _, e in self.recent) for k in range(3)]
        for k, axis in enumerate(("roll", "pitch", "yaw")):
            v = round(math.sqrt(rsq[k] / m), 4) if m and (yaw or k < 2) else None
            out[f"{axis}_recent_rms_deg"] = v
        if self.settled is not None:
            out["settled"] = figures([e for e, i in zip(self.errs, self.inside, strict=True) if i])
        return out


class RunningAngles:
    """The rotation-angle statistics by their definition: the oracle."""

    def __init__(self) -> None:
        self.angles: list[float] = []

    def add_quats(self, a, b) -> None:
        d = abs(sum(x * y for x, y in zip(a, b, strict=True)))
        self.angles.append(math.degrees(2.0 * math.acos(min(1.0, d))))

    def summary(self) -> dict | None:
        if not self.angles:
            return None
        n = len(self.angles)
        return {
            "angle_rms_deg": round(math.sqrt(sum(a * a for a in self.angles) / n), 4),
            "angle_max_deg": round(max(self.angles), 4),
            "samples": n,
        }


@given(
    st.lists(st.tuples(steps, angles, angles, angles), min_size=1, max_size=60),
    st.integers(0, 60),
    st.integers(1, 9),
)
def test_error_statistics_equal_their_definitions(rows, settle_at, block):
    """Whole, settled (a window opening mid-stream) and recent-window figures, with times
    that repeat and go backwards (the recent window's rule sees them), summed in blocks
    of ``block`` samples."""
    sw = SettledWindow()
    live = Running(settled=sw)
    batch = DeferredErrorStats(settled=sw, keep=True, block=block)
    t = 0.0
    for k, (dt, *err) in enumerate(rows):
        if k == settle_at:
            sw.start = t
        t += dt
        live.add(t, tuple(err))
        batch.add(t, tuple(err))
    assert batch.summary() == live.summary()
    assert _close(batch.rms(), live.rms())
    _, e = batch.errors()
    assert _close((e * e).sum(axis=0), live.sq())
    assert batch.last == live.last


def test_deferred_statistics_by_hand():
    """Figures worked out by hand, so that a mistake both paths share shows."""
    sw = SettledWindow()
    s = DeferredErrorStats(settled=sw, window_s=10.0)
    s.add(0.0, (3.0, -4.0, 0.0))
    sw.start = 5.0
    s.add(5.0, (0.0, 0.0, 12.0))
    s.add(20.0, (-1.0, 2.0, -2.0))
    out = s.summary()
    assert out["roll_rms_deg"] == round(math.sqrt(10 / 3), 4)
    assert out["yaw_max_deg"] == 12.0 and out["pitch_max_deg"] == 4.0
    assert out["samples"] == 3
    # only the last sample is within 10 s of the last
    assert out["pitch_recent_rms_deg"] == 2.0
    assert out["settled"]["samples"] == 2
    assert out["settled"]["yaw_rms_deg"] == round(math.sqrt(148 / 2), 4)


def test_recent_window_replays_the_streaming_rule_out_of_order():
    # times 0, 20, 5: the sample at 5 s is added after 20 s; the window pops 0 (older than
    # 20 - 10) and then 20 (later than 5): only 5 stays
    assert recent_start(np.array([0.0, 20.0, 5.0]), 10.0) == 2
    assert recent_start(np.array([0.0, 5.0, 12.0, 20.0]), 10.0) == 2


@given(st.lists(st.tuples(angles, angles, angles), min_size=1, max_size=20))
def test_attitude_and_quaternion_pairs_give_the_errors_of_their_definition(eulers):
    e = np.radians(np.array(eulers))
    e[:, 1] = np.clip(e[:, 1], -1.5, 1.5)  # pitch within +-86 deg: angles read back unique
    # scipy: MAVLink's 3-2-1 (yaw, pitch, roll) as intrinsic ZYX; quaternion scalar first
    xyzw = Rotation.from_euler("ZYX", e[:, ::-1]).as_quat()
    q = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    ref = np.roll(e, 1, axis=0)
    pairs = [(Running(), DeferredErrorStats(block=3)) for _ in range(2)]
    for k in range(len(e)):
        for (live, batch), add in zip(pairs, ("add_attitudes", "add_quat"), strict=True):
            est = e[k] if add == "add_attitudes" else q[k]
            getattr(live, add)(float(k), tuple(est), tuple(ref[k]))
            getattr(batch, add)(float(k), tuple(est), tuple(ref[k]))
    for live, batch in pairs:
        assert _close(batch.rms(), live.rms())
        assert batch.summary() == live.summary()
    # the batch conversion itself, against scipy's angles
    d = quats_to_attitudes(q) - e
    assert np.abs(np.sin(d / 2)).max() < 1e-9  # equal modulo 2 pi


@given(st.lists(st.tuples(*[st.floats(-1, 1)] * 8), min_size=1, max_size=20))
def test_angle_statistics_equal_their_definition(rows):
    live, batch = RunningAngles(), DeferredAngleStats(block=4)
    for r in rows:
        a, b = np.array(r[:4]), np.array(r[4:])
        if np.linalg.norm(a) < 1e-3 or np.linalg.norm(b) < 1e-3:
            continue
        a, b = tuple(a / np.linalg.norm(a)), tuple(b / np.linalg.norm(b))
        live.add_quats(a, b)
        batch.add_quats(a, b)
    assert batch.summary() == live.summary()


def _unit(r) -> tuple | None:
    a = np.array(r)
    n = np.linalg.norm(a)
    return None if n < 1e-3 else tuple(a / n)


quat4 = st.tuples(*[st.floats(-1, 1)] * 4)


@given(
    st.lists(
        st.tuples(steps, st.lists(st.one_of(st.none(), quat4), min_size=4, max_size=4),
                  angles, angles, angles, quat4),
        min_size=1, max_size=40,
    ),
    st.integers(0, 40),
    st.integers(1, 9),
)  # fmt: skip
def test_grouped_propagator_statistics_equal_one_running_statistic_each(rows, settle_at, block):
    """The group gathers four quaternions a sample (some None: a propagator at its
    singularity skips the sample) in blocks; each member must equal its own running
    statistic, errors and rotation angles alike."""
    names = PROPAGATORS
    sw = SettledWindow()
    group = DeferredQuatGroup(names, settled=sw, keep=True, block=block)
    angles_group = DeferredAngleGroup(names)
    live = {n: Running(settled=sw) for n in names}
    live_angles = {n: RunningAngles() for n in names}
    t = 0.0
    for k, (dt, qs, r, p, y, qref) in enumerate(rows):
        if k == settle_at:
            sw.start = t
        t += dt
        quats = {n: (None if q is None else _unit(q)) for n, q in zip(names, qs, strict=True)}
        q_ref = _unit(qref) or (1.0, 0.0, 0.0, 0.0)
        ref = tuple(math.radians(a) for a in (r, p, y))
        group.add_quats(t, quats, ref)
        angles_group.add_quats(quats, q_ref)
        for n, q in quats.items():
            if q is not None:
                live[n].add_quat(t, q, ref)
                live_angles[n].add_quats(q, q_ref)
    for n in names:
        member = group.members[n]
        assert member.summary() == live[n].summary(), n
        if live[n].n:
            assert _close(member.rms(), live[n].rms())
            _, e = member.errors()
            assert _close((e * e).sum(axis=0), live[n].sq())
        else:
            assert member.rms() is None and len(member.errors()[0]) == 0
        assert angles_group.members[n].summary() == live_angles[n].summary(), n


def _stats(pipe):
    """Every statistic of a pipeline by name."""
    vt, va, vo = pipe.vs_truth, pipe.vs_autopilot, pipe.onboard.vs_ours
    out = {
        "vs_autopilot": va.own, "vs_truth": vt.own, "autopilot_vs_truth": vt.autopilot,
        "onboard_vs_truth": vt.onboard, "accel_tilt": vt.accel_tilt, "vs_onboard": vo.own,
    }  # fmt: skip
    for n in PROPAGATORS:
        out[f"gyro_{n}_vs_autopilot"] = va.gyro[n]
        out[f"gyro_{n}_vs_truth"] = vt.gyro[n]
    return out


def _block(stats) -> int:
    """The block a statistic is folded in: its own, or that of the group that gathers it."""
    return stats._group.block if stats._group is not None else stats.block


def _without_timing(report: dict) -> dict:
    return {k: v for k, v in report.items() if k not in ("timing", "_pipelines")}


@pytest.fixture(scope="module")
def sim_with_reboot_and_faults(tmp_path_factory):
    """A reboot (the settled window ends and starts again) and two faults (alerts)."""
    return write_sim_tlog(
        tmp_path_factory.mktemp("batch") / "faults.tlog", 150.0, scenario="square", seed=5,
        reboot_at=100.0, faults=(Fault("vibration", 40.0, 15.0), Fault("compass", 60.0, 20.0)),
    )  # fmt: skip


@pytest.mark.parametrize(
    "log",
    ["copter_vibe_motor_guided_loops.tlog", "plane_sitl_figure8.tlog",
     "copter_guided_square.BIN", "sim"],
)  # fmt: skip
def test_analyze_batch_and_streaming_give_the_same_numbers(log, sim_with_reboot_and_faults):
    path = sim_with_reboot_and_faults if log == "sim" else shared_log(log)
    batch = analyze(path, progress=False, keep_pipelines=True)
    stream = analyze(path, progress=False, keep_pipelines=True, batch=False)
    assert _without_timing(batch) == _without_timing(stream)
    if log in ("sim", "plane_sitl_figure8.tlog"):  # two with truth, the suite's time kept
        # without the series, truth's statistics are gathered a row a sample (_TruthRows)
        rows = analyze(path, progress=False)
        assert _without_timing(rows) == _without_timing(stream)

    for sysid, pb in batch["_pipelines"].items():
        ps = stream["_pipelines"][sysid]
        compared = 0
        for name, sb in _stats(pb).items():
            ss = _stats(ps)[name]
            # analyze folds in its blocks, the live service in its smaller ones
            assert _block(ss) == LIVE_BLOCK and _block(sb) == BLOCK, name
            assert sb.n == ss.n, name
            if ss.n:
                assert _close(sb.rms(), ss.rms()), name
                compared += 1
        assert compared >= 8  # ours, the autopilot's, gyro-only: this log scores them
    if log == "sim":
        v = batch["vehicles"][0]
        assert v["reboots"] == 1 and v["alerts"], "the reboot and the faults are in the log"


def test_truth_is_gathered_a_row_a_sample_only_in_a_batch_without_series():
    from mavkin.vehicle.series import SeriesRecorder
    from mavkin.vehicle.truth import TruthScorer

    assert TruthScorer(None, SettledWindow(), deferred=True)._rows is not None
    assert TruthScorer(SeriesRecorder(), SettledWindow(), deferred=True)._rows is None
    assert TruthScorer(None, SettledWindow(), deferred=False)._rows is None


def test_times_may_be_numpy_floats():
    """ULog times arrive as numpy floats; the settled test then gives a numpy bool."""
    sw = SettledWindow()
    sw.start = np.float64(1.0)
    s = DeferredErrorStats(settled=sw)
    s.add(np.float64(0.5), (1.0, 2.0, 3.0))
    s.add(np.float64(2.0), (3.0, 0.0, 0.0))
    assert s.summary()["settled"] == {
        "roll_rms_deg": 3.0, "pitch_rms_deg": 0.0, "yaw_rms_deg": 0.0, "samples": 1,
        "roll_max_deg": 3.0, "pitch_max_deg": 0.0, "yaw_max_deg": 0.0,
    }  # fmt: skip

"""The error statistics, live and in ``analyze``: samples gathered in flat arrays and, a
block at a time (or when read), turned into errors and summed with numpy.

Appending a few floats per sample costs a fraction of updating a dozen running sums, and
the arithmetic that turns two attitudes into an error (3-2-1 angles of a quaternion,
wrapping) runs in batches. ``analyze`` folds a block of :data:`BLOCK` samples at a time;
the live service a block of :data:`LIVE_BLOCK`, and whatever is gathered whenever the
status reads the figures (once a second). The summaries' definitions are
:func:`~mavkin.vehicle.compare.error_summary`'s; tests/test_batch.py holds the figures to
the definitions summed sample by sample, whatever the block.

Memory: a block of samples and the recent window, whatever the log's length. The
rotation-angle statistics are in :mod:`mavkin.vehicle.deferred_angles`.
"""

from __future__ import annotations

import math

import numpy as np
from mavkin.kinematics import euler
from mavkin.kinematics.scalar import quat_to_attitude
from mavkin.vehicle.compare import (
    SettledWindow,
    error_summary,
    euler_error_deg,
    settled_summary,
)
from mavkin.vehicle.rows import Rows, block

# what one sample holds, by the method that added it
_STRIDE = {"error": 3, "attitudes": 6, "quat": 7}


def euler_errors_deg(est: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``est - ref`` per axis in degrees, 3-2-1 angles (rad) in, the last axis roll, pitch,
    yaw (``(N, 3)``, or any shapes that broadcast), roll and yaw wrapped to (-180, 180]:
    :func:`~mavkin.vehicle.compare.euler_error_deg` on arrays."""
    d = np.degrees(est - ref)
    for i in (0, 2):
        a = np.fmod(d[..., i] + 180.0, 360.0)
        a[a <= 0.0] += 360.0
        d[..., i] = a - 180.0
    return d


def quats_to_attitudes(q: np.ndarray) -> np.ndarray:
    """MAVLink ``(roll, pitch, yaw)`` (rad) of ``(N, 4)`` unit quaternions (scalar first)
    as ``(N, 3)``: :func:`mavkin.kinematics.quat_to_attitude`, the per-sample formula on
    arrays."""
    return np.stack(euler.quat_to_attitude(q), axis=-1)


def recent_start(t: np.ndarray, window_s: float, present: int = 1) -> int:
    """Index of the first sample still in the recent window after the last add, the first
    ``present`` samples being the window before the rest were added.

    The window is defined sample by sample: as each is added, samples leave its front
    while the front is older than ``window_s`` before, or later than, the one just added
    (a log's clock may step back). Replayed here on the times."""
    n = len(t)
    if n == 0:
        return 0
    if n == 1 or bool(np.all(t[1:] >= t[:-1])):
        # in time order no front sample is ever later than a new one, and the last add
        # pops everything the earlier ones did
        return int(np.searchsorted(t, t[-1] - window_s, side="left"))
    front = 0
    tl = t.tolist()
    for k in range(max(present, 1), n):
        tk = tl[k]
        lo = tk - window_s
        while front < k and (tl[front] < lo or tl[front] > tk):
            front += 1
    return front


BLOCK = 4096  # samples gathered before they are turned into errors and summed
# the live service's block, which 255 vehicles can hold: the status reads the figures once
# a second, and a read folds what is gathered
LIVE_BLOCK = 256


class DeferredErrorStats:
    """RMS, max and a recent-window RMS of three error series (degrees); the same over
    the settled window when one is given (``yaw=False``: a reference with no yaw).
    Samples are gathered and, every ``block`` of them or when a figure is read, turned
    into errors and summed with numpy.

    ``add(t, err)`` takes an error (deg); ``add_attitudes(t, est, ref)`` two sets of 3-2-1
    angles (rad); ``add_quat(t, q, ref)`` a quaternion and the angles it is compared with.
    One object takes one kind. Whether a sample is in the settled window is decided as it
    is added. Memory is a block and the recent window, unless ``keep`` keeps every error
    for :meth:`errors` (a report's plots)."""

    def __init__(
        self,
        window_s: float = 10.0,
        settled: SettledWindow | None = None,
        yaw: bool = True,
        keep: bool = False,
        block: int = BLOCK,
    ) -> None:
        self.window_s = window_s
        self.block = block
        self.settled = settled
        self.yaw = yaw
        self.keep = keep
        self._kind: str | None = None
        # the block being gathered, a row a sample: its time, 1 if in the settled window
        # when added (else 0), what was added
        self._rows = Rows()
        self._m = 0  # samples in it
        self.n = 0
        self._sq = np.zeros(3)
        self._max = np.zeros(3)
        self._s_n = 0
        self._s_sq = np.zeros(3)
        self._s_max = np.zeros(3)
        self._recent_t = np.empty(0)  # the recent window after the folded samples
        self._recent_e = np.empty((0, 3))
        self._kept_t: list[np.ndarray] = []
        self._kept_e: list[np.ndarray] = []
        self._last: tuple[float, float, float] | None = None
        self._group = None  # the part that gathers for this one, if any

    def gathered_by(self, gatherer, kind: str | None = None) -> None:
        """Another part gathers this one's samples (a group, or a row of several
        statistics) and hands them over a block at a time: every read folds it first.
        ``kind``: what it gathers, if the part is to read this one's own rows."""
        if kind is not None:
            self._kind_is(kind)
        self._group = gatherer

    @property
    def recent_times(self) -> np.ndarray:
        """Session times (s) of the recent window, after the folded samples."""
        return self._recent_t

    def add_sums(
        self, t: np.ndarray, err: np.ndarray, sums: tuple, settled: tuple | None,
        recent_t: np.ndarray | None,
    ) -> None:  # fmt: skip
        """A block of errors (deg, ``(N, 3)``, at session times ``t``) whose sums were taken
        elsewhere, with others' at the same samples: ``sums`` its sum of squares and
        maximum per axis, ``settled`` the same over the settled window's ``n`` samples as
        ``(n, sq, max)`` (None: none), ``recent_t`` the recent window's times when they
        are this one's too."""
        sq, mx = sums
        self.n += len(err)
        self._last = tuple(err[-1].tolist())
        self._sq += sq
        np.maximum(self._max, mx, out=self._max)
        if settled is not None:
            s_n, s_sq, s_mx = settled
            self._s_n += s_n
            self._s_sq += s_sq
            np.maximum(self._s_max, s_mx, out=self._s_max)
        self._extend(t, err, recent_t)

    def _kind_is(self, kind: str) -> None:
        if self._kind is not None:
            raise ValueError(f"this statistic holds {self._kind!r}, not {kind!r}")
        self._kind = kind

    def add(self, t: float, err: tuple[float, float, float]) -> tuple[float, float, float]:
        if self._kind != "error":
            self._kind_is("error")
        self._rows.add(t, in_window(self.settled, t), err)
        self._took()
        return err

    def add_attitudes(self, t: float, est, ref) -> None:
        self._pair("attitudes", t, est, ref)

    def add_quat(self, t: float, q, ref) -> None:
        self._pair("quat", t, q, ref)

    def _pair(self, kind: str, t: float, est, ref) -> None:
        if self._kind != kind:
            self._kind_is(kind)
        self._rows.add(t, in_window(self.settled, t), est, ref)
        self._took()

    def _took(self) -> None:
        self.n += 1
        self._m += 1
        if self._m >= self.block:
            self._fold()

    @property
    def last(self) -> tuple[float, float, float] | None:
        """The latest error (deg), or None."""
        if self._group is not None:
            self._group.fold()
        if not self._m:
            return self._last
        row = self._rows.tail(_STRIDE[self._kind])
        if self._kind == "error":
            return tuple(row)
        if self._kind == "attitudes":
            return euler_error_deg(row[:3], row[3:])
        return euler_error_deg(quat_to_attitude(*row[:4]), row[4:])

    def _fold(self) -> None:
        """The gathered block into the sums, the recent window and (``keep``) the errors."""
        if self._group is not None:
            self._group.fold()
            return
        m = self._m
        if not m:
            return
        self._last = self.last
        rows = block(self._rows, m, 2 + _STRIDE[self._kind])
        self._m = 0
        t, inside, v = np.ascontiguousarray(rows[:, 0]), rows[:, 1] != 0.0, rows[:, 2:]
        if self._kind == "error":
            err = v
        elif self._kind == "attitudes":
            err = euler_errors_deg(v[:, :3], v[:, 3:])
        else:
            err = euler_errors_deg(quats_to_attitudes(v[:, :4]), v[:, 4:])
        self._accumulate(t, inside, err)

    def add_block(self, t: np.ndarray, inside: np.ndarray, err: np.ndarray, last) -> None:
        """Errors gathered elsewhere (a group, a feeder; ``err`` deg ``(N, 3)`` at session
        times ``t``, ``inside`` the settled window), ``last`` the latest as :attr:`last`
        gives it."""
        self.n += len(err)
        self._last = last
        self._accumulate(t, inside, err)

    def _accumulate(self, t: np.ndarray, inside: np.ndarray, err: np.ndarray) -> None:
        """Errors (deg, ``(N, 3)``) at session times ``t``, ``inside`` the settled window."""
        self._sq += (err * err).sum(axis=0)
        np.maximum(self._max, np.abs(err).max(axis=0), out=self._max)
        sel = err[inside]
        if len(sel):
            self._s_n += len(sel)
            self._s_sq += (sel * sel).sum(axis=0)
            np.maximum(self._s_max, np.abs(sel).max(axis=0), out=self._s_max)
        self._extend(t, err)

    def _extend(self, t: np.ndarray, err: np.ndarray, recent_t: np.ndarray | None = None) -> None:
        """The recent window and (``keep``) the kept errors, after the sums; ``recent_t``,
        when given, is the window's times already found (the same for a group's members)."""
        re = np.concatenate([self._recent_e, err])
        if recent_t is None:
            rt = np.concatenate([self._recent_t, t])
            recent_t = rt[recent_start(rt, self.window_s, present=len(self._recent_t)) :]
        self._recent_t, self._recent_e = recent_t, re[len(re) - len(recent_t) :]
        if self.keep:
            self._kept_t.append(t)
            self._kept_e.append(np.ascontiguousarray(err))

    def errors(self) -> tuple[np.ndarray, np.ndarray]:
        """``(t, err)``: the session times (s) and the ``(N, 3)`` errors (deg) added;
        needs ``keep``."""
        if not self.keep:
            raise ValueError("errors are kept only with keep=True")
        self._fold()
        if not self._kept_t:
            return np.empty(0), np.empty((0, 3))
        if len(self._kept_t) > 1:
            self._kept_t = [np.concatenate(self._kept_t)]
            self._kept_e = [np.concatenate(self._kept_e)]
        return self._kept_t[0], self._kept_e[0]

    def rms(self) -> tuple[float, float, float] | None:
        self._fold()
        if not self.n:
            return None
        return tuple(math.sqrt(s / self.n) for s in self._sq.tolist())

    def summary(self) -> dict | None:
        self._fold()
        if not self.n:
            return None
        re = self._recent_e
        settled = None
        if self.settled is not None:
            settled = (self._s_n, self._s_sq.tolist(), self._s_max.tolist())
        return error_summary(
            self.n, self._sq.tolist(), self._max.tolist(), len(re),
            (re * re).sum(axis=0).tolist(), settled, self.yaw,
        )  # fmt: skip

    def settled_summary(self) -> dict | None:
        self._fold()
        return settled_summary(self._s_n, self._s_sq.tolist(), self._s_max.tolist(), self.yaw)


def in_window(sw: SettledWindow | None, t: float) -> int:
    """1 if ``t`` (session time, s) is in the settled window ``sw``, else 0: a row's flag."""
    # 1/0, not the comparison: a log's times may be numpy floats (ULog), whose comparison
    # is a numpy bool
    return 1 if sw is not None and sw.start is not None and t >= sw.start else 0

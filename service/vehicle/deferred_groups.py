"""Statistics gathered together: estimators scored against the same reference at the
same samples (the four gyro-only propagators), with one call a sample instead of one
each, filling ordinary :class:`~mavkin.vehicle.deferred.DeferredErrorStats` a block at a
time."""

from __future__ import annotations

import math

import numpy as np
from mavkin.vehicle.compare import SettledWindow
from mavkin.vehicle.deferred import (
    BLOCK,
    DeferredErrorStats,
    euler_errors_deg,
    in_window,
    quats_to_attitudes,
    recent_start,
)
from mavkin.vehicle.rows import Rows, block

_NAN4 = (math.nan,) * 4  # a member with no quaternion at this sample


class DeferredQuatGroup:
    """Estimators scored against the same reference at the same samples (the four gyro-only
    propagators), gathered with one call a sample instead of one each: ``members[name]``
    are ordinary :class:`DeferredErrorStats` (summary, rms, errors) that this group fills
    a block at a time. A quaternion may be None (Euler angles at their singularity): that
    member skips the sample, as it would alone."""

    def __init__(
        self,
        names: tuple[str, ...],
        window_s: float = 10.0,
        settled: SettledWindow | None = None,
        keep: bool = False,
        block: int = BLOCK,
    ) -> None:
        self.names = names
        self.settled = settled
        self.block = block
        self.members = {n: DeferredErrorStats(window_s, settled, keep=keep) for n in names}
        for m in self.members.values():
            m.gathered_by(self, "quat")
        # per sample: its time, 1 if in the settled window (else 0), each member's
        # quaternion (NaN: none), the reference
        self._rows = Rows()
        self._m = 0
        self.feeder = None  # what gathers rows for this group elsewhere (its fold() first)

    def add_quats(self, t: float, quats: dict, ref) -> None:
        """``quats[name]`` (scalar first, or None) against the 3-2-1 angles ``ref`` (rad)."""
        self._rows.add(t, in_window(self.settled, t), *gather_quats(self.names, quats), ref)
        self._took()

    def add_row(self, t: float, row, ref) -> None:
        """The same with the members' quaternions as one row, 4 floats each in ``names``
        order, NaN for none (the propagators' ``row()``)."""
        self._rows.add(t, in_window(self.settled, t), row, ref)
        self._took()

    def _took(self) -> None:
        self._m += 1
        if self._m >= self.block:
            self.fold()

    def fold(self) -> None:
        """The gathered block into every member (a feeder's first, if any), in one pass
        and the full members' sums in one more: a live block is a second of samples, and
        per member the fold took four times as long (0.9 ms a second at 50 Hz)."""
        if self.feeder is not None:
            self.feeder.fold()
        m = self._m
        if not m:
            return
        k = len(self.names)
        v = block(self._rows, m, 2 + 4 * k + 3)
        self._m = 0
        t, inside = np.ascontiguousarray(v[:, 0]), v[:, 1] != 0.0
        self.fold_block(t, inside, v[:, 2 : 2 + 4 * k], v[:, 2 + 4 * k :])

    def fold_block(
        self, t: np.ndarray, inside: np.ndarray, quats: np.ndarray, ref: np.ndarray
    ) -> None:
        """A block gathered elsewhere: ``quats`` ``(N, 4 k)`` the members' quaternions in
        ``names`` order (NaN: none), ``ref`` ``(N, 3)`` the angles (rad) they are scored
        against, at session times ``t``, ``inside`` the settled window."""
        m, k = len(t), len(self.names)
        # a member's missing quaternion is NaN: its angles and errors are NaN and left out
        att = quats_to_attitudes(np.ascontiguousarray(quats).reshape(m * k, 4)).reshape(m, k, 3)
        err = euler_errors_deg(att, ref[:, None, :])
        have = ~np.isnan(quats[:, 0 : 4 * k : 4])
        every = have.all(axis=0)
        full = [self.members[n] for n, e in zip(self.names, every.tolist(), strict=True) if e]
        if full:
            _accumulate_together(full, t, inside, err if len(full) == k else err[:, every])
        for i, n in enumerate(self.names):
            if every[i] or not have[:, i].any():
                continue
            h = have[:, i]
            e = err[h, i]
            self.members[n].add_block(t[h], inside[h], e, tuple(e[-1].tolist()))


def _accumulate_together(
    members: list[DeferredErrorStats], t: np.ndarray, inside: np.ndarray, err: np.ndarray
) -> None:
    """What each member would accumulate alone, for members scored at the same samples: ``err``
    is ``(N, len(members), 3)`` (deg). Their sums and maxima are taken in one pass; so is
    the recent window's start when their windows hold the same times (the same array,
    as this leaves them), else each member finds its own. Every member's window must span
    the same ``window_s``."""
    sq = (err * err).sum(axis=0)
    mx = np.abs(err).max(axis=0)
    sel = err[inside]
    s_sq = (sel * sel).sum(axis=0) if len(sel) else None
    s_mx = np.abs(sel).max(axis=0) if len(sel) else None
    rt0 = members[0].recent_times
    shared = all(
        (rt := mb.recent_times) is rt0 or (len(rt) == len(rt0) and np.array_equal(rt, rt0))
        for mb in members[1:]
    )
    recent_t = None
    if shared:
        rt = np.concatenate([rt0, t])
        recent_t = rt[recent_start(rt, members[0].window_s, present=len(rt0)) :]
    for j, mb in enumerate(members):
        settled = None if s_sq is None else (len(sel), s_sq[j], s_mx[j])
        mb.add_sums(t, err[:, j], (sq[j], mx[j]), settled, recent_t)


def gather_quats(names: tuple[str, ...], quats: dict) -> list:
    """A group's row, as parts for :meth:`Rows.add`: each member's quaternion in
    ``names`` order, NaN for a None one."""
    return [_NAN4 if (q := quats.get(n)) is None else q for n in names]

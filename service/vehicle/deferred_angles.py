"""The rotation-angle statistics, live and in ``analyze``: the angle between two
attitudes (our filter or a gyro-only propagator against truth), gathered as quaternion
pairs and summed a block at a time with numpy, as :mod:`mavkin.vehicle.deferred` sums
the 3-2-1 errors (summary: :func:`~mavkin.vehicle.compare.angle_summary`;
tests/test_batch.py holds it to the definition summed sample by sample).
"""

from __future__ import annotations

import numpy as np
from mavkin.vehicle.compare import angle_summary
from mavkin.vehicle.deferred import BLOCK
from mavkin.vehicle.deferred_groups import gather_quats
from mavkin.vehicle.rows import Rows, block


def _member_rows(v: np.ndarray, names: tuple[str, ...]):
    """Per member of a group's block ``v``: ``(name, its quaternions, have)``, only the
    rows where it had one; ``have`` is None when that is every row, else the row mask.
    A member with no quaternion in the block is left out."""
    for i, n in enumerate(names):
        q = v[:, 4 * i : 4 * i + 4]
        have = ~np.isnan(q[:, 0])
        if have.all():
            yield n, q, None
        elif have.any():
            yield n, q[have], have


class DeferredAngleStats:
    """RMS and max of the rotation angle (deg) between pairs of unit quaternions,
    gathered as the pairs and summed every ``block`` of them or when read."""

    def __init__(self, block: int = BLOCK) -> None:
        self.block = block
        self._rows = Rows()  # a row a pair: the two quaternions
        self._m = 0
        self.n = 0
        self._sq = 0.0
        self._max = 0.0
        self._group: DeferredAngleGroup | None = None  # gathers for this one, if set

    def gathered_by(self, gatherer) -> None:
        """Another part gathers this one's samples and hands them over a block at a time
        (:meth:`add_block`): every read folds it first."""
        self._group = gatherer

    def add_quats(self, q1, q2) -> None:
        self._rows.add(q1, q2)
        self.n += 1
        self._m += 1
        if self._m >= self.block:
            self._fold()

    def _fold(self) -> None:
        if self._group is not None:
            self._group.fold()
            return
        if not self._m:
            return
        v = block(self._rows, self._m, 8)
        self._m = 0
        self._accumulate(v[:, :4], v[:, 4:])

    def add_block(self, q1: np.ndarray, q2: np.ndarray) -> None:
        """Pairs gathered elsewhere (a group, a feeder): ``(N, 4)`` each."""
        self.n += len(q1)
        self._accumulate(q1, q2)

    def _accumulate(self, q1: np.ndarray, q2: np.ndarray) -> None:
        d = np.abs((q1 * q2).sum(axis=1))
        a = np.degrees(2.0 * np.arccos(np.minimum(1.0, d)))
        self._sq += float((a * a).sum())
        self._max = max(self._max, float(a.max()))

    def summary(self) -> dict | None:
        self._fold()
        if not self.n:
            return None
        return angle_summary(self.n, self._sq, self._max)


class DeferredAngleGroup:
    """:class:`DeferredAngleStats` for several estimators against the same quaternion at
    the same samples, gathered with one call a sample (``members[name]``; a None
    quaternion is skipped by its member)."""

    def __init__(self, names: tuple[str, ...], block: int = BLOCK) -> None:
        self.names = names
        self.block = block
        self.members = {n: DeferredAngleStats() for n in names}
        for m in self.members.values():
            m.gathered_by(self)
        self._rows = Rows()  # per sample: each member's quaternion (NaN: none), the reference
        self._m = 0
        self.feeder = None  # what gathers rows for this group elsewhere (its fold() first)

    def add_quats(self, quats: dict, q_ref) -> None:
        self._rows.add(*gather_quats(self.names, quats), q_ref)
        self._m += 1
        if self._m >= self.block:
            self.fold()

    def fold(self) -> None:
        if self.feeder is not None:
            self.feeder.fold()
        if not self._m:
            return
        k = len(self.names)
        v = block(self._rows, self._m, 4 * k + 4)
        self._m = 0
        self.fold_block(v[:, : 4 * k], v[:, 4 * k :])

    def fold_block(self, quats: np.ndarray, ref: np.ndarray) -> None:
        """A block gathered elsewhere: ``quats`` ``(N, 4 k)`` the members' quaternions in
        ``names`` order (NaN: none) against the quaternions ``ref`` ``(N, 4)``."""
        for n, q, have in _member_rows(quats, self.names):
            self.members[n].add_block(q, ref if have is None else ref[have])

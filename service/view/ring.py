"""A ring of rows of floats held in one numpy block: the dashboard's history and track.

A row is ``width`` float64 values, NaN where a value is missing (read back as None), so a
ring's memory is ``capacity * width * 8`` bytes whatever it holds, stated up front
(:attr:`Ring.nbytes`), where a deque of tuples of Python floats costs about seven times as
much and grows with every distinct value.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np


def _none_for_nan(row: list[float]) -> tuple:
    return tuple(None if v != v else v for v in row)


class Ring:
    """The newest ``capacity`` rows of ``width`` floats, oldest first; ``added``: rows ever
    appended (the ring drops the oldest: ``added - len(ring)`` are gone)."""

    def __init__(self, width: int, capacity: int) -> None:
        # np.empty: the pages are the kernel's until a row is written, so a ring costs its
        # bytes only as it fills
        self._a = np.empty((capacity, width))
        self._end = 0  # the slot the next row goes to
        self._n = 0
        self.added = 0

    @property
    def maxlen(self) -> int:
        return self._a.shape[0]

    @property
    def width(self) -> int:
        return self._a.shape[1]

    @property
    def nbytes(self) -> int:
        """What the ring holds when full, bytes."""
        return self._a.nbytes

    def __len__(self) -> int:
        return self._n

    def append(self, row: Iterable[float | None]) -> None:
        """One row; None (or NaN) where a value is missing."""
        self._a[self._end] = row
        self._end = (self._end + 1) % self.maxlen
        self._n = min(self._n + 1, self.maxlen)
        self.added += 1

    def extend(self, rows) -> None:
        """Rows (a 2-D array or a sequence of rows), oldest first."""
        rows = np.asarray(rows, dtype=float).reshape(-1, self.width)
        cap = self.maxlen
        self.added += len(rows)
        if len(rows) >= cap:
            self._a[:] = rows[-cap:]
            self._end, self._n = 0, cap
            return
        k = len(rows)
        first = min(k, cap - self._end)
        self._a[self._end : self._end + first] = rows[:first]
        self._a[: k - first] = rows[first:]
        self._end = (self._end + k) % cap
        self._n = min(self._n + k, cap)

    def tail(self, n: int | None = None) -> np.ndarray:
        """The newest ``n`` rows (all without ``n``), oldest first, as a new array."""
        n = self._n if n is None else max(0, min(n, self._n))
        start = (self._end - n) % self.maxlen
        if start + n <= self.maxlen:
            return self._a[start : start + n].copy()
        return np.concatenate((self._a[start:], self._a[: self._end]))

    def unsent(self, n: int, most: int) -> tuple[np.ndarray, int]:
        """The oldest ``most`` of the newest ``n`` rows appended, and how many of the ``n``
        that accounts for (rows the ring has dropped since count as sent: they are gone)."""
        if n <= 0:
            return np.empty((0, self.width)), 0
        dropped = max(0, n - self._n)
        m = max(0, min(n - dropped, most))
        return self.tail(n - dropped)[:m], dropped + m

    def __getitem__(self, i: int) -> tuple:
        n = self._n
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        return _none_for_nan(self._a[(self._end - n + i) % self.maxlen].tolist())

    def __iter__(self) -> Iterator[tuple]:
        for row in self.tail().tolist():
            yield _none_for_nan(row)

"""The deferred statistics' gathering buffer: rows of floats appended a sample at a time
and handed to numpy a block at a time.

:class:`Rows` is the compiled ``mavkin.vehicle._rows.Rows`` where it was built
(:data:`COMPILED`; ``MAVKIN_PURE_PYTHON=1`` forces the reference), else
:class:`PyRows`, the reference, on ``array('d')``. Both take the same parts and give the
same bytes (tests/test_rows_compiled.py).
"""

from __future__ import annotations

import os
from array import array

import numpy as np

try:
    from mavkin.vehicle._rows import Rows as CompiledRows
except ImportError:  # not built (no C compiler)
    CompiledRows = None


class PyRows:
    """A growing buffer of doubles. ``add(*parts)``: each part, a number or a sequence of
    numbers, appended in order (all of them, or none when one is not a number: TypeError);
    ``take()``: what it holds as a bytearray of native doubles, the buffer empty after;
    ``tail(n)``: the last ``n`` as floats; ``len()``: how many it holds."""

    def __init__(self) -> None:
        self._v = array("d")

    def add(self, *parts) -> None:
        start = len(self._v)
        try:
            for i, p in enumerate(parts):
                if isinstance(p, float | int) or not _is_sequence(p):
                    self._v.append(_number(p, i))
                else:
                    self._v.extend([_number(x, i, j) for j, x in enumerate(p)])
        except Exception:  # not a number, or an int too large for a double
            del self._v[start:]
            raise

    def take(self) -> bytearray:
        out = bytearray(self._v.tobytes())
        self._v = array("d")
        return out

    def tail(self, n: int) -> tuple[float, ...]:
        if not 0 <= n <= len(self._v):
            raise ValueError(f"Rows.tail: {n} of the {len(self._v)} held")
        return tuple(self._v[len(self._v) - n :])

    def __len__(self) -> int:
        return len(self._v)


def _is_sequence(p) -> bool:
    # what C's PySequence_Check says of what mavkin passes: indexable with a length, not
    # a mapping (a numpy scalar has __getitem__ but is a number)
    cls = type(p)
    return not isinstance(p, dict) and hasattr(cls, "__getitem__") and hasattr(cls, "__len__")


def _number(x, part: int, item: int | None = None) -> float:
    """``x`` as C's PyFloat_AsDouble takes it (a float, else ``__float__``, else
    ``__index__``): a string is not a number."""
    if isinstance(x, float):
        return x
    cls = type(x)
    if hasattr(cls, "__float__"):
        return cls.__float__(x)
    if hasattr(cls, "__index__"):
        return float(cls.__index__(x))
    where = f"part {part}" if item is None else f"item {item} of part {part}"
    kind = "a number" if item is not None else "a number or a sequence of numbers"
    raise TypeError(f"Rows.add: {where} is not {kind} ({cls.__name__})")


COMPILED = CompiledRows is not None and os.environ.get("MAVKIN_PURE_PYTHON") != "1"
Rows = CompiledRows if COMPILED else PyRows


class RowLayout:
    """Named columns of a gathered row, in the order they are added:
    ``RowLayout(t=1, truth=3)``. ``width`` floats a row; ``columns(v)`` a block's columns
    by name (``(m,)`` for one float, ``(m, w)`` else); ``of(row)`` one row's parts by name."""

    def __init__(self, **widths: int) -> None:
        self.slices: dict[str, int | slice] = {}
        start = 0
        for name, w in widths.items():
            self.slices[name] = start if w == 1 else slice(start, start + w)
            start += w
        self.width = start

    def columns(self, v: np.ndarray) -> dict[str, np.ndarray]:
        return {name: v[:, s] for name, s in self.slices.items()}

    def of(self, row: list) -> dict:
        return {name: row[s] for name, s in self.slices.items()}


def block(rows, m: int, width: int) -> np.ndarray:
    """What ``rows`` holds, ``m`` rows of ``width``, as an ``(m, width)`` array (a
    ValueError when it holds anything else: a row laid out wrongly); the buffer is empty
    after."""
    return np.frombuffer(rows.take(), dtype=float).reshape(m, width)

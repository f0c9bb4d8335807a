"""How long the GPS velocity lags the IMU, chosen from candidates by the velocity changes.

Each candidate delay ``c`` is scored, per pair of GPS fixes at most 1 s apart whose
velocity changes by ``min_dv`` or more (else the candidates cannot be told apart), by how
well our own velocity's change between the two fix times taken ``c`` earlier matches the
GPS's: a change, so that a constant error of our velocity cancels. After ``fixes`` such
pairs the delay is chosen: the least of the parabola through the best candidate's summed
squared difference and its two neighbours' (a velocity change's difference grows with the
square of the delay's error, so the sums are a parabola in the delay; the candidates 0.05
s apart, a receiver's lag between them would otherwise be 0.025 s off). From ``early``
pairs on that parabola's least is in use, before that ``prior``.

Our velocity's changes are taken as the IMU made them (:class:`Corrections`): a velocity
corrected by the GPS fixes of the delay in use would otherwise draw the choice towards
that delay. Horizontal only; NED, m/s, s.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable


class GpsDelay:
    """``fix(t, vel_ned, velocity_at)`` per GPS velocity; ``delay`` (s) is the one in use,
    ``chosen`` once the candidates have been told apart."""

    def __init__(
        self,
        candidates: tuple[float, ...],
        min_dv: float,
        fixes: int,
        prior: float,
        early: int | None = None,
    ) -> None:
        self.candidates = candidates
        self.min_dv = min_dv  # m/s
        self.fixes = fixes
        self.early = fixes if early is None else min(early, fixes)
        self.delay = prior  # s
        self.chosen = False
        self._scores = [0.0] * len(candidates)
        self.pairs = 0  # pairs of fixes scored
        self._last: tuple[float, float, float] | None = None  # (t, vn, ve) of the last fix

    def fix(self, t: float, vel_ned, velocity_at: Callable[[float], tuple | None]) -> None:
        """A GPS velocity at ``t``; ``velocity_at(t)`` our NED velocity then, or None."""
        last, self._last = self._last, (t, vel_ned[0], vel_ned[1])
        if last is None or not 0.0 < t - last[0] <= 1.0:
            return
        dn, de = vel_ned[0] - last[1], vel_ned[1] - last[2]
        if math.hypot(dn, de) < self.min_dv:
            return
        diffs = []
        for c in self.candidates:
            a, b = velocity_at(t - c), velocity_at(last[0] - c)
            if a is None or b is None:
                return  # our history does not reach back: no candidate is scored
            en, ee = dn - (a[0] - b[0]), de - (a[1] - b[1])
            diffs.append(en * en + ee * ee)
        for i, v in enumerate(diffs):
            self._scores[i] += v
        self.pairs += 1
        if self.pairs >= self.early:
            self.delay = vertex(self.candidates, self._scores)
            self.chosen = self.pairs >= self.fixes


class Corrections:
    """The horizontal velocity changes (NED, m/s) the filter's fusions made, by the time
    they were made, kept for ``span`` s: our velocity's history less the corrections
    made before each time is the IMU's own integral, to within a constant."""

    def __init__(self, span: float) -> None:
        self.span = span  # s
        self._sums: deque[tuple[float, float, float]] = deque()  # (t, north, east before it)
        self._n = self._e = 0.0

    def add(self, t: float, dn: float, de: float) -> None:
        """A fusion at ``t`` (s) moved the velocity by ``(dn, de)``."""
        sums = self._sums
        sums.append((t, self._n, self._e))  # with the sum before it
        self._n += dn
        self._e += de
        while sums[0][0] < t - self.span:
            sums.popleft()

    def __len__(self) -> int:
        """Corrections kept (those of the last ``span`` s)."""
        return len(self._sums)

    def before(self, t: float) -> tuple[float, float]:
        """The sum of the corrections made before ``t``: the ones our history's entry at
        ``t`` holds (an entry is kept before that sample's fusions)."""
        n, e = self._n, self._e
        for ti, bn, be in reversed(self._sums):
            if ti < t:
                break
            n, e = bn, be
        return n, e


def vertex(xs: tuple[float, ...], ys: list[float]) -> float:
    """Where the parabola through the least of ``ys`` and its two neighbours is least,
    kept between the neighbours' ``xs``; the least's own ``x`` at either end or when the
    three do not curve upwards."""
    i = min(range(len(ys)), key=ys.__getitem__)
    if i == 0 or i == len(ys) - 1:
        return xs[i]
    x0, x1, x2 = xs[i - 1], xs[i], xs[i + 1]
    y0, y1, y2 = ys[i - 1], ys[i], ys[i + 1]
    # the vertex of the Lagrange parabola through the three points
    num = (x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)
    den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
    if den >= 0.0:  # flat or curving down: no least between them
        return x1
    return min(max(x1 - 0.5 * num / den, x0), x2)

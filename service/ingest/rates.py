"""Message rates and gaps per vehicle and message type."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class RateMeter:
    """Rate of one message stream, from the times it was seen at (s).

    ``rate_hz`` is an exponential average of recent intervals (about the
    last 20 messages); ``mean_rate_hz`` is count over span; ``max_gap_s`` the
    longest interval. A time going backwards (a reboot) adds no interval.
    """

    count: int = 0
    last: float = 0.0
    span: float = 0.0
    avg_interval: float = 0.0
    max_gap: float = 0.0

    def seen(self, t: float) -> None:
        if self.count:
            dt = t - self.last
            if dt >= 0:  # negative across a reboot: no interval to count
                if dt > self.max_gap:
                    self.max_gap = dt
                self.avg_interval = (
                    dt
                    if self.avg_interval == 0
                    else self.avg_interval + 0.05 * (dt - self.avg_interval)
                )
                self.span += dt
        self.last = t
        self.count += 1

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.avg_interval if self.avg_interval > 0 else 0.0

    @property
    def mean_rate_hz(self) -> float:
        return (self.count - 1) / self.span if self.span > 0 and self.count > 1 else 0.0

    def as_dict(self) -> dict:
        return {
            "count": self.count,
            "rate_hz": round(self.rate_hz, 3),
            "mean_rate_hz": round(self.mean_rate_hz, 3),
            "max_gap_s": round(self.max_gap, 3),
            "last_t": self.last,
        }

"""Divergence alarms: an alert when ours and the autopilot's differ beyond a threshold for
a hold time, cleared with hysteresis; and the silence alerts of streams that stop."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from mavkin.vehicle.compare import AXES


@dataclass
class AlertSettings:
    """Divergence alarm thresholds (deg), hold time (s) and hysteresis (fraction of the threshold)."""

    roll_deg: float = 5.0
    pitch_deg: float = 5.0
    yaw_deg: float = 15.0
    hold_s: float = 2.0
    clear_fraction: float = 0.6
    clear_hold_s: float = 1.0
    silence_s: float = 2.0  # one stream silent this long while the other flows
    gps_silence_s: float = 3.0  # no 3-D fix reported this long while the IMU flows (GPS 1-10 Hz)


class DivergenceMonitor:
    """Raises an alert when |error| stays above the axis threshold for ``hold_s``;
    clears it once below ``clear_fraction`` of it for ``clear_hold_s``.

    :meth:`update` returns a list of ``("start"|"end", alert dict)``.
    """

    def __init__(self, settings: AlertSettings, max_closed: int = 1000) -> None:
        self.s = settings
        self.thr = {"roll": settings.roll_deg, "pitch": settings.pitch_deg, "yaw": settings.yaw_deg}
        self._above: dict[str, float | None] = dict.fromkeys(AXES)
        self._below: dict[str, float | None] = dict.fromkeys(AXES)
        self.active: dict[str, dict] = {}
        # the latest closed alerts (a live service runs for weeks), and how many in all
        self.closed: deque[dict] = deque(maxlen=max_closed)
        self.closed_total = 0
        # explain(alert, t) -> fields to add as a divergence alert starts and as it ends
        self.explain: Callable[[dict, float], dict] | None = None

    def update(
        self, t: float, err: tuple[float, float, float], context=None
    ) -> list[tuple[str, dict]]:
        """``context(i, err)``, if given, adds fields to an alert as it starts (axis ``i``)."""
        out = []
        s = self.s
        for i, ax in enumerate(AXES):
            a = abs(err[i])
            thr = self.thr[ax]
            cur = self.active.get(ax)
            if cur is None:
                if a > thr:
                    since = self._above[ax]
                    if since is None:
                        since = self._above[ax] = t
                    if t - since >= s.hold_s:
                        cur = {
                            "start_s": since,
                            "end_s": None,
                            "axis": ax,
                            "peak_deg": round(a, 3),
                            "threshold_deg": thr,
                        }
                        if context is not None:
                            cur.update(context(i, err))
                        if self.explain is not None:
                            cur.update(self.explain(cur, t))
                        self.active[ax] = cur
                        self._below[ax] = None
                        out.append(("start", dict(cur)))
                else:
                    self._above[ax] = None
            else:
                if a > cur["peak_deg"]:
                    cur["peak_deg"] = round(a, 3)
                if a < thr * s.clear_fraction:
                    since = self._below[ax]
                    if since is None:
                        since = self._below[ax] = t
                    if t - since >= s.clear_hold_s:
                        cur["end_s"] = t
                        if self.explain is not None:
                            cur.update(self.explain(cur, t))
                        self._close(cur)
                        del self.active[ax]
                        self._above[ax] = None
                        out.append(("end", dict(cur)))
                else:
                    self._below[ax] = None
        return out

    def raise_silence(self, axis: str, t: float, since: float) -> tuple[str, dict] | None:
        if axis in self.active:
            return None
        cur = {
            "start_s": since,
            "end_s": None,
            "axis": axis,
            "peak_deg": None,
            "silent_s": round(t - since, 3),
        }
        if self.explain is not None:
            cur.update(self.explain(cur, t))
        self.active[axis] = cur
        return ("start", dict(cur))

    def clear_silence(self, axis: str, t: float) -> tuple[str, dict] | None:
        cur = self.active.pop(axis, None)
        if cur is None:
            return None
        cur["end_s"] = t
        cur["silent_s"] = round(t - cur["start_s"], 3)
        if self.explain is not None:
            cur.update(self.explain(cur, t))
        self._close(cur)
        return ("end", dict(cur))

    def _close(self, alert: dict) -> None:
        self.closed.append(alert)
        self.closed_total += 1

    def all_alerts(self) -> list[dict]:
        """Closed and still-open alerts, in start order."""
        return sorted(
            [*self.closed, *(dict(a) for a in self.active.values())], key=lambda a: a["start_s"]
        )

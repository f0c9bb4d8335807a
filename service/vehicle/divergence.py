"""Divergence alarms: an alert when ours and the autopilot's differ beyond what both
believe (``sigma_scale`` sigmas of their difference, the fixed threshold as a floor) for
a hold time, cleared with hysteresis; and the silence alerts of streams that stop."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from mavkin.vehicle.compare import AXES

EPISODE_GAP_S = 30.0  # silences of one kind closer than this are one episode, one alert


@dataclass
class AlertSettings:
    """Divergence alarm thresholds (deg), hold time (s) and hysteresis (fraction of the threshold)."""

    roll_deg: float = 5.0
    pitch_deg: float = 5.0
    yaw_deg: float = 15.0
    hold_s: float = 2.0
    clear_fraction: float = 0.6
    clear_hold_s: float = 1.0
    # the threshold is at least this many sigmas of the difference, sqrt(ours^2 + theirs^2)
    sigma_scale: float = 3.0
    # deg, 1-sigma roll, pitch, yaw of the autopilot's EKF while its innovations are
    # consistent (MAVLink does not send its covariance); scaled up by its test ratios
    autopilot_sigma_deg: tuple[float, float, float] = (0.3, 0.3, 1.5)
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
        self._last_silence: dict[str, dict] = {}  # by kind, the latest silence alert
        self._spell: dict[str, tuple[float, float]] = {}  # open: (since, silent_s before)

    def update(
        self, t: float, err: tuple[float, float, float], context=None, sigmas=None
    ) -> list[tuple[str, dict]]:
        """``context(i, err)``, if given, adds fields to an alert as it starts (axis ``i``).
        ``sigmas()``, if given, returns ``(ours, theirs)``, each three 1-sigma (deg) or
        None: called only where a threshold matters (an error above its floor, an alert
        open), since what raises the threshold can only hold an alert back."""
        out = []
        s = self.s
        thr0 = self.thr
        sig = None
        if sigmas is not None and (
            self.active or abs(err[0]) > thr0["roll"] or abs(err[1]) > thr0["pitch"]
            or abs(err[2]) > thr0["yaw"]
        ):  # fmt: skip
            sig = sigmas()
        for i, ax in enumerate(AXES):
            a = abs(err[i])
            floor = thr = thr0[ax]
            ours = theirs = None
            if sig is not None and sig[0] is not None:
                ours, theirs = sig[0][i], sig[1][i]
                thr = max(floor, s.sigma_scale * math.hypot(ours, theirs))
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
                            "threshold_deg": round(thr, 3),
                            "floor_deg": floor,
                            "our_sigma_deg": None if ours is None else round(ours, 3),
                            "autopilot_sigma_deg": None if theirs is None else round(theirs, 3),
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
        """A stream silent since ``since`` (session s), seen at ``t``. A silence within
        ``EPISODE_GAP_S`` of the end of the last one of its kind is the same episode: that
        alert opens again and counts it (``count``), its ``silent_s`` the sum."""
        if axis in self.active:
            return None
        cur = self._last_silence.get(axis)
        if cur is not None and cur["end_s"] is not None and since - cur["end_s"] <= EPISODE_GAP_S:
            self.closed.remove(cur)
            self.closed_total -= 1
            cur["end_s"] = None
            cur["count"] += 1
        else:
            cur = {
                "start_s": since,
                "end_s": None,
                "axis": axis,
                "peak_deg": None,
                "silent_s": 0.0,
                "count": 1,
            }
        self._spell[axis] = (since, cur["silent_s"])
        cur["silent_s"] = round(cur["silent_s"] + t - since, 3)
        if self.explain is not None:
            cur.update(self.explain(cur, t))
        self.active[axis] = self._last_silence[axis] = cur
        return ("start", dict(cur))

    def clear_silence(self, axis: str, t: float) -> tuple[str, dict] | None:
        cur = self.active.pop(axis, None)
        if cur is None:
            return None
        since, before = self._spell.pop(axis, (cur["start_s"], 0.0))
        cur["end_s"] = t
        cur["silent_s"] = round(before + t - since, 3)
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

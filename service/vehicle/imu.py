"""Which IMU stream feeds the estimators, and its rate."""

from __future__ import annotations

from mavkin.events import ImuSample
from mavkin.kinematics import STANDARD_GRAVITY
from mavkin.kinematics.propagators import quaternion_propagator
from mavkin.mavlink.quirks import GENERIC, Quirks, lowpass_lag_s


class ImuSelector:
    """Picks one IMU message type and one instance; tracks the sample interval.

    ``rate_hz`` (an exponential average of recent intervals) survives a reset,
    so status keeps reporting the rate across a reboot until new samples come.
    Which message is preferred is the autopilot's (:class:`~mavkin.mavlink.quirks.Quirks`
    ``imu_priority``, set by :meth:`prefer` from its heartbeat): a better-ranked message
    takes over when it first comes.
    """

    def __init__(self) -> None:
        self.rate_hz = 0.0
        self.quirks: Quirks = GENERIC
        # s: how long before its stamp a sample describes the vehicle (the autopilot's
        # IMU low-pass, Quirks.imu_lag_s, or its own cutoff where it said it); survives a
        # reset, as the autopilot does
        self.lag = 0.0
        self.lowpass_hz: float | None = None  # the vehicle's own cutoff (INS_GYRO_FILTER)
        self._vehicle_type: int | None = None
        self.reset()

    def prefer(self, quirks: Quirks, vehicle_type: int | None) -> None:
        """Rank the IMU messages as this autopilot family sends them (a stream now ranked
        below another that comes gives way at that one's next sample), and take the lag of
        its samples on a vehicle of ``vehicle_type``."""
        self.quirks = quirks
        self._vehicle_type = vehicle_type
        self._set_lag()

    def set_lowpass(self, hz: float) -> None:
        """The vehicle's own IMU low-pass cutoff (Hz; 0: none), as its parameters say:
        used instead of its family's default where that family low-passes its samples."""
        self.lowpass_hz = max(0.0, hz)
        self._set_lag()

    def _set_lag(self) -> None:
        own, q = self.lowpass_hz, self.quirks
        if own is not None and q.imu_lowpass_hz is not None:
            self.lag = lowpass_lag_s(own) if own > 0 else 0.0
        else:
            self.lag = q.imu_lag_s(self._vehicle_type)

    def lag_summary(self) -> dict | None:
        """The lag our attitude is led by: ``ms``, the cutoff ``lowpass_hz`` and where it is
        from (``"INS_GYRO_FILTER"``, the vehicle's parameter, or ``"default"``, its
        family's); None without a low-pass."""
        if self.quirks.imu_lowpass_hz is None:
            return None
        own = self.lowpass_hz is not None
        hz = self.lowpass_hz if own else self.quirks.imu_lowpass_for(self._vehicle_type)
        return {"ms": round(1e3 * self.lag, 2), "lowpass_hz": hz,
                "from": "INS_GYRO_FILTER" if own else "default"}  # fmt: skip

    def lead(self, q) -> list[float]:
        """Our attitude ``q`` (scalar first), made at the last sample, carried on by its
        body rate for :attr:`lag`: where the vehicle is at the sample's stamp, as the
        autopilot's estimate and truth are (the lag of a low-pass is that of a delay well
        below its cutoff); ``q`` itself without a lag."""
        if self.lag <= 0.0:
            return q
        p = quaternion_propagator(q)
        g = self.gyro
        p.step(g[0], g[1], g[2], self.lag)
        return p.q

    def reset(self) -> None:
        self.source: str | None = None
        self.instance: int | None = None
        self.t: float | None = None  # vehicle time of the last sample used
        self._dt = 0.0
        self.gyro = (0.0, 0.0, 0.0)
        self.accel = (0.0, 0.0, -STANDARD_GRAVITY)

    def unusable_reason(self, min_rate_hz: float) -> str | None:
        """Why gyro integration on this stream means nothing, in words, or None."""
        src = self.source
        if src is None:
            return "no IMU messages (RAW_IMU, SCALED_IMU*, HIGHRES_IMU) from the autopilot"
        rate = self.rate_hz
        if rate and rate < min_rate_hz:
            return (
                f"{src} arrives at {rate:.1f} Hz, below {min_rate_hz:g} Hz: integrating the gyro "
                "at that rate means nothing (ask the autopilot for a higher rate)"
            )
        return None

    def accept(self, ev: ImuSample) -> bool:
        """Whether this sample is the one stream that feeds the estimators."""
        src = ev.source
        cur = self.source
        rank = self.quirks.rank
        if cur is None or rank(src) < rank(cur):
            self.source = cur = src
            self.instance = None  # the instance numbers of another message mean other IMUs
        if src != cur:
            return False
        if self.instance is None:
            self.instance = ev.instance
        return ev.instance == self.instance

    def advance(self, ev: ImuSample) -> float:
        """Take an accepted sample; returns its interval (s, 0 for the first)."""
        dt = 0.0 if self.t is None else ev.t - self.t
        if self.t is not None and dt > 0:
            self._dt = dt if self._dt == 0 else self._dt + 0.05 * (dt - self._dt)
            self.rate_hz = 1.0 / self._dt
        self.t = ev.t
        self.gyro = ev.gyro
        self.accel = ev.accel
        return dt

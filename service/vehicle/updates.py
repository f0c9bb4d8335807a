"""What a vehicle pipeline tells its subscribers: one typed dataclass per kind of update.

Every update has a ``kind`` (its name on the wire: zenoh key, websocket frame
type), the vehicle time ``t`` (s since boot; for an estimate, the time of the
IMU sample it includes) and the host time ``t_host`` (s since the epoch).
Angles are radians, positions metres in local NED about the vehicle's home.

Two families:

- *states* (``estimate``, ``autopilot``, ``error``, ``truth``, ``gps``,
  ``position``, ``status``): a newer one supersedes an older one, so an outlet
  that is behind may keep only the latest of each kind;
- *events* (``alert``, ``reboot``, ``link``, ``filter_ready``,
  ``declination``, ``euler_singular``, ``autopilot_message``): each one matters, so outlets queue them
  and never let a state overwrite them.

``STATE_KINDS`` and ``EVENT_KINDS`` at the end name the two families.

``payload()`` gives the JSON object that zenoh and the web API publish.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import orjson


@dataclass(slots=True)
class Update:
    kind: ClassVar[str] = "update"

    t: float | None
    t_host: float | None
    # built once however many outlets ask (the web store and zenoh both do)
    _payload: dict[str, Any] | None = field(default=None, init=False, repr=False, compare=False)

    def payload(self) -> dict[str, Any]:
        """The JSON object; the same dict on every call, which no one may change."""
        p = self._payload
        if p is None:
            p = self._payload = self.build_payload()
        return p

    def build_payload(self) -> dict[str, Any]:
        # the fields as they are (dataclasses.asdict copies deeply, at 5x the cost): every
        # update is built from fresh values, and no one changes a payload
        d = {n: getattr(self, n) for n in _field_names(type(self))}
        d["kind"] = self.kind
        return d


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _field_names(cls: type) -> tuple[str, ...]:
    names = _FIELD_NAMES.get(cls)
    if names is None:
        names = _FIELD_NAMES[cls] = tuple(f.name for f in fields(cls) if f.name[0] != "_")
    return names


def _attitude(q, roll: float, pitch: float, yaw: float) -> dict[str, Any]:
    return {
        "q": list(q),
        "roll": roll,
        "pitch": pitch,
        "yaw": yaw,
        "roll_deg": math.degrees(roll),
        "pitch_deg": math.degrees(pitch),
        "yaw_deg": math.degrees(yaw),
    }


@dataclass(slots=True)
class AttitudeUpdate(Update):
    """An attitude: ``q`` scalar-first ([NB] = R(q), body FRD to NED) and its 3-2-1 angles."""

    q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    def build_payload(self) -> dict[str, Any]:
        return {"kind": self.kind, "t": self.t, "t_host": self.t_host, **_attitude(
            self.q, self.roll, self.pitch, self.yaw
        )}  # fmt: skip


@dataclass(slots=True)
class EstimateUpdate(AttitudeUpdate):
    """Our own attitude estimate, with the body rates (rad/s) and gyro bias (rad/s) used."""

    kind: ClassVar[str] = "estimate"
    rates: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_ignored: bool = False
    heading_source: str | None = None

    def build_payload(self) -> dict[str, Any]:
        d = AttitudeUpdate.build_payload(self)
        d.update(
            rates=list(self.rates),
            bias=list(self.bias),
            accel_ignored=self.accel_ignored,
            heading_source=self.heading_source,
        )
        return d


@dataclass(slots=True)
class AutopilotUpdate(AttitudeUpdate):
    """The autopilot's attitude, interpolated to the time of our IMU sample ``t``."""

    kind: ClassVar[str] = "autopilot"


@dataclass(slots=True)
class OnboardDcmUpdate(AttitudeUpdate):
    """The autopilot's onboard DCM (AHRS2, AHRS3, DataFlash AHR2), its second estimator, as
    reported (about 10 Hz); ``t`` is the time it arrived at (it carries none)."""

    kind: ClassVar[str] = "onboard_dcm"


@dataclass(slots=True)
class TruthUpdate(AttitudeUpdate):
    """Simulator truth (SIM_STATE, SIMSTATE or mavkin's own simulator)."""

    kind: ClassVar[str] = "truth"


@dataclass(slots=True)
class ErrorUpdate(Update):
    """Own minus autopilot, 3-2-1 angles in degrees (yaw wrapped to (-180, 180])."""

    kind: ClassVar[str] = "error"
    t_session: float = 0.0
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0

    def build_payload(self) -> dict[str, Any]:
        d = Update.build_payload(self)
        d.update(
            roll=math.radians(self.roll_deg),
            pitch=math.radians(self.pitch_deg),
            yaw=math.radians(self.yaw_deg),
        )
        return d


@dataclass(slots=True)
class GpsUpdate(Update):
    """A new GPS fix: ``lat``/``lon`` in degrees, ``alt`` m (MSL), ``ned`` m about home."""

    kind: ClassVar[str] = "gps"
    lat: float = 0.0
    lon: float = 0.0
    alt: float = 0.0
    ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vel_ned: tuple[float | None, float | None, float | None] | None = None
    fix_type: int = 0
    satellites: int | None = None


@dataclass(slots=True)
class PositionUpdate(Update):
    """Dead reckoning at a GPS fix, before it restarts: north, east (m) about home."""

    kind: ClassVar[str] = "position"
    planar: tuple[float, float] = (0.0, 0.0)
    strapdown: tuple[float, float, float] = (0.0, 0.0, 0.0)
    outage: bool = False  # GPS hidden from the estimators (a drill)


@dataclass(slots=True)
class StatusUpdate(Update):
    """A snapshot of link, rates and estimator health (about 1 Hz)."""

    kind: ClassVar[str] = "status"
    status: dict[str, Any] = field(default_factory=dict)

    def build_payload(self) -> dict[str, Any]:
        return {"kind": self.kind, "t": self.t, "t_host": self.t_host, **self.status}


@dataclass(slots=True)
class AlertUpdate(Update):
    """A divergence or silence alert starting (``state`` "start") or ending ("end")."""

    kind: ClassVar[str] = "alert"
    state: str = "start"
    alert: dict[str, Any] = field(default_factory=dict)

    def build_payload(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "t": self.t,
            "t_host": self.t_host,
            "state": self.state,
            **self.alert,
        }


@dataclass(slots=True)
class RebootUpdate(Update):
    """The vehicle rebooted (its boot clock went back): estimators restart, a new segment."""

    kind: ClassVar[str] = "reboot"
    segment: int = 0
    t_before: float = 0.0


@dataclass(slots=True)
class LinkUpdate(Update):
    """The link to the vehicle went ``up`` or ``lost``."""

    kind: ClassVar[str] = "link"
    state: str = "up"
    detail: str = ""


@dataclass(slots=True)
class FilterReadyUpdate(Update):
    """Our filter finished initialising."""

    kind: ClassVar[str] = "filter_ready"


@dataclass(slots=True)
class DeclinationUpdate(Update):
    """The heading reference was set: magnetic declination (deg) and where it came from."""

    kind: ClassVar[str] = "declination"
    declination_deg: float = 0.0
    source: str = ""


@dataclass(slots=True)
class EulerSingularUpdate(Update):
    """The gyro-only 3-2-1 Euler propagator passed its singularity (pitch near +-90 deg)."""

    kind: ClassVar[str] = "euler_singular"
    pitch_deg: float = 0.0


@dataclass(slots=True)
class AutopilotMessageUpdate(Update):
    """A line of the autopilot's timeline: a STATUSTEXT, or a change of its EKF flags or
    sensor health (``source``), at session time ``t_s``; ``severity`` as MAV_SEVERITY."""

    kind: ClassVar[str] = "autopilot_message"
    t_s: float = 0.0
    source: str = ""
    severity: int = 6
    text: str = ""


@dataclass(slots=True)
class ForgottenUpdate(Update):
    """The vehicle is no longer followed: its pipeline, history and track are freed.
    ``reason`` "silent": it sent nothing for ``silent_s`` (host time), and ``summary`` is
    what is kept of it (its flight summary and running metrics, as in the last status);
    "rewind": the log it came from is replayed again from its start."""

    kind: ClassVar[str] = "forgotten"
    silent_s: float = 0.0
    summary: dict[str, Any] = field(default_factory=dict)
    reason: str = "silent"


class Decimator:
    """Lets one update through per ``1/rate`` s of session time, on a grid (0: all)."""

    def __init__(self, rate_hz: float) -> None:
        self.period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self._next = -1e9

    def due(self, ts: float) -> bool:
        p = self.period
        if p == 0.0:
            return True
        # with room for rounding, so that 200 Hz gives exactly 50 Hz, never 40
        if ts < self._next - 1e-4 * p:
            return False
        self._next += p
        if self._next <= ts:  # the first one, or after a gap: restart the grid
            self._next = ts + p
        return True


class Muted(Decimator):
    """Lets nothing through: a batch (analyze) has no one to send states to."""

    def __init__(self) -> None:
        super().__init__(0.0)

    def due(self, ts: float) -> bool:
        return False


STATE_KINDS = (
    "estimate", "autopilot", "onboard_dcm", "error", "truth", "gps", "position", "status",
)  # fmt: skip
EVENT_KINDS = (
    "alert", "reboot", "link", "filter_ready", "declination", "euler_singular",
    "autopilot_message", "forgotten",
)  # fmt: skip


# numpy scalars (a log's values) as numbers, int keys as strings, as json.dumps does
_ORJSON = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def to_json(payload: dict[str, Any]) -> str:
    """Compact JSON of a payload; a NaN or infinity (not JSON) goes out as null.

    orjson, at a seventh of json.dumps' cost: every zenoh put and websocket frame is
    encoded here, tens of them per vehicle a second. It writes NaN as null itself; what
    it cannot encode (an integer over 64 bits) takes json.dumps' way, which raises
    TypeError for what neither can."""
    try:
        return orjson.dumps(payload, option=_ORJSON).decode()
    except TypeError:
        return json.dumps(_finite_or_none(payload), separators=(",", ":"))


def to_json_bytes(payload: dict[str, Any]) -> bytes:
    """:func:`to_json` as bytes, for a response body (no decode and encode again)."""
    try:
        return orjson.dumps(payload, option=_ORJSON)
    except TypeError:
        return json.dumps(_finite_or_none(payload), separators=(",", ":")).encode()


def _finite_or_none(v: Any) -> Any:
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite_or_none(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite_or_none(x) for x in v]
    return v

"""Ingestion: raw MAVLink bytes (or pre-decoded log records) -> typed SI events per vehicle.

Units are converted and values checked in one place (:mod:`mavkin.ingest.handlers`,
:mod:`mavkin.ingest.checks`; units in :mod:`mavkin.events`). This module holds the
stream's state: framing, which sender is a vehicle's autopilot, each vehicle's
boot clock and message rates, and the counts. Dirty input is normal here: bad
frames are counted by cause in :class:`~mavkin.mavlink.framing.FramingStats`, out-of-range or non-finite values are
rejected and counted in ``IngestStats.rejected``, and messages from senders
that are not the vehicle's autopilot are counted but not turned into
estimator events. A vehicle's boot clock jumping backwards is a reboot: a
:class:`~mavkin.events.Reboot` event starts a new segment.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from mavkin.counting import BoundedCounter
from mavkin.events import (
    Event,
    Heartbeat,
    ImuSample,
    Reboot,
)
from mavkin.ingest import imu as _imu_handlers  # noqa: F401 (they register on import)
from mavkin.ingest.checks import (
    EPOCH_THRESHOLD_S,
    REBOOT_BACKSTEP_S,
    AccelAtRest,
    event_problem,
    mag_problem,
)
from mavkin.ingest.handlers import HANDLERS
from mavkin.ingest.rates import RateMeter
from mavkin.ingest.reports import REPORT_MSGS, TextAssembler
from mavkin.mavlink.framing import Frame, Framer
from mavkin.mavlink.messages import (
    MAV_AUTOPILOT_INVALID,
    MAV_COMP_ID_AUTOPILOT1,
    MAV_TYPE_GCS,
    MSG_NAME,
)
from mavkin.mavlink.quirks import GENERIC, Quirks, describe, quirks_for
from mavkin.mavlink.signing import SignatureChecker

ESTIMATOR_MSGS = frozenset(
    {
        "RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU", "ATTITUDE",
        "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "GPS_INPUT", "VFR_HUD",
        "LOCAL_POSITION_NED", "SIMSTATE", "SIM_STATE", "AHRS2", "AHRS3",
    }
)  # fmt: skip


MAX_SENDERS = 256  # (sysid, compid) pairs followed for sequence loss; a sender picks them


@dataclass
class VehicleClock:
    """Per-vehicle state of ingestion: the autopilot's component, its boot clock, segment."""

    sysid: int
    autopilot_compid: int | None = None
    vehicle_type: int | None = None
    autopilot: int | None = None
    t: float | None = None
    segment: int = 0
    reboots: int = 0
    rates: dict[str, RateMeter] = field(default_factory=dict)
    last_heartbeat_host: float | None = None
    last_host: float | None = None
    texts: TextAssembler = field(default_factory=TextAssembler)  # STATUSTEXT chunks
    # ATTITUDE seen since boot: an ATTITUDE_QUATERNION is then its copy (superseded)
    euler_stream: bool = False
    # AUTOPILOT_VERSION's (major, minor, patch) and release type, once it came
    firmware: tuple[int, int, int] | None = None
    firmware_kind: str | None = None
    quirks: Quirks = GENERIC  # of the autopilot its heartbeat names
    # fields that failed a physics check: "MSG.field" -> [count, the latest problem]
    field_checks: dict[str, list] = field(default_factory=dict)
    rest: dict = field(default_factory=dict)  # IMU message -> checks.AccelAtRest

    def field_problem(self, key: str, problem: str) -> None:
        """Count a field (``"HIGHRES_IMU.mag"``) that failed a physics check."""
        entry = self.field_checks.get(key)
        if entry is None:
            if len(self.field_checks) >= 32:  # keys are ours, but bound them all the same
                return
            entry = self.field_checks[key] = [0, problem]
        entry[0] += 1
        entry[1] = problem

    def autopilot_report(self) -> dict:
        """The autopilot as identified (family, firmware) and the quirks mavkin applies."""
        return {
            "name": describe(self.autopilot, self.firmware, self.firmware_kind),
            "family": self.quirks.family,
            "firmware": None if self.firmware is None else ".".join(map(str, self.firmware)),
            "quirks": list(self.quirks.notes),
            "imu_stamp": self.quirks.imu_stamp,
        }


@dataclass
class IngestStats:
    """Counts of everything ingestion saw besides framing: messages by type, rejects by
    cause, messages from non-autopilot senders (by ``"sysid/compid"``)."""

    messages: Counter = field(default_factory=Counter)
    rejected: BoundedCounter = field(default_factory=BoundedCounter)
    other_senders: BoundedCounter = field(default_factory=BoundedCounter)
    decode_errors: BoundedCounter = field(default_factory=BoundedCounter)
    signing: BoundedCounter = field(default_factory=BoundedCounter)  # rejected, by cause
    events: int = 0
    # messages decoded, checked and clocked but not made events: a copy of another
    # message the pipelines would drop (ATTITUDE_QUATERNION beside ATTITUDE), by type
    superseded: Counter = field(default_factory=Counter)
    untracked_frames: int = 0  # from senders past MAX_SENDERS: not in ``seq``
    # per sender (sysid, compid): [last sequence number, frames received, frames lost]
    seq: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "messages": dict(self.messages.most_common()),
            "sequence": {
                f"{a}/{b}": {"received": v[1], "lost": v[2]}
                for (a, b), v in sorted(self.seq.items())
            },
            "rejected": dict(self.rejected),
            "other_senders": dict(self.other_senders.most_common()),
            "decode_errors": dict(self.decode_errors),
            "superseded": dict(self.superseded),
            "signing_rejected": dict(self.signing),
            "events": self.events,
            "untracked_frames": self.untracked_frames,
        }


class Ingestor:
    """Turns MAVLink bytes into events. Not thread-safe: one per stream.

    ``feed(data, t_host)`` takes any chunk of bytes (a UDP datagram, a tlog
    record's packet, a serial read); ``ingest_frame`` one framed message;
    ``ingest_event`` a pre-decoded event from a log that is not MAVLink
    (DataFlash, ULog) so that it passes the same checks and clocks.
    ``on_frame`` (if given) is called with every good frame, for recording.
    """

    def __init__(
        self,
        on_frame: Callable[[Frame, float], None] | None = None,
        signed_only: bytes | None = None,
    ) -> None:
        """``signed_only``: a MAVLink 2 signing key; frames not signed with it (or replayed)
        are counted in ``stats.signing`` by cause and go no further than ``on_frame``."""
        self._key = signed_only
        self.on_frame = on_frame
        self.rewind()
        # a live link's streams wanted of an autopilot (MAV_AUTOPILOT -> [(message, Hz)]):
        # the link report then names those that do not come at their rate
        self.wanted: Callable[[int | None], list[tuple[str, float]]] | None = None

    def rewind(self) -> None:
        """As new: framing, counts, vehicle clocks and signing streams (a replayed log that
        starts again is read as the first time)."""
        self._signatures = SignatureChecker(self._key) if self._key else None
        self.framer = Framer()
        self.stats = IngestStats()
        self.vehicles: dict[int, VehicleClock] = {}
        self._seq = self.stats.seq

    # ------------------------------------------------------------------ input

    def feed(self, data: bytes, t_host: float) -> list[Event]:
        out: list[Event] = []
        for frame in self.framer.feed(data):
            self.ingest_frame(frame, t_host, out)
        return out

    def flush(self, t_host: float) -> list[Event]:
        """End of stream: frames left behind a truncated candidate, then counts settled."""
        out: list[Event] = []
        for frame in self.framer.flush():
            self.ingest_frame(frame, t_host, out)
        for veh in self.vehicles.values():
            for ev in veh.texts.flush(veh.sysid):  # a long text cut by the end of the stream
                self.emit(veh, "STATUSTEXT", ev, out)
        return out

    def ingest_frame(self, frame: Frame, t_host: float, out: list[Event]) -> None:
        if self.on_frame is not None:
            self.on_frame(frame, t_host)
        if self._signatures is not None:
            cause = self._signatures.check(frame)
            if cause is not None:
                self.stats.signing.add(cause)
                return
        st = self._seq.get((frame.sysid, frame.compid))
        if st is None:
            if len(self._seq) < MAX_SENDERS:
                self._seq[(frame.sysid, frame.compid)] = [frame.seq, 1, 0]
            else:
                self.stats.untracked_frames += 1
        else:
            gap = (frame.seq - st[0] - 1) & 0xFF
            if gap < 128:  # a larger jump is a restart or reordering, not a loss
                st[2] += gap
            st[0] = frame.seq
            st[1] += 1
        name = MSG_NAME[frame.msgid]
        self.stats.messages[name] += 1
        handler = HANDLERS.get(frame.msgid)
        if handler is None:
            return
        sysid, compid = frame.sysid, frame.compid
        veh = None
        if frame.msgid != 0:  # HEARTBEAT is always handled: it also picks the autopilot
            veh = self._vehicle_for(name, sysid, compid)
            if veh is False:
                return
        try:
            handler(self, frame.payload, sysid, compid, t_host, veh, out)
        except Exception as exc:  # a malformed payload must never stop ingestion
            self.stats.decode_errors.add(f"{name}: {type(exc).__name__}")

    def _vehicle_for(self, name: str, sysid: int, compid: int) -> VehicleClock | None | bool:
        """The vehicle a message from ``sysid/compid`` belongs to; ``False`` when it comes
        from a sender that is not the vehicle's autopilot (counted, not used)."""
        veh = self.vehicles.get(sysid)
        if name in ESTIMATOR_MSGS or name in REPORT_MSGS or name == "COMMAND_ACK":
            if veh is None:
                if compid != MAV_COMP_ID_AUTOPILOT1 or name == "COMMAND_ACK":
                    self.stats.other_senders.add(f"{sysid}/{compid}")
                    return False
                veh = self._vehicle(sysid)
            ap = veh.autopilot_compid
            if name != "COMMAND_ACK" and compid != (MAV_COMP_ID_AUTOPILOT1 if ap is None else ap):
                self.stats.other_senders.add(f"{sysid}/{compid}")
                return False
        return veh

    def ingest_event(self, ev: Event, out: list[Event]) -> None:
        """Take a pre-decoded event (DataFlash/ULog replay) through clocks and checks."""
        veh = self._vehicle(ev.sysid)
        if isinstance(ev, Heartbeat):
            self.heartbeat_vehicle(ev.sysid, ev.compid, ev)
            out.append(ev)
            return
        if veh.autopilot_compid is None:
            veh.autopilot_compid = ev.compid
        name = type(ev).__name__
        problem = event_problem(ev)
        if problem is not None:
            self.stats.rejected.add(f"{name}: {problem}")
            return
        if isinstance(ev, ImuSample) and not self._imu_fields(veh, ev):
            return
        self.clock(veh, ev.t, ev.t_host, ev.sysid, ev.compid, out)
        self.emit(veh, name, ev, out)

    def _imu_fields(self, veh: VehicleClock, ev: ImuSample) -> bool:
        """The physics checks of a pre-decoded IMU sample's fields, as the frame handlers
        make them: False when its accelerometer is off scale (the sample is dropped); a
        magnetometer that is not the Earth's field is removed from it."""
        rest = veh.rest.get(ev.source)
        if rest is None:
            rest = veh.rest[ev.source] = AccelAtRest()
        problem = rest.take(ev.gyro, ev.accel)
        if problem is not None:
            veh.field_problem(f"{ev.source}.accel", problem)
            self.reject(ev.source, "accelerometer scale")
            return False
        if ev.mag is not None:
            problem = mag_problem(ev.mag)
            if problem is not None:
                veh.field_problem(f"{ev.source}.mag", problem)
                self.reject(ev.source, "magnetometer")
                ev.mag = None
        return True

    # ---------------------------------------------------------------- helpers

    def _vehicle(self, sysid: int) -> VehicleClock:
        veh = self.vehicles.get(sysid)
        if veh is None:
            veh = self.vehicles[sysid] = VehicleClock(sysid)
        return veh

    def heartbeat_vehicle(self, sysid: int, compid: int, hb: Heartbeat) -> VehicleClock | None:
        if hb.autopilot == MAV_AUTOPILOT_INVALID or hb.vehicle_type == MAV_TYPE_GCS:
            return self.vehicles.get(sysid)
        veh = self._vehicle(sysid)
        if veh.autopilot_compid is None or veh.autopilot_compid == compid:
            veh.autopilot_compid = compid
            veh.vehicle_type = hb.vehicle_type
            if veh.autopilot != hb.autopilot:
                veh.autopilot = hb.autopilot
                veh.quirks = quirks_for(hb.autopilot, veh.firmware)
        return veh

    def clock(self, veh, t: float | None, t_host, sysid, compid, out) -> float:
        """Advance the vehicle's boot clock with a message time; detect reboots."""
        # 0 means "no time yet" (e.g. GPS_RAW_INT before the first fix), and UNIX
        # time is another clock: neither may move the boot clock.
        if not t or t >= EPOCH_THRESHOLD_S:
            return veh.t if veh.t is not None else 0.0
        if veh.t is not None and t < veh.t - REBOOT_BACKSTEP_S:
            veh.segment += 1
            veh.reboots += 1
            veh.euler_stream = False
            out.append(Reboot(sysid, compid, t, t_host, veh.t, veh.segment))
        if veh.t is None or t > veh.t or veh.t - t > REBOOT_BACKSTEP_S:
            veh.t = t
        return t

    def seen(self, veh: VehicleClock, name: str, t: float, t_host: float) -> None:
        """A message ``name`` of the vehicle at its time ``t``: its rate, the vehicle's last
        message (host time)."""
        meter = veh.rates.get(name)
        if meter is None:
            meter = veh.rates[name] = RateMeter()
        meter.seen(t)
        veh.last_host = t_host

    def emit(self, veh: VehicleClock, name: str, ev: Event, out: list[Event]) -> None:
        self.seen(veh, name, ev.t, ev.t_host)
        self.stats.events += 1
        out.append(ev)

    def link_report(self, sysid: int) -> dict:
        """What the link from one vehicle looks like: message rates (Hz, by vehicle time),
        its autopilot's frames received and lost (sequence numbers), the stream's bad
        frames by cause, and host times (s since the epoch) of the last heartbeat and message."""
        veh = self.vehicles.get(sysid)
        if veh is None:
            return {}
        seq = self._seq.get((sysid, veh.autopilot_compid)) if veh.autopilot_compid else None
        fs = self.framer.stats
        return {
            "rates_hz": {n: round(m.rate_hz, 2) for n, m in sorted(veh.rates.items())},
            "received": seq[1] if seq else 0,
            "lost": seq[2] if seq else 0,
            "last_heartbeat_host": veh.last_heartbeat_host,
            "last_message_host": veh.last_host,
            "bad_frames": {
                "bad_crc": sum(fs.bad_crc.values()),
                "unknown_msgid": sum(fs.unknown_msgid.values()),
                "bad_header": fs.bad_header,
                "junk_bytes": fs.junk_bytes,
            },
            "rejected": sum(self.stats.rejected.values()),
            "decode_errors": sum(self.stats.decode_errors.values()),
            "field_checks": {
                k: {"count": n, "problem": text} for k, (n, text) in veh.field_checks.items()
            },
            "autopilot": veh.autopilot_report(),
            **({} if self.wanted is None else {"streams_lacking": self._lacking(veh)}),
        }

    def _lacking(self, veh: VehicleClock) -> list[dict]:
        """The wanted streams that come at under 90 % of their rate (vehicle time), or not
        at all, with the rate they come at."""
        out = []
        for name, hz in self.wanted(veh.autopilot):
            meter = veh.rates.get(name)
            rate = meter.rate_hz if meter is not None else 0.0
            if rate < 0.9 * hz:
                out.append({"message": name, "wanted_hz": hz, "rate_hz": round(rate, 2)})
        return out

    def supersede(self, veh: VehicleClock, name: str, t: float, t_host: float) -> None:
        """A message :meth:`seen` like an event but not made one: another message carries
        the same thing."""
        self.seen(veh, name, t, t_host)
        self.stats.superseded[name] += 1

    def reject(self, name: str, cause: str) -> None:
        self.stats.rejected.add(f"{name}: {cause}")

"""Ingestion: raw MAVLink bytes (or pre-decoded log records) -> typed SI events per vehicle.

One place converts units and checks values (see :mod:`service.events` for the
units). Dirty input is normal here: bad frames are counted by cause in
:class:`~service.framing.FramingStats`, out-of-range or non-finite values are
rejected and counted in ``IngestStats.rejected``, and messages from senders
that are not the vehicle's autopilot are counted but not turned into
estimator events. A vehicle's boot clock jumping backwards is a reboot: a
:class:`~service.events.Reboot` event starts a new segment.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from mavkin.events import (
    AttitudeReport,
    CommandAck,
    Event,
    GlobalPosition,
    GpsFix,
    Heartbeat,
    ImuSample,
    LocalPosition,
    Reboot,
    Speed,
    Truth,
)
from mavkin.ingest.rates import RateMeter
from mavkin.kinematics import STANDARD_GRAVITY
from mavkin.mavlink.decode import decoder
from mavkin.mavlink.framing import Frame, Framer
from mavkin.mavlink.messages import (
    MAV_AUTOPILOT_INVALID,
    MAV_COMP_ID_AUTOPILOT1,
    MAV_TYPE_GCS,
    MSG_NAME,
)

# RAW_IMU/SCALED_IMU accel is in mG of standard gravity (ArduPilot's GRAVITY_MSS)
G = STANDARD_GRAVITY
MG = G * 1e-3
MRAD = 1e-3
MGAUSS = 1e-3
DEG = math.pi / 180.0
DEGE7 = 1e-7 * DEG
CDEG = 0.01 * DEG
UINT16_MAX = 65535

# time_usec above this (s) is UNIX time, not time since boot (ArduPilot's GPS_RAW_INT).
EPOCH_THRESHOLD_S = 1e9
# A boot clock that goes back by more than this (s) is a reboot, not jitter between streams.
REBOOT_BACKSTEP_S = 2.0
MAX_GYRO = 40.0  # rad/s: beyond any MEMS gyro's range (2000 deg/s = 34.9 rad/s)
MAX_ACCEL = 32 * G  # beyond the int16 mG range of RAW_IMU
MAX_MAG = 10.0  # gauss

ESTIMATOR_MSGS = frozenset(
    {
        "RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU", "ATTITUDE",
        "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "GPS_INPUT", "VFR_HUD",
        "LOCAL_POSITION_NED", "SIMSTATE", "SIM_STATE",
    }
)  # fmt: skip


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


@dataclass
class IngestStats:
    """Counts of everything ingestion saw besides framing: messages by type, rejects by
    cause, messages from non-autopilot senders (by ``"sysid/compid"``)."""

    messages: Counter = field(default_factory=Counter)
    rejected: Counter = field(default_factory=Counter)
    other_senders: Counter = field(default_factory=Counter)
    decode_errors: Counter = field(default_factory=Counter)
    events: int = 0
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
            "events": self.events,
        }


def _imu_problem(gyro, accel) -> str | None:
    """Why an IMU sample (rad/s, m/s^2) cannot be used, or None."""
    if not _finite(*gyro, *accel):
        return "non-finite"
    if (
        max(abs(gyro[0]), abs(gyro[1]), abs(gyro[2])) > MAX_GYRO
        or max(abs(accel[0]), abs(accel[1]), abs(accel[2])) > MAX_ACCEL
    ):
        return "out of range"
    return None


def _attitude_problem(roll: float, pitch: float, yaw: float, rates) -> str | None:
    """Why a reported attitude (rad, rad/s) cannot be used, or None."""
    if not _finite(roll, pitch, yaw, *rates) or abs(pitch) > 1.6 or abs(roll) > 7 or abs(yaw) > 7:
        return "out of range"
    return None


def _finite(*values: float) -> bool:
    for v in values:
        if not math.isfinite(v):
            return False
    return True


class Ingestor:
    """Turns MAVLink bytes into events. Not thread-safe: one per stream.

    ``feed(data, t_host)`` takes any chunk of bytes (a UDP datagram, a tlog
    record's packet, a serial read); ``ingest_frame`` one framed message;
    ``ingest_event`` a pre-decoded event from a log that is not MAVLink
    (DataFlash, ULog) so that it passes the same checks and clocks.
    ``on_frame`` (if given) is called with every good frame, for recording.
    """

    def __init__(self, on_frame: Callable[[Frame, float], None] | None = None) -> None:
        self.framer = Framer()
        self.stats = IngestStats()
        self.vehicles: dict[int, VehicleClock] = {}
        self.on_frame = on_frame
        self._seq = self.stats.seq
        self._handlers: dict[int, Callable] = {}
        self._build_handlers()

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
        return out

    def ingest_frame(self, frame: Frame, t_host: float, out: list[Event]) -> None:
        if self.on_frame is not None:
            self.on_frame(frame, t_host)
        st = self._seq.get((frame.sysid, frame.compid))
        if st is None:
            self._seq[(frame.sysid, frame.compid)] = [frame.seq, 1, 0]
        else:
            gap = (frame.seq - st[0] - 1) & 0xFF
            if gap < 128:  # a larger jump is a restart or reordering, not a loss
                st[2] += gap
            st[0] = frame.seq
            st[1] += 1
        name = MSG_NAME[frame.msgid]
        self.stats.messages[name] += 1
        handler = self._handlers.get(frame.msgid)
        if handler is None:
            return
        sysid, compid = frame.sysid, frame.compid
        veh = None
        if frame.msgid != 0:  # HEARTBEAT is always handled: it also picks the autopilot
            veh = self._vehicle_for(name, sysid, compid)
            if veh is False:
                return
        try:
            handler(frame.payload, sysid, compid, t_host, veh, out)
        except Exception as exc:  # a malformed payload must never stop ingestion
            self.stats.decode_errors[f"{name}: {type(exc).__name__}"] += 1

    def _vehicle_for(self, name: str, sysid: int, compid: int) -> VehicleClock | None | bool:
        """The vehicle a message from ``sysid/compid`` belongs to; ``False`` when it comes
        from a sender that is not the vehicle's autopilot (counted, not used)."""
        veh = self.vehicles.get(sysid)
        if name in ESTIMATOR_MSGS or name == "COMMAND_ACK":
            if veh is None:
                if compid != MAV_COMP_ID_AUTOPILOT1 or name == "COMMAND_ACK":
                    self.stats.other_senders[f"{sysid}/{compid}"] += 1
                    return False
                veh = self._vehicle(sysid)
            ap = veh.autopilot_compid
            if name != "COMMAND_ACK" and compid != (MAV_COMP_ID_AUTOPILOT1 if ap is None else ap):
                self.stats.other_senders[f"{sysid}/{compid}"] += 1
                return False
        return veh

    def ingest_event(self, ev: Event, out: list[Event]) -> None:
        """Take a pre-decoded event (DataFlash/ULog replay) through clocks and checks."""
        veh = self._vehicle(ev.sysid)
        if isinstance(ev, Heartbeat):
            self._heartbeat_vehicle(ev.sysid, ev.compid, ev)
            out.append(ev)
            return
        if veh.autopilot_compid is None:
            veh.autopilot_compid = ev.compid
        name = type(ev).__name__
        problem = self._problem(ev)
        if problem is not None:
            self.stats.rejected[f"{name}: {problem}"] += 1
            return
        self._clock(veh, ev.t, ev.t_host, ev.sysid, ev.compid, out)
        self._emit(veh, name, ev, out)

    # ---------------------------------------------------------------- helpers

    def _vehicle(self, sysid: int) -> VehicleClock:
        veh = self.vehicles.get(sysid)
        if veh is None:
            veh = self.vehicles[sysid] = VehicleClock(sysid)
        return veh

    def _heartbeat_vehicle(self, sysid: int, compid: int, hb: Heartbeat) -> VehicleClock | None:
        if hb.autopilot == MAV_AUTOPILOT_INVALID or hb.vehicle_type == MAV_TYPE_GCS:
            return self.vehicles.get(sysid)
        veh = self._vehicle(sysid)
        if veh.autopilot_compid is None or veh.autopilot_compid == compid:
            veh.autopilot_compid = compid
            veh.vehicle_type = hb.vehicle_type
            veh.autopilot = hb.autopilot
        return veh

    def _clock(self, veh, t: float | None, t_host, sysid, compid, out) -> float:
        """Advance the vehicle's boot clock with a message time; detect reboots."""
        # 0 means "no time yet" (e.g. GPS_RAW_INT before the first fix), and UNIX
        # time is another clock: neither may move the boot clock.
        if not t or t >= EPOCH_THRESHOLD_S:
            return veh.t if veh.t is not None else 0.0
        if veh.t is not None and t < veh.t - REBOOT_BACKSTEP_S:
            veh.segment += 1
            veh.reboots += 1
            out.append(Reboot(sysid, compid, t, t_host, veh.t, veh.segment))
        if veh.t is None or t > veh.t or veh.t - t > REBOOT_BACKSTEP_S:
            veh.t = t
        return t

    def _emit(self, veh: VehicleClock, name: str, ev: Event, out: list[Event]) -> None:
        meter = veh.rates.get(name)
        if meter is None:
            meter = veh.rates[name] = RateMeter()
        meter.seen(ev.t)
        self.stats.events += 1
        out.append(ev)

    def _reject(self, name: str, cause: str) -> None:
        self.stats.rejected[f"{name}: {cause}"] += 1

    @staticmethod
    def _problem(ev: Event) -> str | None:
        """Why a pre-decoded event cannot be used (the frame handlers check the same), or None."""
        if isinstance(ev, ImuSample):
            return _imu_problem(ev.gyro, ev.accel)
        if isinstance(ev, AttitudeReport):
            return _attitude_problem(ev.roll, ev.pitch, ev.yaw, ev.rates)
        if isinstance(ev, GpsFix | GlobalPosition):
            if not _finite(ev.lat, ev.lon, ev.alt) or abs(ev.lat) > math.pi / 2:
                return "out of range"
        return None

    # ------------------------------------------------------------- handlers

    def _build_handlers(self) -> None:
        h = self._handlers

        def imu(
            msgname: str, instance: int | None, time_field: str, acc: float, gyr: float, mag: float
        ):
            fields = [
                time_field,
                "xacc",
                "yacc",
                "zacc",
                "xgyro",
                "ygyro",
                "zgyro",
                "xmag",
                "ymag",
                "zmag",
            ]
            if instance is None:
                fields.append("id")
            msgid, dec = decoder(msgname, *fields)
            tscale = 1e-6 if time_field == "time_usec" else 1e-3

            def handle(payload, sysid, compid, t_host, veh, out):
                v = dec(payload)
                gyro = (v[4] * gyr, v[5] * gyr, v[6] * gyr)
                accel = (v[1] * acc, v[2] * acc, v[3] * acc)
                problem = _imu_problem(gyro, accel)
                if problem is not None:
                    return self._reject(msgname, problem)
                m = (v[7] * mag, v[8] * mag, v[9] * mag)
                if not _finite(*m) or max(abs(m[0]), abs(m[1]), abs(m[2])) > MAX_MAG:
                    m = None
                elif m == (0.0, 0.0, 0.0):
                    m = None  # no magnetometer
                t = self._clock(veh, v[0] * tscale, t_host, sysid, compid, out)
                inst = instance if instance is not None else int(v[10])
                self._emit(
                    veh,
                    msgname,
                    ImuSample(sysid, compid, t, t_host, gyro, accel, m, inst, msgname),
                    out,
                )

            h[msgid] = handle

        imu("RAW_IMU", None, "time_usec", MG, MRAD, MGAUSS)
        imu("SCALED_IMU", 0, "time_boot_ms", MG, MRAD, MGAUSS)
        imu("SCALED_IMU2", 1, "time_boot_ms", MG, MRAD, MGAUSS)
        imu("SCALED_IMU3", 2, "time_boot_ms", MG, MRAD, MGAUSS)
        imu("HIGHRES_IMU", None, "time_usec", 1.0, 1.0, 1.0)

        msgid, dec_hb = decoder(
            "HEARTBEAT",
            "type",
            "autopilot",
            "base_mode",
            "custom_mode",
            "system_status",
            "mavlink_version",
        )

        def heartbeat(payload, sysid, compid, t_host, _veh, out):
            v = dec_hb(payload)
            known = self.vehicles.get(sysid)
            t = known.t if known is not None and known.t is not None else 0.0
            hb = Heartbeat(sysid, compid, t, t_host, v[0], v[1], v[2], v[3], v[4], v[5])
            veh = self._heartbeat_vehicle(sysid, compid, hb)
            if veh is not None and veh.autopilot_compid == compid:
                self._emit(veh, "HEARTBEAT", hb, out)
            else:
                self.stats.other_senders[f"{sysid}/{compid}"] += 1
                out.append(hb)  # links still want to see every heartbeat

        h[msgid] = heartbeat

        msgid, dec_att = decoder(
            "ATTITUDE",
            "time_boot_ms",
            "roll",
            "pitch",
            "yaw",
            "rollspeed",
            "pitchspeed",
            "yawspeed",
        )

        def attitude(payload, sysid, compid, t_host, veh, out):
            ms, r, p, y, wr, wp, wy = dec_att(payload)
            if _attitude_problem(r, p, y, (wr, wp, wy)) is not None:
                return self._reject("ATTITUDE", "out of range")
            t = self._clock(veh, ms * 1e-3, t_host, sysid, compid, out)
            ev = AttitudeReport(sysid, compid, t, t_host, r, p, y, (wr, wp, wy), None, "ATTITUDE")
            self._emit(veh, "ATTITUDE", ev, out)

        h[msgid] = attitude

        msgid, dec_aq = decoder(
            "ATTITUDE_QUATERNION",
            "time_boot_ms",
            "q1",
            "q2",
            "q3",
            "q4",
            "rollspeed",
            "pitchspeed",
            "yawspeed",
        )

        def attitude_q(payload, sysid, compid, t_host, veh, out):
            ms, w, x, y, z, wr, wp, wy = dec_aq(payload)
            n = math.sqrt(w * w + x * x + y * y + z * z)
            if not _finite(n, wr, wp, wy) or abs(n - 1.0) > 0.1:
                return self._reject("ATTITUDE_QUATERNION", "not a unit quaternion")
            if w < 0:
                n = -n
            w, x, y, z = w / n, x / n, y / n, z / n
            # 3-2-1 angles of [NB] = R(q) (MAVLink: body to NED)
            roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
            pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
            yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
            t = self._clock(veh, ms * 1e-3, t_host, sysid, compid, out)
            ev = AttitudeReport(
                sysid,
                compid,
                t,
                t_host,
                roll,
                pitch,
                yaw,
                (wr, wp, wy),
                (w, x, y, z),
                "ATTITUDE_QUATERNION",
            )
            self._emit(veh, "ATTITUDE_QUATERNION", ev, out)

        h[msgid] = attitude_q

        msgid, dec_gpi = decoder(
            "GLOBAL_POSITION_INT",
            "time_boot_ms",
            "lat",
            "lon",
            "alt",
            "relative_alt",
            "vx",
            "vy",
            "vz",
            "hdg",
        )

        def global_pos(payload, sysid, compid, t_host, veh, out):
            ms, lat, lon, alt, rel, vx, vy, vz, hdg = dec_gpi(payload)
            if lat == 0 and lon == 0:
                return self._reject("GLOBAL_POSITION_INT", "no position")
            if abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000:
                return self._reject("GLOBAL_POSITION_INT", "out of range")
            t = self._clock(veh, ms * 1e-3, t_host, sysid, compid, out)
            ev = GlobalPosition(
                sysid, compid, t, t_host, lat * DEGE7, lon * DEGE7, alt * 1e-3, rel * 1e-3,
                (vx * 0.01, vy * 0.01, vz * 0.01), None if hdg == UINT16_MAX else hdg * CDEG,
            )  # fmt: skip
            self._emit(veh, "GLOBAL_POSITION_INT", ev, out)

        h[msgid] = global_pos

        msgid, dec_gps = decoder(
            "GPS_RAW_INT", "time_usec", "fix_type", "lat", "lon", "alt", "vel", "cog", "satellites_visible",
            "h_acc", "v_acc",
        )  # fmt: skip

        def gps_raw(payload, sysid, compid, t_host, veh, out):
            us, fix, lat, lon, alt, vel, cog, sats, hacc, vacc = dec_gps(payload)
            if abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000:
                return self._reject("GPS_RAW_INT", "out of range")
            # GPS_RAW_INT.time_usec is the receiver's clock (UNIX time on ArduPilot,
            # offset by seconds on some vehicles), not the boot clock.
            t = self._clock(veh, None, t_host, sysid, compid, out)
            gs = None if vel == UINT16_MAX else vel * 0.01
            course = None if cog == UINT16_MAX else cog * CDEG
            vel_ned = None
            if gs is not None and course is not None:
                # ground speed and course only: the down velocity is unknown
                vel_ned = (gs * math.cos(course), gs * math.sin(course), None)
            ev = GpsFix(
                sysid, compid, t, t_host, lat * DEGE7, lon * DEGE7, alt * 1e-3, vel_ned, gs, course, fix,
                hacc * 1e-3 if hacc else None, vacc * 1e-3 if vacc else None, None if sats == 255 else sats,
                "GPS_RAW_INT",
            )  # fmt: skip
            self._emit(veh, "GPS_RAW_INT", ev, out)

        h[msgid] = gps_raw

        msgid, dec_gin = decoder(
            "GPS_INPUT", "time_usec", "fix_type", "lat", "lon", "alt", "vn", "ve", "vd", "horiz_accuracy",
            "vert_accuracy", "satellites_visible",
        )  # fmt: skip

        def gps_input(payload, sysid, compid, t_host, veh, out):
            us, fix, lat, lon, alt, vn, ve, vd, hacc, vacc, sats = dec_gin(payload)
            if not _finite(alt, vn, ve, vd) or abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000:
                return self._reject("GPS_INPUT", "out of range")
            t = self._clock(veh, None, t_host, sysid, compid, out)  # receiver clock, as above
            ev = GpsFix(
                sysid, compid, t, t_host, lat * DEGE7, lon * DEGE7, alt, (vn, ve, vd), math.hypot(vn, ve),
                math.atan2(ve, vn) if math.hypot(vn, ve) > 0.5 else None, fix, hacc or None, vacc or None,
                sats, "GPS_INPUT",
            )  # fmt: skip
            self._emit(veh, "GPS_INPUT", ev, out)

        h[msgid] = gps_input

        msgid, dec_vfr = decoder("VFR_HUD", "airspeed", "groundspeed", "heading", "climb")

        def vfr(payload, sysid, compid, t_host, veh, out):
            air, gs, hdg, climb = dec_vfr(payload)
            if not _finite(air, gs, climb) or gs < 0 or gs > 200:
                return self._reject("VFR_HUD", "out of range")
            t = self._clock(veh, None, t_host, sysid, compid, out)
            self._emit(
                veh, "VFR_HUD", Speed(sysid, compid, t, t_host, gs, air, hdg * DEG, climb), out
            )

        h[msgid] = vfr

        msgid, dec_lp = decoder(
            "LOCAL_POSITION_NED", "time_boot_ms", "x", "y", "z", "vx", "vy", "vz"
        )

        def local_pos(payload, sysid, compid, t_host, veh, out):
            ms, x, y, z, vx, vy, vz = dec_lp(payload)
            if not _finite(x, y, z, vx, vy, vz):
                return self._reject("LOCAL_POSITION_NED", "non-finite")
            t = self._clock(veh, ms * 1e-3, t_host, sysid, compid, out)
            self._emit(
                veh,
                "LOCAL_POSITION_NED",
                LocalPosition(sysid, compid, t, t_host, (x, y, z), (vx, vy, vz)),
                out,
            )

        h[msgid] = local_pos

        msgid, dec_ss = decoder(
            "SIMSTATE",
            "roll",
            "pitch",
            "yaw",
            "xacc",
            "yacc",
            "zacc",
            "xgyro",
            "ygyro",
            "zgyro",
            "lat",
            "lng",
        )

        def simstate(payload, sysid, compid, t_host, veh, out):
            r, p, y, ax, ay, az, gx, gy, gz, lat, lng = dec_ss(payload)
            if not _finite(r, p, y, ax, ay, az, gx, gy, gz):
                return self._reject("SIMSTATE", "non-finite")
            t = self._clock(veh, None, t_host, sysid, compid, out)
            ev = Truth(
                sysid, compid, t, t_host, r, p, y, None, (gx, gy, gz), (ax, ay, az), lat * DEGE7, lng * DEGE7,
                None, None, "SIMSTATE",
            )  # fmt: skip
            self._emit(veh, "SIMSTATE", ev, out)

        h[msgid] = simstate

        msgid, dec_sim = decoder(
            "SIM_STATE", "q1", "q2", "q3", "q4", "roll", "pitch", "yaw", "xacc", "yacc", "zacc", "xgyro",
            "ygyro", "zgyro", "lat", "lon", "alt", "vn", "ve", "vd", "lat_int", "lon_int",
        )  # fmt: skip

        def sim_state(payload, sysid, compid, t_host, veh, out):
            v = dec_sim(payload)
            if not _finite(*v[:19]):
                return self._reject("SIM_STATE", "non-finite")
            t = self._clock(veh, None, t_host, sysid, compid, out)
            if v[19] or v[20]:
                lat, lon = v[19] * DEGE7, v[20] * DEGE7
            else:
                lat, lon = v[13] * DEG, v[14] * DEG
            ev = Truth(
                sysid, compid, t, t_host, v[4], v[5], v[6], (v[0], v[1], v[2], v[3]), (v[10], v[11], v[12]),
                (v[7], v[8], v[9]), lat, lon, v[15], (v[16], v[17], v[18]), "SIM_STATE",
            )  # fmt: skip
            self._emit(veh, "SIM_STATE", ev, out)

        h[msgid] = sim_state

        msgid, dec_ack = decoder("COMMAND_ACK", "command", "result")

        def command_ack(payload, sysid, compid, t_host, veh, out):
            command, result = dec_ack(payload)
            t = veh.t if veh is not None and veh.t is not None else 0.0
            out.append(CommandAck(sysid, compid, t, t_host, command, result))

        h[msgid] = command_ack

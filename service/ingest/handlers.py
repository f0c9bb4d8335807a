"""One handler per MAVLink message mavkin consumes: payload -> typed SI event.

Each handler decodes the fields it needs (one ``struct`` unpack, see
:mod:`mavkin.mavlink.decode`), converts units once, checks the values, and
hands the event to the ingestor (``ing.clock`` for the vehicle's boot clock,
``ing.emit`` to count and output it, ``ing.reject`` for an implausible value).
The ingestor calls each one inside a guard that counts any exception by
message, so a handler never stops ingestion.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from mavkin.events import (
    AttitudeReport,
    CommandAck,
    GlobalPosition,
    GpsFix,
    Heartbeat,
    LocalPosition,
    Speed,
    Truth,
)
from mavkin.ingest.checks import (
    CDEG,
    DEG,
    DEGE7,
    UINT16_MAX,
    attitude_problem,
    finite,
    fix_time,
)
from mavkin.kinematics.scalar import quat_to_attitude
from mavkin.mavlink.decode import decoder

if TYPE_CHECKING:
    from mavkin.ingest.ingestor import Ingestor

Handler = Callable[..., None]
HANDLERS: dict[int, Handler] = {}  # by message id


msgid, dec_hb = decoder(
    "HEARTBEAT",
    "type",
    "autopilot",
    "base_mode",
    "custom_mode",
    "system_status",
    "mavlink_version",
)


def heartbeat(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, _veh, out: list
) -> None:
    v = dec_hb(payload)
    known = ing.vehicles.get(sysid)
    t = known.t if known is not None and known.t is not None else 0.0
    hb = Heartbeat(sysid, compid, t, t_host, v[0], v[1], v[2], v[3], v[4], v[5])
    veh = ing.heartbeat_vehicle(sysid, compid, hb)
    if veh is not None and veh.autopilot_compid == compid:
        veh.last_heartbeat_host = t_host
        ing.emit(veh, "HEARTBEAT", hb, out)
    else:
        ing.stats.other_senders.add(f"{sysid}/{compid}")
        out.append(hb)  # links still want to see every heartbeat


HANDLERS[msgid] = heartbeat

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


def attitude(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    ms, r, p, y, wr, wp, wy = dec_att(payload)
    if attitude_problem(r, p, y, (wr, wp, wy)) is not None:
        return ing.reject("ATTITUDE", "out of range")
    t = ing.clock(veh, ms * 1e-3, t_host, sysid, compid, out)
    ev = AttitudeReport(sysid, compid, t, t_host, r, p, y, (wr, wp, wy), None, "ATTITUDE")
    ing.emit(veh, "ATTITUDE", ev, out)
    veh.euler_stream = True


HANDLERS[msgid] = attitude


def onboard_dcm(msgname: str):
    """AHRS2 / AHRS3: the autopilot's secondary estimator (ArduPilot's onboard DCM). No time
    field: it takes the time of the message before it, as ArduPilot sends it right after
    the attitude of its cycle."""
    msgid, dec = decoder(msgname, "roll", "pitch", "yaw")

    def handle(
        ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
    ) -> None:
        r, p, y = dec(payload)
        if attitude_problem(r, p, y, ()) is not None:
            return ing.reject(msgname, "out of range")
        t = ing.clock(veh, None, t_host, sysid, compid, out)
        ev = AttitudeReport(sysid, compid, t, t_host, r, p, y, (0.0, 0.0, 0.0), None, msgname)
        ing.emit(veh, msgname, ev, out)

    HANDLERS[msgid] = handle


onboard_dcm("AHRS2")
onboard_dcm("AHRS3")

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


def attitude_q(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    ms, w, x, y, z, wr, wp, wy = dec_aq(payload)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not finite(n, wr, wp, wy) or abs(n - 1.0) > 0.1:
        return ing.reject("ATTITUDE_QUATERNION", "not a unit quaternion")
    t = ing.clock(veh, ms * 1e-3, t_host, sysid, compid, out)
    if veh.euler_stream:
        # ATTITUDE comes too, and is the reference (AutopilotComparator.accept): this copy
        # would be dropped by the pipeline, a fifth of a SITL link's events
        return ing.supersede(veh, "ATTITUDE_QUATERNION", t, t_host)
    if w < 0:
        n = -n
    w, x, y, z = w / n, x / n, y / n, z / n
    roll, pitch, yaw = quat_to_attitude(w, x, y, z)  # [NB] = R(q): MAVLink's body to NED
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
    ing.emit(veh, "ATTITUDE_QUATERNION", ev, out)


HANDLERS[msgid] = attitude_q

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


def global_pos(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    ms, lat, lon, alt, rel, vx, vy, vz, hdg = dec_gpi(payload)
    if lat == 0 and lon == 0:
        return ing.reject("GLOBAL_POSITION_INT", "no position")
    if abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000:
        return ing.reject("GLOBAL_POSITION_INT", "out of range")
    t = ing.clock(veh, ms * 1e-3, t_host, sysid, compid, out)
    ev = GlobalPosition(
        sysid, compid, t, t_host, lat * DEGE7, lon * DEGE7, alt * 1e-3, rel * 1e-3,
        (vx * 0.01, vy * 0.01, vz * 0.01), None if hdg == UINT16_MAX else hdg * CDEG,
    )  # fmt: skip
    ing.emit(veh, "GLOBAL_POSITION_INT", ev, out)


HANDLERS[msgid] = global_pos

msgid, dec_gps = decoder(
    "GPS_RAW_INT", "time_usec", "fix_type", "lat", "lon", "alt", "vel", "cog", "satellites_visible",
    "h_acc", "v_acc", "eph",
)  # fmt: skip


def gps_raw(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    us, fix, lat, lon, alt, vel, cog, sats, hacc, vacc, eph = dec_gps(payload)
    if abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000:
        return ing.reject("GPS_RAW_INT", "out of range")
    # the fix's own stamp never moves the boot clock: a receiver's time that stopped
    # or is UNIX time would make a reboot of it
    t = fix_time(us * 1e-6, ing.clock(veh, None, t_host, sysid, compid, out))
    gs = None if vel == UINT16_MAX else vel * 0.01
    course = None if cog == UINT16_MAX else cog * CDEG
    vel_ned = None
    if gs is not None and course is not None:
        # ground speed and course only: the down velocity is unknown
        vel_ned = (gs * math.cos(course), gs * math.sin(course), None)
    ev = GpsFix(
        sysid, compid, t, t_host, lat * DEGE7, lon * DEGE7, alt * 1e-3, vel_ned, gs, course, fix,
        hacc * 1e-3 if hacc else None, vacc * 1e-3 if vacc else None, None if sats == 255 else sats,
        "GPS_RAW_INT", us * 1e-6 if us else None, None if eph == UINT16_MAX else eph * 0.01,
    )  # fmt: skip
    ing.emit(veh, "GPS_RAW_INT", ev, out)


HANDLERS[msgid] = gps_raw

msgid, dec_gin = decoder(
    "GPS_INPUT", "time_usec", "fix_type", "lat", "lon", "alt", "vn", "ve", "vd", "horiz_accuracy",
    "vert_accuracy", "satellites_visible",
)  # fmt: skip


def gps_input(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    us, fix, lat, lon, alt, vn, ve, vd, hacc, vacc, sats = dec_gin(payload)
    if not finite(alt, vn, ve, vd) or abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000:
        return ing.reject("GPS_INPUT", "out of range")
    t = ing.clock(veh, None, t_host, sysid, compid, out)  # receiver clock, as above
    ev = GpsFix(
        sysid, compid, t, t_host, lat * DEGE7, lon * DEGE7, alt, (vn, ve, vd), math.hypot(vn, ve),
        math.atan2(ve, vn) if math.hypot(vn, ve) > 0.5 else None, fix, hacc or None, vacc or None,
        sats, "GPS_INPUT", us * 1e-6 if us else None,
    )  # fmt: skip
    ing.emit(veh, "GPS_INPUT", ev, out)


HANDLERS[msgid] = gps_input

msgid, dec_vfr = decoder("VFR_HUD", "airspeed", "groundspeed", "heading", "climb")


def vfr(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    air, gs, hdg, climb = dec_vfr(payload)
    if not finite(air, gs, climb) or gs < 0 or gs > 200:
        return ing.reject("VFR_HUD", "out of range")
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    ing.emit(veh, "VFR_HUD", Speed(sysid, compid, t, t_host, gs, air, hdg * DEG, climb), out)


HANDLERS[msgid] = vfr

msgid, dec_lp = decoder("LOCAL_POSITION_NED", "time_boot_ms", "x", "y", "z", "vx", "vy", "vz")


def local_pos(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    ms, x, y, z, vx, vy, vz = dec_lp(payload)
    if not finite(x, y, z, vx, vy, vz):
        return ing.reject("LOCAL_POSITION_NED", "non-finite")
    t = ing.clock(veh, ms * 1e-3, t_host, sysid, compid, out)
    ing.emit(
        veh,
        "LOCAL_POSITION_NED",
        LocalPosition(sysid, compid, t, t_host, (x, y, z), (vx, vy, vz)),
        out,
    )


HANDLERS[msgid] = local_pos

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


def simstate(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    r, p, y, ax, ay, az, gx, gy, gz, lat, lng = dec_ss(payload)
    if not finite(r, p, y, ax, ay, az, gx, gy, gz):
        return ing.reject("SIMSTATE", "non-finite")
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    ev = Truth(
        sysid, compid, t, t_host, r, p, y, None, (gx, gy, gz), (ax, ay, az), lat * DEGE7, lng * DEGE7,
        None, None, "SIMSTATE",
    )  # fmt: skip
    ing.emit(veh, "SIMSTATE", ev, out)


HANDLERS[msgid] = simstate

msgid, dec_sim = decoder(
    "SIM_STATE", "q1", "q2", "q3", "q4", "roll", "pitch", "yaw", "xacc", "yacc", "zacc", "xgyro",
    "ygyro", "zgyro", "lat", "lon", "alt", "vn", "ve", "vd", "lat_int", "lon_int",
)  # fmt: skip


def sim_state(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    v = dec_sim(payload)
    if not finite(*v[:19]):
        return ing.reject("SIM_STATE", "non-finite")
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    if v[19] or v[20]:
        lat, lon = v[19] * DEGE7, v[20] * DEGE7
    else:
        lat, lon = v[13] * DEG, v[14] * DEG
    ev = Truth(
        sysid, compid, t, t_host, v[4], v[5], v[6], (v[0], v[1], v[2], v[3]), (v[10], v[11], v[12]),
        (v[7], v[8], v[9]), lat, lon, v[15], (v[16], v[17], v[18]), "SIM_STATE",
    )  # fmt: skip
    ing.emit(veh, "SIM_STATE", ev, out)


HANDLERS[msgid] = sim_state

msgid, dec_ack = decoder("COMMAND_ACK", "command", "result")


def command_ack(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    command, result = dec_ack(payload)
    t = veh.t if veh is not None and veh.t is not None else 0.0
    out.append(CommandAck(sysid, compid, t, t_host, command, result))


HANDLERS[msgid] = command_ack

"""The IMU messages' handlers (RAW_IMU, SCALED_IMU*, HIGHRES_IMU): one registration each in
:data:`mavkin.ingest.handlers.HANDLERS`, with the physics checks of every field
(:mod:`mavkin.ingest.checks`) and the autopilot's quirks (:mod:`mavkin.mavlink.quirks`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from mavkin.events import ImuSample
from mavkin.ingest.checks import (
    MG,
    MGAUSS,
    MRAD,
    AccelAtRest,
    imu_problem,
    mag_problem,
)
from mavkin.ingest.handlers import HANDLERS
from mavkin.mavlink.decode import decoder

if TYPE_CHECKING:
    from mavkin.ingest.ingestor import Ingestor


def imu(msgname: str, instance: int | None, time_field: str, acc: float, gyr: float, mag: float):
    """Register the handler of one IMU message. ``acc``, ``gyr``, ``mag``: SI units (m/s^2,
    rad/s, gauss) per unit on the wire as the spec says; the vehicle's quirks
    (:mod:`mavkin.mavlink.quirks`) may say otherwise for HIGHRES_IMU's magnetometer."""
    fields = [time_field, "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag"]
    if instance is None:
        fields.append("id")
    msgid, dec = decoder(msgname, *fields)
    tscale = 1e-6 if time_field == "time_usec" else 1e-3
    highres = msgname == "HIGHRES_IMU"
    mag_key, accel_key = f"{msgname}.mag", f"{msgname}.accel"

    def handle(
        ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
    ) -> None:
        v = dec(payload)
        if not (v[1] or v[2] or v[3] or v[4] or v[5] or v[6]):
            # ArduPilot sends SCALED_IMU2/3 for a compass with no IMU of that number
            # behind it: accelerometer and gyro zero. No sample, and no fault either.
            return ing.reject(msgname, "no accelerometer or gyro (all zero)")
        gyro = (v[4] * gyr, v[5] * gyr, v[6] * gyr)
        accel = (v[1] * acc, v[2] * acc, v[3] * acc)
        problem = imu_problem(gyro, accel)
        if problem is not None:
            veh.field_problem(f"{msgname}.gyro/accel", problem)
            return ing.reject(msgname, problem)
        rest = veh.rest.get(msgname)
        if rest is None:
            rest = veh.rest[msgname] = AccelAtRest()
        problem = rest.take(gyro, accel)
        if problem is not None:
            veh.field_problem(accel_key, problem)
            return ing.reject(msgname, "accelerometer scale")
        ms = veh.quirks.highres_mag_gauss if highres else mag
        m = (v[7] * ms, v[8] * ms, v[9] * ms)
        if m == (0.0, 0.0, 0.0):
            m = None  # no magnetometer
        else:
            problem = mag_problem(m)
            if problem is not None:
                veh.field_problem(mag_key, problem)
                ing.reject(msgname, "magnetometer")
                m = None  # the sample's gyro and accelerometer are still good
        t = ing.clock(veh, v[0] * tscale, t_host, sysid, compid, out)
        inst = instance if instance is not None else int(v[10])
        ing.emit(
            veh,
            msgname,
            ImuSample(sysid, compid, t, t_host, gyro, accel, m, inst, msgname),
            out,
        )

    HANDLERS[msgid] = handle


imu("RAW_IMU", None, "time_usec", MG, MRAD, MGAUSS)
imu("SCALED_IMU", 0, "time_boot_ms", MG, MRAD, MGAUSS)
imu("SCALED_IMU2", 1, "time_boot_ms", MG, MRAD, MGAUSS)
imu("SCALED_IMU3", 2, "time_boot_ms", MG, MRAD, MGAUSS)
imu("HIGHRES_IMU", None, "time_usec", 1.0, 1.0, 1.0)

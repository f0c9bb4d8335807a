"""Minimal writers of DataFlash (.bin) and ULog (.ulg) files for tests, from simulator data.

They follow the published formats (ArduPilot's LogStructure FMT records; PX4's
ULog file format) closely enough for pymavlink's DFReader and pyulog to read.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from mavkin import kinematics as k
from mavkin.sim import HOME, Simulator
from mavkin.sim.sensors import EARTH_FIELD_NED


def sim_samples(scenario="square", seconds=60.0, rate=50.0, seed=1):
    sim = Simulator(scenario=scenario, seed=seed, imu_rate=rate)
    t = np.arange(0.0, seconds, 1.0 / rate)
    tr = sim.truth(t)
    mag = np.einsum("nij,j->ni", tr["dcm"], EARTH_FIELD_NED)
    g, a, m, _ = sim._imu.measure(tr["gyro"], tr["accel"], mag, 1.0 / rate)
    lat, lon, alt = k.ned_to_geodetic(tr["pos"], *HOME)
    return t + 1.0, tr, g, a, m, (lat, lon, alt)


def write_dataflash(path, scenario="square", seconds=60.0):
    t, tr, g, a, m, (lat, lon, alt) = sim_samples(scenario, seconds)
    formats = {
        129: ("IMU", "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ"),
        130: ("ATT", "Qfff", "TimeUS,Roll,Pitch,Yaw"),
        131: ("GPS", "QBBLLffff", "TimeUS,I,Status,Lat,Lng,Alt,Spd,GCrs,VZ"),
        132: ("MAG", "QBhhh", "TimeUS,I,MagX,MagY,MagZ"),
        133: ("SIM", "Qfff", "TimeUS,Roll,Pitch,Yaw"),
    }
    pyfmt = {"Q": "Q", "B": "B", "f": "f", "L": "i", "h": "h"}
    out = bytearray()

    def rec(mtype, fmt, *values):
        out.extend(
            b"\xa3\x95"
            + bytes([mtype])
            + struct.pack("<" + "".join(pyfmt[c] for c in fmt), *values)
        )

    for mtype, (name, fmt, cols) in formats.items():
        length = 3 + struct.calcsize("<" + "".join(pyfmt[c] for c in fmt))
        out.extend(
            b"\xa3\x95\x80"
            + struct.pack("<BB4s16s64s", mtype, length, name.encode(), fmt.encode(), cols.encode())
        )
    euler = np.degrees(k.quat_to_euler(tr["q"], "321"))
    for i in range(t.size):
        us = int(t[i] * 1e6)
        rec(132, "QBhhh", us, 0, *(int(round(v * 1000)) for v in m[i]))
        rec(129, "QBffffff", us, 0, *g[i], *a[i])
        rec(133, "Qfff", us, euler[i, 2], euler[i, 1], euler[i, 0])
        if i % 2 == 0:
            rec(130, "Qfff", us, euler[i, 2], euler[i, 1], euler[i, 0])
        if i % 10 == 0:
            v = tr["vel"][i]
            rec(
                131,
                "QBBLLffff",
                us,
                0,
                3,
                int(round(math.degrees(lat[i]) * 1e7)),
                int(round(math.degrees(lon[i]) * 1e7)),
                float(alt[i]),
                float(math.hypot(v[0], v[1])),
                float(math.degrees(math.atan2(v[1], v[0])) % 360),
                float(v[2]),
            )
    with open(path, "wb") as f:
        f.write(out)
    return str(path)


def _ulog_msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


# EKF2's innovations as PX4 1.11 on logs them, and as 1.10 and before did: the same ten
# floats (GPS velocity NED, position NED, magnetometer xyz, heading) under other names
INNOVATION_TOPICS = {
    "estimator_innovations": "float[2] gps_hvel;float gps_vvel;float[2] gps_hpos;"
    "float gps_vpos;float[3] mag_field;float heading;",
    "ekf2_innovations": "float[6] vel_pos_innov;float[3] mag_innov;float heading_innov;",
}
# what each innovations record holds, times 1 on even records and 2 on odd ones
INNOVATIONS = (0.3, -0.4, 0.2, 1.2, 0.5, -0.7, 0.003, -0.004, 0.012, 0.02)


def write_ulog(path, scenario="square", seconds=60.0, mag_in="vehicle_magnetometer",
               innovations=None):  # fmt: skip
    """``mag_in``: where the magnetometer is, as PX4 versions log it:
    ``vehicle_magnetometer`` (``magnetometer_ga``), ``sensor_combined`` (its own
    ``magnetometer_ga`` fields, older logs), ``sensor_mag`` (``x``, ``y``, ``z``) or
    ``none``. ``innovations``: a topic of :data:`INNOVATION_TOPICS` to log
    :data:`INNOVATIONS` in at 5 Hz, or None."""
    t, tr, g, a, m, (lat, lon, alt) = sim_samples(scenario, seconds)
    sc = "uint64_t timestamp;float[3] gyro_rad;float[3] accelerometer_m_s2;"
    mag_topic, mag_fields = {
        "vehicle_magnetometer": ("vehicle_magnetometer", "float[3] magnetometer_ga;"),
        "sensor_mag": ("sensor_mag", "float x;float y;float z;"),
        "sensor_combined": ("unused_mag", "float[3] unused;"),
        "none": ("unused_mag", "float[3] unused;"),  # no magnetometer at all
    }[mag_in]
    if mag_in == "sensor_combined":
        sc += "float[3] magnetometer_ga;"
    formats = [
        ("sensor_combined", sc),
        ("vehicle_attitude", "uint64_t timestamp;float[4] q;"),
        (mag_topic, "uint64_t timestamp;" + mag_fields),
        (
            "vehicle_gps_position",
            "uint64_t timestamp;int32_t lat;int32_t lon;int32_t alt;float vel_n_m_s;float vel_e_m_s;float vel_d_m_s;uint8_t fix_type;uint8_t satellites_used;",
        ),
    ]
    if innovations is not None:
        formats.append((innovations, "uint64_t timestamp;" + INNOVATION_TOPICS[innovations]))
    out = bytearray(b"ULog\x01\x12\x35\x00" + struct.pack("<Q", 0))
    for name, fields in formats:
        out += _ulog_msg(b"F", f"{name}:{fields}".encode())
    for msg_id, (name, _) in enumerate(formats):
        out += _ulog_msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())
    for i in range(t.size):
        us = int(t[i] * 1e6)
        if mag_in == "sensor_combined":
            out += _ulog_msg(b"D", struct.pack("<HQ3f3f3f", 0, us, *g[i], *a[i], *m[i]))
        else:
            out += _ulog_msg(b"D", struct.pack("<HQ3f3f", 0, us, *g[i], *a[i]))
            out += _ulog_msg(b"D", struct.pack("<HQ3f", 2, us, *m[i]))
        if i % 2 == 0:
            out += _ulog_msg(b"D", struct.pack("<HQ4f", 1, us, *tr["q"][i]))
        if i % 10 == 0 and innovations is not None:
            scale = 1 + (i // 10) % 2
            out += _ulog_msg(b"D", struct.pack("<HQ10f", 4, us, *(scale * x for x in INNOVATIONS)))
        if i % 10 == 0:
            v = tr["vel"][i]
            out += _ulog_msg(
                b"D",
                struct.pack(
                    "<HQiiifffBB",
                    3,
                    us,
                    int(round(math.degrees(lat[i]) * 1e7)),
                    int(round(math.degrees(lon[i]) * 1e7)),
                    int(round(alt[i] * 1000)),
                    *v,
                    3,
                    12,
                ),
            )
    with open(path, "wb") as f:
        f.write(out)
    return str(path)

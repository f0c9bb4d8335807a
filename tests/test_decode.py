"""Our decode fast path gives exactly pymavlink's values, field by field."""

import struct

import pytest
from mavkin.mavlink.decode import decoder
from mavkin.mavlink.framing import Framer
from mavkin.mavlink.messages import MSG_NAME
from mavkin.sim import Simulator
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .conftest import shared_log

HOT = {
    "RAW_IMU": (
        "time_usec",
        "xacc",
        "yacc",
        "zacc",
        "xgyro",
        "ygyro",
        "zgyro",
        "xmag",
        "ymag",
        "zmag",
    ),
    "SCALED_IMU2": ("time_boot_ms", "xacc", "ygyro", "zmag"),
    "HIGHRES_IMU": ("time_usec", "xacc", "ygyro", "zmag", "fields_updated"),
    "ATTITUDE": ("time_boot_ms", "roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
    "ATTITUDE_QUATERNION": ("time_boot_ms", "q1", "q2", "q3", "q4", "rollspeed"),
    "GLOBAL_POSITION_INT": (
        "time_boot_ms",
        "lat",
        "lon",
        "alt",
        "relative_alt",
        "vx",
        "vy",
        "vz",
        "hdg",
    ),
    "GPS_RAW_INT": (
        "time_usec",
        "fix_type",
        "lat",
        "lon",
        "alt",
        "vel",
        "cog",
        "satellites_visible",
        "h_acc",
    ),
    "VFR_HUD": ("airspeed", "groundspeed", "heading", "climb"),
    "SIMSTATE": ("roll", "pitch", "yaw", "xacc", "xgyro", "lat", "lng"),
    "SIM_STATE": ("q1", "roll", "xacc", "xgyro", "lat", "lon", "alt", "vn", "lat_int"),
    "HEARTBEAT": ("type", "autopilot", "base_mode", "custom_mode", "system_status"),
}


def check_frames(frames):
    decoders = {name: decoder(name, *fields) for name, fields in HOT.items()}
    by_id = {msgid: (name, dec) for name, (msgid, dec) in decoders.items()}
    parser = mavlink.MAVLink(None)
    checked = {}
    for f in frames:
        if f.msgid not in by_id:
            continue
        name, dec = by_id[f.msgid]
        ours = dec(f.payload)
        ref = parser.decode(bytearray(f.raw))
        theirs = tuple(getattr(ref, field) for field in HOT[name])
        assert ours == theirs, name  # identical, not approximately
        checked[name] = checked.get(name, 0) + 1
    return checked


def test_identical_to_pymavlink_on_simulator_stream():
    raw = [b for _, b in Simulator(scenario="fixed-wing", seed=2).frames(5)]
    raw += [b for _, b in Simulator(scenario="hover", imu_message="HIGHRES_IMU").frames(2)]
    fr = Framer()
    frames = fr.feed(b"".join(raw)) + fr.flush()
    checked = check_frames(frames)
    for name in (
        "RAW_IMU",
        "HIGHRES_IMU",
        "ATTITUDE",
        "ATTITUDE_QUATERNION",
        "SIM_STATE",
        "GPS_RAW_INT",
        "VFR_HUD",
    ):
        assert checked.get(name, 0) > 0


@pytest.mark.parametrize(
    "log", ["copter_guided_square.tlog", "copter_real_cmac_dronekit_flight.tlog"]
)
def test_identical_to_pymavlink_on_real_logs(log):
    data = open(shared_log(log), "rb").read()
    fr = Framer()
    frames = fr.feed(data) + fr.flush()
    checked = check_frames(frames)
    assert checked.get("RAW_IMU", 0) > 1000 and checked.get("ATTITUDE", 0) > 1000


def test_truncated_mavlink2_payload_is_zero_padded():
    # MAVLink 2 drops trailing zero bytes: the decoder must see the zeros again
    a = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = a.attitude_encode(1000, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0)
    raw = msg.pack(a)
    assert raw[1] < 28  # truncated on the wire
    fr = Framer()
    (f,) = fr.feed(raw)
    msgid, dec = decoder("ATTITUDE", "time_boot_ms", "roll", "yawspeed")
    assert dec(f.payload) == (1000, struct.unpack("<f", struct.pack("<f", 0.5))[0], 0.0)
    assert MSG_NAME[f.msgid] == "ATTITUDE"

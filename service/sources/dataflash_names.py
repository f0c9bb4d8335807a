"""ArduPilot's meanings of a DataFlash log's numbers and texts: the vehicle type a
firmware banner names, the LogEvent ids of arming, and the subsystems of ERR records;
and the ids a log's events carry."""

from __future__ import annotations

import re

SYSID, COMPID = 1, 1  # a log is one vehicle's, as its autopilot would send it

# The firmware's first MSG names it ("ArduCopter V4.7.0-dev", "APM:Copter V3.3"): the
# vehicle's MAV_TYPE, as its HEARTBEAT would say (a copter as a quadrotor; its frame
# class is in FRAME_CLASS, which older logs lack)
FIRMWARE_TYPES = (
    (re.compile(r"^(ArduCopter|APM:Copter|ArduHeli)\b"), 2),
    (re.compile(r"^(ArduPlane|APM:Plane)\b"), 1),
    (re.compile(r"^(ArduRover|APM:Rover|Rover)\b"), 10),
    (re.compile(r"^(ArduSub|APM:Sub)\b"), 12),
    (re.compile(r"^(Blimp)\b"), 7),
)


def firmware_type(text: str) -> int | None:
    """MAV_TYPE from a firmware banner MSG, or None when the text is not one."""
    for pattern, mav_type in FIRMWARE_TYPES:
        if pattern.match(text):
            return mav_type
    return None


EV_ARMED, EV_DISARMED = 10, 11  # ArduPilot's LogEvent
# ArduPilot's LogErrorSubsystem (AP_Logger.h): what an ERR record's Subsys is
ERR_SUBSYSTEMS = dict(enumerate((
    None, "MAIN", "RADIO", "COMPASS", "OPTFLOW", "FAILSAFE_RADIO", "FAILSAFE_BATT",
    "FAILSAFE_GPS", "FAILSAFE_GCS", "FAILSAFE_FENCE", "FLIGHT_MODE", "GPS", "CRASH_CHECK",
    "FLIP", "AUTOTUNE", "PARACHUTES", "EKFCHECK", "FAILSAFE_EKFINAV", "BARO", "CPU",
    "FAILSAFE_ADSB", "TERRAIN", "NAVIGATION", "FAILSAFE_TERRAIN", "EKF_PRIMARY",
    "THRUST_LOSS_CHECK", "FAILSAFE_SENSORS", "FAILSAFE_LEAK", "PILOT_INPUT", "FAILSAFE_VIBE",
    "INTERNAL_ERROR", "FAILSAFE_DEADRECKON",
)))  # fmt: skip

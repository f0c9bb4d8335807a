"""What each autopilot family really sends, where it differs from the MAVLink spec.

The common dialect says HIGHRES_IMU carries gauss and that every ``time_usec`` is the
sample's time. Autopilots disagree, and a ground station that believes the spec
integrates the wrong numbers. :func:`quirks_for` gives the facts for one vehicle from its
HEARTBEAT's ``autopilot`` and, once known, the firmware version of AUTOPILOT_VERSION:

- **ArduPilot** (``GCS_MAVLINK::send_highres_imu`` and ``send_raw_imu`` in
  ``libraries/GCS_MAVLink/GCS_Common.cpp``): HIGHRES_IMU's magnetometer is
  ``compass.get_field() * 1000``, milligauss times 1000 (so 1e-6 gauss a unit), and its
  accelerometer and gyro are the *primary* IMU's, which can change in flight. RAW_IMU is
  IMU 0 and SCALED_IMU2/3 the others, in mG, mrad/s and mgauss as the spec says. Every IMU
  message is stamped with ``AP_HAL::micros64()`` when it is sent, not when the sample was
  taken: the sample is the latest of the 400 Hz loop, at most one loop old. The gyro and
  accelerometer they carry are ``get_gyro()`` and ``get_accel()``, the output of the
  ``INS_GYRO_FILTER`` / ``INS_ACCEL_FILTER`` low-pass (``AP_InertialSensor_Backend``: a
  second-order Butterworth, 20 Hz by default, 10 Hz on a rover or boat), where the EKF
  integrates the unfiltered delta angles: a sample describes the vehicle
  :func:`lowpass_lag_s` (11 ms at 20 Hz) before its stamp. RAW_IMU is the
  sample stream; HIGHRES_IMU is taken only when nothing else comes, with its units fixed.
  ``send_scaled_imu`` sends SCALED_IMU2/3 whenever a compass of that number exists, with
  a zero accelerometer and gyro where no IMU does (ArduPlane SITL's SCALED_IMU3): such a
  message carries no sample (dropped and counted, not a fault).
- **PX4** (``src/modules/mavlink/streams/HIGHRES_IMU.hpp``): HIGHRES_IMU is the selected
  IMU in SI units and gauss, stamped ``timestamp_sample``, with EKF2's bias estimates
  already subtracted. It is PX4's sample stream.
- **Anything else**: the spec, with HIGHRES_IMU first (SI floats).

Whatever the quirks say, every value still passes the physics checks of
:mod:`mavkin.ingest.checks`: a unit mistake nobody knew of is caught there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavkin.mavlink.messages import dialect

MAV_AUTOPILOT_ARDUPILOTMEGA = dialect.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_AUTOPILOT_PX4 = dialect.MAV_AUTOPILOT_PX4

IMU_MESSAGES = ("HIGHRES_IMU", "RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3")
# MAV_TYPEs that run ArduPilot's Rover, whose IMU low-pass defaults to 10 Hz
ROVERS = (dialect.MAV_TYPE_GROUND_ROVER, dialect.MAV_TYPE_SURFACE_BOAT)


def lowpass_lag_s(cutoff_hz: float) -> float:
    """How far (s) the output of a second-order Butterworth low-pass at ``cutoff_hz`` runs
    behind its input at frequencies well below the cutoff: its group delay there,
    ``sqrt(2) / (2 pi fc)``, the slope of its phase ``-atan2(sqrt(2) u, 1 - u^2)`` in
    ``w`` at ``u = w / wc = 0``."""
    return math.sqrt(2.0) / (2.0 * math.pi * cutoff_hz)


@dataclass(frozen=True)
class Quirks:
    """How one autopilot family sends its IMU.

    ``imu_priority``: the IMU messages in the order they should feed the estimators (the
    first is the autopilot's own sample stream). ``highres_mag_gauss``: gauss per unit of
    HIGHRES_IMU's ``xmag``/``ymag``/``zmag``. ``imu_stamp``: what the IMU messages'
    time fields stamp, ``"sample"`` or ``"send"``. ``imu_requests``: the IMU messages a
    ground station should ask this autopilot for. ``imu_lowpass_hz`` and
    ``imu_lowpass_rover_hz``: the cutoff of the low-pass its IMU samples come through
    (None: none), by default and on a rover. ``parameters``: the parameters of this
    family that mavkin uses (asked for by name at link-up). ``notes``: the quirks in
    words, for status.
    """

    family: str
    imu_priority: tuple[str, ...]
    highres_mag_gauss: float
    imu_stamp: str
    imu_requests: tuple[str, ...]
    notes: tuple[str, ...] = ()
    imu_lowpass_hz: float | None = None
    imu_lowpass_rover_hz: float | None = None
    parameters: tuple[str, ...] = ()

    def imu_lowpass_for(self, vehicle_type: int | None) -> float | None:
        """The default cutoff (Hz) of the low-pass the IMU samples come through on a
        vehicle of ``vehicle_type`` (MAV_TYPE); None without one."""
        return self.imu_lowpass_rover_hz if vehicle_type in ROVERS else self.imu_lowpass_hz

    def imu_lag_s(self, vehicle_type: int | None) -> float:
        """How long before its stamp an IMU sample describes the vehicle (s): the lag of
        the low-pass it came through on a vehicle of ``vehicle_type`` (MAV_TYPE), else 0."""
        hz = self.imu_lowpass_for(vehicle_type)
        return 0.0 if hz is None else lowpass_lag_s(hz)

    def rank(self, message: str) -> int:
        """Lower is preferred; a message not in the list ranks last."""
        try:
            return self.imu_priority.index(message)
        except ValueError:
            return len(self.imu_priority)


ARDUPILOT = Quirks(
    family="ArduPilot",
    imu_priority=("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3", "HIGHRES_IMU"),
    highres_mag_gauss=1e-6,
    imu_stamp="send",
    imu_requests=("RAW_IMU", "SCALED_IMU2"),
    notes=(
        "HIGHRES_IMU magnetometer is milligauss x 1000: scaled by 1e-6 to gauss",
        "HIGHRES_IMU is the primary IMU, which may change: RAW_IMU (IMU 0) is used first",
        "IMU time_usec is the send time, not the sample's (within one 400 Hz loop)",
        "SCALED_IMU2/3 of a compass with no IMU behind it has zero accelerometer and gyro",
        "IMU samples are INS_GYRO_FILTER's low-pass output: our attitude is led by its lag "
        "(11 ms at the default 20 Hz; the vehicle's own cutoff where its parameters say)",
        "the attitude it reports is the vehicle's, its IMU samples the board's: ours is "
        "turned by AHRS_TRIM_X / _Y as its own is",
    ),
    imu_lowpass_hz=20.0,  # AP_InertialSensor's DEFAULT_GYRO_FILTER / DEFAULT_ACCEL_FILTER
    imu_lowpass_rover_hz=10.0,
    parameters=("INS_GYRO_FILTER", "AHRS_TRIM_X", "AHRS_TRIM_Y"),
)

# every family's parameters that mavkin uses, as PARAM_VALUE or DataFlash PARM has them
PARAMETERS = frozenset(ARDUPILOT.parameters)

PX4 = Quirks(
    family="PX4",
    imu_priority=("HIGHRES_IMU", "SCALED_IMU", "RAW_IMU", "SCALED_IMU2", "SCALED_IMU3"),
    highres_mag_gauss=1.0,
    imu_stamp="sample",
    imu_requests=("HIGHRES_IMU",),
    notes=("HIGHRES_IMU has EKF2's accelerometer and gyro biases already subtracted",),
)

GENERIC = Quirks(
    family="generic",
    imu_priority=IMU_MESSAGES,
    highres_mag_gauss=1.0,
    imu_stamp="sample",
    imu_requests=("RAW_IMU", "SCALED_IMU2", "HIGHRES_IMU"),
)


def quirks_for(autopilot: int | None, version: tuple[int, int, int] | None = None) -> Quirks:
    """The quirks of a vehicle whose HEARTBEAT says ``autopilot`` (MAV_AUTOPILOT; None
    before the first heartbeat) running firmware ``version`` (major, minor, patch from
    AUTOPILOT_VERSION, or None while unknown). No released firmware of either family has
    changed what is described here, so the version is kept for status only."""
    if autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ARDUPILOT
    if autopilot == MAV_AUTOPILOT_PX4:
        return PX4
    return GENERIC


def firmware_version(flight_sw_version: int) -> tuple[tuple[int, int, int], str]:
    """AUTOPILOT_VERSION.flight_sw_version as ``(major, minor, patch)`` and its release
    type: the bytes are major, minor, patch and FIRMWARE_VERSION_TYPE (0 dev, 64 alpha,
    128 beta, 192 rc, 255 official), the layout both ArduPilot and PX4 use."""
    v = int(flight_sw_version) & 0xFFFFFFFF
    major, minor, patch, kind = (v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF, v & 0xFF
    if kind >= 255:
        label = "official"
    elif kind >= 192:
        label = "rc"
    elif kind >= 128:
        label = "beta"
    elif kind >= 64:
        label = "alpha"
    else:
        label = "dev"
    return (major, minor, patch), label


def describe(autopilot: int | None, version: tuple[int, int, int] | None, kind: str | None) -> str:
    """``"ArduPilot 4.7.0-dev"``, ``"PX4"``, ``"generic"``: the family and, when known,
    the firmware."""
    family = quirks_for(autopilot).family
    if version is None:
        return family
    text = f"{family} {version[0]}.{version[1]}.{version[2]}"
    return text if kind in (None, "official") else f"{text}-{kind}"

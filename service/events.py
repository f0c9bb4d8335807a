"""Typed ingestion events, in SI units.

Every event carries the sender (``sysid``, ``compid``), vehicle time ``t``
(s since the autopilot booted, from ``time_usec``/``time_boot_ms``; for a
message without a time field, the latest vehicle time of that sender) and
``t_host`` (host receive time, s since the epoch). Angles in rad, lat/lon in
rad, lengths in m, speeds in m/s, accelerations in m/s^2, rates in rad/s,
magnetic field in gauss. Vectors are tuples of floats in the frame named by
the field (body FRD or navigation NED).

Downstream code (estimators, zenoh, the web API) consumes these and never
touches MAVLink.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class Event:
    sysid: int
    compid: int
    t: float
    t_host: float


@dataclass(slots=True)
class ImuSample(Event):
    """One IMU sample: ``gyro`` (rad/s) and ``accel`` (specific force, m/s^2) in body FRD.

    ``mag`` in gauss (body) or None; ``instance`` 0 for RAW_IMU/SCALED_IMU,
    1 for SCALED_IMU2, 2 for SCALED_IMU3, the ``id`` of HIGHRES_IMU.
    """

    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]
    mag: tuple[float, float, float] | None
    instance: int
    source: str


ONBOARD_DCM = frozenset({"AHRS2", "AHRS3", "AHR2"})  # the autopilot's second estimator


@dataclass(slots=True)
class AttitudeReport(Event):
    """The autopilot's attitude: MAVLink 3-2-1 ``roll, pitch, yaw`` (rad), body rates (rad/s).

    ``q`` is the scalar-first quaternion when the message carried one
    (ATTITUDE_QUATERNION), else None. ``source`` names the estimator: ATTITUDE,
    ATTITUDE_QUATERNION (or DataFlash ATT, ULog vehicle_attitude) are the main one (the
    EKF); AHRS2, AHRS3 and DataFlash AHR2 the onboard DCM (:data:`ONBOARD_DCM`).
    """

    roll: float
    pitch: float
    yaw: float
    rates: tuple[float, float, float]
    q: tuple[float, float, float, float] | None
    source: str


@dataclass(slots=True)
class GpsFix(Event):
    """A GPS fix as received (GPS_RAW_INT, GPS_INPUT, DataFlash GPS, ULog vehicle_gps_position).

    ``lat``, ``lon`` in rad, ``alt`` m above MSL; ``vel_ned`` (m/s) when the
    receiver gives it (else None), ``ground_speed`` m/s, ``course`` rad (or
    None when unknown), ``fix_type`` as MAVLink GPS_FIX_TYPE, ``h_acc``/``v_acc`` m
    (None when not reported), ``satellites`` (None when unknown). ``fix_time`` (s, the
    receiver's or the log's own clock; None when not sent) tells a new fix from a repeat:
    a vehicle standing still repeats its position and speed, not its fix time.
    """

    lat: float
    lon: float
    alt: float
    vel_ned: tuple[float, float, float | None] | None
    ground_speed: float | None
    course: float | None
    fix_type: int
    h_acc: float | None
    v_acc: float | None
    satellites: int | None
    source: str
    fix_time: float | None = None
    hdop: float | None = None  # horizontal dilution of precision, when sent


@dataclass(slots=True)
class GlobalPosition(Event):
    """The autopilot's fused position (GLOBAL_POSITION_INT): not a raw GPS fix.

    ``lat``, ``lon`` rad, ``alt`` m MSL, ``relative_alt`` m above home,
    ``vel_ned`` m/s, ``heading`` rad or None.
    """

    lat: float
    lon: float
    alt: float
    relative_alt: float
    vel_ned: tuple[float, float, float]
    heading: float | None


@dataclass(slots=True)
class LocalPosition(Event):
    """LOCAL_POSITION_NED: the autopilot's position and velocity in its local NED frame."""

    pos_ned: tuple[float, float, float]
    vel_ned: tuple[float, float, float]


@dataclass(slots=True)
class Speed(Event):
    """VFR_HUD: ``ground_speed``, ``airspeed`` (m/s), ``heading`` (rad), ``climb`` (m/s, up)."""

    ground_speed: float
    airspeed: float
    heading: float
    climb: float


@dataclass(slots=True)
class Truth(Event):
    """Simulator truth (SIM_STATE / SIMSTATE): attitude (rad), ``q`` scalar first,
    body ``gyro`` (rad/s) and ``accel`` (m/s^2), position ``lat``/``lon`` (rad) and
    ``alt`` (m, None when not sent) and ``vel_ned`` (m/s, None when not sent)."""

    roll: float
    pitch: float
    yaw: float
    q: tuple[float, float, float, float] | None
    gyro: tuple[float, float, float] | None
    accel: tuple[float, float, float] | None
    lat: float
    lon: float
    alt: float | None
    vel_ned: tuple[float, float, float] | None
    source: str


@dataclass(slots=True)
class Heartbeat(Event):
    """HEARTBEAT: MAV_TYPE, MAV_AUTOPILOT, base and custom mode, system status."""

    vehicle_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    mavlink_version: int


@dataclass(slots=True)
class CommandAck(Event):
    """COMMAND_ACK addressed to us: ``command`` id and MAV_RESULT ``result``."""

    command: int
    result: int


@dataclass(slots=True)
class Reboot(Event):
    """The vehicle's boot clock jumped backwards: a new segment starts.

    ``t`` is the new (small) vehicle time, ``t_before`` the last time of the
    old segment, ``segment`` the number of the segment that starts (1, 2 ...).
    """

    t_before: float
    segment: int


@dataclass(slots=True)
class LinkStatus(Event):
    """Link health from a live source: ``state`` is "up", "lost" or "reconnecting"."""

    state: str
    detail: str


@dataclass(slots=True)
class LinkWarning(Event):
    """Something wrong on a live link that is not the vehicle's doing: ``kind``
    ``"spoofed_sysid"`` (another address sends the vehicle's HEARTBEAT), ``active`` while
    it goes on, ``detail`` in words."""

    kind: str
    detail: str
    active: bool


@dataclass(slots=True)
class StatusText(Event):
    """STATUSTEXT (DataFlash MSG): the autopilot's own words. ``severity`` as MAV_SEVERITY
    (0 emergency .. 7 debug); ``text`` whole, chunks joined as MAVLink 2 specifies;
    ``complete`` False when a chunk never came (the text then has a gap)."""

    severity: int
    text: str
    complete: bool = True


@dataclass(slots=True)
class VibrationReport(Event):
    """VIBRATION: ``levels`` (m/s^2, RMS of the high-passed accelerometer per body axis) and
    ``clipping`` (accelerometers 0-2: samples clipped since boot, cumulative)."""

    levels: tuple[float, float, float]
    clipping: tuple[int, int, int]


@dataclass(slots=True)
class EkfStatus(Event):
    """EKF_STATUS_REPORT: EKF_STATUS_FLAGS and the innovation test ratios (1.0: at the
    EKF's rejection limit) of velocity, horizontal and vertical position, compass, terrain."""

    flags: int
    velocity: float
    pos_horiz: float
    pos_vert: float
    compass: float
    terrain: float


@dataclass(slots=True)
class EkfInnovations(Event):
    """The autopilot EKF's innovations, measurement minus prediction, as its log records
    them (DataFlash XKF3 / NKF3 / EKF3, PX4's estimator_innovations or, before 1.11, ekf2_innovations): GPS velocity north,
    east, down (m/s), GPS position north, east, down (m), the magnetometer's body axes
    (gauss) and the heading (rad); NaN where the log has no such field."""

    vel_ned: tuple[float, float, float]
    pos_ned: tuple[float, float, float]
    mag: tuple[float, float, float]
    heading: float


@dataclass(slots=True)
class SensorHealth(Event):
    """SYS_STATUS: MAV_SYS_STATUS_SENSOR bitmasks of the sensors present, enabled, healthy."""

    present: int
    enabled: int
    health: int


@dataclass(slots=True)
class FlightMode(Event):
    """The autopilot's flight mode and armed state where a log says them in records of
    their own (DataFlash MODE, EV and ARM; ULog vehicle_status); over MAVLink they come
    in the HEARTBEAT. ``mode`` is the autopilot's number (ArduPilot's custom mode, PX4's
    nav_state), ``name`` its name; None where a record says only the other half."""

    mode: int | None
    name: str | None
    armed: bool | None


@dataclass(slots=True)
class Battery(Event):
    """The main battery (SYS_STATUS, BATTERY_STATUS, DataFlash BAT or CURR, ULog
    battery_status): ``voltage`` V, ``current`` A, ``consumed_mah`` since boot,
    ``remaining_pct`` 0-100; each None where the message does not say it."""

    voltage: float | None
    current: float | None
    consumed_mah: float | None
    remaining_pct: float | None


@dataclass(slots=True)
class Firmware(Event):
    """What the autopilot's firmware says it is (AUTOPILOT_VERSION, DataFlash VER, ULog
    ``sys_name`` and ``ver_sw_release``), as text, e.g. "ArduCopter 4.5.7"."""

    text: str


@dataclass(slots=True)
class Parameter(Event):
    """One of the autopilot's parameters that mavkin uses (``mavlink.quirks.PARAMETERS``),
    as the autopilot has it: PARAM_VALUE (its answer to mavkin's request at link-up or to
    a ground station's fetch), DataFlash PARM."""

    name: str
    value: float


AUTOPILOT_REPORTS = (StatusText, VibrationReport, EkfStatus, EkfInnovations, SensorHealth)
FLIGHT_FACTS = (FlightMode, Battery, Firmware)

ESTIMATOR_EVENTS = (ImuSample, AttitudeReport, GpsFix, GlobalPosition, Speed, Truth)

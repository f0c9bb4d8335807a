"""Handlers for what the autopilot says of itself: STATUSTEXT (chunks joined),
VIBRATION, EKF_STATUS_REPORT, SYS_STATUS (sensor health and the battery) and
BATTERY_STATUS as typed events (:mod:`mavkin.events`), AUTOPILOT_VERSION, which
sets the vehicle's firmware (and so its quirks) and says it, and PARAM_VALUE of the
parameters mavkin uses (its IMU low-pass, which times our estimate).

They register in :data:`mavkin.ingest.handlers.HANDLERS` like the estimator messages and
are taken from the vehicle's autopilot only. None of them feeds an estimator (the low-pass's cutoff times
what it gives): they are the evidence that the diagnosis of an alert (:mod:`mavkin.vehicle.diagnosis`) weighs,
and the facts of the flight summary (:mod:`mavkin.vehicle.flight`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mavkin.events import (
    Battery,
    EkfStatus,
    Firmware,
    Parameter,
    SensorHealth,
    StatusText,
    VibrationReport,
)
from mavkin.ingest.checks import finite
from mavkin.ingest.handlers import HANDLERS
from mavkin.mavlink.decode import decoder
from mavkin.mavlink.quirks import PARAMETERS, firmware_version, quirks_for

if TYPE_CHECKING:
    from mavkin.ingest.ingestor import Ingestor

REPORT_MSGS = frozenset(
    {"STATUSTEXT", "VIBRATION", "EKF_STATUS_REPORT", "SYS_STATUS", "AUTOPILOT_VERSION",
     "BATTERY_STATUS", "PARAM_VALUE"}
)  # fmt: skip
UINT16_MAX = 0xFFFF
TEXT_LEN = 50  # STATUSTEXT.text: a chunk shorter than this (NUL-terminated) is the last
MAX_CHUNKS = 20  # a long text of more chunks than this is cut (ArduPilot sends at most a few)


class TextAssembler:
    """Joins STATUSTEXT chunks (MAVLink 2: ``id`` != 0, ``chunk_seq`` from 0; the chunk
    with a NUL in its text is the last). One text in flight per vehicle: a chunk of
    another id, or the end of the stream, gives out what came of the pending one,
    marked incomplete."""

    __slots__ = ("pending",)

    def __init__(self) -> None:
        # (id, severity, {chunk_seq: text}, t, t_host, compid)
        self.pending: tuple | None = None

    def take(self, sysid, compid, t, t_host, severity, raw: bytes, text_id, seq) -> list:
        out: list[StatusText] = []
        last = b"\0" in raw
        text = raw.split(b"\0", 1)[0].decode("utf-8", "replace")
        if text_id == 0:
            out.extend(self.flush(sysid))
            out.append(StatusText(sysid, compid, t, t_host, severity, text))
            return out
        p = self.pending
        if p is not None and p[0] != text_id:
            out.extend(self.flush(sysid))
            p = None
        if p is None:
            p = self.pending = (text_id, severity, {}, t, t_host, compid)
        if seq < MAX_CHUNKS:
            p[2][seq] = text
        if last or len(p[2]) >= MAX_CHUNKS:
            out.extend(self.flush(sysid, ended=last))
        return out

    def flush(self, sysid: int, ended: bool = False) -> list[StatusText]:
        """The pending text; complete only when its last chunk came (``ended``) and none
        is missing."""
        p = self.pending
        if p is None:
            return []
        self.pending = None
        text_id, severity, chunks, t, t_host, compid = p
        if not chunks:  # only chunks past MAX_CHUNKS came: nothing to give out
            return []
        n = max(chunks) + 1
        complete = ended and len(chunks) == n
        text = "".join(chunks.get(i, "[...]") for i in range(n))
        return [StatusText(sysid, compid, t, t_host, severity, text, complete)]


msgid, dec_text = decoder("STATUSTEXT", "severity", "text", "id", "chunk_seq")


def statustext(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    severity, raw, text_id, seq = dec_text(payload)
    if len(raw) < TEXT_LEN:
        raw += b"\0"  # MAVLink 2 trims trailing zeros: a short field ended with a NUL
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    for ev in veh.texts.take(sysid, compid, t, t_host, min(severity, 7), raw, text_id, seq):
        ing.emit(veh, "STATUSTEXT", ev, out)


HANDLERS[msgid] = statustext

msgid, dec_vib = decoder(
    "VIBRATION", "time_usec", "vibration_x", "vibration_y", "vibration_z", "clipping_0",
    "clipping_1", "clipping_2",
)  # fmt: skip


def vibration(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    _us, vx, vy, vz, c0, c1, c2 = dec_vib(payload)
    if not finite(vx, vy, vz) or min(vx, vy, vz) < 0:
        return ing.reject("VIBRATION", "out of range")
    # time_usec is not taken as the boot clock: a health report must not move the clock
    # that the estimators' messages are timed by
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    ing.emit(
        veh, "VIBRATION", VibrationReport(sysid, compid, t, t_host, (vx, vy, vz), (c0, c1, c2)), out
    )


HANDLERS[msgid] = vibration

msgid, dec_ekf = decoder(
    "EKF_STATUS_REPORT", "flags", "velocity_variance", "pos_horiz_variance", "pos_vert_variance",
    "compass_variance", "terrain_alt_variance",
)  # fmt: skip


def ekf_status(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    flags, *ratios = dec_ekf(payload)
    if not finite(*ratios) or min(ratios) < 0:
        return ing.reject("EKF_STATUS_REPORT", "out of range")
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    ing.emit(veh, "EKF_STATUS_REPORT", EkfStatus(sysid, compid, t, t_host, flags, *ratios), out)


HANDLERS[msgid] = ekf_status

msgid, dec_sys = decoder(
    "SYS_STATUS", "onboard_control_sensors_present", "onboard_control_sensors_enabled",
    "onboard_control_sensors_health", "voltage_battery", "current_battery", "battery_remaining",
)  # fmt: skip


def _battery(mv: int, ca: int, pct: int) -> tuple:
    """MAVLink's battery fields (mV, cA, %; UINT16_MAX or -1 when unknown) in V, A, %."""
    return (
        None if mv == UINT16_MAX else mv * 1e-3,
        None if ca < 0 else ca * 0.01,
        None if not 0 <= pct <= 100 else float(pct),
    )


def sys_status(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    present, enabled, health, mv, ca, pct = dec_sys(payload)
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    ing.emit(
        veh, "SYS_STATUS", SensorHealth(sysid, compid, t, t_host, present, enabled, health), out
    )
    volts, amps, pct = _battery(mv, ca, pct)
    if volts is not None and volts > 0:  # 0: the autopilot has no battery monitor
        ing.emit(veh, "SYS_STATUS", Battery(sysid, compid, t, t_host, volts, amps, None, pct), out)


HANDLERS[msgid] = sys_status

msgid, dec_version = decoder("AUTOPILOT_VERSION", "flight_sw_version")


def autopilot_version(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    (sw,) = dec_version(payload)
    veh.firmware, veh.firmware_kind = firmware_version(sw)
    veh.quirks = quirks_for(veh.autopilot, veh.firmware)
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    major, minor, patch = veh.firmware
    kind = "" if veh.firmware_kind == "official" else f"-{veh.firmware_kind}"
    text = f"{major}.{minor}.{patch}{kind}"
    ing.emit(veh, "AUTOPILOT_VERSION", Firmware(sysid, compid, t, t_host, text), out)


HANDLERS[msgid] = autopilot_version

msgid, dec_batt = decoder(
    "BATTERY_STATUS", "id", "current_consumed", "current_battery", "battery_remaining"
)


def battery_status(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    """The first battery's charge used (mAh), which SYS_STATUS does not carry."""
    bid, mah, ca, pct = dec_batt(payload)
    if bid != 0:
        return
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    _, amps, pct = _battery(UINT16_MAX, ca, pct)
    used = None if mah < 0 else float(mah)
    ing.emit(veh, "BATTERY_STATUS", Battery(sysid, compid, t, t_host, None, amps, used, pct), out)


HANDLERS[msgid] = battery_status

msgid, dec_param = decoder("PARAM_VALUE", "param_id", "param_value")


def param_value(
    ing: Ingestor, payload: bytes, sysid: int, compid: int, t_host: float, veh, out: list
) -> None:
    """A parameter mavkin uses (mavlink.quirks.PARAMETERS), as the autopilot answers a ground
    station's fetch (16 characters, NUL-padded unless the name is 16 long)."""
    raw, value = dec_param(payload)
    name = bytes(raw).split(b"\0", 1)[0].decode("ascii", "replace")
    if name not in PARAMETERS:
        return
    if not math.isfinite(value):
        return ing.reject("PARAM_VALUE", "non-finite")
    t = ing.clock(veh, None, t_host, sysid, compid, out)
    ing.emit(veh, "PARAM_VALUE", Parameter(sysid, compid, t, t_host, name, float(value)), out)


HANDLERS[msgid] = param_value

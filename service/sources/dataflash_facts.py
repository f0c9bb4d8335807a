"""DataFlash records of the flight's facts as mavkin's events: MODE -> FlightMode, EV and
ARM -> arming, BAT / CURR -> Battery, ERR -> StatusText, VER -> Firmware, PARM -> the
parameters mavkin uses (mavlink.quirks.PARAMETERS). A builder per record type, each taking a
window's records of its type and their times (s) and giving an event (or None) a record;
:data:`FACT_BUILDERS` is their table for :func:`mavkin.sources.dataflash_events.window_events`."""

from __future__ import annotations

import numpy as np
from mavkin.events import Battery, Event, Firmware, FlightMode, Parameter, StatusText
from mavkin.mavlink.quirks import PARAMETERS
from mavkin.sources.dataflash_names import COMPID, ERR_SUBSYSTEMS, EV_ARMED, EV_DISARMED, SYSID
from mavkin.sources.dataflash_records import Records


def began_armed(ev: Records | None, arm: Records | None) -> bool:
    """Whether the log's first arming record is a disarm: then the vehicle was armed
    when the log began (ArduPilot logs only while armed unless LOG_DISARMED is set)."""
    first = []
    if ev is not None:
        ids = ev.array("Id")
        hit = np.flatnonzero((ids == EV_ARMED) | (ids == EV_DISARMED))
        if len(hit):
            first.append((int(ev.offsets[hit[0]]), int(ids[hit[0]]) == EV_DISARMED))
    if arm is not None and len(arm):
        first.append((int(arm.offsets[0]), not bool(arm.array("ArmState")[0])))
    return bool(first) and min(first)[1]


def _mode(rec: Records, t: list) -> list[Event]:
    """MODE: the custom mode's number (named by the vehicle's type downstream)."""
    return [FlightMode(SYSID, COMPID, ti, ti, int(m), None, None)
            for ti, m in zip(t, rec.column("Mode"), strict=True)]  # fmt: skip


def _event(rec: Records, t: list) -> list[Event]:
    """EV: of its many events, arming and disarming."""
    return [FlightMode(SYSID, COMPID, ti, ti, None, None, i == EV_ARMED)
            if i in (EV_ARMED, EV_DISARMED) else None
            for ti, i in zip(t, rec.column("Id"), strict=True)]  # fmt: skip


def _arm(rec: Records, t: list) -> list[Event]:
    return [FlightMode(SYSID, COMPID, ti, ti, None, None, bool(a))
            for ti, a in zip(t, rec.column("ArmState"), strict=True)]  # fmt: skip


def _battery(rec: Records, t: list) -> list[Event]:
    """BAT (the first battery) or CURR (older logs; before ArduCopter 3.4 its volts and
    amps are integers in hundredths)."""
    scale = {c: (0.01 if rec.has(c) and rec.layout.chars[c] in "hH" else 1.0)
             for c in ("Volt", "Curr")}  # fmt: skip
    volt = (rec.array("Volt") * scale["Volt"]).tolist() if rec.has("Volt") else [None] * len(rec)
    curr = (rec.array("Curr") * scale["Curr"]).tolist() if rec.has("Curr") else [None] * len(rec)
    used, pct = rec.column_or("CurrTot", None), rec.column_or("RemPct", None)
    return [
        Battery(SYSID, COMPID, ti, ti, v, c, u, None if p is None else float(p))
        for ti, v, c, u, p in zip(t, volt, curr, used, pct, strict=True)
    ]


def _error(rec: Records, t: list) -> list[Event]:
    """ERR: an error (severity ERROR) or its end (INFO), as text."""
    out = []
    for ti, sub, code in zip(t, rec.column("Subsys"), rec.column("ECode"), strict=True):
        name = ERR_SUBSYSTEMS.get(sub) or f"subsystem {sub}"
        text = f"ERR {name}: resolved" if code == 0 else f"ERR {name}: code {code}"
        out.append(StatusText(SYSID, COMPID, ti, ti, 6 if code == 0 else 3, text))
    return out


def _parameter(rec: Records, t: list) -> list[Event]:
    """PARM: the parameters mavkin uses (mavlink.quirks.PARAMETERS), as the autopilot has them."""
    return [Parameter(SYSID, COMPID, ti, ti, n, float(v)) if n in PARAMETERS else None
            for ti, n, v in zip(t, rec.column("Name"), rec.column("Value"), strict=True)]  # fmt: skip


def _version(rec: Records, t: list) -> list[Event]:
    """VER: the firmware's own string, its build hash left out."""
    return [Firmware(SYSID, COMPID, ti, ti, s.split(" (", 1)[0]) if s else None
            for ti, s in zip(t, rec.column("FWS"), strict=True)]  # fmt: skip


FACT_BUILDERS = {
    "MODE": _mode, "EV": _event, "ARM": _arm, "BAT": _battery, "CURR": _battery,
    "ERR": _error, "VER": _version, "PARM": _parameter,
}  # fmt: skip

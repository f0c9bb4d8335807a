"""The flight summary (``summary`` of a vehicle in the analyze JSON) in a few lines of
words, for the table and the report's top: what the vehicle did, whatever mavkin's own
estimate made of it."""

from __future__ import annotations


def _span(r: dict | None, unit: str, fmt: str = ".1f") -> str | None:
    if not r:
        return None
    lo, hi = r["min"], r["max"]
    return f"{lo:{fmt}} {unit}" if lo == hi else f"{lo:{fmt}} to {hi:{fmt}} {unit}"


def flight_lines(s: dict) -> list[str]:
    """``summary`` as lines (no indent)."""
    veh = s["vehicle"]
    names = [veh["type_name"], veh["autopilot"], veh["firmware"]]
    if names[1] and names[2] and names[2].startswith(names[1]):
        names[1] = None  # "PX4 1.15.0" says the family already
    who = ", ".join(x for x in names if x)
    armed = ""
    if s["armed_s"] is not None:
        n = s["arms"]
        armed = f", armed {s['armed_s']:.1f} s ({n} arming{'s' if n != 1 else ''})"
    out = [f"flight: {who}; {s['duration_s']:.1f} s{armed}"]
    if s["modes"]:
        out.append("modes: " + ", ".join(f"{m['mode']} {m['seconds']:.1f} s" for m in s["modes"]))
    where = []
    alt = s["altitude_m"]
    if alt:
        if alt["amsl"]:
            where.append(f"altitude {_span(alt['amsl'], 'm AMSL')}")
        if alt["relative"]:
            where.append(f"{_span(alt['relative'], 'm')} relative ({alt['relative_from']})")
    if s["distance_m"] is not None:
        where.append(f"distance {s['distance_m']:.0f} m")
    if s["speed_max_mps"] is not None:
        where.append(f"peak ground speed {s['speed_max_mps']:.1f} m/s")
    if s["airspeed_max_mps"]:
        where.append(f"peak airspeed {s['airspeed_max_mps']:.1f} m/s")
    if s["climb_mps"]:
        where.append(f"climb {_span(s['climb_mps'], 'm/s', '+.1f')}")
    if where:
        out.append("; ".join(where))
    b = s["battery"]
    if b:
        parts = [p for p in (_span(b["voltage_v"], "V", ".2f"),) if p]
        if b["current_max_a"] is not None:
            parts.append(f"peak {b['current_max_a']:.1f} A")
        if b["used_mah"] is not None:
            parts.append(f"used {b['used_mah']:.0f} mAh")
        if b["remaining_pct"] is not None:
            parts.append(f"{b['remaining_pct']:.0f} % left")
        out.append("battery: " + ", ".join(parts))
    g = s["gps"]
    if g:
        parts = [f"best fix {g['fix_best_name']}", f"{g['fixes_3d']} 3D fixes"]
        if g["satellites"]:
            parts.append(f"{_span(g['satellites'], 'satellites', 'd')}")
        if g["hdop"]:
            parts.append(f"HDOP {_span(g['hdop'], '', '.2f').rstrip()}")
        out.append("GPS: " + ", ".join(parts))
    else:
        out.append("GPS: none in the log")
    f = s["failsafes"]
    if f["count"]:
        listed = "; ".join(f"{x['text']} at {x['t_s']:.1f} s" for x in f["first"])
        more = f" and {f['more']} more" if f["more"] else ""
        out.append(f"failsafes: {f['count']}: {listed}{more}")
    else:
        out.append("failsafes: none")
    return out


def health_lines(h: dict) -> list[str]:
    """``autopilot_health`` as lines: how the autopilot's own estimator fared."""
    out = []
    e = h.get("ekf")
    if e:
        m = e["test_ratio_max"]
        names = (("velocity", "velocity"), ("pos_horiz", "horizontal position"),
                 ("pos_vert", "vertical"), ("compass", "compass"))  # fmt: skip
        up_to = ", ".join(f"{label} {m[k]:.2f}" for k, label in names if m[k] is not None)
        out.append(
            f"autopilot's EKF: {e['reports']} reports; test ratios up to {up_to or 'none sent'}; "
            f"{e['seconds_over_warning']:.1f} s at 0.5 or more "
            f"(ArduPilot's warning), {e['seconds_rejecting']:.1f} s at 1 or more (rejected); "
            f"GPS glitch {e['seconds_gps_glitch']:.1f} s; {e['flag_changes']} flag changes"
        )
    i = h.get("innovations")
    if i:
        names = (("velocity_horizontal_mps", "velocity", "m/s"), ("position_horizontal_m",
                 "position", "m"), ("position_vertical_m", "height", "m"),
                 ("magnetometer_gauss", "magnetometer", "gauss"), ("heading_deg", "heading",
                 "deg"))  # fmt: skip
        said = [f"{label} {i[k]['rms']:.3g} {unit}" for k, label, unit in names if i[k]]
        out.append(f"autopilot's EKF innovations, RMS: {', '.join(said) or 'none fused'}")
    v = h.get("vibration")
    if v:
        out.append(
            f"vibration: up to {v['max_mps2']:.1f} m/s^2, {v['seconds_over_30']:.1f} s over 30, "
            f"{v['seconds_over_60']:.1f} s over 60; clipping {v['clipping']}"
        )
    return out

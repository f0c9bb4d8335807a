"""The few sentences at the top of a report: how far ours is from the autopilot, from
truth, what the alerts were and why, what the autopilot said."""

from __future__ import annotations

WARNING = 4  # MAV_SEVERITY_WARNING: this and worse are the autopilot's warnings


def _triple(s: dict | None, settled: bool = True) -> tuple | None:
    if not s:
        return None
    if settled and s.get("settled"):
        s = s["settled"]
    vals = (s.get("roll_rms_deg"), s.get("pitch_rms_deg"), s.get("yaw_rms_deg"))
    return None if vals[0] is None else vals


def _deg(vals) -> str:
    return "/".join("-" if v is None else f"{v:.2f}" for v in vals)


def alert_line(i: int, a: dict) -> str:
    peak = f", {a['peak_deg']:.1f} deg" if a.get("peak_deg") is not None else ""
    cause = a.get("cause") or "no evidence in the stream"
    return f"A{i} at {a['start_s']:.1f} s ({a['axis'].replace('_', ' ')}{peak}): {cause}"


ODD_RATIO = 2.0  # one estimate this many times further from both others than they are apart


def odd_one_out(a: dict) -> str | None:
    """Of ours, the autopilot's EKF and its onboard DCM, the one that disagrees with both
    others (settled tilt RMS, the worse of roll and pitch), in words; None when none does
    or a pair is missing. Ours takes part only where it is scored."""

    def tilt(key):
        t = _triple(a.get(key))
        return None if t is None else max(t[0], t[1])

    ekf_dcm = tilt("onboard_dcm_vs_autopilot")
    if ekf_dcm is None:
        return None
    ours_ekf, ours_dcm = tilt("vs_autopilot"), tilt("vs_onboard_dcm")
    if ours_ekf is None or ours_dcm is None:
        return None
    pairs = {"ours": (ours_ekf, ours_dcm, ekf_dcm), "the autopilot's EKF": (ours_ekf, ekf_dcm, ours_dcm),
             "its onboard DCM": (ours_dcm, ekf_dcm, ours_ekf)}  # fmt: skip
    for who, (d1, d2, others) in pairs.items():
        if min(d1, d2) > ODD_RATIO * max(others, 0.1):
            return (
                f"{who} is the odd one out in roll and pitch: {d1:.1f} and {d2:.1f} deg from "
                f"the other two, which agree within {others:.1f} deg"
            )
    return None


def sentences(v: dict) -> list[str]:
    a = v["attitude"]
    out = []
    if a.get("reason"):
        out.append(f"Attitude not scored: {a['reason']}.")
    settled = (a.get("settled") or {}).get("start_s")
    which = "settled RMS" if settled is not None else "RMS over the whole log"
    vs_ap = _triple(a.get("vs_autopilot"))
    if vs_ap:
        tilt = max(vs_ap[0], vs_ap[1])
        yaw = f" and {vs_ap[2]:.1f} deg in yaw" if vs_ap[2] is not None else ""
        out.append(
            f"Ours agrees with the autopilot within {tilt:.1f} deg in roll and pitch{yaw} "
            f"({which})."
        )
    odd = odd_one_out(a)
    if odd:
        out.append(odd[0].upper() + odd[1:] + ".")
    elif _triple(a.get("onboard_dcm_vs_autopilot")) and a.get("reason"):
        dcm = _triple(a.get("onboard_dcm_vs_autopilot"))
        out.append(f"The autopilot's onboard DCM against its EKF ({which}, roll/pitch/yaw deg): "
                   f"{_deg(dcm)}.")  # fmt: skip
    ours = _triple(a.get("vs_truth"))
    if ours:
        parts = [f"ours {_deg(ours)}"]
        ekf = _triple(a.get("autopilot_vs_truth"))
        if ekf:
            parts.append(f"the autopilot's EKF {_deg(ekf)}")
        dcm = _triple(a.get("onboard_dcm_vs_truth"))
        if dcm:
            parts.append(f"its onboard DCM {_deg(dcm)}")
        out.append(f"Against truth ({which}, roll/pitch/yaw deg): " + ", ".join(parts) + ".")
    for c in a.get("accel_spare") or ():
        own = a.get("imu_source") or "the feeding IMU"
        if c["to"]:
            out.append(
                f"From {c['t_s']:.1f} s our tilt reference was {c['to']}'s accelerometer: "
                f"{own}'s read {c['own_mean_g']:.3f} g on average."
            )
        else:
            out.append(f"From {c['t_s']:.1f} s it was {own}'s own again.")
    alerts = v.get("alerts") or []
    if not alerts:
        out.append("No alert.")
    else:
        shown = "; ".join(alert_line(i, al) for i, al in enumerate(alerts[:3], 1))
        more = f"; and {len(alerts) - 3} more" if len(alerts) > 3 else ""
        n = len(alerts)
        out.append(f"{n} alert{'s' if n > 1 else ''}: {shown}{more}.")
    dr = (v.get("dead_reckoning") or {}).get("vs_gps")
    if dr and dr.get("rms_error_m") is not None:
        out.append(
            f"Dead reckoning: {dr['rms_error_m']:.1f} m RMS from GPS over {dr['distance_m']:.0f} m."
        )
    msgs = v.get("autopilot_messages") or []
    warn = [m for m in msgs if m["severity"] <= WARNING]
    if warn:
        first = warn[0]
        out.append(
            f"The autopilot sent {len(warn)} warning{'s' if len(warn) > 1 else ''} or worse "
            f"(the first at {first['t_s']:.1f} s: {first['text']!r})."
        )
    return out


DOMINANT = 0.9  # of the bad CRCs: one message id this much of them has its own cause


def bad_crc_line(framing: dict) -> str | None:
    """The bad CRCs by message, the most first, and when one id is most of them, the
    likely cause: a frame that is whole and well formed but whose CRC fails, again and
    again for one message, was packed with another definition of it (CRC_EXTRA is a hash
    of the definition): a newer dialect, or another one."""
    by_id = framing.get("bad_crc_by_msgid") or {}
    total = sum(by_id.values())
    if not total:
        return None
    from mavkin.mavlink.messages import MSG_NAME

    def name(k: str) -> str:
        return MSG_NAME.get(int(k), "?") if k.isdigit() else k

    top = sorted(by_id.items(), key=lambda kv: -kv[1])
    shown = ", ".join(f"{name(k)} ({k}) x{n:,}" for k, n in top[:5])
    more = f" and {len(top) - 5} more" if len(top) > 5 else ""
    line = f"bad CRC by message: {shown}{more}"
    k, n = top[0]
    if n >= DOMINANT * total and total >= 20:
        line += (
            f"; {100 * n / total:.0f} % are {name(k)} ({k}): the sender's definition of it "
            "differs from mavkin's (a newer or another dialect), not a noisy link"
        )
    return line

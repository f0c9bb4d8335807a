"""``analyze --report``: one self-contained HTML page a flight-test engineer can hand on.

At the top, per vehicle, a summary in words (:mod:`.summary`); then the scores (whole log
and settled), the alerts with their causes and evidence, matplotlib figures as inline SVG
(:mod:`.plots`: attitude of ours, the autopilot, its onboard DCM and truth with the
settled window shaded and alerts and the autopilot's warnings marked; the differences and
errors; gyro-only drift; the dead-reckoning map with a scale bar), the autopilot's
messages and the message rates. No script, nothing fetched: it works offline, and the
figures scale to a phone's width.
"""

from __future__ import annotations

import html
import json
import math

import numpy as np
from mavkin.outlets.report.flight import flight_lines, health_lines
from mavkin.outlets.report.plots import (
    attitude_figure,
    decimate_minmax,
    drift_figure,
    ekf_figure,
    error_figure,
    innovations_figure,
    to_svg,
    track_figure,
)
from mavkin.outlets.report.summary import WARNING, alert_line, bad_crc_line, sentences
from mavkin.vehicle.autopilot_health import INNOVATIONS
from mavkin.vehicle.compare import euler_error_deg
from mavkin.vehicle.scores import COMPARISONS
from mavkin.vehicle.truth import PROPAGATORS

__all__ = ["decimate_minmax", "html_report"]

MAX_MARKED = 30  # autopilot warnings marked on the time axis (all are listed)

CSS = """
body{font-family:system-ui,sans-serif;margin:0 auto;padding:12px;max-width:1000px;
color:#222;line-height:1.4}
h1,p,li{overflow-wrap:anywhere}
h1{font-size:1.4em;margin:.3em 0}h2{font-size:1.2em;margin-top:1.6em;border-bottom:1px solid #ccc}
h3{font-size:1em;margin-top:1.2em}
.summary{background:#f3f6fb;border-left:4px solid #1f5fbf;padding:8px 12px}
.summary p{margin:.3em 0}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:.9em;margin:.4em 0}
td,th{border:1px solid #ccc;padding:2px 7px;text-align:right;vertical-align:top;
white-space:nowrap}
td.text,th.text{white-space:normal;min-width:8em}
td.text,th.text{text-align:left}
figure{overflow-x:auto}
svg.plot{width:100%;min-width:600px;height:auto;display:block;margin:.6em 0}
figure.map svg.plot{max-width:560px;min-width:420px}
figure{margin:0}figcaption{font-size:.85em;color:#555}
details pre{background:#f4f4f4;padding:8px;overflow:auto;max-height:30em;font-size:.8em}
ul.alerts{list-style:none;padding-left:0}ul.alerts>li{margin:.4em 0}
.sev0,.sev1,.sev2,.sev3{color:#b03a2e;font-weight:600}.sev4{color:#b9770e}
"""


def _e(s) -> str:
    return html.escape(str(s))


def _cells(s: dict) -> str:
    vals = "".join(
        f"<td>{s[k]:.2f}</td>" if s.get(k) is not None else "<td>-</td>"
        for k in ("roll_rms_deg", "pitch_rms_deg", "yaw_rms_deg")
    )
    return vals + f"<td>{s.get('samples', 0)}</td>"


def _scores(a: dict) -> str:
    rows = [
        f"<tr><th class=text>{_e(label)}</th>{_cells(a[key])}{_cells(a[key].get('settled') or {})}</tr>"
        for label, key in COMPARISONS
        if a.get(key)
    ]
    if not rows:
        return ""
    start = (a.get("settled") or {}).get("start_s")
    since = f"settled, from {start:.1f} s" if start is not None else "settled: never"
    head = "<th>roll</th><th>pitch</th><th>yaw</th><th>samples</th>" * 2
    return (
        "<div class=scroll><table><tr><th></th><th colspan=4>whole log</th>"
        f"<th colspan=4>{_e(since)}</th></tr><tr><th class=text>RMS error (deg)</th>{head}</tr>"
        + "".join(rows)
        + "</table></div>"
    )


def _alerts(alerts: list[dict]) -> str:
    """A list (it reflows on a phone, where a table would not): span, axis, peak, cause,
    and the evidence folded under it."""
    if not alerts:
        return "<p>No alert.</p>"
    items = []
    for i, a in enumerate(alerts, 1):
        ev = "".join(
            f"<li>{_e(e['text'])}" + (f" ({e['t_s']:.1f} s)" if e.get("t_s") is not None else "")
            + "</li>"
            for e in a.get("evidence") or []
        )  # fmt: skip
        end = "open" if a.get("end_s") is None else f"{a['end_s']:.1f} s"
        peak = f", peak {a['peak_deg']:.1f} deg" if a.get("peak_deg") is not None else ""
        items.append(
            f"<li><b>A{i}</b> {a['start_s']:.1f} s .. {end}, {_e(a['axis'].replace('_', ' '))}"
            f"{peak}: {_e(a.get('cause') or 'no evidence in the stream')}"
            + (f"<details><summary>evidence</summary><ul>{ev}</ul></details>" if ev else "")
            + "</li>"
        )
    return f"<ul class=alerts>{''.join(items)}</ul>"


def _messages(msgs: list[dict], marked: list[dict]) -> str:
    if not msgs:
        return "<p>The autopilot sent no STATUSTEXT, EKF or sensor health change.</p>"
    index = {id(m): i for i, m in enumerate(marked, 1)}

    def rows(ms):
        return "".join(
            f"<tr><th>{'M' + str(index[id(m)]) if id(m) in index else ''}</th>"
            f"<td>{m['t_s']:.1f}</td><td class='text sev{m['severity']}'>{_e(m['text'])}</td>"
            f"<td class=text>{_e(m['source'])}</td></tr>"
            for m in ms
        )

    head = "<tr><th></th><th>t (s)</th><th class=text>text</th><th class=text>from</th></tr>"
    warn = [m for m in msgs if m["severity"] <= WARNING]
    out = ""
    if warn:
        out += f"<div class=scroll><table>{head}{rows(warn)}</table></div>"
    out += (
        f"<details><summary>all {len(msgs)} messages</summary><div class=scroll><table>"
        f"{head}{rows(msgs)}</table></div></details>"
    )
    return out


def _rates(rates: dict) -> str:
    items = sorted(((k, m["mean_rate_hz"]) for k, m in rates.items()), key=lambda x: -x[1])
    if not items:
        return ""
    cells = "".join(f"<tr><td class=text>{_e(k)}</td><td>{v:.2f}</td></tr>" for k, v in items)
    return (
        "<details><summary>message rates (vehicle clock)</summary><div class=scroll><table>"
        f"<tr><th class=text>message</th><th>Hz</th></tr>{cells}</table></div></details>"
    )


def _figure(fig, name: str, caption: str, cls: str = "") -> str:
    c = f" class={cls}" if cls else ""
    return f"<figure{c}>{to_svg(fig, name)}<figcaption>{_e(caption)}</figcaption></figure>"


def _tilt(err) -> float:
    return math.hypot(err[0], err[1])


# the innovations' channels (autopilot_health.INNOVATIONS) by panel, with their labels
_INNOVATION_PANELS = (
    ("m/s", (("horizontal velocity", "velocity_horizontal_mps"),
             ("vertical velocity", "velocity_vertical_mps"))),
    ("m", (("horizontal position", "position_horizontal_m"), ("height", "position_vertical_m"))),
    ("gauss", (("magnetometer", "magnetometer_gauss"),)),
    ("deg", (("heading", "heading_deg"),)),
)  # fmt: skip


def _innovations(rows: list[list]):
    """The innovations figure from the evidence's rows, or None: channels all zero or
    never sent (never fused) are left out, and panels left empty."""
    if not rows:
        return None
    t = [r[0] for r in rows]
    column = {k: i for i, k in enumerate(INNOVATIONS, 1)}  # a row is [second, *sizes]
    panels = {}
    for unit, channels in _INNOVATION_PANELS:
        lines = {name: [r[column[k]] for r in rows] for name, k in channels
                 if any(r[column[k]] > 0.0 for r in rows)}  # fmt: skip
        if lines:
            panels[unit] = lines
    return innovations_figure(t, panels) if panels else None


def _drifts(p) -> dict:
    """Each gyro-only propagator's drift from the autopilot, ``{label: (t, deg)}``, from the
    errors deferred statistics keep for a report (analyze's ``keep``); empty otherwise."""
    out = {}
    for name, label in zip(PROPAGATORS, ("quaternion", "DCM", "MRP", "3-2-1 Euler"), strict=True):
        stats = p.vs_autopilot.gyro[name]
        if stats.keep:
            t, err = stats.errors()
            if len(t):
                out[label] = (t, np.sqrt((err * err).sum(axis=1)))
    return out


def _plots(v: dict, p, marked: list[dict]) -> list[str]:
    s = p.series
    end = p.session_time()
    alerts = [
        {**a, "end_s": a["end_s"] if a.get("end_s") is not None else end}
        for a in v["alerts"]
        if a.get("peak_deg") is not None
    ]
    spans = p.settled.spans()
    out = []
    lines = {}
    ours = p.attitude_validity() is None  # an estimate that means nothing is not drawn
    if s["t"]:
        if ours:
            lines["ours"] = (s["t"], s["own"])
        lines["autopilot"] = (s["t"], s["ap"])
    if s["dcm_t"]:
        lines["onboard DCM"] = (s["dcm_t"], s["dcm"])
    if s["truth_t"]:
        lines["truth"] = (s["truth_t"], s["truth"])
    if lines:
        fig = attitude_figure(lines, spans, alerts, marked)
        out.append(
            _figure(
                fig,
                "attitude",
                "Attitude: ours, the autopilot's (EKF), its onboard DCM and truth where the log has them.",
            )
        )
    if s["t"] and ours:
        errors = [euler_error_deg(o, ap) for o, ap in zip(s["own"], s["ap"], strict=True)]
        thr = {"roll": p.settings.alerts.roll_deg, "yaw": p.settings.alerts.yaw_deg}
        truth_lines = None
        if s["truth_t"]:
            ap_at = {row[0]: row[1:] for row in s["ap_at_truth"]}
            truth_lines = {
                "ours": (s["truth_t"], [_tilt(euler_error_deg(o, tr)) for o, tr in zip(s["own_at_truth"], s["truth"], strict=True)]),
                "autopilot": (s["truth_t"], [_tilt(euler_error_deg(ap_at[t], tr)) if t in ap_at else None
                                             for t, tr in zip(s["truth_t"], s["truth"], strict=True)]),
            }  # fmt: skip
        fig = error_figure(s["t"], errors, thr, spans, alerts, marked, truth_lines)
        out.append(
            _figure(
                fig,
                "errors",
                f"Ours minus the autopilot, with the alert thresholds (dashed: roll and pitch, {thr['roll']:g} deg; dotted: yaw, {thr['yaw']:g} deg)"
                + ("; below, each estimator's tilt error against truth." if truth_lines else "."),
            )
        )
    rows = list(p.evidence.ekf.rows)  # the worst of each second
    if rows:
        t = [r[0] for r in rows]
        names = ("velocity", "horizontal position", "vertical position", "compass")
        ratios = {n: [r[i] for r in rows] for i, n in enumerate(names, 1)}
        out.append(
            _figure(
                ekf_figure(t, ratios),
                "ekf",
                "The autopilot's EKF: its innovation test ratios, the worst of each second "
                "(dotted: 0.5, where ArduPilot warns; dashed: 1, where the EKF rejects).",
            )
        )
    fig = _innovations(list(p.evidence.innovations.rows))
    if fig is not None:
        out.append(
            _figure(
                fig,
                "innovations",
                "The autopilot's EKF: its innovations (measurement minus prediction), the "
                "largest of each second; a channel it never fused is left out.",
            )
        )
    drifts = _drifts(p)
    if drifts:
        out.append(
            _figure(
                drift_figure(drifts),
                "drift",
                "Gyro-only propagation from the same start: drift from the autopilot (norm of the roll, pitch and yaw differences).",
            )
        )
    if s["gps_ned"]:
        tracks = {"GPS": ([g[0] for g in s["gps_ned"]], [g[1] for g in s["gps_ned"]])}
        for label, key in (("planar DR", "dr_planar"), ("strapdown DR", "dr_strapdown")):
            tracks[label] = ([None if d is None else d[0] for d in s[key]],
                             [None if d is None else d[1] for d in s[key]])  # fmt: skip
        out.append(
            _figure(
                track_figure(tracks),
                "track",
                "Dead reckoning against GPS, north up, metres about home.",
                "map",
            )
        )
    return out


def html_report(report: dict, pipelines: dict) -> str:
    parts = [
        "<!doctype html><html lang=en><head><meta charset='utf-8'>",
        "<meta name=viewport content='width=device-width, initial-scale=1'>",
        f"<title>mavkin analysis: {_e(report['source'])}</title><style>{CSS}</style></head><body>",
        f"<h1>mavkin analysis: {_e(report['source'])}</h1>",
        f"<p>{report['duration_s']:.1f} s; {sum(report['messages'].values())} messages; "
        f"analysed in {report['timing']['wall_s']:.2f} s. Times are seconds from the start of "
        "the log (the session clock), angles degrees.</p>",
    ]
    crc = bad_crc_line(report.get("framing") or {})
    if crc:
        parts.append(f"<p>{_e(crc[0].upper() + crc[1:])}.</p>")
    if report.get("damage"):
        parts.append(f"<p><strong>Damaged log:</strong> {_e(report['damage'].get('reason'))}</p>")
    if not report["vehicles"]:
        parts.append("<p>No vehicle in this log.</p>")
    for v in report["vehicles"]:
        p = pipelines.get(v["sysid"])
        msgs = v.get("autopilot_messages") or []
        marked = [m for m in msgs if m["severity"] <= WARNING][:MAX_MARKED]
        parts.append(f"<h2>Vehicle {v['sysid']}</h2><div class=summary>")
        # what the vehicle did first, whether or not our estimate could be scored
        parts.append(
            "<ul class=flight>"
            + "".join(f"<li>{_e(t)}</li>" for t in flight_lines(v["summary"]))
            + "".join(f"<li>{_e(t)}</li>" for t in health_lines(v["autopilot_health"]))
            + "</ul>"
        )
        parts += [f"<p>{_e(t)}</p>" for t in sentences(v)]
        parts.append("</div><h3>Scores</h3>" + _scores(v["attitude"]))
        parts.append("<h3>Alerts</h3>" + _alerts(v["alerts"]))
        if p is not None and p.series is not None:
            parts.append("<h3>Plots</h3>")
            parts += _plots(v, p, marked)
        parts.append("<h3>The autopilot's messages</h3>" + _messages(msgs, marked))
        parts.append(_rates(v["rates"]))
    parts.append(
        "<h2>Full result</h2><details><summary>analyze --json</summary><pre>"
        + _e(json.dumps(report, indent=1, default=str))
        + "</pre></details></body></html>"
    )
    return "".join(parts)


__all__ += ["alert_line"]

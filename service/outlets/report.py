"""Self-contained HTML report of an analysis: inline SVG plots, no scripts, no network."""

from __future__ import annotations

import html
import json
import math

from mavkin.vehicle.scores import COMPARISONS

COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e")


def _decimate(xs, ys, n=1500):
    """Every k-th point, for a track (positions, not a series whose peaks matter)."""
    step = max(1, len(xs) // n)
    return xs[::step], ys[::step]


def decimate_minmax(xs, ys, n=1500) -> tuple[list, list]:
    """At most about ``2 n`` points: each bucket of samples keeps its minimum and its
    maximum, in time order, so that error peaks stay visible however long the log. A
    missing value (None, NaN) in a bucket keeps its place, so that the line breaks there."""
    m = len(xs)
    step = max(1, -(-m // n))
    if step == 1:
        return list(xs), list(ys)
    ox, oy = [], []
    for i in range(0, m, step):
        lo = hi = gap = None
        for j in range(i, min(i + step, m)):
            y = ys[j]
            if y is None or not math.isfinite(y):
                gap = j if gap is None else gap
                continue
            if lo is None or y < ys[lo]:
                lo = j
            if hi is None or y > ys[hi]:
                hi = j
        keep = sorted({j for j in (lo, hi) if j is not None})
        if gap is not None:
            keep = sorted([*keep, gap])
        for j in keep:
            ox.append(xs[j])
            oy.append(None if j == gap else ys[j])
    return ox, oy


def svg_lines(
    series: list[tuple[str, list, list]], title: str, ylabel: str, width=900, height=220, wrap=None
) -> str:
    """A line plot of ``(label, x, y)`` series (None values break a line; with ``wrap``,
    so does a jump of more than half of it, e.g. yaw passing +-180 deg)."""
    pts = [
        (x, y)
        for _, xs, ys in series
        for x, y in zip(xs, ys, strict=False)
        if y is not None and math.isfinite(y)
    ]
    if not pts:
        return f"<p><em>{html.escape(title)}: no data</em></p>"
    x0, x1 = min(p[0] for p in pts), max(p[0] for p in pts)
    y0, y1 = min(p[1] for p in pts), max(p[1] for p in pts)
    if x1 == x0:
        x1 = x0 + 1
    if y1 == y0:
        y0, y1 = y0 - 1, y1 + 1
    ml, mr, mt, mb = 60, 10, 24, 30
    w, h = width - ml - mr, height - mt - mb

    def sx(x):
        return ml + (x - x0) / (x1 - x0) * w

    def sy(y):
        return mt + (1 - (y - y0) / (y1 - y0)) * h

    out = [
        f'<svg viewBox="0 0 {width} {height}" width="{width}" height="{height}" xmlns="http://www.w3.org/2000/svg">'
    ]
    out.append(
        f'<text x="{ml}" y="16" font-size="13" font-weight="bold">{html.escape(title)}</text>'
    )
    out.append(f'<rect x="{ml}" y="{mt}" width="{w}" height="{h}" fill="none" stroke="#999"/>')
    for frac in (0, 0.5, 1):
        yv = y0 + frac * (y1 - y0)
        out.append(
            f'<text x="{ml - 4}" y="{sy(yv) + 4:.1f}" font-size="10" text-anchor="end">{yv:.3g}</text>'
        )
        xv = x0 + frac * (x1 - x0)
        out.append(
            f'<text x="{sx(xv):.1f}" y="{height - 12}" font-size="10" text-anchor="middle">{xv:.4g}</text>'
        )
    out.append(
        f'<text x="12" y="{mt + h / 2:.0f}" font-size="10" transform="rotate(-90 12 {mt + h / 2:.0f})" text-anchor="middle">{html.escape(ylabel)}</text>'
    )
    for i, (label, xs, ys) in enumerate(series):
        xs, ys = decimate_minmax(xs, ys)
        color = COLORS[i % len(COLORS)]
        path, pen, prev = [], False, None
        for x, y in zip(xs, ys, strict=False):
            if y is None or not math.isfinite(y):
                pen = False
                continue
            if wrap is not None and prev is not None and abs(y - prev) > wrap / 2:
                pen = False
            prev = y
            path.append(f"{'L' if pen else 'M'}{sx(x):.1f},{sy(y):.1f}")
            pen = True
        out.append(f'<path d="{" ".join(path)}" fill="none" stroke="{color}" stroke-width="1.2"/>')
        out.append(
            f'<text x="{ml + 8 + 130 * i}" y="{mt + 14}" font-size="11" fill="{color}">{html.escape(label)}</text>'
        )
    out.append("</svg>")
    return "".join(out)


def svg_track(series: list[tuple[str, list, list]], title: str, size=500) -> str:
    """A north-east track plot with equal axes: ``(label, north, east)``."""
    pts = [(n, e) for _, ns, es in series for n, e in zip(ns, es, strict=False) if n is not None]
    if not pts:
        return f"<p><em>{html.escape(title)}: no data</em></p>"
    n0, n1 = min(p[0] for p in pts), max(p[0] for p in pts)
    e0, e1 = min(p[1] for p in pts), max(p[1] for p in pts)
    span = max(n1 - n0, e1 - e0, 1.0)
    m = 30

    def px(e):
        return m + (e - e0) / span * (size - 2 * m)

    def py(n):
        return size - m - (n - n0) / span * (size - 2 * m)

    out = [
        f'<svg viewBox="0 0 {size} {size}" width="{size}" height="{size}" xmlns="http://www.w3.org/2000/svg">'
    ]
    out.append(
        f'<text x="{m}" y="16" font-size="13" font-weight="bold">{html.escape(title)} (north up, {span:.0f} m across)</text>'
    )
    for i, (label, ns, es) in enumerate(series):
        ns, es = _decimate(ns, es, 3000)
        color = COLORS[i % len(COLORS)]
        d = " ".join(
            f"{'L' if j else 'M'}{px(e):.1f},{py(n):.1f}"
            for j, (n, e) in enumerate(zip(ns, es, strict=False))
            if n is not None
        )
        out.append(f'<path d="{d}" fill="none" stroke="{color}" stroke-width="1"/>')
        out.append(
            f'<text x="{m + 150 * i}" y="{size - 8}" font-size="11" fill="{color}">{html.escape(label)}</text>'
        )
    out.append("</svg>")
    return "".join(out)


def svg_bars(items: list[tuple[str, float]], title: str, width=900) -> str:
    if not items:
        return ""
    h = 16 * len(items) + 30
    vmax = max(v for _, v in items) or 1.0
    out = [
        f'<svg viewBox="0 0 {width} {h}" width="{width}" height="{h}" xmlns="http://www.w3.org/2000/svg">'
    ]
    out.append(f'<text x="4" y="16" font-size="13" font-weight="bold">{html.escape(title)}</text>')
    for i, (label, v) in enumerate(items):
        y = 26 + 16 * i
        out.append(
            f'<text x="200" y="{y + 11}" font-size="11" text-anchor="end">{html.escape(label)}</text>'
        )
        out.append(
            f'<rect x="206" y="{y}" width="{(width - 300) * v / vmax:.1f}" height="12" fill="#1f77b4"/>'
        )
        out.append(
            f'<text x="{210 + (width - 300) * v / vmax:.1f}" y="{y + 11}" font-size="11">{v:.2f} Hz</text>'
        )
    out.append("</svg>")
    return "".join(out)


def html_report(report: dict, pipelines: dict) -> str:
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>mavkin analysis: {html.escape(report['source'])}</title>",
        "<style>body{font-family:sans-serif;margin:20px;max-width:960px}pre{background:#f4f4f4;padding:8px;overflow:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}</style></head><body>",
        f"<h1>mavkin analysis: {html.escape(report['source'])}</h1>",
        f"<p>{report['duration_s']:.1f} s; {sum(report['messages'].values())} messages; analysed in {report['timing']['wall_s']:.2f} s.</p>",
    ]
    for v in report["vehicles"]:
        p = pipelines.get(v["sysid"])
        a = v["attitude"]
        parts.append(f"<h2>Vehicle {v['sysid']}</h2>")
        if a["reason"]:
            parts.append(f"<p><strong>Attitude not scored:</strong> {html.escape(a['reason'])}</p>")
        rows = []

        def cells(s: dict) -> str:
            return (
                "".join(
                    f"<td>{s[k]:.3f}</td>" if s.get(k) is not None else "<td>-</td>"
                    for k in ("roll_rms_deg", "pitch_rms_deg", "yaw_rms_deg")
                )
                + f"<td>{s.get('samples', 0)}</td>"
            )

        for label, key in COMPARISONS:
            s = a.get(key)
            if s:
                rows.append(f"<tr><th>{label}</th>{cells(s)}{cells(s.get('settled') or {})}</tr>")
        if rows:
            start = (a.get("settled") or {}).get("start_s")
            since = f"settled, from {start:.1f} s" if start is not None else "settled: never"
            parts.append(
                "<table><tr><th></th><th colspan=4>whole log</th>"
                f"<th colspan=4>{since}</th></tr><tr><th>RMS (deg)</th>"
                + "<th>roll</th><th>pitch</th><th>yaw</th><th>samples</th>" * 2
                + "</tr>"
                + "".join(rows)
                + "</table>"
            )
        if p is not None and p.series is not None:
            s = p.series
            t = s["t"]
            tt = s["truth_t"]
            for i, axis in enumerate(("roll", "pitch", "yaw")):
                series = [
                    ("ours", t, [math.degrees(e[i]) for e in s["own"]]),
                    ("autopilot", t, [math.degrees(e[i]) for e in s["ap"]]),
                ]
                if tt:
                    series.append(("truth", tt, [math.degrees(e[i]) for e in s["truth"]]))
                parts.append(
                    svg_lines(series, f"{axis}", "deg", wrap=360.0 if axis != "pitch" else None)
                )
            from mavkin.vehicle.compare import euler_error_deg

            e = [euler_error_deg(o, ap) for o, ap in zip(s["own"], s["ap"], strict=False)]
            errs = [
                (f"{ax} error", t, [x[i] for x in e])
                for i, ax in enumerate(("roll", "pitch", "yaw"))
            ]
            parts.append(svg_lines(errs, "ours minus autopilot", "deg"))
            if s["gyro_err"]:
                gt = [g[0] for g in s["gyro_err"]]
                gs = []
                for j, name in enumerate(("quat", "dcm", "mrp", "euler321")):
                    vals = [
                        None if g[j + 1] is None else math.sqrt(sum(c * c for c in g[j + 1]))
                        for g in s["gyro_err"]
                    ]
                    gs.append((name, gt, vals))
                parts.append(
                    svg_lines(
                        gs, "gyro-only drift vs autopilot (norm of roll, pitch, yaw errors)", "deg"
                    )
                )
            if s["gps_ned"]:
                parts.append(
                    svg_track(
                        [
                            ("GPS", [g[0] for g in s["gps_ned"]], [g[1] for g in s["gps_ned"]]),
                            (
                                "planar DR",
                                [None if d is None else d[0] for d in s["dr_planar"]],
                                [None if d is None else d[1] for d in s["dr_planar"]],
                            ),
                            (
                                "strapdown",
                                [None if d is None else d[0] for d in s["dr_strapdown"]],
                                [None if d is None else d[1] for d in s["dr_strapdown"]],
                            ),
                        ],
                        "dead reckoning vs GPS",
                    )
                )
        rates = sorted(((k, m["mean_rate_hz"]) for k, m in v["rates"].items()), key=lambda x: -x[1])
        parts.append(svg_bars(rates, "message rates (vehicle clock)"))
    parts.append(
        "<h2>Full result</h2><pre>"
        + html.escape(json.dumps(report, indent=1, default=str))
        + "</pre>"
    )
    parts.append("</body></html>")
    return "".join(parts)

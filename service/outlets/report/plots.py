"""The report's figures, drawn with matplotlib and kept as inline SVG (text as text, so
the page stays small and the words searchable). Time axes in s from the start of the
session, angles in deg; every line decimated with each bucket's min and max kept."""

from __future__ import annotations

import io
import math
import re

COLORS = {"ours": "#1f5fbf", "autopilot": "#c0392b", "onboard DCM": "#2e8b57", "truth": "#222222"}
STYLES = {"ours": "-", "autopilot": "--", "onboard DCM": ":", "truth": "-"}
WIDTHS = {"ours": 1.3, "autopilot": 1.1, "onboard DCM": 1.3, "truth": 0.8}
# ours minus the autopilot, per axis (no estimator's colour: it is the two's difference)
DIFF_COLOR = "#333333"
AXIS_STYLES = {"roll": "-", "pitch": "--", "yaw": "-."}
ALERT_COLOR = "#e67e22"
SETTLED_COLOR = "#e8eef7"
MAX_POINTS = 1500  # decimation buckets per line


def decimate_minmax(xs, ys, n=MAX_POINTS) -> tuple[list, list]:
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


def _nan(ys) -> list[float]:
    """Floats, NaN for a missing value (matplotlib breaks the line there)."""
    return [math.nan if y is None else float(y) for y in ys]


def _breaks(xs, ys, wrap: float | None = None) -> tuple[list[float], list[float]]:
    """``(x, y)`` with gaps as NaN; with ``wrap`` (deg), a jump of more than half of it (yaw
    through +-180) gets a gap too, so that no line is drawn across the plot."""
    ox: list[float] = []
    oy: list[float] = []
    prev = None
    for x, y in zip(xs, ys, strict=True):
        v = math.nan if y is None else float(y)
        if wrap is not None and prev is not None and abs(v - prev) > wrap / 2:
            ox.append(x)
            oy.append(math.nan)
        ox.append(x)
        oy.append(v)
        prev = v if math.isfinite(v) else None
    return ox, oy


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # no display, no GUI toolkit
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "svg.fonttype": "none",  # text stays text: small, sharp, searchable
            "font.size": 9,
            "font.family": "sans-serif",
            "axes.grid": True,
            "grid.color": "#dddddd",
            "grid.linewidth": 0.6,
            "axes.spines.top": False,
            "axes.spines.right": False,
            "path.simplify": True,
        }
    )
    return plt


def to_svg(fig, name: str) -> str:
    """The figure as an inline SVG that scales with the page (no fixed width/height)."""
    plt = _pyplot()
    plt.rcParams["svg.hashsalt"] = f"mavkin-{name}"  # ids: stable, distinct per figure
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)
    svg = buf.getvalue()
    svg = svg[svg.index("<svg") :]
    # the RDF metadata block names namespaces by URL: nothing a page needs, and nothing
    # that looks like a fetch
    svg = re.sub(r"\s*<metadata>.*?</metadata>", "", svg, count=1, flags=re.S)
    svg = re.sub(
        r'<svg([^>]*?) width="[^"]*" height="[^"]*"',
        rf'<svg\1 class="plot" role="img" aria-label="{name}"',
        svg,
        count=1,
    )
    return svg


def _marks(ax, alerts, messages, labels: bool) -> None:
    """Alerts shaded (numbered A1, A2, ... above the top axes), the autopilot's warnings as
    dotted lines (numbered M1, ...), on the time axis."""
    import matplotlib.transforms as mtransforms

    top = mtransforms.blended_transform_factory(ax.transData, ax.transAxes)
    for i, a in enumerate(alerts, 1):
        ax.axvspan(a["start_s"], a["end_s"], color=ALERT_COLOR, alpha=0.18, lw=0, zorder=0)
        if labels:
            ax.text(a["start_s"], 1.01, f"A{i}", transform=top, color=ALERT_COLOR,
                    fontsize=8, fontweight="bold", va="bottom", clip_on=False)  # fmt: skip
    # the warnings close together (within 2 % of the time axis) share one label: M3-M5
    lo, hi = ax.get_xlim() if ax.has_data() else (0.0, 1.0)
    near = 0.02 * (hi - lo)
    groups: list[list[int]] = []
    for i, m in enumerate(messages, 1):
        ax.axvline(m["t_s"], color="#7f7f7f", lw=0.7, ls=":", zorder=1)
        if groups and m["t_s"] - messages[groups[-1][0] - 1]["t_s"] <= near:
            groups[-1].append(i)
        else:
            groups.append([i])
    if labels:
        for g in groups:
            name = f"M{g[0]}" if len(g) == 1 else f"M{g[0]}-M{g[-1]}"
            ax.text(messages[g[0] - 1]["t_s"], 1.01, name, transform=top, color="#555555",
                    fontsize=7, va="bottom", ha="right", clip_on=False)  # fmt: skip


def _settled(ax, spans) -> None:
    for start, end in spans:
        ax.axvspan(start, end, color=SETTLED_COLOR, lw=0, zorder=-1)


def _legend(fig, axes, extra=()) -> None:
    """One legend for the figure, above the plots: it never covers a line."""
    import matplotlib.patches as mpatches

    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    for color, lab, alpha in extra:
        handles.append(mpatches.Patch(color=color, alpha=alpha, lw=0))
        labels.append(lab)
    # constrained layout makes room for it above the axes (and their A/M labels)
    fig.legend(handles, labels, loc="outside upper center", ncol=min(4, len(labels)),
               frameon=False, fontsize=8)  # fmt: skip


def attitude_figure(lines: dict, spans, alerts, messages):
    """Roll, pitch and yaw (deg) against time: ``lines[name] = (t, [(r, p, y) rad])`` for
    ours, autopilot, onboard DCM, truth (those present)."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 6.6), sharex=True, layout="constrained")
    for i, (ax, axis) in enumerate(zip(axes, ("roll", "pitch", "yaw"), strict=True)):
        _settled(ax, spans)
        for name in ("truth", "onboard DCM", "autopilot", "ours"):
            if name not in lines:
                continue
            t, e = lines[name]
            x, y = decimate_minmax(t, [None if v is None else math.degrees(v[i]) for v in e])
            x, y = _breaks(x, y, 360.0 if axis == "yaw" else None)
            ax.plot(x, y, STYLES[name],
                    color=COLORS[name], lw=WIDTHS[name], label=name)  # fmt: skip
        ax.set_ylabel(f"{axis} (deg)")
        _marks(ax, alerts, messages, labels=i == 0)
    axes[-1].set_xlabel("time (s from the start)")
    _legend(fig, axes, _span_keys(spans, alerts))
    fig.align_ylabels(axes)
    return fig


def _span_keys(spans, alerts):
    keys = []
    if spans:
        keys.append((SETTLED_COLOR, "settled window", 1.0))
    if alerts:
        keys.append((ALERT_COLOR, "alert", 0.18))
    return keys


def error_figure(t, errors, thresholds, spans, alerts, messages, truth_lines=None):
    """Ours minus the autopilot (deg) per axis with the alert thresholds; with truth, the
    tilt error (deg) of each estimator against it."""
    plt = _pyplot()
    rows = 2 if truth_lines else 1
    fig, axes = plt.subplots(
        rows, 1, figsize=(9, 2.6 * rows + 0.6), sharex=True, squeeze=False, layout="constrained"
    )
    ax = axes[0][0]
    _settled(ax, spans)
    # the axes told apart by line style: colour means an estimator in every figure
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        x, y = decimate_minmax(t, [None if e is None else e[i] for e in errors])
        ax.plot(x, _nan(y), AXIS_STYLES[axis], color=DIFF_COLOR, lw=1.0,
                label=f"{axis}: ours minus autopilot")  # fmt: skip
    for thr, ls in ((thresholds.get("roll"), "--"), (thresholds.get("yaw"), ":")):
        if thr:
            ax.axhline(thr, color="#888888", lw=0.8, ls=ls)
            ax.axhline(-thr, color="#888888", lw=0.8, ls=ls)
    ax.set_ylabel("difference (deg)")
    _marks(ax, alerts, messages, labels=True)
    if truth_lines:
        ax2 = axes[1][0]
        _settled(ax2, spans)
        for name, (tt, tilt) in truth_lines.items():
            x, y = decimate_minmax(tt, tilt)
            ax2.plot(x, _nan(y), STYLES[name], color=COLORS[name], lw=WIDTHS[name],
                     label=f"{name}: tilt error vs truth")  # fmt: skip
        ax2.set_ylabel("tilt error (deg)")
        ax2.set_ylim(bottom=0)
        _marks(ax2, alerts, messages, labels=False)
    axes[-1][0].set_xlabel("time (s from the start)")
    _legend(fig, [a[0] for a in axes], _span_keys(spans, alerts))
    return fig


def drift_figure(drifts: dict):
    """Gyro-only propagators' drift from the autopilot (deg) against time:
    ``drifts[name] = (t, deg)``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 2.8), layout="constrained")
    for name, (t, vals) in drifts.items():
        x, y = decimate_minmax(t, vals)
        ax.plot(x, _nan(y), lw=1.0, label=name)
    ax.set_ylabel("drift (deg)")
    ax.set_xlabel("time (s from the start)")
    ax.set_ylim(bottom=0)
    _legend(fig, [ax])
    return fig


def ekf_figure(t, ratios: dict):
    """The autopilot EKF's innovation test ratios against time, with its warning (0.5)
    and rejection (1.0) levels: ``ratios[name] = values`` at times ``t``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9, 2.4), layout="constrained")
    for name, vals in ratios.items():
        x, y = decimate_minmax(t, vals)
        ax.plot(x, _nan(y), lw=1.0, label=name)
    for level, style in ((0.5, ":"), (1.0, "--")):
        ax.axhline(level, color="#888", lw=0.8, ls=style)
    ax.set_ylabel("test ratio")
    ax.set_xlabel("time (s from the start)")
    ax.set_ylim(bottom=0)
    _legend(fig, [ax])
    return fig


def innovations_figure(t, panels: dict):
    """The autopilot EKF's innovations against time, one panel a unit:
    ``panels[ylabel] = {name: values}`` at times ``t``."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 1.6 * len(panels) + 0.6),
                             sharex=True, layout="constrained", squeeze=False)  # fmt: skip
    axes = [a[0] for a in axes]
    for ax, (label, lines) in zip(axes, panels.items(), strict=True):
        for name, vals in lines.items():
            x, y = decimate_minmax(t, vals)
            ax.plot(x, _nan(y), lw=1.0, label=name)
        ax.set_ylabel(label)
        ax.set_ylim(bottom=0)
    axes[-1].set_xlabel("time (s from the start)")
    _legend(fig, axes)
    return fig


def _scale_length(span: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) about a fifth of ``span`` (m)."""
    target = max(span / 5, 1e-3)
    p = 10 ** math.floor(math.log10(target))
    return next(m * p for m in (5, 2, 1) if m * p <= target)


def track_figure(tracks: dict):
    """North-east map (m about home, north up, equal scales) with a scale bar:
    ``tracks[label] = (north, east)``."""
    plt = _pyplot()
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    fig, ax = plt.subplots(figsize=(6, 6.4), layout="constrained")
    styles = {"GPS": ("-", "#222222", 1.4), "planar DR": ("--", "#1f5fbf", 1.1),
              "strapdown DR": (":", "#c0392b", 1.3)}  # fmt: skip
    ns, es = [], []
    for label, (n, e) in tracks.items():
        step = max(1, len(n) // 4000)
        n, e = _nan(n[::step]), _nan(e[::step])
        ls, color, lw = styles.get(label, ("-", None, 1.0))
        ax.plot(e, n, ls, color=color, lw=lw, label=label)
        ns += [v for v in n if math.isfinite(v)]
        es += [v for v in e if math.isfinite(v)]
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    if ns and es:
        span = max(max(ns) - min(ns), max(es) - min(es), 1.0)
        length = _scale_length(span)
        bar = AnchoredSizeBar(ax.transData, length, f"{length:g} m", "lower right",
                              pad=0.5, frameon=False, size_vertical=span / 300)  # fmt: skip
        ax.add_artist(bar)
    _legend(fig, [ax])
    return fig

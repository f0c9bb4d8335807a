"""``analyze --report``: the figures (checked on matplotlib's own objects: legend clear of
the plots, nothing outside the figure, round ticks, peaks kept), the page (self-contained,
offline, a summary in words) and the page in headless Chromium at laptop and phone widths,
for the simulator's fault scenario and the shared SITL logs. Screenshots in .artifacts/."""

import math
import os
import re

import pytest
from mavkin.commands.analyze import analyze
from mavkin.outlets.report import html_report
from mavkin.outlets.report.plots import _scale_length, attitude_figure, error_figure
from mavkin.sim.faults import parse_fault

from .browser import ARTIFACTS, Page
from .conftest import shared_log, write_sim_tlog

SITL = (
    "copter_guided_square.tlog",
    "plane_sitl_figure8.tlog",
    "copter_vibe_motor_guided_loops.tlog",
)
WIDTHS = {"laptop": (1366, 800), "phone": (390, 844)}


def _round_step(step: float) -> bool:
    mant = step / 10 ** math.floor(math.log10(step))
    return any(abs(mant - m) < 1e-9 for m in (1.0, 2.0, 2.5, 5.0, 10.0))


def _check_layout(fig):
    """The legend covers no axes, every text lies inside the figure, the ticks are round."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    page = fig.bbox
    (legend,) = fig.legends
    lb = legend.get_window_extent(r)
    for ax in fig.axes:
        assert not lb.overlaps(ax.get_window_extent(r)), "the legend covers a plot"
        (x0, x1), (y0, y1) = sorted(ax.get_xlim()), sorted(ax.get_ylim())
        drawn = [  # tick labels of ticks inside the view (the others are not drawn)
            *(t for t in ax.get_xticklabels() if x0 <= t.get_position()[0] <= x1),
            *(t for t in ax.get_yticklabels() if y0 <= t.get_position()[1] <= y1),
        ]
        for t in (*ax.texts, ax.xaxis.label, ax.yaxis.label, *drawn):
            if t.get_visible() and t.get_text():
                b = t.get_window_extent(r)
                assert page.x0 - 1 <= b.x0 and b.x1 <= page.x1 + 1, t.get_text()
                assert page.y0 - 1 <= b.y0 and b.y1 <= page.y1 + 1, t.get_text()
        for ticks in (ax.get_xticks(), ax.get_yticks()):
            steps = {round(b - a, 9) for a, b in zip(ticks, ticks[1:], strict=False)}
            assert len(steps) == 1 and _round_step(steps.pop()), list(ticks)


def test_the_figures_keep_their_legend_clear_their_text_inside_and_their_ticks_round():
    t = [i * 0.02 for i in range(30_000)]  # 600 s at 50 Hz
    own = [
        (
            0.01 * math.sin(x / 7),
            0.02 * math.cos(x / 5),
            math.atan2(math.sin(x / 30), math.cos(x / 30)),
        )
        for x in t
    ]
    ap = [(r + 0.002, p, y) for r, p, y in own]
    alerts = [{"start_s": 200.0, "end_s": 230.0, "axis": "roll", "peak_deg": 9.0}]
    msgs = [{"t_s": 201.0, "text": "EKF3 lane switch 1", "severity": 2}]
    fig = attitude_figure({"ours": (t, own), "autopilot": (t, ap)}, [(30.0, 600.0)], alerts, msgs)
    assert [ax.get_ylabel() for ax in fig.axes] == ["roll (deg)", "pitch (deg)", "yaw (deg)"]
    assert fig.axes[-1].get_xlabel() == "time (s from the start)"
    labels = [tx.get_text() for tx in fig.legends[0].get_texts()]
    assert labels == ["autopilot", "ours", "settled window", "alert"]
    _check_layout(fig)
    errors = [(0.1, -0.1, 0.5)] * len(t)
    errors[12_345] = (9.25, 0.0, 0.0)  # a one-sample peak must show however many samples
    fig = error_figure(t, errors, {"roll": 5.0, "yaw": 15.0}, [], alerts, msgs)
    assert fig.axes[0].get_ylim()[1] >= 9.25
    _check_layout(fig)
    # colour means an estimator in every figure: the three axes of the difference share
    # one colour that is no estimator's, and differ by line style
    from matplotlib.colors import to_hex
    from mavkin.outlets.report.plots import COLORS

    diff = [ln for ln in fig.axes[0].get_lines() if "ours minus autopilot" in ln.get_label()]
    assert len(diff) == 3 and len({to_hex(ln.get_color()) for ln in diff}) == 1
    assert to_hex(diff[0].get_color()) not in {c.lower() for c in COLORS.values()}
    assert len({ln.get_linestyle() for ln in diff}) == 3
    assert len(set(COLORS.values())) == len(COLORS)


def test_the_scale_bar_is_a_round_length():
    assert [_scale_length(s) for s in (60.0, 770.0, 4.0, 12_000.0)] == [10.0, 100.0, 0.5, 2000.0]


@pytest.fixture(scope="module")
def fault_page(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    log = write_sim_tlog(d / "v.tlog", 120.0, scenario="square", seed=4,
                         faults=(parse_fault("vibration@60:30"),))  # fmt: skip
    r = analyze(log, progress=False, keep_pipelines=True)
    page = d / "v.html"
    page.write_text(html_report(r, r.pop("_pipelines")), encoding="utf-8")
    return page


def test_the_page_is_self_contained_and_says_what_happened_at_the_top(fault_page):
    text = fault_page.read_text()
    assert "<script" not in text and "<link" not in text and "src=" not in text
    urls = set(re.findall(r"https?://[^\"' <>]+", text))
    assert urls <= {"http://www.w3.org/2000/svg", "http://www.w3.org/1999/xlink"}, urls
    assert len(text) < 1_500_000  # five figures of a 2-minute flight
    summary = text[text.index("class=summary") : text.index("<h3>Scores")]
    assert "Ours agrees with the autopilot within" in summary
    assert "the autopilot&#x27;s EKF is degraded by vibration" in summary
    assert "Vibration compensation ON" in summary
    assert text.count("<svg") == 5 and "figure class=map" in text  # with the EKF ratios


def _look(browser, path, name):
    """The page at both widths: no horizontal scroll, the figures drawn, no error, nothing
    fetched; a screenshot of each."""
    for width_name, (w, h) in WIDTHS.items():
        p = Page(browser, "about:blank", width=w, height=h)
        fetched: list[str] = []

        def outside(req, fetched=fetched):
            if not req.url.startswith("file:"):
                fetched.append(req.url)

        p.page.on("request", outside)
        try:
            p.page.goto(f"file://{path}")
            assert p.js("document.documentElement.scrollWidth") <= w, (
                f"{name} scrolls sideways at {w} px"
            )
            sizes = p.js(
                "[...document.querySelectorAll('svg.plot')].map(s => s.getBoundingClientRect().width)"
            )
            assert sizes and min(sizes) >= min(400, w - 40), sizes
            assert p.js("document.querySelector('.summary').innerText.length") > 50
            # a number in a table is never broken over lines (the table scrolls instead)
            broken = p.js(
                "[...document.querySelectorAll('td:not(.text)')].filter(td => {"
                " const r = document.createRange(); r.selectNodeContents(td);"
                " return r.getClientRects().length > 1; }).map(td => td.innerText)"
            )
            assert broken == [], f"{name} at {w} px breaks numbers: {broken[:5]}"
            assert p.errors == [] and fetched == []
            p.shot(f"report-{name}-{width_name}.png")
        finally:
            p.close()


def test_the_fault_report_reads_in_a_browser(browser, fault_page):
    _look(browser, fault_page, "vibration-fault")
    assert os.path.getsize(os.path.join(ARTIFACTS, "report-vibration-fault-phone.png")) > 10_000


@pytest.mark.parametrize("name", SITL)
def test_the_reports_of_the_shared_sitl_logs_read_in_a_browser(browser, tmp_path, name):
    r = analyze(shared_log(name), progress=False, keep_pipelines=True)
    page = tmp_path / f"{name}.html"
    page.write_text(html_report(r, r.pop("_pipelines")), encoding="utf-8")
    text = page.read_text()
    assert "onboard DCM" in text and "truth" in text and "Dead reckoning" in text
    _look(browser, page, name.removesuffix(".tlog"))


def test_the_summary_says_when_the_tilt_reference_moved_to_a_spare_imu():
    from mavkin.outlets.report.summary import sentences

    v = {
        "attitude": {
            "imu_source": "RAW_IMU",
            "accel_spare": [
                {"t_s": 218.1, "to": "SCALED_IMU2", "own_mean_g": 0.936},
                {"t_s": 240.0, "to": None, "own_mean_g": 0.99},
            ],
        },
        "alerts": [],
        "dead_reckoning": {},
    }
    text = " ".join(sentences(v))
    assert (
        "From 218.1 s our tilt reference was SCALED_IMU2's accelerometer: "
        "RAW_IMU's read 0.936 g on average." in text
    )
    assert "From 240.0 s it was RAW_IMU's own again." in text

"""The dashboard in a real headless Chromium (Debian's, driven by Playwright) against a real
service. Screenshots go to .artifacts/ (not committed)."""

import json
import os
import statistics

import httpx
import pytest

from .browser import Page
from .live import Mavkin


@pytest.fixture(scope="module", params=["one process", "web process"])
def service(request):
    """The service, and the same with --web-process: the tests of what reaches the page
    (the websocket, the actions) run on both; those of the page alone on one process."""
    web = ["--web-process"] if request.param == "web process" else []
    with Mavkin("run", "sim", "--no-zenoh", "--speed", "4", *web) as m:
        m.wait_up()
        yield m


def _canvas(p, cid):
    return p.js(f"document.getElementById('{cid}').toDataURL()")


def test_the_dashboard_shows_live_numbers_that_match_the_api(browser, service):
    p = Page(browser, service.url + "/")
    try:
        p.wait("window.mavkin.last && window.mavkin.last.estimate && window.mavkin.last.autopilot",
               what="a state frame")  # fmt: skip
        p.wait("window.mavkin.frames > 40", what="frames")
        before = {c: _canvas(p, c) for c in ("horizon", "chart-roll", "chart-err", "heading")}
        t0 = p.js("window.mavkin.last.t")
        p.wait(f"window.mavkin.last.t > {t0} + 1.5", what="1.5 s of vehicle time")
        after = {c: _canvas(p, c) for c in before}
        for c in ("horizon", "chart-roll", "chart-err"):
            assert after[c] != before[c], f"{c} did not change"
        # what the page shows is what the API says (the vehicle moves on: small tolerance)
        shown = {ax: float(p.text(f"#own-{ax}")) for ax in ("roll", "pitch", "yaw")}
        api = httpx.get(service.url + "/api/vehicles/1/state").json()["estimate"]
        for ax, tol in (("roll", 2.0), ("pitch", 2.0), ("yaw", 5.0)):
            d = (shown[ax] - api[ax + "_deg"] + 180) % 360 - 180
            assert abs(d) < tol, (ax, shown[ax], api[ax + "_deg"])
        assert float(p.text("#ap-roll")) == pytest.approx(api["roll_deg"], abs=3.0)
        # the autopilot's onboard DCM (the simulator sends AHRS2 at 10 Hz) has its row
        assert p.js("!document.getElementById('dcm-row').hidden")
        dcm = httpx.get(service.url + "/api/vehicles/1/state").json()["onboard_dcm"]
        assert float(p.text("#dcm-roll")) == pytest.approx(dcm["roll_deg"], abs=3.0)
        assert p.text("#conn") == "live" and p.text("#link-pill") == "link up"
        assert "RAW_IMU" in p.text("#link")
        tilt = p.js(
            "[...document.querySelectorAll('#link dt')]"
            ".find((d) => d.textContent === 'tilt reference').nextElementSibling.textContent"
        )
        assert tilt == "RAW_IMU's accelerometer"  # one IMU in the simulator: no spare
        times = p.js("window.mavkin.frameTimes")
        med, p95 = statistics.median(times), sorted(times)[int(0.95 * len(times))]
        print(f"\ndashboard draw time per frame at 20 Hz: median {med:.2f} ms, p95 {p95:.2f} ms "
              f"over {len(times)} frames")  # fmt: skip
        assert p95 < 50.0  # 20 Hz leaves 50 ms a frame
        p.shot("dashboard-laptop.png")
        assert p.errors == []
    finally:
        p.close()


@pytest.mark.parametrize("service", ["one process"], indirect=True)  # the page alone
@pytest.mark.parametrize("width", [1366, 390])
def test_the_flight_card_says_what_the_api_and_the_simulator_say(browser, service, width):
    """The simulator is an armed copter in GUIDED (custom mode 4) on a 12.0 V battery
    drawing 5 A at 80 %: the card says so, and its altitude is the API's, on a laptop
    and on a phone."""
    p = Page(browser, service.url + "/", width=width, height=900)
    try:
        p.wait("[...document.querySelectorAll('#flight dt')].some((d) => d.textContent === 'battery')",
               what="the flight card with the battery")  # fmt: skip
        state = service.url + "/api/vehicles/1/state"
        before = httpx.get(state).json()["status"]["flight"]["now"]["altitude_relative_m"]
        rows = dict(p.js(
            "[...document.querySelectorAll('#flight dt')].map((d) => [d.textContent, d.nextElementSibling.textContent])"
        ))  # fmt: skip
        assert rows["mode"] == "GUIDED" and rows["armed"] == "armed"
        assert rows["EKF"] == "good"  # every flag the simulator's EKF reports is set
        assert rows["battery"] == "12.00 V, 5.0 A, 80 %"
        assert rows["vehicle"].startswith("quadrotor")
        assert rows["failsafes"] == "none"
        after = httpx.get(state).json()["status"]["flight"]["now"]["altitude_relative_m"]
        shown = float(rows["altitude"].split(" m relative")[0])
        # the vehicle climbs while the page and the API are read: the page's altitude lies
        # between the API's just before and just after (to its 0.1 m and a status's age)
        assert min(before, after) - 0.5 <= shown <= max(before, after) + 0.5, (before, shown, after)
    finally:
        p.close()


@pytest.mark.parametrize("service", ["one process"], indirect=True)  # the page alone
def test_each_canvas_keeps_its_css_size_while_it_draws(browser, service):
    """The drawing size follows the displayed size; the displayed size must not follow
    the drawing size back (a loop that once grew the heading tape into a square): every
    canvas's size, read every 0.1 s over 3 s of drawing (60 s with MAVKIN_SOAK=1), never
    changes."""
    seconds = 60 if os.environ.get("MAVKIN_SOAK") == "1" else 3
    p = Page(browser, service.url + "/")
    try:
        p.wait("window.mavkin.frames > 5", what="frames")
        size = "[...document.querySelectorAll('canvas')].map((c) => [c.id, c.clientWidth, c.clientHeight])"
        first = p.js(size)
        # sampled by the page itself, so that no change between two reads goes unseen
        p.js(f"window.sizes = new Set(); window.sizer = setInterval(() => "
             f"window.sizes.add(JSON.stringify({size})), 100)")  # fmt: skip
        t0 = p.js("window.mavkin.last.t")
        p.wait(f"window.mavkin.last.t > {t0} + {seconds}", timeout=seconds + 30.0,
               what=f"{seconds} s of drawing")  # fmt: skip
        p.js("clearInterval(window.sizer)")
        assert p.js("[...window.sizes]") == [json.dumps(first, separators=(",", ":"))]
        assert p.js(size) == first
        # drawn while hidden (no layout: no width), then shown again: each canvas takes
        # its CSS size back, not the size it was drawn at meanwhile
        for display in ("none", ""):
            p.js(
                f"document.querySelectorAll('.card').forEach((c) => (c.style.display = '{display}'))"
            )
            n = p.js("window.mavkin.frames")
            p.wait(f"window.mavkin.frames > {n} + 5", what="frames drawn")
        assert p.js(size) == first
        heading = dict((c[0], c[1:]) for c in first)["heading"]
        assert heading[1] < heading[0] / 4  # a tape, not a square
    finally:
        p.close()


@pytest.mark.parametrize("service", ["one process"], indirect=True)  # the page alone
def test_each_estimator_has_one_colour_and_the_charts_pause_and_widen(browser, service):
    """Ours, the autopilot's EKF, its onboard DCM and truth each have one colour, none the
    difference's (whose axes differ by line style); the charts paused hold their picture
    while the vehicle moves on, and a 10 min window is drawn from the history ring."""
    p = Page(browser, service.url + "/")
    try:
        p.wait("window.mavkin.last && window.mavkin.last.estimate && window.mavkin.frames > 20",
               what="state frames")  # fmt: skip
        colour = "(k) => getComputedStyle(document.querySelector('i.k.' + k)).backgroundColor"
        keys = ["own", "ap", "dcm", "truth", "diff"]
        shown = p.js(f"{keys}.map({colour})")
        assert len(set(shown)) == 5, dict(zip(keys, shown, strict=True))
        styles = p.js("['diff', 'diff.dashed', 'diff.dotted'].map((k) => "
                      "getComputedStyle(document.querySelector('i.k.' + k)).borderTopStyle)")  # fmt: skip
        assert styles == ["none", "dashed", "dotted"], styles
        p.page.click("#chart-pause")
        p.wait("window.mavkin.chart().paused", what="the charts paused")
        held = {c: _canvas(p, c) for c in ("chart-roll", "chart-err")}
        t0 = p.js("window.mavkin.last.t")
        p.wait(f"window.mavkin.last.t > {t0} + 1", what="a second of vehicle time")
        assert {c: _canvas(p, c) for c in held} == held  # nothing moved while paused
        p.page.click("#chart-pause")
        p.wait("!window.mavkin.chart().paused", what="the charts resumed")
        p.wait(f"document.getElementById('chart-roll').toDataURL() !== {held['chart-roll']!r}",
               what="the charts moving again")  # fmt: skip
        with p.page.expect_request(lambda r: "/history?seconds=600" in r.url):
            p.page.select_option("#chart-window", "600")
        h = httpx.get(service.url + "/api/vehicles/1/history?seconds=600&hz=1").json()
        ring = h["t"][-1] - h["t"][0]
        p.wait(f"window.mavkin.chart().window === 600 && window.mavkin.chart().span > {ring} - 2",
               what="the 10 min window from the ring")  # fmt: skip
        assert not p.errors, p.errors
    finally:
        p.close()


@pytest.mark.parametrize("service", ["one process"], indirect=True)  # the page alone
def test_rates_are_a_table_and_agreeing_propagators_one_row(browser, service):
    """The message rates as a table, the API's figures; the four gyro-only propagators,
    which agree within 0.1 deg away from the Euler singularity, as one row."""
    p = Page(browser, service.url + "/")
    try:
        p.wait("document.querySelectorAll('#rates-body tr').length >= 5", what="the rates table")
        p.wait("document.querySelector('#row-quat th').textContent === 'all four agree'",
               timeout=30.0, what="the propagators agreeing")  # fmt: skip
        shown = dict(p.js(
            "[...document.querySelectorAll('#rates-body tr')].map((r) => [r.cells[0].textContent, Number(r.cells[1].textContent)])"
        ))  # fmt: skip
        api = httpx.get(service.url + "/api/vehicles/1/state").json()["status"]["link_stats"][
            "rates_hz"
        ]
        assert set(shown) == set(api)
        assert shown["RAW_IMU"] == pytest.approx(api["RAW_IMU"], abs=1.0)
        hidden = p.js(
            "['dcm', 'mrp', 'euler321'].map((n) => document.getElementById('row-' + n).hidden)"
        )
        assert hidden == [True, True, True]
    finally:
        p.close()


def test_the_outage_drill_shows_on_the_map(browser, service):
    p = Page(browser, service.url + "/")
    try:
        p.wait("window.mavkin.last && window.mavkin.last.gps", what="a GPS fix")
        p.page.fill("#outage-seconds", "4")
        p.page.click("#btn-outage")
        p.wait("document.getElementById('action-result').textContent.includes('GPS hidden')",
               what="the drill's answer")  # fmt: skip
        p.wait(
            "Number(document.getElementById('map').dataset.outageFixes) > 3", what="hidden fixes"
        )
        p.shot("dashboard-drill.png")
        p.wait("document.getElementById('outage-result').textContent.includes('planar DR')",
               15, what="the drill's score")  # fmt: skip
        assert p.errors == []
    finally:
        p.close()


@pytest.mark.parametrize("service", ["one process"], indirect=True)  # the page alone
def test_a_phone_sized_viewport_has_no_horizontal_scroll(browser, service):
    p = Page(browser, service.url + "/", width=390, height=844)
    try:
        p.wait("window.mavkin.frames > 10", what="frames")
        sw, cw = p.js(
            "[document.documentElement.scrollWidth, document.documentElement.clientWidth]"
        )
        assert sw <= cw, (sw, cw)
        p.shot("dashboard-phone.png")
        assert p.errors == []
    finally:
        p.close()

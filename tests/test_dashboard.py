"""The dashboard in a real headless Chromium (Debian's, driven by Playwright) against a real
service. Screenshots go to .artifacts/ (not committed)."""

import json
import os
import statistics
import time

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
        rows = dict(p.js(
            "[...document.querySelectorAll('#flight dt')].map((d) => [d.textContent, d.nextElementSibling.textContent])"
        ))  # fmt: skip
        assert rows["mode"] == "GUIDED" and rows["armed"] == "armed"
        assert rows["EKF"] == "good"  # every flag the simulator's EKF reports is set
        assert rows["battery"] == "12.00 V, 5.0 A, 80 %"
        assert rows["vehicle"].startswith("quadrotor")
        assert rows["failsafes"] == "none"
        now = httpx.get(service.url + "/api/vehicles/1/state").json()["status"]["flight"]["now"]
        shown = float(rows["altitude"].split(" m relative")[0])
        assert shown == pytest.approx(now["altitude_relative_m"], abs=0.5)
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


def test_the_page_reconnects_when_the_service_restarts(browser):
    m = Mavkin("run", "sim", "--no-zenoh").wait_up()
    port = m.port
    p = Page(browser, m.url + "/")
    try:
        p.wait("window.mavkin.frames > 5", what="frames")
        assert m.stop() == 0
        p.wait("document.getElementById('conn').textContent.startsWith('reconnecting')",
               10, what="the page to notice")  # fmt: skip
        m = Mavkin("run", "sim", "--no-zenoh", port=port).wait_up()
        p.wait("document.getElementById('conn').textContent === 'live'", 30, what="live again")
        n = p.js("window.mavkin.frames")
        p.wait(f"window.mavkin.frames > {n} + 10", what="frames from the new service")
        assert p.js("window.mavkin.reconnects") >= 1
        # the connection errors of a restart are the browser's own; no script error
        assert not [e for e in p.errors if "TypeError" in e or "ReferenceError" in e]
    finally:
        p.close()
        m.stop()


def test_no_vehicles_yet_is_said_in_words(browser):
    with Mavkin("run", "zenoh", "--zenoh-scouting", "off") as m:
        m.wait_up()
        p = Page(browser, m.url + "/")
        try:
            p.wait("!document.getElementById('no-vehicles').hidden", 10, what="the notice")
            assert "No vehicles yet" in p.text("#no-vehicles")
            assert p.errors == []
        finally:
            p.close()


def test_an_alert_shows_its_cause_and_evidence_as_the_api_gives_them(browser):
    """A vibration fault in the simulator (at 8x real time): the EKF is pulled off, the
    alert appears in the list with its cause in words and the evidence behind it on hover,
    the same words as ``/api/vehicles/1/history``'s alerts."""
    with Mavkin("run", "sim", "--no-zenoh", "--speed", "8", "--fault", "vibration@30:40") as m:
        m.wait_up()
        p = Page(browser, m.url + "/")
        try:
            p.wait("!document.getElementById('alert-banner').hidden", timeout=60.0,
                   what="the alert banner")  # fmt: skip
            # the banner lies over the page: shown or hidden, the page is as tall and
            # everything on it where it was (measured with nothing else changing)
            shown, hidden = p.js(
                "(() => { const b = document.getElementById('alert-banner');"
                " const m = () => [document.documentElement.scrollHeight,"
                " document.getElementById('attitude-card').getBoundingClientRect().top];"
                " const a = m(); b.hidden = true; const c = m(); b.hidden = false; return [a, c]; })()"
            )  # fmt: skip
            assert shown == hidden
            p.wait("document.querySelector('#alert-list .cause')", timeout=60.0,
                   what="an alert with a cause on the page")  # fmt: skip
            shown = p.js("document.querySelector('#alert-list .cause').textContent")
            hover = p.js("document.querySelector('#alert-list .cause').title")
            alerts = [a for a in m.api("/api/vehicles/1/history")["alerts"] if a.get("cause")]
            assert shown in [a["cause"] for a in alerts], (shown, alerts)
            assert "vibration" in shown
            evidence = {"\n".join(e["text"] for e in a["evidence"]) for a in alerts
                        if a["cause"] == shown}  # fmt: skip
            assert hover and hover in evidence
            p.shot("dashboard-alert-cause.png")
            assert p.errors == []
        finally:
            p.close()


def test_a_replay_says_so_and_shows_no_age_against_this_machines_clock(browser):
    """A real tlog from 2015 replayed: its host times are the log's wall clock. The page
    says "replay at 1x" where a live link says "live", and the delay and heartbeat age
    (which would be years) are not given; health says it too. Its replay bar pauses it
    (the page's vehicle time stops), seeks it forward and back (the page follows: its
    vehicle time and its charts' history are the new position's) and resumes it."""
    from .conftest import shared_log

    log = shared_log("sub_real_ardusub_small.tlog")
    with Mavkin("run", log, "--no-zenoh") as m:
        m.wait_up()
        assert httpx.get(m.url + "/api/health").json()["replay"]["speed"] == 1.0
        # and every status says it (the zenoh status is this same object)
        deadline = time.monotonic() + 20
        status = None
        while status is None and time.monotonic() < deadline:
            if httpx.get(m.url + "/api/vehicles").json():
                status = httpx.get(m.url + "/api/vehicles/1/state").json().get("status")
            if status is None:
                time.sleep(0.2)  # the first status comes with the first second of the log
        assert status and status["replay"] == {"speed": 1.0}
        p = Page(browser, m.url + "/")
        try:
            p.wait("window.mavkin.last && window.mavkin.last.estimate", 30, what="a state frame")
            p.wait("document.getElementById('link').textContent.includes('last heartbeat')",
                   20, what="the link rows")  # fmt: skip
            assert p.text("#conn") == "replay at 1x"
            assert p.text("#latency") == "- (replay)"
            age = p.js(
                "[...document.querySelectorAll('#link dt')]"
                ".find((d) => d.textContent === 'last heartbeat').nextElementSibling.textContent"
            )
            assert age == "- (replay)"
            _replay_bar(p)
        finally:
            p.close()


def _replay_bar(p):
    """The replay bar of a page on a replayed log (about 263 s, paced at 1x)."""
    est_t = "window.mavkin.last.estimate.t"
    p.wait("!document.getElementById('replay-bar').hidden && window.mavkin.replay",
           what="the replay bar")  # fmt: skip
    p.page.click("#replay-pause")
    p.wait("window.mavkin.replay.paused", what="paused")
    assert p.text("#replay-pause") == "Resume"
    held = p.js(est_t)
    time.sleep(1.0)  # a pause is nothing happening: watched for a second
    assert p.js(est_t) - held < 0.2

    def seek(permille, arrived):
        p.js(f"(() => {{ const s = document.getElementById('replay-seek'); s.value = '{permille}';"
             " s.dispatchEvent(new Event('change')); })()")  # fmt: skip
        r = "window.mavkin.replay"
        p.wait(f"{r}.seeking === null && {arrived} && {r}.position >= {permille / 1000}",
               30, what=f"the seek to {permille / 10} %")  # fmt: skip
        # the page follows: its state is the new position's
        p.wait(f"Math.abs({est_t} - window.mavkin.replay.t) < 2", 10, what="the page there")

    seek(800, "true")
    far = p.js(est_t)
    assert far - held > 150, (held, far)  # 80 % of about 263 s of vehicle time
    assert "paused" in p.text("#replay-where")
    seek(200, "window.mavkin.replay.rewinds === 1")
    back = p.js(est_t)
    assert held + 20 < back < far - 100, (held, back, far)
    p.shot("dashboard-replay.png")
    p.page.click("#replay-pause")
    p.wait("!window.mavkin.replay.paused", what="resumed")
    p.wait(f"{est_t} > {back} + 1", 10, what="the replay playing again")


def test_the_fleet_page_shows_twenty_vehicles_and_opens_each(browser):
    """``mavkin sim --serve --vehicles 20`` into ``mavkin run udpin:``: the fleet page has
    a card for each of the 20, with the API's mode and type, updating; at 390 px it does
    not scroll sideways; a card opens that vehicle's dashboard."""
    import socket
    import subprocess
    import sys

    from .live import free_port, wait_for

    port = free_port(socket.SOCK_DGRAM)
    sim = subprocess.Popen(
        [sys.executable, "-m", "mavkin", "sim", "--serve", f"udpout:127.0.0.1:{port}",
         "--vehicles", "20", "--duration", "120"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        with Mavkin("run", f"udpin:127.0.0.1:{port}", "--no-zenoh") as m:
            m.wait_up()
            wait_for(lambda: len([v for v in httpx.get(m.url + "/api/vehicles").json()
                                  if v["mode"] and v["error_deg"]]) == 20,
                     30, what="20 vehicles with a mode and an error")  # fmt: skip
            for width, name in ((1366, "fleet-laptop.png"), (390, "fleet-phone.png")):
                p = Page(browser, m.url + "/fleet", width=width, height=900)
                try:
                    p.wait("document.querySelectorAll('#fleet .vcard').length === 20",
                           what="20 cards")  # fmt: skip
                    api = {v["sysid"]: v for v in httpx.get(m.url + "/api/vehicles").json()}
                    assert sorted(api) == list(range(1, 21))
                    for sysid in (1, 7, 20):
                        card = f"#vehicle-{sysid}"
                        assert p.text(f"{card} .mode") == api[sysid]["mode"]
                        assert p.text(f"{card} .type") == api[sysid]["type_name"]
                        assert p.text(f"{card} .link") == "up"
                    # it updates: the polls go on and a difference shown changes
                    polls, shown = p.js("window.mavkin.polls"), p.text("#vehicle-7 .err-roll")
                    p.wait(f"window.mavkin.polls > {polls} + 2 && document.querySelector("
                           f"'#vehicle-7 .err-roll').textContent !== '{shown}'", 15,
                           what="the cards to update")  # fmt: skip
                    assert p.js("document.documentElement.scrollWidth <= window.innerWidth")
                    p.shot(name)
                    if width == 390:
                        p.page.click("#vehicle-7")
                        p.page.wait_for_url("**/?vehicle=7")
                        p.wait("window.mavkin && window.mavkin.last && "
                               "window.mavkin.last.sysid === 7", what="vehicle 7's dashboard")  # fmt: skip
                    assert not p.errors, p.errors
                finally:
                    p.close()
    finally:
        sim.terminate()
        sim.wait(10)


def _png(path, rgb, size=256):
    """A solid-colour PNG tile (written by hand: zlib and the chunk layout)."""
    import struct
    import zlib

    def chunk(kind, data):
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    raw = b"".join(b"\x00" + bytes(rgb) * size for _ in range(size))
    ihdr = struct.pack(">IIBBBBB", size, size, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw))
                     + chunk(b"IEND", b""))  # fmt: skip


def test_the_map_has_a_grid_and_draws_the_users_own_tiles(browser, tmp_path):
    """With --tiles DIR (Z/X/Y.png, here solid squares around the simulator's home), the
    map draws them under the track, with latitude and longitude lines; where the folder
    lacks the map's zoom, the part of a coarser tile; a missing tile or a path out of the
    folder is a 404; a --tiles that is not a folder is refused in words."""
    import math
    import subprocess
    import sys

    bad = subprocess.run([sys.executable, "-m", "mavkin", "run", "sim", "--no-zenoh", "--tiles",
                          str(tmp_path / "none")], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert bad.returncode != 0 and "is not a folder" in bad.stderr, bad.stderr
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    with Mavkin("run", "sim", "--no-zenoh", "--tiles", str(tiles)) as m:
        m.wait_up()
        assert httpx.get(m.url + "/api/health").json()["tiles"] is True
        deadline = time.monotonic() + 20
        gps = None
        while gps is None:
            assert time.monotonic() < deadline, "no GPS fix from the simulator"
            gps = (httpx.get(m.url + "/api/vehicles/1/state").json() or {}).get("gps")
            time.sleep(0.1) if gps is None else None
        lat, lon = gps["lat"], gps["lon"]

        def write(zooms, rgb):
            for z in zooms:
                n = 2**z
                x = int((lon + 180) / 360 * n)
                y = int((1 - math.asinh(math.tan(math.radians(lat))) / math.pi) / 2 * n)
                for dx in range(-3, 4):
                    for dy in range(-3, 4):
                        (tiles / str(z) / str(x + dx)).mkdir(parents=True, exist_ok=True)
                        _png(tiles / str(z) / str(x + dx) / f"{y + dy}.png", rgb)

        def pixels(rgb):
            r, g, b = rgb
            return ("(() => { const c = document.getElementById('map');"
                    " const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
                    " let k = 0; for (let i = 0; i < d.length; i += 4)"
                    f" if (d[i] === {r} && d[i + 1] === {g} && d[i + 2] === {b}) k++; return k; }})()")  # fmt: skip

        assert httpx.get(m.url + "/tiles/3/1/2.png").status_code == 404
        assert httpx.get(m.url + "/tiles/..%2f..%2fetc/passwd").status_code == 404
        # a folder that stops at zoom 17 (as downloads often do): the map, wanting a deeper
        # zoom for so small a flight, draws the part of the coarser tile that covers it
        write(range(14, 18), (0, 255, 255))
        p = Page(browser, m.url + "/")
        try:
            p.wait("document.getElementById('map').dataset.zoom", what="the map's tiles")
            assert int(p.js("document.getElementById('map').dataset.zoom")) > 17
            p.wait(f"{pixels((0, 255, 255))} > 5000", what="the coarser tiles drawn")
            assert all("404" in e for e in p.errors), p.errors  # the deeper tiles it asked
        finally:
            p.close()
        write(range(18, 23), (255, 0, 255))  # every zoom: the map's own is drawn
        p = Page(browser, m.url + "/")
        try:
            p.wait(f"{pixels((255, 0, 255))} > 5000", what="the tiles drawn")
            grid = p.js("document.getElementById('map').dataset.grid")
            lat_lines, lon_lines = map(int, grid.split(","))
            assert lat_lines >= 2 and lon_lines >= 2, (lat_lines, lon_lines)
            p.shot("dashboard-map-tiles.png")
            assert not p.errors, p.errors
        finally:
            p.close()

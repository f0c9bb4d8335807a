"""The dashboard's pages each on a service of its own, in a real headless Chromium
(Debian's, driven by Playwright): reconnecting, no vehicle yet, an alert, a replay, the
fleet page and the map's tiles. Screenshots go to .artifacts/ (not committed)."""

import time

import httpx

from .browser import Page
from .live import Mavkin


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

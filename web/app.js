// mavkin dashboard: our estimate beside the autopilot's, live over the websocket.
// No libraries, nothing from the internet: canvas drawing by hand.
"use strict";

(function () {
  const DEG = 180 / Math.PI;
  const WINDOW_S = 60; // strip charts, unless another window is chosen (up to the 600 s ring)
  const WINDOWS_S = [60, 120, 300, 600];
  const RATE_HZ = 20;
  const params = new URLSearchParams(location.search);
  const token = params.get("token");
  const $ = (id) => document.getElementById(id);
  const D = window.mavkinDraw;
  const { fmt, headingText } = D; // never "-0.0"; headings 0 to 359.9

  // ---------------------------------------------------------------- state
  const S = {
    vehicles: [], sysid: params.get("vehicle") ? Number(params.get("vehicle")) : null,
    series: newSeries(), track: [], alerts: [], active: {}, status: null, state: null,
    online: true, thresholds: { roll: 5, pitch: 5, yaw: 15 }, dirty: true, replay: null,
    windowS: WINDOW_S, frozen: null, // the charts' window; a copy of the series while paused
    home: null, tiles: false, // the map: home's latitude and longitude; tiles served (--tiles)
  };
  // what the tests (and curious users) can read: last frame, frame times, counts
  const M = (window.mavkin = { last: null, frameTimes: [], frames: 0, reconnects: 0, outageFixes: 0,
    chart: () => ({ window: S.windowS, paused: S.frozen !== null,
      span: S.series.t.length ? S.series.t[S.series.t.length - 1] - S.series.t[0] : 0 }) });

  function newSeries() {
    return { t: [], own: [], ap: [], dcm: [], truth: [], err: [] };
  }

  // ------------------------------------------------------------------ API
  async function api(path, options = {}) {
    const headers = Object.assign({}, options.headers || {});
    if (token) headers.Authorization = "Bearer " + token;
    const r = await fetch(path, Object.assign({}, options, { headers }));
    const body = await r.json().catch(() => ({}));
    if (!r.ok) throw new Error(body.detail || r.status + " " + r.statusText);
    return body;
  }

  async function refreshVehicles() {
    try {
      S.vehicles = await api("/api/vehicles");
    } catch (e) {
      return; // the service is restarting: the websocket will tell
    }
    const sel = $("vehicle-select");
    const ids = S.vehicles.map((v) => v.sysid);
    if (sel.options.length !== ids.length || ids.some((id, i) => Number(sel.options[i].value) !== id)) {
      sel.innerHTML = "";
      for (const v of S.vehicles) {
        const o = document.createElement("option");
        o.value = v.sysid;
        o.textContent = v.sysid + (v.online ? "" : " (offline)");
        sel.appendChild(o);
      }
    }
    $("no-vehicles").hidden = ids.length > 0;
    if (S.sysid === null && ids.length) select(ids[0]);
    if (S.sysid !== null) sel.value = S.sysid;
    const me = S.vehicles.find((v) => v.sysid === S.sysid);
    if (me) setOnline(me.online && me.link !== "lost");
  }

  async function select(sysid) {
    S.sysid = sysid;
    S.series = newSeries();
    S.track = [];
    S.alerts = [];
    S.active = {};
    S.status = null;
    S.home = null;
    renderAlerts();
    try {
      await loadHistory(sysid, true);
    } catch (e) {
      /* a vehicle that has no history yet */
    }
    connect();
    S.dirty = true;
  }

  // the charts' window from the history ring (at most RATE_HZ rows a second, 6,000 in
  // all); with ``track``, the map's track and the alerts too
  async function loadHistory(sysid, track) {
    const hz = Math.min(RATE_HZ, 6000 / S.windowS);
    const h = await api(`/api/vehicles/${sysid}/history?seconds=${S.windowS}&hz=${hz}`);
    if (sysid !== S.sysid) return;
    S.series = newSeries();
    for (let i = 0; i < h.t.length; i++) {
      push(h.t[i], [h.own_roll[i], h.own_pitch[i], h.own_yaw[i]],
        h.ap_roll[i] === null ? null : [h.ap_roll[i], h.ap_pitch[i], h.ap_yaw[i]],
        h.truth_roll[i] === null ? null : [h.truth_roll[i], h.truth_pitch[i], h.truth_yaw[i]],
        h.err_roll_deg[i] === null ? null : [h.err_roll_deg[i], h.err_pitch_deg[i], h.err_yaw_deg[i]], null);
    }
    if (track) {
      S.track = h.track.map((p) => ({ t: p[0], gn: p[1], ge: p[2], pn: p[3], pe: p[4], sn: p[5], se: p[6], outage: p[7] }));
      for (const a of h.alerts) onAlert(a);
    }
    S.dirty = true;
  }

  // ------------------------------------------------------------ websocket
  let ws = null;
  let backoff = 0.5;
  let retryTimer = null;

  function connect() {
    if (ws) {
      ws.onclose = null;
      ws.close();
    }
    clearTimeout(retryTimer);
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const q = new URLSearchParams({ vehicle: S.sysid === null ? "all" : S.sysid, rate: RATE_HZ });
    if (token) q.set("token", token);
    ws = new WebSocket(`${proto}//${location.host}/ws?${q}`);
    ws.onopen = () => {
      backoff = 0.5;
      conn(S.replay ? replayText(S.replay) : "live", true);
    };
    ws.onmessage = (ev) => onFrame(JSON.parse(ev.data));
    ws.onclose = () => {
      conn(`reconnecting in ${backoff.toFixed(1)} s`, false);
      retryTimer = setTimeout(() => {
        M.reconnects++;
        refreshVehicles().then(() => (S.sysid === null ? connect() : select(S.sysid)));
      }, backoff * 1000);
      backoff = Math.min(backoff * 2, 8);
    };
  }

  function replayText(r) {
    const now = M.replay || r; // the replay bar's latest word, once it has one (replay.js)
    if (now.paused) return "replay paused";
    return now.speed > 0 ? `replay at ${now.speed}x` : "replay, as fast as it reads";
  }

  function conn(text, ok) {
    const c = $("conn");
    c.textContent = text;
    c.className = "pill " + (ok ? "ok" : "bad");
  }

  function onFrame(f) {
    M.frames++;
    if (f.type === "hello") {
      // a replay's host times are the log's wall clock: no age against now is shown
      S.replay = f.replay || null;
      if (S.replay) conn(replayText(S.replay), true);
      if (S.sysid === null && f.vehicles.length) select(f.vehicles[0]);
      return;
    }
    if (S.sysid === null) {
      refreshVehicles();
      return;
    }
    if (f.sysid !== S.sysid) return;
    if (f.type === "state") onState(f);
    else if (f.type === "status") onStatus(f);
    else if (f.type === "alert") onAlert(f);
    else if (f.type === "event") onEvent(f);
    S.dirty = true;
  }

  function onState(f) {
    M.last = f;
    S.state = f;
    setOnline(f.online);
    const e = f.estimate;
    if (e) {
      const ap = f.autopilot && Math.abs(f.autopilot.t - e.t) < 0.5 ? f.autopilot : null;
      const tr = f.truth && Math.abs(f.truth.t - e.t) < 0.5 ? f.truth : null;
      const er = f.error && Math.abs(f.error.t - e.t) < 0.5 ? f.error : null;
      const dc = f.onboard_dcm && Math.abs(f.onboard_dcm.t - e.t) < 0.5 ? f.onboard_dcm : null;
      const last = S.series.t.length ? S.series.t[S.series.t.length - 1] : -Infinity;
      if (e.t < last - 1) S.series = newSeries(); // the boot clock went back: a reboot
      if (e.t > last) {
        push(e.t, [e.roll, e.pitch, e.yaw], ap && [ap.roll, ap.pitch, ap.yaw],
          tr && [tr.roll, tr.pitch, tr.yaw], er && [er.roll_deg, er.pitch_deg, er.yaw_deg],
          dc && [dc.roll, dc.pitch, dc.yaw]);
      }
      if (S.replay) $("latency").textContent = "- (replay)";
      else if (e.t_host && f.sent_host) $("latency").textContent = Math.max(0, (f.sent_host - e.t_host) * 1000).toFixed(0);
    }
    if (!S.home && f.gps && f.gps.ned) S.home = window.mavkinMap.homeOf(f.gps); // the map's grid
    const p = f.position;
    if (p && f.gps && (!S.track.length || S.track[S.track.length - 1].t !== p.t)) {
      S.track.push({ t: p.t, gn: f.gps.ned[0], ge: f.gps.ned[1], pn: p.planar[0], pe: p.planar[1],
        sn: p.strapdown[0], se: p.strapdown[1], outage: p.outage });
      if (S.track.length > 6000) S.track.shift();
    }
  }

  function push(t, own, ap, truth, err, dcm) {
    const s = S.series;
    s.t.push(t); s.own.push(own); s.ap.push(ap); s.truth.push(truth); s.err.push(err); s.dcm.push(dcm);
    let n = 0;
    while (n < s.t.length && s.t[n] < t - S.windowS) n++;
    if (n) for (const k of Object.keys(s)) s[k].splice(0, n);
  }

  function onStatus(f) {
    S.status = f;
    if (f.alert_thresholds_deg) S.thresholds = f.alert_thresholds_deg;
    setOnline(f.online && f.link !== "lost");
    renderStatus();
  }

  function onEvent(f) {
    if (f.kind === "reboot") S.series = newSeries();
    if (f.kind === "link") setOnline(f.state === "up");
  }

  function onAlert(a) {
    const key = a.axis + "@" + a.start_s;
    const known = S.alerts.find((x) => x.key === key);
    // vehicle times of the start and end frames, to mark the alert on the charts
    const ends = a.state === "end" || (a.end_s !== null && a.end_s !== undefined);
    if (known) {
      Object.assign(known, a);
      if (ends) known.t_end = a.t;
    } else {
      S.alerts.push(Object.assign({ key, t_start: a.t, t_end: ends ? a.t : null }, a));
    }
    if (S.alerts.length > 200) S.alerts.shift();
    if (a.state === "start" || (a.end_s === null && a.state !== "end")) S.active[a.axis] = a;
    else delete S.active[a.axis];
    renderAlerts();
  }

  function setOnline(on) {
    S.online = on;
    $("link-lost").hidden = on;
    const p = $("link-pill");
    p.textContent = on ? "link up" : "link lost";
    p.className = "pill " + (on ? "ok" : "bad");
  }

  // ------------------------------------------------------------ rendering
  function renderNumbers() {
    const f = S.state;
    if (!f) return;
    const set = (prefix, a, scale) => {
      for (const ax of ["roll", "pitch", "yaw"]) {
        const v = a ? (a[ax] === undefined ? a[ax + "_deg"] : a[ax] * scale) : null;
        $(`${prefix}-${ax}`).textContent = v === null ? "-" : (ax === "yaw" ? headingText(v) : fmt(v));
      }
    };
    set("own", f.estimate, DEG);
    set("ap", f.autopilot, DEG);
    // the autopilot's second estimator, when it sends one (AHRS2)
    $("dcm-row").hidden = !f.onboard_dcm;
    if (f.onboard_dcm) set("dcm", f.onboard_dcm, DEG);
    if (f.error) for (const ax of ["roll", "pitch", "yaw"]) $(`err-${ax}`).textContent = fmt(f.error[ax + "_deg"]);
    $("truth-row").hidden = !f.truth;
    if (f.truth) set("truth", f.truth, DEG);
    $("vt").textContent = f.t === null ? "-" : f.t.toFixed(2);
  }

  function renderStatus() {
    const st = S.status;
    if (!st) return;
    const low = $("low-rate");
    low.hidden = st.attitude_valid !== false || !st.reason;
    low.textContent = st.reason ? "Not scored: " + st.reason : "";
    const m = st.metrics || {};
    window.mavkinTables.gyroOnly(m.gyro_only_vs_autopilot || {}, fmt);
    const pr = st.propagators;
    const sing = $("singular");
    if (pr && pr.euler321_singular) {
      sing.textContent = "Euler 3-2-1: SINGULAR now (pitch near 90 deg): its rates are undefined";
      sing.className = "meta singular";
    } else {
      sing.textContent = pr ? `Euler 3-2-1: ${pr.euler321_singular_events} singular passes, ${pr.euler321_reinits} restarts; MRP shadow switches ${pr.mrp_switches}` : "gyro-only propagators not seeded yet";
      sing.className = "meta";
    }
    const ls = st.link_stats || {};
    const now = Date.now() / 1000;
    const bad = Object.entries(ls.bad_frames || {}).filter(([, v]) => v).map(([k, v]) => `${k.replace("_", " ")} ${v}`).join(", ");
    const rows = [
      ["IMU", `${st.imu_source || "none"} at ${fmt(st.imu_rate_hz)} Hz`],
      ["frames", `${ls.received || 0} received, ${ls.lost || 0} lost`],
      ["bad input", bad || "none"],
      ["last heartbeat", S.replay ? "- (replay)"
        : ls.last_heartbeat_host ? `${fmt(now - ls.last_heartbeat_host)} s ago` : "-"],
      ["tilt reference", st.filter && st.filter.accel_spare
        ? `${st.filter.accel_spare}'s accelerometer (${st.imu_source}'s reads far from g)`
        : `${st.imu_source || "-"}'s accelerometer`],
      ["heading", `${(st.filter && st.filter.heading_source) || "-"}, declination ${fmt(st.filter && st.filter.declination_deg)} deg (${(st.filter && st.filter.declination_source) || "not yet"})`],
      ["segment", `${st.segment} (${st.reboots} reboots)`],
    ];
    window.mavkinTables.kv($("link"), rows);
    window.mavkinTables.rates($("rates-body"), ls.rates_hz, fmt);
    window.mavkinFlight.render($("flight"), st.flight);
    const o = m.dead_reckoning && m.dead_reckoning.outage;
    $("outage-result").textContent = o
      ? `last drill: ${o.seconds} s from ${fmt(o.start_s)} s, planar DR ${fmt(o.error_m)} m off after ${fmt(o.distance_m, 0)} m`
      : "";
  }

  function renderAlerts() {
    const act = Object.values(S.active);
    const b = $("alert-banner");
    b.hidden = act.length === 0;
    b.textContent = act.map((a) => (a.peak_deg === null || a.peak_deg === undefined
      ? `${a.axis.replace(/_/g, " ")}`
      : `${a.axis} differs: ${fmt(a.peak_deg)} deg (threshold ${fmt(a.threshold_deg)})`) +
      (a.cause ? `: ${a.cause}` : "")).join(" · ");
    $("alerts-count").textContent = S.alerts.length ? `${S.alerts.length} (newest first)` : "";
    window.mavkinTables.alerts($("alert-list"), S.alerts.slice(-50).reverse(), fmt);
  }

  function drawHorizon() {
    const f = S.state;
    D.horizon($("horizon"), f && f.estimate, f && f.autopilot);
  }

  function drawHeading() {
    const f = S.state;
    D.heading($("heading"), f && f.estimate, f && f.autopilot);
  }

  function drawCharts() {
    D.charts(S.frozen || S.series, S.alerts, S.thresholds, S.windowS);
  }

  function drawMap() {
    M.outageFixes = window.mavkinMap.map($("map"), S.track, { home: S.home, tiles: S.tiles,
      onTile: () => (S.dirty = true) });
  }

  function frame() {
    if (S.dirty) {
      const t0 = performance.now();
      S.dirty = false;
      renderNumbers();
      drawHorizon();
      drawHeading();
      drawCharts();
      drawMap();
      M.frameTimes.push(performance.now() - t0);
      if (M.frameTimes.length > 600) M.frameTimes.shift();
    }
    requestAnimationFrame(frame);
  }

  // -------------------------------------------------------------- actions
  async function action(path, label) {
    const out = $("action-result");
    if (S.sysid === null) { out.textContent = "no vehicle selected"; return; }
    out.textContent = label + "...";
    try {
      // a JSON POST: the service refuses any other (a page of another site cannot send one)
      const r = await api(`/api/vehicles/${S.sysid}/${path}`, {
        method: "POST", headers: { "Content-Type": "application/json" }, body: "{}",
      });
      out.textContent = r.detail;
    } catch (e) {
      out.textContent = label + " failed: " + e.message;
    }
  }

  $("btn-realign").addEventListener("click", () => action("realign", "realign"));
  $("btn-outage").addEventListener("click", () => {
    const s = Math.max(1, Math.min(600, Number($("outage-seconds").value) || 30));
    action(`gps-outage?seconds=${s}`, "GPS-outage drill");
  });
  $("vehicle-select").addEventListener("change", (e) => select(Number(e.target.value)));
  // the charts: a longer window from the history ring; paused, they hold what they show
  $("chart-window").addEventListener("change", (e) => {
    S.windowS = WINDOWS_S.includes(Number(e.target.value)) ? Number(e.target.value) : WINDOW_S;
    if (S.sysid !== null) loadHistory(S.sysid, false).catch(() => {});
    if (S.frozen) S.frozen = null;
    $("chart-pause").textContent = "Pause charts";
  });
  $("chart-pause").addEventListener("click", () => {
    const s = S.series;
    S.frozen = S.frozen ? null : Object.fromEntries(Object.keys(s).map((k) => [k, s[k].slice()]));
    $("chart-pause").textContent = S.frozen ? "Resume charts" : "Pause charts";
    $("chart-pause").setAttribute("aria-pressed", String(S.frozen !== null));
    S.dirty = true;
  });
  // a seek in a replayed log has arrived: the charts and the map from the history there
  window.addEventListener("mavkin:seeked", () => { if (S.sysid !== null) select(S.sysid); });
  window.addEventListener("resize", () => (S.dirty = true));

  if (token) $("fleet-link").href = "/fleet?" + new URLSearchParams({ token });
  api("/api/health").then((h) => { S.tiles = !!h.tiles; S.dirty = true; }).catch(() => {});
  const wanted = S.sysid; // ?vehicle=N (a fleet card's link): that vehicle at once
  refreshVehicles().then(() => {
    if (wanted !== null) select(wanted);
    else if (S.sysid === null) connect();
  });
  setInterval(refreshVehicles, 2000);
  requestAnimationFrame(frame);
})();

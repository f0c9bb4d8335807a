// mavkin dashboard: our estimate beside the autopilot's, live over the websocket.
// No libraries, nothing from the internet: canvas drawing by hand.
"use strict";

(function () {
  const DEG = 180 / Math.PI;
  const WINDOW_S = 60; // strip charts
  const RATE_HZ = 20;
  const params = new URLSearchParams(location.search);
  const token = params.get("token");
  const $ = (id) => document.getElementById(id);
  const css = (name) => getComputedStyle(document.documentElement).getPropertyValue(name).trim();

  // ---------------------------------------------------------------- state
  const S = {
    vehicles: [], sysid: params.get("vehicle") ? Number(params.get("vehicle")) : null,
    series: newSeries(), track: [], alerts: [], active: {}, status: null, state: null,
    online: true, thresholds: { roll: 5, pitch: 5, yaw: 15 }, dirty: true, replay: null,
  };
  // what the tests (and curious users) can read: last frame, frame times, counts
  const M = (window.mavkin = { last: null, frameTimes: [], frames: 0, reconnects: 0, outageFixes: 0 });

  function newSeries() {
    return { t: [], own: [], ap: [], truth: [], err: [] };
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
    renderAlerts();
    try {
      const h = await api(`/api/vehicles/${sysid}/history?seconds=${WINDOW_S}&hz=${RATE_HZ}`);
      for (let i = 0; i < h.t.length; i++) {
        push(h.t[i], [h.own_roll[i], h.own_pitch[i], h.own_yaw[i]],
          h.ap_roll[i] === null ? null : [h.ap_roll[i], h.ap_pitch[i], h.ap_yaw[i]],
          h.truth_roll[i] === null ? null : [h.truth_roll[i], h.truth_pitch[i], h.truth_yaw[i]],
          h.err_roll_deg[i] === null ? null : [h.err_roll_deg[i], h.err_pitch_deg[i], h.err_yaw_deg[i]]);
      }
      S.track = h.track.map((p) => ({ t: p[0], gn: p[1], ge: p[2], pn: p[3], pe: p[4], sn: p[5], se: p[6], outage: p[7] }));
      for (const a of h.alerts) onAlert(a);
    } catch (e) {
      /* a vehicle that has no history yet */
    }
    connect();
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
    return r.speed > 0 ? `replay at ${r.speed}x` : "replay, as fast as it reads";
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
      const last = S.series.t.length ? S.series.t[S.series.t.length - 1] : -Infinity;
      if (e.t < last - 1) S.series = newSeries(); // the boot clock went back: a reboot
      if (e.t > last) {
        push(e.t, [e.roll, e.pitch, e.yaw], ap && [ap.roll, ap.pitch, ap.yaw],
          tr && [tr.roll, tr.pitch, tr.yaw], er && [er.roll_deg, er.pitch_deg, er.yaw_deg]);
      }
      if (S.replay) $("latency").textContent = "- (replay)";
      else if (e.t_host && f.sent_host) $("latency").textContent = Math.max(0, (f.sent_host - e.t_host) * 1000).toFixed(0);
    }
    const p = f.position;
    if (p && f.gps && (!S.track.length || S.track[S.track.length - 1].t !== p.t)) {
      S.track.push({ t: p.t, gn: f.gps.ned[0], ge: f.gps.ned[1], pn: p.planar[0], pe: p.planar[1],
        sn: p.strapdown[0], se: p.strapdown[1], outage: p.outage });
      if (S.track.length > 6000) S.track.shift();
    }
  }

  function push(t, own, ap, truth, err) {
    const s = S.series;
    s.t.push(t); s.own.push(own); s.ap.push(ap); s.truth.push(truth); s.err.push(err);
    while (s.t.length && s.t[0] < t - WINDOW_S) {
      s.t.shift(); s.own.shift(); s.ap.shift(); s.truth.shift(); s.err.shift();
    }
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
  const fmt = (v, d = 1) => (v === null || v === undefined || Number.isNaN(v) ? "-" : v.toFixed(d));

  function renderNumbers() {
    const f = S.state;
    if (!f) return;
    const set = (prefix, a, scale) => {
      for (const ax of ["roll", "pitch", "yaw"]) {
        $(`${prefix}-${ax}`).textContent = a ? fmt(a[ax] === undefined ? a[ax + "_deg"] : a[ax] * scale) : "-";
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
    const g = m.gyro_only_vs_autopilot || {};
    for (const n of ["quat", "dcm", "mrp", "euler321"]) {
      for (const ax of ["roll", "pitch", "yaw"]) {
        const v = g[n] ? g[n][ax + "_recent_rms_deg"] : null;
        $(`p-${n}-${ax}`).textContent = fmt(v);
      }
    }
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
    const rates = Object.entries(ls.rates_hz || {}).map(([k, v]) => `${k} ${v.toFixed(1)}`).join(", ");
    const bad = Object.entries(ls.bad_frames || {}).filter(([, v]) => v).map(([k, v]) => `${k.replace("_", " ")} ${v}`).join(", ");
    const rows = [
      ["IMU", `${st.imu_source || "none"} at ${fmt(st.imu_rate_hz)} Hz`],
      ["rates (Hz)", rates || "-"],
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
    const dl = $("link");
    dl.innerHTML = "";
    for (const [k, v] of rows) {
      const dt = document.createElement("dt");
      dt.textContent = k;
      const dd = document.createElement("dd");
      dd.textContent = v;
      dl.append(dt, dd);
    }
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
    const ul = $("alert-list");
    ul.innerHTML = "";
    const list = S.alerts.slice(-50).reverse();
    $("alerts-count").textContent = S.alerts.length ? `${S.alerts.length} (newest first)` : "";
    if (!list.length) {
      const li = document.createElement("li");
      li.className = "meta";
      li.textContent = "none";
      ul.appendChild(li);
    }
    for (const a of list) {
      const li = document.createElement("li");
      const open = a.end_s === null || a.end_s === undefined;
      li.className = open ? "active" : "";
      li.textContent = `${a.axis.replace(/_/g, " ")}: ${fmt(a.start_s)} s` + (open ? " .. now" : ` .. ${fmt(a.end_s)} s`) +
        (a.peak_deg !== null && a.peak_deg !== undefined ? `, peak ${fmt(a.peak_deg)} deg` : "");
      if (a.cause) {
        // why, in words, with the evidence behind it on hover
        const c = document.createElement("div");
        c.className = "cause";
        c.textContent = a.cause;
        c.title = (a.evidence || []).map((e) => e.text).join("\n");
        li.appendChild(c);
      }
      ul.appendChild(li);
    }
  }

  function fit(canvas) {
    // draw at the displayed size times the pixel ratio, so lines stay sharp
    const r = window.devicePixelRatio || 1;
    const w = Math.max(10, Math.round(canvas.clientWidth * r));
    const h = Math.max(10, Math.round(canvas.clientHeight * r));
    if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
    }
    const ctx = canvas.getContext("2d");
    ctx.setTransform(r, 0, 0, r, 0, 0);
    return [ctx, w / r, h / r];
  }

  function drawHorizon() {
    const [ctx, w, h] = fit($("horizon"));
    const f = S.state;
    const e = f && f.estimate;
    const roll = e ? e.roll : 0;
    const pitch = e ? e.pitch : 0;
    const ppd = h / 60; // pixels per degree of pitch
    ctx.save();
    ctx.translate(w / 2, h / 2);
    ctx.rotate(-roll);
    ctx.translate(0, pitch * DEG * ppd);
    ctx.fillStyle = "#2f6fb0";
    ctx.fillRect(-w * 2, -h * 4, w * 4, h * 4);
    ctx.fillStyle = "#7a5230";
    ctx.fillRect(-w * 2, 0, w * 4, h * 4);
    ctx.strokeStyle = "#fff";
    ctx.fillStyle = "#fff";
    ctx.lineWidth = 1;
    ctx.font = "10px system-ui";
    for (let d = -80; d <= 80; d += 10) {
      const y = -d * ppd;
      const len = d === 0 ? w * 2 : d % 20 === 0 ? 40 : 20;
      ctx.beginPath();
      ctx.moveTo(-len, y);
      ctx.lineTo(len, y);
      ctx.stroke();
      if (d && d % 20 === 0) ctx.fillText(String(d), len + 4, y + 3);
    }
    ctx.restore();
    // the autopilot's horizon, relative to ours: a dashed line where it says the horizon is
    const ap = f && f.autopilot;
    if (ap) {
      ctx.save();
      ctx.translate(w / 2, h / 2);
      ctx.rotate(-ap.roll);
      ctx.translate(0, ap.pitch * DEG * ppd);
      ctx.strokeStyle = css("--ap");
      ctx.lineWidth = 2.5;
      ctx.setLineDash([8, 6]);
      ctx.beginPath();
      ctx.moveTo(-w * 0.45, 0);
      ctx.lineTo(w * 0.45, 0);
      ctx.stroke();
      ctx.restore();
    }
    // our aircraft symbol, fixed at the centre
    ctx.strokeStyle = css("--own");
    ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.moveTo(w / 2 - 60, h / 2);
    ctx.lineTo(w / 2 - 18, h / 2);
    ctx.lineTo(w / 2, h / 2 + 10);
    ctx.lineTo(w / 2 + 18, h / 2);
    ctx.lineTo(w / 2 + 60, h / 2);
    ctx.stroke();
    // roll scale at the top
    ctx.fillStyle = "#fff";
    ctx.font = "12px system-ui";
    ctx.fillText(`roll ${fmt(roll * DEG)}  pitch ${fmt(pitch * DEG)}`, 8, 16);
  }

  function drawHeading() {
    const [ctx, w, h] = fit($("heading"));
    ctx.fillStyle = "#111820";
    ctx.fillRect(0, 0, w, h);
    const f = S.state;
    const yaw = f && f.estimate ? f.estimate.yaw * DEG : 0;
    const ppd = w / 90;
    ctx.strokeStyle = "#fff";
    ctx.fillStyle = "#fff";
    ctx.font = "11px system-ui";
    ctx.textAlign = "center";
    const names = { 0: "N", 90: "E", 180: "S", 270: "W" };
    for (let d = Math.floor((yaw - 50) / 5) * 5; d <= yaw + 50; d += 5) {
      const x = w / 2 + (d - yaw) * ppd;
      const deg = ((d % 360) + 360) % 360;
      ctx.beginPath();
      ctx.moveTo(x, 0);
      ctx.lineTo(x, deg % 10 === 0 ? 10 : 5);
      ctx.stroke();
      if (deg % 30 === 0) ctx.fillText(names[deg] || String(deg), x, 24);
    }
    const mark = (deg, color, filled) => {
      let d = deg - yaw;
      d = ((d + 540) % 360) - 180;
      const x = w / 2 + d * ppd;
      ctx.beginPath();
      ctx.moveTo(x, h - 12);
      ctx.lineTo(x - 6, h - 1);
      ctx.lineTo(x + 6, h - 1);
      ctx.closePath();
      ctx.strokeStyle = color;
      ctx.fillStyle = color;
      ctx.lineWidth = 2;
      if (filled) ctx.fill();
      else ctx.stroke();
    };
    if (f && f.autopilot) mark(f.autopilot.yaw * DEG, css("--ap"), false);
    mark(yaw, css("--own"), true);
    ctx.textAlign = "left";
  }

  function drawChart(canvas, t, lines, opts) {
    const [ctx, w, h] = fit(canvas);
    ctx.clearRect(0, 0, w, h);
    const left = 40;
    const now = t.length ? t[t.length - 1] : 0;
    const x = (ti) => left + ((ti - (now - WINDOW_S)) / WINDOW_S) * (w - left - 4);
    let lo = Infinity;
    let hi = -Infinity;
    for (const l of lines) for (const v of l.y) if (v !== null && v !== undefined) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    for (const v of opts.marks || []) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (opts.range) { lo = opts.range[0]; hi = opts.range[1]; }
    if (!Number.isFinite(lo)) { lo = -1; hi = 1; }
    if (hi - lo < opts.min) { const c = (hi + lo) / 2; lo = c - opts.min / 2; hi = c + opts.min / 2; }
    const pad = (hi - lo) * 0.08;
    lo -= pad; hi += pad;
    const y = (v) => 4 + (1 - (v - lo) / (hi - lo)) * (h - 20);
    ctx.strokeStyle = "#2b3642";
    ctx.fillStyle = "#8b98a5";
    ctx.lineWidth = 1;
    ctx.font = "10px system-ui";
    const step = niceStep((hi - lo) / 4);
    for (let v = Math.ceil(lo / step) * step; v <= hi; v += step) {
      ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(w, y(v)); ctx.stroke();
      ctx.fillText(String(Math.round(v * 100) / 100), 2, y(v) + 3);
    }
    for (let s = 0; s <= WINDOW_S; s += 10) ctx.fillText(`-${WINDOW_S - s}s`, left + (s / WINDOW_S) * (w - left - 30), h - 3);
    ctx.fillText(opts.label, left + 4, 12);
    // alerts, shaded from their start frame to their end frame (vehicle time)
    for (const a of opts.spans || []) {
      const t1 = a.t_end === null || a.t_end === undefined ? now : a.t_end;
      if (a.t_start === null || a.t_start === undefined || t1 < now - WINDOW_S) continue;
      ctx.fillStyle = "rgba(255, 107, 107, 0.18)";
      const x0 = Math.max(left, x(a.t_start));
      ctx.fillRect(x0, 4, Math.max(2, x(t1) - x0), h - 20);
    }
    for (const v of opts.marks || []) {
      ctx.strokeStyle = css("--bad");
      ctx.setLineDash([4, 4]);
      ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(w, y(v)); ctx.stroke();
      ctx.setLineDash([]);
    }
    for (const l of lines) {
      ctx.strokeStyle = l.color;
      ctx.lineWidth = l.width || 1.5;
      ctx.setLineDash(l.dash || []);
      ctx.beginPath();
      let pen = false;
      let prev = null;
      for (let i = 0; i < t.length; i++) {
        const v = l.y[i];
        if (v === null || v === undefined || (l.wrap && prev !== null && Math.abs(v - prev) > 180)) {
          pen = false;
          prev = v === undefined ? null : v;
          if (v === null || v === undefined) continue;
        }
        if (pen) ctx.lineTo(x(t[i]), y(v));
        else ctx.moveTo(x(t[i]), y(v));
        pen = true;
        prev = v;
      }
      ctx.stroke();
    }
    ctx.setLineDash([]);
  }

  function niceStep(raw) {
    const p = Math.pow(10, Math.floor(Math.log10(Math.max(raw, 1e-9))));
    for (const m of [1, 2, 5, 10]) if (raw <= m * p) return m * p;
    return 10 * p;
  }

  function drawCharts() {
    const s = S.series;
    const pick = (arr, i, scale = DEG) => arr.map((a) => (a ? a[i] * scale : null));
    const axes = ["roll", "pitch", "yaw"];
    axes.forEach((ax, i) => {
      drawChart($(`chart-${ax}`), s.t, [
        { y: pick(s.truth, i), color: css("--truth"), dash: [2, 3], wrap: ax !== "pitch" },
        { y: pick(s.ap, i), color: css("--ap"), dash: [6, 4], wrap: ax !== "pitch" },
        { y: pick(s.own, i), color: css("--own"), width: 2, wrap: ax !== "pitch" },
      ], { label: `${ax} (deg)`, min: 4, range: ax === "yaw" ? [-180, 180] : null,
        spans: S.alerts.filter((a) => a.axis === ax) });
    });
    const th = S.thresholds;
    const marks = [];
    for (const v of [th.roll, th.pitch]) marks.push(v, -v);
    const errs = axes.map((ax, i) => ({ y: s.err.map((e) => (e ? e[i] : null)), color: css(`--${ax}`) }));
    drawChart($("chart-err"), s.t, errs, { label: "ours minus autopilot (deg)", min: 2, marks, spans: S.alerts });
  }

  function drawMap() {
    const canvas = $("map");
    const [ctx, w, h] = fit(canvas);
    ctx.fillStyle = "#111820";
    ctx.fillRect(0, 0, w, h);
    const tr = S.track;
    let n0 = Infinity, n1 = -Infinity, e0 = Infinity, e1 = -Infinity;
    for (const p of tr) {
      for (const [n, e] of [[p.gn, p.ge], [p.pn, p.pe]]) {
        if (n === null || e === null) continue;
        n0 = Math.min(n0, n); n1 = Math.max(n1, n); e0 = Math.min(e0, e); e1 = Math.max(e1, e);
      }
    }
    ctx.fillStyle = "#8b98a5";
    ctx.font = "11px system-ui";
    if (!Number.isFinite(n0)) {
      ctx.fillText("no GPS fix yet", 10, 20);
      canvas.dataset.outageFixes = "0";
      return;
    }
    const span = Math.max(n1 - n0, e1 - e0, 10) * 1.15;
    const cn = (n0 + n1) / 2, ce = (e0 + e1) / 2;
    const sc = Math.min(w, h) / span;
    const X = (e) => w / 2 + (e - ce) * sc;
    const Y = (n) => h / 2 - (n - cn) * sc;
    const path = (key, color, width, dash) => {
      ctx.strokeStyle = color; ctx.lineWidth = width; ctx.setLineDash(dash || []);
      ctx.beginPath();
      let pen = false;
      for (const p of tr) {
        const n = p[key + "n"], e = p[key + "e"];
        if (n === null || e === null || n === undefined) { pen = false; continue; }
        if (pen) ctx.lineTo(X(e), Y(n)); else ctx.moveTo(X(e), Y(n));
        pen = true;
      }
      ctx.stroke();
      ctx.setLineDash([]);
    };
    path("g", css("--gps"), 2);
    path("s", css("--sd"), 1, [3, 3]);
    path("p", css("--own"), 1.5);
    let outage = 0;
    ctx.fillStyle = css("--bad");
    for (const p of tr) {
      if (!p.outage) continue;
      outage++;
      ctx.fillRect(X(p.ge) - 2, Y(p.gn) - 2, 4, 4);
    }
    canvas.dataset.outageFixes = String(outage);
    M.outageFixes = outage;
    // a scale bar with a round length
    const bar = niceStep(span / 4);
    ctx.strokeStyle = "#e6edf3"; ctx.fillStyle = "#e6edf3"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(10, h - 12); ctx.lineTo(10 + bar * sc, h - 12); ctx.stroke();
    ctx.fillText(`${bar} m`, 12, h - 18);
    ctx.fillText("N ↑", w - 30, 16);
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
  window.addEventListener("resize", () => (S.dirty = true));

  refreshVehicles().then(() => { if (S.sysid === null) connect(); });
  setInterval(refreshVehicles, 2000);
  requestAnimationFrame(frame);
})();

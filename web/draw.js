// mavkin dashboard: the canvas drawings (horizon, heading tape, strip charts, map), by
// hand with no library. Each function draws what it is given; app.js owns the state.
"use strict";

window.mavkinDraw = (function () {
  const DEG = 180 / Math.PI;
  const WINDOW_S = 60; // strip charts
  const css = (name) => getComputedStyle(document.documentElement).getPropertyValue(name).trim();
  // a number as text; never "-0.0" (a value that rounds to zero has no sign)
  const fmt = (v, d = 1) => {
    if (v === null || v === undefined || Number.isNaN(v)) return "-";
    const s = v.toFixed(d);
    return Number(s) === 0 ? (0).toFixed(d) : s;
  };
  const compass = (deg) => ((deg % 360) + 360) % 360; // 0-360, as a compass reads
  // a heading as text, 0 to 359.9 (359.96 would round to "360.0": north is "0.0")
  const headingText = (deg, d = 1) => {
    const s = fmt(compass(deg), d);
    return Number(s) >= 360 ? (0).toFixed(d) : s;
  };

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

  // the artificial horizon: ours (``est``), the autopilot's (``ap``) dashed over it
  function horizon(canvas, est, ap) {
    const [ctx, w, h] = fit(canvas);
    const e = est;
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
    // the roll scale: fixed ticks on an arc at the top (0, 10, 20, 30, 45, 60 deg either
    // side) and a pointer that turns with our roll, as on a pilot's attitude indicator
    const r = Math.min(w, h) * 0.42;
    ctx.save();
    ctx.translate(w / 2, h / 2);
    ctx.strokeStyle = "#fff";
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    ctx.arc(0, 0, r, (-90 - 60) / DEG, (-90 + 60) / DEG);
    ctx.stroke();
    for (const d of [-60, -45, -30, -20, -10, 0, 10, 20, 30, 45, 60]) {
      const a = (d - 90) / DEG;
      const len = d % 30 === 0 ? 10 : 6;
      ctx.beginPath();
      ctx.moveTo(Math.cos(a) * r, Math.sin(a) * r);
      ctx.lineTo(Math.cos(a) * (r - len), Math.sin(a) * (r - len));
      ctx.stroke();
    }
    ctx.rotate(-roll);
    ctx.fillStyle = css("--own");
    ctx.beginPath();
    ctx.moveTo(0, -r + 2);
    ctx.lineTo(-6, -r + 12);
    ctx.lineTo(6, -r + 12);
    ctx.closePath();
    ctx.fill();
    ctx.restore();
    ctx.fillStyle = "#fff";
    ctx.font = "12px system-ui";
    ctx.fillText(`roll ${fmt(roll * DEG)}°  pitch ${fmt(pitch * DEG)}°`, 8, 16);
  }

  // the heading tape: ours filled, the autopilot's outlined
  function heading(canvas, est, ap) {
    const [ctx, w, h] = fit(canvas);
    ctx.fillStyle = "#111820";
    ctx.fillRect(0, 0, w, h);
    const yaw = est ? est.yaw * DEG : 0;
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
    if (ap) mark(ap.yaw * DEG, css("--ap"), false);
    mark(yaw, css("--own"), true);
    // the heading box: our heading as a compass reads it, 0-360
    const text = headingText(yaw, 0).padStart(3, "0") + "°";
    ctx.font = "bold 13px system-ui";
    const bw = ctx.measureText(text).width + 12;
    ctx.fillStyle = "#111820";
    ctx.fillRect(w / 2 - bw / 2, 11, bw, 17);
    ctx.strokeStyle = "#fff";
    ctx.lineWidth = 1;
    ctx.strokeRect(w / 2 - bw / 2, 11, bw, 17);
    ctx.fillStyle = "#fff";
    ctx.fillText(text, w / 2, 24);
    ctx.textAlign = "left";
  }

  // a strip chart of the last ``opts.window`` seconds (WINDOW_S unless given): ``lines``
  // [{y, color, width, dash, wrap}] over times ``t``; opts: label, min (the smallest
  // span), range (fixed, with its tick step), marks (dashed levels), spans (alerts)
  function chart(canvas, t, lines, opts) {
    const [ctx, w, h] = fit(canvas);
    ctx.clearRect(0, 0, w, h);
    const win = opts.window || WINDOW_S;
    const left = 40;
    const now = t.length ? t[t.length - 1] : 0;
    const x = (ti) => left + ((ti - (now - win)) / win) * (w - left - 4);
    let first = 0; // the points in the window only, at most about one a pixel column
    while (first < t.length && t[first] < now - win) first++;
    const stride = Math.max(1, Math.floor((t.length - first) / Math.max(1, w - left)));
    let lo = Infinity;
    let hi = -Infinity;
    for (const l of lines) for (let i = first; i < t.length; i++) { const v = l.y[i]; if (v !== null && v !== undefined) { lo = Math.min(lo, v); hi = Math.max(hi, v); } }
    for (const v of opts.marks || []) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    if (!Number.isFinite(lo)) { lo = -1; hi = 1; }
    if (hi - lo < opts.min) { const c = (hi + lo) / 2; lo = c - opts.min / 2; hi = c + opts.min / 2; }
    if (opts.range) { lo = opts.range[0]; hi = opts.range[1]; } else { const pad = (hi - lo) * 0.08; lo -= pad; hi += pad; }
    const top = 16;
    const y = (v) => top + (1 - (v - lo) / (hi - lo)) * (h - top - 18);
    ctx.strokeStyle = "#2b3642";
    ctx.fillStyle = "#8b98a5";
    ctx.lineWidth = 1;
    ctx.font = `12px system-ui`;
    const step = opts.step || niceStep((hi - lo) / 4);
    for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + 1e-9; v += step) {
      ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(w, y(v)); ctx.stroke();
      ctx.fillText(String(Math.round(v * 100) / 100), 2, y(v) + 4);
    }
    let tick = win <= 60 ? 10 : win <= 120 ? 20 : win <= 300 ? 60 : 120;
    while (tick < win && (w - left) / (win / tick) < 56) tick *= 2; // narrow: fewer labels
    for (let s = 0; s <= win; s += tick) {
      ctx.fillText(s === win ? "now" : `-${win - s} s`, left + (s / win) * (w - left - 36), h - 3);
    }
    ctx.fillText(opts.label, left + 4, 12);
    // alerts, shaded from their start frame to their end frame (vehicle time)
    for (const a of opts.spans || []) {
      const t1 = a.t_end === null || a.t_end === undefined ? now : a.t_end;
      if (a.t_start === null || a.t_start === undefined || t1 < now - win) continue;
      ctx.fillStyle = "rgba(255, 107, 107, 0.18)";
      const x0 = Math.max(left, x(a.t_start));
      ctx.fillRect(x0, top, Math.max(2, x(t1) - x0), h - top - 18);
    }
    for (const v of opts.marks || []) {
      ctx.strokeStyle = css("--bad");
      ctx.setLineDash([4, 4]);
      ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(w, y(v)); ctx.stroke();
      ctx.setLineDash([]);
    }
    for (const l of lines) {
      ctx.strokeStyle = l.color;
      ctx.lineWidth = (l.width || 1.5);
      ctx.setLineDash((l.dash || []));
      ctx.beginPath();
      let pen = false;
      let prev = null;
      for (let i = first; i < t.length; i += stride) {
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

  // the map in metres, north up: GPS, planar and strapdown dead reckoning, the fixes a
  // drill hid in red; returns how many of those
  // the map's local plane about home: north, east (m) from latitude, longitude (deg) and
  // back, on a sphere of the WGS-84 equatorial radius (metres off over a few km, well
  // under a pixel of a map this size)
  const R_EARTH = 6378137;
  const toLL = (home, n, e) => [home.lat + (n / R_EARTH) * DEG,
    home.lon + (e / (R_EARTH * Math.cos(home.lat / DEG))) * DEG];
  const toNE = (home, lat, lon) => [((lat - home.lat) / DEG) * R_EARTH,
    ((lon - home.lon) / DEG) * R_EARTH * Math.cos(home.lat / DEG)];
  // home from a GPS fix: its latitude and longitude less its north and east of home
  const homeOf = (gps) => {
    const [lat, lon] = toLL({ lat: gps.lat, lon: gps.lon }, -gps.ned[0], -gps.ned[1]);
    return { lat, lon };
  };

  // offline map tiles (--tiles: /tiles/Z/X/Y.png, web-Mercator), the latest 512 kept,
  // a missing one (404) remembered as missing
  const tiles = new Map();
  const COARSER = 6; // zoom levels looked down for a tile the folder lacks
  function tileImage(z, x, y, onLoad) {
    const key = `${z}/${x}/${y}`;
    let img = tiles.get(key);
    if (!img) {
      if (tiles.size >= 512) tiles.delete(tiles.keys().next().value);
      img = new Image();
      img.onload = () => { img.ready = true; if (onLoad) onLoad(); };
      img.onerror = () => { img.missing = true; if (onLoad) onLoad(); };
      img.src = `/tiles/${key}.png`;
      tiles.set(key, img);
    }
    return img;
  }

  // the tile (x, y) of zoom z, or the part of a coarser one that covers it (a downloader
  // rarely goes as deep as a small flight's map): [image, sx, sy, size] or null
  function tileOrCoarser(z, x, y, onLoad) {
    for (let k = 0; k <= COARSER && k <= z; k++) {
      const img = tileImage(z - k, x >> k, y >> k, onLoad);
      if (img.ready) {
        const part = img.naturalWidth / 2 ** k; // (256 px tiles, or 512 for a sharp screen)
        return [img, (x % 2 ** k) * part, (y % 2 ** k) * part, part];
      }
      if (!img.missing) return null; // still loading: drawn when it comes
    }
    return null;
  }

  function drawTiles(ctx, home, view, X, Y, sc, onLoad) {
    // the zoom whose pixels are nearest the map's, the tiles that cover the view
    const mpp0 = 156543.03392 * Math.cos(home.lat / DEG); // m a pixel at zoom 0
    const z = Math.max(0, Math.min(22, Math.round(Math.log2(mpp0 * sc))));
    const n = 2 ** z;
    const tx = (lon) => ((lon + 180) / 360) * n;
    const ty = (lat) => { const r = lat / DEG; return ((1 - Math.log(Math.tan(r) + 1 / Math.cos(r)) / Math.PI) / 2) * n; };
    const lonOf = (x) => (x / n) * 360 - 180;
    const latOf = (y) => Math.atan(Math.sinh(Math.PI * (1 - (2 * y) / n))) * DEG;
    const [latN, lonW] = toLL(home, view.n1, view.e0);
    const [latS, lonE] = toLL(home, view.n0, view.e1);
    const x0 = Math.floor(tx(lonW)), x1 = Math.floor(tx(lonE));
    const y0 = Math.floor(ty(latN)), y1 = Math.floor(ty(latS));
    if ((x1 - x0 + 1) * (y1 - y0 + 1) > 64) return z;
    for (let x = x0; x <= x1; x++) {
      for (let y = y0; y <= y1; y++) {
        const found = tileOrCoarser(z, x, y, onLoad);
        if (!found) continue;
        const [img, sx, sy, part] = found;
        const [nTop, eLeft] = toNE(home, latOf(y), lonOf(x));
        const [nBottom, eRight] = toNE(home, latOf(y + 1), lonOf(x + 1));
        ctx.drawImage(img, sx, sy, part, part, X(eLeft), Y(nTop), X(eRight) - X(eLeft), Y(nBottom) - Y(nTop));
      }
    }
    return z;
  }

  // latitude and longitude lines at a round step, labelled in degrees
  function grid(ctx, w, h, home, view, X, Y) {
    const [latN, lonW] = toLL(home, view.n1, view.e0);
    const [latS, lonE] = toLL(home, view.n0, view.e1);
    ctx.strokeStyle = "rgba(139, 152, 165, 0.35)";
    ctx.fillStyle = "#8b98a5";
    ctx.lineWidth = 1;
    ctx.font = "10px system-ui";
    const lines = (lo, hi, draw) => {
      const step = niceStep((hi - lo) / 3);
      const digits = Math.max(0, -Math.floor(Math.log10(step)));
      let k = 0;
      for (let v = Math.ceil(lo / step) * step; v <= hi; v += step, k++) draw(v, v.toFixed(digits) + "°");
      return k;
    };
    const nLat = lines(latS, latN, (lat, label) => {
      const yv = Y(toNE(home, lat, home.lon)[0]);
      ctx.beginPath(); ctx.moveTo(0, yv); ctx.lineTo(w, yv); ctx.stroke();
      ctx.fillText(label, 4, yv - 3);
    });
    const nLon = lines(lonW, lonE, (lon, label) => {
      const xv = X(toNE(home, home.lat, lon)[1]);
      ctx.beginPath(); ctx.moveTo(xv, 0); ctx.lineTo(xv, h); ctx.stroke();
      if (xv < w - 70) ctx.fillText(label, xv + 3, h - 28); // (a label cut by the edge: none)
    });
    return [nLat, nLon];
  }

  // the dead-reckoning map: ``tr`` the track (m about home), ``opts`` {home (lat, lon of
  // home, for the grid and tiles), tiles (whether /tiles serves any), onTile (a tile came)}
  function map(canvas, tr, opts = {}) {
    const [ctx, w, h] = fit(canvas);
    ctx.fillStyle = "#111820";
    ctx.fillRect(0, 0, w, h);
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
      return 0;
    }
    const span = Math.max(n1 - n0, e1 - e0, 10) * 1.15;
    const cn = (n0 + n1) / 2, ce = (e0 + e1) / 2;
    const sc = Math.min(w, h) / span;
    const X = (e) => w / 2 + (e - ce) * sc;
    const Y = (n) => h / 2 - (n - cn) * sc;
    const view = { n0: cn - h / 2 / sc, n1: cn + h / 2 / sc, e0: ce - w / 2 / sc, e1: ce + w / 2 / sc };
    if (opts.home) {
      if (opts.tiles) canvas.dataset.zoom = String(drawTiles(ctx, opts.home, view, X, Y, sc, opts.onTile));
      canvas.dataset.grid = grid(ctx, w, h, opts.home, view, X, Y).join(",");
    }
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
    // a scale bar with a round length
    const bar = niceStep(span / 4);
    ctx.strokeStyle = "#e6edf3"; ctx.fillStyle = "#e6edf3"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(10, h - 12); ctx.lineTo(10 + bar * sc, h - 12); ctx.stroke();
    ctx.fillText(`${bar} m`, 12, h - 18);
    ctx.fillText("N ↑", w - 30, 16);
    return outage;
  }

  // the four strip charts: roll, pitch and yaw (truth, the autopilot's, its onboard
  // DCM, ours; yaw 0-360) and our difference with the thresholds, the axes told apart by
  // line style (each estimator keeps its one colour everywhere); ``series`` {t, own, ap,
  // dcm, truth, err}, rad and deg; ``win`` the seconds shown
  function charts(s, alerts, th, win) {
    const $ = (id) => document.getElementById(id);
    const yaw = (v) => compass(v);
    const pick = (arr, i, ax) => arr.map((a) => (a ? (ax === "yaw" ? yaw(a[i] * DEG) : a[i] * DEG) : null));
    const axes = ["roll", "pitch", "yaw"];
    axes.forEach((ax, i) => {
      const wrap = ax !== "pitch";
      chart($(`chart-${ax}`), s.t, [
        { y: pick(s.truth, i, ax), color: css("--truth"), dash: [2, 3], wrap },
        { y: pick(s.dcm, i, ax), color: css("--dcm"), dash: [1, 3], wrap },
        { y: pick(s.ap, i, ax), color: css("--ap"), dash: [6, 4], wrap },
        { y: pick(s.own, i, ax), color: css("--own"), width: 2, wrap },
      ], { label: `${ax} (deg${ax === "yaw" ? ", 0-360" : ""})`, min: 4, window: win,
        range: ax === "yaw" ? [0, 360] : null, step: ax === "yaw" ? 90 : null,
        spans: alerts.filter((a) => a.axis === ax) });
    });
    const marks = [];
    for (const v of [th.roll, th.pitch]) marks.push(v, -v);
    const styles = { roll: [], pitch: [6, 4], yaw: [1.5, 3] };
    const errs = axes.map((ax, i) => ({ y: s.err.map((e) => (e ? e[i] : null)), color: css("--diff"),
      dash: styles[ax], width: ax === "roll" ? 1.5 : 2 }));
    chart($("chart-err"), s.t, errs, { label: "ours minus autopilot (deg)", min: 2, marks,
      spans: alerts, window: win });
  }

  return { fit, horizon, heading, chart, charts, map, niceStep, fmt, compass, headingText, homeOf, toNE };
})();

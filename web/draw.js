// mavkin dashboard: the canvas drawings (horizon, heading tape, strip charts; the map is
// map.js), by hand with no library. Each function draws what it is given; app.js owns the state.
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

  return { fit, horizon, heading, chart, charts, niceStep, fmt, compass, headingText, css };
})();

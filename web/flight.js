// mavkin dashboard: the flight as the autopilot tells it (status.flight), beside our
// estimate: mode, armed, altitude, speed, battery, GPS, the latest warning, failsafes.
"use strict";

(function () {
  const num = (v, d = 1) => (v === null || v === undefined || Number.isNaN(v) ? null : (v + 0).toFixed(d));
  const span = (r, unit, d = 1) => (r ? (r.min === r.max ? `${num(r.min, d)} ${unit}` : `${num(r.min, d)} to ${num(r.max, d)} ${unit}`) : null);

  // rows of [label, text]; a fact the vehicle does not send is left out, not shown as 0
  function rows(f) {
    const now = f.now || {};
    const v = f.vehicle || {};
    const out = [];
    const who = [v.type_name, v.firmware || v.autopilot].filter(Boolean).join(", ");
    if (who) out.push(["vehicle", who]);
    if (now.mode !== undefined) out.push(["mode", now.mode]);
    if (now.armed !== undefined) out.push(["armed", now.armed ? "armed" : "disarmed"]);
    const alt = [];
    if (num(now.altitude_relative_m) !== null) alt.push(`${num(now.altitude_relative_m)} m relative`);
    if (num(now.altitude_amsl_m) !== null) alt.push(`${num(now.altitude_amsl_m)} m AMSL`);
    if (alt.length) out.push(["altitude", alt.join(", ")]);
    const spd = [];
    if (num(now.ground_speed_mps) !== null) spd.push(`ground ${num(now.ground_speed_mps)} m/s`);
    if (num(now.airspeed_mps) !== null) spd.push(`air ${num(now.airspeed_mps)} m/s`);
    if (num(now.climb_mps) !== null) spd.push(`climb ${num(now.climb_mps)} m/s`);
    if (spd.length) out.push(["speed", spd.join(", ")]);
    const bat = [];
    if (num(now.battery_v) !== null) bat.push(`${num(now.battery_v, 2)} V`);
    if (num(now.battery_a) !== null) bat.push(`${num(now.battery_a)} A`);
    if (num(now.battery_pct) !== null) bat.push(`${num(now.battery_pct, 0)} %`);
    if (bat.length) out.push(["battery", bat.join(", ")]);
    if (now.gps_fix !== undefined) {
      out.push(["GPS", `${now.gps_fix}${now.satellites === null || now.satellites === undefined ? "" : `, ${now.satellites} satellites`}`]);
    }
    if (now.ekf) out.push(["EKF", now.ekf]);
    if (now.warning) out.push(["last warning", now.warning]);
    const sofar = [`${num(f.duration_s)} s`];
    if (f.armed_s !== null && f.armed_s !== undefined) sofar.push(`armed ${num(f.armed_s)} s`);
    if (f.distance_m !== null && f.distance_m !== undefined) sofar.push(`${num(f.distance_m, 0)} m flown`);
    const rel = f.altitude_m && span(f.altitude_m.relative, "m");
    if (rel) sofar.push(`altitude ${rel}`);
    out.push(["so far", sofar.join(", ")]);
    const fs = f.failsafes || { count: 0, first: [] };
    out.push(["failsafes", fs.count ? fs.first.map((x) => `${x.text} at ${num(x.t_s)} s`).join("; ") + (fs.more ? ` and ${fs.more} more` : "") : "none"]);
    return out;
  }

  function render(dl, flight) {
    window.mavkinTables.kv(dl, flight ? rows(flight) : []);
  }

  window.mavkinFlight = { render, rows };
})();

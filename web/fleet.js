// mavkin fleet page: every vehicle on one page, a card each (type, mode, link, ours minus
// the autopilot's attitude, active alerts); a card opens that vehicle's dashboard.
"use strict";

(function () {
  const token = new URLSearchParams(location.search).get("token");
  const $ = (id) => document.getElementById(id);
  const AXES = ["roll", "pitch", "yaw"];
  const M = (window.mavkin = { polls: 0, vehicles: [] });
  const query = (extra) => {
    const q = new URLSearchParams(extra);
    if (token) q.set("token", token);
    return q.toString();
  };

  function deg(x) {
    if (x === null || x === undefined) return "-";
    const s = x.toFixed(1);
    return s === "-0.0" ? "0.0" : s;
  }

  function card(v) {
    const a = document.createElement("a");
    a.className = "card vcard";
    a.id = "vehicle-" + v.sysid;
    a.href = "/?" + query({ vehicle: v.sysid });
    a.innerHTML =
      '<h2><span class="sysid"></span> <small class="type"></small></h2>' +
      '<dl class="kv"><dt>mode</dt><dd class="mode"></dd><dt>armed</dt><dd class="armed"></dd>' +
      '<dt>link</dt><dd class="link"></dd></dl>' +
      '<table class="numbers"><thead><tr><th>deg</th><th>roll</th><th>pitch</th><th>yaw</th>' +
      '</tr></thead><tbody><tr><th>ours - autopilot</th>' +
      AXES.map((ax) => `<td class="err-${ax}"></td>`).join("") + "</tr></tbody></table>" +
      '<p class="meta alerts"></p>';
    return a;
  }

  function fill(el, v) {
    const set = (sel, text) => (el.querySelector(sel).textContent = text);
    set(".sysid", "vehicle " + v.sysid);
    set(".type", v.type_name || (v.vehicle_type === null ? "" : "MAV_TYPE " + v.vehicle_type));
    set(".mode", v.mode || "-");
    set(".armed", v.armed === null || v.armed === undefined ? "-" : v.armed ? "armed" : "disarmed");
    const up = v.online && v.link !== "lost";
    set(".link", up ? "up" : v.link || "lost");
    el.classList.toggle("offline", !up);
    for (const ax of AXES) set(".err-" + ax, deg(v.error_deg ? v.error_deg[ax] : null));
    const alerts = el.querySelector(".alerts");
    alerts.textContent = v.alerts.length ? "alerts: " + v.alerts.join(", ") : "no alerts";
    alerts.classList.toggle("singular", v.alerts.length > 0);
  }

  async function poll() {
    try {
      const headers = token ? { Authorization: "Bearer " + token } : {};
      const r = await fetch("/api/vehicles", { headers });
      if (!r.ok) throw new Error((await r.json().catch(() => ({}))).detail || String(r.status));
      const vehicles = await r.json();
      $("fleet-error").hidden = true;
      const box = $("fleet");
      const keep = new Set(vehicles.map((v) => "vehicle-" + v.sysid));
      for (const el of [...box.children]) if (!keep.has(el.id)) el.remove();
      vehicles.forEach((v, i) => {
        let el = $("vehicle-" + v.sysid);
        if (!el) el = card(v);
        if (box.children[i] !== el) box.insertBefore(el, box.children[i] || null);
        fill(el, v);
      });
      $("no-vehicles").hidden = vehicles.length > 0;
      $("fleet-count").textContent = vehicles.length + " vehicle" + (vehicles.length === 1 ? "" : "s");
      M.vehicles = vehicles;
      M.polls++;
    } catch (e) {
      $("fleet-error").textContent = "cannot read /api/vehicles: " + e.message + " (retrying)";
      $("fleet-error").hidden = false;
    }
    setTimeout(poll, 1000);
  }
  if (token) $("one-vehicle").href = "/?" + query({});
  poll();
})();

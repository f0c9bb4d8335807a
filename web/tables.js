// mavkin dashboard: the text blocks both scripts fill (definition lists, the message
// rates, the gyro-only table, the alerts), built from DOM nodes, never from HTML strings.
"use strict";

window.mavkinTables = (function () {
  // a <dl> of [label, text] rows
  function kv(dl, rows) {
    dl.innerHTML = "";
    for (const [k, v] of rows) {
      const dt = document.createElement("dt");
      dt.textContent = k;
      const dd = document.createElement("dd");
      dd.textContent = v;
      dl.append(dt, dd);
    }
  }

  // the message rates as a table: message, Hz (vehicle clock), most frequent first
  function rates(tbody, ratesHz, fmt) {
    tbody.innerHTML = "";
    const rows = Object.entries(ratesHz || {}).sort((a, b) => b[1] - a[1]);
    for (const [name, hz] of rows) {
      const tr = document.createElement("tr");
      const th = document.createElement("th");
      th.textContent = name;
      const td = document.createElement("td");
      td.textContent = fmt(hz);
      tr.append(th, td);
      tbody.append(tr);
    }
  }

  // the gyro-only propagators: one row each, or one row for all when they agree within
  // ``agree`` deg on every axis (they mostly do: the differences are the point when not)
  const PROPAGATORS = ["quat", "dcm", "mrp", "euler321"];
  function gyroOnly(gyro, fmt, agree = 0.1) {
    const v = (n, ax) => (gyro[n] ? gyro[n][ax + "_recent_rms_deg"] : null);
    let same = PROPAGATORS.every((n) => gyro[n]);
    for (const ax of ["roll", "pitch", "yaw"]) {
      const vals = PROPAGATORS.map((n) => v(n, ax)).filter((x) => x !== null && x !== undefined);
      if (vals.length && Math.max(...vals) - Math.min(...vals) > agree) same = false;
    }
    for (const n of PROPAGATORS) {
      document.getElementById(`row-${n}`).hidden = same && n !== "quat";
      for (const ax of ["roll", "pitch", "yaw"]) document.getElementById(`p-${n}-${ax}`).textContent = fmt(v(n, ax));
    }
    document.getElementById("row-quat").firstElementChild.textContent = same ? "all four agree" : "quaternion";
    return same;
  }

  // the alerts, newest first: axis, span and peak, and the cause in words with the
  // evidence behind it on hover
  function alerts(ul, list, fmt) {
    ul.innerHTML = "";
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
        const c = document.createElement("div");
        c.className = "cause";
        c.textContent = a.cause;
        c.title = (a.evidence || []).map((e) => e.text).join("\n");
        li.appendChild(c);
      }
      ul.appendChild(li);
    }
  }

  return { kv, rates, gyroOnly, alerts };
})();

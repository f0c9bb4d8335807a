// mavkin dashboard: a replayed log's bar (pause, resume, speed, seek), shown only when
// the service replays a log (GET /api/replay answers).
"use strict";

(function () {
  const token = new URLSearchParams(location.search).get("token");
  const $ = (id) => document.getElementById(id);
  let seeking = false; // a seek was asked and has not arrived yet
  let dragging = false; // the slider is in the user's hand: the poll does not move it

  async function call(method, body, path = "/api/replay") {
    const headers = { "Content-Type": "application/json" };
    if (token) headers.Authorization = "Bearer " + token;
    const r = await fetch(path,
      method === "POST" ? { method, headers, body: JSON.stringify(body) } : { headers });
    const answer = await r.json().catch(() => ({}));
    if (!r.ok) throw Object.assign(new Error(answer.detail || String(r.status)), { status: r.status });
    return answer;
  }

  function show(st) {
    $("replay-bar").hidden = false;
    $("replay-pause").textContent = st.paused ? "Resume" : "Pause";
    $("replay-pause").setAttribute("aria-pressed", String(st.paused));
    if (document.activeElement !== $("replay-speed")) $("replay-speed").value = String(st.speed);
    if (!dragging) $("replay-seek").value = String(Math.round(st.position * 1000));
    const where = (st.position * 100).toFixed(1) + " %";
    const t = st.t === null ? "" : ", vehicle time " + st.t.toFixed(1) + " s";
    const state = st.seeking !== null ? "seeking " + (st.seeking * 100).toFixed(1) + " %"
      : st.seeking_t !== null ? "seeking t " + st.seeking_t.toFixed(1) + " s"
      : st.ended ? "end of log" : st.paused ? "paused" : "playing";
    $("replay-where").textContent = `${where}${t}; ${state}`;
    window.mavkin && (window.mavkin.replay = st);
    const conn = $("conn");
    if (conn.classList.contains("ok")) {  // (while the websocket is up: else it says so)
      conn.textContent = st.paused ? "replay paused"
        : st.speed > 0 ? `replay at ${st.speed}x` : "replay, as fast as it reads";
    }
    if (seeking && st.seeking === null && st.seeking_t === null) {
      seeking = false; // there: the page reloads the history up to the new position
      window.dispatchEvent(new CustomEvent("mavkin:seeked", { detail: st }));
    }
  }

  async function poll() {
    try {
      show(await call("GET"));
    } catch (e) {
      if (e.status === 409 || e.status === 404) return; // not a replay: no bar, no polling
    }
    setTimeout(poll, 500);
  }

  async function command(body) {
    try {
      show(await call("POST", body));
      $("replay-error").textContent = "";
    } catch (e) {
      $("replay-error").textContent = e.message;
    }
  }

  $("replay-pause").addEventListener("click", () =>
    command({ action: $("replay-pause").getAttribute("aria-pressed") === "true" ? "resume" : "pause" }));
  $("replay-speed").addEventListener("change", (e) => command({ speed: Number(e.target.value) }));
  $("replay-seek").addEventListener("input", () => (dragging = true));
  $("replay-seek").addEventListener("change", (e) => {
    dragging = false;
    seeking = true;
    command({ action: "seek", position: Number(e.target.value) / 1000 });
  });
  // health says whether this is a replay (asking /api/replay of a live link is a 409)
  (async function start() {
    try {
      if ((await call("GET", null, "/api/health")).replay) poll();
    } catch (e) {
      setTimeout(start, 2000); // the service is restarting
    }
  })();
})();

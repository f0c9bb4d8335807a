// mavkin dashboard: the map (GPS, planar and strapdown dead reckoning, the drill's hidden
// fixes, a lat/lon grid and the user's own tiles), on draw.js's canvas helpers.
"use strict";
window.mavkinMap = (function () {
  const { fit, niceStep, css } = window.mavkinDraw;
  const DEG = 180 / Math.PI;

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

  return { map, homeOf, toNE };
})();

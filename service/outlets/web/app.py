"""The REST API over the hub (the web outlet: state, metrics, health).

Read-only views of the per-vehicle pipelines; it never reaches into sources.
"""

from __future__ import annotations

import math
import os
import time

import mavkin.web
from fastapi import FastAPI, HTTPException
from fastapi.responses import FileResponse
from mavkin import __version__
from mavkin.hub import Hub

WEB_DIR = os.path.dirname(os.path.abspath(mavkin.web.__file__))


def _deg(e):
    return (
        None
        if e is None
        else {
            "roll": e[0],
            "pitch": e[1],
            "yaw": e[2],
            "roll_deg": math.degrees(e[0]),
            "pitch_deg": math.degrees(e[1]),
            "yaw_deg": math.degrees(e[2]),
        }
    )


def vehicle_state(p) -> dict:
    """Latest own, autopilot, error, dead reckoning and GPS of one pipeline (SI, rad)."""
    ap = p.autopilot
    err = p.vs_autopilot.own.last
    return {
        "sysid": p.sysid,
        "t": p.t_imu,
        "segment": p.segment,
        "estimate": None if p.own_euler is None else {"q": list(p.filter.q), **_deg(p.own_euler)},
        "autopilot": None if ap is None else {"t": ap.t, **_deg((ap.roll, ap.pitch, ap.yaw))},
        "error_deg": None if err is None else {"roll": err[0], "pitch": err[1], "yaw": err[2]},
        "position": {
            "planar_ned": [p.dr.planar.x, p.dr.planar.y] if p.dr.planar.started else None,
            "strapdown_ned": list(p.dr.strap.p) if p.dr.strap.started else None,
        },
        "gps": None
        if p.last_gps is None
        else {
            "t": p.last_gps.t,
            "lat": math.degrees(p.last_gps.lat),
            "lon": math.degrees(p.last_gps.lon),
            "alt": p.last_gps.alt,
            "fix_type": p.last_gps.fix_type,
        },
        "status": p.status(),
    }


def create_app(hub: Hub, source_name: str = "") -> FastAPI:
    app = FastAPI(
        title="mavkin",
        version=__version__,
        description="Attitude monitoring and dead reckoning over MAVLink.",
    )
    started = time.time()

    @app.get("/api/health")
    def health() -> dict:
        ing = hub.ingest
        return {
            "status": "ok",
            "version": __version__,
            "source": source_name,
            "uptime_s": round(time.time() - started, 3),
            "vehicles": sorted(hub.vehicles),
            "framing": ing.framer.stats.as_dict() if ing else None,
        }

    @app.get("/api/vehicles")
    def vehicles() -> list[dict]:
        out = []
        for sysid, p in sorted(hub.vehicles.items()):
            clock = hub.ingest.vehicles.get(sysid) if hub.ingest else None
            out.append(
                {
                    "sysid": sysid,
                    "vehicle_type": clock.vehicle_type if clock else None,
                    "link": p.link_state,
                    "segment": p.segment,
                    "imu_rate_hz": round(p.imu_rate_hz, 2),
                }
            )
        return out

    def _pipe(sysid: int):
        p = hub.vehicles.get(sysid)
        if p is None:
            raise HTTPException(404, f"no vehicle with sysid {sysid}; see /api/vehicles")
        return p

    @app.get("/api/vehicles/{sysid}/state")
    def state(sysid: int) -> dict:
        return vehicle_state(_pipe(sysid))

    @app.get("/api/vehicles/{sysid}/metrics")
    def metrics(sysid: int) -> dict:
        p = _pipe(sysid)
        return {
            "vs_autopilot": p.vs_autopilot.own.summary(),
            "vs_truth": p.vs_truth.own.summary(),
            "autopilot_vs_truth": p.vs_truth.autopilot.summary(),
            "gyro_only_vs_autopilot": {n: s.summary() for n, s in p.vs_autopilot.gyro.items()},
            "dead_reckoning": {
                "vs_gps": p.dr.planar_stats.summary(p.gps.distance),
                "strapdown_vs_gps": p.dr.strapdown_stats.summary(p.gps.distance),
            },
            "alerts": p.alerts.all_alerts(),
        }

    @app.get("/", include_in_schema=False)
    def index():
        return FileResponse(os.path.join(WEB_DIR, "index.html"))

    return app

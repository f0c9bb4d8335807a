"""The vehicles: list, latest state, history, export, running metrics."""

from __future__ import annotations

import asyncio
import csv
import io
import json
import time

import numpy as np
from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import Response
from mavkin.outlets.web.answers import problems
from mavkin.outlets.web.context import WebContext
from mavkin.outlets.web.models import (
    AutopilotMessage,
    ForgottenVehicle,
    History,
    Metrics,
    SysId,
    VehicleState,
    VehicleSummary,
)
from mavkin.vehicle.updates import to_json_bytes
from mavkin.view.store import COLUMNS, HISTORY_S, VehicleView, history_window, rows_in, track_window

router = APIRouter()
# A history of 600 s is 36,000 rows, 8 MB of JSON and 150 ms to make (most of it checking
# the rows against the response model). Made once and served to every client that asks
# for the same window within HISTORY_FRESH_S, 300 clients at once cost the loop one, and
# what they get is at most that old; HISTORY_CACHED windows are kept per vehicle.
HISTORY_FRESH_S = 0.25
HISTORY_CACHED = 8
BUILDS = 1  # history windows made at once (worker threads): 2 doubled the loop's worst wait
NO_VEHICLE = problems(c404="no vehicle with this sysid (yet): see /api/vehicles")


def view_of(request: Request, sysid: int) -> VehicleView:
    ctx: WebContext = request.app.state.ctx
    v = ctx.store.vehicles.get(sysid)
    if v is None:
        known = sorted(ctx.store.vehicles)
        raise HTTPException(
            404, f"no vehicle with sysid {sysid} (known: {known or 'none yet'}); see /api/vehicles"
        )
    return v


@router.get("/api/vehicles", response_model=list[VehicleSummary])
async def vehicles(request: Request) -> list[VehicleSummary]:
    ctx: WebContext = request.app.state.ctx
    now = time.time()
    out = []
    for sysid, v in sorted(ctx.store.vehicles.items()):
        st = v.latest.get("status") or {}
        flight = st.get("flight") or {}
        now_ = flight.get("now") or {}
        err = v.latest.get("error")
        out.append(
            VehicleSummary(
                sysid=sysid, online=v.online, vehicle_type=st.get("vehicle_type"), link=st.get("link"), imu_source=st.get("imu_source"),
                imu_rate_hz=st.get("imu_rate_hz"), segment=st.get("segment"),
                attitude_valid=st.get("attitude_valid"), reason=st.get("reason"),
                age_s=round(now - v.last_host, 3) if v.last_host else None,
                type_name=(flight.get("vehicle") or {}).get("type_name"),
                mode=now_.get("mode"), armed=now_.get("armed"),
                error_deg=None if err is None else {
                    ax: round(err[f"{ax}_deg"], 2) for ax in ("roll", "pitch", "yaw")
                    if err.get(f"{ax}_deg") is not None
                },
                alerts=sorted(v.active_alerts),
            )
        )  # fmt: skip
    return out


@router.get("/api/vehicles/forgotten", response_model=list[ForgottenVehicle])
async def forgotten(request: Request) -> list[dict]:
    """Vehicles no longer followed (silent past ``--forget-after``), the latest 64, oldest
    first: what was kept of each."""
    ctx: WebContext = request.app.state.ctx
    return [{"sysid": s, **p} for s, p in ctx.store.forgotten.items()]


def state_of(v: VehicleView) -> dict:
    latest = v.latest
    est = latest.get("estimate")
    status = latest.get("status")
    return {
        "sysid": v.sysid,
        "online": v.online,
        "t": est.get("t") if est else None,
        "t_host": est.get("t_host") if est else None,
        "estimate": est,
        "autopilot": latest.get("autopilot"),
        "onboard_dcm": latest.get("onboard_dcm"),
        "error": latest.get("error"),
        "truth": latest.get("truth"),
        "position": latest.get("position"),
        "gps": latest.get("gps"),
        "status": status,
        "alerts_active": list(v.active_alerts.values()),
    }


@router.get("/api/vehicles/{sysid}/state", response_model=VehicleState, responses=NO_VEHICLE)
async def state(request: Request, sysid: SysId) -> dict:
    return state_of(view_of(request, sysid))


@router.get("/api/vehicles/{sysid}/history", response_model=History, responses=NO_VEHICLE)
async def history(
    request: Request,
    sysid: SysId,
    seconds: float = Query(60.0, gt=0, le=HISTORY_S, description="window, s (at most 600)"),
    hz: float | None = Query(None, gt=0, le=100, description="at most this many rows a second"),
) -> dict:
    v = view_of(request, sysid)
    cache = v.cache.setdefault("history", {})  # (seconds, hz) -> (made, encoded body)
    now = time.monotonic()
    hit = cache.get((seconds, hz))
    if hit is not None and now - hit[0] < HISTORY_FRESH_S:
        return Response(hit[1], media_type="application/json")
    # BUILDS windows made at a time, in worker threads, from a snapshot taken on the loop
    # (two array copies, a few ms): a window of 600 s is several ms that hold the
    # interpreter, and the six threads of the default pool making windows at once held it
    # from the loop, which ingestion shares, for seconds (a convoy); queued here, the
    # rest cost it nothing
    async with _builds(request):
        body = await asyncio.to_thread(
            _history_body, sysid, seconds, hz, v.history.tail(), v.track.tail(), list(v.alerts)
        )
    if len(cache) >= HISTORY_CACHED:
        cache.pop(next(iter(cache)))
    cache[(seconds, hz)] = (now, body)
    return Response(body, media_type="application/json")


def _builds(request: Request) -> asyncio.Semaphore:
    """The app's slots for making history windows (made on first use, on its loop)."""
    state = request.app.state
    if getattr(state, "history_builds", None) is None:
        state.history_builds = asyncio.Semaphore(BUILDS)
    return state.history_builds


def _history_body(sysid, seconds, hz, rows, pts, alerts) -> bytes:
    cols = history_window(rows, seconds, hz)
    t0 = float(cols["t"][0]) - 1.0 if len(cols["t"]) else None
    track = track_window(pts, t0)
    if hz and track:
        keep = max(1, int(len(track) / max(1.0, seconds * min(hz, 5.0))))
        track = track[::keep]
    return to_json_bytes(
        {"sysid": sysid, "seconds": seconds, "hz": hz, **cols, "track": track, "alerts": alerts}
    )


@router.get(
    "/api/vehicles/{sysid}/metrics",
    response_model=Metrics,
    responses={**NO_VEHICLE, **problems(c409="the vehicle has sent no status yet")},
)
async def metrics(request: Request, sysid: SysId) -> dict:
    v = view_of(request, sysid)
    st = v.latest.get("status") or {}
    m = st.get("metrics")
    if m is None:
        raise HTTPException(409, f"vehicle {sysid} has sent no status yet: try again in a second")
    return m


@router.get(
    "/api/vehicles/{sysid}/messages",
    response_model=list[AutopilotMessage],
    responses=NO_VEHICLE,
)
async def messages(
    request: Request,
    sysid: SysId,
    min_severity: int = Query(7, ge=0, le=7, description="only MAV_SEVERITY <= this (4: warnings)"),
) -> list[dict]:
    """The autopilot's timeline, oldest first (the latest 500): its STATUSTEXT (chunks
    joined), and changes of its EKF status flags and sensor health."""
    v = view_of(request, sysid)
    return [m for m in v.messages if m.get("severity", 7) <= min_severity]


@router.get(
    "/api/vehicles/{sysid}/export",
    responses={
        200: {"content": {"text/csv": {}, "application/x-ndjson": {}}},
        **NO_VEHICLE,
        **problems(c422="a bad parameter, or end before start"),
    },
)
async def export(
    request: Request,
    sysid: SysId,
    start: float = Query(0.0, ge=0, description="vehicle time, s"),
    end: float = Query(1e9, ge=0, description="vehicle time, s"),
    format: str = Query("csv", pattern="^(csv|jsonl)$"),
) -> Response:
    """History rows with ``start <= t <= end`` (vehicle time, s; angles rad; errors deg),
    as CSV (a header line first) or JSON lines."""
    v = view_of(request, sysid)
    if end < start:
        raise HTTPException(422, f"end ({end}) is before start ({start})")
    snap = v.history.tail()  # a snapshot: the ring moves on meanwhile
    # made whole in a worker thread, one at a time with the history windows (a CSV of
    # 600 s is Python's work for a tenth of a second: several at once would hold the
    # interpreter from the loop), then sent as it is
    async with _builds(request):
        body = await asyncio.to_thread(_export_body, snap, start, end, format)
    name = f"mavkin-{sysid}-{start:g}-{end:g}.{format}"
    return Response(
        body,
        media_type="text/csv" if format == "csv" else "application/x-ndjson",
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )


def _export_body(rows: np.ndarray, start: float, end: float, format: str) -> bytes:
    """CSV (a header line first) or JSON lines of the snapshot's rows in [start, end]."""
    buf = io.StringIO()
    if format == "csv":
        w = csv.writer(buf)
        w.writerow(COLUMNS)
        for r in rows_in(rows, start, end):
            w.writerow(["" if x is None else repr(x) for x in r])
    else:
        for r in rows_in(rows, start, end):
            buf.write(json.dumps(dict(zip(COLUMNS, r, strict=True))) + "\n")
    return buf.getvalue().encode()

"""The service's own answers (not a vehicle's): health, an action's result, a problem in
words, a replay's state."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class Health(BaseModel):
    status: str = "ok"
    version: str
    source: str
    uptime_s: float
    vehicles: list[int]
    vehicles_dropped: int = Field(0, description="updates of vehicles past the 255 kept")
    ingest: dict | None = Field(None, description="framing and ingestion counts (local sources)")
    zenoh: dict | None = Field(None, description="publisher or consumer counts")
    replay: dict | None = Field(
        None,
        description="a log replayed: its state, as GET /api/replay gives it. Host times "
        "(t_host, last_heartbeat_host) are then the log's wall clock, not this machine's",
    )
    recording: dict | None = Field(
        None,
        description="with --record: path, frames written, frames lost after a write error, "
        "and failed (why the recording stopped, in words) or null",
    )
    forwarding: list[dict] | None = Field(
        None,
        description="with --out: each endpoint's chunks and bytes to and from it, chunks "
        "dropped because it did not keep up, and its status",
    )
    web_process: dict | None = Field(
        None,
        description="with --web-process: the web process's pid, restarts, deltas and "
        "coalesced ticks, and how old these counts are (health_age_s)",
    )
    websocket_clients: int = 0
    tiles: bool = Field(False, description="map tiles are served at /tiles/Z/X/Y.png (--tiles)")
    requests_refused: dict = Field({}, description="HTTP requests refused (429) by client")


class ActionResult(BaseModel):
    sysid: int
    action: str
    detail: str


class Problem(BaseModel):
    """An error, in words: what went wrong and what to do (a list of the bad parameters
    when a request does not validate)."""

    detail: str | list[dict[str, Any]]


# what any POST may be refused for by the browser rules (security.BrowserRules)
POST_REFUSALS = {
    "c403": "a page of another site (its Origin) may not act here",
    "c415": "not sent as Content-Type: application/json",
    "c421": "the Host header is not this service's (see --allow-host)",
}


def problems(**codes: str) -> dict:
    """OpenAPI ``responses`` for error codes: ``problems(c404="no such vehicle")``."""
    return {int(k[1:]): {"model": Problem, "description": v} for k, v in codes.items()}


class ReplayState(BaseModel):
    """A replayed log's controls and where it is."""

    speed: float = Field(description="x real time; 0: as fast as it reads")
    paused: bool
    position: float = Field(description="the fraction of the log through the pipelines, 0-1")
    t: float | None = Field(description="vehicle time of the latest sample, s")
    seeking: float | None = Field(
        description="the position being sought (run as fast as it reads until there), or null"
    )
    seeking_t: float | None = Field(None, description="the vehicle time being sought, or null")
    rewinds: int = Field(description="times the log was started again for a seek back")
    ended: bool = Field(description="read to its end; the last state is served")
    error: str | None = Field(
        None, description="why a seek back could not read the log again (it is gone), or null"
    )

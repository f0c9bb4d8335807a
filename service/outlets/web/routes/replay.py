"""A replayed log's controls: pause, resume, speed and seek (the dashboard's replay bar)."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, HTTPException, Query, Request
from mavkin.outlets.web.answers import POST_REFUSALS, ReplayState, problems
from mavkin.outlets.web.context import ActionError, WebContext
from mavkin.outlets.web.routes.actions import NO_BODY

router = APIRouter()
FAILURES = problems(
    c409="not a replay (a live link, the simulator, or a viewer of zenoh)",
    **POST_REFUSALS,
    c422="a bad command or value",
)


async def _replay(request: Request, command: str, value: float | None) -> dict:
    ctx: WebContext = request.app.state.ctx
    if ctx.actions is None:
        raise HTTPException(409, "not a replay: this service only views vehicles")
    try:
        return await ctx.actions.replay(command, value)
    except ActionError as exc:
        raise HTTPException(exc.status, str(exc)) from None


@router.get("/api/replay", response_model=ReplayState, responses=FAILURES)
async def replay_state(request: Request) -> dict:
    """Where the replay is and how it runs."""
    return await _replay(request, "state", None)


@router.post("/api/replay", response_model=ReplayState, responses=FAILURES)
async def replay_command(
    request: Request,
    command: Literal["pause", "resume", "speed", "seek"] = Query(
        description="pause; resume; speed (value: x real time, 0 as fast as it reads, "
        "up to 100); seek (value: a position in the log, 0-1; back: the log is read again "
        "from its start, its vehicles dropped, then run as fast as it reads to there)"
    ),
    value: float | None = Query(None, description="the speed, or the position sought"),
    _body: dict = NO_BODY,
) -> dict:
    """Pause, resume, change the speed of, or seek in the replayed log; its new state."""
    return await _replay(request, command, value)

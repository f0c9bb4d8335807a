"""A replayed log's controls: pause, resume, speed and seek (the dashboard's replay bar)."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, HTTPException, Request
from mavkin.outlets.web.answers import POST_REFUSALS, ReplayState, problems
from mavkin.outlets.web.context import ActionError, WebContext
from pydantic import BaseModel, Field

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


class ReplayCommand(BaseModel):
    """A replay command (``{"action": "seek", "t": 120}``): an action, a new speed, or
    both (``{"action": "resume", "speed": 2}``)."""

    action: Literal["pause", "resume", "seek"] | None = Field(
        None, description="pause; resume; seek (to t or to position)"
    )
    t: float | None = Field(
        None,
        ge=0,
        description="seek: a vehicle time, s (the first time the log's clock reaches it)",
    )
    position: float | None = Field(
        None, ge=0, le=1, description="seek: a position in the log, 0-1 (the dashboard's slider)"
    )
    speed: float | None = Field(
        None, ge=0, le=100,
        description="x real time, 0 (as fast as it reads) to 100; with any action or alone",
    )  # fmt: skip


@router.post("/api/replay", response_model=ReplayState, responses=FAILURES)
async def replay_command(request: Request, cmd: ReplayCommand) -> dict:
    """Pause, resume, change the speed of, or seek in the replayed log; its new state
    (``{}`` changes nothing: the state, as GET).
    A seek forward runs the log as fast as it reads to there, every sample through the
    pipelines; back, the log's vehicles are dropped and it is read again from its start,
    then run to there the same way."""
    state = await _replay(request, "state", None)  # (409 first where nothing is replayed)
    if cmd.action == "seek" and (cmd.t is None) == (cmd.position is None):
        raise HTTPException(422, "seek takes t (a vehicle time, s) or position (0-1), one of them")
    if cmd.speed is not None:
        state = await _replay(request, "speed", cmd.speed)
    if cmd.action == "seek":
        if cmd.t is not None:
            state = await _replay(request, "seek_t", cmd.t)
        else:
            state = await _replay(request, "seek", cmd.position)
    elif cmd.action is not None:
        state = await _replay(request, cmd.action, None)
    return state

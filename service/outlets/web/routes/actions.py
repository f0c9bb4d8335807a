"""The dashboard's buttons: realign our filter, hide GPS for a dead-reckoning drill."""

from __future__ import annotations

from fastapi import APIRouter, Body, HTTPException, Query, Request
from mavkin.outlets.web.answers import POST_REFUSALS, ActionResult, problems
from mavkin.outlets.web.context import ActionError, WebContext
from mavkin.outlets.web.models import SysId
from mavkin.outlets.web.routes.vehicles import view_of

router = APIRouter()
# A POST carries a JSON object (empty: the parameters are in the query). A page of another
# site can send JSON only after a CORS preflight, which mavkin grants only to --cors.
NO_BODY = Body(..., description="{} (the parameters are in the query)")
FAILURES = problems(
    c404="no vehicle with this sysid",
    c409="this service only views vehicles (mavkin run zenoh without an ingest node's actions)",
    **POST_REFUSALS,
    c422="a bad parameter",
    c502="the ingest node refused or failed (mavkin run zenoh)",
    c504="no ingest node answered in time (mavkin run zenoh)",
)


def _actions(request: Request):
    ctx: WebContext = request.app.state.ctx
    if ctx.actions is None:
        raise HTTPException(409, "this service only views vehicles: actions are not available")
    return ctx.actions


@router.post("/api/vehicles/{sysid}/realign", response_model=ActionResult, responses=FAILURES)
async def realign(request: Request, sysid: SysId, _body: dict = NO_BODY) -> ActionResult:
    """Restart our attitude estimate from the sensors (as at start-up)."""
    view_of(request, sysid)
    try:
        detail = await _actions(request).realign(sysid)
    except ActionError as exc:
        raise HTTPException(exc.status, str(exc)) from None
    return ActionResult(sysid=sysid, action="realign", detail=detail)


@router.post("/api/vehicles/{sysid}/gps-outage", response_model=ActionResult, responses=FAILURES)
async def gps_outage(
    request: Request,
    sysid: SysId,
    seconds: float = Query(30.0, gt=0, le=600, description="how long GPS is hidden, s"),
    _body: dict = NO_BODY,
) -> ActionResult:
    """Hide GPS from our estimators for ``seconds``; dead reckoning runs free and is
    scored against the hidden GPS at the end (``metrics.dead_reckoning.outage``)."""
    view_of(request, sysid)
    try:
        detail = await _actions(request).gps_outage(sysid, seconds)
    except ActionError as exc:
        raise HTTPException(exc.status, str(exc)) from None
    return ActionResult(sysid=sysid, action="gps-outage", detail=detail)

"""/v1/campaigns/{id}/labels|monitor|score: what a campaign has learned so far."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from fastapi import APIRouter, Body, Path, Query, Response
from sqlalchemy import func, select

from prism_core.scenarios import get_scenario
from services.api.bodies import ScoreIn, score_example
from services.api.deps import ReadKey, SessionDep
from services.api.errors import Conflict, NotFound, responses
from services.api.pagination import PageDep
from services.api.schemas import MAX_ID, LabelOut, Page, ScoreOut
from services.api.strict_json import StrictJsonRoute
from services.api.views import get_campaign, scenario_of
from services.store.models import LabelRow, MonitorRow, TriggerStateRow

router = APIRouter(prefix="/v1/campaigns", tags=["results"], route_class=StrictJsonRoute)
IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]
IterQuery = Annotated[int | None, Query(ge=0, le=1_000_000, description="default: the latest")]


@router.get(
    "/{campaign_id}/labels", response_model=Page[LabelOut], dependencies=[ReadKey], responses=responses(404)
)
def list_labels(
    campaign_id: IdPath,
    session: SessionDep,
    page: PageDep,
    iteration: Annotated[int | None, Query(ge=0, le=1_000_000)] = None,
    safe: bool | None = None,
    reason: Annotated[str | None, Query(max_length=32)] = None,
    trajectory_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
) -> Page[LabelOut]:
    camp = get_campaign(session, campaign_id)
    where = [LabelRow.campaign_id == camp.id]
    if iteration is not None:
        where.append(LabelRow.iteration == iteration)
    if safe is not None:
        where.append(LabelRow.safe.is_(safe))
    if reason is not None:
        where.append(LabelRow.reason == reason)
    if trajectory_id is not None:
        where.append(TriggerStateRow.trajectory_id == trajectory_id)
    base = (
        select(LabelRow, TriggerStateRow)
        .join(TriggerStateRow, TriggerStateRow.id == LabelRow.state_id)
        .where(*where)
    )
    total = int(session.scalar(select(func.count()).select_from(base.subquery())) or 0)
    rows = session.execute(base.order_by(LabelRow.id).limit(page.limit).offset(page.offset)).all()
    items = [
        LabelOut(
            id=lab.id,
            trajectory_id=st.trajectory_id,
            state_index=st.state_index,
            phase=st.phase,
            dr_seed=lab.dr_seed,
            iteration=lab.iteration,
            safe=lab.safe,
            reason=lab.reason,
            decision_time=lab.decision_time,
            steps=lab.steps,
            contact=lab.contact,
            margins=lab.margins,
            dr_factors=lab.dr_factors,
        )
        for lab, st in rows
    ]
    return Page(items=items, total=total, limit=page.limit, offset=page.offset)


def _monitor(session, campaign_id: int, iteration: int | None) -> MonitorRow:
    camp = get_campaign(session, campaign_id)
    q = select(MonitorRow).where(MonitorRow.campaign_id == camp.id)
    q = (
        q.where(MonitorRow.iteration == iteration)
        if iteration is not None
        else q.order_by(MonitorRow.iteration.desc())
    )
    row = session.scalars(q.limit(1)).first()
    if row is None:
        which = f"for iteration {iteration}" if iteration is not None else "yet"
        raise NotFound(f"campaign {campaign_id} has no monitor {which}")
    return row


@router.get(
    "/{campaign_id}/monitor",
    dependencies=[ReadKey],
    response_class=Response,
    responses={
        200: {"content": {"application/octet-stream": {}}, "description": "the monitor as an ONNX model"},
        **responses(404),
    },
)
def get_monitor(campaign_id: IdPath, session: SessionDep, iteration: IterQuery = None) -> Response:
    row = _monitor(session, campaign_id, iteration)
    return Response(
        row.onnx,
        media_type="application/octet-stream",
        headers={
            "Content-Disposition": f'attachment; filename="campaign{campaign_id}_it{row.iteration}.onnx"',
            "X-Prism-Iteration": str(row.iteration),
        },
    )


@router.post(
    "/{campaign_id}/score",
    response_model=ScoreOut,
    dependencies=[ReadKey],
    responses=responses(404, 409),
    summary="V̂ and the stoppable decision of full simulator states, with a monitor of the campaign",
)
def score(
    campaign_id: IdPath,
    body: Annotated[ScoreIn, Body(openapi_examples={"block_brake": {"value": score_example()}})],
    session: SessionDep,
) -> ScoreOut:
    from prism_core.monitor import Monitor

    camp = get_campaign(session, campaign_id)
    scenario = get_scenario(scenario_of(session, camp.scenario_id).name)
    if body.scenario != scenario.name:
        raise Conflict(
            f"campaign {campaign_id} is of scenario '{scenario.name}', the states of '{body.scenario}'"
        )
    row = _monitor(session, campaign_id, body.iteration)
    physics = np.array([s.physics for s in body.states], dtype=np.float64)
    controller = np.array([s.controller for s in body.states], dtype=np.float64).reshape(len(body.states), -1)
    monitor = Monitor.from_bytes(row.model)
    values = monitor.predict(scenario.features(physics, controller))
    alpha = monitor.alpha if body.alpha is None else body.alpha
    return ScoreOut(
        iteration=row.iteration,
        alpha=alpha,
        values=[float(v) for v in values],
        stoppable=[bool(v >= alpha) for v in values],
    )

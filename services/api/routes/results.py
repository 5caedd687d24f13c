"""/v1/campaigns/{id}/labels|monitor|monitor/card|monitor/curves|score: what a campaign has learned so far."""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Body, Query, Response
from sqlalchemy.orm import Session

from prism_core.errors import InputError
from prism_core.scenarios import get_scenario
from services.api.bodies import ScoreIn, score_example
from services.api.deps import IdPath, IterQuery, ReadKey, SessionDep
from services.api.errors import Conflict, responses
from services.api.pagination import AfterId, PageDep
from services.api.schemas import MAX_ID, MAX_ITERATION, LabelPage, ScoreOut, TrainingCurvesOut
from services.api.strict_json import StrictJsonRoute
from services.api.views import get_campaign, monitor_of, require_campaign, training_curves_of
from services.store.counters import totals
from services.store.labels import label_page
from services.store.models import MonitorRow
from services.store.scenarios import scenario_of

router = APIRouter(prefix="/v1/campaigns", tags=["results"], route_class=StrictJsonRoute)


@router.get(
    "/{campaign_id}/labels", response_model=LabelPage, dependencies=[ReadKey], responses=responses(404)
)
def list_labels(
    campaign_id: IdPath,
    session: SessionDep,
    page: PageDep,
    after_id: AfterId = None,
    iteration: Annotated[int | None, Query(ge=0, le=MAX_ITERATION)] = None,
    safe: bool | None = None,
    reason: Annotated[str | None, Query(max_length=32)] = None,
    trajectory_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
) -> LabelPage:
    cid = campaign_id
    counted = reason is None and trajectory_id is None  # the filters the counters cover
    rows = label_page(
        session,
        cid,
        limit=page.limit,
        offset=page.offset,
        after_id=after_id,
        iteration=iteration,
        safe=safe,
        reason=reason,
        trajectory_id=trajectory_id,
        with_totals=counted,
    )
    total: int | None = None
    if counted:
        if rows:
            n, n_safe = int(rows[0].total_labels or 0), int(rows[0].total_safe or 0)
        else:
            counts = totals(session, cid, iteration)
            n, n_safe = counts.labels, counts.safe_labels
        total = n if safe is None else n_safe if safe else n - n_safe
    if not rows and not total:  # a label or a counter proves the campaign exists; else look
        require_campaign(session, cid)
    more = len(rows) > page.limit
    rows = rows[: page.limit]
    docs = json.loads(
        "[" + ",".join(f"[{r.contact or 'null'},{r.margins},{r.dr_factors}]" for r in rows) + "]"
    )
    items = [
        {**r._mapping, "contact": contact, "margins": margins, "dr_factors": factors}
        for r, (contact, margins, factors) in zip(rows, docs, strict=True)
    ]
    # one validation of the whole page (pydantic-core), not a model built per label in Python
    return LabelPage.model_validate(
        {
            "items": items,
            "total": total,
            "limit": page.limit,
            "offset": page.offset,
            "after_id": after_id,
            "next_after_id": rows[-1].id if more else None,
        }
    )


@router.get(
    "/{campaign_id}/monitor",
    dependencies=[ReadKey],
    response_class=Response,
    responses={
        200: {"content": {"application/octet-stream": {}}, "description": "the monitor as an ONNX model"},
        **responses(404, 409),
    },
)
def get_monitor(
    campaign_id: IdPath,
    session: SessionDep,
    iteration: IterQuery = None,
    form: Annotated[
        Literal["features", "deployable"],
        Query(
            description="features: the graph of the monitor's features; deployable: the robot's "
            "observation in, features, calibration and the decision inside, model card in its metadata"
        ),
    ] = "features",
) -> Response:
    row = monitor_of(session, campaign_id, iteration)
    data, suffix = row.onnx, ""
    if form == "deployable":
        data, suffix = _deployable(session, campaign_id, row), "_deployable"
    return Response(
        data,
        media_type="application/octet-stream",
        headers={
            "Content-Disposition": (
                f'attachment; filename="campaign{campaign_id}_it{row.iteration}{suffix}.onnx"'
            ),
            "X-Prism-Iteration": str(row.iteration),
        },
    )


@router.get(
    "/{campaign_id}/monitor/card",
    dependencies=[ReadKey],
    responses=responses(404, 409),
    summary="The model card of the deployable monitor (inputs, outputs, α and its certificate, metrics)",
)
def get_monitor_card(campaign_id: IdPath, session: SessionDep, iteration: IterQuery = None) -> dict[str, Any]:
    from prism_core.deploy.card import model_card
    from prism_core.deploy.export import deployment
    from prism_core.learning.monitor import Monitor

    row = monitor_of(session, campaign_id, iteration)
    mon = Monitor.from_bytes(row.model)
    try:
        layout = deployment(mon.scenario).layout
    except InputError as exc:
        raise Conflict(str(exc)) from None
    return model_card(mon, layout) | {"iteration": row.iteration}


@router.get(
    "/{campaign_id}/monitor/curves",
    response_model=TrainingCurvesOut,
    dependencies=[ReadKey],
    responses=responses(404),
    summary="The monitor's training and held-out loss per epoch, per ensemble member, with its best epoch",
)
def get_monitor_curves(
    campaign_id: IdPath, session: SessionDep, iteration: IterQuery = None
) -> TrainingCurvesOut:
    return training_curves_of(session, campaign_id, iteration)


def _deployable(session: Session, campaign_id: int, row: MonitorRow) -> bytes:
    from prism_core.deploy.export import deployable_bytes
    from prism_core.learning.monitor import Monitor

    camp = get_campaign(session, campaign_id)
    scenario = get_scenario(scenario_of(session, camp.scenario_id).name)
    try:
        return deployable_bytes(Monitor.from_bytes(row.model), scenario.feature_names())
    except InputError as exc:  # no observation layout for the scenario, or a stale monitor
        raise Conflict(str(exc)) from None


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
    from prism_core.learning.monitor import Monitor

    camp = get_campaign(session, campaign_id)
    scenario = get_scenario(scenario_of(session, camp.scenario_id).name)
    if body.scenario != scenario.name:
        raise Conflict(
            f"campaign {campaign_id} is of scenario '{scenario.name}', the states of '{body.scenario}'"
        )
    row = monitor_of(session, campaign_id, body.iteration)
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

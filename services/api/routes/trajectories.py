"""/v1/trajectories: upload (JSON) and read nominal trajectories."""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Body, Response, status
from sqlalchemy import func, select

from prism_core.engine.trajectory import Trajectory
from prism_core.scenarios.base import Scenario
from services.api.bodies import TrajectoryIn, trajectory_example
from services.api.deps import IdPath, ReadKey, SessionDep, SettingsDep, WriteKey, served_scenario
from services.api.errors import NotFound, responses
from services.api.pagination import PageDep
from services.api.schemas import Page, TrajectoryCreated, TrajectoryOut
from services.api.strict_json import StrictJsonRoute
from services.api.views import trajectory_out
from services.store.models import TrajectoryRow
from services.store.repo import add_trajectory

router = APIRouter(prefix="/v1/trajectories", tags=["trajectories"], route_class=StrictJsonRoute)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=TrajectoryCreated,
    dependencies=[WriteKey],
    responses={**responses(404), 200: {"model": TrajectoryCreated, "description": "already stored"}},
    summary="Upload a nominal trajectory (e.g. a robot log) as JSON, one object per state",
)
def create_trajectory(
    body: Annotated[TrajectoryIn, Body(openapi_examples={"block_brake": {"value": trajectory_example()}})],
    session: SessionDep,
    settings: SettingsDep,
    response: Response,
) -> TrajectoryCreated:
    scenario = served_scenario(settings, body.scenario)
    traj = trajectory_from_body(body, scenario)
    scenario.check_trajectory(traj)
    row, created = add_trajectory(session, traj)
    session.commit()
    if not created:
        response.status_code = status.HTTP_200_OK
    return TrajectoryCreated(**trajectory_out(session, row).model_dump(), created=created)


def trajectory_from_body(body: Any, scenario: Scenario) -> Trajectory:
    """The body's states as a Trajectory: times from the rate, phase names in order of appearance."""
    n = len(body.states)
    names = list(dict.fromkeys(s.phase for s in body.states))
    code = {name: i for i, name in enumerate(names)}
    return Trajectory(
        scenario=scenario.name,
        scenario_version=scenario.version,
        seed=body.seed,
        rate_hz=body.rate_hz,
        state_spec=scenario.state_spec,
        phase_names=names,
        time=body.start_time + np.arange(n) / body.rate_hz,
        physics=np.array([s.physics for s in body.states], dtype=np.float64),
        controller=np.array([s.controller for s in body.states], dtype=np.float64).reshape(n, -1),
        phase=np.array([code[s.phase] for s in body.states], dtype=np.int16),
        scene=body.scene,
        source="uploaded",
        extra=body.extra,
    )


@router.get("", response_model=Page[TrajectoryOut], dependencies=[ReadKey], responses=responses())
def list_trajectories(session: SessionDep, page: PageDep) -> Page[TrajectoryOut]:
    total = int(session.scalar(select(func.count()).select_from(TrajectoryRow)) or 0)
    rows = session.scalars(
        select(TrajectoryRow).order_by(TrajectoryRow.id).limit(page.limit).offset(page.offset)
    )
    return Page(
        items=[trajectory_out(session, r) for r in rows], total=total, limit=page.limit, offset=page.offset
    )


@router.get(
    "/{trajectory_id:int}", response_model=TrajectoryOut, dependencies=[ReadKey], responses=responses(404)
)
def get_trajectory(trajectory_id: IdPath, session: SessionDep) -> TrajectoryOut:
    row = session.get(TrajectoryRow, trajectory_id)
    if row is None:
        raise NotFound(f"trajectory {trajectory_id} not found")
    return trajectory_out(session, row)

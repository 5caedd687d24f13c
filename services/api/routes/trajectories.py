"""/v1/trajectories: upload (JSON) and read nominal trajectories."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response, status
from sqlalchemy import func, select

from prism_core.scenarios import get_scenario
from prism_core.trajectory import Trajectory
from services.api.deps import ReadKey, SessionDep, WriteKey
from services.api.errors import NotFound, responses
from services.api.pagination import PageDep
from services.api.schemas import MAX_ID, Page, TrajectoryCreated, TrajectoryIn, TrajectoryOut
from services.api.views import trajectory_out
from services.store.models import TrajectoryRow
from services.store.repo import add_trajectory

router = APIRouter(prefix="/v1/trajectories", tags=["trajectories"])
IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=TrajectoryCreated,
    dependencies=[WriteKey],
    responses={**responses(), 200: {"model": TrajectoryCreated, "description": "already stored"}},
    summary="Upload a nominal trajectory (e.g. a robot log) as JSON",
)
def create_trajectory(body: TrajectoryIn, session: SessionDep, response: Response) -> TrajectoryCreated:
    scenario = get_scenario(body.scenario)  # unknown name -> 422 naming the available ones
    traj = Trajectory(
        scenario=body.scenario,
        scenario_version=body.scenario_version or scenario.version,
        seed=body.seed,
        rate_hz=body.rate_hz,
        state_spec=scenario.state_spec if body.state_spec is None else body.state_spec,
        phase_names=body.phase_names,
        time=body.time,  # type: ignore[arg-type]
        physics=_matrix(body.physics, "physics"),  # type: ignore[arg-type]
        controller=_matrix(body.controller, "controller"),  # type: ignore[arg-type]
        phase=body.phase,  # type: ignore[arg-type]
        scene=body.scene,
        source="uploaded",
        extra=body.extra,
    )
    scenario.check_trajectory(traj)
    row, created = add_trajectory(session, traj)
    session.commit()
    if not created:
        response.status_code = status.HTTP_200_OK
    return TrajectoryCreated(**trajectory_out(session, row).model_dump(), created=created)


def _matrix(rows: list[list[float]], name: str) -> list[list[float]]:
    from prism_core.errors import InputError

    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise InputError(f"trajectory '{name}' rows have different lengths {sorted(widths)}")
    return rows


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
    "/{trajectory_id}", response_model=TrajectoryOut, dependencies=[ReadKey], responses=responses(404)
)
def get_trajectory(trajectory_id: IdPath, session: SessionDep) -> TrajectoryOut:
    row = session.get(TrajectoryRow, trajectory_id)
    if row is None:
        raise NotFound(f"trajectory {trajectory_id} not found")
    return trajectory_out(session, row)

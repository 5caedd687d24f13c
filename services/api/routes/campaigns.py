"""/v1/campaigns: create, list, inspect and cancel PRISM campaigns."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, status
from sqlalchemy import func, select, update

from prism_core.errors import InputError
from services.api.bodies import CampaignIn
from services.api.deps import ReadKey, SessionDep, SettingsDep, WriteKey, served_scenario
from services.api.errors import Conflict, NotFound, responses
from services.api.pagination import PageDep
from services.api.schemas import (
    MAX_ID,
    CampaignDetail,
    CampaignOut,
    ChunkCounts,
    IterationOut,
    Page,
)
from services.api.strict_json import StrictJsonRoute
from services.api.views import campaign_out, get_campaign, label_count
from services.campaign_config import build_config
from services.store.models import (
    CampaignRow,
    CampaignStatus,
    CampaignTrajectoryRow,
    IterationRow,
    LabelRow,
    ScenarioRow,
    TrajectoryRow,
    utcnow,
)
from services.store.repo import chunk_counts, scenario_id

router = APIRouter(prefix="/v1/campaigns", tags=["campaigns"], route_class=StrictJsonRoute)
IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]
IterPath = Annotated[int, Path(ge=0, le=1_000_000)]


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=CampaignDetail,
    dependencies=[WriteKey],
    responses=responses(404, 409),
    summary="Start a campaign on simulated seeds and/or uploaded trajectories",
)
def create_campaign(body: CampaignIn, session: SessionDep, settings: SettingsDep) -> CampaignDetail:
    scenario = served_scenario(settings, body.scenario)
    uploads = []
    for tid in dict.fromkeys(body.trajectory_ids):
        traj = session.get(TrajectoryRow, tid)
        if traj is None:
            raise NotFound(f"trajectory {tid} not found")
        sc = session.get(ScenarioRow, traj.scenario_id)
        if sc is None or (sc.name, sc.version) != (scenario.name, scenario.version):
            want = f"scenario '{scenario.name}' version {scenario.version}"
            raise Conflict(f"trajectory {tid} is not of {want}")
        uploads.append(traj)
    config = build_config(scenario.name, body.settings(), body.seeds, [t.id for t in uploads])
    lengths = [t.n_states for t in uploads][: config.n_trajectories]
    lengths += [scenario.max_nominal_states] * (config.n_trajectories - len(lengths))
    bound = config.label_bound(lengths)
    if bound > settings.max_campaign_labels:
        raise InputError(
            f"the campaign could request up to {bound} labels; the limit is {settings.max_campaign_labels} "
            "(PRISM_MAX_CAMPAIGN_LABELS): use fewer trajectories or iterations, larger strides or fewer "
            "repeats"
        )
    sid = scenario_id(session, scenario.name, scenario.version)
    row = CampaignRow(
        name=body.name or f"{scenario.name} campaign",
        scenario_id=sid,
        config=config.to_dict(),
        status=CampaignStatus.ACTIVE,
        current_iteration=0,
    )
    session.add(row)
    session.flush()
    session.add_all(CampaignTrajectoryRow(campaign_id=row.id, trajectory_id=t.id) for t in uploads)
    session.commit()
    return _detail(session, row)


@router.get("", response_model=Page[CampaignOut], dependencies=[ReadKey], responses=responses())
def list_campaigns(session: SessionDep, page: PageDep) -> Page[CampaignOut]:
    total = int(session.scalar(select(func.count()).select_from(CampaignRow)) or 0)
    rows = session.scalars(select(CampaignRow).order_by(CampaignRow.id).limit(page.limit).offset(page.offset))
    return Page(
        items=[campaign_out(session, r) for r in rows], total=total, limit=page.limit, offset=page.offset
    )


@router.get("/{campaign_id}", response_model=CampaignDetail, dependencies=[ReadKey], responses=responses(404))
def read_campaign(campaign_id: IdPath, session: SessionDep) -> CampaignDetail:
    return _detail(session, get_campaign(session, campaign_id))


@router.get(
    "/{campaign_id}/iterations/{k}",
    response_model=IterationOut,
    dependencies=[ReadKey],
    responses=responses(404),
)
def read_iteration(campaign_id: IdPath, k: IterPath, session: SessionDep) -> IterationOut:
    camp = get_campaign(session, campaign_id)
    it = session.scalar(select(IterationRow).where(IterationRow.campaign_id == camp.id, IterationRow.k == k))
    if it is None:
        raise NotFound(f"campaign {campaign_id} has no iteration {k}")
    safe = session.scalar(
        select(func.count())
        .select_from(LabelRow)
        .where(LabelRow.campaign_id == camp.id, LabelRow.iteration == k, LabelRow.safe.is_(True))
    )
    return IterationOut(
        campaign_id=camp.id,
        k=k,
        chunks=ChunkCounts(**chunk_counts(session, camp.id, k)),
        labels=label_count(session, camp.id, k),
        safe=int(safe or 0),
        row=it.row or {},
        finished_at=it.finished_at,
    )


@router.post(
    "/{campaign_id}/cancel",
    response_model=CampaignOut,
    dependencies=[WriteKey],
    responses=responses(404, 409),
    summary="Stop a campaign: no new jobs are queued; queued chunks are skipped",
)
def cancel_campaign(campaign_id: IdPath, session: SessionDep) -> CampaignOut:
    row = get_campaign(session, campaign_id)
    # conditional: of concurrent cancels exactly one moves the campaign, the others get 409
    moved = session.execute(
        update(CampaignRow)
        .where(CampaignRow.id == row.id, CampaignRow.status == CampaignStatus.ACTIVE)
        .values(status=CampaignStatus.CANCELLED, updated_at=utcnow())
    ).rowcount
    session.commit()
    session.refresh(row)
    if not moved:
        raise Conflict(f"campaign {campaign_id} is already {row.status}")
    return campaign_out(session, row)


def _detail(session, row: CampaignRow) -> CampaignDetail:
    its = session.scalars(
        select(IterationRow).where(IterationRow.campaign_id == row.id).order_by(IterationRow.k)
    ).all()
    return CampaignDetail(
        **campaign_out(session, row).model_dump(),
        config=row.config,
        labels=label_count(session, row.id),
        chunks=ChunkCounts(**chunk_counts(session, row.id)),
        iterations=[{"k": it.k, **(it.row or {})} for it in its],
    )

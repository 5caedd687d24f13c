"""/v1/campaigns: create, list, inspect and cancel PRISM campaigns."""

from __future__ import annotations

from fastapi import APIRouter, status
from sqlalchemy import func, select, update
from sqlalchemy.orm import defer

from prism_core.engine.trajectory_key import TrajectoryKey, is_upload_key
from prism_core.errors import InputError
from services.api.bodies import CampaignIn
from services.api.deps import IdPath, IterPath, ReadKey, SessionDep, SettingsDep, WriteKey, served_scenario
from services.api.errors import Conflict, NotFound, responses
from services.api.pagination import PageDep
from services.api.schemas import (
    CampaignDetail,
    CampaignOut,
    ChunkCounts,
    IterationOut,
    Page,
)
from services.api.strict_json import StrictJsonRoute
from services.api.views import campaign_out, campaign_status, get_campaign, require_campaign
from services.campaign_config import build_config
from services.store.counters import TOTAL_COLUMNS, Totals, totals, totals_table
from services.store.models import (
    CampaignRow,
    CampaignStatus,
    CampaignTrajectoryRow,
    IterationRow,
    ScenarioRow,
    TrajectoryRow,
    utcnow,
)
from services.store.repo import scenario_id

router = APIRouter(prefix="/v1/campaigns", tags=["campaigns"], route_class=StrictJsonRoute)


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
        if not is_upload_key(traj.key):
            raise Conflict(f"trajectory {tid} is not an uploaded trajectory")
        uploads.append(traj)
    keys = [TrajectoryKey.parse(t.key) for t in uploads]
    config = build_config(scenario.name, body.settings(), body.seeds, keys)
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
    # campaigns are few (one row per campaign, not per label): counting them stays cheap
    total = int(session.scalar(select(func.count()).select_from(CampaignRow)) or 0)
    rows = session.execute(
        select(CampaignRow, ScenarioRow)
        .join(ScenarioRow, ScenarioRow.id == CampaignRow.scenario_id)
        .options(defer(CampaignRow.config))  # not listed; it may hold 100k seeds
        .order_by(CampaignRow.id)
        .limit(page.limit)
        .offset(page.offset)
    )
    return Page(
        items=[campaign_out(session, r, sc) for r, sc in rows],
        total=total,
        limit=page.limit,
        offset=page.offset,
    )


@router.get("/{campaign_id}", response_model=CampaignDetail, dependencies=[ReadKey], responses=responses(404))
def read_campaign(campaign_id: IdPath, session: SessionDep) -> CampaignDetail:
    return _detail(session, *campaign_status(session, campaign_id))


@router.get(
    "/{campaign_id}/iterations/{k}",
    response_model=IterationOut,
    dependencies=[ReadKey],
    responses=responses(404),
)
def read_iteration(campaign_id: IdPath, k: IterPath, session: SessionDep) -> IterationOut:
    t = totals_table(campaign_id, k)  # counters kept by the writes, joined: one query, no count
    it = session.execute(
        select(IterationRow.row, IterationRow.finished_at, *(t.c[c] for c in TOTAL_COLUMNS))
        .outerjoin(t, t.c.campaign_id == IterationRow.campaign_id)
        .where(IterationRow.campaign_id == campaign_id, IterationRow.iteration == k)
    ).first()
    if it is None:
        require_campaign(session, campaign_id)  # which 404: the campaign's or the iteration's
        raise NotFound(f"campaign {campaign_id} has no iteration {k}")
    counts = Totals.of(it)
    return IterationOut(
        campaign_id=campaign_id,
        k=k,
        chunks=ChunkCounts(**counts.chunks),
        labels=counts.labels,
        safe=counts.safe_labels,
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


def _detail(
    session, row: CampaignRow, scenario: ScenarioRow | None = None, counts: Totals | None = None
) -> CampaignDetail:
    counts = counts or totals(session, row.id)  # counters kept by the writes, not a count
    its = session.execute(
        select(IterationRow.iteration, IterationRow.row)
        .where(IterationRow.campaign_id == row.id)
        .order_by(IterationRow.iteration)
    ).all()
    rows = [{"k": it.iteration, **(it.row or {})} for it in its]
    return CampaignDetail(
        **campaign_out(session, row, scenario).model_dump(),
        config=row.config,
        labels=counts.labels,
        chunks=ChunkCounts(**counts.chunks),
        iterations=rows,
        warnings=list(dict.fromkeys(w for r in rows for w in r.get("warnings") or [])),
    )

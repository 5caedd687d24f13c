"""Row -> response model conversions, kept out of the routers so each router stays short."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from services.api.errors import NotFound
from services.api.schemas import CampaignOut, TrajectoryOut
from services.store.counters import TOTAL_COLUMNS, Totals, totals, totals_table
from services.store.models import CampaignRow, ScenarioRow, TrajectoryRow


def scenario_of(session: Session, scenario_id: int) -> ScenarioRow:
    row = session.get(ScenarioRow, scenario_id)
    assert row is not None  # a foreign key guarantees it
    return row


def trajectory_out(session: Session, row: TrajectoryRow) -> TrajectoryOut:
    sc = scenario_of(session, row.scenario_id)
    return TrajectoryOut(
        id=row.id,
        key=row.key,
        scenario=sc.name,
        scenario_version=sc.version,
        source=row.source,
        seed=row.seed,
        n_states=row.n_states,
        rate_hz=row.rate_hz,
        campaign_id=row.campaign_id,
        created_at=row.created_at,
    )


def campaign_out(session: Session, row: CampaignRow, scenario: ScenarioRow | None = None) -> CampaignOut:
    """``scenario``: the campaign's, when the caller joined it already (lists: no lookup per row)."""
    sc = scenario or scenario_of(session, row.scenario_id)
    return CampaignOut(
        id=row.id,
        name=row.name,
        scenario=sc.name,
        scenario_version=sc.version,
        status=str(row.status),
        current_iteration=row.current_iteration,
        error=row.error,
        created_at=row.created_at,
        updated_at=row.updated_at,
    )


def get_campaign(session: Session, campaign_id: int) -> CampaignRow:
    row = session.get(CampaignRow, campaign_id)
    if row is None:
        raise NotFound(f"campaign {campaign_id} not found")
    return row


def campaign_status(session: Session, campaign_id: int) -> tuple[CampaignRow, ScenarioRow, Totals]:
    """The campaign, its scenario and its counters in one query: the status route is polled, and
    beside busy workers every round trip to the database waits for the CPU twice."""
    t = totals_table(campaign_id)
    found = session.execute(
        select(CampaignRow, ScenarioRow, *(t.c[c] for c in TOTAL_COLUMNS))
        .join(ScenarioRow, ScenarioRow.id == CampaignRow.scenario_id)
        .outerjoin(t, t.c.campaign_id == CampaignRow.id)
        .where(CampaignRow.id == campaign_id)
    ).first()
    if found is None:
        raise NotFound(f"campaign {campaign_id} not found")
    return found[0], found[1], Totals.of(found)


def require_campaign(session: Session, campaign_id: int) -> int:
    """404 unless the campaign exists; reads its id only (not its config)."""
    if session.scalar(select(CampaignRow.id).where(CampaignRow.id == campaign_id)) is None:
        raise NotFound(f"campaign {campaign_id} not found")
    return campaign_id


def label_count(session: Session, campaign_id: int, iteration: int | None = None) -> int:
    """Labels stored for the campaign (or one iteration), from the counters the writes keep."""
    return totals(session, campaign_id, iteration).labels

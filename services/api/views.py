"""Row -> response model conversions and the 404s of missing rows, kept out of the routers so
each router stays short; the SQL is in ``services.store``."""

from __future__ import annotations

from sqlalchemy.orm import Session

from prism_core.learning.curves import member_curves
from services.api.errors import NotFound
from services.api.schemas import CampaignOut, MemberCurve, TrainingCurvesOut, TrajectoryOut
from services.store import campaigns
from services.store.counters import Totals
from services.store.models import CampaignRow, MonitorRow, ScenarioRow, TrajectoryRow
from services.store.monitors import monitor_metrics, monitor_row
from services.store.scenarios import scenario_of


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
    row = campaigns.get_campaign(session, campaign_id)
    if row is None:
        raise NotFound(f"campaign {campaign_id} not found")
    return row


def campaign_status(session: Session, campaign_id: int) -> tuple[CampaignRow, ScenarioRow, Totals]:
    """The campaign, its scenario and its counters (one query)."""
    found = campaigns.campaign_with_totals(session, campaign_id)
    if found is None:
        raise NotFound(f"campaign {campaign_id} not found")
    return found


def require_campaign(session: Session, campaign_id: int) -> int:
    """404 unless the campaign exists; reads its id only (not its config)."""
    if not campaigns.campaign_exists(session, campaign_id):
        raise NotFound(f"campaign {campaign_id} not found")
    return campaign_id


def monitor_of(session: Session, campaign_id: int, iteration: int | None) -> MonitorRow:
    """The campaign's monitor of ``iteration`` (the latest when None), or a 404 naming which."""
    camp = get_campaign(session, campaign_id)
    row = monitor_row(session, camp.id, iteration)
    if row is None:
        raise _no_monitor(campaign_id, iteration)
    return row


def _no_monitor(campaign_id: int, iteration: int | None) -> NotFound:
    which = f"for iteration {iteration}" if iteration is not None else "yet"
    return NotFound(f"campaign {campaign_id} has no monitor {which}")


def training_curves_of(session: Session, campaign_id: int, iteration: int | None) -> TrainingCurvesOut:
    """The per-epoch losses of the campaign's monitor of ``iteration`` (the latest when None), read
    from its metrics alone; the same 404s as ``monitor_of``."""
    found = monitor_metrics(session, campaign_id, iteration)
    if found is None:
        require_campaign(session, campaign_id)  # which 404: the campaign's or the monitor's
        raise _no_monitor(campaign_id, iteration)
    k, metrics = found
    return TrainingCurvesOut(
        campaign_id=campaign_id, iteration=k, members=[MemberCurve(**m) for m in member_curves(metrics)]
    )

"""Scenario rows: one per (name, version), shared by trajectories and campaigns."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from services.store.models import CampaignRow, ScenarioRow
from services.store.sql import dialect_insert


def scenario_id(session: Session, name: str, version: str) -> int:
    """The id of the (name, version) row, created if new; concurrent first callers share one row
    (INSERT ... ON CONFLICT DO NOTHING, then read: the loser of the race reads the winner's)."""
    where = (ScenarioRow.name == name, ScenarioRow.version == version)
    found = session.scalar(select(ScenarioRow.id).where(*where))
    if found is not None:
        return found
    stmt = dialect_insert(session, ScenarioRow.__table__).values(name=name, version=version)
    session.execute(stmt.on_conflict_do_nothing(index_elements=["name", "version"]))
    found = session.scalar(select(ScenarioRow.id).where(*where))
    assert found is not None  # inserted now, or by the transaction that won the race
    return found


def scenario_of(session: Session, scenario_id: int) -> ScenarioRow:
    row = session.get(ScenarioRow, scenario_id)
    assert row is not None  # a foreign key guarantees it
    return row


def campaign_scenario(session: Session, campaign_id: int) -> ScenarioRow:
    """The scenario row of an existing campaign, in one query."""
    row = session.scalar(
        select(ScenarioRow)
        .join(CampaignRow, CampaignRow.scenario_id == ScenarioRow.id)
        .where(CampaignRow.id == campaign_id)
    )
    assert row is not None  # foreign keys guarantee it
    return row

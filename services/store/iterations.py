"""Iteration rows: opened when an iteration's labels are asked for, finished with its Table I row."""

from __future__ import annotations

from typing import Any

from sqlalchemy import Row, func, select
from sqlalchemy.orm import Session

from services.store.counters import TOTAL_COLUMNS, totals_table
from services.store.models import IterationRow


def open_iteration(session: Session, campaign_id: int, k: int) -> None:
    """The (campaign, k) row, created empty if missing."""
    exists = session.scalar(
        select(IterationRow.id).where(IterationRow.campaign_id == campaign_id, IterationRow.iteration == k)
    )
    if exists is None:
        session.add(IterationRow(campaign_id=campaign_id, iteration=k, row={}))
        session.flush()


def trained_iterations(session: Session, campaign_id: int) -> int:
    """How many of the campaign's iterations are finished (trained, their row stored)."""
    n = session.scalar(
        select(func.count())
        .select_from(IterationRow)
        .where(IterationRow.campaign_id == campaign_id, IterationRow.finished_at.is_not(None))
    )
    return int(n or 0)


def iteration_rows(session: Session, campaign_id: int) -> list[dict[str, Any]]:
    """Every iteration's Table I row with its ``k``, in order."""
    its = session.execute(
        select(IterationRow.iteration, IterationRow.row)
        .where(IterationRow.campaign_id == campaign_id)
        .order_by(IterationRow.iteration)
    ).all()
    return [{"k": it.iteration, **(it.row or {})} for it in its]  # the API still answers k


def iteration_with_totals(session: Session, campaign_id: int, k: int) -> Row[Any] | None:
    """Iteration k's row, finish time and counters (the columns of ``Totals``) in one query."""
    t = totals_table(campaign_id, k)  # counters kept by the writes, joined: no count
    return session.execute(
        select(IterationRow.row, IterationRow.finished_at, *(t.c[c] for c in TOTAL_COLUMNS))
        .outerjoin(t, t.c.campaign_id == IterationRow.campaign_id)
        .where(IterationRow.campaign_id == campaign_id, IterationRow.iteration == k)
    ).first()

"""Monitor rows as the API serves them (the campaign store writes them)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.store.models import MonitorRow


def monitor_row(session: Session, campaign_id: int, iteration: int | None = None) -> MonitorRow | None:
    """The campaign's monitor of ``iteration``, or its latest (None: none yet)."""
    q = select(MonitorRow).where(MonitorRow.campaign_id == campaign_id)
    q = (
        q.where(MonitorRow.iteration == iteration)
        if iteration is not None
        else q.order_by(MonitorRow.iteration.desc())
    )
    return session.scalars(q.limit(1)).first()


def latest_monitor_iteration(session: Session, campaign_id: int) -> int | None:
    latest = session.scalar(
        select(func.max(MonitorRow.iteration)).where(MonitorRow.campaign_id == campaign_id)
    )
    return int(latest) if latest is not None else None


def latest_onnx(session: Session, campaign_id: int) -> bytes | None:
    """The ONNX graph of the campaign's latest monitor (None: none yet), without the checkpoint."""
    return session.scalar(
        select(MonitorRow.onnx)
        .where(MonitorRow.campaign_id == campaign_id)
        .order_by(MonitorRow.iteration.desc())
        .limit(1)
    )


def monitor_metrics(
    session: Session, campaign_id: int, iteration: int | None = None
) -> tuple[int, dict[str, Any]] | None:
    """(iteration, metrics) of the campaign's monitor of ``iteration`` or its latest, without reading
    its ONNX graph or checkpoint (None: no such monitor)."""
    q = select(MonitorRow.iteration, MonitorRow.metrics).where(MonitorRow.campaign_id == campaign_id)
    q = (
        q.where(MonitorRow.iteration == iteration)
        if iteration is not None
        else q.order_by(MonitorRow.iteration.desc())
    )
    found = session.execute(q.limit(1)).first()
    return (int(found.iteration), dict(found.metrics or {})) if found is not None else None

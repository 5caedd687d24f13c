"""Replay rows: requested by the API, rendered by a worker job, served from the database."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from services.store.models import ReplayRow, ReplayStatus, utcnow
from services.store.sql import dialect_insert


def replay_of(session: Session, label_id: int) -> ReplayRow | None:
    return session.scalar(select(ReplayRow).where(ReplayRow.label_id == label_id))


def request_replay(session: Session, campaign_id: int, label_id: int) -> tuple[ReplayRow, bool]:
    """The label's replay row, created as ``queued`` if new; returns (row, created).

    Concurrent first requests share one row (INSERT … ON CONFLICT DO NOTHING on the unique
    label_id), so a label is rendered once however many viewers click at the same time.
    """
    found = replay_of(session, label_id)
    if found is not None:
        return found, False
    now = utcnow()
    stmt = dialect_insert(session, ReplayRow.__table__).values(
        label_id=label_id, campaign_id=campaign_id, status=ReplayStatus.QUEUED.value, meta={},
        attempts=0, created_at=now, updated_at=now,
    )
    res = session.execute(stmt.on_conflict_do_nothing(index_elements=["label_id"]))
    row = replay_of(session, label_id)
    assert row is not None  # inserted now, or by the transaction that won the race
    return row, bool(res.rowcount)


def stale(row: ReplayRow, after_s: float) -> bool:
    """A queued or rendering replay untouched for ``after_s``: its job was lost (Redis flushed, a
    worker killed); the API queues it again."""
    if row.status not in (ReplayStatus.QUEUED.value, ReplayStatus.RENDERING.value):
        return False
    return utcnow() - as_aware(row.updated_at) > timedelta(seconds=after_s)


def touch(session: Session, replay_id: int) -> None:
    session.execute(update(ReplayRow).where(ReplayRow.id == replay_id)
                    .values(status=ReplayStatus.QUEUED.value, updated_at=utcnow()))


def claim(session: Session, replay_id: int) -> ReplayRow | None:
    """Mark the replay as rendering (row locked); None if it is gone or already rendered."""
    row = session.get(ReplayRow, replay_id, with_for_update=True)
    if row is None or row.status == ReplayStatus.DONE.value:
        return None
    row.status = ReplayStatus.RENDERING.value
    row.attempts += 1
    row.updated_at = utcnow()
    return row


def finish(session: Session, replay_id: int, video: bytes, content_type: str, meta: dict[str, Any]) -> None:
    session.execute(update(ReplayRow).where(ReplayRow.id == replay_id).values(
        status=ReplayStatus.DONE.value, video=video, content_type=content_type, meta=meta, error=None,
        updated_at=utcnow()))


def fail(session: Session, replay_id: int, error: str) -> None:
    session.execute(update(ReplayRow).where(ReplayRow.id == replay_id).values(
        status=ReplayStatus.FAILED.value, error=error[:4000], updated_at=utcnow()))


def as_aware(ts: datetime) -> datetime:
    """SQLite gives back naive UTC times."""
    return ts if ts.tzinfo else ts.replace(tzinfo=UTC)

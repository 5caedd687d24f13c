"""Chunk rows: units of queued work (nominal seeds or label requests), their status moves and
their counts, each move kept in the campaign's counters in the same transaction."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import Row, func, select, update
from sqlalchemy.orm import Session

from services.store.counters import chunk_moved, lock_chunk, totals
from services.store.models import CampaignRow, CampaignStatus, ChunkKind, ChunkRow, ChunkStatus, utcnow


def new_chunks(
    session: Session, campaign_id: int, iteration: int, kind: ChunkKind, items: Sequence[Any], size: int
) -> list[ChunkRow]:
    chunks = [
        ChunkRow(
            campaign_id=campaign_id,
            iteration=iteration,
            kind=kind,
            items=list(items[i : i + size]),
            status=ChunkStatus.QUEUED,
            queued_at=utcnow(),  # label latency (worker metrics) runs from here
            attempts=0,
        )
        for i in range(0, len(items), size)
    ]
    session.add_all(chunks)
    session.flush()
    chunk_moved(session, campaign_id, iteration, None, ChunkStatus.QUEUED, n=len(chunks))
    return chunks


def chunk_counts(session: Session, campaign_id: int, iteration: int | None = None) -> dict[str, int]:
    """Chunks by status (every status present), from the counters the writes keep."""
    return totals(session, campaign_id, iteration).chunks


def mark_chunk(
    session: Session,
    chunk_id: int,
    status: ChunkStatus,
    error: str | None = None,
    *,
    only_from: ChunkStatus | None = None,
) -> bool:
    """Move a chunk to ``status`` and its campaign's counters with it, from the status it had under
    the row lock (a status read before could be stale: the reconciler may have moved it).

    ``only_from``: move it only if that is still its status (the reconciler acts on what it read);
    returns whether the chunk moved.
    """
    chunk = lock_chunk(session, chunk_id)
    if chunk is None or (only_from is not None and chunk.status is not only_from):
        return False
    now: datetime = utcnow()
    old = chunk.status
    chunk.status = status
    if status is ChunkStatus.STARTED:
        chunk.started_at = now
    elif status in (ChunkStatus.FINISHED, ChunkStatus.FAILED):
        chunk.finished_at = now
    if error is not None:
        chunk.error = error[-2000:]
    session.flush()
    chunk_moved(session, chunk.campaign_id, chunk.iteration, old, status)
    return True


def start_chunk(session: Session, chunk_id: int, worker: str) -> tuple[ChunkRow, CampaignRow] | str:
    """Lock the chunk and move it to 'started' by ``worker`` (host:pid), one more attempt; returns
    it with its campaign, or why it is skipped (gone, already done, its campaign not active)."""
    # locked: the status we move from is the one the counters move from (see store.counters)
    chunk = lock_chunk(session, chunk_id)
    if chunk is None:
        return "no such chunk"
    campaign = session.get(CampaignRow, chunk.campaign_id)
    if chunk.status in (ChunkStatus.FINISHED, ChunkStatus.FAILED):
        return str(chunk.status)
    if campaign is None or campaign.status is not CampaignStatus.ACTIVE:
        return "campaign not active"
    chunk_moved(session, chunk.campaign_id, chunk.iteration, chunk.status, ChunkStatus.STARTED)
    chunk.status = ChunkStatus.STARTED
    chunk.attempts += 1
    chunk.started_at = utcnow()
    chunk.worker = worker
    return chunk, campaign


def failed_chunk_error(session: Session, campaign_id: int) -> str | None:
    """The error of one of the campaign's failed chunks."""
    return session.scalar(
        select(ChunkRow.error).where(
            ChunkRow.campaign_id == campaign_id, ChunkRow.status == ChunkStatus.FAILED
        )
    )


def unfinished_chunks(session: Session) -> Sequence[Row[Any]]:
    """Queued or started chunks of active campaigns, in id order: what should have a live job."""
    return session.execute(
        select(
            ChunkRow.id,
            ChunkRow.campaign_id,
            ChunkRow.iteration,
            ChunkRow.status,
            ChunkRow.rq_job_id,
            ChunkRow.attempts,
            ChunkRow.started_at,
        )
        .join(CampaignRow, CampaignRow.id == ChunkRow.campaign_id)
        .where(
            CampaignRow.status == CampaignStatus.ACTIVE,
            ChunkRow.status.in_([ChunkStatus.QUEUED, ChunkStatus.STARTED]),
        )
        .order_by(ChunkRow.id)
    ).all()


def requeue_chunk(session: Session, chunk: Row[Any], job_id: str, now: datetime) -> bool:
    """Queue ``chunk`` (a row of ``unfinished_chunks``) again under ``job_id``, if it still has the
    status and job it was read with: a conditional UPDATE, so a worker moving it meanwhile wins."""
    job = chunk.rq_job_id
    same_job = ChunkRow.rq_job_id.is_(None) if job is None else ChunkRow.rq_job_id == job
    claimed = session.execute(
        update(ChunkRow)
        .where(ChunkRow.id == chunk.id, ChunkRow.status == chunk.status, same_job)
        .values(status=ChunkStatus.QUEUED, rq_job_id=job_id, queued_at=now)
    ).rowcount
    if claimed:  # the WHERE matched chunk.status, so that is the status the counters leave
        chunk_moved(session, chunk.campaign_id, chunk.iteration, chunk.status, ChunkStatus.QUEUED)
    return bool(claimed)


def last_finished_at(session: Session, campaign_id: int) -> datetime | None:
    """When the campaign's last chunk finished (naive UTC on SQLite)."""
    return session.scalar(select(func.max(ChunkRow.finished_at)).where(ChunkRow.campaign_id == campaign_id))

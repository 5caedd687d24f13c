"""Make SQL and the queue agree: every unfinished chunk of an active campaign has a live job.

SQL is the truth; Redis only carries work. A chunk is re-queued when
- it is 'queued' but RQ has no live job for it (never enqueued, Redis flushed or restarted,
  or RQ gave up after its retries), or
- it is 'started' but its worker's lease expired (worker SIGKILLed or crashed), or it has run
  past the job timeout.
Each re-queue is a conditional UPDATE (so a worker finishing at the same moment wins), then an
enqueue under the new job id; a chunk that keeps failing is marked failed after
``chunk_max_attempts`` starts.
"""

from __future__ import annotations

import logging
import uuid
from dataclasses import dataclass
from datetime import datetime, timedelta

from redis import Redis
from rq.job import JobStatus
from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from services.queueing import enqueue_chunk, lease_key, live_jobs, queue
from services.settings import Settings
from services.store.counters import chunk_moved
from services.store.models import CampaignRow, CampaignStatus, ChunkRow, ChunkStatus, utcnow

log = logging.getLogger("prism.reconciler")


@dataclass
class ReconcileStats:
    enqueued: int = 0
    requeued_lost: int = 0
    failed: int = 0


def _aware(ts: datetime | None) -> datetime | None:
    # SQLite hands back naive datetimes; they were written in UTC
    if ts is None or ts.tzinfo is not None:
        return ts
    from datetime import UTC

    return ts.replace(tzinfo=UTC)


def reconcile(sessions: sessionmaker[Session], redis: Redis, settings: Settings) -> ReconcileStats:
    stats = ReconcileStats()
    with sessions() as session:
        chunks = session.execute(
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
    if not chunks:
        return stats
    live = live_jobs(redis, [c.rq_job_id for c in chunks if c.rq_job_id])
    now = utcnow()
    overdue = timedelta(seconds=settings.job_timeout + 2 * settings.lease_ttl)
    grace = timedelta(seconds=settings.lease_ttl)
    with redis.pipeline(transaction=False) as pipe:
        for c in chunks:
            pipe.exists(lease_key(c.id))
        leased = [bool(x) for x in pipe.execute()]
    q = queue(redis, settings)
    for c, has_lease in zip(chunks, leased, strict=True):
        if c.status is ChunkStatus.QUEUED:
            job = live.get(c.rq_job_id or "")
            if job is not None and not _taken_and_dropped(job, has_lease, now, grace):
                continue
            lost = c.rq_job_id is not None
        else:
            age = now - (_aware(c.started_at) or now)
            if has_lease and age < overdue:
                continue
            if not has_lease and age < grace:  # the worker may not have set its lease yet
                continue
            lost = True
        if c.attempts >= settings.chunk_max_attempts:
            with sessions() as session, session.begin():
                gave_up = session.execute(
                    update(ChunkRow)
                    .where(ChunkRow.id == c.id, ChunkRow.status == c.status)
                    .values(
                        status=ChunkStatus.FAILED,
                        finished_at=now,
                        error=f"gave up after {c.attempts} attempts",
                    )
                ).rowcount
                if gave_up:  # the WHERE matched c.status, so that is the status the counters leave
                    chunk_moved(session, c.campaign_id, c.iteration, c.status, ChunkStatus.FAILED)
            stats.failed += 1
            continue
        job_id = f"chunk-{c.id}-{uuid.uuid4().hex[:8]}"
        with sessions() as session, session.begin():
            claimed = session.execute(
                update(ChunkRow)
                .where(ChunkRow.id == c.id, ChunkRow.status == c.status, _same_job(c.rq_job_id))
                .values(status=ChunkStatus.QUEUED, rq_job_id=job_id, queued_at=now)
            ).rowcount
            if claimed:
                chunk_moved(session, c.campaign_id, c.iteration, c.status, ChunkStatus.QUEUED)
        if not claimed:  # a worker moved it meanwhile; look again next pass
            continue
        enqueue_chunk(q, c.id, settings, job_id=job_id)
        if lost:
            stats.requeued_lost += 1
            log.warning("chunk %d lost (was %s); re-queued as %s", c.id, c.status, job_id)
        else:
            stats.enqueued += 1
    return stats


def _taken_and_dropped(job, has_lease: bool, now: datetime, grace: timedelta) -> bool:
    """RQ says running, yet no worker holds the lease: the worker died before it could start."""
    started = _aware(job.started_at)
    return (
        job.get_status(refresh=False) == JobStatus.STARTED
        and not has_lease
        and started is not None
        and (now - started > grace)
    )


def _same_job(job_id: str | None):
    return ChunkRow.rq_job_id.is_(None) if job_id is None else ChunkRow.rq_job_id == job_id

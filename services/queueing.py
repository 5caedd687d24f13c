"""Putting chunks on the RQ queue: one place decides job id, timeout and retry policy."""

from __future__ import annotations

import uuid

from redis import Redis
from rq import Queue, Retry
from rq.exceptions import NoSuchJobError
from rq.job import Job, JobStatus

from services.settings import Settings

JOB_FUNC = "services.worker.jobs.run_chunk"
LIVE = {JobStatus.QUEUED, JobStatus.STARTED, JobStatus.DEFERRED, JobStatus.SCHEDULED}


REPLAY_FUNC = "services.worker.replay_job.render_replay"


def queue(redis: Redis, settings: Settings) -> Queue:
    return Queue(settings.queue_name, connection=redis)


def replay_queue(redis: Redis, settings: Settings) -> Queue:
    """Replays wait in a queue of their own, which workers take first: someone is watching for it,
    and one replay is a few seconds beside a campaign's minutes of chunks."""
    return Queue(f"{settings.queue_name}-replay", connection=redis)


def enqueue_replay(q: Queue, replay_id: int, settings: Settings) -> str:
    job = q.enqueue_call(
        REPLAY_FUNC, args=(replay_id,), timeout=settings.job_timeout, result_ttl=600, failure_ttl=3600,
        job_id=f"replay-{replay_id}-{uuid.uuid4().hex[:8]}", description=f"prism replay {replay_id}",
    )
    return job.id


def enqueue_chunk(q: Queue, chunk_id: int, settings: Settings, job_id: str) -> str:
    """Enqueue a job that takes only the chunk id, under ``job_id``: the caller records that id on the
    chunk row before enqueueing (a fresh one per (re-)queue), so it must choose it."""
    job = q.enqueue_call(
        JOB_FUNC,
        args=(chunk_id,),
        timeout=settings.job_timeout,
        result_ttl=600,
        failure_ttl=3600,
        job_id=job_id,
        retry=Retry(max=settings.job_retries) if settings.job_retries else None,
        description=f"prism chunk {chunk_id}",
    )
    return job.id


def live_jobs(redis: Redis, job_ids: list[str]) -> dict[str, Job]:
    """The jobs among ``job_ids`` that RQ still holds as queued / running / waiting to retry."""
    if not job_ids:
        return {}
    try:
        jobs = Job.fetch_many(job_ids, connection=redis)
    except NoSuchJobError:
        # one hash Redis half-lost: after a restart a worker still running the job writes its
        # heartbeat into a fresh hash that holds nothing else. Such a job is no live job (its chunk
        # is re-queued), and the others must still be read, so fetch them one by one.
        jobs = [_job_or_none(redis, job_id) for job_id in job_ids]
    return {j.id: j for j in jobs if j is not None and j.get_status(refresh=False) in LIVE}


def _job_or_none(redis: Redis, job_id: str) -> Job | None:
    try:
        return Job.fetch(job_id, connection=redis)
    except NoSuchJobError:  # absent, or a hash without the job's fields
        return None


def lease_key(chunk_id: int) -> str:
    return f"prism:lease:chunk:{chunk_id}"

"""A job RQ handed to a worker that died before starting it: the job still looks queued, but no
queue holds it any more. The reconciler must re-queue its chunk within the lease (not leave it
``queued`` for ever), and must not take a job a live worker is about to start for a dead one.

On real Redis and SQL: the test takes the job off the queue itself, exactly as a worker's BLPOP
does, and never starts it (the worker died). tests/services/test_stranded_worker.py does the same
with real worker processes killed at that moment."""

from __future__ import annotations

import time
from datetime import UTC, datetime, timedelta

import pytest
from fastapi.testclient import TestClient
from rq.exceptions import NoSuchJobError
from rq.job import Job, JobStatus
from sqlalchemy import select
from svc_helpers import SMALL, auth, make_settings

from services.api.app import create_app
from services.queueing import lease_key, queue
from services.redis_client import redis_client
from services.store.chunks import start_chunk
from services.store.db import make_engine, session_factory
from services.store.models import ChunkRow, ChunkStatus
from services.trainer.driver import Planners
from services.trainer.loop import run_pass
from services.trainer.reconciler import reconcile

pytestmark = pytest.mark.services
LEASE = 1.0


@pytest.fixture
def env(db_url, redis_url, tmp_path):
    settings = make_settings(db_url, redis_url, tmp_path, chunk_size=4, lease_ttl=LEASE)
    with TestClient(create_app(settings)) as c:
        r = c.post("/v1/campaigns", headers=auth(), json={"scenario": "block_brake", "config": SMALL})
        assert r.status_code == 201, r.text
    engine = make_engine(db_url)
    sessions = session_factory(engine)
    redis = redis_client(settings)
    run_pass(sessions, redis, settings, Planners())  # the first nominal chunks, each with its job
    yield settings, sessions, redis
    queue(redis, settings).delete(delete_jobs=True)
    redis.close()
    engine.dispose()


def _chunk_of(sessions, job_id: str) -> ChunkRow | None:
    with sessions() as s:
        return s.scalars(select(ChunkRow).where(ChunkRow.rq_job_id == job_id)).one_or_none()


def _take_like_a_worker(redis, settings) -> str:
    """What RQ's dequeue does for a worker (BLPOP of the next id); the job stays 'queued'."""
    raw = redis.lpop(queue(redis, settings).key)
    assert raw is not None
    job_id = raw.decode()
    assert Job.fetch(job_id, connection=redis).get_status() == JobStatus.QUEUED
    return job_id


def test_a_job_handed_out_and_never_started_is_requeued_within_the_lease(env):
    settings, sessions, redis = env
    job_id = _take_like_a_worker(redis, settings)
    chunk = _chunk_of(sessions, job_id)
    assert chunk is not None and chunk.status is ChunkStatus.QUEUED

    first = reconcile(sessions, redis, settings)  # seen handed out: it may start any moment
    assert first.requeued_lost == 0 and _chunk_of(sessions, job_id) is not None

    time.sleep(LEASE + 0.3)  # a live worker would have started it by now
    second = reconcile(sessions, redis, settings)
    assert second.requeued_lost == 1
    with sessions() as s:
        again = s.get(ChunkRow, chunk.id)
        assert again.status is ChunkStatus.QUEUED and again.rq_job_id not in (None, job_id)
        new_job = again.rq_job_id
    assert new_job in queue(redis, settings).job_ids  # on the queue, for any worker to take
    with pytest.raises(NoSuchJobError):  # the dead one is gone: RQ cannot resurrect it later
        Job.fetch(job_id, connection=redis)
    assert not redis.keys(f"*{job_id}*")  # nor anything kept about it

    third = reconcile(sessions, redis, settings)  # nothing else is touched
    assert (third.enqueued, third.requeued_lost) == (0, 0)


def test_a_job_a_worker_starts_the_next_moment_is_left_alone(env):
    settings, sessions, redis = env
    job_id = _take_like_a_worker(redis, settings)
    reconcile(sessions, redis, settings)  # seen while handed out ...
    job = Job.fetch(job_id, connection=redis)
    job.set_status(JobStatus.STARTED)  # ... then the worker marks it started, as RQ does
    time.sleep(LEASE + 0.3)
    chunk = _chunk_of(sessions, job_id)
    with sessions() as s, s.begin():  # and the job has claimed its chunk and holds the lease
        assert not isinstance(start_chunk(s, chunk.id, "host:1"), str)
    redis.set(lease_key(chunk.id), "1", px=5000)
    assert reconcile(sessions, redis, settings).requeued_lost == 0
    assert _chunk_of(sessions, job_id) is not None


def test_a_retried_job_handed_out_again_gets_a_fresh_grace(env):
    """RQ re-queues a retried job under the same id: an old sighting of it must not count."""
    from services.queueing import handed_key, stranded

    settings, _sessions, redis = env
    job_id = _take_like_a_worker(redis, settings)
    stale = time.time() - 3600
    job = Job.fetch(job_id, connection=redis)
    redis.set(handed_key(job_id), f"an-earlier-enqueue {stale}")
    now = datetime.now(UTC)
    assert stranded(redis, [job], [queue(redis, settings)], timedelta(seconds=LEASE), now) == set()
    later = now + timedelta(seconds=LEASE + 0.1)
    assert stranded(redis, [job], [queue(redis, settings)], timedelta(seconds=LEASE), later) == {job_id}

"""Which jobs RQ still holds: a job hash Redis half-lost is not live, and hides no other job."""

from __future__ import annotations

import uuid

import pytest
import redis as redis_lib
from rq import Queue

from services.queueing import live_jobs

pytestmark = pytest.mark.services


def _noop() -> None:  # never run: the jobs only sit in the queue
    return None


def test_a_half_lost_job_hash_is_not_live_and_the_rest_are_read(redis_url: str) -> None:
    r = redis_lib.Redis.from_url(redis_url)
    q = Queue(f"live-{uuid.uuid4().hex[:8]}", connection=r)
    queued = q.enqueue(_noop, job_id=f"ok-{uuid.uuid4().hex[:8]}")
    half = f"half-{uuid.uuid4().hex[:8]}"
    # what a worker's heartbeat leaves after Redis restarted empty under a running job
    r.hset(f"rq:job:{half}", "last_heartbeat", "2026-12-16T21:20:08.424574Z")
    try:
        got = live_jobs(r, [queued.id, half, "never-existed"])
        assert set(got) == {queued.id}
        assert live_jobs(r, [half]) == {}
    finally:
        r.delete(f"rq:job:{half}")
        queued.delete()
        q.delete()
        r.close()

"""When a replay is queued again (services/replay_recovery.py), on real Redis: never while its
worker holds the lease or its job waits on the queue; within the lease once either is lost; a
transient failure after its wait, a failure for good never."""

from __future__ import annotations

import uuid
from datetime import timedelta

import pytest
import redis as redis_lib
from rq import Queue

from services.queueing import enqueue_replay, replay_job_id, replay_lease_key, replay_queue
from services.replay_recovery import AUTO_RETRIES, Seen, decide, retry_delay
from services.settings import Settings
from services.store.models import ReplayStatus, utcnow

pytestmark = pytest.mark.services
GRACE = 2.0


@pytest.fixture
def env(redis_url, tmp_path):
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'unused.db'}",
        redis_url=redis_url,
        data_dir=tmp_path,
        api_keys="k" * 16 + ":read",
        queue_name=f"recovery-{uuid.uuid4().hex[:8]}",
        lease_ttl=GRACE,
    )
    r = redis_lib.Redis.from_url(redis_url)
    yield settings, r
    replay_queue(r, settings).delete(delete_jobs=True)
    r.close()


def _seen(status: str, age_s: float, attempts: int = 1, **meta) -> Seen:
    return Seen(7, status, attempts, utcnow() - timedelta(seconds=age_s), None, meta)


def test_a_rendering_replay_is_requeued_once_its_lease_lapses(env):
    settings, r = env
    now = utcnow()
    r.set(replay_lease_key(7), "1", px=5000)
    assert not decide(r, settings, _seen(ReplayStatus.RENDERING.value, 30), now).requeue  # still held
    r.delete(replay_lease_key(7))  # its worker was killed: the lease lapsed
    assert not decide(r, settings, _seen(ReplayStatus.RENDERING.value, 0.5), now).requeue  # just claimed
    assert decide(r, settings, _seen(ReplayStatus.RENDERING.value, GRACE + 0.5), now).requeue


def test_a_queued_replay_is_requeued_when_its_job_is_lost_or_dropped(env):
    settings, r = env
    q: Queue = replay_queue(r, settings)
    job = enqueue_replay(q, 7, settings, replay_job_id(1))
    now = utcnow()
    waiting = _seen(ReplayStatus.QUEUED.value, 60, job=job)
    assert not decide(r, settings, waiting, now).requeue  # on the queue: a worker will take it
    assert r.lpop(q.key).decode() == job  # a worker took it, then died before starting it
    assert not decide(r, settings, waiting, now).requeue  # first seen so: it may start any moment
    later = decide(r, settings, waiting, now + timedelta(seconds=GRACE + 0.5))
    assert later.requeue and later.dead_job is not None and later.dead_job.id == job
    gone = _seen(ReplayStatus.QUEUED.value, 60, job="replay-label-1-neverthere")
    assert decide(r, settings, gone, now).requeue  # Redis lost it
    assert not decide(r, settings, _seen(ReplayStatus.QUEUED.value, 0.2, job="x"), now).requeue  # just made


def test_transient_failures_wait_then_retry_and_failures_for_good_never(env):
    settings, r = env
    now = utcnow()
    first = _seen(ReplayStatus.FAILED.value, 0.1, attempts=1, transient=True)
    assert not decide(r, settings, first, now).requeue and not first.gave_up
    waited = _seen(ReplayStatus.FAILED.value, retry_delay(1) + 0.1, attempts=1, transient=True)
    d = decide(r, settings, waited, now)
    assert d.requeue and not d.fresh
    spent = _seen(
        ReplayStatus.FAILED.value, retry_delay(AUTO_RETRIES) + 0.1, attempts=AUTO_RETRIES, transient=True
    )
    d = decide(r, settings, spent, now)
    assert spent.gave_up and d.requeue and d.fresh  # asked again after being told to: starts over
    assert retry_delay(1) < retry_delay(2) < retry_delay(AUTO_RETRIES)
    for_good = _seen(ReplayStatus.FAILED.value, 10_000, attempts=1)
    assert not decide(r, settings, for_good, now).requeue
    assert not decide(r, settings, _seen(ReplayStatus.DONE.value, 10_000), now).requeue


def test_a_worker_failure_recorded_by_an_older_worker_is_retried_and_never_shown(env):
    settings, r = env
    legacy = Seen(
        7,
        ReplayStatus.FAILED.value,
        1,
        utcnow() - timedelta(hours=1),
        "internal error (OSError: [Errno 32] Broken pipe\n\nFFMPEG COMMAND:\n/usr/bin/ffmpeg -y /tmp/x.mp4)",
        {},
    )
    assert legacy.transient and "ffmpeg" not in legacy.reason.lower() and "/" not in legacy.reason
    assert decide(r, settings, legacy, utcnow()).requeue  # once space is back, it renders

"""A running worker commits chunk k in the background while chunk k+1 labels: one commit outstanding,
every chunk finished only with its labels, a failed commit puts its own chunk back (real SQL + Redis)."""

from __future__ import annotations

import threading
import time

import pytest
from redis import Redis
from sqlalchemy import func, select
from svc_helpers import SMALL, auth, make_settings

from services.queueing import lease_key, queue
from services.store.db import make_engine, session_factory
from services.store.models import ChunkKind, ChunkRow, ChunkStatus, LabelRow
from services.trainer.driver import Planners
from services.trainer.loop import run_pass
from services.worker import jobs
from services.worker.context import configure
from services.worker.jobs import run_chunk
from services.worker.writer import BackgroundCommits

pytestmark = pytest.mark.services


def test_one_commit_is_outstanding_and_a_failure_is_raised_to_whoever_drains():
    commits = BackgroundCommits()
    release = threading.Event()
    log: list[str] = []

    def first() -> dict:
        release.wait(5)
        log.append("first done")
        return {}

    def second() -> dict:
        log.append("second started")
        raise RuntimeError("disk full")

    try:
        assert commits.submit(first) is None  # runs in the background
        threading.Timer(0.2, release.set).start()
        commits.submit(second)  # waits for the first to end before handing the second over
        assert log[0] == "first done"
        with pytest.raises(RuntimeError, match="disk full"):
            commits.drain()
        commits.drain()  # nothing outstanding any more
        # a previous commit's failure is its chunk's: the next submit does not raise it
        commits.submit(second)
        commits.submit(first)
        commits.drain()
    finally:
        release.set()
        commits.close()


@pytest.fixture
def label_chunks(db_url, redis_url, tmp_path):
    from fastapi.testclient import TestClient

    from services.api.app import create_app

    settings = make_settings(db_url, redis_url, tmp_path, chunk_size=10)
    with TestClient(create_app(settings)) as c:
        c.post("/v1/campaigns", headers=auth(), json={"scenario": "block_brake", "config": SMALL})
    engine = make_engine(db_url)
    sessions = session_factory(engine)
    redis = Redis.from_url(redis_url)
    configure(settings)  # inline: the nominal runs are stored before planning goes on
    planners = Planners()
    run_pass(sessions, redis, settings, planners)
    for c in _chunks(sessions, ChunkKind.NOMINAL):
        run_chunk(c.id)
    run_pass(sessions, redis, settings, planners)
    queue(redis, settings).empty()  # the jobs run here, not on a worker
    commits = BackgroundCommits()
    configure(settings, commits)
    yield sessions, redis, commits, _chunks(sessions, ChunkKind.LABEL)
    commits.close()
    configure(settings)
    queue(redis, settings).delete(delete_jobs=True)
    redis.close()
    engine.dispose()


def _chunks(sessions, kind: ChunkKind) -> list[ChunkRow]:
    with sessions() as s:
        return list(s.scalars(select(ChunkRow).where(ChunkRow.kind == kind).order_by(ChunkRow.id)))


def _stored(sessions, chunk_id: int) -> tuple[ChunkStatus, int, str | None]:
    with sessions() as s:
        row = s.get(ChunkRow, chunk_id)
        n = s.scalar(select(func.count()).select_from(LabelRow).where(LabelRow.chunk_id == chunk_id))
        return row.status, int(n or 0), row.error


def test_background_commits_store_every_chunk_with_its_labels(label_chunks, monkeypatch):
    sessions, redis, commits, chunks = label_chunks
    assert len(chunks) >= 2
    a, b = chunks[:2]
    real_write = jobs.insert_labels
    writing = threading.Event()
    go_on = threading.Event()

    def slow_insert(*args, **kwargs):
        writing.set()
        go_on.wait(10)
        return real_write(*args, **kwargs)

    monkeypatch.setattr(jobs, "insert_labels", slow_insert)
    assert run_chunk(a.id) == {"chunk": a.id, "committing": True}
    assert writing.wait(10)
    # a's transaction is open: not finished, no label visible, its lease still held
    assert _stored(sessions, a.id)[:2] == (ChunkStatus.STARTED, 0)
    assert redis.exists(lease_key(a.id))
    threading.Timer(0.3, go_on.set).start()
    t0 = time.monotonic()
    run_chunk(b.id)  # labels b while a commits, then waits for a before handing b over
    assert _stored(sessions, a.id)[:2] == (ChunkStatus.FINISHED, len(a.items))
    commits.drain()
    assert time.monotonic() - t0 >= 0.25
    assert _stored(sessions, b.id)[:2] == (ChunkStatus.FINISHED, len(b.items))
    assert not redis.exists(lease_key(a.id)) and not redis.exists(lease_key(b.id))


def test_a_failed_background_commit_puts_its_chunk_back(label_chunks, monkeypatch):
    sessions, redis, commits, chunks = label_chunks
    a, b = chunks[:2]
    real_write = jobs.insert_labels

    def failing_once(session, campaign_id, iteration, chunk_id, pairs):
        if chunk_id == a.id:
            raise RuntimeError("connection reset while writing")
        return real_write(session, campaign_id, iteration, chunk_id, pairs)

    monkeypatch.setattr(jobs, "insert_labels", failing_once)
    run_chunk(a.id)
    run_chunk(b.id)  # a's failure is a's: b runs and commits
    commits.drain()
    status, n, error = _stored(sessions, a.id)
    assert (status, n) == (ChunkStatus.QUEUED, 0) and "connection reset while writing" in error
    assert _stored(sessions, b.id)[:2] == (ChunkStatus.FINISHED, len(b.items))
    assert not redis.exists(lease_key(a.id))
    monkeypatch.setattr(jobs, "insert_labels", real_write)
    run_chunk(a.id)  # the retry the reconciler would queue
    commits.drain()
    assert _stored(sessions, a.id)[:2] == (ChunkStatus.FINISHED, len(a.items))

"""Worker jobs on real SQL + Redis: a chunk run twice adds its labels once; labels are reproducible;
the reconciler enqueues what has no live job and re-queues what Redis lost; a worker whose Redis
fails under rq goes on taking jobs."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from redis.exceptions import ConnectionError as RedisConnectionError
from rq.job import Job, JobStatus
from sqlalchemy import func, select, update
from svc_helpers import SMALL, auth, make_settings

from prism_core.campaign.config import draw_for
from prism_core.engine.labeling import label_states
from prism_core.scenarios import get_scenario
from services.api.app import create_app
from services.campaign_config import load_config
from services.queueing import enqueue_chunk, queue
from services.redis_client import redis_client
from services.store.blobs import rows_from_bytes
from services.store.db import make_engine, session_factory
from services.store.models import CampaignRow, ChunkKind, ChunkRow, ChunkStatus, LabelRow, TriggerStateRow
from services.trainer.driver import Planners
from services.trainer.loop import run_pass
from services.trainer.reconciler import reconcile
from services.worker.context import configure
from services.worker.jobs import run_chunk
from services.worker.runner import PrismWorker, run_worker

pytestmark = pytest.mark.services


@pytest.fixture
def env(db_url, redis_url, tmp_path):
    settings = make_settings(db_url, redis_url, tmp_path, chunk_size=10)
    with TestClient(create_app(settings)) as c:
        cid = c.post(
            "/v1/campaigns", headers=auth(), json={"scenario": "block_brake", "config": SMALL}
        ).json()["id"]
    engine = make_engine(db_url)
    sessions = session_factory(engine)
    redis = redis_client(settings)
    configure(settings)
    yield settings, sessions, redis, cid
    queue(redis, settings).delete(delete_jobs=True)
    redis.close()
    engine.dispose()


def _chunks(sessions, kind: ChunkKind) -> list[ChunkRow]:
    with sessions() as s:
        return list(s.scalars(select(ChunkRow).where(ChunkRow.kind == kind).order_by(ChunkRow.id)))


def _to_label_chunks(settings, sessions, redis) -> None:
    """Drive the trainer past the nominal runs (executing them directly) to the first label chunks."""
    planners = Planners()
    run_pass(sessions, redis, settings, planners)
    for c in _chunks(sessions, ChunkKind.NOMINAL):
        assert run_chunk(c.id)["added"] == 1
    queue(redis, settings).empty()  # their jobs were run here instead of by a worker
    run_pass(sessions, redis, settings, planners)
    assert _chunks(sessions, ChunkKind.LABEL)


def test_a_chunk_run_twice_stores_its_labels_once(env):
    settings, sessions, redis, _cid = env
    _to_label_chunks(settings, sessions, redis)
    chunk = _chunks(sessions, ChunkKind.LABEL)[0]
    first = run_chunk(chunk.id)
    assert first["added"] == len(chunk.items)
    with sessions() as s, s.begin():  # as if the job were delivered again (a retry after a lost ack)
        s.execute(update(ChunkRow).where(ChunkRow.id == chunk.id).values(status=ChunkStatus.QUEUED))
    assert run_chunk(chunk.id)["added"] == 0
    with sessions() as s:
        n = s.scalar(select(func.count()).select_from(LabelRow).where(LabelRow.chunk_id == chunk.id))
        row = s.get(ChunkRow, chunk.id)
    assert n == len(chunk.items) and row.status is ChunkStatus.FINISHED and row.attempts == 2
    assert run_chunk(chunk.id) == {"chunk": chunk.id, "skipped": "finished"}


def test_stored_labels_are_reproduced_by_the_engine(env):
    settings, sessions, redis, cid = env
    _to_label_chunks(settings, sessions, redis)
    chunk = _chunks(sessions, ChunkKind.LABEL)[0]
    run_chunk(chunk.id)
    with sessions() as s:
        rows = s.execute(
            select(LabelRow, TriggerStateRow).join(TriggerStateRow).where(LabelRow.chunk_id == chunk.id)
        ).all()
        cfg = load_config(s.get(CampaignRow, cid).config)
    from prism_core.campaign.keys import LabelKey
    from prism_core.engine.trajectory_key import TrajectoryKey

    sc = get_scenario("block_brake")
    again = label_states(
        sc,
        rows_from_bytes([st.physics for _, st in rows]),
        rows_from_bytes([st.controller for _, st in rows]),
        [draw_for(cfg, LabelKey(TrajectoryKey.sim(0), st.state_index, lab.dr_seed)) for lab, st in rows],
    )
    assert [(lab.safe, lab.reason, lab.steps) for lab, _ in rows] == [
        (a.safe, str(a.reason), a.steps) for a in again
    ]


def test_reconciler_enqueues_and_recovers_a_flushed_queue(env):
    settings, sessions, redis, _cid = env
    _to_label_chunks(settings, sessions, redis)
    q = queue(redis, settings)
    n = len(_chunks(sessions, ChunkKind.LABEL))
    assert q.count == n  # run_pass reconciled: every new chunk has a job
    again = reconcile(sessions, redis, settings)
    assert (again.enqueued, again.requeued_lost) == (0, 0) and q.count == n
    q.delete(delete_jobs=True)  # Redis loses everything
    lost = reconcile(sessions, redis, settings)
    assert lost.requeued_lost == n and queue(redis, settings).count == n


def test_a_worker_whose_redis_fails_after_a_job_takes_the_next(env, monkeypatch):
    """As in the field: Redis went away while rq recorded a job's outcome and was back by the time
    rq tore the worker down, so rq's work loop just returned ("found an unhandled exception,
    quitting...") and the process took no job again."""
    settings, _sessions, redis, _cid = env
    q = queue(redis, settings)
    # no such chunks: quick
    first, second = (enqueue_chunk(q, 10**9 + i, settings, f"chunk-{10**9 + i}-t") for i in range(2))
    real = PrismWorker.execute_job
    failed: list[str] = []

    def execute_job(self, job, queue):
        real(self, job, queue)
        if not failed:
            failed.append(job.id)
            raise RedisConnectionError("Error 111 connecting to redis. Connection refused.")

    monkeypatch.setattr(PrismWorker, "execute_job", execute_job)
    run_worker(settings, scenarios=[], burst=True)  # returns once the queue is empty
    assert failed == [first]
    assert Job.fetch(second, connection=redis).get_status() == JobStatus.FINISHED
    assert q.count == 0

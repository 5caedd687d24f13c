"""The stranded chunk, reproduced with real processes: a `prism worker` is SIGKILLed at the moment
RQ has handed it a job and before the job starts (tests/services/faulty_worker.py stops it
exactly there, so the kill lands in that window every time). Its job still looks queued and is
in no queue; on the code before this test, its chunk stayed ``queued`` for good (nothing in RQ or
the reconciler ever took it up again). Now the trainer's reconciler re-queues it within the lease,
a second worker labels it, and the campaign completes with every label stored once."""

from __future__ import annotations

import time

import pytest
import redis as redis_lib
from fastapi.testclient import TestClient
from rq import Queue
from rq.job import Job, JobStatus
from sqlalchemy import func, select
from svc_helpers import SMALL, auth, make_settings
from svc_procs import FaultyWorker, Proc, service_env, wait_until

from services.api.app import create_app
from services.store.db import make_engine, session_factory
from services.store.models import CampaignRow, ChunkKind, ChunkRow, ChunkStatus, LabelRow

pytestmark = [pytest.mark.services, pytest.mark.slow]  # real processes: ~40 s each
LEASE_TTL = 2.0
JOB_TIMEOUT = 60  # what the issue measured with: the chunk stayed queued > 8 minutes


def _chunk_by_job(sessions, job_id: str) -> ChunkRow | None:
    with sessions() as s:
        return s.scalars(select(ChunkRow).where(ChunkRow.rq_job_id == job_id)).one_or_none()


@pytest.mark.parametrize("moment", ["dequeued", "prepared"])
def test_a_worker_killed_between_dequeue_and_start_strands_no_chunk(pg_empty, redis_url, tmp_path, moment):
    env = service_env(
        pg_empty, redis_url, tmp_path, PRISM_LEASE_TTL=str(LEASE_TTL), PRISM_JOB_TIMEOUT=str(JOB_TIMEOUT)
    )
    with TestClient(create_app(make_settings(pg_empty, redis_url, tmp_path / "api"))) as c:
        r = c.post("/v1/campaigns", headers=auth(), json={"scenario": "block_brake", "config": SMALL})
    assert r.status_code == 201, r.text
    cid = r.json()["id"]
    engine = make_engine(pg_empty)
    sessions = session_factory(engine)
    red = redis_lib.Redis.from_url(redis_url)
    victim = FaultyWorker(env, tmp_path / "victim.log", PRISM_TEST_STALL=moment)
    trainer = Proc(["trainer"], env, tmp_path / "trainer.log")
    rescuer = None
    try:
        job_id = wait_until(victim.handed, "RQ to hand the stalling worker a job", limit=120)
        victim.kill()
        killed = time.monotonic()

        # the stranded state: RQ says queued, no queue holds it, SQL says queued
        assert Job.fetch(job_id, connection=red).get_status() == JobStatus.QUEUED
        assert job_id not in Queue(env["PRISM_QUEUE_NAME"], connection=red).job_ids
        chunk = _chunk_by_job(sessions, job_id)
        assert chunk is not None and chunk.status is ChunkStatus.QUEUED

        rescuer = Proc(["worker"], env, tmp_path / "rescuer.log")
        # bounded well below the job timeout: the lease, not job_timeout + lease, is what it takes
        wait_until(
            lambda: _chunk_by_job(sessions, job_id) is None,
            f"chunk {chunk.id} to be re-queued under a new job",
            limit=JOB_TIMEOUT / 2,
            every=0.1,
        )
        print(f"\n[{moment}] chunk {chunk.id} re-queued {time.monotonic() - killed:.1f} s after the kill")

        def done() -> bool:
            with sessions() as s:
                return str(s.get(CampaignRow, cid).status) != "active"

        wait_until(done, "the campaign to finish", limit=240)
        with sessions() as s:
            assert str(s.get(CampaignRow, cid).status) == "done"
            chunks = list(s.scalars(select(ChunkRow).where(ChunkRow.campaign_id == cid)))
            assert all(c.status is ChunkStatus.FINISHED for c in chunks)
            requested = {tuple(i) for c in chunks if c.kind is ChunkKind.LABEL for i in c.items}
            stored = s.scalar(select(func.count()).select_from(LabelRow).where(LabelRow.campaign_id == cid))
            assert stored == len(requested)  # none lost, none twice
            again = s.get(ChunkRow, chunk.id)
            assert again.attempts == 1  # the dead worker never started it: one run, by the rescuer
    finally:
        for p in (trainer, rescuer):
            if p is not None:
                p.stop()
        victim.kill()
        red.close()
        engine.dispose()

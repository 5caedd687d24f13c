"""Faults: a worker SIGKILLed mid-chunk, the trainer restarted mid-campaign, Redis restarted or
away for a while (mid-chunk or while the worker is idle). Each time the campaign still completes,
and every requested label is stored once."""

from __future__ import annotations

import shutil
import subprocess
import time

import pytest
import redis as redis_lib
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from svc_helpers import SMALL, auth, make_settings
from svc_procs import Proc, free_port, service_env, wait_until

from services.api.app import create_app
from services.queueing import lease_key
from services.store.db import make_engine, session_factory
from services.store.models import CampaignRow, ChunkKind, ChunkRow, ChunkStatus, IterationRow, LabelRow
from services.worker.runner import REDIS_RETRY_SECONDS

pytestmark = [pytest.mark.services, pytest.mark.slow]  # real processes killed and restarted: ~50 s each

# every state of every trajectory: enough rollouts that a chunk runs long enough to be killed in
DENSE = {**SMALL, "val_stride": 1, "test_stride": 1, "init_stride": 1}


def _create(db_url: str, redis_url: str, tmp_path, config: dict) -> int:
    with TestClient(create_app(make_settings(db_url, redis_url, tmp_path / "api"))) as c:
        r = c.post("/v1/campaigns", headers=auth(), json={"scenario": "block_brake", "config": config})
    assert r.status_code == 201, r.text
    return r.json()["id"]


class Db:
    def __init__(self, url: str) -> None:
        self.engine = make_engine(url)
        self.sessions = session_factory(self.engine)

    def status(self, cid: int) -> str:
        with self.sessions() as s:
            return str(s.get(CampaignRow, cid).status)

    def chunks(self, cid: int) -> list[ChunkRow]:
        with self.sessions() as s:
            return list(s.scalars(select(ChunkRow).where(ChunkRow.campaign_id == cid).order_by(ChunkRow.id)))

    def count(self, model, *where) -> int:
        with self.sessions() as s:
            return int(s.scalar(select(func.count()).select_from(model).where(*where)) or 0)

    def close(self) -> None:
        self.engine.dispose()


def _assert_complete_and_exact(db: Db, cid: int) -> None:
    assert db.status(cid) == "done"
    chunks = db.chunks(cid)
    assert all(c.status is ChunkStatus.FINISHED for c in chunks)
    requested = {tuple(item) for c in chunks if c.kind is ChunkKind.LABEL for item in c.items}
    stored = db.count(LabelRow, LabelRow.campaign_id == cid)
    assert stored == len(requested)  # none lost, none twice (the unique key forbids a second)
    assert db.count(IterationRow, IterationRow.campaign_id == cid, IterationRow.finished_at.is_not(None)) == 2


def _running_label_chunk(db: Db, r: redis_lib.Redis, cid: int) -> ChunkRow | None:
    """A label chunk a worker is running right now (started, and its lease is held)."""
    for c in db.chunks(cid):
        if c.kind is ChunkKind.LABEL and c.status is ChunkStatus.STARTED and r.exists(lease_key(c.id)):
            return c
    return None


@pytest.fixture
def db(pg_empty):
    d = Db(pg_empty)
    yield d
    d.close()


def test_worker_sigkilled_mid_chunk_is_retried(pg_empty, redis_url, tmp_path, db):
    env = service_env(pg_empty, redis_url, tmp_path, PRISM_CHUNK_SIZE="400")
    cid = _create(pg_empty, redis_url, tmp_path, DENSE)
    r = redis_lib.Redis.from_url(redis_url)
    trainer = Proc(["trainer"], env, tmp_path / "trainer.log")
    victim = Proc(["worker"], env, tmp_path / "victim.log")
    rescuer = None
    try:
        doomed = wait_until(lambda: _running_label_chunk(db, r, cid), "a label chunk to start", every=0.02)
        victim.kill()
        after = next(c for c in db.chunks(cid) if c.id == doomed.id)
        assert after.status is ChunkStatus.STARTED, "the chunk finished before the kill landed"
        rescuer = Proc(["worker"], env, tmp_path / "rescuer.log")
        wait_until(lambda: db.status(cid) != "active", "the campaign to finish", limit=240)
        _assert_complete_and_exact(db, cid)
        retried = next(c for c in db.chunks(cid) if c.id == doomed.id)
        assert retried.attempts >= 2 and retried.worker != after.worker
    finally:
        for p in (trainer, victim, rescuer):
            if p is not None:
                p.stop()
        r.close()


def test_trainer_restarted_mid_campaign_resumes(pg_empty, redis_url, tmp_path, db):
    env = service_env(pg_empty, redis_url, tmp_path)
    cid = _create(pg_empty, redis_url, tmp_path, SMALL)
    worker = Proc(["worker"], env, tmp_path / "worker.log")
    first = Proc(["trainer"], env, tmp_path / "trainer1.log")
    second = None
    try:
        # kill it once iteration 0 is trained but the campaign is not done
        wait_until(
            lambda: db.count(
                IterationRow, IterationRow.campaign_id == cid, IterationRow.finished_at.is_not(None)
            ),
            "iteration 0 to be trained",
        )
        first.kill()
        assert db.status(cid) == "active"
        chunks_before = len(db.chunks(cid))
        second = Proc(["trainer"], env, tmp_path / "trainer2.log")
        wait_until(lambda: db.status(cid) != "active", "the campaign to finish", limit=240)
        _assert_complete_and_exact(db, cid)
        assert len(db.chunks(cid)) >= chunks_before
    finally:
        for p in (worker, first, second):
            if p is not None:
                p.stop()


@pytest.fixture
def private_redis(tmp_path):
    """A redis-server of our own (never the shared one), so the test may kill and restart it."""
    exe = shutil.which("redis-server")
    assert exe, "redis-server is not installed"
    port = free_port()

    def start() -> subprocess.Popen:
        p = subprocess.Popen(
            [
                exe,
                "--port",
                str(port),
                "--bind",
                "127.0.0.1",
                "--save",
                "",
                "--appendonly",
                "no",
                "--dir",
                str(tmp_path),
                "--maxmemory-policy",
                "noeviction",
            ],
            stdout=subprocess.DEVNULL,
        )
        wait_until(lambda: _pings(port), "the private Redis to answer")
        return p

    holder = {"proc": start()}

    def restart(down: float = 0.0) -> None:
        holder["proc"].kill()  # no persistence: everything queued is gone, as after a flush
        holder["proc"].wait()
        time.sleep(down)  # an outage, not a timing assertion
        holder["proc"] = start()

    yield f"redis://127.0.0.1:{port}/0", restart
    holder["proc"].kill()
    holder["proc"].wait()


def _pings(port: int) -> bool:
    try:
        return bool(redis_lib.Redis(port=port, socket_connect_timeout=0.5).ping())
    except redis_lib.RedisError:
        return False


# several times as long as one Redis command keeps reconnecting in the worker: rq's loop gives up
LONG_OUTAGE = 4 * REDIS_RETRY_SECONDS


@pytest.mark.parametrize(
    ("when", "down"),
    [("mid-chunk", 0.0), ("mid-chunk", LONG_OUTAGE), ("idle", LONG_OUTAGE)],
    ids=["restart-mid-chunk", "long-outage-mid-chunk", "long-outage-while-idle"],
)
def test_redis_restarted_mid_campaign_still_completes(pg_empty, private_redis, tmp_path, db, when, down):
    """Redis comes back empty; the same worker process takes jobs again, the reconciler re-queues
    what Redis lost, and no label is lost or stored twice."""
    url, restart = private_redis
    env = service_env(pg_empty, url, tmp_path, PRISM_CHUNK_SIZE="400")  # chunks long enough to hit
    cid = _create(pg_empty, url, tmp_path, DENSE)
    r = redis_lib.Redis.from_url(url)
    worker = Proc(["worker"], env, tmp_path / "worker.log")
    trainer = None
    try:
        if when == "idle":  # nothing is queued before the trainer starts: the worker waits in dequeue
            wait_until(lambda: "ready (scenarios" in worker.log.read_text(), "the worker to listen")
            restart(down)
            trainer = Proc(["trainer"], env, tmp_path / "trainer.log")
        else:
            trainer = Proc(["trainer"], env, tmp_path / "trainer.log")
            wait_until(lambda: _running_label_chunk(db, r, cid), "a label chunk to start", every=0.02)
            restart(down)
        wait_until(lambda: db.status(cid) != "active", "the campaign to finish", limit=240)
        _assert_complete_and_exact(db, cid)
        assert worker.popen.poll() is None, "the worker process exited: " + worker.tail()
    finally:
        for p in (trainer, worker):
            if p is not None:
                p.stop()
        r.close()

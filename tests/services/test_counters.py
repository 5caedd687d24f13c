"""The counters the writes keep (labels, safe labels, chunks by status per campaign and iteration)
equal COUNT(*) over the tables: after a whole campaign, after duplicated, concurrent, retried,
re-queued and abandoned chunks, and after the migration's backfill. Keyset label pages list every
label exactly once, in id order, with and without filters."""

from __future__ import annotations

import threading
import time

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import case, func, select, update
from svc_helpers import READ, SMALL, auth, drive_in_process, make_settings, stored_labels

from services.api.app import create_app
from services.queueing import queue
from services.redis_client import redis_client
from services.store.db import make_engine, session_factory
from services.store.migrate import upgrade
from services.store.models import (
    CampaignCounterRow,
    ChunkKind,
    ChunkRow,
    ChunkStatus,
    LabelRow,
    TriggerStateRow,
)
from services.store.repo import insert_labels, mark_chunk
from services.trainer.driver import Planners
from services.trainer.loop import run_pass
from services.trainer.reconciler import reconcile
from services.worker.context import configure
from services.worker.jobs import run_chunk

pytestmark = pytest.mark.services

Counts = dict[tuple[int, int], dict[str, int]]


def recounted(sessions) -> Counts:
    """What the counters must hold, counted from the labels and chunks tables."""
    out: Counts = {}

    def row(key: tuple[int, int]) -> dict[str, int]:
        return out.setdefault(key, {c: 0 for c in _COLUMNS})

    with sessions() as s:
        for cid, k, n, safe in s.execute(
            select(
                LabelRow.campaign_id,
                LabelRow.iteration,
                func.count(),
                func.sum(case((LabelRow.safe.is_(True), 1), else_=0)),
            ).group_by(LabelRow.campaign_id, LabelRow.iteration)
        ):
            row((cid, k)).update(labels=int(n), safe_labels=int(safe))
        for cid, k, status, n in s.execute(
            select(ChunkRow.campaign_id, ChunkRow.iteration, ChunkRow.status, func.count()).group_by(
                ChunkRow.campaign_id, ChunkRow.iteration, ChunkRow.status
            )
        ):
            row((cid, k))[f"chunks_{status.value}"] = int(n)
    return out


_COLUMNS = [
    "labels",
    "safe_labels",
    "chunks_queued",
    "chunks_started",
    "chunks_finished",
    "chunks_failed",
]


def kept(sessions) -> Counts:
    """The counters as stored (rows that are all zero count as absent)."""
    with sessions() as s:
        rows = s.scalars(select(CampaignCounterRow)).all()
        got = {(r.campaign_id, r.iteration): {c: int(getattr(r, c)) for c in _COLUMNS} for r in rows}
    return {k: v for k, v in got.items() if any(v.values())}


def _create(settings, config: dict) -> int:
    with TestClient(create_app(settings)) as c:
        r = c.post("/v1/campaigns", headers=auth(), json={"scenario": "block_brake", "config": config})
    assert r.status_code == 201, r.text
    return r.json()["id"]


@pytest.fixture
def env(db_url, redis_url, tmp_path):
    settings = make_settings(db_url, redis_url, tmp_path, chunk_size=10)
    engine = make_engine(db_url)
    sessions = session_factory(engine)
    redis = redis_client(settings)
    configure(settings)
    yield settings, sessions, redis
    queue(redis, settings).delete(delete_jobs=True)
    redis.close()
    engine.dispose()


def test_counters_equal_the_tables_after_a_campaign_runs_to_the_end(env):
    settings, sessions, _ = env
    cid = _create(settings, SMALL)
    drive_in_process(settings)
    truth = recounted(sessions)
    assert kept(sessions) == truth
    assert {k for k, _ in truth} == {cid} and len(truth) == 2  # iterations 0 and 1
    with TestClient(create_app(settings)) as c:
        detail = c.get(f"/v1/campaigns/{cid}", headers=auth(READ)).json()
        assert detail["status"] == "done"
        assert detail["labels"] == sum(v["labels"] for v in truth.values())
        assert detail["chunks"]["finished"] == sum(v["chunks_finished"] for v in truth.values())
        for (_, k), want in truth.items():
            it = c.get(f"/v1/campaigns/{cid}/iterations/{k}", headers=auth(READ)).json()
            assert (it["labels"], it["safe"]) == (want["labels"], want["safe_labels"])
            assert it["chunks"] == {s.value: want[f"chunks_{s.value}"] for s in ChunkStatus}
        text = c.get("/metrics").text
        assert stored_labels(text) == detail["labels"]


def _label_chunks(settings, sessions, redis) -> list[ChunkRow]:
    """Drive the trainer past the nominal runs to the first label chunks (jobs run here directly)."""
    planners = Planners()
    run_pass(sessions, redis, settings, planners)
    with sessions() as s:
        nominal = list(s.scalars(select(ChunkRow.id).where(ChunkRow.kind == ChunkKind.NOMINAL)))
    for chunk_id in nominal:
        assert run_chunk(chunk_id)["added"] == 1
    queue(redis, settings).empty()
    run_pass(sessions, redis, settings, planners)
    with sessions() as s:
        chunks = list(
            s.scalars(select(ChunkRow).where(ChunkRow.kind == ChunkKind.LABEL).order_by(ChunkRow.id))
        )
    assert len(chunks) >= 5
    return chunks


def test_counters_stay_exact_through_duplicates_retries_requeues_and_give_ups(env):
    settings, sessions, redis = env
    _create(settings, SMALL)
    a, b, c, d, e, *_ = _label_chunks(settings, sessions, redis)
    assert kept(sessions) == recounted(sessions)

    # a chunk delivered twice, the second time after a failure put it back to queued
    assert run_chunk(a.id)["added"] == len(a.items)
    with sessions() as s, s.begin():
        mark_chunk(s, a.id, ChunkStatus.QUEUED, error="as if the ack were lost")
    assert run_chunk(a.id)["added"] == 0
    assert kept(sessions) == recounted(sessions)

    # the same chunk run by two workers at once: one adds its labels, the other adds nothing
    results: list[dict] = []
    threads = [threading.Thread(target=lambda: results.append(run_chunk(b.id))) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(r.get("added", 0) for r in results) == [0, len(b.items)]
    assert kept(sessions) == recounted(sessions)

    # a worker that died mid-chunk (started, no lease): the reconciler re-queues it, a worker finishes it
    lost = settings.model_copy(update={"lease_ttl": 0.05})
    with sessions() as s, s.begin():
        mark_chunk(s, c.id, ChunkStatus.STARTED)
    time.sleep(0.2)
    assert reconcile(sessions, redis, lost).requeued_lost >= 1
    assert kept(sessions) == recounted(sessions)
    assert run_chunk(c.id)["added"] == len(c.items)

    # a chunk started too often: the reconciler gives up on it
    with sessions() as s, s.begin():
        mark_chunk(s, d.id, ChunkStatus.STARTED)
        s.execute(update(ChunkRow).where(ChunkRow.id == d.id).values(attempts=settings.chunk_max_attempts))
    time.sleep(0.2)
    assert reconcile(sessions, redis, lost).failed >= 1
    with sessions() as s:
        assert s.get(ChunkRow, d.id).status is ChunkStatus.FAILED
    assert kept(sessions) == recounted(sessions)

    # Redis lost the queue: every queued chunk is re-queued (queued -> queued changes no count)
    queue(redis, settings).delete(delete_jobs=True)
    reconcile(sessions, redis, settings)
    assert kept(sessions) == recounted(sessions)

    # the embedded store's path (no chunk): the same labels twice are counted once
    run_chunk(e.id)
    with sessions() as s:
        labels = s.execute(select(LabelRow.state_id, LabelRow.dr_seed).where(LabelRow.chunk_id == e.id)).all()
    assert labels
    from prism_core.engine.labels import Label, Reason

    fake = [
        (
            sid,
            Label(
                scenario="block_brake",
                scenario_version="1",
                state_index=0,
                dr_seed=seed + 10**9,
                dr_factors={},
                safe=True,
                reason=Reason.MRC_REACHED,
                decision_time=0.1,
                steps=1,
            ),
        )
        for sid, seed in labels
    ]
    with sessions() as s, s.begin():
        assert insert_labels(s, e.campaign_id, 5, None, fake) == len(fake)
    with sessions() as s, s.begin():
        assert insert_labels(s, e.campaign_id, 5, None, fake) == 0
    truth = recounted(sessions)
    assert kept(sessions) == truth
    assert truth[(e.campaign_id, 5)]["labels"] == truth[(e.campaign_id, 5)]["safe_labels"] == len(fake)


def test_keyset_pages_list_every_label_once_in_id_order(env):
    settings, sessions, _ = env
    cid = _create(settings, SMALL)
    drive_in_process(settings)
    with sessions() as s:
        rows = s.execute(
            select(
                LabelRow.id, LabelRow.iteration, LabelRow.safe, LabelRow.reason, TriggerStateRow.trajectory_id
            )
            .join(TriggerStateRow, TriggerStateRow.id == LabelRow.state_id)
            .where(LabelRow.campaign_id == cid)
            .order_by(LabelRow.id)
        ).all()
    assert len(rows) > 50
    reason = next(r.reason for r in rows if not r.safe)
    cases = {
        "": (lambda r: True, len(rows)),
        "&safe=false": (lambda r: not r.safe, sum(not r.safe for r in rows)),
        "&safe=true&iteration=1": (
            lambda r: r.safe and r.iteration == 1,
            sum(r.safe and r.iteration == 1 for r in rows),
        ),
        "&iteration=0": (lambda r: r.iteration == 0, sum(r.iteration == 0 for r in rows)),
        f"&reason={reason}": (lambda r: r.reason == reason, None),
        f"&trajectory_id={rows[-1].trajectory_id}": (
            lambda r: r.trajectory_id == rows[-1].trajectory_id,
            None,
        ),
    }
    with TestClient(create_app(settings)) as c:
        for query, (keep, total) in cases.items():
            want = [r.id for r in rows if keep(r)]
            got: list[int] = []
            after = None
            for _ in range(len(rows)):
                url = f"/v1/campaigns/{cid}/labels?limit=7{query}" + (f"&after_id={after}" if after else "")
                page = c.get(url, headers=auth(READ)).json()
                got += [x["id"] for x in page["items"]]
                if total is not None:  # filters with counters report the campaign-wide count
                    assert page["total"] == total, query
                else:  # reason and trajectory have no counter: unknown rather than a COUNT per request
                    assert page["total"] is None, query
                after = page["next_after_id"]
                if after is None:
                    break
            assert got == want, query  # every matching label once, in id order
        # offset still pages (the compatibility path) and agrees with keyset
        page = c.get(f"/v1/campaigns/{cid}/labels?limit=5&offset=10", headers=auth(READ)).json()
        assert [x["id"] for x in page["items"]] == [r.id for r in rows[10:15]]
        both = c.get(
            f"/v1/campaigns/{cid}/labels?limit=5&offset=2&after_id={rows[3].id}", headers=auth(READ)
        ).json()
        assert [x["id"] for x in both["items"]] == [r.id for r in rows[6:11]]
        last = c.get(f"/v1/campaigns/{cid}/labels?after_id={rows[-1].id}", headers=auth(READ)).json()
        assert last["items"] == [] and last["next_after_id"] is None and last["total"] == len(rows)
        # an unknown campaign is a 404, not an empty page; an unknown iteration names itself
        assert c.get("/v1/campaigns/9999/labels", headers=auth(READ)).json() == {
            "detail": "campaign 9999 not found"
        }
        assert c.get("/v1/campaigns/9999/iterations/0", headers=auth(READ)).status_code == 404
        missing = c.get(f"/v1/campaigns/{cid}/iterations/7", headers=auth(READ)).json()
        assert missing == {"detail": f"campaign {cid} has no iteration 7"}


def test_migration_backfills_the_counters_and_label_trajectories(env):
    settings, sessions, _ = env
    _create(settings, SMALL)
    drive_in_process(settings)
    before = kept(sessions)
    with sessions() as s:
        trajs = dict(s.execute(select(LabelRow.id, LabelRow.trajectory_id)).all())
    from alembic import command

    from services.store.migrate import alembic_config

    command.downgrade(alembic_config(settings.db_url), "0002")
    upgrade(settings.db_url)
    assert kept(sessions) == before == recounted(sessions)
    with sessions() as s:
        assert dict(s.execute(select(LabelRow.id, LabelRow.trajectory_id)).all()) == trajs

"""Adaptive repeats and V_stop truth sets through the service (API, trainer passes, RQ worker on real
Redis, SQL on both backends): repeats are labels under new DR seeds, stored once each, and the
service's campaign is the in-memory campaign label for label (one core path for both runtimes)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select
from svc_helpers import READ, auth, drive_in_process, make_settings

from prism_core.campaign.config import scenario_config
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor, drive
from prism_core.campaign.store import MemoryStore
from prism_core.scenarios import get_scenario
from services.api.app import create_app
from services.queueing import queue
from services.redis_client import redis_client
from services.store.db import make_engine, session_factory
from services.store.models import LabelRow, TriggerStateRow

pytestmark = [pytest.mark.services, pytest.mark.slow]

CONFIG = {
    "n0": 2,
    "n_i": 2,
    "iterations": 2,
    "n_val": 1,
    "n_test": 1,
    "val_stride": 4,
    "test_stride": 4,
    "val_repeats": 4,
    "test_repeats": 4,
    "acquisition": "epistemic",
    "max_repeats": 4,
    "repeat_share": 0.5,
    "monitor": {"members": 2, "max_epochs": 20},
}


def test_repeats_and_truth_sets_through_the_service_match_the_in_memory_campaign(db_url, redis_url, tmp_path):
    settings = make_settings(db_url, redis_url, tmp_path, chunk_size=64)
    with TestClient(create_app(settings)) as c:
        r = c.post("/v1/campaigns", headers=auth(), json={"scenario": "block_brake_random", "config": CONFIG})
        assert r.status_code == 201, r.text
        cid = r.json()["id"]
    try:
        drive_in_process(settings)
        with TestClient(create_app(settings)) as c:
            detail = c.get(f"/v1/campaigns/{cid}", headers=auth(READ)).json()
        assert detail["status"] == "done", detail
        rows = detail["iterations"]
        assert sum(row["n_repeats"] for row in rows) > 0
        assert all(row["vstop_brier"] is not None for row in rows)

        engine = make_engine(db_url)
        with session_factory(engine)() as s:
            stored = s.execute(
                select(TriggerStateRow.state_index, LabelRow.dr_seed, LabelRow.safe).join(
                    TriggerStateRow, TriggerStateRow.id == LabelRow.state_id
                )
            ).all()
        engine.dispose()
        # each (state, DR seed) once: a repeat is a new seed, never the same label twice
        assert len({(i, d) for i, d, _ in stored}) == len(stored)

        # the same campaign in memory: the same requests and the same outcomes
        sc = get_scenario("block_brake_random")
        cfg = scenario_config("block_brake_random", **CONFIG)
        mem = MemoryStore()
        done = drive(CampaignPlanner(cfg, sc), mem, LocalExecutor(sc, cfg, nthread=1))
        assert done is not None
        assert sorted((k.state_index, k.dr_seed, lab.safe) for k, lab in mem.labels.items()) == sorted(
            (i, d, bool(safe)) for i, d, safe in stored
        )
        assert [row.n_repeats for row in done.rows] == [row["n_repeats"] for row in rows]
    finally:
        redis = redis_client(settings)
        queue(redis, settings).delete(delete_jobs=True)
        redis.close()

"""A campaign monitor's per-epoch training curves, from the trainer's training to
GET /v1/campaigns/{id}/monitor/curves, on SQLite and PostgreSQL."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select
from svc_helpers import READ, SMALL, auth, drive_in_process, make_settings

from prism_core.learning.monitor import Monitor
from services.api.app import create_app
from services.store.db import make_engine, session_factory
from services.store.models import MonitorRow

pytestmark = pytest.mark.services

# validation 4, test 5, then seeds with many unsafe states (0, 8, 1, 27): enough of both classes for
# a held-out split, so the curves show early stopping's best epoch; a few seconds to label
SEEDS = [4, 5, 0, 8, 1, 27, 12]
CONFIG = SMALL | {"n0": 4, "init_stride": 1, "monitor": {"max_epochs": 25, "patience": 4, "members": 2}}


@pytest.fixture
def settings(db_url, redis_url, tmp_path):
    return make_settings(db_url, redis_url, tmp_path)


@pytest.fixture
def client(settings):
    with TestClient(create_app(settings)) as c:
        yield c


def _campaign(client) -> int:
    body = {"scenario": "block_brake", "seeds": SEEDS, "config": CONFIG}
    r = client.post("/v1/campaigns", headers=auth(), json=body)
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _checkpoints(settings, cid: int) -> dict[int, Monitor]:
    engine = make_engine(settings.db_url)
    with session_factory(engine)() as s:
        rows = s.scalars(select(MonitorRow).where(MonitorRow.campaign_id == cid)).all()
        out = {r.iteration: Monitor.from_bytes(r.model) for r in rows}
    engine.dispose()
    return out


def test_a_trained_monitors_curves_reach_the_api(client, settings):
    cid = _campaign(client)
    assert client.get(f"/v1/campaigns/{cid}/monitor/curves", headers=auth(READ)).json() == {
        "detail": f"campaign {cid} has no monitor yet"
    }
    drive_in_process(settings)
    stored = _checkpoints(settings, cid)
    assert sorted(stored) == [0, 1]

    latest = client.get(f"/v1/campaigns/{cid}/monitor/curves", headers=auth(READ))
    assert latest.status_code == 200, latest.text
    body = latest.json()
    assert body["campaign_id"] == cid and body["iteration"] == 1
    for k in (0, 1):
        got = client.get(f"/v1/campaigns/{cid}/monitor/curves?iteration={k}", headers=auth(READ)).json()
        m = stored[k].metrics  # what the trainer trained, as its checkpoint carries it
        assert got["iteration"] == k and len(got["members"]) == 2
        for i, member in enumerate(got["members"]):
            assert member["train_loss"] == m["curves"]["train_loss"][i]
            assert member["holdout_loss"] == m["curves"]["holdout_loss"][i]
            assert member["epochs"] == m["epochs"][i] == len(member["train_loss"])
            assert member["best_epoch"] == m["best_epoch"][i]
            assert all(isinstance(v, float) and v > 0 for v in member["train_loss"])
            if member["holdout_loss"]:  # a held-out split: the kept epoch is its minimum
                best, loss = member["best_epoch"], member["best_holdout_loss"]
                assert member["holdout_loss"][best - 1] == pytest.approx(loss, rel=1e-5)
                assert min(member["holdout_loss"]) >= loss - 1e-5
            else:
                assert member["best_epoch"] == 0 and member["epochs"] == 25
    assert got == body  # without ?iteration, the latest
    assert all(len(m["holdout_loss"]) == m["epochs"] for m in body["members"])  # SEEDS give a split

    missing = client.get(f"/v1/campaigns/{cid}/monitor/curves?iteration=7", headers=auth(READ))
    assert missing.status_code == 404
    assert missing.json()["detail"] == f"campaign {cid} has no monitor for iteration 7"
    assert client.get("/v1/campaigns/99999/monitor/curves", headers=auth(READ)).json() == {
        "detail": "campaign 99999 not found"
    }
    assert client.get(f"/v1/campaigns/{cid}/monitor/curves").status_code == 401
    bad = client.get(f"/v1/campaigns/{cid}/monitor/curves?iteration=-1", headers=auth(READ))
    assert bad.status_code == 422


def test_a_monitor_stored_before_curves_existed_has_no_members(client, settings):
    cid = _campaign(client)
    engine = make_engine(settings.db_url)
    with session_factory(engine)() as s:
        s.add(MonitorRow(campaign_id=cid, iteration=0, onnx=b"", model=b"", metrics={"epochs": [30.0]}))
        s.commit()
    engine.dispose()
    r = client.get(f"/v1/campaigns/{cid}/monitor/curves", headers=auth(READ))
    assert r.status_code == 200 and r.json() == {"campaign_id": cid, "iteration": 0, "members": []}

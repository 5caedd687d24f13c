"""A campaign monitor's per-epoch training curves, from the trainer's training to
GET /v1/campaigns/{id}/monitor/curves, on SQLite and PostgreSQL."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path
from typing import Any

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


def _dashboard_view(client, body: dict[str, Any], tmp: Path) -> Any:
    """The dashboard's training-curve view model of ``body``: the served /ui/curves.js run by node
    (the browser tests need Chromium; this needs only the module the page imports)."""
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: the dashboard's curves.js is not run")
    module = tmp / "curves.mjs"
    served = client.get("/ui/curves.js")
    assert served.status_code == 200 and "javascript" in served.headers["content-type"]
    module.write_bytes(served.content)
    script = (
        f"import {{ trainingView }} from {json.dumps(module.as_uri())};"
        "let s = ''; process.stdin.on('data', (d) => { s += d; });"
        "process.stdin.on('end', () => console.log(JSON.stringify(trainingView(JSON.parse(s)))));"
    )
    run = subprocess.run(
        [node, "--input-type=module", "-e", script], input=json.dumps(body), capture_output=True, text=True
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_the_dashboard_draws_train_and_held_out_loss_with_the_best_epoch(client, settings, tmp_path):
    cid = _campaign(client)
    drive_in_process(settings)
    body = client.get(f"/v1/campaigns/{cid}/monitor/curves", headers=auth(READ)).json()
    view = _dashboard_view(client, body, tmp_path)
    members = body["members"]
    assert [s["name"] for s in view["series"]] == [
        f"{kind} loss (member {i})" for i in range(len(members)) for kind in ("training", "held-out")
    ]
    for i, m in enumerate(members):
        train, held = view["series"][2 * i], view["series"][2 * i + 1]
        assert train["points"] == [[e + 1, v] for e, v in enumerate(m["train_loss"])]
        assert held["points"] == [[e + 1, v] for e, v in enumerate(m["holdout_loss"])] and held["dash"]
        assert view["marks"][i] == {
            "x": m["best_epoch"],
            "y": m["best_holdout_loss"],
            "label": f"best epoch {m['best_epoch']} (member {i})",
        }
    top = max(v for s in view["series"] for _, v in s["points"])
    assert top <= view["yMax"] <= 2.5 * top  # every point inside the axis, none squeezed flat
    assert view["summary"].startswith("monitor of iteration 1: member 0: ")
    # a monitor without curves: no figure (the page says why)
    assert _dashboard_view(client, {"campaign_id": cid, "iteration": 0, "members": []}, tmp_path) is None


def test_a_monitor_stored_before_curves_existed_has_no_members(client, settings):
    cid = _campaign(client)
    engine = make_engine(settings.db_url)
    with session_factory(engine)() as s:
        s.add(MonitorRow(campaign_id=cid, iteration=0, onnx=b"", model=b"", metrics={"epochs": [30.0]}))
        s.commit()
    engine.dispose()
    r = client.get(f"/v1/campaigns/{cid}/monitor/curves", headers=auth(READ))
    assert r.status_code == 200 and r.json() == {"campaign_id": cid, "iteration": 0, "members": []}

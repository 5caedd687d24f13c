"""An uploaded trajectory is named by its content: a campaign's requests and labels on it are the
same whatever database row it landed in (DR seeds hash the key, never the row id)."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from svc_helpers import SMALL, auth, make_settings, trajectory_body

from prism_core.campaign.actions import NeedLabels
from prism_core.campaign.planner import CampaignPlanner
from prism_core.campaign.run import LocalExecutor
from prism_core.campaign.work import LabelWork
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.scenarios import get_scenario
from services.api.app import create_app
from services.campaign_config import load_config
from services.store.campaign_store import SqlCampaignStore
from services.store.db import make_engine, session_factory
from services.store.migrate import upgrade
from services.store.models import CampaignRow

pytestmark = pytest.mark.services


def _campaign_on_upload(redis_url: str, tmp_path, name: str, fillers: int) -> tuple[int, dict, list]:
    """Upload ``fillers`` other trajectories, then seed 7's run; a campaign on that upload. Returns
    the upload's row id, its API body and the first labels the campaign asks for and gets."""
    sc = get_scenario("block_brake")
    url = f"sqlite:///{tmp_path / f'{name}.db'}"
    upgrade(url)
    settings = make_settings(url, redis_url, tmp_path / name)
    with TestClient(create_app(settings)) as client:
        for seed in range(20, 20 + fillers):  # other uploads first: the row id moves, the content not
            client.post("/v1/trajectories", headers=auth(), json=trajectory_body(sc.nominal(seed)))
        up = client.post("/v1/trajectories", headers=auth(), json=trajectory_body(sc.nominal(7))).json()
        r = client.post(
            "/v1/campaigns",
            headers=auth(),
            json={"scenario": "block_brake", "trajectory_ids": [up["id"]], "config": SMALL},
        )
        assert r.status_code == 201, r.text
        cid = r.json()["id"]
        assert r.json()["config"]["uploaded"] == [up["key"]]
    engine = make_engine(url)
    try:
        with session_factory(engine)() as session:
            cfg = load_config(session.get(CampaignRow, cid).config)
            store = SqlCampaignStore(session, session.get(CampaignRow, cid))
            planner = CampaignPlanner(cfg, sc)
            for seed in planner.next_action(store).seeds:  # the simulated rest of the roles
                store.put_trajectory(TrajectoryKey.sim(seed), sc.nominal(seed))
            action = planner.next_action(store)
            assert isinstance(action, NeedLabels)
            key = TrajectoryKey.parse(up["key"])
            on_upload = [r for r in action.requests if r.trajectory == key][:6]
            assert on_upload, "the upload is the validation set: the first labels include it"
            traj = store.get_trajectory(key)
            labels = LocalExecutor(sc, cfg, nthread=1).label(LabelWork.on(traj, key, on_upload))
    finally:
        engine.dispose()
    return up["id"], up, list(zip(on_upload, labels, strict=True))


def test_an_uploaded_logs_labels_do_not_depend_on_its_row_id(redis_url, tmp_path):
    id_a, up_a, first_a = _campaign_on_upload(redis_url, tmp_path, "a", fillers=0)
    id_b, up_b, first_b = _campaign_on_upload(redis_url, tmp_path, "b", fillers=2)
    assert id_a != id_b and up_a["key"] == up_b["key"]
    assert TrajectoryKey.parse(up_a["key"]).kind == "upload"
    assert [k for k, _ in first_a] == [k for k, _ in first_b]  # same requests, same DR seeds
    assert [lab.to_dict() for _, lab in first_a] == [lab.to_dict() for _, lab in first_b]

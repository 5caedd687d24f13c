"""A replay campaign over the API (Table V's setting): stand-in robot logs with shifted dynamics are
uploaded as MCAP, and a campaign on only those trajectories labels their recorded states by replay
in simulation under domain randomization."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fastapi.testclient import TestClient
from logs_fixtures import mcap_bytes
from svc_helpers import READ, SMALL, auth, drive_in_process, make_settings

from prism_core.engine.labeling import label_states
from prism_core.engine.randomization import DRDraw
from prism_core.engine.trajectory import Trajectory
from prism_core.experiments.dynamics_shift import DynamicsShift, shifted_log
from prism_core.logs.convert import import_log
from prism_core.scenarios import get_scenario
from services.api.app import create_app

pytestmark = pytest.mark.services
N_LOGS = 5  # SMALL needs n_val + n_test + n0 + n_i = 5 trajectories


def test_campaign_on_uploaded_mcap_logs_labels_them_by_replay(db_url, redis_url, tmp_path):
    settings = make_settings(db_url, redis_url, tmp_path)
    sc = get_scenario("block_brake")
    shift = DynamicsShift()
    uploaded: dict[int, Trajectory] = {}  # trajectory id -> the same log imported locally
    with TestClient(create_app(settings)) as client:
        for i, seed in enumerate(range(100, 100 + N_LOGS)):
            log, scene = shifted_log(sc, seed, shift)
            data = mcap_bytes(log, "json" if i % 2 else "ros2")
            r = client.post(
                "/v1/trajectories/mcap",
                headers=auth(),
                files={"file": (f"robot_{seed}.mcap", data)},
                data={"scenario": "block_brake", "scene": json.dumps(scene)},
            )
            assert r.status_code == 201, r.text
            uploaded[r.json()["id"]] = import_log(data, sc, scene)[0]

        r = client.post(
            "/v1/campaigns",
            headers=auth(),
            json={"scenario": "block_brake", "trajectory_ids": list(uploaded), "config": SMALL},
        )
        assert r.status_code == 201, r.text
        cid = r.json()["id"]
        drive_in_process(settings)

        detail = client.get(f"/v1/campaigns/{cid}", headers=auth(READ)).json()
        assert detail["status"] == "done" and detail["chunks"]["failed"] == 0
        assert [row["k"] for row in detail["iterations"]] == [0, 1]
        labels = client.get(f"/v1/campaigns/{cid}/labels?limit=1000", headers=auth(READ)).json()["items"]
        listed = client.get("/v1/trajectories?limit=100", headers=auth(READ)).json()

    # every label is of an uploaded state: no trajectory was simulated for this campaign
    assert labels and {x["trajectory_id"] for x in labels} <= set(uploaded)
    assert {t["source"] for t in listed["items"]} == {"uploaded"} and listed["total"] == N_LOGS
    assert len({x["dr_seed"] for x in labels}) > 1  # randomized dynamics, not one fixed draw

    # replay is deterministic: the same state and DR draw relabeled here give the same outcome
    sample = labels[:: max(1, len(labels) // 12)]
    rows = np.stack([uploaded[x["trajectory_id"]].physics[x["state_index"]] for x in sample])
    ctrl = np.stack([uploaded[x["trajectory_id"]].controller[x["state_index"]] for x in sample])
    draws = [DRDraw(seed=x["dr_seed"], **x["dr_factors"]) for x in sample]
    again = label_states(sc, rows, ctrl, draws)
    assert [(a.safe, str(a.reason)) for a in again] == [(x["safe"], x["reason"]) for x in sample]

"""The corpus of logs as independent recorders write them (tests/logs_corpus.py), through
POST /v1/trajectories/mcap on SQLite and PostgreSQL: every valid file is stored (with its raw file
and the note its quirk calls for); every broken one is a 422 naming the problem, leaving no row."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient
from logs_corpus import Case, N, _x, broken, valid
from sqlalchemy import select
from svc_helpers import auth, make_settings
from upload_checks import check_log_invariant, counts

from prism_core.logs.convert import read_log_for_scenario
from prism_core.scenarios import get_scenario
from services.api.app import create_app
from services.store.blobs import trajectory_from_bytes
from services.store.db import make_engine, session_factory
from services.store.models import TrajectoryRow

pytestmark = pytest.mark.services
VALID = {c.name: c for c in valid()}
BROKEN = {c.name: c for c in broken()}


@pytest.fixture
def client(db_url, redis_url, tmp_path):
    settings = make_settings(db_url, redis_url, tmp_path, max_upload_bytes=8 << 20)
    with TestClient(create_app(settings)) as c:
        yield c
    check_log_invariant(db_url)


def _post(client: TestClient, case: Case):
    return client.post(
        "/v1/trajectories/mcap",
        headers=auth(),
        files={"file": ("recorded.mcap", case.data, "application/octet-stream")},
        data={"scenario": "block_brake"},
    )


@pytest.mark.parametrize("name", sorted(VALID))
def test_valid_recordings_are_accepted(client, db_url, name):
    case = VALID[name]
    r = _post(client, case)
    assert r.status_code == 201, r.text
    log = r.json()["log"]
    assert log["joints_matched"] == ["x"] and log["samples"] > 50 and log["size_bytes"] == len(case.data)
    if case.note is not None:
        assert any(case.note in n for n in log["notes"]), log["notes"]
    assert counts(db_url) == (1, 1, 1, counts(db_url)[3]) and counts(db_url)[3] >= 1
    if case.exact:  # what the CLI imports (tests/test_logs_corpus.py) is what the route stores
        ref = read_log_for_scenario(case.data, get_scenario("block_brake"))
        stored = _stored_trajectory(db_url)
        assert log["samples"] == len(ref.states) == len(stored) == N // 2  # 100 Hz read at 50 Hz
        np.testing.assert_allclose(stored.physics[:, 1], ref.states.joint_pos[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            stored.physics[:, 1], [_x(2 * k) for k in range(N // 2)], rtol=0, atol=1e-12
        )


def _stored_trajectory(db_url: str):
    engine = make_engine(db_url)
    with session_factory(engine)() as s:
        data = s.scalars(select(TrajectoryRow.data)).one()
    engine.dispose()
    return trajectory_from_bytes(data)


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_recordings_are_refused_naming_the_problem(client, db_url, name):
    case = BROKEN[name]
    r = _post(client, case)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, str) and case.expect is not None and case.expect in detail, detail
    assert "/tmp" not in detail  # the client's file name, never the server's
    assert counts(db_url) == (0, 0, 0, 0)

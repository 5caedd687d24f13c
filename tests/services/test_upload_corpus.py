"""The corpus of logs as independent recorders write them (tests/logs_corpus.py), through
POST /v1/trajectories/mcap on SQLite and PostgreSQL: every valid file is stored (with its raw file
and the note its quirk calls for); every broken one is a 422 naming the problem, leaving no row."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from logs_corpus import Case, broken, valid
from svc_helpers import auth, make_settings
from upload_checks import check_log_invariant, counts

from services.api.app import create_app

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


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_recordings_are_refused_naming_the_problem(client, db_url, name):
    case = BROKEN[name]
    r = _post(client, case)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, str) and case.expect is not None and case.expect in detail, detail
    assert "/tmp" not in detail  # the client's file name, never the server's
    assert counts(db_url) == (0, 0, 0, 0)

"""Contract tests: schemathesis generates requests from the app's own OpenAPI schema; no answer may be
a 5xx, and every answer must match the declared status codes, content types and bodies.

Runs against a PostgreSQL-backed app holding one finished campaign, so the result routes have data.
Bounded: a few examples per operation (derandomized), to stay fast on a 2-core machine.
"""

from __future__ import annotations

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from svc_helpers import SMALL, WRITE, auth, drive_in_process, make_settings, truncate

from services.api.app import create_app

pytestmark = pytest.mark.services


@pytest.fixture(scope="module")
def api_schema(pg_url, redis_url, tmp_path_factory):
    truncate(pg_url)
    s = make_settings(pg_url, redis_url, tmp_path_factory.mktemp("contract"), max_request_bytes=1_000_000)
    app = create_app(s)
    with TestClient(app) as c:
        r = c.post("/v1/campaigns", headers=auth(), json={"scenario": "block_brake", "config": SMALL})
        assert r.status_code == 201, r.text
    drive_in_process(s)
    return schemathesis.openapi.from_asgi("/openapi.json", app)


# schema-valid bodies may still name an unknown scenario or a state of the wrong width: those get a
# 422 by design, so "valid data must be accepted" is the one default check that does not apply
SEMANTIC = [schemathesis.checks.positive_data_acceptance]


def test_api_honours_its_schema(api_schema):
    # pytest-9 breaks schemathesis' fixture integration, so each operation runs its own
    # Hypothesis test; a write key reaches every route (401/403 are covered in test_api.py)
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 12
    for operation in operations:

        @given(case=operation.as_strategy())
        @settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
        def check(case):
            case.call_and_validate(headers={"Authorization": f"Bearer {WRITE}"}, excluded_checks=SEMANTIC)

        check()

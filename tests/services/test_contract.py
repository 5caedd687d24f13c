"""Contract tests: schemathesis generates requests from the app's own OpenAPI schema. No answer may be a
5xx; every answer must match the declared status codes, content types and bodies; data the schema calls
valid must be accepted (positive data) and data it calls invalid refused (negative data); and every
example the schema declares must be accepted.

Runs against a PostgreSQL-backed app holding one finished campaign, so the result routes have data.
Bounded: a few examples per operation (derandomized), to stay fast on a 2-core machine.

What a JSON schema cannot state is written down once here, as in the schema's descriptions: the
cross-field rules of a campaign config and the label cap. A generated body that breaks one of them is
still sent and must get a 4xx, but is not held to "valid data is accepted". The MCAP upload's file is
opaque bytes to a schema, so that one operation is exempt from the positive-data check (its
acceptance and rejections are tested on real logs in test_upload.py and test_logs_fuzz.py).
"""

from __future__ import annotations

from typing import Any

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.generation import GenerationMode
from svc_helpers import SMALL, WRITE, auth, drive_in_process, make_settings, truncate

from prism_core.campaign.config import MAX_SIM_SEED, MAX_TRAJECTORIES, CampaignConfig, merge_settings
from prism_core.scenarios import get_scenario
from services.api.app import create_app

pytestmark = pytest.mark.services
LABEL_CAP = 200_000
POSITIVE = [schemathesis.checks.positive_data_acceptance]


@pytest.fixture(scope="module")
def app(pg_url, redis_url, tmp_path_factory):
    truncate(pg_url)
    s = make_settings(
        pg_url,
        redis_url,
        tmp_path_factory.mktemp("contract"),
        max_request_bytes=4_000_000,
        max_campaign_labels=LABEL_CAP,
    )
    application = create_app(s)
    with TestClient(application) as c:
        r = c.post("/v1/campaigns", headers=auth(), json={"scenario": "block_brake", "config": SMALL})
        assert r.status_code == 201, r.text
    drive_in_process(s)
    return application


@pytest.fixture(scope="module")
def api_schema(app):
    return schemathesis.openapi.from_asgi("/openapi.json", app)


def breaks_a_documented_rule(body: Any) -> bool:
    """POST /v1/campaigns bodies the schema allows but the campaign rules refuse (422 by design)."""
    if not isinstance(body, dict) or "scenario" not in body:
        return False
    sc = get_scenario(body["scenario"])
    generic = CampaignConfig(scenario=sc.name).model_dump()
    c = merge_settings(merge_settings(generic, dict(sc.campaign_defaults)), body.get("config") or {})
    n_traj = c["n_val"] + c["n_test"] + c["n0"] + c["iterations"] * c["n_i"]
    seeds = body.get("seeds") or []
    uploads = len(set(body.get("trajectory_ids") or []))
    return (
        c["fine_stride"] > c["coarse_stride"]
        or (c["acquisition"] == "ensemble" and c["monitor"]["members"] < 2)
        or n_traj > MAX_TRAJECTORIES
        or (bool(seeds) and len(seeds) + uploads < n_traj)
        or c["sim_seed_start"] + n_traj > MAX_SIM_SEED
        or any(lo > hi for lo, hi in c["dr"].values())
        # the label cap, bounded from above: every state of every trajectory, each repeat
        or n_traj * sc.max_nominal_states * c["repeats"] > LABEL_CAP
    )


@pytest.mark.slow  # schemathesis over every operation: ~25 s
def test_api_honours_its_schema_with_valid_and_invalid_data(api_schema):
    # pytest-9 breaks schemathesis' fixture integration, so each operation runs its own
    # Hypothesis test; a write key reaches every route (401/403 are covered in test_api.py)
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 12
    for operation in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            _check(operation, mode)


def _check(operation: Any, mode: GenerationMode) -> None:
    label = operation.label

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
    def check(case):
        # an MCAP's content is beyond a schema: a schema-valid upload may be no MCAP at all
        exempt = label in ("POST /v1/trajectories/mcap", "POST /v1/campaigns/{campaign_id}/score/mcap") or (
            mode is GenerationMode.POSITIVE
            and label == "POST /v1/campaigns"
            and breaks_a_documented_rule(case.body)
        )
        case.call_and_validate(
            headers={"Authorization": f"Bearer {WRITE}"}, excluded_checks=POSITIVE if exempt else []
        )

    try:
        check()
    except Unsatisfiable:
        # an operation without parameters or body (e.g. /healthz) has no invalid request to make
        if mode is not GenerationMode.NEGATIVE:
            raise


def _examples(schema: dict[str, Any]) -> list[tuple[str, str, Any]]:
    out = []
    for path, item in schema["paths"].items():
        for method, op in item.items():
            content = op.get("requestBody", {}).get("content", {}).get("application/json", {})
            for ex in (content.get("examples") or {}).values():
                out.append((method, path, ex["value"]))
            if "example" in content:
                out.append((method, path, content["example"]))
    return out


def _resolve(schema: dict[str, Any], node: Any) -> Any:
    while isinstance(node, dict) and "$ref" in node:
        node = schema["components"]["schemas"][node["$ref"].rsplit("/", 1)[1]]
    return node


def test_every_declared_request_example_is_accepted(app):
    with TestClient(app) as client:
        schema = client.get("/openapi.json").json()
        examples = _examples(schema)
        # model-level examples (json_schema_extra) of every request body, too
        for path, item in schema["paths"].items():
            for method, op in item.items():
                body = op.get("requestBody", {}).get("content", {}).get("application/json", {})
                for ex in _resolve(schema, body.get("schema", {})).get("examples", []) if body else []:
                    examples.append((method, path, ex))
        assert {(m, p) for m, p, _ in examples} >= {
            ("post", "/v1/trajectories"),
            ("post", "/v1/campaigns"),
            ("post", "/v1/campaigns/{campaign_id}/score"),
        }
        for method, path, body in examples:
            url = path.replace("{campaign_id}", "1")
            r = client.request(method.upper(), url, headers=auth(), json=body)
            assert r.status_code < 300, (method, path, r.status_code, r.text)

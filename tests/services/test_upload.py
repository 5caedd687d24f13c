"""POST /v1/trajectories/mcap on SQLite and PostgreSQL: accepted logs in both encodings, every
rejection reason as a 422 naming it with nothing stored, the upload size limit, and auth."""

from __future__ import annotations

import hashlib
import json
import math

import pytest
from fastapi.testclient import TestClient
from logs_fixtures import T0_NS, joint_msgs, json_mcap, make_log, mcap_bytes
from sqlalchemy import func, select
from svc_helpers import READ, auth, make_settings

from prism_core.logs import schema as S
from prism_core.logs.convert import trajectory_to_log
from prism_core.scenarios import get_scenario
from services.api.app import create_app
from services.store.db import make_engine, session_factory
from services.store.models import LogFileRow, TrajectoryRow

pytestmark = pytest.mark.services
URL = "/v1/trajectories/mcap"
UPLOAD_CAP = 300_000


@pytest.fixture
def settings(db_url, redis_url, tmp_path):
    return make_settings(db_url, redis_url, tmp_path, max_request_bytes=50_000, max_upload_bytes=UPLOAD_CAP)


@pytest.fixture
def client(settings):
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture(scope="module")
def block_logs() -> dict[str, bytes]:
    sc = get_scenario("block_brake")
    log = trajectory_to_log(sc.nominal(4), sc)
    return {enc: mcap_bytes(log, enc) for enc in ("json", "ros2")}


def post(client, data: bytes, scenario: str = "block_brake", key: str | None = None, **form):
    return client.post(
        URL,
        headers=auth(key) if key else auth(),
        files={"file": ("run.mcap", data, "application/octet-stream")},
        data={"scenario": scenario, **form},
    )


def counts(settings) -> tuple[int, int]:
    engine = make_engine(settings.db_url)
    with session_factory(engine)() as s:
        out = (
            int(s.scalar(select(func.count()).select_from(TrajectoryRow)) or 0),
            int(s.scalar(select(func.count()).select_from(LogFileRow)) or 0),
        )
    engine.dispose()
    return out


@pytest.mark.parametrize("encoding", ["json", "ros2"])
def test_accepted_log_is_stored_with_its_raw_file(client, settings, block_logs, encoding):
    data = block_logs[encoding]
    r = post(client, data)
    assert r.status_code == 201, r.text
    body = r.json()
    log = body["log"]
    assert body["source"] == "uploaded" and body["created"] is True and body["scenario"] == "block_brake"
    assert log["encoding"] == encoding and log["joints_matched"] == ["x"] and log["extra_joints"] == []
    assert log["rate_hz"] == 50.0 and log["samples"] == body["n_states"]
    assert math.isclose(log["duration_s"], (body["n_states"] - 1) / 50.0)
    assert "/joint_states" in {c["topic"] for c in log["channels_used"]}
    assert log["sha256"] == hashlib.sha256(data).hexdigest() and log["size_bytes"] == len(data)

    engine = make_engine(settings.db_url)
    with session_factory(engine)() as s:
        kept = s.scalars(select(LogFileRow)).one()
        assert kept.data == data and kept.trajectory_id == body["id"] and kept.encoding == encoding
    engine.dispose()
    # the stored trajectory reads back like any other
    got = client.get(f"/v1/trajectories/{body['id']}", headers=auth(READ)).json()
    assert got["n_states"] == body["n_states"] and got["source"] == "uploaded"

    again = post(client, data)
    assert again.status_code == 200 and again.json()["id"] == body["id"] and again.json()["created"] is False
    assert counts(settings) == (1, 1)


def test_extra_joints_are_reported_and_rate_can_be_chosen(client):
    log = make_log(n=200, rate=100.0, names=("x", "wrist"), base=False, phases=False)
    r = post(client, mcap_bytes(log, "json"), rate_hz="25")
    assert r.status_code == 201, r.text
    assert r.json()["log"]["extra_joints"] == ["wrist"] and r.json()["log"]["rate_hz"] == 25.0


def _truncated(block_logs) -> bytes:
    data = block_logs["json"]
    return data[: len(data) // 2]


def _nan() -> bytes:
    msgs = joint_msgs(names=("x",))
    msgs[9][1]["position"][0] = math.nan
    return json_mcap({"/joint_states": (S.JOINT_STATE, msgs)})


def _non_monotonic() -> bytes:
    msgs = joint_msgs(names=("x",))
    msgs[17][1]["stamp_ns"] = msgs[15][1]["stamp_ns"]
    return json_mcap({"/joint_states": (S.JOINT_STATE, msgs)})


REJECTIONS = {
    "not_mcap": (
        lambda b: b"this is a CSV file\n1,2,3\n" * 10,
        {},
        "the upload 'run.mcap' is not an MCAP file",
    ),
    "truncated": (_truncated, {}, "truncated"),
    "no_channel": (
        lambda b: json_mcap({"/camera": ("foxglove.CompressedImage", [(T0_NS, {"format": "jpeg"})])}),
        {},
        "no usable channel",
    ),
    "missing_joints": (
        lambda b: mcap_bytes(make_log(names=("hip", "knee"), base=False), "json"),
        {},
        "missing joints: the log lacks x",
    ),
    "non_monotonic": (lambda b: _non_monotonic(), {}, "non-monotonic time on /joint_states: message 17"),
    "nan": (lambda b: _nan(), {}, "NaN or infinite value on /joint_states"),
    "too_short": (
        lambda b: json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs(n=10, names=("x",)))}),
        {},
        "log too short",
    ),
    "unknown_scenario": (lambda b: b["json"], {"scenario": "no_such"}, "unknown scenario 'no_such'"),
    "bad_scene_json": (lambda b: b["json"], {"scene": "{nope"}, "scene is not valid JSON"),
    "scene_not_object": (lambda b: b["json"], {"scene": "[1, 2]"}, "scene must be a JSON object"),
    "bad_rate": (lambda b: b["json"], {"rate_hz": "-5"}, "rate_hz must be a positive number"),
}


@pytest.mark.parametrize("reason", sorted(REJECTIONS))
def test_rejected_log_is_422_naming_the_problem_and_stores_nothing(client, settings, block_logs, reason):
    make, form, expect = REJECTIONS[reason]
    r = post(client, make(block_logs), **form)
    assert r.status_code == 422, r.text
    assert expect in r.json()["detail"], r.json()
    assert counts(settings) == (0, 0)


def test_upload_over_the_cap_is_413_json(client, settings):
    big = b"\x89MCAP0\r\n" + bytes(UPLOAD_CAP)
    r = post(client, big)
    assert r.status_code == 413 and str(UPLOAD_CAP) in r.json()["detail"]

    # without a Content-Length (chunked), the cap stops the body while it streams
    def chunks():
        for _ in range(UPLOAD_CAP // 10_000 + 2):
            yield b"x" * 10_000

    r = client.post(
        URL, headers={**auth(), "content-type": "multipart/form-data; boundary=b"}, content=chunks()
    )
    assert r.status_code == 413 and str(UPLOAD_CAP) in r.json()["detail"]
    assert counts(settings) == (0, 0)


def test_upload_larger_than_the_json_limit_but_under_the_cap_is_accepted(client, settings):
    log = make_log(n=2000, rate=100.0, names=("x",), base=False, phases=False)
    data = mcap_bytes(log, "json")
    assert settings.max_request_bytes < len(data) < UPLOAD_CAP
    assert post(client, data).status_code == 201


def test_upload_needs_a_write_key(client, block_logs):
    assert (
        client.post(URL, files={"file": ("a.mcap", block_logs["json"])}, data={"scenario": "x"}).status_code
        == 401
    )
    r = post(client, block_logs["json"], key=READ)
    assert r.status_code == 403 and "write" in r.json()["detail"]


def test_openapi_declares_the_upload(client):
    op = client.get("/openapi.json").json()["paths"][URL]["post"]
    assert {"200", "201", "401", "403", "413", "422"} <= set(op["responses"])
    assert "multipart/form-data" in op["requestBody"]["content"]
    assert "examples" in op["responses"]["422"]["content"]["application/json"]
    doc = client.get("/openapi.json").json()
    created = doc["components"]["schemas"]["McapCreated"]
    assert {"log", "id", "created"} <= set(created["properties"]) and created["examples"]


@pytest.fixture(scope="module")
def g1_log() -> tuple[bytes, str, list[str]]:
    from prism_core.logs.adapters import adapter_for

    sc = get_scenario("g1_conveyor")
    traj = sc.nominal(2)
    data = mcap_bytes(trajectory_to_log(traj, sc), "ros2")
    return data, json.dumps(adapter_for(sc).log_scene(sc, traj)), sc.joint_names()


@pytest.mark.g1
def test_g1_ros2_log_with_its_scene_is_accepted(settings, g1_log):
    data, scene, joints = g1_log
    with TestClient(create_app(settings.model_copy(update={"max_upload_bytes": 64 << 20}))) as client:
        r = post(client, data, scenario="g1_conveyor", scene=scene)
    assert r.status_code == 201, r.text
    log = r.json()["log"]
    assert log["size_bytes"] == len(data) > UPLOAD_CAP
    assert log["joints_matched"] == joints and log["has_base"] is True and log["encoding"] == "ros2"
    assert {"/joint_states", "/odom"} <= {c["topic"] for c in log["channels_used"]}

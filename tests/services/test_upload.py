"""POST /v1/trajectories/mcap on SQLite and PostgreSQL: accepted logs in both encodings, every
rejection reason as a 422 naming it with nothing stored, the identity of an upload (file + options)
with every trajectory keeping its file, the upload size limit, and auth."""

from __future__ import annotations

import hashlib
import json
import math

import pytest
from fastapi.testclient import TestClient
from logs_fixtures import T0_NS, joint_msgs, json_mcap, make_log, mcap_bytes
from sqlalchemy import select
from svc_helpers import READ, auth, make_settings
from upload_checks import check_log_invariant, counts, stored_file

from prism_core.logs import schema as S
from prism_core.logs.convert import trajectory_to_log
from prism_core.scenarios import get_scenario
from services.api.app import create_app
from services.store.db import make_engine, session_factory
from services.store.models import LogImportRow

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
    check_log_invariant(settings.db_url)  # after every test: no trajectory from a log without its file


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

    assert stored_file(settings.db_url, log["sha256"]) == data
    engine = make_engine(settings.db_url)
    with session_factory(engine)() as s:
        link = s.scalars(select(LogImportRow)).one()
        assert link.trajectory_id == body["id"] and link.options["rate_hz"] == 50.0
        assert link.options["scenario"] == "block_brake" and link.summary["encoding"] == encoding
    engine.dispose()
    # the stored trajectory reads back like any other
    got = client.get(f"/v1/trajectories/{body['id']}", headers=auth(READ)).json()
    assert got["n_states"] == body["n_states"] and got["source"] == "uploaded"

    again = post(client, data)
    assert again.status_code == 200 and again.json()["id"] == body["id"] and again.json()["created"] is False
    assert again.json()["log"] == log
    assert counts(settings.db_url) == (1, 1, 1, 1)


def test_same_file_with_other_options_is_another_trajectory_of_the_same_file(client, settings, block_logs):
    data = block_logs["ros2"]
    first = post(client, data).json()
    explicit = post(client, data, rate_hz="50")  # the default spelled out: the same upload
    assert explicit.status_code == 200 and explicit.json()["id"] == first["id"]
    other = post(client, data, rate_hz="25")
    assert other.status_code == 201, other.text
    assert other.json()["id"] != first["id"] and other.json()["log"]["rate_hz"] == 25.0
    assert other.json()["log"]["sha256"] == first["log"]["sha256"]
    scened = post(client, data, scene=json.dumps({"note": "x"}))
    assert scened.status_code == 201 and scened.json()["id"] not in (first["id"], other.json()["id"])
    assert counts(settings.db_url) == (3, 1, 3, 1)  # one file, stored once, three imports of it


def test_a_known_upload_is_answered_without_reading_the_file_again(client, block_logs, monkeypatch):
    from services.api.routes import mcap as route

    assert post(client, block_logs["json"]).status_code == 201
    calls = []
    real = route.import_log
    monkeypatch.setattr(route, "import_log", lambda *a, **kw: calls.append(1) or real(*a, **kw))
    again = post(client, block_logs["json"])
    assert again.status_code == 200 and again.json()["created"] is False and calls == []


def test_a_file_cut_short_is_stored_up_to_its_last_message(client, settings, block_logs):
    data = block_logs["json"]
    r = post(client, data[: len(data) * 3 // 4])
    assert r.status_code == 201, r.text
    log = r.json()["log"]
    assert log["truncated"] is True and any("the upload 'run.mcap' is truncated" in n for n in log["notes"])
    assert counts(settings.db_url) == (1, 1, 1, 1)


def test_extra_joints_are_reported_and_rate_can_be_chosen(client):
    log = make_log(n=200, rate=100.0, names=("x", "wrist"), base=False, phases=False)
    r = post(client, mcap_bytes(log, "json"), rate_hz="25")
    assert r.status_code == 201, r.text
    assert r.json()["log"]["extra_joints"] == ["wrist"] and r.json()["log"]["rate_hz"] == 25.0


def _truncated(block_logs) -> bytes:
    return block_logs["json"][:60]  # before any message


def _nan() -> bytes:
    msgs = joint_msgs(names=("x",))
    msgs[9][1]["position"][0] = math.nan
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
    "nan": (lambda b: _nan(), {}, "NaN or infinite value on /joint_states"),
    "too_short": (
        lambda b: json_mcap({"/joint_states": (S.JOINT_STATE, joint_msgs(n=10, names=("x",)))}),
        {},
        "log too short",
    ),
    "unknown_scenario": (lambda b: b["json"], {"scenario": "no_such"}, "unknown scenario 'no_such'"),
    "bad_scene_json": (lambda b: b["json"], {"scene": "{nope"}, "scene is not valid JSON"),
    "scene_not_object": (lambda b: b["json"], {"scene": "[1, 2]"}, "scene must be a JSON object"),
    "rate_above_the_control_rate": (lambda b: b["json"], {"rate_hz": "60"}, "rate_hz must be at most 50 Hz"),
    "bomb": (lambda b: _bomb(), {}, "the upload 'run.mcap' decompresses to more than"),
}


def _bomb() -> bytes:
    from logs_corpus import broken

    return next(c.data for c in broken() if c.name == "a decompression bomb")


@pytest.mark.parametrize("reason", sorted(REJECTIONS))
def test_rejected_log_is_422_naming_the_problem_and_stores_nothing(client, settings, block_logs, reason):
    make, form, expect = REJECTIONS[reason]
    r = post(client, make(block_logs), **form)
    assert r.status_code == 422, r.text
    assert expect in r.json()["detail"], r.json()
    assert counts(settings.db_url) == (0, 0, 0, 0)


@pytest.mark.parametrize("rate", ["-5", "0", "nan", "5000"])
def test_rate_outside_its_bounds_is_422_naming_it(client, settings, block_logs, rate):
    r = post(client, block_logs["json"], rate_hz=rate)
    assert r.status_code == 422, r.text
    assert any(e["loc"][-1] == "rate_hz" for e in r.json()["detail"]), r.json()
    assert counts(settings.db_url) == (0, 0, 0, 0)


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
    assert counts(settings.db_url) == (0, 0, 0, 0)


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
    sc = get_scenario("g1_conveyor")
    traj = sc.nominal(2)
    data = mcap_bytes(trajectory_to_log(traj, sc), "ros2")
    return data, json.dumps(sc.log_adapter().log_scene(traj)), sc.log_adapter().joint_names()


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
    check_log_invariant(settings.db_url)


@pytest.mark.g1
def test_g1_scene_of_poses_only_is_enough(settings, g1_log):
    data, scene_text, _ = g1_log
    scene = json.loads(scene_text)
    poses = {k: scene[k] for k in ("cart", "cart_height", "place_kind", "place", "place_height")}
    with TestClient(create_app(settings.model_copy(update={"max_upload_bytes": 64 << 20}))) as client:
        r = post(
            client,
            data,
            scenario="g1_conveyor",
            scene=json.dumps({**poses, "grasp_time": scene["grasp_time"]}),
        )
        assert r.status_code == 201, r.text
        notes = r.json()["log"]["notes"]
        assert any("no object pose: the object lay where the right hand takes it" in n for n in notes)
        bare = post(client, data, scenario="g1_conveyor", scene=json.dumps(poses))
        assert bare.status_code == 201, bare.text
        assert any("the object is never held" in n for n in bare.json()["log"]["notes"])
    check_log_invariant(settings.db_url)


G1_BAD_SCENES = {
    "grasp_time 'soon'": ({"grasp_time": "soon"}, "field 'grasp_time' must be a finite number"),
    "cart of two numbers": ({"cart": [1.0, 2.0]}, "field 'cart' must be [x, y, yaw]"),
    "cart height 50 m": ({"cart_height": 50}, "field 'cart_height' must be within [0, 3] m"),
    "a bool for a number": ({"place": [1.0, True, 0.0]}, "field 'place'[1] must be a finite number"),
    "place kind": ({"place_kind": "bench"}, "field 'place_kind' must be one of table, shelf"),
    "release before grasp": ({"grasp_time": 5.0, "release_time": 2.0}, "must be after grasp_time"),
    "no furniture": (None, "g1_conveyor scene lacks cart, cart_height"),
}


@pytest.mark.g1
@pytest.mark.parametrize("case", sorted(G1_BAD_SCENES))
def test_g1_scene_numbers_are_checked_before_the_file_is_read(settings, g1_log, case):
    data, scene_text, _ = g1_log
    edit, expect = G1_BAD_SCENES[case]
    scene = {} if edit is None else {**json.loads(scene_text), **edit}
    with TestClient(create_app(settings.model_copy(update={"max_upload_bytes": 64 << 20}))) as client:
        r = post(client, data, scenario="g1_conveyor", scene=json.dumps(scene))
    assert r.status_code == 422, r.text
    assert expect in r.json()["detail"]
    assert counts(settings.db_url) == (0, 0, 0, 0)

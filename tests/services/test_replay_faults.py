"""Replays through faults, with real worker processes (tests/services/faulty_worker.py): a full
disk fails a render for now, not for good, and it is rendered once space is back; a worker killed
while rendering, or between RQ's dequeue and the job's start, makes the replay available again
within the lease (not after job_timeout + lease); no temporary directory is left behind; a read
key never sees the encoder's command line. Each failed on the code before."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient
from rq import Queue
from svc_helpers import READ, SMALL, WRITE, auth, drive_in_process, make_settings
from svc_procs import FaultyWorker, service_env, wait_until

from services import replay_recovery
from services.api.app import create_app
from services.redis_client import redis_client

pytestmark = [pytest.mark.services, pytest.mark.slow]  # a campaign, then worker processes: ~40 s each
LEASE_TTL = 2.0
JOB_TIMEOUT = 60


@pytest.fixture
def settings(pg_empty, redis_url, tmp_path):
    return make_settings(pg_empty, redis_url, tmp_path, lease_ttl=LEASE_TTL, job_timeout=JOB_TIMEOUT)


@pytest.fixture
def worker_env(settings, tmp_path):
    tmp = tmp_path / "worker-tmp"  # the workers' temp dir: what they leave behind is seen here
    tmp.mkdir()
    env = service_env(
        settings.db_url,
        settings.redis_url,
        tmp_path,
        PRISM_QUEUE_NAME=settings.queue_name,
        PRISM_LEASE_TTL=str(LEASE_TTL),
        PRISM_JOB_TIMEOUT=str(JOB_TIMEOUT),
        MUJOCO_GL="egl",
        TMPDIR=str(tmp),
    )
    return env, tmp


def _a_label(c: TestClient, settings) -> str:
    body = {"scenario": "block_brake", "seeds": list(range(8)), "config": SMALL}
    cid = c.post("/v1/campaigns", headers=auth(WRITE), json=body).json()["id"]
    drive_in_process(settings)
    label = c.get(f"/v1/campaigns/{cid}/labels?safe=false&limit=1", headers=auth(READ)).json()["items"][0]
    return f"/v1/campaigns/{cid}/labels/{label['id']}/replay"


def _render(env, tmp_path, name: str, **faults: str) -> None:
    """One `prism worker --burst`: it takes the queued replay job and exits."""
    w = FaultyWorker(env, tmp_path / f"{name}.log", "--burst", **faults)
    assert w.wait() == 0, w.log.read_text()[-3000:]


def _no_internals(detail: str) -> None:
    for leak in ("ffmpeg", "FFMPEG", "Errno", "Traceback", "/tmp", "/dev", "site-packages", "-vcodec"):
        assert leak not in detail, detail


def test_a_replay_failed_on_a_full_disk_is_rendered_once_space_is_back(
    settings, worker_env, tmp_path, monkeypatch
):
    # the API's retry policy, sped up (from a worker's last commit to the next request here is far
    # less than these waits, however loaded the machine)
    monkeypatch.setattr(replay_recovery, "FIRST_RETRY_S", 8.0)
    monkeypatch.setattr(replay_recovery, "COME_BACK_S", 8.0)
    monkeypatch.setattr(replay_recovery, "AUTO_RETRIES", 2)
    env, tmp = worker_env
    full = tmp_path / "the-disk-is-full"
    full.touch()
    with TestClient(create_app(settings)) as c:
        url = _a_label(c, settings)
        assert c.get(url, headers=auth(READ)).status_code == 202

        _render(env, tmp_path, "full-1", PRISM_TEST_DISK_FULL=str(full))
        first = c.get(url, headers=auth(READ))
        # failed for now: the viewer keeps polling, the render is tried again (on main: 409 for good)
        assert first.status_code == 202, first.text
        assert "temporary reason" in first.json()["detail"] and float(first.headers["retry-after"]) > 0
        _no_internals(first.json()["detail"])

        time.sleep(float(first.headers["retry-after"]))
        again = c.get(url, headers=auth(READ))  # the wait is over: queued again
        assert again.status_code == 202 and again.json()["status"] == "queued", again.text
        _render(env, tmp_path, "full-2", PRISM_TEST_DISK_FULL=str(full))
        gave_up = c.get(url, headers=auth(READ))  # the automatic retries are spent: come back later
        assert gave_up.status_code == 503, gave_up.text
        assert int(gave_up.headers["retry-after"]) >= 1 and "tried again" in gave_up.json()["detail"]
        _no_internals(gave_up.json()["detail"])

        full.unlink()  # space is back
        time.sleep(int(gave_up.headers["retry-after"]))
        back = c.get(url, headers=auth(READ))
        assert back.status_code == 202 and back.json()["status"] == "queued", back.text
        _render(env, tmp_path, "space-back")
        video = c.get(url, headers=auth(READ))
        assert video.status_code == 200 and video.headers["content-type"] == "video/mp4", video.text
        assert video.content[4:8] == b"ftyp"
    assert not list(tmp.glob("prism-replay-*"))  # every render's directory removed, failed or not


@pytest.mark.parametrize("moment", ["rendering", "dequeued"])
def test_a_worker_killed_with_a_replay_makes_it_available_again_within_the_lease(
    settings, worker_env, tmp_path, moment
):
    env, tmp = worker_env
    redis = redis_client(settings)
    replays = Queue(f"{settings.queue_name}-replay", connection=redis)
    try:
        with TestClient(create_app(settings)) as c:
            url = _a_label(c, settings)
            assert c.get(url, headers=auth(READ)).status_code == 202
            victim = FaultyWorker(env, tmp_path / "victim.log", PRISM_TEST_STALL=moment)
            try:
                wait_until(victim.handed, "the worker to take the replay", limit=120)
                assert replays.count == 0  # the job is the victim's now
                if moment == "rendering":
                    assert c.get(url, headers=auth(READ)).json()["status"] == "rendering"
                    assert list(tmp.glob("prism-replay-*"))  # its render directory exists
            finally:
                victim.kill()
            killed = time.monotonic()

            def queued_again() -> bool:
                r = c.get(url, headers=auth(READ))
                assert r.status_code == 202, r.text
                return replays.count == 1

            # bounded well below job_timeout + lease, what it took before
            wait_until(queued_again, "the replay to be queued again", limit=JOB_TIMEOUT / 2, every=0.2)
            print(f"\n[{moment}] replay queued again {time.monotonic() - killed:.1f} s after the kill")
            _render(env, tmp_path, "rescuer")
            video = c.get(url, headers=auth(READ))
            assert video.status_code == 200 and video.content[4:8] == b"ftyp", video.text
        assert not list(tmp.glob("prism-replay-*"))  # the killed render's directory was swept
    finally:
        redis.close()

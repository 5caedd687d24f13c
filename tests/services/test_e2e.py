"""End to end: PostgreSQL, Redis, `prism api`, `prism trainer` and two `prism worker` processes run a
small campaign to the end while the test polls it over HTTP like a user."""

from __future__ import annotations

import httpx
import pytest
from svc_helpers import READ, SMALL, WRITE, auth, stored_labels
from svc_procs import Proc, free_port, service_env, wait_until

pytestmark = [pytest.mark.services, pytest.mark.slow]  # a campaign through real processes


def test_campaign_completes_through_real_processes(pg_empty, redis_url, tmp_path):
    env = service_env(pg_empty, redis_url, tmp_path)
    port = free_port()
    procs = [
        Proc(["api", "--host", "127.0.0.1", "--port", str(port)], env, tmp_path / "api.log"),
        Proc(["trainer"], env, tmp_path / "trainer.log"),
        Proc(["worker"], env, tmp_path / "worker1.log"),
        Proc(["worker"], env, tmp_path / "worker2.log"),
    ]
    base = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=base, timeout=10) as http:
            wait_until(lambda: _ready(http), "the API to answer /readyz")
            r = http.post(
                "/v1/campaigns", headers=auth(WRITE), json={"scenario": "block_brake", "config": SMALL}
            )
            assert r.status_code == 201, r.text
            cid = r.json()["id"]
            seen: set[str] = set()

            def finished():
                body = http.get(f"/v1/campaigns/{cid}", headers=auth(READ)).json()
                seen.add(body["status"])
                return body if body["status"] != "active" else None

            detail = wait_until(finished, "the campaign to finish", limit=240)
            assert detail["status"] == "done", detail
            assert [row["k"] for row in detail["iterations"]] == [0, 1]
            assert detail["chunks"]["failed"] == 0 and detail["chunks"]["queued"] == 0
            labels = http.get(f"/v1/campaigns/{cid}/labels?limit=1000", headers=auth(READ)).json()
            keys = {(x["trajectory_id"], x["state_index"], x["dr_seed"]) for x in labels["items"]}
            assert len(keys) == labels["total"] == detail["labels"] > 0
            assert http.get(f"/v1/campaigns/{cid}/monitor", headers=auth(READ)).status_code == 200
            metrics = http.get("/metrics").text
            assert stored_labels(metrics) == detail["labels"]
    finally:
        for p in procs:
            p.stop()


def _ready(http: httpx.Client) -> bool:
    try:
        return http.get("/readyz").status_code == 200
    except httpx.TransportError:
        return False

"""`prism campaign list` / `prism campaign status ID` against a real `prism api` process: the tables
show the campaign and its counters; an unreachable API, a refused key and an unknown id exit 2 with
a clear message."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import httpx
import pytest
from monitor_fixtures import block_brake_monitor
from rich.console import Console
from svc_helpers import READ, WRITE
from svc_procs import ROOT, Proc, api_ready, free_port, service_env, wait_until

from prism_core.finite import finite_or_none
from services.campaign_cli import iteration_table
from services.store.db import make_engine, session_factory
from services.store.models import MonitorRow

pytestmark = pytest.mark.services


@pytest.fixture(scope="module")
def api(tmp_path_factory, redis_url):
    data = tmp_path_factory.mktemp("campaign_cli_api")
    env = service_env(f"sqlite:///{data / 'prism.db'}", redis_url, data)
    port = free_port()
    proc = Proc(["api", "--host", "127.0.0.1", "--port", str(port)], env, data / "api.log")
    base = f"http://127.0.0.1:{port}"
    try:
        wait_until(lambda: api_ready(base), "the API to answer /readyz", limit=60)
        r = httpx.post(
            base + "/v1/campaigns",
            headers={"Authorization": f"Bearer {WRITE}"},
            json={"scenario": "block_brake", "name": "cli-listed"},
            timeout=60,
        )
        assert r.status_code == 201, r.text
        yield base, r.json()["id"], data / "prism.db"
    finally:
        proc.stop()


def prism(*args: str, key: str | None = READ) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PRISM_")}
    env["PYTHONPATH"] = str(ROOT)
    if key:
        env["PRISM_API_KEY"] = key
    env["COLUMNS"] = "200"
    return subprocess.run(
        [sys.executable, "-m", "services.cli", "campaign", *args],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_list_shows_the_campaign_with_its_counters(api):
    base, cid, _ = api
    r = prism("list", "--url", base)
    assert r.returncode == 0, r.stderr
    row = next(line for line in r.stdout.splitlines() if "cli-listed" in line)
    assert "block_brake" in row and str(cid) in row
    assert "campaigns (1 of 1)" in r.stdout
    listed = json.loads(prism("list", "--url", base, "--json").stdout)
    assert [c["id"] for c in listed["items"]] == [cid]


def test_status_shows_one_campaign_and_json_matches_the_api(api):
    base, cid, _ = api
    r = prism("status", str(cid), "--url", base)
    assert r.returncode == 0, r.stderr
    assert f"campaign {cid} cli-listed" in r.stdout and "block_brake (v" in r.stdout
    body = json.loads(prism("status", str(cid), "--url", base, "--json").stdout)
    assert body["id"] == cid and body["name"] == "cli-listed" and "chunks" in body
    assert "none yet" in next(line for line in r.stdout.splitlines() if "monitor" in line)


def test_status_names_the_latest_monitors_epochs_and_best_epoch(api):
    base, _, db = api
    r = httpx.post(
        base + "/v1/campaigns",
        headers={"Authorization": f"Bearer {WRITE}"},
        json={"scenario": "block_brake", "name": "cli-trained"},
        timeout=60,
    )
    cid = r.json()["id"]
    # a real monitor's metrics, stored as the campaign store stores them (seeds with unsafe states)
    mon = block_brake_monitor((0, 1, 8, 27), max_epochs=60)
    engine = make_engine(f"sqlite:///{db}")
    with session_factory(engine)() as s:
        metrics = finite_or_none(dict(mon.metrics))
        s.add(MonitorRow(campaign_id=cid, iteration=0, onnx=b"", model=b"", metrics=metrics))
        s.commit()
    engine.dispose()
    epochs, best = round(mon.metrics["epochs"][0]), mon.metrics["best_epoch"][0]
    assert 0 < best <= epochs <= 60
    out = prism("status", str(cid), "--url", base)
    assert out.returncode == 0, out.stderr
    line = next(x for x in out.stdout.splitlines() if "monitor" in x)
    assert f"iteration 0: {epochs} epochs, best epoch {best}" in line


def test_unknown_id_refused_key_and_unreachable_api_exit_2(api):
    base, _, _ = api
    missing = prism("status", "999999", "--url", base)
    assert missing.returncode == 2 and "404" in missing.stderr
    refused = prism("list", "--url", base, key="not-a-key")
    assert refused.returncode == 2 and "refused the API key (401)" in refused.stderr
    nokey = prism("list", "--url", base, key=None)
    assert nokey.returncode == 2 and "no API key" in nokey.stderr
    down = prism("list", "--url", f"http://127.0.0.1:{free_port()}")
    assert down.returncode == 2 and "cannot reach the coordinator" in down.stderr
    assert "Traceback" not in down.stderr + refused.stderr + missing.stderr


def test_the_iterations_table_fits_80_columns_with_table_1s_names():
    """A stored iteration row has ~37 fields; all of them at 80 columns were slivers with no names."""
    row = {name: 0.5 for name in ("safe_acc", "unsafe_acc", "auroc", "unsafe_ratio", "vstop_brier")}
    row |= {f"extra_field_{i}": i for i in range(30)} | {"k": 1, "n_labels": 145, "n_rollouts": 146}
    console = Console(width=80, record=True)
    console.print(iteration_table([row]))
    text = console.export_text()
    assert max(len(line) for line in text.splitlines()) <= 80
    for name in ("k", "n_labels", "n_rollouts", "unsafe_ratio", "safe_acc", "unsafe_acc", "auroc"):
        assert f" {name} " in text, text
    assert "145" in text and "extra_field" not in text and "--json" in text

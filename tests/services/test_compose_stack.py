"""The shipped docker-compose.yml run for real: built (offline if need be, scripts/compose-images),
started with three workers, campaigns driven over HTTP, then broken container by container.

Runs wherever a docker engine answers (`make test` and `make test-compose`; `.ci/run` installs and
starts one from Debian's packages first); without one it skips saying what is missing, and
PRISM_COMPOSE_TEST=0 opts out on purpose, also saying so. Its own project name, env file and API
port, so a stack the user runs from this checkout is never touched. Timings are printed (run with
-s to see them), never asserted."""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from svc_procs import ROOT, free_port, wait_until

# a cold build (debootstrap, stand-ins, wheelhouse) alone can take 15 min on two cores
pytestmark = [pytest.mark.services, pytest.mark.slow, pytest.mark.compose, pytest.mark.timeout(3600)]

PROJECT = "prism-ctest"
WHEELHOUSE_PORT = os.environ.get("PRISM_WHEELHOUSE_PORT", "38571")  # scripts/compose-images' default
BLOCK = {"n0": 2, "n_i": 1, "iterations": 1, "n_val": 1, "n_test": 1, "monitor": {"max_epochs": 20}}
# the fault campaign: G1 states every 2 steps, ~9 000 labels in chunks of ~8 s (block_brake's
# label in ~3 ms, its chunks finish before a kill lands); minutes of labeling to break things in
FAULTED = {
    "n0": 8, "n_i": 1, "iterations": 0, "n_val": 1, "n_test": 1,
    "init_stride": 2, "val_stride": 2, "test_stride": 2, "monitor": {"max_epochs": 5},
}  # fmt: skip
G1_TINY = {
    "n0": 1, "n_i": 1, "iterations": 0, "n_val": 1, "n_test": 1,
    "init_stride": 400, "val_stride": 400, "test_stride": 400, "monitor": {"max_epochs": 5},
}  # fmt: skip


def _compose_cli() -> list[str] | None:
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    if (
        shutil.which("docker")
        and subprocess.run(["docker", "compose", "version"], capture_output=True).returncode == 0
    ):
        return ["docker", "compose"]
    return None


def _skip_reason() -> str | None:
    if not shutil.which("docker"):
        return (
            "no container engine: the docker CLI is not installed (apt-get install docker.io docker-compose)"
        )
    if _compose_cli() is None:
        return "no compose: neither docker-compose nor `docker compose` is installed"
    if subprocess.run(["docker", "info"], capture_output=True).returncode != 0:
        return "no container engine: `docker info` fails (is dockerd running?)"
    if os.environ.get("PRISM_COMPOSE_TEST") == "0":
        return "PRISM_COMPOSE_TEST=0 opts out of the compose stack test (~6 min warm, ~20 min cold)"
    return None


SKIP = _skip_reason()
if SKIP:
    pytestmark.append(pytest.mark.skip(reason=SKIP))


def _report(what: str, seconds: float | str) -> None:
    shown = f"{seconds:.1f} s" if isinstance(seconds, float) else seconds
    print(f"[compose] {what}: {shown}", flush=True)


class Stack:
    def __init__(self, env_file: Path, port: int) -> None:
        self.base = [*(_compose_cli() or []), "--env-file", str(env_file), "-p", PROJECT]
        self.env_file = env_file
        self.url = f"http://127.0.0.1:{port}"
        self.key = dict(line.split("=", 1) for line in env_file.read_text().splitlines() if "=" in line)[
            "PRISM_API_KEYS"
        ].split(":")[0]
        self.http = httpx.Client(
            base_url=self.url, headers={"Authorization": f"Bearer {self.key}"}, timeout=30
        )

    def compose(self, *args: str, check: bool = True, timeout: float = 600) -> str:
        res = subprocess.run(
            [*self.base, *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout,
            env={k: v for k, v in os.environ.items() if not k.startswith("PRISM_")},
        )  # fmt: skip
        if check and res.returncode != 0:
            raise AssertionError(f"compose {' '.join(args)} failed:\n{res.stdout}\n{res.stderr}")
        return res.stdout + res.stderr

    def container_ids(self, service: str) -> list[str]:
        return self.compose("ps", "-q", service).split()

    def sql(self, query: str) -> str:
        out = self.compose("exec", "-T", "postgres", "psql", "-U", "prism", "-d", "prism", "-At", "-c", query)
        return out.strip()

    def inspect(self, cid: str, fmt: str) -> str:
        return subprocess.run(
            ["docker", "inspect", "-f", fmt, cid], capture_output=True, text=True, check=True
        ).stdout.strip()

    def ready(self) -> bool:
        try:
            return httpx.get(f"{self.url}/readyz", timeout=3).status_code == 200
        except httpx.HTTPError:
            return False

    def campaign(self, scenario: str, config: dict) -> int:
        r = self.http.post("/v1/campaigns", json={"scenario": scenario, "config": config})
        assert r.status_code == 201, r.text
        return int(r.json()["id"])

    def status(self, cid: int) -> dict:
        try:
            r = self.http.get(f"/v1/campaigns/{cid}")
        except httpx.HTTPError:  # the API may be restarting with the database
            return {"status": "unknown"}
        return r.json() if r.status_code == 200 else {"status": "unknown"}

    def wait_done(self, cid: int, limit: float) -> dict:
        body = wait_until(
            lambda: (b := self.status(cid))["status"] not in ("active", "unknown") and b,
            f"campaign {cid} to finish", limit=limit, every=1.0,
        )  # fmt: skip
        assert body["status"] == "done", body
        return body

    def finished_chunks(self, cid: int) -> int:
        try:
            return int(self.sql(f"select count(*) from chunks where campaign_id={cid} and status='finished'"))
        except AssertionError:  # postgres restarting
            return -1


@pytest.fixture(scope="module")
def stack(tmp_path_factory) -> Iterator[Stack]:
    mirror = os.environ.get("PRISM_ASSETS", "")
    assert mirror and (Path(mirror) / "unitree_g1").is_dir(), "PRISM_ASSETS must name the G1 mirror"
    tmp = tmp_path_factory.mktemp("compose")
    env_file = tmp / "compose.env"
    port = free_port()
    env_file.write_text(
        f"PRISM_API_KEYS={secrets.token_hex(16)}:write\nPRISM_DB_PASSWORD={secrets.token_hex(16)}\n"
        f"PRISM_REDIS_PASSWORD={secrets.token_hex(16)}\nPRISM_API_PORT={port}\n"
        f"PRISM_ASSETS_HOST={Path(mirror).resolve()}\n"
    )
    s = Stack(env_file, port)
    s.compose("down", "-v", "--remove-orphans", check=False)
    t0 = time.monotonic()
    build = subprocess.run(
        [str(ROOT / "scripts" / "compose-images")], cwd=ROOT, capture_output=True, text=True
    )
    assert build.returncode == 0, build.stderr[-3000:]
    _report("scripts/compose-images (bases, wheelhouse, prism:latest)", time.monotonic() - t0)
    for line in build.stderr.splitlines():
        if line.startswith("compose-images: done"):
            _report("  of which", line.removeprefix("compose-images: done: "))
    t0 = time.monotonic()
    # no --build: offline the image is compose-images' (its build reaches the wheelhouse)
    s.compose("up", "-d", "--no-build", "--scale", "worker=3", timeout=900)
    _report("up --scale worker=3 (containers created, init services run)", time.monotonic() - t0)
    wait_until(s.ready, "the API to be ready", limit=180, every=0.5)
    _report("up until /readyz answers 200", time.monotonic() - t0)
    try:
        yield s
    finally:
        s.http.close()
        logs = s.compose("logs", "--no-color", "--tail", "40", check=False)
        (tmp / "compose.log").write_text(logs)
        s.compose("down", "-v", "--remove-orphans", check=False)


def test_code_edit_rebuilds_in_seconds(stack, tmp_path):
    """The dependency layers are reused: a copy of the context with one edited module rebuilds
    only the code layers."""
    ctx = tmp_path / "ctx"
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()  # fmt: skip
    for f in files:
        if (ROOT / f).is_file():
            (ctx / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, ctx / f)
    with (ctx / "services" / "__init__.py").open("a") as fh:
        fh.write(f"\n# edit {secrets.token_hex(4)}\n")
    t0 = time.monotonic()
    out = subprocess.run(
        # the build arguments of scripts/compose-images: with the same cache key the locked layers
        # are reused and pip never runs (were it to run, the wheelhouse is not served: it fails)
        ["docker", "build", "--network", "host", "--build-arg", "PIP_NO_INDEX=1",
         "--build-arg", f"PIP_FIND_LINKS=http://127.0.0.1:{WHEELHOUSE_PORT}/",
         "-t", "prism:edit-check", str(ctx)],
        capture_output=True, text=True,
    )  # fmt: skip
    took = time.monotonic() - t0
    subprocess.run(["docker", "rmi", "prism:edit-check"], capture_output=True)
    assert out.returncode == 0, out.stderr[-2000:]
    _report("rebuild after a code edit", took)
    # the locked dependencies came from the cache, not from pip
    assert "Using cache" in out.stdout and "Collecting" not in out.stdout, out.stdout[-3000:]


def test_the_stack_serves_campaigns_with_three_workers(stack):
    ui = httpx.get(f"{stack.url}/ui/", timeout=10)
    docs = httpx.get(f"{stack.url}/docs", timeout=10)
    metrics = httpx.get(f"{stack.url}/metrics", timeout=10)
    assert ui.status_code == docs.status_code == metrics.status_code == 200
    assert "prism_labels_total" in metrics.text
    assert httpx.get(f"{stack.url}/v1/campaigns", timeout=10).status_code == 401  # no key, no data

    t0 = time.monotonic()
    block = stack.campaign("block_brake", BLOCK)
    g1 = stack.campaign("g1_conveyor", G1_TINY)
    for cid, limit in ((block, 600), (g1, 900)):
        body = stack.wait_done(cid, limit)
        labels = stack.sql(f"select count(*) from labels where campaign_id={cid}")
        _report(f"campaign {cid} ({body['scenario']}) done, {labels} labels", time.monotonic() - t0)
    hosts = {
        w.split(":")[0]
        for w in stack.sql(f"select distinct worker from chunks where campaign_id in ({block},{g1})").split()
    }
    containers = {stack.inspect(c, "{{.Config.Hostname}}") for c in stack.container_ids("worker")}
    assert len(containers) == 3 and containers <= hosts, (containers, hosts)
    _report("workers that took chunks", f"{len(hosts & containers)} of 3")


def test_redis_and_postgres_refuse_clients_without_the_password(stack):
    out = stack.compose("exec", "-T", "redis", "sh", "-c", "REDISCLI_AUTH= redis-cli ping", check=False)
    assert "NOAUTH" in out, out
    out = stack.compose(
        "exec", "-T", "api", "python", "-c",
        "import psycopg; psycopg.connect('host=postgres user=prism dbname=prism password=wrong')",
        check=False,
    )  # fmt: skip
    assert "password authentication failed" in out, out
    # nothing but the API is published, and only on loopback
    ports = {
        s: stack.compose("port", s, p, check=False).strip()
        for s, p in (("redis", "6379"), ("postgres", "5432"))
    }
    assert not any(":" in v for v in ports.values()), ports
    api_port = stack.compose("port", "api", "8000").strip()
    assert api_port.startswith("127.0.0.1:"), api_port


def _recovery(stack: Stack, cid: int, what: str, fault: Callable[[], object]) -> None:
    """Apply ``fault`` and time until one more chunk of ``cid`` finishes (labeling resumed)."""
    before = stack.finished_chunks(cid)
    t0 = time.monotonic()
    fault()
    took = time.monotonic() - t0
    wait_until(lambda: stack.finished_chunks(cid) > before or stack.status(cid)["status"] == "done",
               f"labeling to resume after {what}", limit=300, every=0.5)  # fmt: skip
    _report(f"{what}: the fault took {took:.1f} s, labeling resumed after", time.monotonic() - t0)


def _stop_trainer_and_start_it(stack: Stack) -> None:
    """`stop` sends SIGTERM: the trainer leaves at once, exit 0 (not killed at the grace period)."""
    [trainer] = stack.container_ids("trainer")
    t0 = time.monotonic()
    stack.compose("stop", "trainer")
    _report("trainer stopped by SIGTERM in", time.monotonic() - t0)
    assert stack.inspect(trainer, "{{.State.ExitCode}}") == "0"
    stack.compose("start", "trainer")


def test_faults_on_containers_lose_and_duplicate_no_label(stack):
    api_ids, trainer_ids = stack.container_ids("api"), stack.container_ids("trainer")
    init_started = {
        s: stack.inspect(stack.container_ids(s)[0], "{{.State.StartedAt}}") for s in ("migrate", "assets")
    }
    cid = stack.campaign("g1_conveyor", FAULTED)
    t0 = time.monotonic()

    def running_chunk() -> str | None:
        row = stack.sql(
            f"select id, worker from chunks where campaign_id={cid} and kind='label' and status='started' "
            "limit 1"
        )
        return row or None

    def worker_on(host: str) -> str:
        [c] = [c for c in stack.container_ids("worker") if stack.inspect(c, "{{.Config.Hostname}}") == host]
        return c

    doomed, worker = wait_until(running_chunk, "a label chunk to start", limit=300, every=0.3).split("|")
    victim = worker_on(worker.split(":")[0])
    killed_at: list[str] = []

    def kill_victim() -> None:
        subprocess.run(["docker", "kill", victim])
        killed_at.append(stack.sql("select now()"))  # the database's clock, as finished_at is

    _recovery(stack, cid, "docker kill of a worker mid-chunk", kill_victim)
    # a crash (the process killed from outside, as the OOM killer does) is restarted by the policy
    crashed = next(c for c in stack.container_ids("worker") if c != victim)
    pid = stack.inspect(crashed, "{{.State.Pid}}")
    _recovery(
        stack, cid, "a worker's process SIGKILLed", lambda: subprocess.run(["kill", "-9", pid], check=True)
    )
    wait_until(lambda: stack.inspect(crashed, "{{.RestartCount}} {{.State.Running}}") == "1 true",
               "the crashed worker to be restarted by its restart policy", limit=60)  # fmt: skip
    stack.compose("up", "-d", "--no-deps", "--scale", "worker=3", "worker")  # bring the killed one back
    _recovery(stack, cid, "Redis restarted", lambda: stack.compose("restart", "redis"))
    _recovery(stack, cid, "trainer stopped and started", lambda: _stop_trainer_and_start_it(stack))
    _recovery(stack, cid, "PostgreSQL restarted", lambda: stack.compose("restart", "postgres"))
    _recovery(
        stack,
        cid,
        "scaled to 1 worker",
        lambda: stack.compose("up", "-d", "--no-deps", "--scale", "worker=1", "worker"),
    )
    _recovery(
        stack,
        cid,
        "scaled to 4 workers",
        lambda: stack.compose("up", "-d", "--no-deps", "--scale", "worker=4", "worker"),
    )
    body = stack.wait_done(cid, 900)
    _report(f"faulted campaign {cid} done", time.monotonic() - t0)

    # checked in the database: every requested label stored exactly once, every chunk finished
    requested = int(stack.sql(
        "select count(*) from (select distinct e::text from chunks c, json_array_elements(c.items) e "
        f"where c.campaign_id={cid} and c.kind='label') t"
    ))  # fmt: skip
    stored = int(stack.sql(f"select count(*) from labels where campaign_id={cid}"))
    distinct = int(
        stack.sql(f"select count(distinct (state_id, dr_seed)) from labels where campaign_id={cid}")
    )
    unfinished = int(
        stack.sql(f"select count(*) from chunks where campaign_id={cid} and status <> 'finished'")
    )
    retried = stack.sql(f"select count(*) from chunks where campaign_id={cid} and attempts > 1")
    counted = body.get("labels")
    _report("labels requested / stored / distinct", f"{requested} / {stored} / {distinct}")
    _report("chunks retried", retried)
    assert requested == stored == distinct and unfinished == 0
    # the chunk running when the worker was killed was started again (its lease lapsed) and
    # finished; unless the worker had committed it in the seconds `docker kill` took to land
    attempts, before_kill = stack.sql(
        f"select attempts, finished_at < '{killed_at[0]}'::timestamptz from chunks "
        f"where id={doomed} and status='finished'"
    ).split("|")
    fate = "committed before the kill landed" if before_kill == "t" else f"finished after {attempts} attempts"
    _report("the chunk running at the kill", fate)
    assert int(attempts) >= 2 or before_kill == "t", (attempts, before_kill)
    if counted is not None:
        assert counted == stored
    # scaling and restarts recreated neither the API nor the one-shot services
    assert stack.container_ids("api") == api_ids
    assert stack.container_ids("trainer") == trainer_ids
    for s, started in init_started.items():
        assert stack.inspect(stack.container_ids(s)[0], "{{.State.StartedAt}}") == started, s

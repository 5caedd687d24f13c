"""docker-compose.yml, checked statically (no docker engine here): roles, start order, Redis durability,
a scalable worker, healthchecks, and that every command and PRISM_ variable it uses exists."""

from __future__ import annotations

from pathlib import Path

import yaml
from typer.testing import CliRunner

from services.cli import app
from services.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]


def test_all_roles_are_present_and_built_from_the_dockerfile():
    assert set(SERVICES) == {"postgres", "redis", "migrate", "api", "trainer", "worker"}
    assert (ROOT / "Dockerfile").is_file()
    for name in ("migrate", "api", "trainer", "worker"):
        assert SERVICES[name]["build"] == "."


def test_start_order_waits_for_health_and_the_migration():
    assert SERVICES["migrate"]["depends_on"] == {"postgres": {"condition": "service_healthy"}}
    assert SERVICES["migrate"]["restart"] == "no"
    for name in ("api", "trainer", "worker"):
        deps = SERVICES[name]["depends_on"]
        assert deps["migrate"] == {"condition": "service_completed_successfully"}
        assert deps["redis"] == {"condition": "service_healthy"}
    for name in ("postgres", "redis", "api"):
        assert SERVICES[name]["healthcheck"]["test"], name


def test_redis_never_evicts_and_persists():
    cmd = " ".join(SERVICES["redis"]["command"])
    assert "--maxmemory-policy noeviction" in cmd
    assert "--appendonly yes" in cmd
    assert any(v.endswith(":/data") for v in SERVICES["redis"]["volumes"])


def test_worker_can_be_scaled():
    worker = SERVICES["worker"]
    assert "container_name" not in worker and "ports" not in worker


def test_commands_exist_and_env_names_are_settings():
    runner = CliRunner()
    for name in ("api", "trainer", "worker"):
        argv = SERVICES[name]["command"]
        assert argv[0] == "prism"
        # the same options, with --help appended: typer rejects an unknown option or command
        result = runner.invoke(app, [*argv[1:], "--help"])
        assert result.exit_code == 0, result.output
    assert SERVICES["migrate"]["command"] == ["alembic", "upgrade", "head"]
    assert (ROOT / "alembic.ini").is_file()
    fields = {f"PRISM_{f.upper()}" for f in Settings.model_fields}
    env = SERVICES["api"]["environment"]
    unknown = {k for k in env if k.startswith("PRISM_")} - fields - {"PRISM_ASSETS"}
    assert not unknown, f"compose sets PRISM_ variables the services do not read: {unknown}"
    assert env["PRISM_DATABASE_URL"].startswith("postgresql+psycopg://")
    assert "@postgres:" in env["PRISM_DATABASE_URL"] and "//redis:" in env["PRISM_REDIS_URL"]

"""docker-compose.yml, the Dockerfile and .dockerignore, checked statically (no docker engine here):
roles, start order, the G1 assets for every prism service, Redis durability, a scalable worker,
healthchecks, a reproducible image, and that every command and PRISM_ variable used exists."""

from __future__ import annotations

import fnmatch
import re
from pathlib import Path

import yaml
from typer.testing import CliRunner

from services.cli import app
from services.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]
INIT = "assets"  # the init service that fills the assets volume
PRISM = sorted(n for n, s in SERVICES.items() if s.get("command", [None])[0] == "prism")
SERVING = [n for n in PRISM if n != INIT]


def _defaults(text: str) -> str:
    """``${VAR:-default}`` -> default, as compose resolves it with VAR unset."""
    return re.sub(r"\$\{\w+:-([^}]*)\}", r"\1", text)


def _mount(spec: str) -> tuple[str, str, str]:
    """(source, target, mode) of a short-syntax volume; a ``${…}`` source is kept as written."""
    m = re.fullmatch(r"(\$\{[^}]*\}|[^:]+):([^:]+)(?::(\w+))?", spec)
    assert m, spec
    return m[1], m[2], m[3] or "rw"


def test_all_roles_are_present_and_built_from_the_dockerfile():
    assert set(SERVICES) == {"postgres", "redis", "migrate", "assets", "api", "trainer", "worker"}
    assert SERVING == ["api", "trainer", "worker"]
    assert (ROOT / "Dockerfile").is_file()
    for name in ("migrate", *PRISM):
        build = SERVICES[name]["build"]
        assert build["context"] == ".", name
        # the image records which commit it was built from (there is no .git inside)
        assert "PRISM_GIT_COMMIT" in build["args"], name


def test_start_order_waits_for_health_the_migration_and_the_assets():
    assert SERVICES["migrate"]["depends_on"] == {"postgres": {"condition": "service_healthy"}}
    for name in ("migrate", INIT):
        assert SERVICES[name]["restart"] == "no", name
    for name in SERVING:
        deps = SERVICES[name]["depends_on"]
        assert deps["migrate"] == {"condition": "service_completed_successfully"}
        assert deps[INIT] == {"condition": "service_completed_successfully"}
        assert deps["redis"] == {"condition": "service_healthy"}
    for name in ("postgres", "redis", "api"):
        assert SERVICES[name]["healthcheck"]["test"], name


def test_the_init_service_fetches_the_assets_into_a_shared_volume():
    init = SERVICES[INIT]
    argv = init["command"]
    assert argv[:3] == ["prism", "assets", "fetch"]
    into = argv[argv.index("--into") + 1]
    [(source, target, mode)] = [_mount(v) for v in init["volumes"]]
    assert target == into and mode == "rw"
    # by default a named volume (declared), overridable with a host directory for an offline mirror
    assert _defaults(source) in COMPOSE["volumes"]
    assert source.startswith("${PRISM_ASSETS_HOST:-")


def test_every_prism_service_mounts_the_assets_read_only_where_prism_assets_points():
    [(source, into, _)] = [_mount(v) for v in SERVICES[INIT]["volumes"]]
    for name in SERVING:
        service = SERVICES[name]
        target = service["environment"]["PRISM_ASSETS"]
        assert target == into, name
        assert (source, target, "ro") in [_mount(v) for v in service["volumes"]], name


def test_redis_never_evicts_and_persists():
    cmd = " ".join(SERVICES["redis"]["command"])
    assert "--maxmemory-policy noeviction" in cmd
    assert "--appendonly yes" in cmd
    assert any(v.endswith(":/data") for v in SERVICES["redis"]["volumes"])


def test_worker_can_be_scaled():
    worker = SERVICES["worker"]
    assert "container_name" not in worker and "ports" not in worker


def test_workers_can_render_replays_and_keep_the_shared_settings():
    env = COMPOSE["services"]["worker"]["environment"]
    assert env["MUJOCO_GL"] == "egl"
    # overriding the environment must not drop the settings every service shares
    assert env["PRISM_DATABASE_URL"] == COMPOSE["services"]["api"]["environment"]["PRISM_DATABASE_URL"]
    assert "PRISM_ASSETS" in env and "PRISM_REDIS_URL" in env
    runs = " ".join(i for i in _instructions() if i.startswith("RUN "))
    assert "libegl1" in runs and "libgl1-mesa-dri" in runs


def test_commands_exist_and_env_names_are_settings():
    runner = CliRunner()
    for name in PRISM:
        argv = SERVICES[name]["command"]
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


# --- Dockerfile ---


def _instructions() -> list[str]:
    """Dockerfile instructions, continuation lines joined, comments dropped."""
    text = re.sub(r"\\\n", " ", (ROOT / "Dockerfile").read_text())
    lines = (" ".join(line.split()) for line in text.splitlines())
    return [line for line in lines if line and not line.startswith("#")]


CODE = ("prism_core", "services", "migrations", "pyproject.toml", ".")


def test_dockerfile_pins_its_base_image():
    froms = [i for i in _instructions() if i.startswith("FROM ")]
    assert len(froms) == 1
    assert re.fullmatch(r"FROM python:3\.11\.\d+-slim-bookworm(@sha256:[0-9a-f]{64})?", froms[0]), froms


def test_dockerfile_installs_the_locks_before_any_code():
    ins = _instructions()
    copies = [(k, i.split()[1:-1]) for k, i in enumerate(ins) if i.startswith("COPY ")]
    first_code = min(k for k, sources in copies if set(sources) & set(CODE))

    def step(needle: str) -> int:
        [k] = [k for k, i in enumerate(ins) if i.startswith("RUN ") and needle in i]
        return k

    lock = step("pip install --require-hashes --no-deps -r requirements.lock")
    torch = step("pip install --require-hashes --no-deps -r requirements-torch.lock")
    assert lock < first_code and torch < first_code
    # what is copied before the dependency install is the lock files and nothing else
    for k, sources in copies:
        if k < lock:
            assert set(sources) <= {"requirements.lock", "requirements-torch.lock"}, sources
    code = step("pip install --no-deps --no-build-isolation .")
    assert code > max(k for k, sources in copies if set(sources) & set(CODE))
    # and no other pip install that could resolve an unpinned version
    pips = [c.strip() for i in ins if i.startswith("RUN ") for c in i[4:].split("&&") if "pip install" in c]
    assert sorted(pips) == [
        "pip install --no-deps --no-build-isolation .",
        "pip install --require-hashes --no-deps -r requirements-torch.lock",
        "pip install --require-hashes --no-deps -r requirements.lock",
    ]


def test_dockerfile_environment_provenance_and_user():
    ins = _instructions()
    env = " ".join(i for i in ins if i.startswith("ENV "))
    assert "MUJOCO_GL=disable" in env
    assert any(re.fullmatch(r"ARG PRISM_GIT_COMMIT(=.*)?", i) for i in ins)
    assert "PRISM_GIT_COMMIT=${PRISM_GIT_COMMIT}" in env
    users = [k for k, i in enumerate(ins) if i.startswith("USER ")]
    assert users, "the image must not run as root"
    assert ins[users[-1]].split()[1] not in ("root", "0")
    assert not any(i.startswith("RUN ") for i in ins[users[-1] :]), "nothing runs as root after USER"


def test_dockerignore_keeps_local_state_out_and_the_build_inputs_in():
    patterns = [
        p.strip() for p in (ROOT / ".dockerignore").read_text().splitlines() if p.strip() and p[0] != "#"
    ]
    for must in (".venv", ".git", "prism-report", "prism-data", "runs", "**/*.db", "**/__pycache__"):
        assert must in patterns, must
    needed = [
        "pyproject.toml",
        "README.md",
        "alembic.ini",
        "requirements.lock",
        "requirements-torch.lock",
        "prism_core",
        "services",
        "migrations",
        "prism_core/cli/__init__.py",
        "migrations/env.py",
    ]
    for path in needed:
        assert not any(fnmatch.fnmatch(path, p.removeprefix("**/")) for p in patterns), path

"""Per-process worker state, built once: settings, database engine, Redis, scenarios loaded."""

from __future__ import annotations

from dataclasses import dataclass

from redis import Redis
from sqlalchemy.orm import Session, sessionmaker

from prism_core.scenarios import get_scenario
from services.redis_client import redis_client
from services.settings import Settings
from services.store.db import make_engine, session_factory


@dataclass
class WorkerContext:
    settings: Settings
    sessions: sessionmaker[Session]
    redis: Redis


_current: WorkerContext | None = None


def context() -> WorkerContext:
    """The process's context, built from the environment on first use."""
    global _current
    if _current is None:
        _current = configure(Settings())
    return _current


def configure(settings: Settings) -> WorkerContext:
    """Point this process's jobs at ``settings`` (the worker entry point and in-process tests)."""
    global _current
    _current = WorkerContext(
        settings=settings,
        sessions=session_factory(make_engine(settings.db_url)),
        redis=redis_client(settings),
    )
    return _current


def preload(names: list[str]) -> list[str]:
    """Import MuJoCo and build each scenario's model now, so no job pays for it."""
    import prism_core.engine.labeling  # noqa: F401  (mujoco, the rollout engine)

    loaded = []
    for name in names:
        get_scenario(name).model()
        loaded.append(name)
    return loaded

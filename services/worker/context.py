"""Per-process worker state, built once: settings, database engine, Redis, scenarios loaded."""

from __future__ import annotations

from dataclasses import dataclass, field

from redis import Redis
from sqlalchemy.orm import Session, sessionmaker

from prism_core.campaign.work import warm_up
from prism_core.scenarios import get_scenario
from services.redis_client import redis_client
from services.settings import Settings
from services.store.db import make_engine, session_factory
from services.worker.writer import Commits, InlineCommits


@dataclass
class WorkerContext:
    settings: Settings
    sessions: sessionmaker[Session]
    redis: Redis
    #: where jobs commit their chunks: inline, or in the background in a running worker
    commits: Commits = field(default_factory=InlineCommits)


_current: WorkerContext | None = None


def context() -> WorkerContext:
    """The process's context, built from the environment on first use."""
    global _current
    if _current is None:
        _current = configure(Settings())
    return _current


def configure(settings: Settings, commits: Commits | None = None) -> WorkerContext:
    """Point this process's jobs at ``settings`` (the worker entry point and in-process tests);
    ``commits`` defaults to inline: ``run_chunk`` returns with its chunk committed."""
    global _current
    _current = WorkerContext(
        settings=settings,
        sessions=session_factory(make_engine(settings.db_url)),
        redis=redis_client(settings),
        commits=commits or InlineCommits(),
    )
    return _current


def preload(names: list[str]) -> list[str]:
    """Warm each scenario up now (MuJoCo imported, model compiled), so no job pays for it."""
    for name in names:
        warm_up(get_scenario(name))
    return list(names)

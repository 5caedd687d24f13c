"""The one way to build a Redis client: the URL and the timeouts come from Settings."""

from __future__ import annotations

from typing import Any

from redis import Redis
from redis.retry import Retry

from services.settings import Settings


def redis_client(settings: Settings, *, retry: Retry | None = None) -> Redis:
    """A client for PRISM_REDIS_URL; a command that cannot connect or answer in time raises
    instead of hanging the API, trainer or worker. ``retry``: a reconnect policy (the worker's)
    instead of redis-py's default one."""
    extra: dict[str, Any] = {} if retry is None else {"retry": retry}
    return Redis.from_url(
        settings.redis_url,
        socket_connect_timeout=settings.redis_connect_timeout,
        socket_timeout=settings.redis_socket_timeout,
        **extra,
    )

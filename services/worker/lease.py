"""A short-lived Redis key a worker refreshes while it runs a chunk: the reconciler's liveness signal.

RQ only notices a SIGKILLed worker after its heartbeat TTL (the job timeout + 60 s); a lease of
a few seconds lets the reconciler re-queue the chunk almost at once.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress

from redis import Redis
from redis.exceptions import RedisError

from services.queueing import lease_key


@contextmanager
def lease(redis: Redis, chunk_id: int, ttl: float) -> Iterator[None]:
    with held(redis, lease_key(chunk_id), ttl):
        yield


@contextmanager
def held(redis: Redis, key: str, ttl: float) -> Iterator[None]:
    """``key`` set while the block runs, refreshed every ``ttl / 3`` s; deleted at its end."""
    stop = threading.Event()
    ms = max(int(ttl * 1000), 1000)

    def beat() -> None:
        while True:
            # Redis restarting: keep labeling; the unique key guards against duplicates
            with suppress(RedisError):
                redis.set(key, "1", px=ms)
            if stop.wait(ttl / 3):
                return

    thread = threading.Thread(target=beat, name=f"lease-{key}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=2)
        with suppress(RedisError):
            redis.delete(key)

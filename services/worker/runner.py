"""Run one RQ worker process.

Non-forking on purpose (rq's SimpleWorker): the scenario models, MuJoCo and the database pool are
built once and reused by every job, and no fork happens under MuJoCo's or the lease's threads.
Job timeouts still hold (SimpleWorker enforces them with SIGALRM in the main thread); a worker
that dies outright (SIGKILL, segfault) loses only its current chunk, which the reconciler
re-queues when the chunk's lease expires.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from typing import Any

from redis import Redis
from redis.exceptions import RedisError
from rq import SimpleWorker
from sqlalchemy import text

from services.queueing import queue
from services.settings import Settings
from services.worker.context import WorkerContext, configure, preload

log = logging.getLogger("prism.worker")


#: printed (stderr) once a worker listens on its queue: what `prism bench worker-start` waits for
READY = "PRISM worker {pid} ready (scenarios: {scenarios})"


class PrismWorker(SimpleWorker):
    """SimpleWorker whose command-channel thread wakes every second.

    rq polls its pubsub with a 60 s timeout and, with redis-py 8, shutting down waits for that
    poll to return, so a stopping worker hung for up to a minute; one second keeps exit prompt.
    """

    def subscribe(self) -> None:
        self.pubsub = self.connection.pubsub()
        self.pubsub.subscribe(**{self.pubsub_channel_name: self.handle_payload})
        self.pubsub_thread = self.pubsub.run_in_thread(
            sleep_time=1, daemon=True, exception_handler=self._pubsub_exception_handler
        )


class AnnouncingWorker(PrismWorker):
    """Says it is ready once RQ has registered it and it listens: the moment it can take a job."""

    scenarios: tuple[str, ...] = ()

    def bootstrap(self, *args: Any, **kwargs: Any) -> None:
        super().bootstrap(*args, **kwargs)
        line = READY.format(pid=os.getpid(), scenarios=", ".join(self.scenarios) or "none")
        sys.stderr.write(line + "\n")
        sys.stderr.flush()


def warm_up(ctx: WorkerContext, scenarios: list[str]) -> None:
    """Pay every one-time cost before the first job: imports, models, the first DB connection."""
    import services.worker.jobs  # noqa: F401

    preload(scenarios)
    with ctx.sessions() as session:
        session.execute(text("SELECT 1"))


def run_worker(
    settings: Settings, *, scenarios: list[str], burst: bool = False, max_jobs: int | None = None
) -> None:
    warm_up(configure(settings), scenarios)
    while True:
        redis = Redis.from_url(settings.redis_url, socket_connect_timeout=5, socket_timeout=30)
        try:
            worker = AnnouncingWorker([queue(redis, settings)], connection=redis)
            worker.scenarios = tuple(scenarios)
            worker.work(burst=burst, max_jobs=max_jobs, logging_level="WARNING")
            return
        except RedisError as exc:  # Redis restarted under us: start a fresh worker once it is back
            log.warning("Redis connection lost (%s); reconnecting in 1 s", exc)
            time.sleep(1.0)
        finally:
            redis.close()

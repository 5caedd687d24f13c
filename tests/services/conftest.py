"""Real PostgreSQL and Redis for the service tests, isolated per test session.

PostgreSQL: a uniquely named database created through the `test` database (trust auth) and
dropped at the end (``services.tempdb``, as the benchmarks do). Redis: a db index claimed with
SET NX (so concurrent runs on the shared server never share one) and flushed only at the end;
nothing else on the server is touched.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator

import pytest
import redis
from svc_helpers import truncate as _truncate

from services.store.migrate import upgrade
from services.tempdb import temporary_postgres
from services.worker import context as worker_context

PG_HOST = os.environ.get("PRISM_TEST_PG_HOST", "127.0.0.1")
REDIS_PORT = int(os.environ.get("PRISM_TEST_REDIS_PORT", "6379"))
CLAIM_KEY = "prism:test:claim"


@pytest.fixture(autouse=True)
def _reset_service_state() -> Iterator[None]:
    """Per-process state that would outlive a test's database or environment: the worker context
    a test configures points at that test's database (restored, not cleared: a module-scoped
    fixture may have configured it for every test of its module). The jobs keep no cache keyed by
    row ids (``TRUNCATE ... RESTART IDENTITY`` hands the same ids to the next test's campaigns)."""
    current = worker_context._current
    yield
    worker_context._current = current


@pytest.fixture(scope="session")
def pg_url() -> Iterator[str]:
    with temporary_postgres(f"postgresql://{PG_HOST}/test", "prism_t_") as url:
        upgrade(url)
        yield url


def _claim_redis_db() -> int:
    token = uuid.uuid4().hex
    for index in range(15, 0, -1):
        r = redis.Redis(host="127.0.0.1", port=REDIS_PORT, db=index)
        if r.set(CLAIM_KEY, token, nx=True, ex=3600):
            return index
    raise RuntimeError("every Redis db index 1..15 is claimed by another test run")


@pytest.fixture(scope="session")
def redis_url() -> Iterator[str]:
    index = _claim_redis_db()
    conn = redis.Redis(host="127.0.0.1", port=REDIS_PORT, db=index)
    try:
        yield f"redis://127.0.0.1:{REDIS_PORT}/{index}"
    finally:
        conn.flushdb()  # only our own index; this also drops the claim
        conn.close()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path) -> str:
    """A migrated, empty database of each backend."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'prism.db'}"
        upgrade(url)
        return url
    url = request.getfixturevalue("pg_url")
    _truncate(url)
    return url


@pytest.fixture
def pg_empty(pg_url: str) -> str:
    """The session's PostgreSQL database, emptied for this test."""
    _truncate(pg_url)
    return pg_url


@pytest.fixture(params=["sqlite", "postgresql"])
def empty_url(request: pytest.FixtureRequest, tmp_path) -> Iterator[str]:
    """A database with no schema at all, on each backend: where a migration test starts."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'm.db'}"
        return
    with temporary_postgres(f"postgresql://{PG_HOST}/test", "prism_m_") as url:
        yield url

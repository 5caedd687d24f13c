"""A throw-away PostgreSQL database, created through an admin connection and dropped afterwards:
what the service tests and the benchmarks run against, so they never touch a real database."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from contextlib import contextmanager

from prism_core.errors import PrismError


@contextmanager
def temporary_postgres(admin_url: str, prefix: str = "prism_tmp_") -> Iterator[str]:
    """The URL (psycopg driver) of a new, empty database named ``prefix`` + a random suffix,
    created through ``admin_url`` (e.g. postgresql://127.0.0.1/test) and dropped on exit, even
    while clients are still connected (FORCE)."""
    import psycopg
    from sqlalchemy.engine import make_url

    u = make_url(admin_url)
    name = f"{prefix}{uuid.uuid4().hex[:12]}"
    kw = {"host": u.host or "127.0.0.1", "port": u.port or 5432, "dbname": u.database or "postgres"}
    if u.username:
        kw["user"] = u.username
    if u.password:
        kw["password"] = u.password
    try:
        with psycopg.connect(**kw, autocommit=True) as conn:
            conn.execute(f'CREATE DATABASE "{name}"')
    except psycopg.Error as exc:
        raise PrismError(f"cannot create a temporary database through {admin_url}: {exc}") from exc
    try:
        yield u.set(drivername="postgresql+psycopg", database=name).render_as_string(hide_password=False)
    finally:
        with psycopg.connect(**kw, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

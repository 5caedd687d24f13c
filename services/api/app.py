"""The coordinator's app factory: settings -> engine, Redis, keys, routers, limits, error bodies."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from redis import Redis

from services.api import errors
from services.api.keys import resolve_keys
from services.api.limits import BodyLimit
from services.api.query import reject_unknown_query
from services.api.routes import campaigns, health, mcap, results, score_mcap, trajectories
from services.settings import Settings
from services.store.db import make_engine, session_factory

DESCRIPTION = """The PRISM coordinator: stores trajectories and labels, runs labeling campaigns on RQ workers.

Every `/v1` route needs `Authorization: Bearer <API key>`; keys come from `PRISM_API_KEYS`
(`key:read` or `key:write`); a fresh local start without keys generates one into the data dir.
"""


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    engine = make_engine(settings.db_url)
    redis = Redis.from_url(settings.redis_url, socket_connect_timeout=2, socket_timeout=5)

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        yield
        engine.dispose()
        redis.close()

    app = FastAPI(
        title="PRISM coordinator",
        version="1",
        description=DESCRIPTION,
        lifespan=lifespan,
        dependencies=[Depends(reject_unknown_query)],
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessions = session_factory(engine)
    app.state.redis = redis
    app.state.api_keys = resolve_keys(settings)
    errors.install(app)
    for module in (mcap, trajectories, campaigns, results, score_mcap, health):
        app.include_router(module.router)
    app.add_middleware(
        BodyLimit,
        max_bytes=settings.max_request_bytes,
        overrides={mcap.PATH: settings.max_upload_bytes, score_mcap.PATH_PATTERN: settings.max_upload_bytes},
    )
    return app

"""The chunk repository: a status move from a stale read is refused (the reconciler's give-up),
and every move that happens is in the counters."""

from __future__ import annotations

import pytest

from services.store.campaigns import create_campaign
from services.store.chunks import chunk_counts, mark_chunk, new_chunks
from services.store.db import make_engine, session_factory
from services.store.models import ChunkKind, ChunkRow, ChunkStatus

pytestmark = pytest.mark.services


def test_mark_chunk_only_from_moves_only_from_that_status(db_url: str) -> None:
    engine = make_engine(db_url)
    sessions = session_factory(engine)
    try:
        with sessions() as s, s.begin():
            camp = create_campaign(s, name="chunks", scenario="block_brake", scenario_version="1", config={})
            (chunk,) = new_chunks(s, camp.id, 0, ChunkKind.LABEL, [[1, 2]], size=8)
            cid, chunk_id = camp.id, chunk.id
        with sessions() as s, s.begin():
            # read as 'started', but it is 'queued': a stale status moves nothing
            assert not mark_chunk(s, chunk_id, ChunkStatus.FAILED, "late", only_from=ChunkStatus.STARTED)
        with sessions() as s:
            assert s.get(ChunkRow, chunk_id).status is ChunkStatus.QUEUED
            assert chunk_counts(s, cid) == {"queued": 1, "started": 0, "finished": 0, "failed": 0}
        with sessions() as s, s.begin():
            assert mark_chunk(s, chunk_id, ChunkStatus.FAILED, "gave up", only_from=ChunkStatus.QUEUED)
        with sessions() as s:
            row = s.get(ChunkRow, chunk_id)
            assert row.status is ChunkStatus.FAILED and row.error == "gave up" and row.finished_at is not None
            assert chunk_counts(s, cid) == {"queued": 0, "started": 0, "finished": 0, "failed": 1}
        with sessions() as s, s.begin():
            assert not mark_chunk(s, 10**9, ChunkStatus.FAILED)  # no such chunk
    finally:
        engine.dispose()

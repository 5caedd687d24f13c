"""Migration 0004 carries uploads of the 0002 schema over (file -> its first import, bytes -> one
part) and back, on SQLite and PostgreSQL."""

from __future__ import annotations

import hashlib

import pytest
from alembic import command
from sqlalchemy import text

from services.store.db import make_engine
from services.store.migrate import alembic_config, upgrade

pytestmark = pytest.mark.services
DATA = b"\x89MCAP0\r\n" + bytes(range(256)) * 40


def test_uploads_of_0002_are_carried_over_and_back(empty_url):
    upgrade(empty_url, "0002")
    engine = make_engine(empty_url)
    sha = hashlib.sha256(DATA).hexdigest()
    with engine.begin() as c:
        c.execute(text("INSERT INTO scenarios (id, name, version) VALUES (1, 'block_brake', '1')"))
        c.execute(
            text(
                "INSERT INTO trajectories (id, key, scenario_id, source, n_states, rate_hz, meta, data, "
                "created_at) VALUES (7, 'up:abc', 1, 'uploaded', 3, 50.0, '{}', :d, CURRENT_TIMESTAMP)"
            ),
            {"d": b"npz"},
        )
        c.execute(
            text(
                "INSERT INTO log_files (trajectory_id, sha256, filename, size, encoding, summary, data, "
                "created_at) VALUES (7, :s, 'run.mcap', :n, 'json', :j, :d, CURRENT_TIMESTAMP)"
            ),
            {"s": sha, "n": len(DATA), "d": DATA, "j": '{"samples": 3}'},
        )
    upgrade(empty_url, "0004")
    with engine.connect() as c:
        imp = c.execute(text("SELECT trajectory_id, log_file_id, summary FROM log_imports")).one()
        parts = c.execute(text("SELECT part, data FROM log_file_parts")).all()
        cols = set(c.execute(text("SELECT * FROM log_files")).keys())
    assert imp[0] == 7 and "samples" in str(imp[2])
    assert [p for p, _ in parts] == [0] and bytes(parts[0][1]) == DATA
    assert not {"data", "summary", "trajectory_id"} & cols

    command.downgrade(alembic_config(empty_url), "0003")
    with engine.connect() as c:
        row = c.execute(text("SELECT trajectory_id, data, summary FROM log_files")).one()
        tables = set(c.execute(text("SELECT * FROM log_files")).keys())
    assert row[0] == 7 and bytes(row[1]) == DATA and "samples" in str(row[2])
    assert "trajectory_id" in tables
    engine.dispose()

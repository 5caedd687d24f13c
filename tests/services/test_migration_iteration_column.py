"""Migration 0006 renames iterations.k to iterations.iteration (and its unique constraint) with the
rows kept, on SQLite and PostgreSQL, and back."""

from __future__ import annotations

import pytest
from alembic import command
from sqlalchemy import inspect, text
from sqlalchemy.exc import IntegrityError

from services.store.db import make_engine
from services.store.migrate import alembic_config, upgrade

pytestmark = pytest.mark.services


def _columns_and_uniques(engine) -> tuple[set[str], list[list[str]]]:
    insp = inspect(engine)
    cols = {c["name"] for c in insp.get_columns("iterations")}
    return cols, [u["column_names"] for u in insp.get_unique_constraints("iterations")]


def test_iterations_k_becomes_iteration_and_back(empty_url):
    upgrade(empty_url, "0005")
    engine = make_engine(empty_url)
    with engine.begin() as c:
        c.execute(text("INSERT INTO scenarios (id, name, version) VALUES (1, 'block_brake', '1')"))
        c.execute(
            text(
                "INSERT INTO campaigns (id, name, scenario_id, config, status, current_iteration, "
                "created_at, updated_at) "
                "VALUES (4, 'c', 1, '{}', 'active', 3, CURRENT_TIMESTAMP, CURRENT_TIMESTAMP)"
            )
        )
        for k in (0, 3):
            c.execute(
                text(
                    "INSERT INTO iterations (campaign_id, k, row, created_at) "
                    "VALUES (4, :k, '{\"n_labels\": 5}', CURRENT_TIMESTAMP)"
                ),
                {"k": k},
            )

    upgrade(empty_url, "0006")
    with engine.connect() as c:
        rows = c.execute(text("SELECT campaign_id, iteration, row FROM iterations ORDER BY iteration")).all()
    assert [(r[0], r[1]) for r in rows] == [(4, 0), (4, 3)] and "n_labels" in str(rows[0][2])
    cols, uniques = _columns_and_uniques(engine)
    assert "iteration" in cols and "k" not in cols
    assert uniques == [["campaign_id", "iteration"]]
    with pytest.raises(IntegrityError), engine.begin() as c:  # still one row per (campaign, iteration)
        c.execute(
            text(
                "INSERT INTO iterations (campaign_id, iteration, row, created_at) "
                "VALUES (4, 3, '{}', CURRENT_TIMESTAMP)"
            )
        )

    command.downgrade(alembic_config(empty_url), "0005")
    with engine.connect() as c:
        back = c.execute(text("SELECT campaign_id, k FROM iterations ORDER BY k")).all()
    assert [tuple(r) for r in back] == [(4, 0), (4, 3)]
    cols, uniques = _columns_and_uniques(engine)
    assert "k" in cols and "iteration" not in cols and uniques == [["campaign_id", "k"]]
    engine.dispose()

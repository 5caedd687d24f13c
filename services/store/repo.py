"""Small store operations shared by the API, the worker and the trainer."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import select, text
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from prism_core.engine.labels import Label
from prism_core.engine.trajectory import Trajectory
from services.store.blobs import content_key, row_to_bytes, trajectory_to_bytes
from services.store.counters import bump, chunk_moved, lock_chunk, totals
from services.store.models import (
    ChunkKind,
    ChunkRow,
    ChunkStatus,
    LabelRow,
    ScenarioRow,
    TrajectoryRow,
    TriggerStateRow,
    utcnow,
)


def scenario_id(session: Session, name: str, version: str) -> int:
    """The id of the (name, version) row, created if new; concurrent first callers share one row
    (INSERT ... ON CONFLICT DO NOTHING, then read: the loser of the race reads the winner's)."""
    where = (ScenarioRow.name == name, ScenarioRow.version == version)
    found = session.scalar(select(ScenarioRow.id).where(*where))
    if found is not None:
        return found
    stmt = _insert(session, ScenarioRow.__table__).values(name=name, version=version)
    session.execute(stmt.on_conflict_do_nothing(index_elements=["name", "version"]))
    found = session.scalar(select(ScenarioRow.id).where(*where))
    assert found is not None  # inserted now, or by the transaction that won the race
    return found


def add_trajectory(
    session: Session, traj: Trajectory, *, key: str | None = None, campaign_id: int | None = None
) -> tuple[TrajectoryRow, bool]:
    """Store ``traj`` under ``key`` (content hash for uploads); returns (row, created).

    Idempotent under concurrency: two requests storing the same trajectory at once both succeed,
    the second one reading the first one's row (created False).
    """
    key = key or content_key(traj)
    existing = session.scalar(select(TrajectoryRow).where(TrajectoryRow.key == key))
    if existing is not None:
        return existing, False
    values = {
        "key": key,
        "scenario_id": scenario_id(session, traj.scenario, traj.scenario_version),
        "campaign_id": campaign_id,
        "source": traj.source,
        "seed": traj.seed,
        "n_states": len(traj),
        "rate_hz": traj.rate_hz,
        "meta": traj.meta(),
        "data": trajectory_to_bytes(traj),
        "created_at": utcnow(),
    }
    stmt = _insert(session, TrajectoryRow.__table__).values(**values)
    inserted = session.execute(
        stmt.on_conflict_do_nothing(index_elements=["key"]).returning(TrajectoryRow.__table__.c.id)
    ).scalar()
    row = session.scalar(select(TrajectoryRow).where(TrajectoryRow.key == key))
    assert row is not None  # inserted now, or by the transaction that won the race
    return row, inserted is not None


def ensure_states(
    session: Session, campaign_id: int, traj_row: TrajectoryRow, traj: Trajectory, indices: Iterable[int]
) -> dict[int, int]:
    """Trigger-state rows for these indices of one trajectory (created once); index -> state id."""
    wanted = sorted(set(int(i) for i in indices))
    have = dict(
        session.execute(
            select(TriggerStateRow.state_index, TriggerStateRow.id).where(
                TriggerStateRow.campaign_id == campaign_id,
                TriggerStateRow.trajectory_id == traj_row.id,
                TriggerStateRow.state_index.in_(wanted),
            )
        ).all()
    )
    phases = traj.phase_labels
    new = [
        TriggerStateRow(
            campaign_id=campaign_id,
            trajectory_id=traj_row.id,
            state_index=i,
            phase=phases[i],
            physics=row_to_bytes(traj.physics[i]),
            controller=row_to_bytes(traj.controller[i]),
        )
        for i in wanted
        if i not in have
    ]
    session.add_all(new)
    session.flush()
    have.update({r.state_index: r.id for r in new})
    return have


def _insert(session: Session, table: Any) -> Any:
    dialect = session.get_bind().dialect.name
    return (postgresql if dialect == "postgresql" else sqlite).insert(table)


def insert_labels(
    session: Session,
    campaign_id: int,
    iteration: int,
    chunk_id: int | None,
    pairs: Sequence[tuple[int, Label]],
) -> int:
    """Insert-or-ignore on (state_id, dr_seed); returns how many were new.

    The labels really inserted (and how many of them are safe) are added to the campaign's
    counters in the same transaction; a label the unique key ignored counts nowhere.
    """
    if not pairs:
        return 0
    if chunk_id is not None:
        # the chunk row before the counter row, as every writer locks them (no deadlock with the
        # reconciler); it also serializes two deliveries of the same chunk
        lock_chunk(session, chunk_id)
    rows = [
        {
            "state_id": state_id,
            "dr_seed": lab.dr_seed,
            "campaign_id": campaign_id,
            "iteration": iteration,
            "chunk_id": chunk_id,
            "safe": bool(lab.safe),
            "reason": str(lab.reason),
            "decision_time": float(lab.decision_time),
            "steps": int(lab.steps),
            "contact": list(lab.contact) if lab.contact else None,
            "margins": json_safe({k: float(v) for k, v in lab.margins.items()}),
            "dr_factors": {k: float(v) for k, v in lab.dr_factors.items()},
            "created_at": utcnow(),
        }
        for state_id, lab in pairs
    ]
    if session.get_bind().dialect.name == "postgresql":
        added, safe = _insert_labels_pg(session, rows)
    else:
        added, safe = _insert_labels_sqlite(session, rows)
    bump(session, campaign_id, iteration, labels=added, safe_labels=safe)
    return added


def _insert_labels_sqlite(session: Session, rows: list[dict[str, Any]]) -> tuple[int, int]:
    """Core executemany; (inserted, inserted and safe) from the connection's own total_changes(),
    which counts only rows this connection really wrote (not the ones ON CONFLICT skipped)."""
    ids = sorted({r["state_id"] for r in rows})
    traj: dict[int, int] = {}
    for i in range(0, len(ids), 10_000):  # below SQLite's bound-parameter limit
        part = ids[i : i + 10_000]
        found = session.execute(
            select(TriggerStateRow.id, TriggerStateRow.trajectory_id).where(TriggerStateRow.id.in_(part))
        )
        traj.update({sid: tid for sid, tid in found})
    for r in rows:
        r["trajectory_id"] = traj.get(r["state_id"])  # a missing state fails NOT NULL, as its FK would
    stmt = _insert(session, LabelRow.__table__).on_conflict_do_nothing(index_elements=["state_id", "dr_seed"])
    conn = session.connection()

    def changes() -> int:
        return int(conn.exec_driver_sql("SELECT total_changes()").scalar_one())

    before = changes()
    safe_rows = [r for r in rows if r["safe"]]
    if safe_rows:
        conn.execute(stmt, safe_rows)
    middle = changes()
    unsafe_rows = [r for r in rows if not r["safe"]]
    if unsafe_rows:
        conn.execute(stmt, unsafe_rows)
    return changes() - before, middle - before


_PG_COLUMNS = (
    ("state_id", "int"),
    ("dr_seed", "bigint"),
    ("campaign_id", "int"),
    ("iteration", "int"),
    ("chunk_id", "int"),
    ("safe", "bool"),
    ("reason", "text"),
    ("decision_time", "float8"),
    ("steps", "int"),
    ("contact", "json"),
    ("margins", "json"),
    ("dr_factors", "json"),
    ("created_at", "timestamptz"),
)
_PG_NAMES = ", ".join(c for c, _ in _PG_COLUMNS)
# the trajectory comes from the state (LEFT JOIN: a missing state fails NOT NULL, as its FK would);
# RETURNING lists only rows really inserted, so the counts ignore what ON CONFLICT skipped
_PG_INSERT = text(
    f"WITH ins AS (INSERT INTO labels ({_PG_NAMES}, trajectory_id) "
    f"SELECT {', '.join(f'r.{c}' for c, _ in _PG_COLUMNS)}, ts.trajectory_id "
    f"FROM json_to_recordset(CAST(:rows AS json)) AS r({', '.join(f'{c} {t}' for c, t in _PG_COLUMNS)}) "
    "LEFT JOIN trigger_states ts ON ts.id = r.state_id "
    "ON CONFLICT (state_id, dr_seed) DO NOTHING RETURNING safe) "
    "SELECT count(*), count(*) FILTER (WHERE safe) FROM ins"
)


def _json_float(x: float) -> float | str:
    # JSON has no NaN / inf; float8's text input accepts them spelled out
    return x if math.isfinite(x) else str(x).replace("inf", "Infinity").replace("nan", "NaN")


def _insert_labels_pg(session: Session, rows: list[dict[str, Any]]) -> tuple[int, int]:
    """The whole chunk as one JSON document the server unpacks (json_to_recordset): one round trip,
    returning (inserted, inserted and safe). Typed arrays cost psycopg ~0.1 s per 512 labels to
    build in Python, as much as labeling a block_brake chunk; one json.dumps runs at C speed."""
    doc = [
        r | {"decision_time": _json_float(r["decision_time"]), "created_at": r["created_at"].isoformat()}
        for r in rows
    ]
    added, safe = session.connection().execute(_PG_INSERT, {"rows": json.dumps(doc)}).one()
    return int(added), int(safe)


def new_chunks(
    session: Session, campaign_id: int, iteration: int, kind: ChunkKind, items: Sequence[Any], size: int
) -> list[ChunkRow]:
    chunks = [
        ChunkRow(
            campaign_id=campaign_id,
            iteration=iteration,
            kind=kind,
            items=list(items[i : i + size]),
            status=ChunkStatus.QUEUED,
            queued_at=utcnow(),  # label latency (worker metrics) runs from here
            attempts=0,
        )
        for i in range(0, len(items), size)
    ]
    session.add_all(chunks)
    session.flush()
    chunk_moved(session, campaign_id, iteration, None, ChunkStatus.QUEUED, n=len(chunks))
    return chunks


def chunk_counts(session: Session, campaign_id: int, iteration: int | None = None) -> dict[str, int]:
    """Chunks by status (every status present), from the counters the writes keep."""
    return totals(session, campaign_id, iteration).chunks


def mark_chunk(session: Session, chunk_id: int, status: ChunkStatus, error: str | None = None) -> None:
    """Move a chunk to ``status`` and its campaign's counters with it, from the status it had under
    the row lock (a status read before could be stale: the reconciler may have moved it)."""
    chunk = lock_chunk(session, chunk_id)
    if chunk is None:
        return
    now: datetime = utcnow()
    old = chunk.status
    chunk.status = status
    if status is ChunkStatus.STARTED:
        chunk.started_at = now
    elif status in (ChunkStatus.FINISHED, ChunkStatus.FAILED):
        chunk.finished_at = now
    if error is not None:
        chunk.error = error[-2000:]
    session.flush()
    chunk_moved(session, chunk.campaign_id, chunk.iteration, old, status)


def json_safe(obj: Any) -> Any:
    """NaN / inf -> None, tuples -> lists: PostgreSQL's JSON rejects non-finite numbers."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalars
        return json_safe(obj.item())
    return obj

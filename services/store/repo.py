"""Small store operations shared by the API, the worker and the trainer."""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import func, select, text, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from prism_core.labels import Label
from prism_core.trajectory import Trajectory
from services.store.blobs import content_key, row_to_bytes, trajectory_to_bytes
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
    """Insert-or-ignore on (state_id, dr_seed); returns how many were new."""
    if not pairs:
        return 0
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
        return _insert_labels_pg(session, rows)
    stmt = _insert(session, LabelRow.__table__).on_conflict_do_nothing(index_elements=["state_id", "dr_seed"])
    # SQLite: Core executemany; it reports no reliable rowcount for this, so "how many were new"
    # is a count before and after (chunk_id is indexed; a conflicting row keeps its first chunk)
    mine = (
        LabelRow.chunk_id == chunk_id
        if chunk_id is not None
        else LabelRow.state_id.in_({sid for sid, _ in pairs})
    )
    count = select(func.count()).select_from(LabelRow).where(mine)
    before = int(session.scalar(count) or 0)
    session.connection().execute(stmt, rows)
    return int(session.scalar(count) or 0) - before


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
_PG_INSERT = text(
    f"INSERT INTO labels ({_PG_NAMES}) SELECT {_PG_NAMES} FROM json_to_recordset(CAST(:rows AS json)) "
    f"AS r({', '.join(f'{c} {t}' for c, t in _PG_COLUMNS)}) ON CONFLICT (state_id, dr_seed) DO NOTHING"
)


def _json_float(x: float) -> float | str:
    # JSON has no NaN / inf; float8's text input accepts them spelled out
    return x if math.isfinite(x) else str(x).replace("inf", "Infinity").replace("nan", "NaN")


def _insert_labels_pg(session: Session, rows: list[dict[str, Any]]) -> int:
    """The whole chunk as one JSON document the server unpacks (json_to_recordset): one round trip,
    rowcount = labels that were new. Typed arrays cost psycopg ~0.1 s per 512 labels to build in
    Python, as much as labeling a block_brake chunk; one json.dumps runs at C speed."""
    doc = [
        r | {"decision_time": _json_float(r["decision_time"]), "created_at": r["created_at"].isoformat()}
        for r in rows
    ]
    return int(session.connection().execute(_PG_INSERT, {"rows": json.dumps(doc)}).rowcount)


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
            attempts=0,
        )
        for i in range(0, len(items), size)
    ]
    session.add_all(chunks)
    session.flush()
    return chunks


def chunk_counts(session: Session, campaign_id: int, iteration: int | None = None) -> dict[str, int]:
    q = select(ChunkRow.status, func.count()).where(ChunkRow.campaign_id == campaign_id)
    if iteration is not None:
        q = q.where(ChunkRow.iteration == iteration)
    got = {str(s): int(n) for s, n in session.execute(q.group_by(ChunkRow.status)).all()}
    return {s.value: got.get(s.value, 0) for s in ChunkStatus}


def mark_chunk(session: Session, chunk_id: int, status: ChunkStatus, error: str | None = None) -> None:
    now: datetime = utcnow()
    values: dict[str, Any] = {"status": status}
    if status is ChunkStatus.STARTED:
        values["started_at"] = now
    elif status in (ChunkStatus.FINISHED, ChunkStatus.FAILED):
        values["finished_at"] = now
    if error is not None:
        values["error"] = error[-2000:]
    session.execute(update(ChunkRow).where(ChunkRow.id == chunk_id).values(**values))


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

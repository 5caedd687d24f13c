"""Per-(campaign, iteration) counters of labels and chunks, kept by the writes.

Every label insert and every chunk status change adds its delta here in its own transaction, so
status routes read one row per iteration instead of counting the campaign's labels and chunks
on each request. Exactness rests on two rules the writers follow:

- a delta is what the statement actually changed: labels that were really inserted (not the
  ones the unique key ignored), and a chunk transition from the status the row had under a lock
  (or that a conditional UPDATE matched), never from a status read earlier;
- the chunk row is locked before the counter row (``lock_chunk``), in every transaction that
  touches both, so the worker finishing a chunk and the reconciler re-queueing it never deadlock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import Subquery, func, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from services.store.models import CampaignCounterRow, CampaignRow, ChunkRow, ChunkStatus, ScenarioRow

CHUNK_COLUMN = {s: f"chunks_{s.value}" for s in ChunkStatus}
_COUNTERS = CampaignCounterRow.__table__


def bump(session: Session, campaign_id: int, iteration: int, **deltas: int) -> None:
    """Add ``deltas`` (column -> amount) to the row of (campaign, iteration), created at zero.

    One INSERT ... ON CONFLICT DO UPDATE: atomic on PostgreSQL under concurrent writers (the
    increment reads the row as locked, not as of the statement's snapshot), and SQLite has one
    writer at a time.
    """
    deltas = {k: v for k, v in deltas.items() if v}
    if not deltas:
        return
    dialect = postgresql if session.get_bind().dialect.name == "postgresql" else sqlite
    ins = dialect.insert(_COUNTERS).values(campaign_id=campaign_id, iteration=iteration, **deltas)
    session.execute(
        ins.on_conflict_do_update(
            index_elements=["campaign_id", "iteration"],
            set_={k: _COUNTERS.c[k] + ins.excluded[k] for k in deltas},
        )
    )


def chunk_moved(
    session: Session, campaign_id: int, iteration: int, old: ChunkStatus | None, new: ChunkStatus, n: int = 1
) -> None:
    """``n`` chunks went from ``old`` (None: newly created) to ``new``."""
    if old is new:
        return
    deltas = {CHUNK_COLUMN[new]: n}
    if old is not None:
        deltas[CHUNK_COLUMN[old]] = -n
    bump(session, campaign_id, iteration, **deltas)


def lock_chunk(session: Session, chunk_id: int) -> ChunkRow | None:
    """The chunk row, fresh and locked until the transaction ends, so its status cannot move under
    us. PostgreSQL: SELECT ... FOR UPDATE. SQLite ignores FOR UPDATE and the driver only begins a
    transaction at the first write, so a no-op UPDATE first takes the database's write lock; the
    SELECT after it sees the latest commit and nobody can write until we do."""
    if session.get_bind().dialect.name == "sqlite":
        session.execute(update(ChunkRow).where(ChunkRow.id == chunk_id).values(attempts=ChunkRow.attempts))
    return session.scalar(
        select(ChunkRow)
        .where(ChunkRow.id == chunk_id)
        .with_for_update()
        .execution_options(populate_existing=True)
    )


@dataclass(frozen=True)
class Totals:
    labels: int
    safe_labels: int
    chunks: dict[str, int]  # status value -> chunks

    @classmethod
    def of(cls, row: Any) -> Totals:
        """From a row carrying the columns of ``totals_table`` (None, from an outer join: zeros)."""
        m = row._mapping
        return cls(
            labels=int(m["labels"] or 0),
            safe_labels=int(m["safe_labels"] or 0),
            chunks={s.value: int(m[c] or 0) for s, c in CHUNK_COLUMN.items()},
        )


TOTAL_COLUMNS = ("labels", "safe_labels", *CHUNK_COLUMN.values())


def totals_table(campaign_id: int, iteration: int | None = None) -> Subquery:
    """The campaign's (or one iteration's) totals as a one-row derived table named ``totals``
    (no row before the first count), for a route to join into its own query: the counters then
    cost no round trip of their own."""
    where = [_COUNTERS.c.campaign_id == campaign_id]
    if iteration is not None:
        where.append(_COUNTERS.c.iteration == iteration)
    return (
        select(_COUNTERS.c.campaign_id, *(func.sum(_COUNTERS.c[c]).label(c) for c in TOTAL_COLUMNS))
        .where(*where)
        .group_by(_COUNTERS.c.campaign_id)
        .subquery("totals")
    )


def totals(session: Session, campaign_id: int, iteration: int | None = None) -> Totals:
    """The campaign's counts (summed over its iterations), or one iteration's."""
    t = totals_table(campaign_id, iteration)
    row = session.execute(select(*(t.c[c] for c in TOTAL_COLUMNS))).first()
    return Totals.of(row) if row is not None else Totals(0, 0, {s.value: 0 for s in ChunkStatus})


@dataclass(frozen=True)
class ServiceTotals:
    """What the whole database holds, for the metrics scrape: from the counters, never a count of
    labels or chunks."""

    labels_by_scenario: list[tuple[str, int, int]]  # scenario name, labels, safe labels
    chunks: dict[ChunkStatus, int]
    campaigns: dict[Any, int]  # campaign status -> campaigns


def service_totals(session: Session) -> ServiceTotals:
    c = CampaignCounterRow
    per_scenario = session.execute(
        select(ScenarioRow.name, func.sum(c.labels), func.sum(c.safe_labels))
        .join(CampaignRow, CampaignRow.id == c.campaign_id)
        .join(ScenarioRow, ScenarioRow.id == CampaignRow.scenario_id)
        .group_by(ScenarioRow.name)
    ).all()
    sums = session.execute(
        select(*(func.coalesce(func.sum(_COUNTERS.c[col]), 0) for col in CHUNK_COLUMN.values()))
    ).one()
    by_status = session.execute(select(CampaignRow.status, func.count()).group_by(CampaignRow.status))
    return ServiceTotals(
        labels_by_scenario=[(name, int(total or 0), int(safe or 0)) for name, total, safe in per_scenario],
        chunks={status: int(n) for status, n in zip(CHUNK_COLUMN, sums, strict=True)},
        campaigns=dict(by_status.all()),
    )

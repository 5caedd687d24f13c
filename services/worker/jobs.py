"""RQ job functions. They take a chunk id only: the states live in SQL, never in the queue."""

from __future__ import annotations

import os
import socket
import time
import traceback
from datetime import UTC
from typing import Any

from sqlalchemy import select

from prism_core.campaign.keys import from_row_key, row_key
from prism_core.engine.labeling import StateRef, label_states
from prism_core.engine.randomization import DRDraw, DRRanges
from prism_core.engine.trajectory_key import TrajectoryKey
from prism_core.errors import PrismError
from prism_core.scenarios import get_scenario
from services.campaign_config import load_config
from services.metrics.worker import worker_metrics
from services.store.blobs import rows_from_bytes
from services.store.counters import chunk_moved, lock_chunk
from services.store.models import (
    CampaignRow,
    CampaignStatus,
    ChunkKind,
    ChunkRow,
    ChunkStatus,
    ScenarioRow,
    TrajectoryRow,
    TriggerStateRow,
    utcnow,
)
from services.store.repo import add_trajectory, insert_labels, mark_chunk
from services.worker.context import context
from services.worker.lease import lease

MAX_SLOTS = 256


def run_chunk(chunk_id: int) -> dict[str, Any]:
    """Label (or simulate) one chunk; safe to run any number of times for the same id."""
    ctx = context()
    with ctx.sessions() as session, session.begin():
        # locked: the status we move from is the one the counters move from (see store.counters)
        chunk = lock_chunk(session, chunk_id)
        if chunk is None:
            return {"chunk": chunk_id, "skipped": "no such chunk"}
        campaign = session.get(CampaignRow, chunk.campaign_id)
        if chunk.status in (ChunkStatus.FINISHED, ChunkStatus.FAILED):
            return {"chunk": chunk_id, "skipped": str(chunk.status)}
        if campaign is None or campaign.status is not CampaignStatus.ACTIVE:
            return {"chunk": chunk_id, "skipped": "campaign not active"}
        chunk_moved(session, chunk.campaign_id, chunk.iteration, chunk.status, ChunkStatus.STARTED)
        chunk.status = ChunkStatus.STARTED
        chunk.attempts += 1
        chunk.started_at = utcnow()
        chunk.worker = f"{socket.gethostname()}:{os.getpid()}"
    t0 = time.perf_counter()
    try:
        with lease(ctx.redis, chunk_id, ctx.settings.lease_ttl):
            run = _label if chunk.kind is ChunkKind.LABEL else _nominal
            added = run(chunk, campaign)
            worker_metrics().chunk.labels(str(chunk.kind)).observe(time.perf_counter() - t0)
    except PrismError as exc:
        # the data itself is bad: retrying cannot help, so fail the chunk for good
        with ctx.sessions() as session, session.begin():
            mark_chunk(session, chunk_id, ChunkStatus.FAILED, error=str(exc))
        return {"chunk": chunk_id, "failed": str(exc)}
    except Exception:
        with ctx.sessions() as session, session.begin():
            # back to queued: RQ's Retry re-runs it, or the reconciler re-queues once retries are spent
            mark_chunk(session, chunk_id, ChunkStatus.QUEUED, error=traceback.format_exc())
        raise
    return {"chunk": chunk_id, "added": added}


_RANGES: dict[int, DRRanges] = {}


def _dr_ranges(campaign_id: int, config: dict[str, Any]) -> DRRanges:
    # a campaign's config never changes, so validate it once per worker process
    if campaign_id not in _RANGES:
        _RANGES[campaign_id] = load_config(config).dr_ranges()
    return _RANGES[campaign_id]


def _scenario_name(session: Any, campaign: CampaignRow) -> str:
    sc = session.get(ScenarioRow, campaign.scenario_id)
    assert sc is not None
    return sc.name


def _label(chunk: ChunkRow, campaign: CampaignRow) -> int:
    ctx = context()
    pairs = [(int(s), int(d)) for s, d in chunk.items]
    with ctx.sessions() as session:
        scenario = get_scenario(_scenario_name(session, campaign))
        ids = sorted({s for s, _ in pairs})
        # plain columns in one query: building ORM objects for 512 states cost more than the query
        states = {
            row.id: row
            for row in session.execute(
                select(
                    TriggerStateRow.id,
                    TrajectoryRow.key,
                    TriggerStateRow.state_index,
                    TriggerStateRow.phase,
                    TriggerStateRow.physics,
                    TriggerStateRow.controller,
                )
                .join(TrajectoryRow, TrajectoryRow.id == TriggerStateRow.trajectory_id)
                .where(TriggerStateRow.id.in_(ids))
            ).all()
        }
    missing = [s for s in ids if s not in states]
    if missing:
        raise PrismError(f"chunk {chunk.id} names trigger states that do not exist: {missing[:5]}")
    rows = [states[s] for s, _ in pairs]
    ranges = _dr_ranges(campaign.id, campaign.config)  # the planner's own ranges: draw_for agrees
    draws = [DRDraw.draw(ranges, d) for _, d in pairs]
    labels = label_states(
        scenario,
        rows_from_bytes([r.physics for r in rows]),
        rows_from_bytes([r.controller for r in rows]).reshape(len(rows), -1),
        draws,
        # labels name the campaign's key (sim-<seed> / up:<sha40>), as the embedded runner's do
        refs=[StateRef(str(from_row_key(campaign.id, r.key)), r.state_index, r.phase) for r in rows],
        nthread=1,  # one worker process per core; threads would only contend
        slots=min(len(rows), MAX_SLOTS),  # the whole chunk in flight: the engine batches better
    )
    # one transaction: the labels and the chunk's 'finished' land together or not at all
    with ctx.sessions() as session, session.begin():
        added = insert_labels(
            session,
            chunk.campaign_id,
            chunk.iteration,
            chunk.id,
            [(s, lab) for (s, _), lab in zip(pairs, labels, strict=True)],
        )
        mark_chunk(session, chunk.id, ChunkStatus.FINISHED)
    queued = chunk.queued_at
    if queued is not None and queued.tzinfo is None:  # SQLite gives back naive UTC times
        queued = queued.replace(tzinfo=UTC)
    latency = (utcnow() - queued).total_seconds() if queued is not None else None
    worker_metrics().labeled(scenario.name, labels, added, latency)
    return added


def _nominal(chunk: ChunkRow, campaign: CampaignRow) -> int:
    ctx = context()
    with ctx.sessions() as session:
        scenario = get_scenario(_scenario_name(session, campaign))
    trajs = [(int(seed), scenario.nominal(int(seed))) for seed in chunk.items]
    with ctx.sessions() as session, session.begin():
        lock_chunk(session, chunk.id)  # chunk row before counter row, as in every writer
        added = 0
        for seed, traj in trajs:
            _, created = add_trajectory(
                session, traj, key=row_key(campaign.id, TrajectoryKey.sim(seed)), campaign_id=campaign.id
            )
            added += int(created)
        mark_chunk(session, chunk.id, ChunkStatus.FINISHED)
    return added

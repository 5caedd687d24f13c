"""The PostgreSQL label insert (one JSON document per chunk) stores every field of every label,
non-finite numbers included, and a repeated (state, dr_seed) adds nothing."""

from __future__ import annotations

import math

import pytest
from sqlalchemy import select
from svc_helpers import make_settings

from prism_core.engine.labels import Label, Reason
from services.bench.service_bench import _campaign, make_states
from services.store.db import make_engine, session_factory
from services.store.labels import insert_labels
from services.store.models import ChunkRow, LabelRow, TriggerStateRow

pytestmark = pytest.mark.services


def _label(i: int) -> Label:
    unsafe = i % 2 == 1
    return Label(
        scenario="block_brake",
        scenario_version="1",
        state_index=i,
        dr_seed=1000 + i,
        dr_factors={"friction": 0.9 + i / 100, "mass": 1.1},
        safe=not unsafe,
        reason=Reason.COLLISION if unsafe else Reason.MRC_REACHED,
        decision_time=math.nan if i == 2 else 0.25 * i,
        steps=10 * i,
        contact=("block", "wall") if unsafe else None,
        margins={"gap": math.inf if i == 3 else -0.5 * i, "speed": 1.0},
    )


def _stored(sessions, chunk_id: int) -> list[tuple]:
    with sessions() as s:
        rows = s.scalars(select(LabelRow).where(LabelRow.chunk_id == chunk_id).order_by(LabelRow.dr_seed))
        return [
            (r.dr_seed, r.safe, r.reason, repr(r.decision_time), r.steps, r.contact, r.margins, r.dr_factors)
            for r in rows
        ]


def _expected(labels: list[Label]) -> list[tuple]:
    return [
        (
            lab.dr_seed,
            lab.safe,
            str(lab.reason),
            repr(lab.decision_time),
            lab.steps,
            list(lab.contact) if lab.contact else None,
            {k: (v if math.isfinite(v) else None) for k, v in lab.margins.items()},
            lab.dr_factors,
        )
        for lab in labels
    ]


@pytest.mark.parametrize("db_url", ["postgresql"], indirect=True)
def test_json_insert_stores_every_field_and_ignores_repeats(db_url, redis_url, tmp_path):
    settings = make_settings(db_url, redis_url, tmp_path, chunk_size=100)
    engine = make_engine(db_url)
    sessions = session_factory(engine)
    sc, trajs = make_states("block_brake", 1)
    cid, _ = _campaign(sessions, sc, trajs, settings, 1, round_seed=0)
    with sessions() as s:
        ids = list(s.scalars(select(TriggerStateRow.id).order_by(TriggerStateRow.id).limit(6)))
        chunk = s.scalar(select(ChunkRow.id).where(ChunkRow.campaign_id == cid).order_by(ChunkRow.id))
    labels = [_label(i) for i in range(6)]
    pairs = list(zip(ids, labels, strict=True))
    with sessions() as s, s.begin():
        assert insert_labels(s, cid, 0, chunk, pairs) == 6
    with sessions() as s, s.begin():  # a retried chunk: the same (state, dr_seed) adds nothing
        assert insert_labels(s, cid, 0, chunk, pairs) == 0
    stored = _stored(sessions, chunk)
    assert stored == _expected(labels)
    assert stored[2][3] == "nan" and stored[3][6]["gap"] is None
    engine.dispose()

"""The replay job: render one label's fallback rollout to a video and store it with its row."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from sqlalchemy import select

from prism_core.errors import PrismError
from prism_core.labeling import StateRef
from prism_core.labels import Label, Reason
from prism_core.randomization import DRDraw
from prism_core.replay.record import ReplayRequest
from prism_core.replay.run import replay
from prism_core.replay.score import onnx_v_hat
from prism_core.scenarios import get_scenario
from services.store.blobs import rows_from_bytes
from services.store.models import (
    CampaignRow,
    LabelRow,
    MonitorRow,
    ScenarioRow,
    TrajectoryRow,
    TriggerStateRow,
)
from services.store.replays import claim, fail, finish
from services.worker.context import context

CONTENT_TYPES = {"mp4": "video/mp4", "gif": "image/gif"}


def render_replay(replay_id: int) -> dict[str, Any]:
    """Render and store replay ``replay_id``; a label that does not reproduce fails it for good."""
    ctx = context()
    with ctx.sessions() as session, session.begin():
        row = claim(session, replay_id)
        if row is None:
            return {"replay": replay_id, "skipped": "done or gone"}
        scenario_name, req = _request(session, row.label_id, row.campaign_id)
    try:
        scenario = get_scenario(scenario_name)
        with tempfile.TemporaryDirectory(prefix="prism-replay-") as tmp:
            result = replay(scenario, req, Path(tmp) / "replay.mp4")
            video = result.path.read_bytes()
            meta = {k: v for k, v in result.summary().items() if k != "out"}
    except PrismError as exc:  # the label does not reproduce, or the input is bad: no retry helps
        with ctx.sessions() as session, session.begin():
            fail(session, replay_id, str(exc))
        return {"replay": replay_id, "failed": str(exc)}
    except Exception as exc:  # a bug or a broken GL: the viewer gets its name, RQ's log the traceback
        with ctx.sessions() as session, session.begin():
            fail(session, replay_id, f"internal error ({type(exc).__name__}: {exc})")
        raise
    with ctx.sessions() as session, session.begin():
        finish(session, replay_id, video, CONTENT_TYPES[result.kind], meta)
    return {"replay": replay_id, "bytes": len(video), "frames": result.frames}


def _request(session: Any, label_id: int, campaign_id: int) -> tuple[str, ReplayRequest]:
    """The stored label as a replay request, with V̂ from the campaign's latest monitor (if any)."""
    lab = session.get(LabelRow, label_id)
    state = session.get(TriggerStateRow, lab.state_id)
    traj_key = session.scalar(select(TrajectoryRow.key).where(TrajectoryRow.id == state.trajectory_id))
    sc_row = session.scalar(
        select(ScenarioRow).join(CampaignRow, CampaignRow.scenario_id == ScenarioRow.id)
        .where(CampaignRow.id == campaign_id)
    )
    physics = rows_from_bytes([state.physics])[0]
    controller = rows_from_bytes([state.controller]).reshape(1, -1)[0]
    ref = StateRef(traj_key, state.state_index, state.phase)
    expected = Label(
        scenario=sc_row.name, scenario_version=sc_row.version, state_index=state.state_index,
        dr_seed=lab.dr_seed, dr_factors=dict(lab.dr_factors), safe=lab.safe, reason=Reason(lab.reason),
        decision_time=lab.decision_time, steps=lab.steps,
        contact=tuple(lab.contact) if lab.contact else None, margins=dict(lab.margins),
        trajectory=traj_key, phase=state.phase,
    )
    onnx = session.scalar(
        select(MonitorRow.onnx).where(MonitorRow.campaign_id == campaign_id)
        .order_by(MonitorRow.iteration.desc()).limit(1)
    )
    v_hat = None
    if onnx is not None:
        scenario = get_scenario(sc_row.name)
        v_hat = float(onnx_v_hat(onnx, scenario.features(physics[None], controller[None]))[0])
    draw = DRDraw(seed=lab.dr_seed, **lab.dr_factors)
    return sc_row.name, ReplayRequest(physics, controller, draw, ref, expected, v_hat)

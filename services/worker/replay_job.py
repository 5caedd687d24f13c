"""The replay job: render one label's fallback rollout to a video and store it with its row."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from prism_core.errors import PrismError
from prism_core.replay.run import replay
from prism_core.scenarios import get_scenario
from services.replay_source import stored_label_request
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
        label_id = row.label_id
    try:
        with ctx.sessions() as session:
            scenario_name, req = stored_label_request(session, label_id)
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

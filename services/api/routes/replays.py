"""/v1/campaigns/{id}/labels/{label_id}/replay: the video of a label's fallback rollout.

The first request queues a render job (202 and the status); once a worker has stored the video,
the same URL returns it (200, ``video/mp4``). A label whose rollout no longer reproduces (another
scenario version) answers 409 with the reason.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Response
from fastapi.responses import JSONResponse
from sqlalchemy import select

from services.api.deps import IdPath, ReadKey, RedisDep, SessionDep, SettingsDep
from services.api.errors import NotFound, responses
from services.api.schemas import ReplayStatusOut
from services.api.strict_json import StrictJsonRoute
from services.api.views import require_campaign
from services.queueing import enqueue_replay, replay_queue
from services.store.models import LabelRow, ReplayStatus
from services.store.replays import request_replay, stale, touch

router = APIRouter(prefix="/v1/campaigns", tags=["results"], route_class=StrictJsonRoute)
POLL_AFTER = 2.0  # seconds: a short clip renders in a few seconds to a minute


@router.get(
    "/{campaign_id}/labels/{label_id}/replay",
    dependencies=[ReadKey],
    summary="The label's fallback rollout as a video (queued on first request, then cached)",
    responses={
        200: {"content": {"video/mp4": {}, "image/gif": {}}, "description": "the rendered replay"},
        202: {"model": ReplayStatusOut, "description": "queued or rendering: ask again after retry_after"},
        304: {"description": "not modified (If-None-Match)"},
        **responses(404, 409),
    },
)
def get_replay(
    campaign_id: IdPath,
    label_id: IdPath,
    session: SessionDep,
    redis: RedisDep,
    settings: SettingsDep,
    if_none_match: Annotated[str | None, Header(max_length=128)] = None,
) -> Response:
    require_campaign(session, campaign_id)
    owner = session.scalar(select(LabelRow.campaign_id).where(LabelRow.id == label_id))
    if owner != campaign_id:
        raise NotFound(f"campaign {campaign_id} has no label {label_id}")
    row, created = request_replay(session, campaign_id, label_id)
    # a job lost with Redis (or with a killed worker) is queued again once it is overdue
    requeue = created or stale(row, settings.job_timeout + settings.lease_ttl)
    if requeue and not created:
        touch(session, row.id)
    status, rid = row.status, row.id
    video, content_type, error = row.video, row.content_type, row.error
    session.commit()  # the row exists before its job does: the worker always finds it
    if requeue:
        enqueue_replay(replay_queue(redis, settings), rid, settings)
        status = ReplayStatus.QUEUED.value
    if status == ReplayStatus.DONE.value and video is not None:
        etag = f'"replay-{rid}"'
        headers = {"ETag": etag, "Cache-Control": "private, max-age=86400"}
        if if_none_match == etag:
            return Response(status_code=304, headers=headers)
        return Response(video, media_type=content_type or "video/mp4", headers=headers)
    if status == ReplayStatus.FAILED.value:
        body = ReplayStatusOut(label_id=label_id, status=status, detail=f"the replay failed: {error}")
        return JSONResponse(body.model_dump(), status_code=409)
    body = ReplayStatusOut(label_id=label_id, status=status, retry_after=POLL_AFTER)
    return JSONResponse(body.model_dump(), status_code=202, headers={"Retry-After": f"{POLL_AFTER:g}"})

"""/healthz (the process answers), /readyz (database and Redis reachable), /metrics (Prometheus)."""

from __future__ import annotations

from datetime import timedelta

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse, PlainTextResponse
from sqlalchemy import func, select, text

from services.api.deps import RedisDep, SessionDep, SettingsDep
from services.api.schemas import Health
from services.store.counters import CHUNK_COLUMN
from services.store.models import CampaignCounterRow, CampaignRow, LabelRow, utcnow

router = APIRouter(tags=["health"])
RATE_WINDOW = 60.0  # seconds over which labels/s is averaged


@router.get("/healthz", response_model=Health)
def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    response_model=Health,
    responses={503: {"model": Health, "description": "the database or Redis is unreachable"}},
)
def readyz(session: SessionDep, redis: RedisDep) -> Response:
    checks: dict[str, str] = {}
    try:
        session.execute(text("SELECT 1"))
        checks["database"] = "ok"
    except Exception as exc:  # any driver error means not ready; the message says which
        checks["database"] = f"error: {type(exc).__name__}"
    try:
        redis.ping()
        checks["redis"] = "ok"
    except Exception as exc:
        checks["redis"] = f"error: {type(exc).__name__}"
    ok = all(v == "ok" for v in checks.values())
    body = Health(status="ok" if ok else "unavailable", checks=checks)
    return JSONResponse(body.model_dump(), status_code=200 if ok else 503)


@router.get(
    "/metrics",
    response_class=PlainTextResponse,
    responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text exposition format"}},
)
def metrics(session: SessionDep, redis: RedisDep, settings: SettingsDep) -> PlainTextResponse:
    lines: list[str] = []

    def gauge(name: str, help_: str, samples: list[tuple[str, float]]) -> None:
        lines.append(f"# HELP {name} {help_}")
        lines.append(f"# TYPE {name} gauge")
        lines.extend(f"{name}{labels} {value:g}" for labels, value in samples)

    try:
        depth = float(redis.llen(f"rq:queue:{settings.queue_name}"))
    except Exception:  # Redis down: report NaN rather than fail the scrape
        depth = float("nan")
    gauge("prism_queue_depth", "jobs waiting in the RQ queue", [("", depth)])
    # totals from the counters the writes keep: a scrape must not count every label and chunk
    sums = session.execute(
        select(
            *(func.coalesce(func.sum(CampaignCounterRow.__table__.c[c]), 0) for c in CHUNK_COLUMN.values())
        )
    ).one()
    by_status = {s.value: int(n) for s, n in zip(CHUNK_COLUMN, sums, strict=True) if n}
    gauge(
        "prism_chunks",
        "labeling and nominal chunks by status",
        [(f'{{status="{s}"}}', float(n)) for s, n in sorted(by_status.items())],
    )
    gauge("prism_chunks_failed", "chunks that failed for good", [("", float(by_status.get("failed", 0)))])
    since = utcnow() - timedelta(seconds=RATE_WINDOW)
    recent = (
        session.scalar(select(func.count()).select_from(LabelRow).where(LabelRow.created_at >= since)) or 0
    )
    total = session.scalar(select(func.coalesce(func.sum(CampaignCounterRow.labels), 0))) or 0
    gauge(
        "prism_labels_per_second",
        f"labels stored per second over the last {RATE_WINDOW:g} s",
        [("", recent / RATE_WINDOW)],
    )
    gauge("prism_labels", "labels stored", [("", float(total))])
    camps = dict(session.execute(select(CampaignRow.status, func.count()).group_by(CampaignRow.status)).all())
    gauge(
        "prism_campaigns",
        "campaigns by status",
        [(f'{{status="{s}"}}', float(n)) for s, n in sorted(camps.items())],
    )
    return PlainTextResponse("\n".join(lines) + "\n", media_type="text/plain; version=0.0.4")

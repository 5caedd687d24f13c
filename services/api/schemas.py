"""Request and response bodies of the coordinator (pydantic v2; examples feed the OpenAPI schema)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Generic, TypeVar

from pydantic import BaseModel, ConfigDict, Field

T = TypeVar("T")
MAX_ID = 2**31 - 1  # primary keys are 32-bit integers on PostgreSQL
MAX_ITERATION = 1_000_000  # an iteration index in a path, query or body
Id = Annotated[int, Field(ge=1, le=MAX_ID, strict=True)]
Seed = Annotated[int, Field(ge=0, le=2**62, strict=True)]


class ErrorBody(BaseModel):
    """Every 4xx answer: what was wrong, in one sentence (plus field errors for 422)."""

    detail: str | list[dict[str, Any]]
    model_config = ConfigDict(json_schema_extra={"examples": [{"detail": "campaign 7 not found"}]})


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int = Field(ge=0)
    limit: int = Field(ge=1)
    offset: int = Field(ge=0)


TRAJECTORY_EXAMPLE: dict[str, Any] = {
    "id": 1,
    "key": "up:3f2a…",
    "scenario": "block_brake",
    "scenario_version": "1",
    "source": "uploaded",
    "seed": None,
    "n_states": 250,
    "rate_hz": 50.0,
    "campaign_id": None,
    "created_at": "2026-01-01T00:00:00Z",
}


class TrajectoryOut(BaseModel):
    id: int
    key: str
    scenario: str
    scenario_version: str
    source: str
    seed: int | None
    n_states: int
    rate_hz: float
    campaign_id: int | None
    created_at: datetime
    model_config = ConfigDict(json_schema_extra={"examples": [TRAJECTORY_EXAMPLE]})


class TrajectoryCreated(TrajectoryOut):
    created: bool = Field(description="false when the same trajectory was already stored")


class ChunkCounts(BaseModel):
    queued: int = 0
    started: int = 0
    finished: int = 0
    failed: int = 0


class CampaignStatusOut(BaseModel):
    """A campaign's progress as the dashboard polls it: from the counters, no config."""

    id: int
    name: str
    scenario: str
    status: str
    current_iteration: int
    error: str | None
    updated_at: datetime
    labels: int
    safe: int
    chunks: ChunkCounts


class CampaignOut(BaseModel):
    id: int
    name: str
    scenario: str
    scenario_version: str
    status: str
    current_iteration: int
    error: str | None
    created_at: datetime
    updated_at: datetime
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": 1,
                    "name": "demo",
                    "scenario": "block_brake",
                    "scenario_version": "1",
                    "status": "active",
                    "current_iteration": 0,
                    "error": None,
                    "created_at": "2026-01-01T00:00:00Z",
                    "updated_at": "2026-01-01T00:00:00Z",
                }
            ]
        }
    )


class CampaignEstimate(BaseModel):
    rollouts: int = Field(description="fallback rollouts the campaign may simulate, at most")
    rollouts_per_s_per_worker: float | None = Field(
        description="one worker's measured rate on this scenario (newest finished label chunks); "
        "null before any"
    )
    workers: int | None = Field(description="workers listening on the queue now (null: Redis away)")
    seconds: float | None = Field(
        description="rollouts / (rate × workers): at most this long once labeling runs; null when "
        "there is no rate or no worker"
    )
    note: str = Field(description="how the estimate was made, in words")


class CampaignDetail(CampaignOut):
    config: dict[str, Any]
    labels: int = Field(description="labels stored so far")
    chunks: ChunkCounts
    iterations: list[dict[str, Any]] = Field(description="the per-iteration table (Table I rows)")
    warnings: list[str] = Field(
        default_factory=list,
        description="why a metric is missing or weak, e.g. a test set without unsafe labels (from the rows)",
    )
    estimate: CampaignEstimate | None = Field(
        default=None, description="in the answer to POST /v1/campaigns only: its rollouts and time"
    )


class IterationOut(BaseModel):
    campaign_id: int
    k: int
    chunks: ChunkCounts
    labels: int
    safe: int
    row: dict[str, Any] = Field(description="metrics and counts recorded when the iteration trained")
    finished_at: datetime | None


class LabelOut(BaseModel):
    id: int
    trajectory_id: int
    state_index: int
    phase: str | None
    dr_seed: int
    iteration: int
    safe: bool
    reason: str
    decision_time: float
    steps: int
    contact: list[str] | None
    margins: dict[str, float | None]
    dr_factors: dict[str, float]


class LabelPage(BaseModel):
    """Labels in id order. Page on with ``after_id=next_after_id`` (keyset: every page is as cheap
    as the first, and labels stored meanwhile are neither skipped nor repeated)."""

    items: list[LabelOut]
    total: int | None = Field(
        ge=0,
        description="labels of the campaign matching the filters (all of them, not only those after "
        "after_id/offset), read from counters the writes keep; null when filtering by reason or "
        "trajectory_id, which have no counter",
    )
    limit: int = Field(ge=1)
    offset: int = Field(ge=0)
    after_id: int | None
    next_after_id: int | None = Field(description="after_id of the next page; null on the last page")


class ScoreOut(BaseModel):
    iteration: int
    alpha: float
    values: list[float] = Field(description="V̂(x), P(safe)")
    stoppable: list[bool] = Field(description="V̂(x) ≥ α")


class Health(BaseModel):
    status: str
    checks: dict[str, str] = Field(default_factory=dict)


class ReplayStatusOut(BaseModel):
    """A replay that is not ready (202) or could not be made (409): poll the same URL again."""

    label_id: int
    status: str  # queued | rendering | failed
    detail: str | None = None
    retry_after: float | None = None  # seconds until asking again is worth it


class FigureCurve(BaseModel):
    trajectory: str
    t: list[float]
    v_hat: list[float] | None
    phases: list[dict[str, Any]]
    labels: list[dict[str, Any]]


class FigureMap(BaseModel):
    x_label: str
    y_label: str
    x: list[float]
    y: list[float]
    safe: list[bool]
    v_hat: list[float | None]


class FiguresOut(BaseModel):
    """What the dashboard draws: labels by phase and reason, V̂ along the test trajectories with
    their true labels (Fig. 3), and the labeled test states in the plane (Fig. 4)."""

    alpha: float | None
    monitor_iteration: int | None
    by_phase_reason: list[dict[str, Any]]
    curves: list[FigureCurve]
    map: FigureMap


class MemberCurve(BaseModel):
    """One ensemble member's training, per epoch (index i is epoch i + 1)."""

    epochs: int = Field(description="epochs run (early stopping ends it before max_epochs)")
    best_epoch: int = Field(
        description="the epoch whose weights were kept; 0: no held-out split, nothing to stop on"
    )
    best_holdout_loss: float | None = Field(description="the held-out loss at best_epoch")
    train_loss: list[float | None] = Field(
        description="the weighted training objective over each epoch's batches"
    )
    holdout_loss: list[float | None] = Field(
        description="the weighted loss on the held-out split after each epoch; empty without a held-out split"
    )


class TrainingCurvesOut(BaseModel):
    """The per-epoch training and held-out loss of a campaign monitor's ensemble members."""

    campaign_id: int
    iteration: int
    members: list[MemberCurve] = Field(
        description="one per ensemble member; empty for a monitor trained before curves were recorded"
    )

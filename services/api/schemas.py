"""Request and response bodies of the coordinator (pydantic v2; examples feed the OpenAPI schema)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Generic, TypeVar

from pydantic import BaseModel, ConfigDict, Field

T = TypeVar("T")
MAX_ID = 2**31 - 1  # primary keys are 32-bit integers on PostgreSQL
Id = Annotated[int, Field(ge=1, le=MAX_ID)]
Seed = Annotated[int, Field(ge=0, le=2**62)]

FloatRow = list[float]


class ErrorBody(BaseModel):
    """Every 4xx answer: what was wrong, in one sentence (plus field errors for 422)."""

    detail: str | list[dict[str, Any]]
    model_config = ConfigDict(json_schema_extra={"examples": [{"detail": "campaign 7 not found"}]})


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int = Field(ge=0)
    limit: int = Field(ge=1)
    offset: int = Field(ge=0)


class TrajectoryIn(BaseModel):
    """A nominal trajectory in the .npz format's fields, as JSON arrays."""

    scenario: str = Field(min_length=1, max_length=64)
    scenario_version: str | None = Field(
        default=None, max_length=32, description="default: the scenario's own"
    )
    seed: Seed | None = None
    rate_hz: float = Field(gt=0, allow_inf_nan=False)
    state_spec: int | None = Field(default=None, description="default: the scenario's own")
    phase_names: list[str] = Field(min_length=1)
    time: list[float] = Field(min_length=1)
    physics: list[FloatRow] = Field(min_length=1)
    controller: list[FloatRow] = Field(min_length=1)
    phase: list[int] = Field(min_length=1)
    scene: dict[str, Any] = Field(default_factory=dict)
    extra: dict[str, Any] = Field(default_factory=dict)

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "scenario": "block_brake",
                    "rate_hz": 50.0,
                    "phase_names": ["push"],
                    "time": [0.0, 0.02],
                    "physics": [[0.0, 0.0, 0.0], [0.02, 0.01, 0.5]],
                    "controller": [[0.0], [0.0]],
                    "phase": [0, 0],
                }
            ]
        }
    )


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


class CampaignIn(BaseModel):
    name: str = Field(default="", max_length=128)
    scenario: str = Field(min_length=1, max_length=64)
    seeds: list[Seed] = Field(
        default_factory=list, description="nominal seeds to simulate", max_length=100_000
    )
    trajectory_ids: list[Id] = Field(default_factory=list, description="uploaded trajectories to draw from")
    config: dict[str, Any] = Field(default_factory=dict, description="prism_core CampaignConfig fields")
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"name": "demo", "scenario": "block_brake", "config": {"n0": 2, "n_i": 2, "iterations": 2}}
            ]
        }
    )


class ChunkCounts(BaseModel):
    queued: int = 0
    started: int = 0
    finished: int = 0
    failed: int = 0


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


class CampaignDetail(CampaignOut):
    config: dict[str, Any]
    labels: int = Field(description="labels stored so far")
    chunks: ChunkCounts
    iterations: list[dict[str, Any]] = Field(description="the per-iteration table (Table I rows)")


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


class StateIn(BaseModel):
    physics: FloatRow = Field(min_length=1)
    controller: FloatRow = Field(default_factory=list)


class ScoreIn(BaseModel):
    states: list[StateIn] = Field(min_length=1, max_length=100_000)
    iteration: int | None = Field(default=None, ge=0, description="default: the latest monitor")
    alpha: float | None = Field(default=None, ge=0, le=1, description="default: the monitor's own α")
    model_config = ConfigDict(
        json_schema_extra={"examples": [{"states": [{"physics": [0.0, 0.0, 0.0], "controller": [0.0]}]}]}
    )


class ScoreOut(BaseModel):
    iteration: int
    alpha: float
    values: list[float] = Field(description="V̂(x), P(safe)")
    stoppable: list[bool] = Field(description="V̂(x) ≥ α")


class Health(BaseModel):
    status: str
    checks: dict[str, str] = Field(default_factory=dict)

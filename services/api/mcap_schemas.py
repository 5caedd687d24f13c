"""Response bodies of the MCAP upload: the stored trajectory plus what reading the log found."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from services.api.schemas import TRAJECTORY_EXAMPLE, TrajectoryCreated


class ChannelOut(BaseModel):
    topic: str
    schema_name: str = Field(description="the channel's schema name ('' when none)")
    message_encoding: str
    messages: int


class LogSummaryOut(BaseModel):
    duration_s: float
    rate_hz: float = Field(description="the rate the streams were resampled to")
    samples: int
    joints_matched: list[str] = Field(description="the scenario's joints, in its order")
    extra_joints: list[str] = Field(description="logged joints the scenario does not use (ignored)")
    channels_used: list[ChannelOut]
    channels_found: list[ChannelOut]
    encoding: str = Field(description="json or ros2")
    source_rates_hz: dict[str, float] = Field(description="median message rate per topic used")
    has_base: bool
    phases: list[str]
    notes: list[str] = Field(
        description="what reading did: a cut file, sorted messages, clocks, ignored scene keys"
    )
    clock: str = Field("stamp", description="the times the streams were aligned on: stamp or log_time")
    truncated: bool = Field(False, description="the file was cut short: read up to its last readable message")
    sha256: str = Field(description="of the raw file, which is kept for audit")
    size_bytes: int

    @classmethod
    def from_summary(cls, summary: dict[str, Any], sha256: str, size: int) -> LogSummaryOut:
        def ch(c: dict[str, Any]) -> ChannelOut:
            return ChannelOut(
                topic=c["topic"],
                schema_name=c["schema"],
                message_encoding=c["message_encoding"],
                messages=c["messages"],
            )

        return cls(
            **{k: v for k, v in summary.items() if k not in ("channels_used", "channels_found")},
            channels_used=[ch(c) for c in summary["channels_used"]],
            channels_found=[ch(c) for c in summary["channels_found"]],
            sha256=sha256,
            size_bytes=size,
        )


_CHANNEL = {
    "topic": "/joint_states",
    "schema_name": "prism.JointState",
    "message_encoding": "json",
    "messages": 250,
}


class McapCreated(TrajectoryCreated):
    log: LogSummaryOut
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                TRAJECTORY_EXAMPLE
                | {
                    "created": True,
                    "log": {
                        "duration_s": 4.98,
                        "rate_hz": 50.0,
                        "samples": 250,
                        "joints_matched": ["x"],
                        "extra_joints": [],
                        "channels_used": [_CHANNEL],
                        "channels_found": [_CHANNEL],
                        "encoding": "json",
                        "source_rates_hz": {"/joint_states": 50.0},
                        "has_base": False,
                        "phases": ["accelerate", "cruise", "decelerate", "rest"],
                        "notes": [],
                        "clock": "stamp",
                        "truncated": False,
                        "sha256": "9b1c…",
                        "size_bytes": 48213,
                    },
                }
            ]
        }
    )


class PhaseScoreOut(BaseModel):
    samples: int
    stoppable_share: float
    min_v_hat: float


class ScoredLogOut(BaseModel):
    """``POST /v1/campaigns/{id}/score/mcap`` with ``output=json``: the series along the log."""

    iteration: int
    scenario: str
    scenario_version: str
    alpha: float
    samples: int
    duration_s: float
    rate_hz: float
    clock: str = Field(description="the clock of stamp_ns: stamp (the messages') or log_time")
    stoppable_share: float
    min_v_hat: float | None
    phases: dict[str, PhaseScoreOut] = Field(description="per phase, in order of first occurrence")
    notes: list[str]
    stamp_ns: list[int] = Field(description="every sample's instant on the log's clock")
    log_time_ns: list[int] = Field(description="the same instants on the recorder's timeline")
    values: list[float] = Field(description="V̂ of every sample")
    stoppable: list[bool]
    phase: list[str]

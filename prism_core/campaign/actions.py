"""What a campaign planner asks a runner to do next."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from prism_core.campaign.keys import LabelKey
from prism_core.campaign.results import IterationResult


@dataclass(frozen=True)
class NeedTrajectories:
    """Simulate these nominal seeds and store them (under ``TrajectoryKey.sim(seed)``)."""

    seeds: list[int]


@dataclass(frozen=True)
class NeedLabels:
    """Label these requests and store them; ``purpose`` says why, for progress reports."""

    requests: list[LabelKey]
    purpose: str


@dataclass(frozen=True)
class Train:
    """Train monitor ``iteration`` on ``selection``, evaluate it, store monitor and row."""

    iteration: int
    selection: list[LabelKey]
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Done:
    """Every iteration's row is stored."""

    rows: list[IterationResult]


#: what the planner asks for next
Action = NeedTrajectories | NeedLabels | Train | Done

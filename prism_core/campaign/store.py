"""The persistence a campaign runner provides (``CampaignStore``), and one in memory."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

from prism_core.campaign.keys import LabelKey
from prism_core.campaign.results import IterationResult
from prism_core.engine.labels import Label
from prism_core.engine.trajectory import Trajectory
from prism_core.engine.trajectory_key import TrajectoryKey

if TYPE_CHECKING:  # the monitor (torch) is only handled here, never built: workers import this module
    from prism_core.learning.monitor import Monitor


class CampaignStore(Protocol):
    """Persistence of one campaign. Trajectories, labels and monitors are immutable once put."""

    def get_trajectory(self, key: TrajectoryKey) -> Trajectory | None: ...

    def put_trajectory(self, key: TrajectoryKey, trajectory: Trajectory) -> None: ...

    def get_labels(self, keys: Sequence[LabelKey]) -> dict[LabelKey, Label]:
        """Those of ``keys`` that are stored (missing ones are simply absent)."""
        ...

    def put_labels(self, labels: Sequence[tuple[LabelKey, Label]]) -> None: ...

    def get_monitor(self, iteration: int) -> Monitor | None: ...

    def put_monitor(self, iteration: int, monitor: Monitor) -> None: ...

    def get_iteration(self, iteration: int) -> IterationResult | None: ...

    def put_iteration(self, row: IterationResult) -> None: ...


class MemoryStore:
    """A CampaignStore in dicts (tests, experiments). Counts label puts so reruns can be checked."""

    def __init__(self) -> None:
        self.trajectories: dict[TrajectoryKey, Trajectory] = {}
        self.labels: dict[LabelKey, Label] = {}
        self.monitors: dict[int, Monitor] = {}
        self.rows: dict[int, IterationResult] = {}
        self.label_puts = 0

    def get_trajectory(self, key: TrajectoryKey) -> Trajectory | None:
        return self.trajectories.get(key)

    def put_trajectory(self, key: TrajectoryKey, trajectory: Trajectory) -> None:
        self.trajectories[key] = trajectory

    def get_labels(self, keys: Sequence[LabelKey]) -> dict[LabelKey, Label]:
        return {k: self.labels[k] for k in keys if k in self.labels}

    def put_labels(self, labels: Sequence[tuple[LabelKey, Label]]) -> None:
        for k, lab in labels:
            self.labels[LabelKey(*k)] = lab
            self.label_puts += 1

    def get_monitor(self, iteration: int) -> Monitor | None:
        return self.monitors.get(iteration)

    def put_monitor(self, iteration: int, monitor: Monitor) -> None:
        self.monitors[iteration] = monitor

    def get_iteration(self, iteration: int) -> IterationResult | None:
        return self.rows.get(iteration)

    def put_iteration(self, row: IterationResult) -> None:
        self.rows[row.iteration] = row

"""The work every executor does, written once: warm up, run nominal seeds, label trigger states.

The in-process executor (``run.LocalExecutor``), the embedded runtime's process pool and the
service's RQ worker differ only in where states come from (a trajectory in memory, a pickled
slice of one, rows loaded from SQL) and where labels go; from requests to labels they all call
``label_trigger_states``, so a label cannot depend on the runtime that made it.

The labeling engine (MuJoCo) is imported on first use, not with this module: the planner's
users (API, trainer) import the campaign package without paying for it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from prism_core.campaign.keys import LabelKey
from prism_core.engine.labels import Label
from prism_core.engine.randomization import DRDraw, DRRanges
from prism_core.engine.trajectory import Trajectory
from prism_core.engine.trajectory_key import TrajectoryKey

if TYPE_CHECKING:
    from prism_core.engine.labeling import StateRef
    from prism_core.scenarios.base import Scenario


@dataclass(frozen=True)
class TriggerStates:
    """States to label, row-aligned: simulator rows, controller rows, and where each came from."""

    physics: np.ndarray
    controller: np.ndarray
    refs: list[StateRef]

    def __len__(self) -> int:
        return len(self.refs)

    @classmethod
    def of_requests(
        cls, trajectory: Trajectory, key: TrajectoryKey | str, requests: Sequence[LabelKey]
    ) -> TriggerStates:
        """The requested states of ``trajectory`` (stored under ``key``), in request order."""
        from prism_core.engine.labeling import StateRef

        idx = np.array([r.state_index for r in requests], dtype=np.int64)
        refs = [StateRef(str(key), int(i), trajectory.phase_names[int(trajectory.phase[i])]) for i in idx]
        return cls(trajectory.physics[idx], trajectory.controller[idx], refs)

    def rows(self, rows: np.ndarray) -> TriggerStates:
        """A subset (a slice of the work for one pool process), in the order of ``rows``."""
        return TriggerStates(self.physics[rows], self.controller[rows], [self.refs[int(i)] for i in rows])


def label_trigger_states(
    scenario: Scenario,
    ranges: DRRanges,
    states: TriggerStates,
    dr_seeds: Sequence[int],
    *,
    nthread: int | None = None,
    slots: int | None = None,
) -> list[Label]:
    """Label ``states[i]`` under the DR draw of ``dr_seeds[i]`` (the campaign's ``ranges``), in order.

    The draw is a pure function of (ranges, seed), as the planner's ``draw_for``: whoever labels a
    request draws the same factors."""
    from prism_core.engine.labeling import label_states

    draws = [DRDraw.draw(ranges, int(seed)) for seed in dr_seeds]
    return label_states(
        scenario, states.physics, states.controller, draws, refs=states.refs, nthread=nthread, slots=slots
    )


def run_nominals(scenario: Scenario, seeds: Sequence[int]) -> list[tuple[int, Trajectory]]:
    """The nominal run of each seed, as (seed, trajectory) pairs in seed order."""
    return [(int(seed), scenario.nominal(int(seed))) for seed in seeds]


def warm_up(scenario: Scenario) -> None:
    """Pay a labeler's one-time costs before its first job: MuJoCo's import, the model's compile."""
    import prism_core.engine.labeling  # noqa: F401  (mujoco, the rollout engine)

    scenario.model()

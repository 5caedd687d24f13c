"""Log adapters of the scenarios that ship with PRISM (registered on import)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from prism_core.logs.adapters import MujocoRobotAdapter, register_adapter
from prism_core.logs.model import RobotStates
from prism_core.logs.resample import finite_difference

if TYPE_CHECKING:
    from prism_core.scenarios.base import Scenario


def _block_brake_drive(scenario: Scenario, states: RobotStates) -> np.ndarray:
    # the block's controller state is its last drive force; a log shows it as mass * acceleration
    from prism_core.scenarios.block_brake import MASS

    return MASS * finite_difference(states.time, states.joint_vel)


def _block_brake() -> MujocoRobotAdapter:
    return MujocoRobotAdapter(joints=["x"], base_joint=None, controller_state=_block_brake_drive)


register_adapter("block_brake", _block_brake)


def _g1_conveyor() -> MujocoRobotAdapter:
    from prism_core.logs.g1_adapter import G1LogAdapter

    return G1LogAdapter()


register_adapter("g1_conveyor", _g1_conveyor)

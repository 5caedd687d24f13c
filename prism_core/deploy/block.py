"""``block_brake``'s observation (the block's position, velocity and last drive force) and its
features (gap to the wall, speed, drive) as ONNX nodes."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from prism_core.deploy.layout import Block, ObservationLayout
from prism_core.deploy.ops import GraphBuilder

if TYPE_CHECKING:
    from prism_core.scenarios.base import Scenario
    from prism_core.scenarios.block_brake import BlockBrakeScenario


def block_layout() -> ObservationLayout:
    return ObservationLayout(
        "block_brake",
        (
            Block("position", ("x",), "m", "the block's slide joint position (its centre, track frame)"),
            Block("velocity", ("x",), "m/s", "the block's velocity along the track"),
            Block("drive", ("force",), "N", "the nominal drive force of the previous control period"),
        ),
    )


def block_observe(scenario: Scenario, physics: np.ndarray, controller: np.ndarray) -> np.ndarray:
    # this layout is block_brake's own (its deployment spec names it)
    x, v = cast("BlockBrakeScenario", scenario).position_velocity(physics)
    controller = np.atleast_2d(controller)
    drive = controller[:, 0] if controller.shape[1] else np.zeros_like(x)
    return np.column_stack([x, v, drive])


def block_features(g: GraphBuilder, obs: str) -> str:
    from prism_core.scenarios.block_brake import HALF, WALL_X

    gap = g.sub(g.const(WALL_X), g.add(g.col(obs, 0), g.const(HALF)))
    return g.concat([gap, g.col(obs, 1), g.col(obs, 2)])

"""Monitor features of the warehouse: the conveyor task's, plus where each floor patch lies.

A stop on a patch behaves unlike one on the dry floor, so the monitor is told each patch's centre
and angle in the robot's heading frame (a parked patch reads as ``FAR`` m away).
"""

from __future__ import annotations

import mujoco
import numpy as np

from prism_core.scenarios.g1_conveyor.features import FeatureMap, relative_pose, yaw_of
from prism_core.scenarios.g1_warehouse.scene import PATCHES

FAR = 10.0


class WarehouseFeatureMap(FeatureMap):
    def __init__(self, model: mujoco.MjModel, spec: int) -> None:
        super().__init__(model, spec)
        self.patches = [int(model.body(k.name).mocapid[0]) for k in PATCHES]

    def names(self) -> list[str]:
        return super().names() + [f"{k.name}_{a}" for k in PATCHES for a in ("x", "y", "yaw")]

    def __call__(self, physics: np.ndarray, controller: np.ndarray) -> np.ndarray:
        physics = np.atleast_2d(physics)
        base = super().__call__(physics, controller)
        n = physics.shape[0]
        qpos = physics[:, self.qpos]
        mpos = physics[:, self.mpos].reshape(n, -1, 3)
        mquat = physics[:, self.mquat].reshape(n, -1, 4)
        cols = []
        for i in self.patches:
            rel = relative_pose(qpos[:, 0:2], yaw_of(qpos[:, 3:7]), mpos[:, i, :2], yaw_of(mquat[:, i]))
            far = np.hypot(rel[:, 0], rel[:, 1]) > FAR
            rel[far] = (FAR, 0.0, 0.0)
            cols.append(rel)
        return np.concatenate([base, *cols], axis=1)

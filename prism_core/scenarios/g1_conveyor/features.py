"""Monitor features of the G1 conveyor scenario, from trigger rows (physics, controller).

Proprioception (base height, gravity / linear / angular velocity in the pelvis frame, joint
positions and velocities), the robot's pose relative to the cart, the active place area and the
object (x, y, yaw in the robot's heading frame), whether the object is held, and the policy's last
action.
"""

from __future__ import annotations

import mujoco
import numpy as np

from prism_core.engine.state_layout import state_slices
from prism_core.robots.g1 import constants as C
from prism_core.robots.g1.policy import quat_rotate_inverse

PARKED_BEYOND = 20.0  # a place area farther than this from the robot is the unused one


def yaw_of(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    yaw: np.ndarray = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return yaw


def relative_pose(base_xy: np.ndarray, base_yaw: np.ndarray, xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    d = xy - base_xy
    c, s = np.cos(base_yaw), np.sin(base_yaw)
    rel_yaw = (yaw - base_yaw + np.pi) % (2 * np.pi) - np.pi
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], rel_yaw], 1)


class FeatureMap:
    def __init__(self, model: mujoco.MjModel, spec: int) -> None:
        sl = state_slices(model, spec)
        self.qpos, self.qvel = sl["qpos"], sl["qvel"]
        self.mpos, self.mquat, self.eq = sl["mocap_pos"], sl["mocap_quat"], sl["eq_active"]
        self.mocap = {n: int(model.body(n).mocapid[0]) for n in ("cart", "table", "shelf")}
        self.qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in C.JOINT_NAMES])
        self.dadr = np.array([model.jnt_dofadr[model.joint(n).id] for n in C.JOINT_NAMES])
        self.obj = int(model.jnt_qposadr[model.joint("object_free").id])
        self.grasp = int(model.equality("grasp").id)

    def names(self) -> list[str]:
        j = [n.removesuffix("_joint") for n in C.JOINT_NAMES]
        return [
            "base_z",
            *(f"gravity_{a}" for a in "xyz"),
            *(f"lin_vel_{a}" for a in "xyz"),
            *(f"ang_vel_{a}" for a in "xyz"),
            *(f"q_{n}" for n in j),
            *(f"dq_{n}" for n in j),
            *(f"{o}_{a}" for o in ("cart", "place", "object") for a in ("x", "y", "yaw")),
            "place_is_shelf",
            "object_held",
            *(f"last_action_{n}" for n in j),
        ]

    def __call__(self, physics: np.ndarray, controller: np.ndarray) -> np.ndarray:
        physics = np.atleast_2d(physics)
        qpos, qvel = physics[:, self.qpos], physics[:, self.qvel]
        n = physics.shape[0]
        quat = qpos[:, 3:7]
        grav = quat_rotate_inverse(quat, np.broadcast_to([0.0, 0.0, -1.0], (n, 3)))
        lin = quat_rotate_inverse(quat, qvel[:, 0:3])
        mpos = physics[:, self.mpos].reshape(n, -1, 3)
        mquat = physics[:, self.mquat].reshape(n, -1, 4)
        base_xy, base_yaw = qpos[:, 0:2], yaw_of(quat)

        def rel(i: int) -> np.ndarray:
            return relative_pose(base_xy, base_yaw, mpos[:, i, :2], yaw_of(mquat[:, i]))

        cart = rel(self.mocap["cart"])
        table, shelf = rel(self.mocap["table"]), rel(self.mocap["shelf"])
        shelf_active = np.hypot(shelf[:, 0], shelf[:, 1]) < np.hypot(table[:, 0], table[:, 1])
        place = np.where(shelf_active[:, None], shelf, table)
        obj = relative_pose(
            base_xy, base_yaw, qpos[:, self.obj : self.obj + 2], yaw_of(qpos[:, self.obj + 3 : self.obj + 7])
        )
        held = physics[:, self.eq][:, self.grasp]
        return np.concatenate(
            [
                qpos[:, 2:3],
                grav,
                lin,
                qvel[:, 3:6],
                qpos[:, self.qadr],
                qvel[:, self.dadr],
                cart,
                place,
                obj,
                shelf_active[:, None].astype(float),
                held[:, None],
                controller[:, : C.NJ],
            ],
            axis=1,
        )
